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

use super::guard;
use super::queue::Outcome;
use super::store::{ClaimedRun, Store, StoreError, WorkerIdentity};
use crate::run::dir::RunDir;
use crate::run::progress::RunProgress;
use crate::run::result::RunResult;

use crate::run::execute::EXIT_INTERRUPTED;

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

/// The run directory of a claimed run. A campaign name or run key that
/// could leave `runs_dir` (a database written by an older build, or by
/// hand) is replaced by a hash of it, so the path stays inside; workers
/// refuse such runs ([`checked_run_dir`]).
pub fn run_dir(runs_dir: &Path, campaign: &str, run_key: &str) -> PathBuf {
    let safe = |s: &str, ok: bool| {
        if ok {
            s.to_string()
        } else {
            let h = crate::dem::checkpoint::spec_hash(s.as_bytes());
            format!("invalid-{}", &crate::dem::checkpoint::hex(&h)[..16])
        }
    };
    let campaign = safe(campaign, guard::check_name(campaign).is_ok());
    let key = safe(run_key, guard::check_run_key(run_key).is_ok());
    runs_dir.join(campaign).join(&key[..key.len().min(16)])
}

/// The run directory, or why the run's campaign name or key cannot name
/// one.
pub fn checked_run_dir(runs_dir: &Path, campaign: &str, run_key: &str) -> Result<PathBuf, String> {
    let campaign_dir = guard::child_of(runs_dir, campaign)?;
    guard::check_run_key(run_key)?;
    Ok(campaign_dir.join(&run_key[..run_key.len().min(16)]))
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
            Err(e) => return Err(e),
        }
    }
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
        }
        Ok(false)
    }
}

/// Whether a store error may pass by itself: the connection was lost or
/// refused, the server is shutting down or starting, the disk is full, the
/// database is busy. Errors of the data or the schema are not.
pub fn is_transient(e: &StoreError) -> bool {
    match e {
        StoreError::Sql { source, .. } | StoreError::Unreachable { source, .. } => {
            transient_sqlx(source)
        }
        _ => false,
    }
}

/// A connection left in a state where it cannot start a transaction.
fn poisoned(e: &StoreError) -> bool {
    matches!(
        e,
        StoreError::Sql {
            source: sqlx::Error::InvalidSavePointStatement | sqlx::Error::BeginFailed,
            ..
        }
    )
}

fn transient_sqlx(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::InvalidSavePointStatement | sqlx::Error::BeginFailed => true,
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::Protocol(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => d.code().is_some_and(|c| transient_code(&c)),
        _ => false,
    }
}

/// PostgreSQL SQLSTATEs and SQLite result codes of passing trouble.
fn transient_code(code: &str) -> bool {
    // A SQLSTATE has five characters (often all digits); SQLite's codes
    // have at most four digits.
    if code.len() != 5
        && let Ok(n) = code.parse::<i64>()
    {
        // SQLite: BUSY, LOCKED, IOERR, FULL, CANTOPEN, PROTOCOL (extended
        // codes carry the primary one in their low byte).
        return matches!(n & 0xff, 5 | 6 | 10 | 13 | 14 | 15);
    }
    // PostgreSQL: connection exceptions, insufficient resources (disk full,
    // too many connections), system errors, operator intervention (admin
    // shutdown, crash shutdown, cannot connect now), serialization failures
    // and deadlocks, a database not accepting connections, lock timeouts.
    ["08", "53", "58", "57P", "40001", "40P01", "55000", "55P03"]
        .iter()
        .any(|p| code.starts_with(p))
}

/// How long the database has been failing, and the next retry delay.
struct Outage {
    limit: Duration,
    since: Option<Instant>,
    delay: Duration,
    tries: u32,
}

impl Outage {
    const FIRST: Duration = Duration::from_millis(250);
    const CAP: Duration = Duration::from_secs(10);

    fn new(limit: Duration) -> Self {
        Outage {
            limit,
            since: None,
            delay: Self::FIRST,
            tries: 0,
        }
    }

    /// A round succeeded.
    fn over(&mut self) {
        if let Some(since) = self.since.take() {
            eprintln!(
                "the database answers again after {:.1} s ({} retries); carrying on",
                since.elapsed().as_secs_f64(),
                self.tries
            );
        }
        self.delay = Self::FIRST;
        self.tries = 0;
    }

