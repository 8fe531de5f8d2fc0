//! The motion library: the tables it holds ([`LIBRARY`], [`REFERENCE`])
//! and its manifest, which table each selection pin plays with the
//! SHA-256 of its file, written last by `crane-sim library` (atomically),
//! so that a library cut short (a killed bake, a copy that lost a file)
//! never matches it. The firmware's build
//! (`firmware/library/build.rs`) and the simulator's commands that play a
//! library refuse one whose tables are missing, extra or changed, naming
//! the table.
//!
//! Format (`manifest.tsv`): `crane_core::manifest`, whose line check the
//! firmware's build shares.

use std::path::Path;

use crate::build::bake::EstimatorChoice;
use crate::build::digest::sha256_hex;
use crate::error::{read_file, SimError};

/// The motion library `crane-sim library` bakes: (table name, spec in
/// `motions/specs/`, estimator), in the firmware's selection order (the
/// file-name order its manifest's pins follow).
pub const LIBRARY: [(&str, &str, EstimatorChoice); 4] = [
    ("circle", "circle", EstimatorChoice::PressureMap),
    ("parabola", "parabola", EstimatorChoice::PressureMap),
    (
        "parabola-trim",
        "parabola-trim",
        EstimatorChoice::PressureMap,
    ),
    ("pile-to-bunk", "pile-to-bunk", EstimatorChoice::PressureMap),
];

/// The reference tables (`motions/reference`), baked like the library but
/// not flashed: the paper's Bezier estimator on the parabola, kept to
/// reproduce the paper's figures (the demo) and to cover the Bezier kind
/// on the microcontroller (the QEMU golden vectors embed it beside the
/// library). Within the firmware's safety limits its supervision stops
/// two thirds of healthy runs (its estimator misses them by up to
/// 0.3 rad), so no crane should be able to select it.
pub const REFERENCE: [(&str, &str, EstimatorChoice); 1] =
    [("parabola-bezier", "parabola", EstimatorChoice::PaperBezier)];

/// The manifest's file name in a library folder.
pub const MANIFEST: &str = "manifest.tsv";

/// One line of the manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// Selection pin index.
    pub pin: u8,
    /// Table file name in the folder.
    pub file: String,
    /// Lowercase hex SHA-256 of the file.
    pub sha256: String,
}

/// Writes `dir/manifest.tsv` for the tables `files` (file names in `dir`,
/// in pin order), hashing each as it is now: call it after every table is
/// written.
pub fn write_manifest(dir: &Path, files: &[String]) -> Result<(), SimError> {
    let mut text = String::from(
        "# crane motion library: selection pin, table file, SHA-256 of the file\n\
         # (written last by `crane-sim library`; the firmware build and the simulator\n\
         # refuse tables that do not match it)\n",
    );
    for (pin, file) in files.iter().enumerate() {
        let bytes = read_file(&dir.join(file))?;
        text.push_str(&format!("{pin}\t{file}\t{}\n", sha256_hex(&bytes)));
    }
    crane_motions::output::write_atomically(&dir.join(MANIFEST), text.as_bytes())?;
    Ok(())
}

/// The manifest of `dir`, each line checked for its form.
pub fn read_manifest(dir: &Path) -> Result<Vec<Entry>, SimError> {
    let path = dir.join(MANIFEST);
    let text = crane_motions::input::read_text(&path)
        .map_err(crate::error::file_error(&path, "cannot read"))?;
    let mut entries = Vec::new();
    for (n, line) in text.lines().enumerate() {
        match crane_core::manifest::parse_line(line, entries.len()) {
            Ok(None) => {}
            Ok(Some(e)) => entries.push(Entry {
                pin: e.pin,
                file: e.file.to_string(),
                sha256: e.sha256.to_string(),
            }),
            Err(why) => {
                return Err(SimError::Invalid(format!(
                    "{}: line {}: {why}",
                    path.display(),
                    n + 1
                )))
            }
        }
    }
    if entries.is_empty() {
        return Err(SimError::Invalid(format!(
            "{}: names no table",
            path.display()
        )));
    }
    Ok(entries)
}

