//! The worker pool: claims runs from the store, executes each as a child
//! process of this binary (`campaign run …`, so a crash kills one attempt,
//! not the worker), heartbeats their leases, records outcomes, and on
//! SIGINT/SIGTERM/SIGUSR1 (Slurm's time-limit warning) lets the children
//! checkpoint and hands their runs back. With a deadline (the end of a
//! Slurm allocation) it stops claiming once a run would not fit.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use tokio::process::{Child, Command};
use tokio::signal::unix::{SignalKind, signal};

use super::queue::Outcome;
use super::store::{ClaimedRun, RunProgress, Store, StoreError, WorkerIdentity};

/// Exit status of `campaign run` after a signal-triggered checkpoint.
const EXIT_INTERRUPTED: i32 = 75;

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
}

/// The run directory of a claimed run.
pub fn run_dir(runs_dir: &Path, campaign: &str, run_key: &str) -> PathBuf {
    runs_dir
        .join(campaign)
        .join(&run_key[..run_key.len().min(16)])
}

/// Work until stopped (signal) or, with `exit_when_empty`, until nothing is
/// left to do.
pub async fn run_worker(store: &Store, config: &WorkerConfig) -> Result<WorkerSummary, StoreError> {
    let identity = identity();
    store.worker_heartbeat(&identity, config.jobs).await?;
    let mut sigterm = signal(SignalKind::terminate()).ok();
    let mut sigint = signal(SignalKind::interrupt()).ok();
    let mut sigusr1 = signal(SignalKind::user_defined1()).ok();
    let mut active: Vec<Active> = Vec::new();
    let mut summary = WorkerSummary::default();
    let mut stopping = false;
    let mut out_of_time = false;
    let heartbeat_every = Duration::from_millis((config.lease_ms / 4).max(100) as u64);
    let mut last_heartbeat = Instant::now();
    loop {
        // The deadline is judged only when a slot is free to claim into.
        if !stopping && !out_of_time && active.len() < config.jobs {
            out_of_time = !time_for_another_run(store, config).await?;
            if !out_of_time {
                fill(store, config, &identity, &mut active).await?;
            }
        }
        if active.is_empty() {
            if stopping || out_of_time {
                break;
            }
            if config.exit_when_empty && !store.has_pending(config.campaign.as_deref()).await? {
                break;
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = recv(&mut sigterm) => stopping = true,
            _ = recv(&mut sigint) => stopping = true,
            _ = recv(&mut sigusr1) => {
                eprintln!("time-limit warning (SIGUSR1): checkpointing the runs and handing them back");
                stopping = true;
            }
        }
        if stopping {
            for a in &active {
                terminate(&a.child);
            }
        }
        reap(store, config, &mut active, &mut summary).await?;
        if last_heartbeat.elapsed() >= heartbeat_every {
            heartbeat(store, config, &identity, &mut active).await?;
            last_heartbeat = Instant::now();
        }
    }
    store.worker_stopped(&identity).await?;
    Ok(summary)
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
    let host = env("SLURMD_NODENAME").unwrap_or_else(hostname);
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

fn hostname() -> String {
    hostname::get()
        .map(|h| h.to_string_lossy().to_string())
        .unwrap_or_else(|_| "unknown-host".into())
}

/// Whether a run claimed now would end before the deadline, judged by the
/// median wall time of the finished runs (unknown before the first one
/// finishes: then it is tried). A run that does not fit after all is
/// checkpointed at the time-limit warning and resumed by the next job.
async fn time_for_another_run(store: &Store, config: &WorkerConfig) -> Result<bool, StoreError> {
    let Some(deadline) = config.deadline_ms else {
        return Ok(true);
    };
    let left_s = (deadline - super::store::now_ms()) as f64 / 1000.0;
    let expected = store
        .expected_run_seconds(config.campaign.as_deref())
        .await?;
    let fits = left_s > 0.0 && expected.is_none_or(|e| e < left_s);
    if !fits {
        eprintln!(
            "not claiming more runs: {:.0} s left before the deadline{}",
            left_s.max(0.0),
            expected
                .map(|e| format!(", a run takes about {e:.0} s"))
                .unwrap_or_default()
        );
    }
    Ok(fits)
}

/// Claim runs until `jobs` are active or none is claimable.
async fn fill(
    store: &Store,
    config: &WorkerConfig,
    identity: &WorkerIdentity,
    active: &mut Vec<Active>,
) -> Result<(), StoreError> {
    while active.len() < config.jobs {
        let Some(claim) = store
            .claim(identity, 1, config.lease_ms, config.campaign.as_deref())
            .await?
            .pop()
        else {
            break;
        };
        if claim.attempt > claim.max_attempts {
            // Its last attempt died with its worker: do not start another.
            let error = "the worker running the last attempt disappeared (lease expired)";
            fail_claim(store, config, &claim, error.to_string()).await?;
            continue;
        }
        let dir = run_dir(&config.runs_dir, &claim.campaign, &claim.run_key);
        match spawn_run(config, &claim, &dir) {
            Ok(child) => {
                if config.verbose {
                    eprintln!(
                        "started {} {} Ψ={} seed {} (attempt {}/{})",
                        claim.campaign,
                        claim.spec.domain,
                        claim.spec.psi,
                        claim.spec.seed,
                        claim.attempt,
                        claim.max_attempts
                    );
                }
                active.push(Active {
                    claim,
                    child,
                    dir,
                    lease_lost: false,
                });
            }
            Err(e) => {
                let error = format!("cannot start the run in {}: {e}", dir.display());
                fail_claim(store, config, &claim, error).await?;
            }
        }
    }
    Ok(())
}

/// End a claimed attempt that never started a child as failed.
async fn fail_claim(
    store: &Store,
    config: &WorkerConfig,
    claim: &ClaimedRun,
    error: String,
) -> Result<(), StoreError> {
    store
        .finish(
            claim.id,
            &claim.lease_token,
            &Outcome::Failed(error),
            None,
            config.backoff_base_ms,
        )
        .await?;
    Ok(())
}

/// Write the run's spec into its directory and start `campaign run` on it.
fn spawn_run(config: &WorkerConfig, claim: &ClaimedRun, dir: &Path) -> std::io::Result<Child> {
    std::fs::create_dir_all(dir)?;
    let spec = toml::to_string(&claim.spec.resolved()).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("spec.toml"), spec)?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("run.log"))?;
    let threads = config.threads_per_run.unwrap_or(claim.threads_per_run);
    Command::new(&config.binary)
        .arg("run")
        .arg("--spec")
        .arg(dir.join("spec.toml"))
        .arg("--out")
        .arg(dir)
        .arg("--threads")
        .arg(threads.to_string())
        .arg("--checkpoint-every")
        .arg(config.checkpoint_every_s.to_string())
        .arg("--exit-with-parent")
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(log))
        .kill_on_drop(false)
        .spawn()
}

