//! The gains and bounds of a table's pressure-feedback trim (control mode
//! `trim`, `crane_core::trim`), chosen by the bake from the nominal model.
//!
//! The trim closes a proportional loop around each observed joint:
//! u_trim = K·(q_nom − q̂). Seen from the correction, a joint is an
//! integrator with the valve's gain G (joint velocity per unit command,
//! above the spool overlap), so the loop's crossover is ω_c = K·G. The
//! estimate reaches the loop through the controller's two-stage ΔP
//! low-pass (1 Hz and 0.3 Hz, FORMAT.md), whose lag the loop must not
//! meet, and the boom mode (4.5–5 Hz) must not be excited at all. So:
//!
//! - only the booms are trimmed ([`TRIMMED_JOINTS`]);
//! - G_j is the largest valve gain of joint j along the nominal motion, in
//!   either direction (the model's valve inverse at each sample's
//!   position: meter-in area, chamber area and lever arm), so that the real
//!   crossover is at most ω_c everywhere on the path;
//! - K_j = ω_c / G_j with ω_c = [`TrimSettings::bandwidth_rad_s`];
//! - the authority a_j = K_j·e_full, the correction of an error
//!   e_full = [`TrimSettings::full_authority_at`], within the firmware's
//!   bound;
//! - a correction held at its authority for longer than
//!   [`TrimSettings::saturation_s`] aborts.

use crane_core::{SafetyLimits, TrimParams, ValveCommand};
use crane_motions::trajectory::Trajectory;
use serde::Serialize;

use crate::build::calibrate::OBSERVED_JOINTS;

/// A model's valve inverse: the command (−1 … 1) that moves joint `j` at
/// position `q` [rad, m] at velocity `v` [rad/s, m/s] (the nominal model's
/// hydraulics, `crate::sim::hydraulics::Hydraulics`).
pub trait ValveInverse: Sync {
    /// The command for velocity `v` of joint `j` at `q`.
    fn command_for_velocity(&self, j: usize, q: f64, v: f64) -> f64;
    /// The moment arm of joint `j`'s cylinder at `q`: cylinder speed per
    /// joint velocity [m per rad or m].
    fn moment_arm(&self, j: usize, q: f64) -> f64;
    /// The inverse's terms for joint `j`: the spool overlap (fraction of
    /// full stroke) and the opening per cylinder speed extending and
    /// retracting [1 per m/s]: command = sign·(overlap + min(|arm·v| ×
    /// opening per speed, 1)·(1 − overlap)).
    fn inverse_terms(&self, j: usize) -> (f64, [f64; 2]);
    /// The valve's lag \[s\]: the spool's time constant, 1 / (2π × its
    /// bandwidth); the tracking leads the planned velocity by it.
    fn valve_lag_s(&self) -> f64;
}

/// Joints the trim corrects (bit j): the inner and the outer boom, whose
/// positions the pressures measure through the gravity moments. Not the
/// slew (not observed: no gravity load about its axis) and not the
/// telescope: its extension changes the booms' moments little and its own
/// ΔP not at all, so a trim on it acts on the estimate's noise. Measured on
/// the 10-revolution circle from 20 ±0.02 starts (`crane-sim trim-study`):
/// with the telescope trimmed too, 20 of 20 runs aborted
/// (`TrimSaturated`); without it all finished.
pub const TRIMMED_JOINTS: u8 = 0b0110 & OBSERVED_JOINTS;

/// The bake's choices for a trim (documented on each field).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrimSettings {
    /// Crossover of the trim loop ω_c [rad/s]: 0.5 (0.08 Hz). Sixty times
    /// below the boom mode; the estimate's filter poles (2π·0.3 = 1.9 and
    /// 2π·1 = 6.3 rad/s) cost atan(0.5/1.9) + atan(0.5/6.3) = 19° of phase
    /// there, leaving a 71° margin on the integrating joint. Its time
    /// constant, 2 s, is short against a circle revolution (5 s) and long
    /// against the 0.1 s the deviation check debounces over.
    pub bandwidth_rad_s: f64,
    /// Error at which the correction reaches its authority [rad, or m for
    /// the telescope]: 0.03, one and a half times the ±0.02 spread of the
    /// healthy starts (a healthy start is pulled in without saturating)
    /// and below the deviation limits the bake sets for trim tables
    /// (0.033 / 0.035 rad on parabola-trim's booms), so that a crane the
    /// trim cannot pull back saturates it before it is that far off.
    pub full_authority_at: f64,
    /// Longest a correction may stay at its authority before the abort
    /// \[s\]: 0.5, half the firmware's 1 s bound and five times the
    /// deviation debounce: a crane held that long at full correction is not
    /// answering it (a dead valve), which the deviation check alone would
    /// see only once the estimate has crossed its limit.
    pub saturation_s: f64,
}

impl Default for TrimSettings {
    fn default() -> Self {
        TrimSettings {
            bandwidth_rad_s: 0.5,
            full_authority_at: 0.03,
            saturation_s: 0.5,
        }
    }
}

/// A trim as the bake chose it, in SI units, and its table fields.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrimDesign {
    /// G_j: the largest valve gain along the motion [rad/s (m/s) per unit
    /// command]; 0 for a joint without trim.
    pub valve_gain: [f64; 4],
    /// K_j [unit command per rad (m)].
    pub gain: [f64; 4],
    /// a_j [unit command].
    pub authority: [f64; 4],
    /// The table fields.
    #[serde(skip)]
    pub params: TrimParams,
}

