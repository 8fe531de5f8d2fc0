//! `crane-core`: the code that runs on the valve controller, and the one
//! piece shared by the firmware and the simulator.
//!
//! At the root, what a firmware plays a table with: [`Controller`]
//! (`Controller::step`, once per tick: state machine, feed-forward player,
//! estimator, supervisor) with its [`State`], [`Fault`] and
//! [`OperatorInputs`]; the firmware-owned [`SafetyLimits`] a table may only
//! tighten; the raw [`SensorReadings`] and their [`SensorCalibration`]; the
//! named fixed-point types ([`JointPos`], [`Pascal`], [`ValveCommand`],
//! [`Kilograms`], [`Celsius`]). The modules a firmware or a host needs:
//!
//! - [`table`]: the motion table format v14 (`core/FORMAT.md`), a validating
//!   zero-copy reader; `encode` (feature `alloc`) writes it.
//! - [`signature`]: the Ed25519 signature after each table, verified
//!   against the keys a build trusts.
//! - [`image`]: the library image the board's library flash region holds;
//!   [`manifest`]: the library's manifest lines (pin, table, SHA-256).
//! - [`commissioning`]: the commissioning kit's position sensors and the
//!   fixed-point tracking controller (feed-forward plus PI, the booms
//!   damped on their high-passed ΔP) a plan is
//!   recorded with, on the board and in the simulator.
//! - [`zeroing`]: the transducers' key-on zeroing in the vented crane.
//! - [`mirror`]: what a host that builds tables must compute exactly as the
//!   controller does (the ΔP filter, the window count, the map's scales),
//!   in one place.
//! - [`estimator`], [`load`], [`trim`]: the pressure map and the paper's
//!   Bezier segments, the load points and the tip mass at rest, the
//!   pressure-feedback trim.
//! - [`positioning`]: a long-reach start's booms moved onto the table's
//!   start before it plays.
//! - `vector` (feature `vector`): golden-vector records (tick inputs and
//!   outputs as bytes) for comparing the firmware with the host bit for bit.
//!
//! Inside, not shown: the controller, the oil points, the plausibility
//! checks (stuck channel, reading step), the telescope reference switch, the safety limits, the sensor
//! conversions and the fixed-point types, each its own module.
//!
//! Features: `alloc` (the table encoder), `f64` (the fixed-point types'
//! `f64` conversions, for tools and tests), `vector` (the golden-vector
//! codec), `defmt` (`defmt::Format` on the logged types). The MCU build
//! needs none of them.
//!
//! `#![no_std]`, no allocator (except the encoder), no `unsafe`, and no
//! panic reachable from any public function: no `unwrap`/`expect`, no
//! unchecked indexing, no overflowing arithmetic — enforced by the lints
//! below and by the tests in `core/tests/`.
//!
//! Playing a table: parse it, make a controller at its period, and step it
//! once per tick with the raw sensor counts and the operator's inputs.
//!
//! ```
//! use crane_core::{signature, Controller, MotionTable, OperatorInputs, SensorReadings, State};
//!
//! let file = include_bytes!("../../motions/library/parabola.bin");
//! // the bake signs every table: verify, then parse what was signed
//! let bytes = signature::verify(file, &[signature::DEVELOPMENT_KEY])?;
//! let table = MotionTable::parse(bytes)?;
//! let period_us = table.header().table_period_us;
//! let mut controller = Controller::new(table, period_us)?;
//! // every chamber at 4.50 MPa ((1000 − 410) counts of 7.63 kPa), no
//! // button pressed: idle, valves neutral
//! let readings = SensorReadings { counts: [1000; 8], oil_counts: 0 };
//! let out = controller.step(&readings, OperatorInputs::default());
//! assert_eq!(out.status.state, State::Idle);
//! assert!(out.valves.iter().all(|v| v.raw() == 0));
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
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

pub mod commissioning;
mod controller;
#[cfg(feature = "alloc")]
pub mod encode;
pub mod estimator;
mod fixed;
pub mod image;
pub mod load;
pub mod manifest;
pub mod mirror;
mod oil;
mod plausibility;
pub mod positioning;
mod reference;
pub mod residual;
mod safety;
mod sensor;
pub mod signature;
pub mod table;
pub mod trim;
#[cfg(feature = "vector")]
pub mod vector;
pub mod zeroing;

pub use controller::{
    ConfigError, Controller, Fault, OperatorInputs, State, Status, StepOutput, ZEROING_OUTPUT,
};
pub use estimator::Estimate;
pub use fixed::{Celsius, JointPos, Kilograms, Pascal, ValveCommand};
pub use load::{Blend, LoadModel};
pub use oil::{OilModel, MAX_OIL_DRIFT, OIL_DRIFT_JOINTS};
pub use positioning::PositioningParams;
pub use safety::SafetyLimits;
pub use sensor::{
    OilSensorCalibration, SensorCalibration, SensorReadings, AREA_RATIO_BITS, AREA_RATIO_ONE,
    PLAIN_DP, PRESSURE_CHANNELS,
};
pub use table::{MotionTable, TableError};
pub use trim::{ControlMode, TrimParams};

/// Number of joints of the crane: slew, inner boom, outer boom, telescope.
pub const JOINT_COUNT: usize = 4;

/// Number of proportional valves, one per joint actuator.
pub const VALVE_COUNT: usize = JOINT_COUNT;
