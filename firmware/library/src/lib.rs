//! The motion library: the tables of `motions/library/` (or of the folder
//! named by `CRANE_MOTION_LIBRARY`) embedded by `build.rs`, which refuses to
//! build with a bad table, each in the linker section `.motion_library`.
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

use crane_core::{MotionTable, TableError};

/// One embedded motion table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motion {
    /// The table's name (checked at build time to match its header).
    pub name: &'static str,
    /// The table's sample period [µs] (the controller and tick period).
    pub period_us: u32,
    /// The table bytes (format v5, `core/FORMAT.md`).
    pub bytes: &'static [u8],
}

impl Motion {
    /// Parses and validates the table (CRC included).
    pub fn table(&self) -> Result<MotionTable<'static>, TableError> {
        MotionTable::parse(self.bytes)
    }
}

/// The longest tick period of the library [µs] (sizes the watchdog).
pub fn longest_period_us(motions: &[Motion]) -> u32 {
    motions.iter().map(|m| m.period_us).max().unwrap_or(0)
}

include!(concat!(env!("OUT_DIR"), "/motions.rs"));