    /// A round failed with a transient error: how long to wait before the
    /// next, or the error that ends the worker once the outage has lasted
    /// longer than the limit.
    fn next_delay(
        &mut self,
        store: &Store,
        e: &StoreError,
        running: usize,
        round_started: Instant,
    ) -> Result<Duration, StoreError> {
        // The outage began when the failing round did (a PostgreSQL pool
        // waits up to 10 s for a connection before it says so).
        let since = *self.since.get_or_insert(round_started);
        let error = guard::cut(&error_chain(e), 300);
        if since.elapsed() > self.limit {
            return Err(StoreError::Outage {
                db: store.location().clone(),
                seconds: since.elapsed().as_secs_f64(),
                running,
                last: error,
            });
        }
        // Full jitter in [delay/2, delay], doubling up to the cap.
        let jittered = self.delay.mul_f64(0.5 + 0.5 * rand::random::<f64>());
        if self.tries == 0 || self.tries.is_power_of_two() {
            eprintln!(
                "database error ({error}): retrying in {:.1} s, {running} runs keep going (outage {:.0} s of at most {:.0} s, --db-outage-seconds)",
                jittered.as_secs_f64(),
                since.elapsed().as_secs_f64(),
                self.limit.as_secs_f64()
            );
        }
        self.tries += 1;
        self.delay = (self.delay * 2).min(Self::CAP);
        Ok(jittered)
    }
}

/// An error with its causes, each once.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !msg.contains(&t) {
            msg.push_str(": ");
            msg.push_str(&t);
        }
        cause = c.source();
    }
    msg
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
        if claim.worker_deaths > claim.max_worker_deaths {
            // Its workers keep dying while they run it (out of memory, a
            // node it crashes): stop handing it out.
            let error = format!(
                "{} workers died (lease expired) while running it, more than max_worker_deaths = {}: look at its run.log and the nodes' logs, then campaign retry",
                claim.worker_deaths, claim.max_worker_deaths
            );
            eprintln!("{}: {error}", claim.run_key);
            store.give_up(claim.id, &claim.lease_token, &error).await?;
            continue;
        }
        if claim.attempt > claim.max_attempts {
            let error = "no attempt left (max_attempts)";
            fail_claim(store, config, &claim, error.to_string()).await?;
            continue;
        }
        let dir = match checked_run_dir(&config.runs_dir, &claim.campaign, &claim.run_key) {
            Ok(dir) => dir,
            Err(e) => {
                fail_claim(store, config, &claim, format!("not started: {e}")).await?;
                continue;
            }
        };
        prepare_checkpoint(&claim, &dir);
        let started = std::time::SystemTime::now();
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
                let (id, token, fresh) = (claim.id, claim.lease_token.clone(), claim.fresh);
                active.push(Active {
                    claim,
                    child,
                    dir,
                    lease_lost: false,
                    started,
                    reported: None,
                });
                if fresh {
                    store.fresh_started(id, &token).await?;
                }
            }
            Err(e) => {
                let error = format!("cannot start the run in {}: {e}", dir.display());
                fail_claim(store, config, &claim, error).await?;
            }
        }
    }
    Ok(())
}

