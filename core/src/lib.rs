//! `crane-core`: the code that runs on the valve controller.
//!
//! This crate is `#![no_std]`, allocation-free and `unsafe`-free. It will hold
//! the motion-table format, fixed-point feed-forward playback, the
//! pressure-to-position estimator and the supervisor (issue 3). For now it
//! defines only the facts every other crate shares: the joint and valve count
//! of the crane.
#![no_std]
#![forbid(unsafe_code)]

/// Number of joints of the crane: slew, inner boom, outer boom, telescope.
pub const JOINT_COUNT: usize = 4;

/// Number of proportional valves, one per joint actuator.
pub const VALVE_COUNT: usize = JOINT_COUNT;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_valve_per_joint() {
        assert_eq!(VALVE_COUNT, JOINT_COUNT);
        assert_eq!(JOINT_COUNT, 4);
    }
}
