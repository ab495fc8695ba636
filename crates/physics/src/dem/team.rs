//! A fixed team of threads for the passes of the time step, each thread on
//! its own fixed share of a pass, spinning between passes instead of
//! sleeping (OpenMP's active wait).
//!
//! Why not rayon for these passes: a step has five short passes (0.05–1 ms
//! each at a few thousand particles), and rayon's fork–join puts an idle
//! worker to sleep within microseconds and wakes it through the kernel at
//! the next pass. On this project's 2-core VM that hand-over cost the
//! two-thread step most of its gain (docs/performance.md, "Two threads or
//! two runs": `crates/bench/examples/fork_join_cost.rs` measures rayon at 1.55–1.84× and
//! a spinning pair at 1.75–2.06× on the same passes). The team's helpers
//! spin for [`SPIN_BEFORE_PARKING`] after a pass, which covers the gaps
//! between the passes of a step and between steps, and park only when the
//! leader has left the stepping loop (a neighbour rebuild, a checkpoint, the
//! end of a run), so an idle simulation burns no core.
//!
//! Results never depend on the team: every pass writes per-item slots and
//! reduces with `max` or `or`, which do not depend on how the items are
//! shared ([`Team::map_parts`]).
//!
//! This is the crate's only unsafe code (`unsafe_code` is denied elsewhere):
//! a pass borrows the simulation, and the helpers outlive it, so
//! [`Team::run`] lends them a type-erased pointer to the pass and does not
//! return, not even by unwinding, before every helper is done with it, as
//! `std::thread::scope` does for the threads it spawns. Spawning threads per
//! pass would cost more than the passes gain.
#![allow(unsafe_code)]

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};

/// How long a helper spins for the next pass before it parks: longer than
/// the serial gaps of a step (walls, the staleness test, the protocol's
/// bookkeeping between steps: tens of microseconds), shorter than a
/// neighbour rebuild, during which rayon's threads need the cores.
pub const SPIN_BEFORE_PARKING: Duration = Duration::from_micros(200);

/// How long the leader spins for its helpers before it yields the core
/// between checks (a helper that the OS has descheduled, as when more
/// threads run than there are cores).
const SPIN_BEFORE_YIELDING: Duration = Duration::from_micros(200);

/// Spin iterations between two reads of the clock.
const SPINS_PER_CLOCK_READ: u32 = 64;

/// A pass as the helpers see it: a type-erased `&(dyn Fn(usize) + Sync)`,
/// called with the thread's index (1 for the first helper).
#[derive(Clone, Copy)]
struct JobRef {
    data: *const (),
    call: unsafe fn(*const (), usize),
}

/// Calls the closure behind `data`, which [`Team::run`] erased from an `F`.
unsafe fn call_erased<F: Fn(usize) + Sync>(data: *const (), thread: usize) {
    // SAFETY: `data` came from `&F` in `Team::run`, which does not return
    // before every helper has finished this call.
    let f = unsafe { &*(data as *const F) };
    f(thread);
}

/// What the leader and the helpers share.
struct Shared {
    /// Count of passes started; a helper runs a pass when it sees it grow.
    epoch: AtomicU64,
    /// The current pass. Written by the leader only while no helper runs
    /// one (`pending == 0`), read by a helper after it sees `epoch` grow.
    job: UnsafeCell<JobRef>,
    /// Helpers that have not yet finished the current pass.
    pending: AtomicUsize,
    /// Whether a helper's share of the current pass panicked.
    panicked: AtomicBool,
    /// Per helper: whether it is parked, or about to park.
    parked: Vec<AtomicBool>,
    /// Set when the team is dropped.
    stop: AtomicBool,
}

// SAFETY: `job` is written only by the leader while no helper reads it
// (see `Shared::job`), and the pass it points to is `Sync`.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// A team of `threads` threads: the caller of [`Team::run`] (the leader,
/// thread 0) and `threads - 1` helpers.
pub struct Team {
    shared: Arc<Shared>,
    helpers: Vec<(Thread, JoinHandle<()>)>,
    /// Serialises [`Team::run`]: a team runs one pass at a time.
    leader: Mutex<()>,
}

