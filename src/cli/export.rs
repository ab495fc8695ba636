//! `campaign export NAME --out FILE`: one archive of a campaign (format in
//! [`crate::campaign::archive`]) for `campaign import` on another database.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::queue::{DbArgs, archive_error, named, runtime, store_error};
use crate::campaign::archive::export::{ExportOptions, export as export_campaign};
use crate::campaign::store::Store;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// The archive to write (a gzip-compressed tar; replaced atomically if
    /// it exists).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Also the packing files of finished runs (packing.json, packing.vtu,
    /// contacts.vtp, contacts.csv), for `campaign plot`, `analyze` and the
    /// report's packing figure.
    #[arg(long)]
    pub with_packings: bool,
    /// Also the checkpoints of unfinished runs, so that they resume where
    /// they stopped on the importing side (without: they start over).
    #[arg(long)]
    pub with_checkpoints: bool,
    /// Where the run directories are (default: runs/ beside a SQLite
    /// database, ./runs for PostgreSQL).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

pub fn export(args: ExportArgs) -> Result<ExitCode> {
    named("NAME", Some(&args.name))?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let runs_dir = args
            .runs_dir
            .clone()
            .unwrap_or_else(|| store.location().default_runs_dir());
        let options = ExportOptions {
            with_packings: args.with_packings,
            with_checkpoints: args.with_checkpoints,
        };
        let exported = export_campaign(&store, &args.name, &runs_dir, &args.out, options).await;
        store.close().await;
        let s = exported.map_err(archive_error)?;
        println!(
            "exported campaign '{}' to {} ({} bytes): {} runs ({} done), {} run files{}",
            s.campaign,
            args.out.display(),
            s.bytes,
            s.runs,
            s.done,
            s.files,
            match s.checkpoints {
                0 => String::new(),
                n => format!(" ({n} checkpoints)"),
            }
        );
        Ok(ExitCode::SUCCESS)
    })
}
