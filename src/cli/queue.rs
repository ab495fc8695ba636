//! `campaign submit | status | worker | cancel | retry | list`: the
//! campaign queue's commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;

use super::usage;
use crate::campaign::guard::{check_name, child_of, cut, quoted};
use crate::campaign::report::{ReportError, report_campaign_with_runs, terminal_summary};
use crate::campaign::spec::load_campaign;
use crate::campaign::store::{CampaignStatus, DbLocation, Store, StoreError};
use crate::campaign::worker::{WorkerConfig, run_worker};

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
    /// Submit under this name instead of the file's (for a changed spec).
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
    /// One JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Refresh every two seconds until interrupted.
    #[arg(long)]
    pub watch: bool,
}

#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// Stop when no run is queued or running.
    #[arg(long)]
    pub exit_when_empty: bool,
    /// Only work on this campaign.
    #[arg(long)]
    pub campaign: Option<String>,
    /// Unix time [s] by which every run must have ended (the end of a batch
    /// allocation): no run is claimed that the campaign's median finished
    /// run says would not fit.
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
        let store = Store::open_for_writing(&args.db.db)
            .await
            .map_err(store_error)?;
        let summary = store.submit(&campaign, &name).await.map_err(store_error)?;
        eprintln!(
            "campaign '{}': {} runs added, {} already present (database {})",
            summary.campaign, summary.added, summary.already_present, args.db.db
        );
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
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let mut config = worker_config(&args.pool, &args.db.db)?;
        config.exit_when_empty = args.exit_when_empty;
        config.campaign = args.campaign.clone();
        config.deadline_ms = args.deadline.map(|s| s.saturating_mul(1000));
        let summary = run_worker(&store, &config).await.map_err(store_error)?;
        eprintln!(
            "worker stopped: {} done, {} failed, {} interrupted, {} leases lost",
            summary.done, summary.failed, summary.interrupted, summary.lost
        );
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn status(args: StatusArgs) -> Result<ExitCode> {
    named("NAME", args.name.as_deref())?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        loop {
            let mut status = store
                .status(args.name.as_deref())
                .await
                .map_err(store_error)?;
            ask_squeue(&mut status);
            if args.json {
                println!("{}", json!({ "campaigns": status }));
            } else {
                if args.watch {
                    print!("\x1b[2J\x1b[H");
                }
                print_status(&status);
            }
            if !args.watch {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_secs(2)).await;
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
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

pub fn list(db: DbArgs) -> Result<ExitCode> {
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&db.db).await.map_err(store_error)?;
        let status = store.status(None).await.map_err(store_error)?;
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
        // --- one report per campaign; without NAME, a campaign whose
        // report cannot be written does not stop the others (issue 17 (8)).
        let runs_dir = args
            .runs_dir
            .clone()
            .unwrap_or_else(|| store.location().default_runs_dir());
        if args.name.is_some() {
            let name = &names[0];
            let out = match args.out.clone() {
                Some(out) => out,
                None => default_report_dir(name)?,
            };
            write_report(&store, name, &out, &runs_dir).await?;
            store.close().await;
            return Ok(ExitCode::SUCCESS);
        }
        let mut failed = Vec::new();
        for name in &names {
            let written = match args.out.clone() {
                Some(out) => Ok(out),
                None => default_report_dir(name),
            };
            let written = match written {
                Ok(out) => write_report(&store, name, &out, &runs_dir).await,
                Err(e) => Err(e),
            };
            if let Err(e) = written {
                eprintln!("no report for campaign {}: {e:#}", quoted(name, 80));
                failed.push((name.clone(), format!("{e:#}")));
            }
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

/// Write a campaign's report and print its summary.
async fn write_report(store: &Store, name: &str, out: &Path, runs_dir: &Path) -> Result<()> {
    let report = report_campaign_with_runs(store, name, out, Some(runs_dir))
        .await
        .map_err(|e| match e {
            ReportError::Store(s) => store_error(s),
            other => other.into(),
        })?;
    print!("{}", terminal_summary(&report));
    eprintln!("report written to {}", out.display());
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
                "  {d:<12} {total:>4} runs: {} done, {} running, {} queued, {} failed",
                of("done"),
                of("running"),
                of("queued"),
                of("failed")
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
