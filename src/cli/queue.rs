//! `campaign submit | status | worker | cancel | retry | list`: the
//! campaign queue's commands.

use crate::run::result::RunResult;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;

use super::{quiet, usage};
use crate::campaign::guard::{check_name, child_of, cut, quoted};
use crate::campaign::queue::RunState;
use crate::campaign::report::{Report, ReportError, report_campaign_with_runs, terminal_summary};
use crate::campaign::spec::load_campaign;
use crate::campaign::store::{CampaignStatus, DbLocation, Store, StoreError};
use crate::campaign::worker::{WorkerConfig, run_dir, run_worker};
use crate::run::spec::Domain;

/// Database location shared by the queue commands.
#[derive(Debug, Args, Clone)]
pub struct DbArgs {
    /// Campaign database: a SQLite file, or a postgres://USER@HOST:PORT/DB
    /// URL for a database shared by many machines.
    #[arg(long, env = "CAMPAIGN_DB", default_value = "campaign.db")]
    pub db: DbLocation,
}

/// Worker settings shared by `worker` and `submit`.
#[derive(Debug, Args, Clone)]
pub struct PoolArgs {
    /// Runs at once (default: cores / threads per run).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Threads per run (default: the campaign's threads_per_run).
    #[arg(long)]
    pub threads_per_run: Option<usize>,
    /// Where run directories go (default: runs/ beside a SQLite database,
    /// ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Lease length [s]; a worker silent this long loses its runs.
    #[arg(long, default_value_t = 60.0)]
    pub lease_seconds: f64,
    /// First retry delay after a failure [s], doubled per attempt.
    #[arg(long, default_value_t = 10.0)]
    pub retry_backoff: f64,
    /// Wall time between checkpoints of a run [s].
    #[arg(long, default_value_t = 120.0)]
    pub checkpoint_every: f64,
    // --- database outages (issue 17 (1)) ---
    /// How long the database may fail (server restarting, connection lost,
    /// disk full) before the worker gives up [s]; its runs keep going and
    /// it retries with backoff meanwhile.
    #[arg(long, default_value_t = 300.0)]
    pub db_outage_seconds: f64,
}

#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// Campaign file (TOML).
    pub file: PathBuf,
    #[command(flatten)]
    pub db: DbArgs,
    /// Only queue the runs; do not start workers here.
    #[arg(long)]
    pub detach: bool,
    /// Submit under this name instead of the file's (for a changed spec;
    /// default: the name in the file).
    #[arg(long)]
    pub new_name: Option<String>,
    /// Print the expanded runs and their predicted cost (`campaign plan`)
    /// and write nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub pool: PoolArgs,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Campaign (all if absent).
    pub name: Option<String>,
    #[command(flatten)]
    pub db: DbArgs,
    /// One JSON object instead of tables (with --watch, one per refresh,
    /// a line each).
    #[arg(long)]
    pub json: bool,
    /// Refresh every two seconds until no run is queued or running (then
    /// exit 0) or until interrupted.
    #[arg(long)]
    pub watch: bool,
    /// Only runs of this domain: 2d, pseudo2d-T1, pseudo2d-T2 or 3d (default:
    /// every domain).
    #[arg(long)]
    pub domain: Option<Domain>,
    /// Only runs of this sphericity Ψ, as written in the campaign file
    /// (default: every Ψ).
    #[arg(long)]
    pub psi: Option<f64>,
    /// Only runs in this state: queued, running, done, failed or cancelled
    /// (default: every state).
    #[arg(long, value_parser = parse_state)]
    pub state: Option<RunState>,
    /// Where the run directories are, for each run's `dir` in --json
    /// (default: runs/ beside a SQLite database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// `--state`: a run state by its name in the queue.
fn parse_state(s: &str) -> Result<RunState, String> {
    RunState::parse(s).ok_or_else(|| {
        let names: Vec<_> = RunState::ALL.iter().map(|r| r.name()).collect();
        format!("unknown state '{s}': choose one of {}", names.join(", "))
    })
}

