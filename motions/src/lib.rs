//! `crane-motions`: path-constrained, time-efficient motion planning for the
//! 4-joint hydraulic forestry crane of Ortíz Morales et al. ("Steps in
//! trajectory planning and controller design for a hydraulically driven crane
//! with limited sensing").
//!
//! Pipeline (see [`plan::plan`]): crane model ([`crane`], [`kinematics`]) →
//! tip path ([`path`]) → telescope redundancy ([`telescope`], [`optimize`]) →
//! joint path and velocity envelope ([`joint_path`], [`envelope`]) → velocity
//! profile ([`profile`], jerk-limited by [`shaper`]) and re-planning from rest ([`timeline`]) → sampled
//! [`trajectory::Trajectory`], exported by [`output`] and drawn by [`plot`].
#![forbid(unsafe_code)]

pub mod crane;
pub mod envelope;
pub mod error;
pub mod feasibility;
pub mod input;
pub mod joint_path;
pub mod kinematics;
pub mod linkage;
pub mod optimize;
pub mod output;
pub mod path;
pub mod plan;
pub mod plot;
pub mod profile;
pub mod shaper;
pub mod spec;
pub mod telescope;
pub mod timeline;
pub mod trajectory;
pub mod urdf;

/// Revision of the planning algorithms: bump it whenever a change to the
/// planner (not to a spec or crane file) changes the trajectories it plans,
/// so that a table's provenance fingerprint, which includes it, changes
/// too. 1: TOPP-RA; 2: the jerk-limited profile, margins and the cycle
/// objective.
pub const PLANNER_REVISION: u32 = 2;

/// Number of joints: slew, inner boom, outer boom, telescope (the
/// simulator checks at compile time that `crane_core::JOINT_COUNT` agrees).
pub const JOINTS: usize = 4;
