//! The motion library: the signed tables of `motions/library/` (or of the
//! folder named by `CRANE_MOTION_LIBRARY`) embedded by `build.rs`, which
//! refuses to build with a bad or badly signed table, each in the linker
//! section `.motion_library`, and the public keys this firmware trusts to
//! have signed them ([`TRUSTED_KEYS`]: the development key, or the
//! production key the build was given as `CRANE_PRODUCTION_PUBLIC_KEY`,
//! `keys/README.md`).
//! The board's `memory.x` puts that section in its own flash region (the
//! STM32F407VG's sectors 5–11, 896 KiB from 0x0802_0000), apart from the
//! code's first 128 KiB, so the tables grow without eating the code's
//! budget (`firmware/scripts/check-size.sh` checks both).
//!
//! The only code that needs `#[link_section]` (which the `unsafe_code` lint
//! counts: a misplaced section could overlap another) is the generated
//! statics, each allowed one by one; the rest of the crate denies it.
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]

use crane_core::signature::{self, PublicKey, SignedTableError};
use crane_core::MotionTable;

/// One embedded motion table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motion {
    /// The table's name (checked at build time to match its header).
    pub name: &'static str,
    /// The table's sample period [µs] (the controller and tick period).
    pub period_us: u32,
    /// The signed table file: the table (format v6, `core/FORMAT.md`) and
    /// its signature trailer.
    pub bytes: &'static [u8],
}

impl Motion {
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Library {
    /// The motions, in selection-pin order.
    pub motions: &'static [Motion],
    /// The public keys a table's signature must verify with.
    pub trusted_keys: &'static [PublicKey],
    /// Whether the trusted key is the committed development key (a
    /// development firmware, which must not run a real crane's tables).
    pub development_key: bool,
}

/// The longest tick period of the library [µs] (sizes the watchdog).
pub fn longest_period_us(motions: &[Motion]) -> u32 {
    motions.iter().map(|m| m.period_us).max().unwrap_or(0)
}

include!(concat!(env!("OUT_DIR"), "/motions.rs"));

/// The embedded library.
pub static LIBRARY: Library = Library {
    motions: MOTIONS,
    trusted_keys: TRUSTED_KEYS,
    development_key: DEVELOPMENT_KEY_BUILD,
};
