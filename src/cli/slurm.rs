//! `campaign slurm`: a Slurm job array of pull workers for a campaign.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::queue::{DbArgs, open_writable_existing, runtime, store_error};
use super::usage;
use crate::campaign::slurm::{
    JobArray, parse_time_limit, sbatch_arg, sbatch_script, script_path, submit,
};
use crate::campaign::store::{DbLocation, SlurmJob, now_ms};

#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// Campaign to work on (submitted before with `campaign submit --detach`).
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Array tasks, one worker (one run at a time) each (required).
    #[arg(long)]
    pub workers: usize,
    /// Time limit of each task, HH:MM:SS (or D-HH:MM:SS) (required).
    #[arg(long)]
    pub time: String,
    /// Slurm partition (default: the cluster's default partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Account the allocation is charged to (default: your default account).
    #[arg(long)]
    pub account: Option<String>,
    /// CPUs per task = threads of its run (default: the campaign's
    /// threads_per_run).
    #[arg(long)]
    pub threads_per_run: Option<usize>,
    /// Run directories and checkpoints, on a file system every node sees
    /// (default: runs/ beside a SQLite database, ./runs for PostgreSQL).
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,
    /// Write and print the script, do not submit it.
    #[arg(long)]
    pub dry_run: bool,
    /// A further sbatch option for the job script, written as an `#SBATCH`
    /// line (repeatable): e.g. --sbatch-arg=--qos=long --sbatch-arg=--mem=8G.
    /// One option per ARG; line breaks and quotes are refused.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

pub fn slurm(args: SlurmArgs) -> Result<ExitCode> {
    crate::campaign::guard::check_name(&args.name).map_err(usage)?;
    if args.workers == 0 {
        return Err(usage("--workers must be at least 1"));
    }
    if let Some(t) = args.threads_per_run {
        crate::campaign::guard::check_threads("--threads-per-run", t).map_err(usage)?;
    }
    let time_limit_s = parse_time_limit(&args.time).map_err(usage)?;
    for (flag, value) in [
        ("--partition", &args.partition),
        ("--account", &args.account),
    ] {
        if let Some(v) = value
            && (v.is_empty() || v.chars().any(|c| c.is_control() || c.is_whitespace()))
        {
            return Err(usage(format!(
                "{flag} \"{}\" is not a Slurm name: give it without spaces or line breaks",
                v.escape_debug()
            )));
        }
    }
    let sbatch_args = args
        .sbatch_args
        .iter()
        .map(|a| sbatch_arg(a))
        .collect::<Result<Vec<_>, _>>()
        .map_err(usage)?;
    let db = &args.db.db;
    // Checked before the database is opened (which may migrate it).
    let early = JobArray {
        campaign: args.name.clone(),
        workers: args.workers,
        time_limit_s,
        partition: args.partition.clone(),
        account: args.account.clone(),
        threads_per_run: 1,
        checkpoint_dir: args.checkpoint_dir.clone().unwrap_or_default(),
        db: db.for_jobs(),
        binary: std::env::current_exe().context("cannot find the campaign binary")?,
        sbatch_args: sbatch_args.clone(),
    }
    .problems();
    if !early.is_empty() {
        return Err(usage(early.join("; ")));
    }
    warn_about(db);
    let rt = runtime()?;
    rt.block_on(async {
        let store = open_writable_existing(db).await?;
        let threads_per_run = match args.threads_per_run {
            Some(t) => t,
            None => store.threads_per_run(&args.name).await.map_err(store_error)?,
        };
        let status = store.status(Some(&args.name)).await.map_err(store_error)?;
        let pending: usize = status.iter().map(|c| c.queued + c.running).sum();
        if pending == 0 {
            return Err(usage(format!(
                "campaign '{}' has no queued or running runs: nothing for Slurm workers to do (campaign retry {} queues failed runs again)",
                args.name, args.name
            )));
        }
        if let Some(e) = store
            .expected_run_seconds(Some(&args.name))
            .await
            .map_err(store_error)?
            .filter(|&e| e > time_limit_s as f64)
        {
            eprintln!(
                "warning: a finished run took {e:.0} s (median), longer than --time {}: every run will need several jobs, resuming from its checkpoint",
                args.time
            );
        }
        let checkpoint_dir = args
            .checkpoint_dir
            .clone()
            .unwrap_or_else(|| db.default_runs_dir());
        let checkpoint_dir = std::path::absolute(&checkpoint_dir)
            .with_context(|| format!("cannot resolve {}", checkpoint_dir.display()))?;
        let job = JobArray {
            campaign: args.name.clone(),
            workers: args.workers,
            time_limit_s,
            partition: args.partition.clone(),
            account: args.account.clone(),
            threads_per_run,
            checkpoint_dir,
            db: db.for_jobs(),
            binary: std::env::current_exe().context("cannot find the campaign binary")?,
            sbatch_args,
        };
        // Nothing hostile reaches the job script (issue 17 (2)).
        let problems = job.problems();
        if !problems.is_empty() {
            return Err(usage(problems.join("; ")));
        }
        let script = sbatch_script(&job);
        let path = script_path(&job, (now_ms() / 1000) as u64);
        let folder = path.parent().expect("the script lies in a folder");
        std::fs::create_dir_all(folder)
            .with_context(|| format!("cannot create {}", folder.display()))?;
        std::fs::write(&path, &script)
            .with_context(|| format!("cannot write {}", path.display()))?;
        if args.dry_run {
            print!("{script}");
            eprintln!(
                "dry run: script written to {}, not submitted (sbatch {} submits it)",
                path.display(),
                path.display()
            );
            store.close().await;
            return Ok(ExitCode::SUCCESS);
        }
        let job_id = submit(&path).map_err(anyhow::Error::from)?;
        let record = SlurmJob {
            job_id: job_id.clone(),
            workers: args.workers as i64,
            time_limit_s: time_limit_s as i64,
            partition: args.partition.clone(),
            account: args.account.clone(),
            submitted_at: now_ms(),
            tasks: None,
        };
        store
            .record_slurm_job(&args.name, &record, &script)
            .await
            .map_err(store_error)?;
        println!("{job_id}");
        eprintln!(
            "submitted Slurm job {job_id}: {} workers × {} CPUs for campaign '{}' ({pending} runs left), script {}",
            args.workers,
            threads_per_run,
            args.name,
            path.display()
        );
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// Databases that cluster jobs cannot use well.
fn warn_about(db: &DbLocation) {
    match db {
        DbLocation::Sqlite(_) => eprintln!(
            "warning: a SQLite database works for Slurm only when every task runs on this machine; on a cluster its file would sit on a network file system, where SQLite's locking is unreliable: use --db postgres://…"
        ),
        DbLocation::Postgres(_) if db.has_password() => eprintln!(
            "warning: the password is left out of the job script; the workers read it from ~/.pgpass (or PGPASSWORD)"
        ),
        DbLocation::Postgres(_) => {}
    }
}
