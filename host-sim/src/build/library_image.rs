//! The library image a board's library flash region holds
//! (`crane_core::image`, FORMAT.md "Library image"): the tables of a
//! checked library folder in its manifest's pin order, behind a directory
//! signed with the bake's key, written with `probe-rs download` apart from
//! the firmware (`docs/firmware.md`). `crane-sim library-image` builds it,
//! refusing what the board's boot check would refuse, each reason naming
//! the table: a library that does not match its manifest or whose
//! signatures do not verify ([`crate::build::library::load`]), a table the
//! selection could not check within the watchdog, a table no controller
//! can play, more tables than the pins address, an image larger than the
//! region, or a key the build does not trust.

use std::path::Path;

use crane_core::image::{self, MAX_MOTIONS, MAX_TABLE_BYTES};
use crane_core::signature;
use crane_core::{Controller, MotionTable};

use crate::build::signing::SigningKey;
use crate::error::{read_file, SimError};

/// The board's library region \[bytes\]: the STM32F407VG's flash sectors
/// 5–11, 7 × 128 KiB from 0x0802_0000 (`firmware/board/memory.x`).
pub const REGION_BYTES: usize = 896 * 1024;

/// The board's library region's first address (`firmware/board/memory.x`).
pub const REGION_ADDRESS: u32 = 0x0802_0000;

/// The image of the library in `dir`, its directory signed with `key`.
pub fn build(dir: &Path, key: &SigningKey) -> Result<Vec<u8>, SimError> {
    let trusted = crate::build::signing::trusted_keys()?;
    if !trusted.contains(&key.public()) {
        return Err(SimError::Invalid(format!(
            "the signing key {} is not one this build trusts: the board would refuse the image's directory",
            key.public_hex()
        )));
    }
    let entries = crate::build::library::load(dir)?;
    if entries.len() > MAX_MOTIONS {
        return Err(SimError::Invalid(format!(
            "motion library {}: {} tables, but the selection pins address at most {MAX_MOTIONS}",
            dir.display(),
            entries.len()
        )));
    }
    let mut files = Vec::with_capacity(entries.len());
    for (entry, table) in &entries {
        let path = dir.join(&entry.file);
        let file = read_file(&path)?;
        check_playable(&path, &file, table)?;
        files.push(file);
    }
    let refs: Vec<&[u8]> = files.iter().map(Vec::as_slice).collect();
    let img = signed_image(&refs, key)
        .map_err(|e| SimError::Invalid(format!("motion library {}: {e}", dir.display())))?;
    if img.len() > REGION_BYTES {
        return Err(SimError::Invalid(format!(
            "motion library {}: its image is {} bytes, more than the board's {REGION_BYTES}-byte library region",
            dir.display(),
            img.len()
        )));
    }
    Ok(img)
}

/// The image of the signed table `files` in pin order, its directory
/// signed with `key`.
pub fn signed_image(
    files: &[&[u8]],
    key: &SigningKey,
) -> Result<Vec<u8>, crane_core::image::ImageError> {
    image::encode(files, |directory| {
        let signed = key.sign(directory);
        let mut trailer = [0u8; signature::TRAILER_LEN];
        trailer.copy_from_slice(&signed[directory.len()..]);
        trailer
    })
}

/// A commissioning-play region (FORMAT.md "Commissioning region"): the
/// signed commissioning plan `signed_plan`, then the image of the one
/// table `signed_table` (the provisional table a stage of the
/// commissioning plays), its directory signed with `key`; refused if it is
/// larger than the board's library region.
pub fn play_region(
    signed_plan: &[u8],
    signed_table: &[u8],
    key: &SigningKey,
) -> Result<Vec<u8>, SimError> {
    let img = signed_image(&[signed_table], key)
        .map_err(|e| SimError::Invalid(format!("commissioning play region: {e}")))?;
    let region = crane_core::commissioning::encode::play_region(signed_plan, &img);
    if region.len() > REGION_BYTES {
        return Err(SimError::Invalid(format!(
            "commissioning play region: {} bytes, more than the board's {REGION_BYTES}-byte library region",
            region.len()
        )));
    }
    Ok(region)
}

/// What the board's selection needs of one table (`file` signed, `table`
/// its verified content), or the reason naming `path`.
fn check_playable(path: &Path, file: &[u8], table: &[u8]) -> Result<(), SimError> {
    let refused = |message: String| SimError::Table {
        path: path.display().to_string(),
        message,
    };
    if file.len() > MAX_TABLE_BYTES {
        return Err(refused(format!(
            "{} bytes, more than the {MAX_TABLE_BYTES} a selection can check within the watchdog",
            file.len()
        )));
    }
    let parsed = MotionTable::parse(table).map_err(|e| refused(format!("invalid table: {e}")))?;
    let period_us = parsed.header().table_period_us;
    Controller::new(parsed, period_us).map_err(|e| refused(format!("cannot be played: {e}")))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crane_core::image::LibraryImage;
    use crane_core::signature::DEVELOPMENT_KEY;

    /// The committed library's image verifies as the board verifies it, its
    /// tables the manifest's files in pin order, and a key the build does
    /// not trust is refused before anything is read.
    #[test]
    fn the_committed_library_makes_an_image_the_board_accepts() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library");
        let img = build(&dir, &SigningKey::development().unwrap()).unwrap();
        let image = LibraryImage::parse_verified(&img, &[DEVELOPMENT_KEY]).unwrap();
        let entries = crate::build::library::read_manifest(&dir).unwrap();
        assert_eq!(image.len(), entries.len());
        for (table, entry) in image.tables().zip(&entries) {
            assert_eq!(table, read_file(&dir.join(&entry.file)).unwrap());
        }
        let scratch = std::env::temp_dir().join(format!("crane-image-key-{}", std::process::id()));
        let _ = std::fs::remove_file(&scratch);
        let other = SigningKey::generate(&scratch).unwrap();
        std::fs::remove_file(&scratch).unwrap();
        let e = build(&dir, &other).unwrap_err().to_string();
        assert!(e.contains("is not one this build trusts"), "{e}");
    }
}
