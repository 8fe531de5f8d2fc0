//! Reading the CLIs' input files: a regular file only (not a device, a
//! pipe or a folder, which can be read forever or not at all), and at most
//! a stated size, checked before and while reading, so that no input can
//! make a tool grow without bound.
//!
//! Errors are `std::io::Error`s (kind `InvalidInput`), so every caller
//! reports them as it reports any other read failure: "PATH: cannot read:
//! REASON".

use std::io::Read as _;
use std::path::Path;

/// Largest text input (a motion spec, a crane, plant or scenario file):
/// 1 MiB, about 30,000 spline waypoints; the library's own files are a few
/// kilobytes.
pub const TEXT_CAP_BYTES: u64 = 1 << 20;

/// Largest binary input (a motion table, a golden vector, an MCAP log):
/// 64 MiB. The flashed tables are at most 256 KiB; a table of the format's
/// longest motion at 100 Hz (about 28 hours) is far beyond any crane's.
pub const BINARY_CAP_BYTES: u64 = 64 << 20;

/// The bytes of the regular file at `path`, at most `cap` of them.
pub fn read_capped(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    let refuse = |reason: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, reason);
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(refuse(
            "not a regular file (a device, a pipe or a folder)".to_string(),
        ));
    }
    let too_large = || {
        refuse(format!(
            "larger than the {} bytes such an input may be",
            cap
        ))
    };
    if meta.len() > cap {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(usize::try_from(meta.len()).unwrap_or(0));
    // a file that grows while it is read is cut at cap + 1 and refused
    file.take(cap.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(too_large());
    }
    Ok(bytes)
}

/// The text of the regular file at `path`, at most [`TEXT_CAP_BYTES`],
/// UTF-8.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_capped(path, TEXT_CAP_BYTES)?)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_folders_and_large_files_are_refused() {
        let dir = std::env::temp_dir().join(format!("crane-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_capped(Path::new("/dev/zero"), 10).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_capped(&dir, 10).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let big = dir.join("big");
        std::fs::write(&big, [0u8; 11]).unwrap();
        let e = read_capped(&big, 10).unwrap_err();
        assert!(e.to_string().contains("larger than the 10 bytes"), "{e}");
        assert_eq!(read_capped(&big, 11).unwrap().len(), 11);
        std::fs::write(&big, [0xffu8, 0xfe]).unwrap();
        assert!(read_text(&big).unwrap_err().to_string().contains("UTF-8"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
