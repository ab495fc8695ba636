//! The names of an archive's members and its manifest: what the archive
//! holds, with the size and SHA-256 of every member, so that a reader can
//! tell a complete, unaltered archive from a damaged one.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use granular_physics::run::dir::RunDir;

/// `format` of every campaign archive.
pub const FORMAT: &str = "granular-campaign archive";
/// The archive layout this build writes, and the newest it reads.
pub const VERSION: u32 = 1;
/// The manifest's member name (the archive's last member).
pub const MANIFEST: &str = "manifest.json";
/// The member holding the campaign's rows.
pub const SNAPSHOT: &str = "campaign.json";
/// The folder of the run files: `runs/<run key>/<file>`.
const RUNS: &str = "runs";

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// The layout's version ([`VERSION`] when written by this build).
    pub version: u32,
    /// The campaign's name.
    pub campaign: String,
    /// [Unix ms].
    pub exported_at: i64,
    /// Version of the build that wrote the archive.
    pub code_version: String,
    /// Whether finished runs' packing files are included.
    pub with_packings: bool,
    /// Whether unfinished runs' checkpoints are included.
    pub with_checkpoints: bool,
    /// Every member but the manifest, in archive order.
    pub members: Vec<MemberDigest>,
}

/// One member's path, size and checksum.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MemberDigest {
    pub path: String,
    pub bytes: u64,
    /// SHA-256 of the content (lower-case hex).
    pub sha256: String,
}

impl MemberDigest {
    pub fn of(path: String, content: &[u8]) -> MemberDigest {
        MemberDigest {
            path,
            bytes: content.len() as u64,
            sha256: sha256_hex(content),
        }
    }
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest: [u8; 32] = Sha256::digest(bytes).into();
    granular_physics::digest::hex(&digest)
}

/// A file of a run directory that an archive can carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RunFile {
    Log,
    Result,
    Packing,
    PackingVtu,
    ContactsVtp,
    ContactsCsv,
    Checkpoint,
}

impl RunFile {
    pub const ALL: [RunFile; 7] = [
        RunFile::Log,
        RunFile::Result,
        RunFile::Packing,
        RunFile::PackingVtu,
        RunFile::ContactsVtp,
        RunFile::ContactsCsv,
        RunFile::Checkpoint,
    ];

    /// What `--with-packings` adds.
    pub const PACKINGS: [RunFile; 4] = [
        RunFile::Packing,
        RunFile::PackingVtu,
        RunFile::ContactsVtp,
        RunFile::ContactsCsv,
    ];

    /// Where the file is in a run directory.
    pub fn path_in(self, dir: &RunDir) -> std::path::PathBuf {
        match self {
            RunFile::Log => dir.log(),
            RunFile::Result => dir.result(),
            RunFile::Packing => dir.packing(),
            RunFile::PackingVtu => dir.packing_vtu(),
            RunFile::ContactsVtp => dir.contacts_vtp(),
            RunFile::ContactsCsv => dir.contacts_csv(),
            RunFile::Checkpoint => dir.checkpoint(),
        }
    }

    /// The file's name, in a run directory and in the archive.
    pub fn name(self) -> &'static str {
        match self {
            RunFile::Log => "run.log",
            RunFile::Result => "result.json",
            RunFile::Packing => "packing.json",
            RunFile::PackingVtu => "packing.vtu",
            RunFile::ContactsVtp => "contacts.vtp",
            RunFile::ContactsCsv => "contacts.csv",
            RunFile::Checkpoint => "checkpoint.bin",
        }
    }
}

/// A member of an archive, by its path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Member {
    Manifest,
    Snapshot,
    RunFile { run_key: String, file: RunFile },
}

impl Member {
    /// The member a path names, or `None` for a path no campaign archive
    /// of this version holds.
    pub fn parse(path: &str) -> Option<Member> {
        match path {
            MANIFEST => return Some(Member::Manifest),
            SNAPSHOT => return Some(Member::Snapshot),
            _ => {}
        }
        let mut parts = path.split('/');
        let (Some(RUNS), Some(key), Some(name), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return None;
        };
        crate::guard::check_run_key(key).ok()?;
        let file = RunFile::ALL.into_iter().find(|f| f.name() == name)?;
        Some(Member::RunFile {
            run_key: key.to_string(),
            file,
        })
    }

    /// The member's path in the archive.
    pub fn path(&self) -> String {
        match self {
            Member::Manifest => MANIFEST.to_string(),
            Member::Snapshot => SNAPSHOT.to_string(),
            Member::RunFile { run_key, file } => format!("{RUNS}/{run_key}/{}", file.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn member_paths_read_back() {
        let key = "ab".repeat(32);
        for member in [
            Member::Manifest,
            Member::Snapshot,
            Member::RunFile {
                run_key: key.clone(),
                file: RunFile::Checkpoint,
            },
        ] {
            assert_eq!(Member::parse(&member.path()), Some(member));
        }
        for path in [
            "runs/../campaign.json",
            &format!("runs/{key}/spec.toml"),
            &format!("runs/{key}/x/run.log"),
            "/etc/passwd",
            &format!("../runs/{key}/run.log"),
        ] {
            assert_eq!(Member::parse(path), None, "{path}");
        }
    }

    #[test]
    fn run_file_names_are_the_run_directory_names() {
        let dir = RunDir::new("d");
        for f in RunFile::ALL {
            assert_eq!(f.path_in(&dir), std::path::Path::new("d").join(f.name()));
        }
    }

    #[test]
    fn digest_is_sha256() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