/// Before a run starts: a checkpoint that fails verification (not a
/// checkpoint, another format version, corrupt, another spec) or one a
/// `retry --fresh` asked to drop is moved aside, kept for inspection and
/// named in the run's log, so the run starts fresh instead of failing
/// every attempt. One that cannot be read at all is left to the run, which
/// reports why.
fn prepare_checkpoint(claim: &ClaimedRun, dir: &Path) {
    use crate::dem::checkpoint::{CheckpointError, read_checkpoint, spec_hash};
    let path = RunDir::new(dir).checkpoint();
    if !path.exists() {
        return;
    }
    let why = if claim.fresh {
        "campaign retry --fresh asked to start over".to_string()
    } else {
        let hash = spec_hash(&claim.spec.canonical_json());
        match read_checkpoint::<crate::run::protocol::RunCheckpoint>(&path, &hash) {
            Ok(_) | Err(CheckpointError::Io { .. }) => return,
            Err(e) => format!("it failed verification: {e}"),
        }
    };
    let aside = dir.join(format!(
        "checkpoint.bin.rejected-{}",
        super::store::now_ms()
    ));
    let line = match std::fs::rename(&path, &aside) {
        Ok(()) => format!(
            "worker: checkpoint {} moved to {} ({}); the run starts fresh",
            path.display(),
            aside.display(),
            guard::cut(&why, 400)
        ),
        Err(e) => format!(
            "worker: checkpoint {} should be moved aside ({}) but cannot be: {e}",
            path.display(),
            guard::cut(&why, 400)
        ),
    };
    eprintln!("{line}");
    if let Ok(mut log) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())
    {
        use std::io::Write;
        let _ = writeln!(log, "{line}");
    }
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
    std::fs::write(RunDir::new(dir).spec(), spec)?;
    // An earlier attempt's progress is not this one's.
    let _ = std::fs::remove_file(RunDir::new(dir).progress());
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())?;
    let threads = config.threads_per_run.unwrap_or(claim.threads_per_run);
    // Where each attempt begins in the log. Best effort: a log that cannot
    // be written (full disk) must not keep the run from starting.
    {
        use std::io::Write;
        let _ = writeln!(
            log,
            "{ATTEMPT_LINE}{}/{} of {} {} Ψ={} seed {} started {} on {} ({} thread{})",
            claim.attempt,
            claim.max_attempts,
            claim.campaign,
            claim.spec.domain,
            claim.spec.psi,
            claim.spec.seed,
            super::display::utc(super::store::now_ms()),
            hostname(),
            threads,
            if threads == 1 { "" } else { "s" }
        );
    }
    Command::new(&config.binary)
        .arg("run")
        .arg("--spec")
        .arg(RunDir::new(dir).spec())
        .arg("--out")
        .arg(dir)
        .arg("--threads")
        .arg(threads.to_string())
        .arg("--checkpoint-every")
        .arg(config.checkpoint_every_s.to_string())
        .arg("--exit-with-parent")
        // Info: the run's progress lines (phase, %, simulated time, top
        // force, every 10 s and at each phase) go into run.log.
        .env("RUST_LOG", "info")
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
        let a = &active[k];
        let outcome = outcome_of(status, &a.dir);
        let result = match &outcome {
            Outcome::Done => read_result(&a.dir),
            // A complete result written by this attempt counts whatever the
            // exit: a child that cannot write its log (full disk) panics
            // after writing its result.
            Outcome::Failed(_) if wrote_result_since(&a.dir, a.started) => read_result(&a.dir),
            _ => None,
        };
        let outcome = match (&outcome, &result) {
            (Outcome::Done, None) => Outcome::Failed(format!(
                "the run exited 0 but {} is unreadable",
                RunDir::new(&a.dir).result().display()
            )),
            (Outcome::Failed(why), Some(_)) => {
                eprintln!(
                    "{}: the run wrote a complete result.json but then ended badly ({}): its result is kept",
                    a.dir.display(),
                    guard::cut(why, 200)
                );
                Outcome::Done
            }
            _ => outcome,
        };
        // Stored before the child is forgotten: if the database fails
        // here, the next round stores it.
        let kept = store
            .finish(
                a.claim.id,
                &a.claim.lease_token,
                &outcome,
                result.as_ref(),
                config.backoff_base_ms,
            )
            .await?;
        let a = active.swap_remove(k);
        match (&outcome, kept && !a.lease_lost) {
            (_, false) => summary.lost += 1,
            (Outcome::Done, true) => summary.done += 1,
            (Outcome::Interrupted, true) => summary.interrupted += 1,
            (Outcome::Failed(_), true) => summary.failed += 1,
        }
        if config.verbose {
            let wall_s = a.started.elapsed().map(|d| d.as_secs_f64()).unwrap_or(0.0);
            eprintln!(
                "{}",
                finished_line(&a.claim, &outcome, result.as_ref(), kept, wall_s)
            );
        }
    }
    Ok(())
}

