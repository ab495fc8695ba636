//! `campaign results NAME --format csv|json|parquet [--out FILE]`: a
//! campaign's runs as data, one row per run (the table itself:
//! `granular_report::results_table`). Being binary, Parquet goes to
//! standard output only when that is not a terminal. `--out` files are
//! written atomically (temporary file, sync, rename).

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use super::queue::{DbArgs, runtime, store_error};
use super::{quiet, usage};
use crate::atomic_file::write_bytes_atomically;
use crate::campaign::store::Store;
use crate::report::results_table::ResultsTable;
use crate::run::result::RunResult;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Comma-separated values with a header row (RFC 4180 quoting).
    Csv,
    /// A JSON array of one object per run.
    Json,
    /// Apache Parquet (binary; typed, nullable columns): needs --out FILE
    /// or a pipe.
    Parquet,
}

#[derive(Debug, Args)]
pub struct ResultsArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Table format (parquet is binary: give --out FILE, or pipe standard
    /// output).
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub format: Format,
    /// Write the table to FILE (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

pub fn results(args: ResultsArgs) -> Result<ExitCode> {
    check_destination(
        args.format,
        args.out.as_deref(),
        std::io::stdout().is_terminal(),
    )?;
    let rt = runtime()?;
    let table = rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let status = store.status(Some(&args.name)).await.map_err(store_error)?;
        let results: BTreeMap<String, RunResult> = store
            .results(&args.name)
            .await
            .map_err(store_error)?
            .into_iter()
            .filter_map(|s| match s.result {
                Ok(r) => Some((s.run_key, r)),
                Err(why) => {
                    tracing::warn!(
                        "run {}: {why}; its result columns are left empty",
                        s.run_key
                    );
                    None
                }
            })
            .collect();
        store.close().await;
        let runs = status.into_iter().flat_map(|c| c.runs);
        Ok::<_, anyhow::Error>(ResultsTable::of(&args.name, runs, results))
    })?;
    let bytes = match args.format {
        Format::Csv => table.csv().into_bytes(),
        Format::Json => table.json().context("results as JSON")?.into_bytes(),
        Format::Parquet => table.parquet().context("results as Parquet")?,
    };
    match &args.out {
        Some(path) => {
            write_out(path, &bytes).map_err(|e| {
                usage(format!(
                    "cannot write {}: {e} (give --out a writable file)",
                    path.display()
                ))
            })?;
            if !quiet() {
                eprintln!(
                    "{} runs of '{}' written to {}",
                    table.rows.len(),
                    args.name,
                    path.display()
                );
            }
        }
        None => {
            let mut out = std::io::stdout().lock();
            out.write_all(&bytes)
                .and_then(|()| out.flush())
                .context("cannot write to standard output")?;
        }
    }
    // The command ends here: freeing the table's million cells one by one
    // took a tenth of its time for 10,000 runs.
    std::mem::forget(table);
    Ok(ExitCode::SUCCESS)
}

/// Binary Parquet goes to a file, or to standard output only when that is
/// not a terminal (a pipe or a redirection).
fn check_destination(format: Format, out: Option<&Path>, stdout_is_terminal: bool) -> Result<()> {
    if format == Format::Parquet && out.is_none() && stdout_is_terminal {
        return Err(usage(
            "--format parquet writes binary data, not for a terminal: give --out FILE, \
             or send standard output to a file or pipe (`> runs.parquet`)",
        ));
    }
    Ok(())
}

/// `bytes` into `path` atomically (a reader never sees half a table); a
/// path that exists and is no regular file (`/dev/stdout`, a FIFO) is
/// written in place, as a rename would replace it.
fn write_out(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => std::fs::write(path, bytes),
        _ => write_bytes_atomically(path, bytes),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parquet_is_refused_only_for_a_terminal() {
        let file = Path::new("runs.parquet");
        let err = check_destination(Format::Parquet, None, true).unwrap_err();
        assert!(err.to_string().contains("--out FILE"), "{err}");
        assert!(err.downcast_ref::<super::super::UsageError>().is_some());
        assert!(check_destination(Format::Parquet, None, false).is_ok());
        assert!(check_destination(Format::Parquet, Some(file), true).is_ok());
        assert!(check_destination(Format::Csv, None, true).is_ok());
    }
}
