//! The motion library: the tables of `motions/library/` embedded with
//! `include_bytes!` by `build.rs` (which refuses to build with a bad table),
//! and checked again at boot — a flash bit flip fails the CRC and the table
//! is refused.
//!
//! Selection: the three selection pins give the motion's index in
//! file-name order (`circle` = 0, `parabola-trim` = 1, `parabola` = 2,
//! `pile-to-bunk` = 3 with the default library; indices 4–7 select
//! nothing). The QEMU build embeds the reference table `parabola-bezier`
//! too, as index 4 (`firmware/scripts/qemu-tests.sh`).
//! The selection is read on every tick but only acted on while the
//! controller is idle (no enable held): to change motion, release enable
//! (and press reset after a finished or aborted run), set the pins, and
//! enable again.

use crane_core::{MotionTable, TableError};

/// One embedded motion table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motion {
    /// The table's name (checked at build time to match its header).
    pub name: &'static str,
    /// The table's sample period [µs] (the controller and tick period).
    pub period_us: u32,
    /// The table bytes (format v4, `core/FORMAT.md`).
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