#[derive(Debug, Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// One JSON object ({"campaigns": [{name, total, queued, running, done,
    /// failed, cancelled}]}) instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// Stop when no run is queued or running.
    #[arg(long)]
    pub exit_when_empty: bool,
    /// Only work on this campaign (default: every campaign of the database).
    #[arg(long)]
    pub campaign: Option<String>,
    /// Unix time [s] by which every run must have ended (the end of a batch
    /// allocation): no run is claimed that the campaign's median finished
    /// run says would not fit (default: no deadline).
    #[arg(long)]
    pub deadline: Option<i64>,
    #[command(flatten)]
    pub pool: PoolArgs,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Campaign (all if absent).
    pub name: Option<String>,
    #[command(flatten)]
    pub db: DbArgs,
    /// Output folder (default report/NAME/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the run directories are, for the packing figure (default:
    /// runs/ beside a SQLite database, ./runs for PostgreSQL; on a cluster
    /// the --checkpoint-dir given to `campaign slurm`).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Print each campaign's summary.json (k(Ψ) per domain, fits, Ψ_crit)
    /// on standard output instead of the text summary: one JSON object,
    /// {"reports": [{"campaign", "out", "summary"}]}.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct NameArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
}

#[derive(Debug, Args)]
pub struct RetryArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Only failed runs (default: failed and cancelled).
    #[arg(long)]
    pub failed: bool,
    /// Start the runs over: their workers move each checkpoint aside
    /// (kept as checkpoint.bin.rejected-TIME) instead of resuming it.
    #[arg(long)]
    pub fresh: bool,
}

pub(super) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Stop this process gracefully (SIGTERM: a worker checkpoints its runs and
/// hands them back) as soon as the reader of its standard output or error
/// is gone, e.g. `campaign submit FILE 2>&1 | head -5` once head has its
/// lines. Without this a submit learns of the closed pipe only at its next
/// write, which may be a run's "done" line many minutes later; until then
/// the pipeline seems to hang. Pipes and sockets only: files (Slurm's logs)
/// cannot be watched and terminals never report an error.
fn stop_when_output_reader_leaves() {
    use rustix::event::{PollFd, PollFlags, poll};
    use std::os::fd::AsFd;
    let fds: Vec<_> = [
        std::io::stdout().as_fd().try_clone_to_owned(),
        std::io::stderr().as_fd().try_clone_to_owned(),
    ]
    .into_iter()
    .flatten()
    .collect();
    let spawned = std::thread::Builder::new()
        .name("output-watch".into())
        .spawn(move || {
            // No events asked: poll reports only errors and hangups. A
            // pipe's write end reports POLLERR once its reader has gone.
            let mut watched: Vec<PollFd<'_>> = fds
                .iter()
                .map(|fd| PollFd::new(fd, PollFlags::empty()))
                .collect();
            loop {
                match poll(&mut watched, None) {
                    Ok(_) if watched.iter().any(|p| p.revents().contains(PollFlags::ERR)) => {
                        // A grace second: a run started just now must get
                        // to install its SIGTERM handler, or the worker's
                        // SIGTERM kills it (a burnt attempt) instead of
                        // making it checkpoint.
                        std::thread::sleep(std::time::Duration::from_secs(1));
                        let _ = signal_hook::low_level::raise(signal_hook::consts::SIGTERM);
                        return;
                    }
                    // A terminal's hangup (SIGHUP deals with it) or EINTR:
                    // do not spin.
                    _ => std::thread::sleep(std::time::Duration::from_millis(500)),
                }
            }
        });
    if let Err(e) = spawned {
        tracing::debug!("cannot watch the output pipes: {e}");
    }
}

/// Store errors a user can act on exit with 2.
pub(super) fn store_error(e: StoreError) -> anyhow::Error {
    match e {
        StoreError::Sql { .. } | StoreError::Migrate { .. } | StoreError::Outage { .. } => e.into(),
        other => usage(other),
    }
}

fn worker_config(pool: &PoolArgs, db: &DbLocation) -> Result<WorkerConfig> {
    // CAMPAIGN_RUN_BINARY (undocumented, for tests) runs the children
    // with a stand-in, to give them odd exits.
    let binary = match std::env::var_os("CAMPAIGN_RUN_BINARY") {
        Some(b) => PathBuf::from(b),
        None => std::env::current_exe().context("cannot find the campaign binary")?,
    };
    let runs_dir = pool
        .runs_dir
        .clone()
        .unwrap_or_else(|| db.default_runs_dir());
    for (name, v) in [
        ("--lease-seconds", pool.lease_seconds),
        ("--retry-backoff", pool.retry_backoff),
        ("--checkpoint-every", pool.checkpoint_every),
        ("--db-outage-seconds", pool.db_outage_seconds),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(usage(format!(
                "{name} must be a positive number of seconds"
            )));
        }
    }
    let mut config = WorkerConfig::new(runs_dir, binary);
    config.verbose = !quiet();
    config.threads_per_run = pool.threads_per_run;
    if let Some(t) = pool.threads_per_run {
        crate::campaign::guard::check_threads("--threads-per-run", t).map_err(usage)?;
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2);
        config.jobs = (cores / t).max(1);
    }
    if let Some(j) = pool.jobs {
        if j == 0 {
            return Err(usage("--jobs must be at least 1"));
        }
        if j > crate::campaign::guard::MAX_THREADS {
            return Err(usage(format!(
                "--jobs {j} is more than {} runs at once: give fewer",
                crate::campaign::guard::MAX_THREADS
            )));
        }
        config.jobs = j;
    }
    config.lease_ms = (pool.lease_seconds * 1000.0) as i64;
    config.backoff_base_ms = (pool.retry_backoff * 1000.0) as i64;
    config.checkpoint_every_s = pool.checkpoint_every;
    config.db_outage = std::time::Duration::from_secs_f64(pool.db_outage_seconds.min(1e9));
    Ok(config)
}