/// The worker's line for an ended attempt: `done demo 3d Ψ=0.419 seed 1:
/// 4 min 38 s, k = 0.90 [0.85, 0.94]`, `failed … (attempt 1/2, queued
/// again): ERROR`, `interrupted …: checkpointed after 2 min 01 s, queued
/// again`, `lease lost: …`. `attempt_wall_s` is this attempt's wall time
/// [s]; a done run reports its result's (over all attempts).
fn finished_line(
    claim: &ClaimedRun,
    outcome: &Outcome,
    result: Option<&RunResult>,
    kept: bool,
    attempt_wall_s: f64,
) -> String {
    use super::display::duration;
    let run = format!(
        "{} {} Ψ={} seed {}",
        claim.campaign, claim.spec.domain, claim.spec.psi, claim.spec.seed
    );
    if !kept {
        return format!(
            "lease lost: {run} after {} (cancelled, or another worker has it now)",
            duration(attempt_wall_s)
        );
    }
    match outcome {
        Outcome::Done => match result {
            Some(r) => format!("done {run}: {}, {}", duration(r.wall_time_s), r.k_summary()),
            None => format!("done {run}: {} (this attempt)", duration(attempt_wall_s)),
        },
        Outcome::Interrupted => format!(
            "interrupted {run}: checkpointed after {}, queued again",
            duration(attempt_wall_s)
        ),
        Outcome::Failed(error) => format!(
            "failed {run} (attempt {}/{}, {}) after {}: {}",
            claim.attempt,
            claim.max_attempts,
            if claim.attempt < claim.max_attempts {
                "queued again"
            } else {
                "no attempt left"
            },
            duration(attempt_wall_s),
            guard::cut(error, 300)
        ),
    }
}

