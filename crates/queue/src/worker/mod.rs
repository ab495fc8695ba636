//! The worker pool: claims runs from the store, executes each as a child
//! process of this binary (`campaign run …`, so a crash kills one attempt,
//! not the worker), heartbeats their leases, records outcomes, and on
//! SIGINT/SIGTERM/SIGUSR1 (Slurm's time-limit warning) lets the children
//! checkpoint and hands their runs back. With a deadline (the end of a
//! Slurm allocation) it stops claiming once a run would not fit.

mod child;
mod claim;
mod heartbeat;
mod lines;
mod live;
mod outage;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use tokio::process::Child;
use tokio::signal::unix::{SignalKind, signal};

use super::store::{ClaimedRun, Store, StoreError, WorkerIdentity};
use child::{reap, terminate};
use claim::{fill, time_for_another_run};
use granular_physics::run::progress::RunProgress;
use heartbeat::{PROGRESS_EVERY, heartbeat, report_progress};
use live::Live;
use outage::{Outage, poisoned};

use crate::layout::checked_run_dir;
pub use outage::is_transient;

/// How a worker behaves.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Runs executed at once.
    pub jobs: usize,
    /// Threads per run; `None` takes the campaign's `threads_per_run`.
    pub threads_per_run: Option<usize>,
    /// Stop when no run is queued or running (instead of waiting for more).
    pub exit_when_empty: bool,
    /// Only work on this campaign.
    pub campaign: Option<String>,
    /// Where run directories go: `runs_dir/<campaign>/<run key prefix>`.
    pub runs_dir: PathBuf,
    /// Lease length [ms]; heartbeats renew it every `lease_ms / 4`.
    pub lease_ms: i64,
    /// First retry delay [ms], doubled per failed attempt.
    pub backoff_base_ms: i64,
    /// Wall time between a run's checkpoints [s].
    pub checkpoint_every_s: f64,
    /// The `campaign` binary to run children with.
    pub binary: PathBuf,
    /// Print a line per started and finished run.
    pub verbose: bool,
    /// Unix ms after which no run may still be going (the end of a batch
    /// allocation, less the warning time): no run is claimed once the
    /// median finished run would not end before it.
    pub deadline_ms: Option<i64>,
    /// How long the database may fail (connection lost, server down, disk
    /// full) before the worker gives up; children keep running meanwhile.
    pub db_outage: Duration,
}

impl WorkerConfig {
    /// Defaults: one run per two cores, 60 s leases, 10 s first backoff,
    /// checkpoints every 2 minutes.
    pub fn new(runs_dir: PathBuf, binary: PathBuf) -> Self {
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2);
        WorkerConfig {
            jobs: (cores / 2).max(1),
            threads_per_run: None,
            exit_when_empty: false,
            campaign: None,
            runs_dir,
            lease_ms: 60_000,
            backoff_base_ms: 10_000,
            checkpoint_every_s: 120.0,
            binary,
            verbose: true,
            deadline_ms: None,
            db_outage: Duration::from_secs(300),
        }
    }
}

/// What a worker did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorkerSummary {
    pub done: usize,
    pub failed: usize,
    pub interrupted: usize,
    pub lost: usize,
}

struct Active {
    claim: ClaimedRun,
    child: Child,
    dir: PathBuf,
    lease_lost: bool,
    /// When the child was started.
    started: std::time::SystemTime,
    /// The progress last written to the store.
    /// The progress last stored (none yet: `None`).
    reported: Option<RunProgress>,
}

/// Work until stopped (signal) or, with `exit_when_empty`, until nothing is
/// left to do. Database errors that may pass (connection lost, server
/// restarting, disk full, busy) do not stop it: it retries with capped,
/// jittered exponential backoff while its children keep running, and gives
/// up only after `db_outage` without one successful round
/// ([`StoreError::Outage`]).
pub async fn run_worker(store: &Store, config: &WorkerConfig) -> Result<WorkerSummary, StoreError> {
    let identity = identity();
    let mut w = Loop {
        sigterm: signal(SignalKind::terminate()).ok(),
        sigint: signal(SignalKind::interrupt()).ok(),
        sigusr1: signal(SignalKind::user_defined1()).ok(),
        active: Vec::new(),
        summary: WorkerSummary::default(),
        stopping: false,
        out_of_time: false,
        registered: false,
        last_heartbeat: Instant::now(),
        last_progress: Instant::now(),
        // The rates stand in for a run's own until it has one; a database
        // that cannot give them leaves the calibration and built-in ones.
        live: Live::new(
            config.verbose,
            store.rates().await.unwrap_or_else(|_| super::rates::Rates {
                calibration: super::calibration::load(Some(store.location()), &this_host()),
                host: this_host(),
                ..super::rates::Rates::built_in()
            }),
        ),
    };
    let mut outage = Outage::new(config.db_outage);
    loop {
        let round_started = Instant::now();
        match w.round(store, config, &identity).await {
            Ok(done) => {
                outage.over();
                if done {
                    break;
                }
            }
            Err(e) if is_transient(&e) => {
                let delay = outage.next_delay(store, &e, w.active.len(), round_started)?;
                // A SQLite connection can be left inside a transaction whose
                // rollback failed (full disk): start from fresh connections.
                // (PostgreSQL's pool tests its connections itself.)
                if store.location().backend() == super::store::Backend::Sqlite || poisoned(&e) {
                    let _ = store.reconnect().await;
                }
                tokio::select! {
                    _ = tokio::time::sleep(delay) => {}
                    _ = recv(&mut w.sigterm) => w.stopping = true,
                    _ = recv(&mut w.sigint) => w.stopping = true,
                    _ = recv(&mut w.sigusr1) => w.stopping = true,
                }
                if w.stopping {
                    for a in &w.active {
                        terminate(&a.child);
                    }
                }
            }
            Err(e) => {
                w.live.clear();
                return Err(e);
            }
        }
    }
    w.live.clear();
    // Best effort: a worker row left open only looks like a silent worker.
    let _ = store.worker_stopped(&identity).await;
    Ok(w.summary)
}

