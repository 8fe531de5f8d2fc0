//! `crane-sim`: the simulated hydraulic crane (issue 4).
//!
//! The plant, baking and open-loop replay are not built yet. What exists is
//! the contract with the planner: the simulator consumes
//! [`crane_motions::plan::Plan`] trajectories for the crane it simulates.
#![forbid(unsafe_code)]

/// Joints the simulator actuates, one hydraulic actuator each.
pub const ACTUATORS: usize = crane_core::VALVE_COUNT;

#[cfg(test)]
mod tests {
    #[test]
    fn one_actuator_per_planned_joint() {
        assert_eq!(super::ACTUATORS, crane_motions::JOINTS);
    }
}