pub fn submit(args: SubmitArgs) -> Result<ExitCode> {
    if let Some(n) = &args.new_name {
        check_name(n).map_err(|e| usage(format!("--new-name: {e}")))?;
    }
    let campaign = load_campaign(&args.file).map_err(usage)?;
    if args.dry_run {
        let plan = crate::campaign::plan::plan_campaign(&campaign, None).map_err(usage)?;
        print!("{}", crate::campaign::plan::render_plan(&plan));
        return Ok(ExitCode::SUCCESS);
    }
    let name = args
        .new_name
        .clone()
        .unwrap_or_else(|| campaign.name.clone());
    let report_dir = default_report_dir(&name)?;
    // Flags are checked before anything is written.
    let mut config = worker_config(&args.pool, &args.db.db)?;
    let rt = runtime()?;
    rt.block_on(async {
        stop_when_output_reader_leaves();
        let store = Store::open_for_writing(&args.db.db)
            .await
            .map_err(store_error)?;
        let summary = store.submit(&campaign, &name).await.map_err(store_error)?;
        if !quiet() {
            eprintln!(
                "campaign '{}': {} runs added, {} already present (database {})",
                summary.campaign, summary.added, summary.already_present, args.db.db
            );
        }
        if args.detach {
            store.close().await;
            return Ok(ExitCode::SUCCESS);
        }
        if args.pool.threads_per_run.is_none() && args.pool.jobs.is_none() {
            let cores = std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2);
            config.jobs = (cores / campaign.threads_per_run).max(1);
        }
        config.exit_when_empty = true;
        config.campaign = Some(name.clone());
        let worked = run_worker(&store, &config).await.map_err(store_error)?;
        let status = store.status(Some(&name)).await.map_err(store_error)?;
        print_status(&status);
        write_report(&store, &name, &report_dir, &config.runs_dir).await?;
        store.close().await;
        let unfinished = status.iter().any(|c| c.queued + c.running > 0);
        if unfinished {
            eprintln!(
                "stopped with runs left: run `campaign submit {}` or `campaign worker` to continue",
                args.file.display()
            );
        }
        let failed = worked.failed > 0 || status.iter().any(|c| c.failed > 0);
        Ok(if failed || unfinished {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        })
    })
}

