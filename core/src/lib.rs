//! `crane-core`: the code that runs on the valve controller, and the one
//! piece shared by the firmware and the simulator.
//!
//! - [`table`]: the motion table format v2 (`core/FORMAT.md`), a validating
//!   zero-copy reader; [`encode`] (feature `alloc`) writes it.
//! - [`controller`]: `Controller::step`, once per tick: state machine,
//!   feed-forward player, estimator, supervisor.
//! - [`estimator`]: joint positions from differential pressure: the ΔP
//!   filter (rest average, two moving stages), the calibrated pressure map,
//!   and the paper's Bezier segments (Bernstein basis in Q30).
//! - [`plausibility`]: the stuck-channel check beyond the range check.
//! - [`safety`]: the firmware-owned [`safety::SafetyLimits`] a table may
//!   only tighten.
//! - [`sensor`]: raw pressure readings, validity, ADC-count conversion.
//! - [`fixed`]: the named fixed-point types.
//! - [`vector`]: golden-vector records (tick inputs and outputs as bytes) for
//!   comparing the firmware with the host bit for bit.
//!
//! `#![no_std]`, no allocator (except the encoder), no `unsafe`, and no
//! panic reachable from any public function: no `unwrap`/`expect`, no
//! unchecked indexing, no overflowing arithmetic — enforced by the lints
//! below and by the tests in `core/tests/`.
#![no_std]
#![forbid(unsafe_code)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::unreachable,
    clippy::todo,
    clippy::unimplemented,
    clippy::cast_possible_truncation,
    clippy::cast_possible_wrap,
    clippy::cast_sign_loss,
    clippy::float_arithmetic,
    missing_docs
)]

pub mod controller;
#[cfg(feature = "alloc")]
pub mod encode;
pub mod estimator;
pub mod fixed;
pub mod plausibility;
pub mod safety;
pub mod sensor;
pub mod table;
pub mod vector;

pub use controller::{ConfigError, Controller, Fault, OperatorInputs, State, Status, StepOutput};
pub use fixed::{JointPos, Pascal, ValveCommand};
pub use safety::SafetyLimits;
pub use sensor::{SensorCalibration, SensorReadings, PRESSURE_CHANNELS};
pub use table::{MotionTable, TableError};

/// Number of joints of the crane: slew, inner boom, outer boom, telescope.
pub const JOINT_COUNT: usize = 4;

/// Number of proportional valves, one per joint actuator.
pub const VALVE_COUNT: usize = JOINT_COUNT;
