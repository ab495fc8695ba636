//! What two threads gain on one pass of independent items, with rayon's
//! fork–join (as the DEM step's passes use it) and with a team of two
//! threads that spin between passes on fixed halves (as OpenMP's active
//! wait does): `cargo run --release -p granular-bench --example fork_join_cost`.
//!
//! Each pass updates 2,000 numbers (a 2,000-particle scene), each by a
//! dependent chain of `work` multiply–adds (20, 200, 2,000: passes of about
//! 0.04, 0.6 and 7 ms on one thread, the range of the DEM step's passes).
//! Prints the time per pass sequentially, with rayon on two threads and
//! with the spinning team, and the speed-ups (docs/performance.md, "What is
//! left").

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

/// Items of a pass.
const ITEMS: usize = 2000;

/// One item's work: a dependent chain of `work` multiply–adds.
fn item(x: &mut f64, work: usize) {
    let mut y = *x;
    for k in 0..work {
        y = y * 0.999 + k as f64;
    }
    *x = y;
}

/// Microseconds per pass, `passes` passes one after another on one thread.
fn sequential(v: &mut [f64], passes: usize, work: usize) -> f64 {
    let t = Instant::now();
    for _ in 0..passes {
        v.iter_mut().for_each(|x| item(x, work));
    }
    t.elapsed().as_secs_f64() / passes as f64 * 1e6
}

/// Microseconds per pass with rayon on `pool` (64 items per task at
/// least, as the DEM passes).
fn rayon_passes(pool: &rayon::ThreadPool, v: &mut [f64], passes: usize, work: usize) -> f64 {
    pool.install(|| {
        let t = Instant::now();
        for _ in 0..passes {
            v.par_iter_mut()
                .with_min_len(64)
                .for_each(|x| item(x, work));
        }
        t.elapsed().as_secs_f64() / passes as f64 * 1e6
    })
}

/// Microseconds per pass with two threads, each on its fixed half,
/// spinning on a pass counter in between instead of sleeping.
fn spinning_team(v: &mut [f64], passes: usize, work: usize) -> f64 {
    let started = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let (first, second) = v.split_at_mut(v.len() / 2);
    let t = Instant::now();
    std::thread::scope(|s| {
        s.spawn(|| {
            for pass in 1..=passes {
                while started.load(Ordering::Acquire) < pass {
                    std::hint::spin_loop();
                }
                second.iter_mut().for_each(|x| item(x, work));
                finished.fetch_add(1, Ordering::Release);
            }
        });
        for pass in 1..=passes {
            started.store(pass, Ordering::Release);
            first.iter_mut().for_each(|x| item(x, work));
            while finished.load(Ordering::Acquire) < pass {
                std::hint::spin_loop();
            }
        }
    });
    t.elapsed().as_secs_f64() / passes as f64 * 1e6
}

fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a pool of two threads");
    let mut v = vec![0.0f64; ITEMS];
    for work in [20usize, 200, 2000] {
        let passes = (4_000_000 / work).min(20_000);
        let one = sequential(&mut v, passes / 4, work);
        let rayon = rayon_passes(&pool, &mut v, passes, work);
        let team = spinning_team(&mut v, passes, work);
        println!(
            "work {work:4}: one thread {one:8.1} us, rayon on 2 {rayon:8.1} us ({:.2}x), spinning team of 2 {team:8.1} us ({:.2}x)",
            one / rayon,
            one / team
        );
    }
    // Keep the results alive so that no pass is optimised away.
    println!("checksum {}", v.iter().sum::<f64>());
}
