//! `campaign plot RUN [--out DIR]`: one run's figures — P(f) of its element
//! contacts and particle pairs with the fits, P(i), and its packing
//! coloured by the stress invariant — as PNG and SVG.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::inspect::resolve;
use super::queue::{DbArgs, runtime, store_error};
use super::usage;
use crate::campaign::layout::run_dir;
use crate::campaign::store::Store;
use crate::dem::packing::Packing;
use crate::report::figures::write_run_figures;
use crate::run::dir::RunDir;
use crate::run::result::RunResult;

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The run: a run directory (one with result.json, e.g. the --out of
    /// `campaign run`), or a run of the database: its key (hex), a unique
    /// prefix of it, or CAMPAIGN:domain:psi:seed (e.g. demo:3d:0.419:1).
    pub run: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Where the run directories are (default: runs/ beside a SQLite
    /// database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Directory for plot_pf, plot_pi and plot_packing (.png and .svg)
    /// (default: the run directory).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

pub fn plot(args: PlotArgs) -> Result<ExitCode> {
    let given = PathBuf::from(&args.run);
    let dir = if given.join("result.json").is_file() {
        given
    } else {
        let runs_dir = args
            .runs_dir
            .clone()
            .unwrap_or_else(|| args.db.db.default_runs_dir());
        let run = runtime()?.block_on(async {
            let store = Store::open_existing(&args.db.db)
                .await
                .map_err(store_error)?;
            let run = resolve(&store, &args.run).await;
            store.close().await;
            run
        })?;
        run_dir(&runs_dir, &run.campaign, &run.run_key)
    };
    let files = RunDir::new(&dir);
    let text = std::fs::read_to_string(files.result()).map_err(|e| {
        usage(format!(
            "{} cannot be read ({e}): the run has not finished; `campaign show RUN` says its state",
            files.result().display()
        ))
    })?;
    let result = RunResult::from_json(&text).map_err(|e| {
        usage(format!(
            "{} is not a result of this version ({e}); `campaign analyze {}` rewrites it",
            files.result().display(),
            dir.display()
        ))
    })?;
    let packing: Option<Packing> = std::fs::read_to_string(files.packing())
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if packing.is_none() {
        tracing::warn!(
            "{} is missing or unreadable: no packing figure",
            files.packing().display()
        );
    }
    let out = args.out.clone().unwrap_or_else(|| dir.clone());
    std::fs::create_dir_all(&out).map_err(|e| {
        usage(format!(
            "cannot create {}: {e} (give --out a writable directory)",
            out.display()
        ))
    })?;
    let figures = write_run_figures(&result, packing.as_ref(), &out)
        .map_err(|e| anyhow::anyhow!("cannot draw the figures: {e}"))?;
    let mut stdout = std::io::stdout().lock();
    for f in &figures {
        writeln!(stdout, "{}\n{}", f.png.display(), f.svg.display())
            .context("cannot write to standard output")?;
    }
    Ok(ExitCode::SUCCESS)
}
