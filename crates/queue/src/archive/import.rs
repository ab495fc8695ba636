//! `campaign import`: a verified archive ([`super::read`]) into a
//! database and its run directories, as [`super::plan`] decides. The files
//! of the new runs are placed inside the rows' write transaction, before
//! it commits, and removed again when anything fails, so a refused or
//! failed import leaves the database and the run directories as they were.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use super::ArchiveError;
use super::manifest::{Member, RunFile, sha256_hex};
use super::plan::{Conflicts, plan};
use super::read::VerifiedArchive;
use crate::layout::checked_run_dir;
use crate::queue::RunState;
use crate::store::{Store, now_ms};

/// What an import did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImportSummary {
    pub campaign: String,
    /// Runs added, and how many of them are done.
    pub added: usize,
    pub added_done: usize,
    /// Added runs that were running when exported, now queued.
    pub handed_back: usize,
    /// Runs of the archive that were already here (left as they were).
    pub present: usize,
    /// Run files written, and the folder of the campaign's run directories.
    pub files: usize,
    pub campaign_dir: PathBuf,
}

/// Where each run file to write goes, by run key and file.
type Placements = HashMap<(String, RunFile), PathBuf>;

/// Import `archive` into `store`, its run files into the run directories
/// under `runs_dir`.
pub async fn import(
    store: &Store,
    archive: &VerifiedArchive,
    runs_dir: &Path,
) -> Result<ImportSummary, ArchiveError> {
    let name = archive.snapshot.campaign.name.clone();
    let here = store.snapshot_if_present(&name).await?;
    let plan = plan(
        &archive.snapshot,
        archive.manifest.exported_at,
        here.as_ref(),
        now_ms(),
    )
    .map_err(|list| {
        ArchiveError::Conflicts(Conflicts {
            campaign: name.clone(),
            db: store.location().to_string(),
            list,
        })
    })?;
    let campaign_dir = runs_dir.join(&name);
    let mut summary = ImportSummary {
        campaign: name.clone(),
        added: plan.new_runs.len(),
        added_done: plan
            .new_runs
            .iter()
            .filter(|r| r.state == RunState::Done)
            .count(),
        handed_back: plan.handed_back,
        present: plan.present,
        files: 0,
        campaign_dir,
    };
    if plan.new_runs.is_empty() && plan.new_campaign.is_none() {
        return Ok(summary);
    }
    let new_keys: HashSet<&str> = plan.new_runs.iter().map(|r| r.run_key.as_str()).collect();
    let placements = placements(archive, &new_keys, runs_dir)?;
    let wanted: HashSet<(String, RunFile)> = placements.keys().cloned().collect();
    let mut placed = Placed::default();
    let written = store
        .add_runs(
            &archive.snapshot.campaign,
            &plan.new_runs,
            &archive.snapshot.refine_rounds,
            || {
                archive.read_run_files(&wanted, |run_key, file, bytes| {
                    match placements.get(&(run_key.to_string(), file)) {
                        Some(dest) => placed.write(dest, bytes),
                        None => Ok(()),
                    }
                })
            },
        )
        .await;
    match written {
        Ok(Ok(())) => {
            summary.files = placed.files.len();
            Ok(summary)
        }
        Ok(Err(e)) => {
            placed.undo();
            Err(e)
        }
        Err(e) => {
            placed.undo();
            Err(e.into())
        }
    }
}

/// Where each run file of the new runs goes. A file already there with the
/// same content is left (and not written); one with other content is an
/// error, found before anything is written.
fn placements(
    archive: &VerifiedArchive,
    new_keys: &HashSet<&str>,
    runs_dir: &Path,
) -> Result<Placements, ArchiveError> {
    let campaign = &archive.snapshot.campaign.name;
    let mut out = Placements::new();
    for ((run_key, file), digest) in &archive.run_files {
        if !new_keys.contains(run_key.as_str()) {
            continue;
        }
        let dir = checked_run_dir(runs_dir, campaign, run_key).map_err(|why| {
            ArchiveError::NotAnArchive {
                path: archive.path.clone(),
                why,
            }
        })?;
        let dest = file.path_in(&granular_physics::run::dir::RunDir::new(dir));
        match std::fs::read(&dest) {
            Ok(existing) if sha256_hex(&existing) == digest.sha256 => continue,
            Ok(_) => {
                return Err(ArchiveError::FileInTheWay {
                    path: dest,
                    member: Member::RunFile {
                        run_key: run_key.clone(),
                        file: *file,
                    }
                    .path(),
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(ArchiveError::Write { path: dest, source }),
        }
        out.insert((run_key.clone(), *file), dest);
    }
    Ok(out)
}

/// The files and folders an import created, to remove if it fails.
#[derive(Debug, Default)]
struct Placed {
    files: Vec<PathBuf>,
    /// Outermost first.
    dirs: Vec<PathBuf>,
}

impl Placed {
    /// Write `bytes` to `dest` atomically, creating its folders.
    fn write(&mut self, dest: &Path, bytes: &[u8]) -> Result<(), ArchiveError> {
        let failed = |source| ArchiveError::Write {
            path: dest.to_path_buf(),
            source,
        };
        if let Some(parent) = dest.parent() {
            let mut missing: Vec<PathBuf> = parent
                .ancestors()
                .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
                .map(Path::to_path_buf)
                .collect();
            missing.reverse();
            std::fs::create_dir_all(parent).map_err(failed)?;
            self.dirs.extend(missing);
        }
        granular_physics::atomic_file::write_bytes_atomically(dest, bytes).map_err(failed)?;
        self.files.push(dest.to_path_buf());
        Ok(())
    }

    /// Remove what was created (folders only where they are empty again).
    fn undo(&self) {
        for f in &self.files {
            let _ = std::fs::remove_file(f);
        }
        for d in self.dirs.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }
}
