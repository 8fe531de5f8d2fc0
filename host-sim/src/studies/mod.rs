//! Studies and reports: what the demo, `working-day`, `campaign` and the
//! other study commands measure with the library on the simulated cranes,
//! each against its baseline.
//!
//! - [`study`]: what the studies and the demo share (cranes, outputs,
//!   report sections);
//! - [`experiments`], [`plots`]: the paper's Section VII and its figures;
//! - [`estimation`]: the held-out estimation study;
//! - [`campaign`]: the fault matrix (`crane-sim campaign`);
//! - [`working_day`]: the library across the crane's envelope (`crane-sim
//!   working-day`);
//! - [`envelope`]: the rated load, derived from the library's motions;
//! - [`profile_study`], [`trim_study`]: TOPP-RA against jerk-limited
//!   tables, open loop against the trim (the demo's sections).

pub mod campaign;
pub mod envelope;
pub mod estimation;
pub mod experiments;
pub mod plots;
pub mod profile_study;
pub mod study;
pub mod trim_study;
pub mod working_day;
