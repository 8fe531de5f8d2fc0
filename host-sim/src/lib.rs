//! `crane-sim`: the simulated hydraulic crane, baking of nominal valve
//! signals, and open-loop replay of `crane-core`.
//!
//! - [`params`]: the plant parameter files (valve quirks included);
//! - [`conditions`]: operating conditions (load, oil temperature, pump
//!   flow, leakage) applied to a plant file;
//! - [`cranes`]: the nominal model, the lab crane, the fleet;
//! - [`envelope`]: the rated load, derived from the library's motions;
//! - [`rigid_body`]: recursive Newton-Euler dynamics on the planner's DH frames;
//! - [`hydraulics`]: valves, orifices, chambers, actuator geometry, valve sizing;
//! - [`plant`]: the state and the RK4 integrator;
//! - [`sensors`]: pressure transducers and ADC;
//! - [`bake`]: record on a crane with the commissioning kit, calibrate,
//!   gate, encode;
//! - [`commissioning`]: the commissioning plan a tracking session plays
//!   (`crane_core::commissioning`) and the kit's channels;
//! - [`sessions`]: the sessions a bake runs on a crane (tracking, the
//!   open-loop plays), the only way the bake learns from one;
//! - [`sim_sessions`]: those sessions on the simulated crane;
//! - [`board_stream`]: the commissioning board's defmt stream decoded
//!   into a tracking session;
//! - [`recording`]: the sessions' recording files, written as they are
//!   served and read back for a build from recordings;
//! - [`calibrate`]: the pressure-map fit;
//! - [`load_points`]: the tip masses a table is recorded at and the rest
//!   estimate of the tip mass;
//! - [`provisional`]: the tables the bake's own sessions play, their
//!   supervision opened;
//! - [`trim_design`]: the gains and bounds of a table's pressure-feedback trim;
//! - [`replay`], [`scenario`]: open-loop replays under operator actions and
//!   faults, and the scenario files;
//! - [`estimation`]: the held-out estimation study;
//! - [`campaign`]: the fault matrix (`crane-sim campaign`);
//! - [`profile_study`], [`trim_study`]: TOPP-RA against jerk-limited
//!   tables, open loop against the trim (the demo's sections);
//! - [`scene`]: the logs' Foxglove 3D scene;
//! - [`library`]: the library's tables and manifest;
//! - [`library_image`]: the library as the image the board's library flash
//!   region holds;
//! - [`oil_points`]: the oil temperatures a table serves and their offsets;
//! - [`working_day`]: the library across the crane's envelope (`crane-sim
//!   working-day`);
//! - [`study`]: what the studies and the demo share (cranes, outputs,
//!   report sections);
//! - [`experiments`], [`mcap_log`], [`plots`]: Section VII and its outputs;
//! - [`signing`]: the bake's table signatures and the keys this build
//!   trusts;
//! - [`error`]: the simulator's error type and its file helpers;
//! - [`digest`]: bytes as hex text, SHA-256 digests;
//! - [`golden`]: golden vectors (tick inputs and host outputs) for the firmware.
#![forbid(unsafe_code)]

pub mod bake;
pub mod board_stream;
pub mod calibrate;
pub mod campaign;
pub mod commissioning;
pub mod conditions;
pub mod cranes;
pub mod digest;
pub mod envelope;
pub mod error;
pub mod estimation;
pub mod experiments;
pub mod golden;
pub mod hydraulics;
pub mod library;
pub mod library_image;
pub mod load_points;
pub mod mcap_log;
pub mod oil_points;
pub mod params;
pub mod plant;
pub mod plots;
pub mod profile_study;
pub mod provisional;
pub mod recording;
pub mod replay;
pub mod rigid_body;
pub mod scenario;
pub mod scene;
pub mod sensors;
pub mod sessions;
pub mod signing;
pub mod sim_sessions;
pub mod study;
pub mod trim_design;
pub mod trim_study;
pub mod working_day;

// The planner and the controller count the same joints.
const _: () = assert!(crane_motions::JOINTS == crane_core::JOINT_COUNT);

/// Joints the simulator actuates, one hydraulic actuator each.
pub const ACTUATORS: usize = crane_core::VALVE_COUNT;
