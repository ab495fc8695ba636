//! `campaign cancel | retry | list`, and what every queue command shares:
//! the database flag, the async runtime, store and archive errors as exit
//! codes, campaign names from the command line.

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;

use super::usage;
use crate::campaign::archive::ArchiveError;
use crate::campaign::guard::check_name;
use crate::campaign::store::{DbLocation, Store, StoreError};

/// Database location shared by the queue commands.
#[derive(Debug, Args, Clone)]
pub struct DbArgs {
    /// Campaign database: a SQLite file, or a postgres://USER@HOST:PORT/DB
    /// URL for a database shared by many machines.
    #[arg(long, env = "CAMPAIGN_DB", default_value = "campaign.db")]
    pub db: DbLocation,
}

#[derive(Debug, Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub db: DbArgs,
    /// One JSON object ({"campaigns": [{name, total, queued, running, done,
    /// failed, cancelled}]}) instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct NameArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
}

#[derive(Debug, Args)]
pub struct RetryArgs {
    /// Campaign name.
    pub name: String,
    #[command(flatten)]
    pub db: DbArgs,
    /// Only failed runs (default: failed and cancelled).
    #[arg(long)]
    pub failed: bool,
    /// Start the runs over: their workers move each checkpoint aside
    /// (kept as checkpoint.bin.rejected-TIME) instead of resuming it.
    #[arg(long)]
    pub fresh: bool,
}

pub(super) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Store errors a user can act on exit with 2.
pub(super) fn store_error(e: StoreError) -> anyhow::Error {
    match e {
        StoreError::Sql { .. } | StoreError::Migrate { .. } | StoreError::Outage { .. } => e.into(),
        other => usage(other),
    }
}

/// Archive errors a user can act on exit with 2; failing to write, and a
/// store's own failures, with 1.
pub(super) fn archive_error(e: ArchiveError) -> anyhow::Error {
    match e {
        ArchiveError::Store(s) => store_error(s),
        ArchiveError::Write { .. } => e.into(),
        other => usage(other),
    }
}

/// A campaign name given on the command line, checked like one in a file.
pub(super) fn named(what: &str, name: Option<&str>) -> Result<()> {
    match name {
        Some(n) => check_name(n).map_err(|e| usage(format!("{what}: {e}"))),
        None => Ok(()),
    }
}

/// Writing commands on a database that must already exist.
pub(super) async fn open_writable_existing(db: &DbLocation) -> Result<Store> {
    if !db.may_exist() {
        return Err(store_error(StoreError::Missing(db.clone())));
    }
    Store::open_for_writing(db).await.map_err(store_error)
}

pub fn cancel(args: NameArgs) -> Result<ExitCode> {
    named("NAME", Some(&args.name))?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = open_writable_existing(&args.db.db).await?;
        let n = store.cancel(&args.name).await.map_err(store_error)?;
        println!("cancelled {n} runs of '{}'", args.name);
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn retry(args: RetryArgs) -> Result<ExitCode> {
    named("NAME", Some(&args.name))?;
    let rt = runtime()?;
    rt.block_on(async {
        let store = open_writable_existing(&args.db.db).await?;
        let n = store
            .retry(&args.name, args.failed, args.fresh)
            .await
            .map_err(store_error)?;
        println!("queued {n} runs of '{}' again", args.name);
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}

pub fn list(args: ListArgs) -> Result<ExitCode> {
    let rt = runtime()?;
    rt.block_on(async {
        let store = Store::open_existing(&args.db.db)
            .await
            .map_err(store_error)?;
        let status = store.status(None).await.map_err(store_error)?;
        if args.json {
            let campaigns: Vec<_> = status
                .iter()
                .map(|c| {
                    json!({
                        "name": c.name,
                        "total": c.total,
                        "queued": c.queued,
                        "running": c.running,
                        "done": c.done,
                        "failed": c.failed,
                        "cancelled": c.cancelled,
                    })
                })
                .collect();
            println!("{}", json!({ "campaigns": campaigns }));
        } else {
            println!(
                "{:<24} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9}",
                "campaign", "total", "queued", "running", "done", "failed", "cancelled"
            );
            for c in &status {
                println!(
                    "{:<24} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9}",
                    c.name, c.total, c.queued, c.running, c.done, c.failed, c.cancelled
                );
            }
        }
        store.close().await;
        Ok(ExitCode::SUCCESS)
    })
}
