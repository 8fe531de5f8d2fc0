//! The whole-chain tests, in one test binary (one link of the three
//! crates, not one per file): the planner's default motions
//! ([`default_motions`]), plan → bake → replay in the paper's protocol
//! ([`plan_bake_replay`]), and the golden vectors the firmware plays
//! ([`golden_vectors`]).

mod default_motions;
mod golden_vectors;
mod plan_bake_replay;