/// Joint velocity per unit of command above the spool overlap of `model`'s
/// joint `j` at position `q`, in the direction of `sign` (the model's
/// valve inverse is linear there: two velocities give its slope).
fn valve_gain_at(model: &dyn ValveInverse, j: usize, q: f64, sign: f64) -> f64 {
    let (v1, v2) = (0.02 * sign, 0.04 * sign);
    let u1 = model.command_for_velocity(j, q, v1);
    let u2 = model.command_for_velocity(j, q, v2);
    let du = u2 - u1;
    if du.abs() < 1e-12 {
        0.0
    } else {
        (v2 - v1) / du
    }
}

/// The trim for `traj`, played at its sample period on a crane like
/// `model`.
pub fn design(model: &dyn ValveInverse, traj: &Trajectory, settings: &TrimSettings) -> TrimDesign {
    let full = f64::from(ValveCommand::FULL_SCALE);
    let bound = f64::from(SafetyLimits::FIRMWARE.max_trim_authority) / full;
    let mut out = TrimDesign {
        valve_gain: [0.0; 4],
        gain: [0.0; 4],
        authority: [0.0; 4],
        params: TrimParams {
            saturation_ticks: ((settings.saturation_s / traj.dt).round()).clamp(1.0, 65535.0)
                as u16,
            ..TrimParams::default()
        },
    };
    for j in (0..4).filter(|j| TRIMMED_JOINTS & (1 << j) != 0) {
        let g = traj
            .q
            .iter()
            .flat_map(|q| [1.0, -1.0].map(|sign| valve_gain_at(model, j, q[j], sign)))
            .fold(0.0f64, f64::max);
        if g <= 0.0 {
            continue;
        }
        let k = settings.bandwidth_rad_s / g;
        let a = (k * settings.full_authority_at).min(bound);
        out.valve_gain[j] = g;
        out.gain[j] = k;
        out.authority[j] = a;
        out.params.gain[j] = (k * full).round().clamp(0.0, f64::from(i32::MAX)) as i32;
        out.params.authority[j] = (a * full).floor().clamp(0.0, bound * full) as u16;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crane_motions::crane::Crane;

    use crate::params::PlantParams;
    use crate::sim::plant::{Plant, DEFAULT_DT};

    /// The valve gain the design reads off the model's valve inverse is the
    /// one the simulated crane shows: on the nominal plant at rest in mid
    /// range, the steady velocity at commands 0.4 and 0.6 differs by
    /// G·0.2 within 10% (the inverse neglects the meter-out edge and the
    /// load's effect on the compensated flow), for both booms and both
    /// directions.
    #[test]
    fn the_valve_gain_is_the_crane_s() {
        let crane = Crane::umea_lab();
        let plant = Plant::new(&PlantParams::default_lab(), &crane);
        let l = &crane.limits;
        let q0: [f64; 4] = std::array::from_fn(|j| 0.5 * (l.q_min[j] + l.q_max[j]));
        for j in [1usize, 2] {
            for sign in [1.0, -1.0] {
                let speed = |u: f64| {
                    let mut s = plant.at_rest(q0, 2e6);
                    let mut cmd = [0.0; 4];
                    cmd[j] = sign * u;
                    // settle 0.3 s, then average over 0.2 s (mid range: no
                    // joint reaches a limit)
                    plant.advance(&mut s, &cmd, 0.3, DEFAULT_DT).unwrap();
                    let start = s.q[j];
                    plant.advance(&mut s, &cmd, 0.2, DEFAULT_DT).unwrap();
                    (s.q[j] - start) / 0.2
                };
                let measured = (speed(0.6) - speed(0.4)).abs() / 0.2;
                let model = valve_gain_at(&plant.hydraulics, j, q0[j], sign);
                assert!(
                    (measured / model - 1.0).abs() < 0.1,
                    "joint {j} sign {sign}: crane {measured:.4}, model {model:.4}"
                );
            }
        }
    }

    /// The design: K = ω_c/G and a = K·e_full on the booms only, none on
    /// the slew and the telescope, every authority within the firmware's
    /// bound, the saturation time in ticks.
    #[test]
    fn the_design_follows_its_rules() {
        let crane = Crane::umea_lab();
        let plant = Plant::new(&PlantParams::default_lab(), &crane);
        let spec = crane_motions::spec::MotionSpec::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../motions/specs/parabola.toml"
        )))
        .unwrap();
        let plan = crane_motions::plan::plan_spec(&spec).unwrap();
        let settings = TrimSettings::default();
        let d = design(&plant.hydraulics, &plan.trajectory, &settings);
        for j in [0usize, 3] {
            assert_eq!(
                (d.gain[j], d.params.gain[j], d.params.authority[j]),
                (0.0, 0, 0)
            );
        }
        let full = f64::from(ValveCommand::FULL_SCALE);
        for j in [1usize, 2] {
            assert!(d.valve_gain[j] > 0.0);
            assert!((d.gain[j] * d.valve_gain[j] - settings.bandwidth_rad_s).abs() < 1e-12);
            assert!((d.authority[j] - d.gain[j] * settings.full_authority_at).abs() < 1e-12);
            assert_eq!(d.params.gain[j], (d.gain[j] * full).round() as i32);
            assert!(d.params.authority[j] <= SafetyLimits::FIRMWARE.max_trim_authority);
        }
        assert_eq!(d.params.saturation_ticks, 50);
    }
}
