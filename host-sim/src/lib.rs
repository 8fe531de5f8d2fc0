//! `crane-sim`: the simulated hydraulic crane, baking of nominal valve
//! signals, and open-loop replay of `crane-core`.
//!
//! The source is laid out by job, one folder each; the data flows from
//! the first to the last:
//!
//! - [`params`]: the plant files, the crane's description that the
//!   simulated crane is built from and the builder reads (limits, relief,
//!   envelope, nominal valves);
//! - [`sim`]: the simulated crane (conditions, rigid body, hydraulics,
//!   transducers) and the builder's sessions run on it;
//! - [`build`]: the table builder, from a spec, a crane's description and
//!   session recordings to the signed tables and the library image; it
//!   does not reach [`sim`];
//! - [`replays`]: tables played open loop on the simulated crane, their
//!   scenarios, logs, 3D scene and the firmware's golden vectors;
//! - [`studies`]: the demo's and the study commands' measurements;
//! - [`error`]: the simulator's error type and its file helpers.
#![forbid(unsafe_code)]

pub mod build;
pub mod error;
pub mod params;
pub mod replays;
pub mod sim;
pub mod studies;

// The planner and the controller count the same joints.
const _: () = assert!(crane_motions::JOINTS == crane_core::JOINT_COUNT);

/// Joints the simulator actuates, one hydraulic actuator each.
pub const ACTUATORS: usize = crane_core::VALVE_COUNT;
