//! The motion library as the firmware finds it: an image in its own flash
//! region (`crane_core::image`, FORMAT.md "Library image"; the STM32F407VG's
//! sectors 5–11, 896 KiB from 0x0802_0000), written with `probe-rs download`
//! apart from the firmware (`docs/firmware.md`), so that a new library needs
//! no firmware build; and the public keys this firmware trusts to have
//! signed it ([`TRUSTED_KEYS`]: the development key, or the production key
//! the build was given as `CRANE_PRODUCTION_PUBLIC_KEY`, `keys/README.md`).
//!
//! [`Library::from_image`] checks the image (its directory's signature, the
//! SHA-256 of every table); a missing or refused image gives a library
//! with no motion and the reason ([`Library::refused`]), which the
//! application reports at boot: it then plays nothing. Each table's own
//! signature, CRC and values are the application's boot check.
//!
//! The only code that needs `unsafe` is [`region`], which makes the flash
//! region a slice; the rest of the crate denies it.
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub use crane_core::image::MAX_MOTIONS;
use crane_core::image::{ImageError, LibraryImage};
use crane_core::signature::{self, PublicKey, SignedTableError};
use crane_core::MotionTable;

include!(concat!(env!("OUT_DIR"), "/keys.rs"));

/// One motion table of the library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motion {
    /// The table's name (from its header; empty if the table does not
    /// parse, which the boot check then reports).
    pub name: &'static str,
    /// The table's sample period [µs] (the controller and tick period; 0
    /// if the table does not parse).
    pub period_us: u32,
    /// The signed table file: the table (format v6, `core/FORMAT.md`) and
    /// its signature trailer.
    pub bytes: &'static [u8],
}

impl Motion {
    /// The motion of a signed table file, its name and period read from
    /// the table's header (the signature not verified: that is the boot
    /// check's).
    pub fn of(bytes: &'static [u8]) -> Motion {
        let (name, period_us) = signature::parse_unverified(bytes)
            .map_or(("", 0), |t| (t.name(), t.header().table_period_us));
        Motion {
            name,
            period_us,
            bytes,
        }
    }

    /// Verifies the table's signature against `trusted`, then parses and
    /// validates the table (CRC included). Hashes the whole table: at boot
    /// and selection, never per tick.
    pub fn verified_table(
        &self,
        trusted: &[PublicKey],
    ) -> Result<MotionTable<'static>, SignedTableError> {
        signature::parse_verified(self.bytes, trusted)
    }

    /// Parses and validates the table (CRC included) without verifying its
    /// signature: for a table whose signature was verified at boot.
    pub fn table(&self) -> Result<MotionTable<'static>, SignedTableError> {
        signature::parse_unverified(self.bytes)
    }
}

/// A library: its motions, in selection order, and the keys trusted to
/// have signed them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Library {
    /// The motions, in selection-pin order.
    pub motions: heapless::Vec<Motion, MAX_MOTIONS>,
    /// The public keys a table's signature must verify with.
    pub trusted_keys: &'static [PublicKey],
    /// Whether the trusted key is the committed development key (a
    /// development firmware, which must not run a real crane's tables).
    pub development_key: bool,
    /// Why the library image was refused (then there is no motion).
    pub refused: Option<ImageError>,
}

impl Library {
    /// The library of the image at the start of `region`, checked against
    /// this build's [`TRUSTED_KEYS`]: no motion and the reason if the image
    /// is missing or refused.
    pub fn from_image(region: &'static [u8]) -> Library {
        Self::from_image_trusting(region, TRUSTED_KEYS, DEVELOPMENT_KEY_BUILD)
    }

    /// [`Library::from_image`] with the keys given (tests, and a QEMU run
    /// that checks a production build's refusals).
    pub fn from_image_trusting(
        region: &'static [u8],
        trusted_keys: &'static [PublicKey],
        development_key: bool,
    ) -> Library {
        let mut library = Library {
            motions: heapless::Vec::new(),
            trusted_keys,
            development_key,
            refused: None,
        };
        match LibraryImage::parse_verified(region, trusted_keys) {
            Ok(image) => {
                for table in image.tables() {
                    // at most MAX_MOTIONS: the image's own bound
                    let _ = library.motions.push(Motion::of(table));
                }
            }
            Err(e) => library.refused = Some(e),
        }
        library
    }

    /// A library of `motions` (at most [`MAX_MOTIONS`]: the rest are
    /// dropped) trusting `trusted_keys`: for tests and the QEMU harness's
    /// boot checks.
    pub fn of(
        motions: &[Motion],
        trusted_keys: &'static [PublicKey],
        development_key: bool,
    ) -> Library {
        let mut list = heapless::Vec::new();
        for m in motions {
            let _ = list.push(*m);
        }
        Library {
            motions: list,
            trusted_keys,
            development_key,
            refused: None,
        }
    }

    /// The longest tick period of the library [µs] (sizes the watchdog).
    pub fn longest_period_us(&self) -> u32 {
        self.motions.iter().map(|m| m.period_us).max().unwrap_or(0)
    }
}

/// The library flash region, from the linker script's `__library_start`
/// and `__library_end` (`memory.x`: the board's sectors 5–11).
#[cfg(target_os = "none")]
pub fn region() -> &'static [u8] {
    extern "C" {
        static __library_start: u8;
        static __library_end: u8;
    }
    let start = core::ptr::addr_of!(__library_start);
    let end = core::ptr::addr_of!(__library_end);
    let len = (end as usize).saturating_sub(start as usize);
    // SAFETY: [start, end) is the library region the linker script
    // reserves: memory-mapped flash (QEMU: RAM the loader fills before
    // reset), readable for the program's whole life, holding no Rust
    // object, and never written while the firmware runs (probe-rs erases
    // and writes it with the core halted).
    #[allow(unsafe_code)]
    unsafe {
        core::slice::from_raw_parts(start, len)
    }
}
