//! `campaign calibrate`: measure this machine's particle-step rates
//! (spheres, crosses, stars on 1 and 2 threads; about a minute at most) and
//! store them for `campaign plan`, `submit --dry-run` and the ETAs.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::queue::DbArgs;
use super::quiet;
use crate::campaign::calibrate::calibrate as measure;
use crate::campaign::calibration::{beside_db, in_cache, save};

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Store the calibration beside this SQLite database
    /// (`calibration/HOST.json` in its folder) instead of in the user's
    /// cache directory.
    #[arg(long)]
    pub beside_db: bool,
    #[command(flatten)]
    pub db: DbArgs,
    /// Write it to this file instead; it is read back only from the two
    /// places above (default: the cache directory, or beside the database
    /// with --beside-db).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the calibration as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn calibrate(args: CalibrateArgs) -> Result<ExitCode> {
    let host = crate::campaign::worker::this_host();
    let file = match (&args.out, args.beside_db) {
        (Some(out), _) => out.clone(),
        (None, true) => beside_db(&args.db.db, &host).ok_or_else(|| {
            super::usage(format!(
                "--beside-db needs a SQLite database, not {}: leave it out to store the calibration in the cache directory",
                args.db.db
            ))
        })?,
        (None, false) => in_cache(&host).ok_or_else(|| {
            super::usage(
                "no cache directory: neither XDG_CACHE_HOME nor HOME is set; give --out FILE or --beside-db"
                    .to_string(),
            )
        })?,
    };
    if !quiet() {
        eprintln!(
            "calibrating {host}: small settled scenes stepped on 1 and 2 threads (at most about a minute; the rates are only as quiet as the machine is now)"
        );
    }
    let mut say = |line: &str| {
        if !quiet() {
            eprintln!("  {line}");
        }
    };
    let calibration = measure(&host, &mut say).map_err(anyhow::Error::msg)?;
    save(&calibration, &file).with_context(|| format!("cannot write {}", file.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&calibration)?);
    }
    if !quiet() {
        eprintln!("stored in {}", file.display());
    }
    Ok(ExitCode::SUCCESS)
}
