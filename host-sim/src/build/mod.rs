//! The table builder: from a motion spec, a crane's description and its
//! session recordings to the signed table the board flashes, whoever
//! recorded the sessions (the simulator, a commissioning board). Nothing
//! here reaches the simulated crane (`crate::sim`) or the replays
//! (`host-sim/tests/layout.rs`).
//!
//! - [`sessions`]: the sessions a bake runs on a crane (tracking, the
//!   open-loop plays), the only way the builder learns from one;
//! - [`recording`]: the sessions' recording files, written as they are
//!   served and read back for a build from recordings;
//! - [`board_stream`]: the commissioning board's defmt stream decoded
//!   into a tracking session or play sessions;
//! - [`stages`]: what a build from a crane's recordings still lacks (the
//!   next stage of its commissioning);
//! - [`commissioning`]: the commissioning plan a tracking session plays
//!   (`crane_core::commissioning`) and the kit's channels;
//! - [`bake`]: record, calibrate, gate, encode: the build in order;
//! - [`provisional`]: the tables the bake's own sessions play, their
//!   supervision opened;
//! - [`calibrate`]: the pressure-map fit;
//! - [`load_points`]: the tip masses a table is recorded at and the rest
//!   estimate of the tip mass;
//! - [`oil_points`]: the oil temperatures a table serves and their offsets;
//! - [`residual_fit`]: the pressure-residual rule's models and limit, from
//!   healthy runs of the finished table;
//! - [`trim_design`]: the gains and bounds of a table's pressure-feedback trim;
//! - [`positioning_design`]: the fields of a table's positioning of the
//!   booms onto its start;
//! - [`library`]: the library's tables and manifest;
//! - [`library_image`]: the library as the image the board's library flash
//!   region holds, and a commissioning-play region;
//! - [`signing`]: the tables' signatures and the keys this build trusts;
//! - [`digest`]: bytes as hex text, SHA-256 digests.

pub mod bake;
pub mod board_stream;
pub mod calibrate;
pub mod commissioning;
pub mod digest;
pub mod library;
pub mod library_image;
pub mod load_points;
pub mod oil_points;
pub mod positioning_design;
pub mod provisional;
pub mod recording;
pub mod residual_fit;
pub mod sessions;
pub mod signing;
pub mod stages;
pub mod trim_design;
