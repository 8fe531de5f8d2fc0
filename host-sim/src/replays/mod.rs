//! Tables played on the simulated crane: open-loop replays through
//! `crane-core` under operator actions and faults, and what they write.
//!
//! - [`replay`]: one replay, its log and its metrics;
//! - [`scenario`]: the scenario files (operator actions, sensor, valve and
//!   condition changes);
//! - [`mcap_log`]: the replay logs (MCAP, a JSON Schema per channel);
//! - [`scene`]: the logs' Foxglove 3D scene;
//! - [`golden`]: golden vectors (tick inputs and host outputs) for the
//!   firmware's QEMU tests;
//! - [`play_vectors`]: the bake's open-loop plays as golden vectors of the
//!   firmware's commissioning plays.

pub mod golden;
pub mod mcap_log;
pub mod play_vectors;
pub mod replay;
pub mod scenario;
pub mod scene;
