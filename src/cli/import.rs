//! `campaign import FILE`: an archive of `campaign export` into this
//! database and its run directories; checked whole before anything is
//! written, idempotent, refused where its runs conflict with this
//! database's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use super::queue::{DbArgs, archive_error, runtime, store_error};
use crate::campaign::archive::import::import as import_archive;
use crate::campaign::archive::read::VerifiedArchive;
use crate::campaign::store::{DbLocation, Store, StoreError};

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The archive, written by `campaign export`.
    pub file: PathBuf,
    #[command(flatten)]
    pub db: DbArgs,
    /// Where the run directories go (default: runs/ beside a SQLite
    /// database, ./runs for PostgreSQL): give the --runs-dir the workers
    /// and `campaign report` of this database use.
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

pub fn import(args: ImportArgs) -> Result<ExitCode> {
    // Nothing is opened, let alone written, before the archive checks out.
    let archive = VerifiedArchive::open(&args.file).map_err(archive_error)?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = open(&args.db.db).await?;
        let runs_dir = args
            .runs_dir
            .clone()
            .unwrap_or_else(|| store.location().default_runs_dir());
        let imported = import_archive(&store, &archive, &runs_dir).await;
        store.close().await;
        let s = imported.map_err(archive_error)?;
        if s.added == 0 {
            println!(
                "nothing imported: the {} runs of campaign '{}' in {} are already in {}",
                s.present,
                s.campaign,
                args.file.display(),
                args.db.db
            );
        } else {
            println!(
                "imported campaign '{}' into {}: {} runs added ({} done{}), {} already present; {} run files into {}",
                s.campaign,
                args.db.db,
                s.added,
                s.added_done,
                match s.handed_back {
                    0 => String::new(),
                    n => format!(", {n} that were running queued again"),
                },
                s.present,
                s.files,
                s.campaign_dir.display()
            );
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// The database to import into: an existing one of the current schema as
/// it is (a refused import must leave it byte-identical); a new or older
/// one is created or migrated first, as `submit` does.
async fn open(db: &DbLocation) -> Result<Store> {
    match Store::open_existing(db).await {
        Ok(store) => Ok(store),
        Err(StoreError::Missing(_) | StoreError::Empty(_) | StoreError::OlderSchema { .. }) => {
            Store::open_for_writing(db).await.map_err(store_error)
        }
        Err(e) => Err(store_error(e)),
    }
}
