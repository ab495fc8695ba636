//! Versioned, checksummed checkpoint files, so that an interrupted DEM run
//! resumes bit-identically.
//!
//! This module only provides the container; the caller defines the state
//! type `T` (anything `Serialize` + `DeserializeOwned`). The file layout is:
//!
//! | bytes | content                                                    |
//! |-------|------------------------------------------------------------|
//! | 8     | magic [`MAGIC`] (`b"GCCKPT\0\x01"`)                        |
//! | 4     | format version, u32 little endian ([`CHECKPOINT_VERSION`]) |
//! | 32    | [`SpecHash`] of the run spec the checkpoint belongs to      |
//! | 8     | payload length `n`, u64 little endian                      |
//! | n     | payload: bincode 1 (fixed-width integers, little endian) of `T` |
//! | 32    | SHA-256 of every byte before it                            |
//!
//! bincode writes `f64` as its raw IEEE-754 bits, so `-0.0`, NaN payloads and
//! subnormals survive a round trip unchanged.
//!
//! The magic and the version field are the only part of the layout that may
//! never change: a reader checks them first, before trusting anything else,
//! so that a file written by another format version is reported as such
//! rather than as corrupt. Then it checks the length, the checksum, the spec
//! hash (only after the checksum, so that a damaged hash reads as corruption,
//! not as another spec) and finally decodes the payload.
//!
//! [`write_checkpoint`] is atomic: the file at `path` is either the old
//! checkpoint or the new one, never a partial write.

use std::fs;
use std::path::{Path, PathBuf};

use crate::atomic_file::write_bytes_atomically;
use crate::digest::{hex, sha256};
use bincode::Options;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Format version written into every checkpoint; bump when the layout of any checkpointed state changes.
pub const CHECKPOINT_VERSION: u32 = 1;

/// 32-byte identity of the run spec a checkpoint belongs to (e.g. SHA-256 of its canonical JSON).
pub type SpecHash = crate::digest::Digest;

/// The first eight bytes of every checkpoint file.
pub const MAGIC: [u8; 8] = *b"GCCKPT\0\x01";

const VERSION_END: usize = MAGIC.len() + 4;
const SPEC_END: usize = VERSION_END + 32;
/// Magic, version, spec hash and payload length.
const HEADER_LEN: usize = SPEC_END + 8;
const CHECKSUM_LEN: usize = 32;

/// SHA-256 of `canonical` (e.g. the canonical JSON of a run spec).
pub fn spec_hash(canonical: &[u8]) -> SpecHash {
    sha256(canonical)
}

/// Why a checkpoint could not be written or read.
///
/// Every message names the file and says what to do about it. For [`Io`]
/// the underlying operating-system error is the error's `source()` (shown by
/// `anyhow`'s `{:#}`), not repeated in the message itself.
///
/// [`Io`]: CheckpointError::Io
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file (or its temporary sibling, or its directory) could not be
    /// read, written, synced or renamed.
    #[error("cannot access checkpoint file {}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file does not start with the checkpoint magic bytes.
    #[error(
        "{} is not a checkpoint file of this program (it does not start with the checkpoint \
         marker): check the --checkpoint path, or move that file away",
        .path.display()
    )]
    NotACheckpoint { path: PathBuf },
    /// The file was written by another checkpoint format version.
    #[error(
        "checkpoint {} was written by format version {found}, this build reads {expected}: \
         delete it to start over, or use the build that wrote it",
        .path.display()
    )]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    /// Truncated, checksum mismatch, or a payload that does not decode.
    #[error(
        "checkpoint {} is corrupt ({reason}): delete it to start the run over",
        .path.display()
    )]
    Corrupt { path: PathBuf, reason: String },
    /// The checkpoint is intact but was written for another run spec.
    #[error(
        "checkpoint {} belongs to another run spec (its spec hash is {found}, this run's is \
         {expected}): delete it to start this run over, or pass another --checkpoint path",
        .path.display()
    )]
    OtherSpec {
        path: PathBuf,
        found: String,
        expected: String,
    },
}

/// The bincode configuration of the payload: fixed-width little-endian
/// integers (the classic bincode 1 layout), trailing bytes rejected.
fn codec() -> impl Options {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
        .reject_trailing_bytes()
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Write atomically: serialize, write to `<path>.tmp` (same directory), fsync the file, rename over `path`, fsync the directory (best effort).
pub fn write_checkpoint<T: Serialize>(
    path: &Path,
    spec: &SpecHash,
    state: &T,
) -> Result<(), CheckpointError> {
    let payload = codec()
        .serialize(state)
        .map_err(|e| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("the state cannot be serialized: {e}"),
        })?;

    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len() + CHECKSUM_LEN);
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    bytes.extend_from_slice(spec);
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&payload);
    drop(payload);
    let checksum: [u8; CHECKSUM_LEN] = sha256(&bytes);
    bytes.extend_from_slice(&checksum);

    write_bytes_atomically(path, &bytes).map_err(io_err(path))
}

