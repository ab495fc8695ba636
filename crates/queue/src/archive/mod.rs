//! Portable campaigns: `campaign export` writes one archive of a campaign,
//! `campaign import` loads it into another database (SQLite or PostgreSQL)
//! and its runs' files into that database's run directories, so `status`,
//! `report`, `results`, `show`, `logs` and workers carry on there.
//!
//! # The archive (format version 1)
//!
//! A gzip-compressed tar (`.tar.gz`) of regular files:
//!
//! | member | what |
//! |---|---|
//! | `campaign.json` | the campaign's rows ([`CampaignSnapshot`]): the `campaigns` row (with `spec_toml`, the campaign file as submitted), each run's `runs` row, its `attempts` rows and, once done, its `results` row (`result.json` as stored) |
//! | `runs/<run key>/run.log` | the run's log, of every run that has one |
//! | `runs/<run key>/result.json` | of every done run |
//! | `runs/<run key>/packing.json`, `packing.vtu`, `contacts.vtp`, `contacts.csv` | of done runs, with `--with-packings` |
//! | `runs/<run key>/checkpoint.bin` | of unfinished runs that have one, with `--with-checkpoints` |
//! | `manifest.json` | last: [`Manifest`], the format name and version, the campaign, when and by which build it was exported, the options, and the size and SHA-256 of every other member |
//!
//! Run files are named by the full run key, not by a run directory: the
//! importing side puts them where its own layout wants them
//! ([`crate::layout`]). A reader refuses a `version` above its
//! own ([`manifest::VERSION`]); a later version that only adds members or
//! fields keeps the rest of this layout.
//!
//! # Import
//!
//! Nothing is written before the whole archive has been read and every
//! member checked against the manifest ([`read`]), and before its runs have
//! been compared with the importing database ([`plan`]). Import only adds:
//! a run already present with the same spec is left as it is (importing
//! an archive twice changes nothing); one whose spec or result differs
//! refuses the whole import. The new rows go in with one transaction, the
//! files before its commit (and are removed again if it fails). Runs that
//! were running when exported come in queued with their lease cleared, as
//! if their worker had checkpointed and handed them back.

pub mod export;
pub mod import;
pub mod manifest;
pub mod plan;
pub mod read;

use std::path::PathBuf;

use crate::store::StoreError;

pub use crate::store::CampaignSnapshot;
pub use manifest::Manifest;

/// Why an export or an import did not happen. Every variant but
/// [`ArchiveError::Write`] and a store's SQL error is the user's to fix.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cannot read the archive {path}: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a campaign archive ({why}): give a file written by `campaign export`")]
    NotAnArchive { path: PathBuf, why: String },
    #[error(
        "the archive {path} is damaged: {member} {why}; nothing was imported: copy the archive again, or export the campaign again"
    )]
    Damaged {
        path: PathBuf,
        member: String,
        why: String,
    },
    #[error(
        "the archive {path} has format version {found}, newer than this build's {known}: import it with a newer campaign binary"
    )]
    NewerFormat {
        path: PathBuf,
        found: u32,
        known: u32,
    },
    #[error(
        "run {run} of campaign '{campaign}' is {state} but has no {file} in {dir}: pass --runs-dir where its run directories are{also}"
    )]
    MissingRunFile {
        campaign: String,
        run: String,
        state: &'static str,
        file: &'static str,
        dir: PathBuf,
        also: &'static str,
    },
    #[error("{0}")]
    Conflicts(plan::Conflicts),
    #[error(
        "{path} exists with other content than the archive's {member}: nothing was imported; move it away, or import with another --runs-dir"
    )]
    FileInTheWay { path: PathBuf, member: String },
    #[error(
        "cannot write the archive {path}: the folder {folder} does not exist: create it, or give --out a file in an existing folder"
    )]
    NoFolder { path: PathBuf, folder: PathBuf },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}
