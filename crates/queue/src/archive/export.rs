//! `campaign export`: a campaign's rows from the store and its runs' files
//! from their run directories, written as one archive (format in
//! [`super`]), atomically: a reader sees the old file or the whole new one.

use std::io::Write;
use std::path::{Path, PathBuf};

use flate2::Compression;
use flate2::write::GzEncoder;

use super::ArchiveError;
use super::manifest::{
    FORMAT, MANIFEST, Manifest, Member, MemberDigest, RunFile, SNAPSHOT, VERSION,
};
use crate::layout::run_dir;
use crate::queue::RunState;
use crate::store::{CampaignSnapshot, RunRow, Store, now_ms};
use granular_physics::run::dir::RunDir;

/// What goes into an archive besides the rows, logs and results.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportOptions {
    /// Finished runs' packing files ([`RunFile::PACKINGS`]).
    pub with_packings: bool,
    /// Unfinished runs' checkpoints.
    pub with_checkpoints: bool,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    pub campaign: String,
    pub runs: usize,
    pub done: usize,
    /// Run files in the archive.
    pub files: usize,
    /// Checkpoints among them.
    pub checkpoints: usize,
    /// Size of the archive [bytes].
    pub bytes: u64,
}

/// A run file to archive, and whether a run of its state must have it.
struct Source {
    member: Member,
    path: PathBuf,
    required: bool,
}

/// Write campaign `name` of `store`, with the files of its run directories
/// under `runs_dir`, to the archive `out`.
pub async fn export(
    store: &Store,
    name: &str,
    runs_dir: &Path,
    out: &Path,
    options: ExportOptions,
) -> Result<ExportSummary, ArchiveError> {
    let folder = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !folder.is_dir() {
        return Err(ArchiveError::NoFolder {
            path: out.to_path_buf(),
            folder: folder.to_path_buf(),
        });
    }
    let snapshot = store.snapshot(name).await?;
    let mut sources = Vec::new();
    for run in &snapshot.runs {
        sources.extend(sources_of(&snapshot.campaign.name, run, runs_dir, options)?);
    }
    let manifest = Manifest {
        format: FORMAT.to_string(),
        version: VERSION,
        campaign: snapshot.campaign.name.clone(),
        exported_at: now_ms(),
        code_version: granular_stamp::CODE_VERSION.to_string(),
        with_packings: options.with_packings,
        with_checkpoints: options.with_checkpoints,
        members: Vec::new(),
    };
    let (files, checkpoints) =
        write_archive(out, &snapshot, &sources, manifest).map_err(|source| {
            ArchiveError::Write {
                path: out.to_path_buf(),
                source,
            }
        })?;
    Ok(ExportSummary {
        campaign: snapshot.campaign.name.clone(),
        runs: snapshot.runs.len(),
        done: snapshot
            .runs
            .iter()
            .filter(|r| r.state == RunState::Done)
            .count(),
        files,
        checkpoints,
        bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
    })
}

/// The files of one run that go into the archive: `run.log` (required of
/// a done run), a done run's `result.json` (required) and, with
/// `--with-packings`, its packing files (`packing.json` required); with
/// `--with-checkpoints`, an unfinished run's `checkpoint.bin`. A required
/// file that is missing is an error naming the run and the folder looked
/// in.
fn sources_of(
    campaign: &str,
    run: &RunRow,
    runs_dir: &Path,
    options: ExportOptions,
) -> Result<Vec<Source>, ArchiveError> {
    let dir = RunDir::new(run_dir(runs_dir, campaign, &run.run_key));
    let done = run.state == RunState::Done;
    let mut wanted = vec![(RunFile::Log, done)];
    if done {
        wanted.push((RunFile::Result, true));
        if options.with_packings {
            wanted.extend(RunFile::PACKINGS.map(|f| (f, f == RunFile::Packing)));
        }
    } else if options.with_checkpoints {
        wanted.push((RunFile::Checkpoint, false));
    }
    let mut sources = Vec::new();
    for (file, required) in wanted {
        let path = file.path_in(&dir);
        if !path.exists() {
            if required {
                return Err(ArchiveError::MissingRunFile {
                    campaign: campaign.to_string(),
                    run: run.run_key.clone(),
                    state: run.state.name(),
                    file: file.name(),
                    dir: dir.path().to_path_buf(),
                    also: if RunFile::PACKINGS.contains(&file) {
                        " (or export without --with-packings)"
                    } else {
                        ""
                    },
                });
            }
            continue;
        }
        sources.push(Source {
            member: Member::RunFile {
                run_key: run.run_key.clone(),
                file,
            },
            path,
            required,
        });
    }
    Ok(sources)
}

/// Write the archive atomically: the snapshot, each source file as read
/// now (an optional one that vanished meanwhile, such as the checkpoint of
/// a run that just finished, is left out), then the manifest of them all.
/// Returns the run files written and how many are checkpoints.
fn write_archive(
    out: &Path,
    snapshot: &CampaignSnapshot,
    sources: &[Source],
    mut manifest: Manifest,
) -> std::io::Result<(usize, usize)> {
    let mtime = (manifest.exported_at / 1000).max(0) as u64;
    let mut counts = (0, 0);
    granular_physics::atomic_file::write_atomically(out, |w| {
        let mut tar = tar::Builder::new(GzEncoder::new(w, Compression::default()));
        let mut append = |path: &str, content: &[u8]| -> std::io::Result<MemberDigest> {
            let mut header = tar::Header::new_gnu();
            header.set_size(content.len() as u64);
            header.set_mode(0o644);
            header.set_mtime(mtime);
            header.set_entry_type(tar::EntryType::Regular);
            tar.append_data(&mut header, path, content)?;
            Ok(MemberDigest::of(path.to_string(), content))
        };
        let rows = serde_json::to_vec_pretty(snapshot).map_err(std::io::Error::other)?;
        manifest.members.push(append(SNAPSHOT, &rows)?);
        for source in sources {
            let content = match std::fs::read(&source.path) {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound && !source.required => continue,
                Err(e) => {
                    return Err(std::io::Error::new(
                        e.kind(),
                        format!("cannot read {}: {e}", source.path.display()),
                    ));
                }
            };
            manifest
                .members
                .push(append(&source.member.path(), &content)?);
            counts.0 += 1;
            if matches!(
                source.member,
                Member::RunFile {
                    file: RunFile::Checkpoint,
                    ..
                }
            ) {
                counts.1 += 1;
            }
        }
        let listing = serde_json::to_vec_pretty(&manifest).map_err(std::io::Error::other)?;
        append(MANIFEST, &listing)?;
        tar.into_inner()?.finish()?.flush()
    })?;
    Ok(counts)
}
