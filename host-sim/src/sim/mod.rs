//! The simulated crane: what stands in for the machine. Nothing outside
//! this folder knows how the crane is modelled; the table builder
//! (`crate::build`) does not reach it (`host-sim/tests/layout.rs`).
//!
//! - the plant files it is built from are [`crate::params`] (the builder
//!   reads the crane's description from them too);
//! - [`conditions`]: operating conditions (load, oil temperature, pump
//!   flow, leakage) applied to a plant file;
//! - [`cranes`]: the nominal model, the lab crane, the fleet;
//! - [`rigid_body`]: recursive Newton-Euler dynamics on the planner's DH frames;
//! - [`hydraulics`]: valves, orifices, chambers, actuator geometry, valve sizing;
//! - [`plant`]: the state and the RK4 integrator;
//! - [`sensors`]: pressure transducers and ADC;
//! - [`sim_sessions`]: the builder's sessions (tracking, open-loop plays)
//!   run on the simulated crane: the simulator as one source of recordings.

pub mod conditions;
pub mod cranes;
pub mod hydraulics;
pub mod plant;
pub mod rigid_body;
pub mod sensors;
pub mod sim_sessions;
