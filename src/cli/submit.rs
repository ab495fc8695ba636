//! `campaign submit` and `campaign worker`: queue a campaign and work it
//! off, or work off what is queued; the worker flags both share.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::queue::{DbArgs, named, runtime, store_error};
use super::report::{default_report_dir, write_report};
use super::status::print_status;
use super::{quiet, usage};
use crate::campaign::guard::check_name;
use crate::campaign::spec::load_campaign;
use crate::campaign::store::{DbLocation, Store};
use crate::campaign::worker::{WorkerConfig, run_worker};

/// Worker settings shared by `worker` and `submit`.
#[derive(Debug, Args, Clone)]
pub struct PoolArgs {
    /// Runs at once (default: cores / threads per run; for `worker`, the
    /// largest threads per run of the campaigns it may take runs from, as
    /// they stand when it starts).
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

pub(super) fn worker_config(pool: &PoolArgs, db: &DbLocation) -> Result<WorkerConfig> {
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
    super::plan::check_pool_flags(pool.jobs, pool.threads_per_run).map_err(usage)?;
    if let Some(t) = pool.threads_per_run {
        config.jobs = (crate::campaign::guard::cores() / t).max(1);
    }
    if let Some(j) = pool.jobs {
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
        super::plan::check_pool_flags(args.pool.jobs, args.pool.threads_per_run).map_err(usage)?;
        let pool = crate::campaign::plan::PlanPool::for_this_machine(
            &campaign,
            args.pool.threads_per_run,
            args.pool.jobs,
        );
        let rates = super::plan::rates_for(&args.db.db)?;
        let plan =
            crate::campaign::plan::plan_campaign(&campaign, None, pool, &rates).map_err(usage)?;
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
        // The pool `plan` and `--dry-run` describe, so the two cannot drift.
        config.jobs = crate::campaign::plan::PlanPool::for_this_machine(
            &campaign,
            args.pool.threads_per_run,
            args.pool.jobs,
        )
        .jobs;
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
        if args.pool.jobs.is_none() && args.pool.threads_per_run.is_none() {
            // As many runs as fit, by the campaigns' own threads per run (as
            // `submit` does): a campaign of one-thread runs gets a run per
            // core, not one per two cores.
            let threads = match &args.campaign {
                Some(name) => Some(store.threads_per_run(name).await.map_err(store_error)?),
                None => store
                    .widest_waiting_threads_per_run()
                    .await
                    .map_err(store_error)?,
            };
            if let Some(t) = threads {
                config.jobs = (crate::campaign::guard::cores() / t).max(1);
            }
        }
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
