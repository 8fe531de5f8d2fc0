//! `crane-firmware`: the valve controller's application logic, written
//! against embedded-hal 1.0 traits only, so the board binary, the QEMU
//! binary and the host tests (with `embedded-hal-mock`) run the same code.
//!
//! - [`io`]: the hardware seams — the pressure ADC trait this crate defines
//!   (embedded-hal 1.0 has none), the operator panel on `InputPin`s, the
//!   valve outputs on `SetDutyCycle` PWM channels plus a valve-power enable
//!   `OutputPin`;
//! - [`library`]: the motion library image in its own flash region,
//!   checked at boot;
//! - [`app`]: one control tick: panel → motion selection → sensors →
//!   `crane_core::Controller::step` → valves → status LED → events;
//! - [`commissioning`]: commissioning mode — a signed commissioning plan
//!   tracked on the commissioning kit's sensors, each tick's record for
//!   the stream;
//! - [`play`]: commissioning plays — a provisional table played open loop
//!   under the commissioning kit's rules, each tick's record for the
//!   stream;
//! - [`deadline`]: late and overrunning ticks from a cycle counter, and the
//!   watchdog timeout;
//! - [`led`]: the status LED's blink patterns;
//! - [`log`] (feature `defmt`): the defmt lines of each event.
//!
//! The same rules as `crane-core`: no `unsafe`, and no panic on any input.
#![no_std]
#![forbid(unsafe_code)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::cast_possible_truncation,
    missing_docs
)]

pub mod app;
pub mod commissioning;
pub mod deadline;
pub mod io;
pub mod led;
pub mod library;
#[cfg(feature = "defmt")]
pub mod log;
pub mod play;

pub use app::{App, Event, TickReport};
pub use library::{Library, Motion};