pub fn worker(args: WorkerArgs) -> Result<ExitCode> {
    named("--campaign", args.campaign.as_deref())?;
    let rt = runtime()?;
    rt.block_on(async {
        stop_when_output_reader_leaves();
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let mut config = worker_config(&args.pool, &args.db.db)?;
        config.exit_when_empty = args.exit_when_empty;
        config.campaign = args.campaign.clone();
        config.deadline_ms = args.deadline.map(|s| s.saturating_mul(1000));
        let summary = run_worker(&store, &config).await.map_err(store_error)?;
        if !quiet() {
            eprintln!(
                "worker stopped: {} done, {} failed, {} interrupted, {} leases lost",
                summary.done, summary.failed, summary.interrupted, summary.lost
            );
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn status(args: StatusArgs) -> Result<ExitCode> {
    named("NAME", args.name.as_deref())?;
    if let Some(psi) = args.psi
        && !(psi.is_finite() && psi > 0.0 && psi <= 1.0)
    {
        return Err(usage(format!(
            "--psi {psi} is not a sphericity: give a value in (0, 1], as in the campaign file"
        )));
    }
    let filter = RunFilter {
        domain: args.domain.map(|d| d.to_string()),
        psi: args.psi,
        state: args.state,
    };
    let runs_dir = args
        .runs_dir
        .clone()
        .unwrap_or_else(|| args.db.db.default_runs_dir());
    // Clear-screen codes only for a terminal; a pipe or file gets the
    // refreshes one after another.
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let mut first = true;
        loop {
            let mut status = store
                .status(args.name.as_deref())
                .await
                .map_err(store_error)?;
            ask_squeue(&mut status);
            // Whether anything is left, judged before the filters.
            let active = status.iter().any(|c| c.queued + c.running > 0);
            for c in &mut status {
                filter.apply(c);
            }
            if args.json {
                let mut campaigns = Vec::with_capacity(status.len());
                for c in &status {
                    campaigns.push(status_json(&store, c, &runs_dir).await?);
                }
                println!("{}", json!({ "campaigns": campaigns }));
            } else {
                if args.watch && terminal {
                    print!("\x1b[2J\x1b[H");
                } else if !first {
                    println!();
                }
                print_status(&status);
            }
            first = false;
            if !args.watch {
                break;
            }
            if !active {
                if !args.json && !quiet() {
                    eprintln!("nothing queued or running: done watching");
                }
                break;
            }
            tokio::time::sleep(std::time::Duration::from_secs(2)).await;
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// The `--domain`, `--psi` and `--state` filters of `status`.
struct RunFilter {
    domain: Option<String>,
    psi: Option<f64>,
    state: Option<RunState>,
}

impl RunFilter {
    fn keeps(&self, r: &crate::campaign::store::RunStatus) -> bool {
        self.domain.as_ref().is_none_or(|d| &r.domain == d)
            && self.psi.is_none_or(|p| same_psi(r.psi, p))
            && self.state.is_none_or(|s| r.state == s.name())
    }

    /// Keep the runs that pass, and count only those.
    fn apply(&self, c: &mut CampaignStatus) {
        if self.domain.is_none() && self.psi.is_none() && self.state.is_none() {
            return;
        }
        c.runs.retain(|r| self.keeps(r));
        let of = |s: &str| c.runs.iter().filter(|r| r.state == s).count();
        c.total = c.runs.len();
        c.queued = of("queued");
        c.running = of("running");
        c.done = of("done");
        c.failed = of("failed");
        c.cancelled = of("cancelled");
    }
}

/// Whether a stored Ψ is the value `wanted` of a campaign file: equal to 9
/// significant digits (stored values of a range may carry float noise).
pub(super) fn same_psi(stored: f64, wanted: f64) -> bool {
    (stored - wanted).abs() <= 1e-9 * wanted.abs().max(1.0)
}

/// A campaign of `status --json`: the store's fields, and for each run its
/// directory and, once done, its wall time [s] and k.
async fn status_json(
    store: &Store,
    c: &CampaignStatus,
    runs_dir: &Path,
) -> Result<serde_json::Value> {
    let results: std::collections::HashMap<String, RunResult> = if c.done > 0 {
        store
            .results(&c.name)
            .await
            .map_err(store_error)?
            .into_iter()
            .filter_map(|s| Some((s.run_key, s.result.ok()?)))
            .collect()
    } else {
        Default::default()
    };
    let mut value = serde_json::to_value(c).context("status as JSON")?;
    if let Some(runs) = value.get_mut("runs").and_then(|r| r.as_array_mut()) {
        for (run, r) in runs.iter_mut().zip(&c.runs) {
            let result = results.get(&r.run_key);

            if let Some(obj) = run.as_object_mut() {
                obj.insert(
                    "dir".into(),
                    json!(run_dir(runs_dir, &c.name, &r.run_key).display().to_string()),
                );
                obj.insert("wall_time_s".into(), json!(result.map(|r| r.wall_time_s)));
                obj.insert("k".into(), json!(result.and_then(|r| r.analysis.k)));
            }
        }
    }
    Ok(value)
}

pub fn cancel(args: NameArgs) -> Result<ExitCode> {
    named("NAME", Some(&args.name))?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = open_writable_existing(&args.db.db).await?;
        let n = store.cancel(&args.name).await.map_err(store_error)?;
        println!("cancelled {n} runs of '{}'", args.name);
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn retry(args: RetryArgs) -> Result<ExitCode> {
    named("NAME", Some(&args.name))?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = open_writable_existing(&args.db.db).await?;
        let n = store
            .retry(&args.name, args.failed, args.fresh)
            .await
            .map_err(store_error)?;
        println!("queued {n} runs of '{}' again", args.name);
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn list(args: ListArgs) -> Result<ExitCode> {
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let status = store.status(None).await.map_err(store_error)?;
        if args.json {
            let campaigns: Vec<_> = status
                .iter()
                .map(|c| {
                    json!({
                        "name": c.name,
                        "total": c.total,
                        "queued": c.queued,
                        "running": c.running,
                        "done": c.done,
                        "failed": c.failed,
                        "cancelled": c.cancelled,
                    })
                })
                .collect();
            println!("{}", json!({ "campaigns": campaigns }));
        } else {
            println!(
                "{:<24} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9}",
                "campaign", "total", "queued", "running", "done", "failed", "cancelled"
            );
            for c in &status {
                println!(
                    "{:<24} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9}",
                    c.name, c.total, c.queued, c.running, c.done, c.failed, c.cancelled
                );
            }
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn report(args: ReportArgs) -> Result<ExitCode> {
    named("NAME", args.name.as_deref())?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let names = match &args.name {
            Some(n) => vec![n.clone()],
            None => store.campaign_names().await.map_err(store_error)?,
        };
        if names.is_empty() {
            return Err(usage(format!(
                "{} has no campaigns: submit one first",
                args.db.db
            )));
        }
        if args.out.is_some() && names.len() > 1 {
            return Err(usage(
                "--out needs a campaign NAME when the database has several campaigns",
            ));
        }
        // One report per campaign; without NAME, a campaign whose report
        // cannot be written does not stop the others.
        let runs_dir = args
            .runs_dir
            .clone()
            .unwrap_or_else(|| store.location().default_runs_dir());
        let mut reports = Vec::new();
        let mut failed = Vec::new();
        for name in &names {
            let out = match args.out.clone() {
                Some(out) => Ok(out),
                None => default_report_dir(name),
            };
            let written = match out {
                Ok(out) if args.json => {
                    build_report(&store, name, &out, &runs_dir)
                        .await
                        .map(|report| {
                            reports.push(json!({
                                "campaign": name,
                                "out": out.display().to_string(),
                                "summary": report,
                            }))
                        })
                }
                Ok(out) => write_report(&store, name, &out, &runs_dir).await,
                Err(e) => Err(e),
            };
            match written {
                Err(e) if args.name.is_some() => {
                    store.close().await;
                    return Err(e);
                }
                Err(e) => {
                    eprintln!("no report for campaign {}: {e:#}", quoted(name, 80));
                    failed.push((name.clone(), format!("{e:#}")));
                }
                Ok(()) => {}
            }
        }
        if args.json {
            println!("{}", json!({ "reports": reports }));
        }
        store.close().await;
        if failed.is_empty() {
            return Ok(ExitCode::SUCCESS);
        }
        eprintln!(
            "{} of {} campaigns reported; no report for: {}",
            names.len() - failed.len(),
            names.len(),
            failed
                .iter()
                .map(|(n, e)| format!("{} ({})", quoted(n, 80), cut(e, 200)))
                .collect::<Vec<_>>()
                .join(", ")
        );
        Ok(ExitCode::from(1))
    })
}

fn default_report_dir(name: &str) -> Result<PathBuf> {
    child_of(Path::new("report"), name).map_err(usage)
}

/// A campaign name given on the command line, checked like one in a file.
fn named(what: &str, name: Option<&str>) -> Result<()> {
    match name {
        Some(n) => check_name(n).map_err(|e| usage(format!("{what}: {e}"))),
        None => Ok(()),
    }
}

/// Write a campaign's report files.
async fn build_report(store: &Store, name: &str, out: &Path, runs_dir: &Path) -> Result<Report> {
    let report = report_campaign_with_runs(store, name, out, Some(runs_dir))
        .await
        .map_err(|e| match e {
            ReportError::Store(s) => store_error(s),
            other => other.into(),
        })?;
    if !quiet() {
        eprintln!("report written to {}", out.display());
    }
    Ok(report)
}

/// Write a campaign's report and print its summary.
async fn write_report(store: &Store, name: &str, out: &Path, runs_dir: &Path) -> Result<()> {
    let report = build_report(store, name, out, runs_dir).await?;
    print!("{}", terminal_summary(&report));
    Ok(())
}

/// Writing commands on a database that must already exist.
pub(super) async fn open_writable_existing(db: &DbLocation) -> Result<Store> {
    if !db.may_exist() {
        return Err(store_error(StoreError::Missing(db.clone())));
    }
    Store::open_for_writing(db).await.map_err(store_error)
}

/// ` on HOST (slurm JOB_TASK)` of a running run.
fn place(r: &crate::campaign::store::RunStatus) -> String {
    match (&r.host, &r.slurm_job) {
        (Some(h), Some(j)) => format!(" on {h} (slurm {j})"),
        (Some(h), None) => format!(" on {h}"),
        _ => r
            .lease_owner
            .as_deref()
            .map(|o| format!(" on {o}"))
            .unwrap_or_default(),
    }
}

/// The state of each recorded Slurm job array, where squeue answers.
fn ask_squeue(status: &mut [CampaignStatus]) {
    for job in status.iter_mut().flat_map(|c| c.slurm_jobs.iter_mut()) {
        job.tasks = crate::campaign::slurm::array_states(&job.job_id);
    }
}

/// Counts per campaign and domain, Slurm jobs, running runs with progress
/// and place, failures.
pub fn print_status(status: &[CampaignStatus]) {
    for c in status {
        println!(
            "{}: {} runs — {} done, {} running, {} queued, {} failed, {} cancelled",
            c.name, c.total, c.done, c.running, c.queued, c.failed, c.cancelled
        );
        match c.eta_s {
            Some(e) if e > 0.0 => println!(
                "  ETA {} for the whole campaign: {}",
                crate::campaign::display::duration(e),
                c.eta_basis
            ),
            Some(_) => {}
            None => println!("  {}", c.eta_basis),
        }
        for j in &c.slurm_jobs {
            let tasks = match &j.tasks {
                None => String::new(),
                Some(t) if t.is_empty() => ": no longer in the queue".into(),
                Some(t) => format!(
                    ": {}",
                    t.iter()
                        .map(|(s, n)| format!("{n} {s}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            };
            println!(
                "  slurm job {} ({} workers, time limit {}){tasks}",
                j.job_id,
                j.workers,
                crate::campaign::slurm::format_time_limit(j.time_limit_s.max(0) as u64)
            );
        }
        let mut domains: Vec<&str> = c.runs.iter().map(|r| r.domain.as_str()).collect();
        domains.dedup();
        let mut seen = std::collections::BTreeSet::new();
        for d in domains.into_iter().filter(|d| seen.insert(*d)) {
            let of = |s: &str| {
                c.runs
                    .iter()
                    .filter(|r| r.domain == d && r.state == s)
                    .count()
            };
            let total = c.runs.iter().filter(|r| r.domain == d).count();
            println!(
                "  {d:<12} {total:>4} runs: {} done, {} running, {} queued, {} failed, {} cancelled",
                of("done"),
                of("running"),
                of("queued"),
                of("failed"),
                of("cancelled")
            );
        }
        for r in c.runs.iter().filter(|r| r.state == "running") {
            println!(
                "  running  {} {} Ψ={} seed {}: {} {:.0}%{}{}",
                r.domain,
                r.shape,
                r.psi,
                r.seed,
                r.phase.as_deref().unwrap_or("starting"),
                100.0 * r.fraction.unwrap_or(0.0),
                r.eta_s
                    .map(|e| format!(", ETA {e:.0} s"))
                    .unwrap_or_default(),
                place(r)
            );
        }
        for r in c.runs.iter().filter(|r| r.state == "failed") {
            println!(
                "  failed   {} {} Ψ={} seed {} after {} attempts: {}",
                r.domain,
                r.shape,
                r.psi,
                r.seed,
                r.attempts,
                r.last_error.as_deref().unwrap_or("no error recorded")
            );
        }
    }
}
