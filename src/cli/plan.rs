//! `campaign plan FILE`: the runs of a campaign file and what they will
//! cost, before anything runs or is written.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::usage;
use crate::campaign::plan::{plan_campaign, render_plan};
use crate::campaign::spec::load_campaign;

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Campaign file (TOML).
    pub file: PathBuf,
    /// One JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Warn about runs predicted to take longer than this [h].
    #[arg(long)]
    pub max_hours: Option<f64>,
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
    let campaign = load_campaign(&args.file).map_err(usage)?;
    let plan = plan_campaign(&campaign, args.max_hours).map_err(usage)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&plan)?);
    } else {
        print!("{}", render_plan(&plan));
    }
    Ok(ExitCode::SUCCESS)
}