impl Team {
    /// Start a team of `threads` threads (at least 1; 1 starts no helper).
    pub fn new(threads: usize) -> std::io::Result<Team> {
        let helpers = threads.max(1) - 1;
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            job: UnsafeCell::new(JobRef {
                data: std::ptr::null(),
                call: call_erased::<fn(usize)>,
            }),
            pending: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            parked: (0..helpers).map(|_| AtomicBool::new(false)).collect(),
            stop: AtomicBool::new(false),
        });
        let mut team = Team {
            shared: shared.clone(),
            helpers: Vec::with_capacity(helpers),
            leader: Mutex::new(()),
        };
        for h in 0..helpers {
            let shared = shared.clone();
            let handle = std::thread::Builder::new()
                .name(format!("step-team-{}", h + 1))
                .spawn(move || helper_loop(&shared, h))?;
            team.helpers.push((handle.thread().clone(), handle));
        }
        Ok(team)
    }

    /// Threads of the team, the leader included.
    pub fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Run `pass(t)` on every thread `t` of the team at once (the caller
    /// takes `t = 0`) and return when all have finished. A panic in any
    /// thread's share is raised here, after all have finished.
    pub fn run<F: Fn(usize) + Sync>(&self, pass: &F) {
        if self.helpers.is_empty() {
            pass(0);
            return;
        }
        let _one_pass_at_a_time = self.leader.lock().unwrap_or_else(|e| e.into_inner());
        let shared = &*self.shared;
        // SAFETY: no helper runs a pass now (the previous `run` waited for
        // `pending == 0`, and passes are serialised by `leader`), so no one
        // reads `job`; the pointer stays valid until the wait below.
        unsafe {
            *shared.job.get() = JobRef {
                data: pass as *const F as *const (),
                call: call_erased::<F>,
            };
        }
        shared.pending.store(self.helpers.len(), Ordering::Relaxed);
        shared.epoch.fetch_add(1, Ordering::SeqCst);
        self.wake_parked();
        // Wait for the helpers even when the leader's own share panics:
        // they read `pass`, which lives on this stack frame.
        let waiter = WaitForHelpers(shared);
        pass(0);
        drop(waiter);
        if shared.panicked.swap(false, Ordering::Relaxed) {
            panic!("a thread of the step's team panicked in its share of a pass");
        }
    }

    /// Run `f` on each of `parts` at once, part `t` on thread `t`, and
    /// return the results in the parts' order. At most [`Team::threads`]
    /// parts; one part runs on the caller alone, waking no helper. The
    /// same thread takes the same share in every pass, so the particles'
    /// data stays in its core's cache from pass to pass (taking the parts
    /// from a shared counter instead gained nothing, docs/performance.md).
    pub fn map_parts<P: Send, R: Send>(&self, parts: Vec<P>, f: impl Fn(P) -> R + Sync) -> Vec<R> {
        assert!(
            parts.len() <= self.threads(),
            "{} parts for a team of {} threads",
            parts.len(),
            self.threads()
        );
        if parts.len() <= 1 {
            return parts.into_iter().map(f).collect();
        }
        let slots: Vec<Mutex<(Option<P>, Option<R>)>> = parts
            .into_iter()
            .map(|p| Mutex::new((Some(p), None)))
            .collect();
        self.run(&|t: usize| {
            let Some(slot) = slots.get(t) else { return };
            let part = slot.lock().unwrap_or_else(|e| e.into_inner()).0.take();
            if let Some(part) = part {
                let result = f(part);
                slot.lock().unwrap_or_else(|e| e.into_inner()).1 = Some(result);
            }
        });
        slots
            .into_iter()
            .map(|slot| {
                slot.into_inner()
                    .unwrap_or_else(|e| e.into_inner())
                    .1
                    .expect("every part ran")
            })
            .collect()
    }

    /// Unpark the helpers that parked: after `epoch` grew, a helper that is
    /// not marked parked is spinning and will see it.
    fn wake_parked(&self) {
        for ((thread, _), parked) in self.helpers.iter().zip(&self.shared.parked) {
            if parked.swap(false, Ordering::SeqCst) {
                thread.unpark();
            }
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.epoch.fetch_add(1, Ordering::SeqCst);
        self.wake_parked();
        for (_, handle) in self.helpers.drain(..) {
            let _ = handle.join();
        }
    }
}

/// Spins (then yields) until no helper is still in the current pass; on
/// drop, so that it also runs when the leader's share unwinds.
struct WaitForHelpers<'a>(&'a Shared);

