//! The motion library: the tables of `motions/library/`, embedded in their
//! own flash region by the `crane-motion-library` crate (whose build script
//! refuses to build with a bad table), and checked again at boot — a flash
//! bit flip fails the CRC and the table is refused.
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

pub use crane_motion_library::{longest_period_us, Library, Motion, LIBRARY, MOTIONS};
