//! The motion library: the image in its own flash region, read and checked
//! by the `crane-motion-library` crate (its directory's signature and
//! every table's SHA-256), and each table checked again at boot (its
//! signature, CRC, values and the firmware's limits) and on selection (CRC
//! and values: a flash bit flip fails the CRC and the table is refused).
//!
//! Selection: the three selection pins give the motion's index in the
//! image's pin order (the manifest's: `circle` = 0, `parabola-trim` = 1,
//! `parabola` = 2, `pile-to-bunk` = 3 with the default library; indices
//! 4–7 select nothing). The QEMU runs' image holds the reference table
//! `parabola-bezier` too, as index 4 (`firmware/scripts/qemu-tests.sh`).
//! The selection is read on every tick but only acted on while the
//! controller is idle (no enable held): to change motion, release enable
//! (and press reset after a finished or aborted run), set the pins, and
//! enable again.

#[cfg(target_os = "none")]
pub use crane_motion_library::region;
pub use crane_motion_library::{Library, Motion, MAX_MOTIONS, TRUSTED_KEYS};