/// The tables of the library in `dir`, in pin order, with their entries:
/// every table the manifest names, unchanged, and no other `*.bin` file;
/// each table's signature verified and the table returned without it
/// ([`crate::build::signing::verified_table`]).
pub fn load(dir: &Path) -> Result<Vec<(Entry, Vec<u8>)>, SimError> {
    let entries = read_manifest(dir)?;
    let folder = std::fs::read_dir(dir).map_err(crate::error::file_error(dir, "cannot read"))?;
    for e in folder.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".bin") && !entries.iter().any(|x| x.file == name) {
            return Err(SimError::Invalid(format!(
                "motion library {}: {name} is not in its manifest (an extra table)",
                dir.display()
            )));
        }
    }
    entries
        .into_iter()
        .map(|entry| {
            let path = dir.join(&entry.file);
            let bytes = read_file(&path)?;
            if sha256_hex(&bytes) != entry.sha256 {
                return Err(SimError::Invalid(format!(
                    "motion library {}: {} does not match its manifest (changed, or from another bake)",
                    dir.display(),
                    entry.file
                )));
            }
            Ok((entry, crate::build::signing::verified_table(&bytes, &path)?))
        })
        .collect()
}

/// The table named `name` (`NAME.bin`) of the checked library in `dir`.
pub fn table(dir: &Path, name: &str) -> Result<Vec<u8>, SimError> {
    let file = format!("{name}.bin");
    load(dir)?
        .into_iter()
        .find(|(e, _)| e.file == file)
        .map(|(_, bytes)| bytes)
        .ok_or_else(|| {
            SimError::Invalid(format!(
                "motion library {}: its manifest names no {file}",
                dir.display()
            ))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The manifest round-trips, and a table gone, changed or extra is
    /// refused naming it.
    #[test]
    fn a_library_must_match_its_manifest() {
        let dir = std::env::temp_dir().join(format!("crane-library-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let key = crate::build::signing::SigningKey::development().unwrap();
        let signed = |t: &[u8]| key.sign(t);
        std::fs::write(dir.join("a.bin"), signed(b"table a")).unwrap();
        std::fs::write(dir.join("b.bin"), signed(b"table b")).unwrap();
        let files = vec!["b.bin".to_string(), "a.bin".to_string()];
        write_manifest(&dir, &files).unwrap();
        let loaded = load(&dir).unwrap();
        assert_eq!(loaded.len(), 2);
        assert_eq!((loaded[0].0.pin, loaded[0].0.file.as_str()), (0, "b.bin"));
        assert_eq!(loaded[1].1, b"table a");
        assert_eq!(loaded[1].0.sha256, sha256_hex(&signed(b"table a")));
        // SHA-256 of "table a", computed independently (sha256sum)
        assert_eq!(
            sha256_hex(b"table a"),
            "04160602a69c1b14e46db9b26510b4f450355463f67419e62a8b1d8c4ba61a3e"
        );
        std::fs::write(dir.join("a.bin"), signed(b"table A")).unwrap();
        let e = load(&dir).unwrap_err().to_string();
        assert!(e.contains("a.bin does not match its manifest"), "{e}");
        // an unsigned table under a manifest that matches it
        std::fs::write(dir.join("a.bin"), b"table a").unwrap();
        write_manifest(&dir, &files).unwrap();
        let e = load(&dir).unwrap_err().to_string();
        assert!(e.contains("a.bin: the table is not signed"), "{e}");
        std::fs::write(dir.join("a.bin"), signed(b"table a")).unwrap();
        write_manifest(&dir, &files).unwrap();
        std::fs::write(dir.join("c.bin"), signed(b"table c")).unwrap();
        let e = load(&dir).unwrap_err().to_string();
        assert!(e.contains("c.bin is not in its manifest"), "{e}");
        std::fs::remove_file(dir.join("c.bin")).unwrap();
        std::fs::remove_file(dir.join("b.bin")).unwrap();
        let e = load(&dir).unwrap_err().to_string();
        assert!(e.contains("b.bin") && e.contains("cannot read"), "{e}");
        std::fs::write(dir.join(MANIFEST), "0\tx.bin\tnothex\n").unwrap();
        let e = load(&dir).unwrap_err().to_string();
        assert!(
            e.contains("line 1: the SHA-256 is not 64 lowercase hex digits"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