fn outcome_of(status: std::process::ExitStatus, dir: &Path) -> Outcome {
    match status.code() {
        Some(0) => Outcome::Done,
        Some(code) if code == i32::from(EXIT_INTERRUPTED) => Outcome::Interrupted,
        code => {
            let tail = log_tail(&RunDir::new(dir).log());
            let how = match code {
                Some(101) => "the run panicked (exit status 101)".to_string(),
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

/// The worker's line that opens each attempt in run.log.
const ATTEMPT_LINE: &str = "worker: attempt ";

/// Why a run's log says its latest attempt failed: the message of a panic,
/// else the last line that is neither Rust's backtrace hint nor a progress
/// (info) line, cut to 500 characters.
fn log_tail(path: &Path) -> String {
    use std::io::{Read, Seek, SeekFrom};
    // Only the end of a long log matters, and no more than that is read (a
    // log that is a device, such as /dev/full, never ends).
    const TAIL: u64 = 64 * 1024;
    let Ok(mut file) = std::fs::File::open(path) else {
        return String::new();
    };
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    if file
        .seek(SeekFrom::Start(len.saturating_sub(TAIL)))
        .is_err()
    {
        return String::new();
    }
    let mut bytes = Vec::new();
    if file.take(TAIL).read_to_end(&mut bytes).is_err() {
        return String::new();
    }
    let text = String::from_utf8_lossy(&bytes);
    let tail = text.trim_start_matches('\0');
    // The latest attempt's lines only.
    let tail = match tail.rfind(&format!("\n{ATTEMPT_LINE}")) {
        Some(i) => &tail[i + 1..],
        None => tail,
    };
    let lines: Vec<&str> = tail
        .lines()
        .map(str::trim_end)
        .filter(|l| !l.trim().is_empty() && !l.starts_with(ATTEMPT_LINE) && !is_info_line(l))
        .collect();
    let panic = lines.iter().rposition(|l| l.contains("panicked at"));
    let line = match panic {
        Some(i) => match lines.get(i + 1) {
            Some(message) if !message.starts_with("note: ") => format!("panic: {message}"),
            _ => lines[i].to_string(),
        },
        None => lines
            .iter()
            .rev()
            .find(|l| !l.starts_with("note: run with `RUST_BACKTRACE"))
            .map(|l| l.to_string())
            .unwrap_or_default(),
    };
    guard::cut(&line, 500)
}

/// A tracing line of level INFO (`2025-03-01T14:05:09.123456Z  INFO …`):
/// progress, not a reason for a failure.
fn is_info_line(line: &str) -> bool {
    let mut words = line.split_whitespace();
    words
        .next()
        .is_some_and(|t| t.ends_with('Z') && t.contains('T'))
        && words.next() == Some("INFO")
}

/// Whether result.json was written since `since` (by this attempt).
fn wrote_result_since(dir: &Path, since: std::time::SystemTime) -> bool {
    std::fs::metadata(RunDir::new(dir).result())
        .and_then(|m| m.modified())
        .is_ok_and(|t| t >= since)
}

/// The run's complete result, if its result.json reads as one.
fn read_result(dir: &Path) -> Option<RunResult> {
    let text = std::fs::read_to_string(RunDir::new(dir).result()).ok()?;
    RunResult::from_json(&text).ok()
}

/// How often the runs' progress.json (written by the runs at most every
/// 2 s) is looked at between heartbeats, and passed on to the store when
/// it changed.
const PROGRESS_EVERY: Duration = Duration::from_secs(2);

/// Renew every lease and record progress; a lost lease stops its child.
async fn heartbeat(
    store: &Store,
    config: &WorkerConfig,
    identity: &WorkerIdentity,
    active: &mut [Active],
) -> Result<(), StoreError> {
    store.worker_heartbeat(identity, config.jobs).await?;
    for a in active.iter_mut().filter(|a| !a.lease_lost) {
        let progress = RunProgress::read(&RunDir::new(&a.dir));
        renew(store, config, a, progress).await?;
    }
    Ok(())
}

/// Between heartbeats: the progress of each run whose progress.json has
/// changed since it was last stored (renewing its lease with it), so that
/// `status` is a few seconds behind the run, not a quarter lease.
async fn report_progress(
    store: &Store,
    config: &WorkerConfig,
    active: &mut [Active],
) -> Result<(), StoreError> {
    for a in active.iter_mut().filter(|a| !a.lease_lost) {
        let progress = RunProgress::read(&RunDir::new(&a.dir));
        if progress.is_some() && progress != a.reported {
            renew(store, config, a, progress).await?;
        }
    }
    Ok(())
}

/// Renew one run's lease with its progress; a lost lease stops its child.
async fn renew(
    store: &Store,
    config: &WorkerConfig,
    a: &mut Active,
    progress: Option<RunProgress>,
) -> Result<(), StoreError> {
    if store
        .heartbeat(
            a.claim.id,
            &a.claim.lease_token,
            config.lease_ms,
            progress.as_ref(),
        )
        .await?
    {
        a.reported = progress;
    } else {
        a.lease_lost = true;
        terminate(&a.child);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{log_tail, transient_code};
    use crate::run::dir::RunDir;

    #[test]
    fn a_failure_is_told_by_the_latest_attempt_not_its_progress() {
        let dir = std::env::temp_dir().join(format!("gc-log-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = RunDir::new(&dir).log();
        std::fs::write(
            &log,
            "worker: attempt 1/2 of c 2d Ψ=0.9 seed 1 started …\n\
             error: simulation failed: overlap\n\
             worker: attempt 2/2 of c 2d Ψ=0.9 seed 1 started …\n\
             2025-03-01T14:05:09.123456Z  INFO fill 0% t = 0.0000 s, top force 0.0 N, wall 0 s\n",
        )
        .unwrap();
        // Killed without a word: nothing of the first attempt, no progress.
        assert_eq!(log_tail(&log), "");
        std::fs::write(
            &log,
            "worker: attempt 1/2 of c 2d Ψ=0.9 seed 1 started …\n\
             2025-03-01T14:05:09.123456Z  INFO settle 40% t = 0.1 s\n\
             2025-03-01T14:05:10.123456Z  WARN slow\n\
             error: simulation failed: overlap\n",
        )
        .unwrap();
        assert_eq!(log_tail(&log), "error: simulation failed: overlap");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn passing_database_trouble_is_told_from_lasting() {
        // PostgreSQL: refused, admin shutdown, not accepting connections,
        // disk full, too many connections, deadlock.
        for c in [
            "08006", "57P01", "57P03", "55000", "53100", "53300", "40P01",
        ] {
            assert!(transient_code(c), "{c}");
        }
        // PostgreSQL: unique violation, syntax error, undefined table.
        for c in ["23505", "42601", "42P01"] {
            assert!(!transient_code(c), "{c}");
        }
        // SQLite: BUSY, BUSY_SNAPSHOT (517), IOERR_WRITE (778), FULL.
        for c in ["5", "517", "778", "13"] {
            assert!(transient_code(c), "{c}");
        }
        // SQLite: CORRUPT, NOTADB, CONSTRAINT_UNIQUE (2067).
        for c in ["11", "26", "2067"] {
            assert!(!transient_code(c), "{c}");
        }
    }
}
