//! Bytes as text: lowercase hex (digests, fingerprints, keys) and the
//! SHA-256 of a file's bytes (the library's manifest, the recordings' table
//! names and headers).

use sha2::{Digest, Sha256};

/// `bytes` as lowercase hex text (a digest, a fingerprint, a key).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}
