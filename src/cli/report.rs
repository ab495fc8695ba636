//! `campaign report`: each campaign's report files, and its summary as text
//! or JSON.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use serde_json::json;

use super::queue::{DbArgs, named, runtime, store_error};
use super::{quiet, usage};
use crate::campaign::guard::{child_of, cut, quoted};
use crate::campaign::store::Store;
use crate::report::{Report, ReportError, report_campaign_with_runs, terminal_summary};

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
        if let Some(out) = &args.out
            && out.exists()
            && !out.is_dir()
        {
            return Err(usage(format!(
                "--out {}: that is a file, and the report is a folder of files: give a folder (it is made if missing)",
                out.display()
            )));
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

pub(super) fn default_report_dir(name: &str) -> Result<PathBuf> {
    child_of(Path::new("report"), name).map_err(usage)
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
pub(super) async fn write_report(
    store: &Store,
    name: &str,
    out: &Path,
    runs_dir: &Path,
) -> Result<()> {
    let report = build_report(store, name, out, runs_dir).await?;
    print!("{}", terminal_summary(&report));
    Ok(())
}
