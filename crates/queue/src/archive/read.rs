//! Reading an archive. [`VerifiedArchive::open`] reads every member once
//! and checks the whole archive against its manifest before anything may
//! be written; [`VerifiedArchive::read_run_files`] reads it a second time
//! for the run files to place, each checked again as it is read (the file
//! could have changed in between).

use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use flate2::read::GzDecoder;
use sha2::{Digest, Sha256};

use super::ArchiveError;
use super::manifest::{FORMAT, MANIFEST, Manifest, Member, MemberDigest, RunFile, VERSION};
use crate::store::CampaignSnapshot;

/// An archive whose every member matched its manifest when read.
#[derive(Debug, Clone)]
pub struct VerifiedArchive {
    pub path: PathBuf,
    pub manifest: Manifest,
    pub snapshot: CampaignSnapshot,
    /// Each run file's digest, by run key and file.
    pub run_files: BTreeMap<(String, RunFile), MemberDigest>,
}

/// A member's content as read: kept whole for the manifest and the
/// snapshot, only hashed for run files.
struct Read1 {
    digest: MemberDigest,
    kept: Option<Vec<u8>>,
}

impl VerifiedArchive {
    /// Read the archive at `path` and check it: a gzip-compressed tar of
    /// this format whose members are exactly those of its manifest, each
    /// of the size and SHA-256 the manifest gives, and whose run files
    /// belong to runs of its campaign. Writes nothing.
    pub fn open(path: &Path) -> Result<VerifiedArchive, ArchiveError> {
        let damaged = |member: &str, why: String| ArchiveError::Damaged {
            path: path.to_path_buf(),
            member: member.to_string(),
            why,
        };
        let mut tar = open_tar(path)?;
        let mut read: Vec<(String, Read1)> = Vec::new();
        let entries = tar.entries().map_err(|e| not_an_archive(path, &e))?;
        for entry in entries {
            let mut entry = entry.map_err(|e| match read.last() {
                None => not_an_archive(path, &e),
                Some((last, _)) => damaged(&format!("the member after {last}"), describe(&e)),
            })?;
            let name = member_name(path, &entry)?;
            let keep = matches!(
                Member::parse(&name),
                Some(Member::Manifest | Member::Snapshot)
            );
            let content =
                read_member(&mut entry, &name, keep).map_err(|e| damaged(&name, describe(&e)))?;
            if read.iter().any(|(n, _)| *n == name) {
                return Err(damaged(&name, "appears twice".into()));
            }
            read.push((name, content));
        }
        // The gzip trailer's CRC is checked only once the decoder reaches
        // the end of the stream: read what follows the tar's end marker.
        std::io::copy(&mut tar.into_inner(), &mut std::io::sink()).map_err(|e| {
            let last = read
                .last()
                .map_or("its start".to_string(), |(n, _)| n.clone());
            damaged(
                &format!("the end of the archive (after {last})"),
                describe(&e),
            )
        })?;

        let manifest_bytes = read
            .iter()
            .find(|(n, _)| n == MANIFEST)
            .and_then(|(_, r)| r.kept.clone())
            .ok_or_else(|| {
                damaged(
                    MANIFEST,
                    "is missing (the archive is cut short, or was not written by campaign export)"
                        .into(),
                )
            })?;
        let manifest: Manifest = serde_json::from_slice(&manifest_bytes)
            .map_err(|e| damaged(MANIFEST, format!("does not read ({e})")))?;
        if manifest.format != FORMAT {
            return Err(ArchiveError::NotAnArchive {
                path: path.to_path_buf(),
                why: format!("its manifest's format is '{}'", manifest.format),
            });
        }
        if manifest.version > VERSION {
            return Err(ArchiveError::NewerFormat {
                path: path.to_path_buf(),
                found: manifest.version,
                known: VERSION,
            });
        }
        check_members(&manifest, &read).map_err(|(member, why)| damaged(&member, why))?;

        let snapshot_bytes = read
            .iter()
            .find_map(|(n, r)| (Member::parse(n) == Some(Member::Snapshot)).then_some(r))
            .and_then(|r| r.kept.clone())
            .ok_or_else(|| damaged(super::manifest::SNAPSHOT, "is missing".into()))?;
        let snapshot: CampaignSnapshot = serde_json::from_slice(&snapshot_bytes)
            .map_err(|e| damaged(super::manifest::SNAPSHOT, format!("does not read ({e})")))?;
        check_snapshot(&manifest, &snapshot)
            .map_err(|why| damaged(super::manifest::SNAPSHOT, why))?;

        let keys: HashSet<&str> = snapshot.runs.iter().map(|r| r.run_key.as_str()).collect();
        let mut run_files = BTreeMap::new();
        for (name, r) in &read {
            if let Some(Member::RunFile { run_key, file }) = Member::parse(name) {
                if !keys.contains(run_key.as_str()) {
                    return Err(damaged(name, "belongs to no run of the campaign".into()));
                }
                run_files.insert((run_key, file), r.digest.clone());
            }
        }
        Ok(VerifiedArchive {
            path: path.to_path_buf(),
            manifest,
            snapshot,
            run_files,
        })
    }