/// Read and verify magic, version, checksum, spec hash, then decode.
pub fn read_checkpoint<T: DeserializeOwned>(
    path: &Path,
    expected_spec: &SpecHash,
) -> Result<T, CheckpointError> {
    let bytes = fs::read(path).map_err(io_err(path))?;
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let truncated = |what: &str| {
        corrupt(format!(
            "truncated: the file has {} bytes, too few for {what}",
            bytes.len()
        ))
    };

    // Magic. A file shorter than the magic that starts like it (an empty
    // file included) is a checkpoint cut short, not some other file.
    if bytes.len() < MAGIC.len() {
        return if MAGIC.starts_with(&bytes) {
            Err(truncated("the checkpoint marker"))
        } else {
            Err(CheckpointError::NotACheckpoint {
                path: path.to_path_buf(),
            })
        };
    }
    if bytes[..MAGIC.len()] != MAGIC {
        return Err(CheckpointError::NotACheckpoint {
            path: path.to_path_buf(),
        });
    }

    // Version, before anything whose layout it governs.
    if bytes.len() < VERSION_END {
        return Err(truncated("the format version"));
    }
    let found = u32::from_le_bytes(bytes[MAGIC.len()..VERSION_END].try_into().unwrap());
    if found != CHECKPOINT_VERSION {
        return Err(CheckpointError::Version {
            path: path.to_path_buf(),
            found,
            expected: CHECKPOINT_VERSION,
        });
    }

    // Length.
    if bytes.len() < HEADER_LEN + CHECKSUM_LEN {
        return Err(truncated("the header and checksum"));
    }
    let declared = u64::from_le_bytes(bytes[SPEC_END..HEADER_LEN].try_into().unwrap());
    let actual = (bytes.len() - HEADER_LEN - CHECKSUM_LEN) as u64;
    if declared != actual {
        return Err(corrupt(if declared > actual {
            format!(
                "truncated: the header declares a {declared}-byte payload, the file holds {actual}"
            )
        } else {
            format!(
                "the header declares a {declared}-byte payload, the file holds {actual} \
                 (trailing bytes or a damaged header)"
            )
        }));
    }

    // Checksum.
    let body_end = bytes.len() - CHECKSUM_LEN;
    let computed: [u8; CHECKSUM_LEN] = sha256(&bytes[..body_end]);
    if computed[..] != bytes[body_end..] {
        return Err(corrupt(
            "checksum mismatch: the file was damaged after it was written".to_owned(),
        ));
    }

    // Spec hash (trusted now that the checksum matched).
    let spec: SpecHash = bytes[VERSION_END..SPEC_END].try_into().unwrap();
    if spec != *expected_spec {
        return Err(CheckpointError::OtherSpec {
            path: path.to_path_buf(),
            found: hex(&spec),
            expected: hex(expected_spec),
        });
    }

    // Payload.
    let payload = &bytes[HEADER_LEN..body_end];
    codec()
        .with_limit(payload.len() as u64)
        .deserialize(payload)
        .map_err(|e| {
            corrupt(format!(
                "the payload does not decode as the expected state ({e}); \
                 was it written by a build with another state layout?"
            ))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atomic_file::temp_path;
    use nalgebra::Vector3;
    use serde::Deserialize;
    use std::ffi::OsString;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct State {
        step: u64,
        time: f64,
        neg_zero: f64,
        nan: f64,
        subnormal: f64,
        positions: Vec<Vector3<f64>>,
        label: String,
    }

    fn sample() -> State {
        State {
            step: 123_456_789,
            time: 0.1 + 0.2,
            neg_zero: -0.0,
            // A NaN with a non-default payload and the sign bit set.
            nan: f64::from_bits(0xfff8_dead_beef_0001),
            subnormal: f64::from_bits(1),
            positions: vec![
                Vector3::new(1.0, -2.5, 3.0e-300),
                Vector3::new(f64::MIN_POSITIVE / 3.0, -0.0, f64::MAX),
                Vector3::new(
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::from_bits(0x7ff0_0000_0000_0001),
                ),
            ],
            label: "pack-Ψ0.8".to_owned(),
        }
    }

    fn bits(s: &State) -> Vec<u64> {
        let mut v = vec![s.time, s.neg_zero, s.nan, s.subnormal];
        for p in &s.positions {
            v.extend(p.iter().copied());
        }
        v.into_iter().map(f64::to_bits).collect()
    }

    /// A fresh, empty directory under the system temp dir.
    struct TempDir(PathBuf);
    impl TempDir {
        fn new() -> Self {
            static N: AtomicUsize = AtomicUsize::new(0);
            let dir = std::env::temp_dir().join(format!(
                "gc-checkpoint-test-{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            ));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }
        fn file(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn spec() -> SpecHash {
        spec_hash(br#"{"run":"test"}"#)
    }

    /// Writes a checkpoint of `sample()` and returns its path and bytes.
    fn written(dir: &TempDir) -> (PathBuf, Vec<u8>) {
        let path = dir.file("run.ckpt");
        write_checkpoint(&path, &spec(), &sample()).unwrap();
        let bytes = fs::read(&path).unwrap();
        (path, bytes)
    }

    fn assert_names_path(err: &CheckpointError, path: &Path) {
        let msg = err.to_string();
        assert!(
            msg.contains(&path.display().to_string()),
            "message does not name {}: {msg}",
            path.display()
        );
    }

    #[test]
    fn round_trip_is_bit_identical() {
        let dir = TempDir::new();
        let (path, bytes) = written(&dir);
        let back: State = read_checkpoint(&path, &spec()).unwrap();
        let orig = sample();
        assert_eq!(bits(&back), bits(&orig));
        assert_eq!(back.step, orig.step);
        assert_eq!(back.label, orig.label);
        assert_eq!(back.positions.len(), orig.positions.len());
        assert!(back.neg_zero.is_sign_negative() && back.neg_zero == 0.0);
        assert!(back.subnormal.is_subnormal());
        // Layout: header, payload, checksum.
        assert_eq!(&bytes[..8], &MAGIC);
        assert_eq!(&bytes[8..12], &CHECKPOINT_VERSION.to_le_bytes());
        assert_eq!(&bytes[12..44], &spec());
        let n = u64::from_le_bytes(bytes[44..52].try_into().unwrap()) as usize;
        assert_eq!(bytes.len(), HEADER_LEN + n + CHECKSUM_LEN);
        // Writing the same state again gives the same bytes.
        write_checkpoint(&path, &spec(), &sample()).unwrap();
        assert_eq!(fs::read(&path).unwrap(), bytes);
    }

    #[test]
    fn no_tmp_file_left_behind() {
        let dir = TempDir::new();
        let (path, _) = written(&dir);
        assert!(!temp_path(&path).unwrap().exists());
        let names: Vec<_> = fs::read_dir(&dir.0)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![OsString::from("run.ckpt")]);
    }

    #[test]
    fn existing_checkpoint_is_replaced() {
        let dir = TempDir::new();
        let (path, _) = written(&dir);
        // A stale temporary from an interrupted write is overwritten, too.
        fs::write(temp_path(&path).unwrap(), b"stale partial write").unwrap();
        let mut next = sample();
        next.step += 1;
        next.positions.push(Vector3::new(4.0, 5.0, 6.0));
        write_checkpoint(&path, &spec(), &next).unwrap();
        let back: State = read_checkpoint(&path, &spec()).unwrap();
        assert_eq!(back.step, next.step);
        assert_eq!(bits(&back), bits(&next));
        assert!(!temp_path(&path).unwrap().exists());
    }

    #[test]
    fn failed_write_keeps_old_checkpoint() {
        let dir = TempDir::new();
        let (path, bytes) = written(&dir);
        // A directory where the temporary file should go makes the write fail.
        fs::create_dir(temp_path(&path).unwrap()).unwrap();
        let err = write_checkpoint(&path, &spec(), &sample()).unwrap_err();
        assert!(matches!(err, CheckpointError::Io { .. }), "{err:?}");
        assert_names_path(&err, &path);
        assert_eq!(fs::read(&path).unwrap(), bytes);
    }

    #[test]
    fn truncated_file_is_corrupt() {
        let dir = TempDir::new();
        let (path, bytes) = written(&dir);
        let n = bytes.len();
        for cut in [
            0,
            1,
            7,
            8,
            10,
            12,
            30,
            44,
            51,
            52,
            60,
            n - 33,
            n - 32,
            n - 1,
        ] {
            fs::write(&path, &bytes[..cut]).unwrap();
            let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
            assert!(
                matches!(err, CheckpointError::Corrupt { .. }),
                "cut at {cut}: {err:?}"
            );
            assert_names_path(&err, &path);
            assert!(err.to_string().contains("delete it"), "{err}");
        }
    }

    #[test]
    fn trailing_bytes_are_corrupt() {
        let dir = TempDir::new();
        let (path, mut bytes) = written(&dir);
        bytes.push(0);
        fs::write(&path, &bytes).unwrap();
        let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
        assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err:?}");
        assert_names_path(&err, &path);
    }

    #[test]
    fn flipped_byte_is_corrupt() {
        let dir = TempDir::new();
        let (path, bytes) = written(&dir);
        let n = bytes.len();
        // In the spec hash and the length (header), the payload and the checksum.
        for at in [
            12,
            43,
            44,
            51,
            HEADER_LEN,
            HEADER_LEN + 20,
            n - 33,
            n - 32,
            n - 1,
        ] {
            let mut bad = bytes.clone();
            bad[at] ^= 0x10;
            fs::write(&path, &bad).unwrap();
            let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
            assert!(
                matches!(err, CheckpointError::Corrupt { .. }),
                "flip at {at}: {err:?}"
            );
            assert_names_path(&err, &path);
        }
        // In the magic: no longer recognisably a checkpoint.
        let mut bad = bytes.clone();
        bad[2] ^= 0x01;
        fs::write(&path, &bad).unwrap();
        let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
        assert!(
            matches!(err, CheckpointError::NotACheckpoint { .. }),
            "{err:?}"
        );
    }

    #[test]
    fn other_version_is_rejected_before_decoding() {
        let dir = TempDir::new();
        let path = dir.file("v2.ckpt");
        // A version-2 file whose payload is not even valid bincode of `State`:
        // the version check must come first.
        let payload = b"a future layout";
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&2u32.to_le_bytes());
        bytes.extend_from_slice(&spec());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(payload);
        let sum: [u8; 32] = sha256(&bytes);
        bytes.extend_from_slice(&sum);
        fs::write(&path, &bytes).unwrap();
        let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
        match &err {
            CheckpointError::Version {
                found, expected, ..
            } => {
                assert_eq!((*found, *expected), (2, CHECKPOINT_VERSION));
            }
            other => panic!("expected Version, got {other:?}"),
        }
        assert_names_path(&err, &path);
        let msg = err.to_string();
        assert!(
            msg.contains("written by format version 2, this build reads 1"),
            "{msg}"
        );
        assert!(msg.contains("delete it to start over"), "{msg}");
    }

    #[test]
    fn other_spec_is_rejected() {
        let dir = TempDir::new();
        let (path, _) = written(&dir);
        let other = spec_hash(br#"{"run":"another"}"#);
        let err = read_checkpoint::<State>(&path, &other).unwrap_err();
        match &err {
            CheckpointError::OtherSpec {
                found, expected, ..
            } => {
                assert_eq!(found, &hex(&spec()));
                assert_eq!(expected, &hex(&other));
            }
            other => panic!("expected OtherSpec, got {other:?}"),
        }
        assert_names_path(&err, &path);
        let msg = err.to_string();
        assert!(msg.contains("another run spec"), "{msg}");
        assert!(msg.contains("--checkpoint"), "{msg}");
        assert!(msg.contains(&hex(&other)), "{msg}");
    }

    #[test]
    fn text_file_is_not_a_checkpoint() {
        let dir = TempDir::new();
        for (name, content) in [
            ("spec.json", &br#"{"particles": 100, "psi": 0.8}"#[..]),
            ("short.txt", &b"hi"[..]),
        ] {
            let path = dir.file(name);
            fs::write(&path, content).unwrap();
            let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
            assert!(
                matches!(err, CheckpointError::NotACheckpoint { .. }),
                "{name}: {err:?}"
            );
            assert_names_path(&err, &path);
        }
    }

    #[test]
    fn missing_file_is_io_error() {
        let dir = TempDir::new();
        let path = dir.file("absent.ckpt");
        let err = read_checkpoint::<State>(&path, &spec()).unwrap_err();
        match &err {
            CheckpointError::Io { source, .. } => {
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
            }
            other => panic!("expected Io, got {other:?}"),
        }
        assert_names_path(&err, &path);
        // The OS reason is reachable through the error chain.
        let chained = format!("{:#}", anyhow::Error::new(err));
        assert!(chained.contains(&path.display().to_string()), "{chained}");
        assert!(
            chained.len() > path.display().to_string().len() + 30,
            "{chained}"
        );
    }

    #[test]
    fn state_of_another_type_is_corrupt() {
        #[derive(Debug, Deserialize)]
        struct Bigger {
            _a: [u64; 32],
            _b: [u64; 32],
        }
        let dir = TempDir::new();
        let (path, _) = written(&dir);
        let err = read_checkpoint::<Bigger>(&path, &spec()).unwrap_err();
        assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err:?}");
        assert_names_path(&err, &path);
    }
}