impl Drop for WaitForHelpers<'_> {
    fn drop(&mut self) {
        let start = Instant::now();
        let mut spins = 0u32;
        while self.0.pending.load(Ordering::Acquire) != 0 {
            spins += 1;
            if spins.is_multiple_of(SPINS_PER_CLOCK_READ) && start.elapsed() > SPIN_BEFORE_YIELDING
            {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// A helper's life: wait for a pass (spinning, then parked), run its
/// share, report, until the team stops.
fn helper_loop(shared: &Shared, h: usize) {
    let mut seen = 0u64;
    loop {
        seen = wait_for_pass(shared, h, seen);
        if shared.stop.load(Ordering::SeqCst) {
            return;
        }
        // SAFETY: the leader wrote `job` before growing `epoch` (SeqCst,
        // read above with SeqCst or Acquire) and keeps it valid until
        // `pending` reaches 0, which this helper's decrement below is part of.
        let job = unsafe { *shared.job.get() };
        let outcome = catch_unwind(AssertUnwindSafe(|| unsafe { (job.call)(job.data, h + 1) }));
        if outcome.is_err() {
            shared.panicked.store(true, Ordering::Relaxed);
        }
        shared.pending.fetch_sub(1, Ordering::Release);
    }
}

/// Wait until `epoch` differs from `seen` and return it: spin for
/// [`SPIN_BEFORE_PARKING`], then park until the leader unparks.
fn wait_for_pass(shared: &Shared, h: usize, seen: u64) -> u64 {
    let mut start = Instant::now();
    let mut spins = 0u32;
    loop {
        let epoch = shared.epoch.load(Ordering::Acquire);
        if epoch != seen {
            return epoch;
        }
        spins += 1;
        if !spins.is_multiple_of(SPINS_PER_CLOCK_READ) || start.elapsed() < SPIN_BEFORE_PARKING {
            std::hint::spin_loop();
            continue;
        }
        // Mark parked, then look once more: either the leader's `epoch`
        // increment comes before this mark in the SeqCst order, and the
        // load below sees it, or the leader's swap of the mark comes after
        // it, and the leader unparks this thread (an unpark before `park`
        // makes `park` return at once).
        shared.parked[h].store(true, Ordering::SeqCst);
        if shared.epoch.load(Ordering::SeqCst) == seen {
            std::thread::park();
        }
        shared.parked[h].store(false, Ordering::SeqCst);
        start = Instant::now();
    }
}

/// `v` cut at `bounds` (ascending, from 0 to `v.len()`): the parts
/// `v[bounds[t]..bounds[t + 1]]`.
pub fn split_mut<'a, T>(mut v: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    check_bounds(v.len(), bounds);
    let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (part, rest) = v.split_at_mut(w[1] - w[0]);
        parts.push(part);
        v = rest;
    }
    parts
}

/// `v` cut at `bounds`, as [`split_mut`].
pub fn split<'a, T>(v: &'a [T], bounds: &[usize]) -> Vec<&'a [T]> {
    check_bounds(v.len(), bounds);
    bounds.windows(2).map(|w| &v[w[0]..w[1]]).collect()
}

/// Panics unless `bounds` cut all of `n` items: a share left out would be
/// a pass that silently skips items.
fn check_bounds(n: usize, bounds: &[usize]) {
    assert!(
        bounds.first() == Some(&0) && bounds.last() == Some(&n),
        "shares {bounds:?} do not cover the {n} items of the pass"
    );
}

