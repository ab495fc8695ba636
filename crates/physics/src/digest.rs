//! SHA-256 digests and their hexadecimal form: the identity of a run spec
//! (its run key and the spec hash a checkpoint carries), of a campaign file,
//! of an archive's members and of a final packing state. A module of its
//! own, below every layer, so that the simulator's checkpoints and the
//! campaign's keys share one definition without importing each other.

use sha2::{Digest as _, Sha256};

/// A SHA-256 digest, 32 bytes.
pub type Digest = [u8; 32];

/// SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> Digest {
    Sha256::digest(bytes).into()
}

/// Lower-case hexadecimal form of `bytes` (64 characters for a digest).
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(2 * bytes.len());
    for byte in bytes {
        // Writing to a String cannot fail.
        let _ = write!(s, "{byte:02x}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The FIPS 180-2 test vectors for "abc" and the empty message.
    #[test]
    fn sha256_is_the_standard_and_hex_is_lower_case() {
        assert_eq!(
            hex(&sha256(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            hex(&sha256(b"")),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }
}