/// The worker's state between rounds.
struct Loop {
    sigterm: Option<tokio::signal::unix::Signal>,
    sigint: Option<tokio::signal::unix::Signal>,
    sigusr1: Option<tokio::signal::unix::Signal>,
    active: Vec<Active>,
    summary: WorkerSummary,
    stopping: bool,
    out_of_time: bool,
    registered: bool,
    last_heartbeat: Instant,
    last_progress: Instant,
    /// The live lines on a terminal.
    live: Live,
}

impl Loop {
    /// One round: claim, wait 200 ms (or a signal), reap, heartbeat.
    /// `Ok(true)`: nothing more to do. A database error leaves the state
    /// consistent (a finished child stays active until its outcome is
    /// stored), so the round can simply be tried again.
    async fn round(
        &mut self,
        store: &Store,
        config: &WorkerConfig,
        identity: &WorkerIdentity,
    ) -> Result<bool, StoreError> {
        if !self.registered {
            store.worker_heartbeat(identity, config.jobs).await?;
            self.registered = true;
        }
        // The deadline is judged only when a slot is free to claim into.
        if !self.stopping && !self.out_of_time && self.active.len() < config.jobs {
            self.out_of_time = !time_for_another_run(store, config).await?;
            if !self.out_of_time {
                fill(store, config, identity, &mut self.active).await?;
            }
        }
        if self.active.is_empty() {
            if self.stopping || self.out_of_time {
                return Ok(true);
            }
            if config.exit_when_empty && !store.has_pending(config.campaign.as_deref()).await? {
                return Ok(true);
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = recv(&mut self.sigterm) => self.stopping = true,
            _ = recv(&mut self.sigint) => self.stopping = true,
            _ = recv(&mut self.sigusr1) => {
                eprintln!("time-limit warning (SIGUSR1): checkpointing the runs and handing them back");
                self.stopping = true;
            }
        }
        if self.stopping {
            for a in &self.active {
                terminate(&a.child);
            }
        }
        reap(store, config, &mut self.active, &mut self.summary).await?;
        let heartbeat_every = Duration::from_millis((config.lease_ms / 4).max(100) as u64);
        if self.last_heartbeat.elapsed() >= heartbeat_every {
            heartbeat(store, config, identity, &mut self.active).await?;
            self.last_heartbeat = Instant::now();
            self.last_progress = Instant::now();
        } else if self.last_progress.elapsed() >= PROGRESS_EVERY {
            report_progress(store, config, &mut self.active).await?;
            self.last_progress = Instant::now();
            self.live
                .update(store, &self.active, config.campaign.as_deref())
                .await;
        }
        Ok(false)
    }
}

async fn recv(s: &mut Option<tokio::signal::unix::Signal>) {
    match s {
        Some(s) => {
            s.recv().await;
        }
        None => std::future::pending::<()>().await,
    }
}

/// This worker: host (the Slurm node name under Slurm), pid, and the Slurm
/// array task it is, from the environment Slurm gives a batch job.
fn identity() -> WorkerIdentity {
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    let host = this_host();
    let slurm_job = match (env("SLURM_ARRAY_JOB_ID"), env("SLURM_ARRAY_TASK_ID")) {
        (Some(job), Some(task)) => Some(format!("{job}_{task}")),
        _ => env("SLURM_JOB_ID"),
    };
    WorkerIdentity {
        id: format!(
            "{host}-{}-{}",
            std::process::id(),
            &uuid::Uuid::new_v4().to_string()[..8]
        ),
        host,
        pid: std::process::id(),
        slurm_job,
    }
}

/// This host as workers record it: the Slurm node name under Slurm, else
/// the host name.
pub fn this_host() -> String {
    std::env::var("SLURMD_NODENAME")
        .ok()
        .filter(|v| !v.is_empty())
        .unwrap_or_else(hostname)
}

fn hostname() -> String {
    hostname::get()
        .map(|h| h.to_string_lossy().to_string())
        .unwrap_or_else(|_| "unknown-host".into())
}