/// Bounds that cut `n` items into at most `parts` contiguous shares of
/// about equal total `weight` (`weight(k)` of item k), with at least
/// `min_weight` in each share: fewer shares when there is little work, one
/// (`[0, n]`) below `2 min_weight`. Returns `[0, …, n]`.
pub fn balanced_bounds(
    n: usize,
    parts: usize,
    min_weight: u64,
    weight: impl Fn(usize) -> u64,
) -> Vec<usize> {
    let total: u64 = (0..n).map(&weight).sum();
    let parts = (parts as u64).min(total / min_weight.max(1)).max(1) as usize;
    if parts == 1 {
        return vec![0, n];
    }
    let mut bounds = Vec::with_capacity(parts + 1);
    bounds.push(0);
    let mut sum = 0u64;
    for k in 0..n {
        // Cut before item k once the items so far carry the next share.
        let share = bounds.len() as u64;
        if bounds.len() < parts && sum * parts as u64 >= share * total {
            bounds.push(k);
        }
        sum += weight(k);
    }
    bounds.push(n);
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_thread_runs_its_share_once_per_pass() {
        let team = Team::new(3).unwrap();
        let counts: Vec<AtomicUsize> = (0..3).map(|_| AtomicUsize::new(0)).collect();
        for _ in 0..1000 {
            team.run(&|t: usize| {
                counts[t].fetch_add(1, Ordering::Relaxed);
            });
        }
        for c in &counts {
            assert_eq!(c.load(Ordering::Relaxed), 1000);
        }
    }

    #[test]
    fn parked_helpers_wake_for_the_next_pass() {
        let team = Team::new(2).unwrap();
        for _ in 0..5 {
            // Longer than the spin: the helper parks between passes.
            std::thread::sleep(SPIN_BEFORE_PARKING * 5);
            let r = team.map_parts(vec![1u64, 2], |x| x * 10);
            assert_eq!(r, vec![10, 20]);
        }
    }

    #[test]
    fn parts_write_their_own_slices_in_order() {
        let team = Team::new(2).unwrap();
        let mut v = vec![0usize; 10];
        let bounds = [0, 4, 10];
        let sums = team.map_parts(split_mut(&mut v, &bounds), |part| {
            part.iter_mut().for_each(|x| *x += 1);
            part.len()
        });
        assert_eq!(sums, vec![4, 6]);
        assert!(v.iter().all(|&x| x == 1));
    }

    #[test]
    fn a_panicking_share_is_raised_in_the_leader_and_the_team_goes_on() {
        let team = Team::new(2).unwrap();
        let caught = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|t: usize| {
                if t == 1 {
                    panic!("share of thread 1");
                }
            })
        }));
        assert!(caught.is_err());
        assert_eq!(team.map_parts(vec![3, 4], |x| x + 1), vec![4, 5]);
    }

    #[test]
    fn balanced_bounds_share_the_weight() {
        // Weight only in the second half: the cut moves into it.
        let b = balanced_bounds(100, 2, 1, |k| u64::from(k >= 50));
        assert_eq!(b.len(), 3);
        assert_eq!(b[0], 0);
        assert_eq!(b[2], 100);
        assert_eq!(b[1], 75);
        // Uniform weight: equal halves.
        assert_eq!(balanced_bounds(100, 2, 1, |_| 1), vec![0, 50, 100]);
        // Too little work for two shares of 64.
        assert_eq!(balanced_bounds(100, 2, 64, |_| 1), vec![0, 100]);
        assert_eq!(balanced_bounds(128, 2, 64, |_| 1), vec![0, 64, 128]);
        // No work at all, or no items: one share.
        assert_eq!(balanced_bounds(10, 2, 1, |_| 0), vec![0, 10]);
        assert_eq!(balanced_bounds(0, 2, 1, |_| 1), vec![0, 0]);
        // Three shares of a ramp: ascending, each with about a third.
        let b = balanced_bounds(1000, 3, 1, |k| k as u64);
        let third = |a: usize, b: usize| (a..b).sum::<usize>() as f64 / 499_500.0;
        assert!(
            b.windows(2)
                .all(|w| (third(w[0], w[1]) - 1.0 / 3.0).abs() < 0.01),
            "{b:?}"
        );
    }
}
