//! Whole-chain tests across crates live in `tests/tests/chain/` (one test
//! binary); this library only locates the repository's files for them.
#![forbid(unsafe_code)]

use std::path::PathBuf;

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A default motion spec by file stem, e.g. `spec("circle")`.
pub fn spec(name: &str) -> PathBuf {
    repo_root()
        .join("motions/specs")
        .join(format!("{name}.toml"))
}
