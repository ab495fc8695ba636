//! `campaign plan FILE`: the runs of a campaign file and what they will
//! cost, before anything runs or is written.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::queue::{DbArgs, runtime};
use super::usage;
use crate::campaign::plan::{PlanPool, plan_campaign, render_plan};
use crate::campaign::rates::Rates;
use crate::campaign::spec::load_campaign;
use crate::campaign::store::{DbLocation, Store};

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Campaign file (TOML).
    pub file: PathBuf,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Warn about runs predicted to take longer than this [h] (default: no
    /// limit, no such warning).
    #[arg(long)]
    pub max_hours: Option<f64>,
    /// Runs at once, as `submit --jobs` (default: cores / threads per run).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Threads per run, as `submit --threads-per-run` (default: the
    /// campaign's threads_per_run).
    #[arg(long)]
    pub threads_per_run: Option<usize>,
    /// The database whose finished runs on this host give the rates (read
    /// only, and only if it exists; then this host's calibration, then the
    /// built-in rates).
    #[command(flatten)]
    pub db: DbArgs,
}

/// Print the plan of a campaign file; touches no database.
pub fn plan(args: PlanArgs) -> Result<ExitCode> {
    if let Some(h) = args.max_hours
        && !(h.is_finite() && h > 0.0)
    {
        return Err(usage(format!(
            "--max-hours {h} must be a positive number of hours"
        )));
    }
    check_pool_flags(args.jobs, args.threads_per_run).map_err(usage)?;
    let campaign = load_campaign(&args.file).map_err(usage)?;
    let pool = PlanPool::for_this_machine(&campaign, args.threads_per_run, args.jobs);
    let rates = rates_for(&args.db.db)?;
    let plan = plan_campaign(&campaign, args.max_hours, pool, &rates).map_err(usage)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&plan)?);
    } else {
        print!("{}", render_plan(&plan));
    }
    Ok(ExitCode::SUCCESS)
}

/// The rates a plan made here uses ([`crate::campaign::rates`]): the
/// finished runs of `db` on this host where `db` exists and opens, this
/// host's calibration (beside `db`, else in the cache directory), the
/// built-in rates. A database that does not open is passed over with a
/// warning saying why; nothing is created or written.
pub(super) fn rates_for(db: &DbLocation) -> Result<Rates> {
    let host = crate::campaign::worker::this_host();
    let fallback = || Rates {
        calibration: crate::campaign::calibration::load(Some(db), &host),
        host: host.clone(),
        ..Rates::built_in()
    };
    if !db.may_exist() {
        return Ok(fallback());
    }
    let rt = runtime()?;
    Ok(rt.block_on(async {
        match Store::open_existing(db).await {
            Ok(store) => {
                let rates = store.rates().await;
                store.close().await;
                rates.unwrap_or_else(|e| {
                    tracing::warn!(
                        "the finished runs of {db} do not read ({e}): their rates are not used"
                    );
                    fallback()
                })
            }
            Err(e) => {
                tracing::warn!("{e}: the plan does not use its finished runs' rates");
                fallback()
            }
        }
    }))
}

/// The checks `submit` makes of `--jobs` and `--threads-per-run`.
pub(super) fn check_pool_flags(
    jobs: Option<usize>,
    threads_per_run: Option<usize>,
) -> Result<(), String> {
    if let Some(t) = threads_per_run {
        crate::campaign::guard::check_threads("--threads-per-run", t)?;
    }
    if let Some(j) = jobs {
        if j == 0 {
            return Err("--jobs must be at least 1".into());
        }
        if j > crate::campaign::guard::MAX_THREADS {
            return Err(format!(
                "--jobs {j} is more than {} runs at once: give fewer",
                crate::campaign::guard::MAX_THREADS
            ));
        }
    }
    Ok(())
}