/// Ask a child to checkpoint and stop.
fn terminate(child: &Child) {
    if let Some(pid) = child.id() {
        // `kill` is the portable way to send SIGTERM without unsafe code.
        let _ = std::process::Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status();
    }
}

/// Record the outcome of every child that has exited.
async fn reap(
    store: &Store,
    config: &WorkerConfig,
    active: &mut Vec<Active>,
    summary: &mut WorkerSummary,
) -> Result<(), StoreError> {
    let mut k = 0;
    while k < active.len() {
        let status = match active[k].child.try_wait() {
            Ok(Some(status)) => status,
            Ok(None) => {
                k += 1;
                continue;
            }
            Err(e) => {
                tracing::warn!("cannot wait for a run: {e}");
                k += 1;
                continue;
            }
        };
        let a = active.swap_remove(k);
        let outcome = outcome_of(status, &a.dir);
        let result = match &outcome {
            Outcome::Done => read_result(&a.dir),
            _ => None,
        };
        let outcome = match (&outcome, &result) {
            (Outcome::Done, None) => Outcome::Failed(format!(
                "the run exited 0 but {} is unreadable",
                a.dir.join("result.json").display()
            )),
            _ => outcome,
        };
        let kept = store
            .finish(
                a.claim.id,
                &a.claim.lease_token,
                &outcome,
                result.as_ref(),
                config.backoff_base_ms,
            )
            .await?;
        match (&outcome, kept && !a.lease_lost) {
            (_, false) => summary.lost += 1,
            (Outcome::Done, true) => summary.done += 1,
            (Outcome::Interrupted, true) => summary.interrupted += 1,
            (Outcome::Failed(_), true) => summary.failed += 1,
        }
        if config.verbose {
            eprintln!(
                "{} {} {} Ψ={} seed {}",
                if kept { outcome.name() } else { "lease lost:" },
                a.claim.campaign,
                a.claim.spec.domain,
                a.claim.spec.psi,
                a.claim.spec.seed
            );
        }
    }
    Ok(())
}

fn outcome_of(status: std::process::ExitStatus, dir: &Path) -> Outcome {
    match status.code() {
        Some(0) => Outcome::Done,
        Some(EXIT_INTERRUPTED) => Outcome::Interrupted,
        code => {
            let tail = log_tail(&dir.join("run.log"));
            let how = match code {
                Some(c) => format!("exit status {c}"),
                None => "killed by a signal".to_string(),
            };
            Outcome::Failed(if tail.is_empty() {
                how
            } else {
                format!("{how}: {tail}")
            })
        }
    }
}

/// Last error line of a run's log.
fn log_tail(path: &Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_default()
}

fn read_result(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("result.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Renew every lease and record progress; a lost lease stops its child.
async fn heartbeat(
    store: &Store,
    config: &WorkerConfig,
    identity: &WorkerIdentity,
    active: &mut [Active],
) -> Result<(), StoreError> {
    store.worker_heartbeat(identity, config.jobs).await?;
    for a in active.iter_mut().filter(|a| !a.lease_lost) {
        let progress = read_progress(&a.dir);
        if !store
            .heartbeat(a.claim.id, &a.claim.lease_token, config.lease_ms, &progress)
            .await?
        {
            a.lease_lost = true;
            terminate(&a.child);
        }
    }
    Ok(())
}

fn read_progress(dir: &Path) -> RunProgress {
    let value: Option<serde_json::Value> = std::fs::read_to_string(dir.join("progress.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    match value {
        Some(v) => RunProgress {
            phase: v.get("phase").and_then(|p| p.as_str()).map(str::to_string),
            fraction: v.get("fraction").and_then(|f| f.as_f64()),
            sim_time_s: v.get("sim_time_s").and_then(|f| f.as_f64()),
        },
        None => RunProgress::default(),
    }
}