    /// Read the archive again and hand each run file in `wanted` to
    /// `place`, whole, once its size and SHA-256 match the manifest again.
    pub fn read_run_files(
        &self,
        wanted: &HashSet<(String, RunFile)>,
        mut place: impl FnMut(&str, RunFile, &[u8]) -> Result<(), ArchiveError>,
    ) -> Result<(), ArchiveError> {
        let damaged = |member: &str, why: String| ArchiveError::Damaged {
            path: self.path.clone(),
            member: member.to_string(),
            why,
        };
        let changed = |member: &str| {
            damaged(
                member,
                "changed since the archive was checked (is it being written?)".into(),
            )
        };
        let mut tar = open_tar(&self.path)?;
        let entries = tar.entries().map_err(|e| not_an_archive(&self.path, &e))?;
        for entry in entries {
            let mut entry = entry.map_err(|e| damaged("a member", describe(&e)))?;
            let name = member_name(&self.path, &entry)?;
            let Some(Member::RunFile { run_key, file }) = Member::parse(&name) else {
                continue;
            };
            let key = (run_key, file);
            if !wanted.contains(&key) {
                continue;
            }
            let content =
                read_member(&mut entry, &name, true).map_err(|e| damaged(&name, describe(&e)))?;
            let bytes = content.kept.unwrap_or_default();
            if self.run_files.get(&key) != Some(&content.digest) {
                return Err(changed(&name));
            }
            place(&key.0, file, &bytes)?;
        }
        Ok(())
    }
}

fn open_tar(path: &Path) -> Result<tar::Archive<GzDecoder<BufReader<File>>>, ArchiveError> {
    let file = File::open(path).map_err(|source| ArchiveError::Unreadable {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(tar::Archive::new(GzDecoder::new(BufReader::new(file))))
}

fn not_an_archive(path: &Path, e: &std::io::Error) -> ArchiveError {
    ArchiveError::NotAnArchive {
        path: path.to_path_buf(),
        why: format!("not a gzip-compressed tar: {e}"),
    }
}

/// A member's path, refused unless it is a plain file with a UTF-8 name.
fn member_name<R: Read>(path: &Path, entry: &tar::Entry<'_, R>) -> Result<String, ArchiveError> {
    let name = entry
        .path()
        .ok()
        .and_then(|p| p.to_str().map(str::to_string))
        .unwrap_or_else(|| String::from_utf8_lossy(&entry.path_bytes()).to_string());
    if entry.header().entry_type() != tar::EntryType::Regular {
        return Err(ArchiveError::Damaged {
            path: path.to_path_buf(),
            member: name,
            why: "is not a plain file (campaign archives hold files only)".into(),
        });
    }
    Ok(name)
}

/// Size and SHA-256 of a member's content, and the content if `keep`.
fn read_member(entry: &mut impl Read, name: &str, keep: bool) -> std::io::Result<Read1> {
    let mut hasher = Sha256::new();
    let mut kept = keep.then(Vec::new);
    let mut bytes = 0u64;
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = entry.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        if let Some(k) = kept.as_mut() {
            k.extend_from_slice(&buf[..n]);
        }
        bytes += n as u64;
    }
    let digest: [u8; 32] = hasher.finalize().into();
    Ok(Read1 {
        digest: MemberDigest {
            path: name.to_string(),
            bytes,
            sha256: granular_physics::digest::hex(&digest),
        },
        kept,
    })
}

/// What went wrong reading a member, for a message.
fn describe(e: &std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        "is cut short (the archive is truncated)".into()
    } else {
        format!("cannot be read ({e})")
    }
}

/// Every member read is the manifest or one it lists, of its size and
/// checksum, and none it lists is missing: else the member and why.
fn check_members(manifest: &Manifest, read: &[(String, Read1)]) -> Result<(), (String, String)> {
    for (name, r) in read {
        if name == MANIFEST {
            continue;
        }
        let Some(listed) = manifest.members.iter().find(|m| m.path == *name) else {
            let why = if Member::parse(name).is_none() {
                "is not a member a campaign archive holds, nor listed in its manifest"
            } else {
                "is not listed in the manifest"
            };
            return Err((name.clone(), why.into()));
        };
        if (listed.bytes, &listed.sha256) != (r.digest.bytes, &r.digest.sha256) {
            return Err((
                name.clone(),
                format!(
                    "does not match the manifest: it has {} bytes with SHA-256 {}, the manifest says {} bytes with SHA-256 {}",
                    r.digest.bytes, r.digest.sha256, listed.bytes, listed.sha256
                ),
            ));
        }
    }
    for listed in &manifest.members {
        if !read.iter().any(|(n, _)| *n == listed.path) {
            return Err((
                listed.path.clone(),
                "is listed in the manifest but missing from the archive".into(),
            ));
        }
    }
    Ok(())
}

/// The snapshot is of the manifest's campaign, with valid names and keys,
/// each run once.
fn check_snapshot(manifest: &Manifest, snapshot: &CampaignSnapshot) -> Result<(), String> {
    let name = &snapshot.campaign.name;
    if *name != manifest.campaign {
        return Err(format!(
            "holds campaign '{name}', the manifest says '{}'",
            manifest.campaign
        ));
    }
    crate::guard::check_name(name)?;
    let mut keys = HashSet::new();
    for run in &snapshot.runs {
        crate::guard::check_run_key(&run.run_key)?;
        if !keys.insert(run.run_key.as_str()) {
            return Err(format!("holds run {} twice", run.run_key));
        }
    }
    Ok(())
}
