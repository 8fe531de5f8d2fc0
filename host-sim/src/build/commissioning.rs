//! The commissioning plan a tracking session plays
//! (`crane_core::commissioning`, `core/FORMAT.md` "Commissioning plan"),
//! made by the table builder from the plan, the nominal model's valve
//! inverse and the commissioning kit; and the kit itself: which position
//! each kit channel's counts stand for.
//!
//! The board plays these bytes with the kit's counts; the simulator plays
//! the same bytes with the counts a kit on the simulated crane would read
//! (`sim_sessions`), so both record the same command bits.

use crane_core::commissioning::encode::{encode, PlanSpec};
use crane_core::commissioning::{
    JointTracking, KitChannel, PlanRow, TrackingFault, TrackingPlan, KIT_FULL_SCALE,
};
use crane_core::table::FINGERPRINT_LEN;
use crane_core::JointPos;
use crane_motions::crane::JointLimits;
use crane_motions::trajectory::Trajectory;

use crate::build::sessions::{JOINT_LABELS, JOINT_UNITS};
use crate::build::trim_design::ValveInverse;
use crate::error::SimError;

/// Q15.16 and Q7.24 scales of the plan's fields.
const Q16: f64 = 65536.0;
const Q24: f64 = 16_777_216.0;
const Q32: f64 = 4_294_967_296.0;

/// The kit's reach beyond each joint's limits, as a fraction of the joint's
/// range: 0.1, so that a joint at its end stop (the plant files' end-stop
/// margins are a few percent of the range) still reads within the kit's
/// plausible counts.
const KIT_REACH: f64 = 0.1;

/// Counts at the ends of the kit's reach: 1/32 and 31/32 of full scale, so
/// that a broken wire (0 counts) and a short (full scale) read outside the
/// plausible range [`KIT_PLAUSIBLE`].
const KIT_ENDS: (f64, f64) = (
    KIT_FULL_SCALE as f64 / 32.0,
    KIT_FULL_SCALE as f64 * 31.0 / 32.0,
);

/// The plausible counts: 1/64 … 63/64 of full scale (half the margin
/// between the reach's ends and the rails, for the kit's own noise).
const KIT_PLAUSIBLE: (u16, u16) = (KIT_FULL_SCALE / 64, KIT_FULL_SCALE / 64 * 63);

/// Integral limit of the tracking controller [rad·s, m·s]: 0.5, so that
/// the integral's correction (6 1/s² × 0.5 = 3 rad/s) can exceed any joint
/// velocity limit of the cranes served yet cannot wind up without bound
/// while a joint is held (a healthy lab-crane tracking run stays below
/// 0.02: `sim_sessions` test `the_tracking_runs_within_its_limits`).
pub const INTEGRAL_LIMIT: f64 = 0.5;

/// The following-error limit of each joint as a multiple of the bake's
/// tracking gate (`BakeSettings::tracking_gate`): 2. A run that far off the
/// plan would be refused by the gate anyway; stopping it protects the crane
/// and the kit while the technician looks.
pub const FOLLOWING_ERROR_PER_GATE: f64 = 2.0;

/// The widest following-error limit the format allows [rad, m]: 0.5, for
/// the studies that measure how far a tracking goes (`envelope`,
/// `profile_study`) rather than commission a crane.
pub const WIDEST_FOLLOWING_ERROR: f64 = 0.5;

/// The tracking controller's gains, damping and stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingGains {
    /// Position gain [1/s].
    pub position_gain: f64,
    /// Integral gain [1/s²].
    pub integral_gain: f64,
    /// Pressure-feedback damping per joint [valve full scale per MPa of
    /// high-passed ΔP], 0 … 65535 / 65536 (the format's Q0.16).
    pub damping_per_mpa: [f64; 4],
    /// Cut-off of the damping's low-pass \[Hz\].
    pub damping_cutoff_hz: f64,
    /// Following-error limit per joint [rad, m].
    pub following_error: [f64; 4],
}

impl TrackingGains {
    /// `position_gain` and `integral_gain`, undamped, stopping only at
    /// [`WIDEST_FOLLOWING_ERROR`].
    pub fn of(position_gain: f64, integral_gain: f64) -> TrackingGains {
        TrackingGains {
            position_gain,
            integral_gain,
            damping_per_mpa: [0.0; 4],
            damping_cutoff_hz: 1.0,
            following_error: [WIDEST_FOLLOWING_ERROR; 4],
        }
    }

    /// Stopping at [`FOLLOWING_ERROR_PER_GATE`] times the tracking `gate`.
    pub fn stopping_at_twice(self, gate: &[f64; 4]) -> TrackingGains {
        TrackingGains {
            following_error: gate.map(|g| FOLLOWING_ERROR_PER_GATE * g),
            ..self
        }
    }
}

/// What a tracker's stop on `plan` means, in one line.
pub fn describe(fault: &TrackingFault, plan: &TrackingPlan<'_>) -> String {
    match *fault {
        TrackingFault::FollowingError { joint, error } => {
            let j = usize::from(joint).min(3);
            format!(
                "{} {:.4} {} off the plan, beyond its following-error limit of {:.4} {}",
                JOINT_LABELS[j],
                f64::from(error).abs() / Q16,
                JOINT_UNITS[j],
                f64::from(plan.joints()[j].following_error) / Q16,
                JOINT_UNITS[j]
            )
        }
        TrackingFault::KitSensorOutOfRange { channel, counts } => {
            let j = usize::from(channel).min(3);
            let c = &plan.kit()[j];
            format!(
                "the kit's {} sensor reads {counts} counts, outside its plausible {} … {}",
                JOINT_LABELS[j], c.min_counts, c.max_counts
            )
        }
        TrackingFault::PressureSensorOutOfRange { channel, counts } => {
            let j = usize::from(channel / 2).min(3);
            let chamber = if channel % 2 == 0 { 'A' } else { 'B' };
            format!(
                "pressure channel {channel} ({} chamber {chamber}) reads {counts} counts, outside the transducer's valid range",
                JOINT_LABELS[j]
            )
        }
        TrackingFault::Finished => "the plan has no more rows".into(),
    }
}

/// The commissioning kit on a crane: per joint, the channel's map from
/// counts to position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kit {
    /// Slew encoder, inner-boom and outer-boom inclinometers, telescope
    /// draw-wire sensor, each on one oversampled ADC input.
    pub channels: [KitChannel; 4],
}

impl Kit {
    /// A kit whose every channel spans its joint's limits plus
    /// `KIT_REACH` of the range either side over the counts
    /// `KIT_ENDS` (resolution on the lab crane: slew 0.029 mrad, inner
    /// and outer boom 0.036 / 0.051 mrad, telescope 0.030 mm per count).
    pub fn spanning(limits: &JointLimits) -> Kit {
        Kit {
            channels: std::array::from_fn(|j| {
                let range = limits.q_max[j] - limits.q_min[j];
                let lo = limits.q_min[j] - KIT_REACH * range;
                let hi = limits.q_max[j] + KIT_REACH * range;
                let per_count = (hi - lo) / (KIT_ENDS.1 - KIT_ENDS.0);
                KitChannel {
                    min_counts: KIT_PLAUSIBLE.0,
                    max_counts: KIT_PLAUSIBLE.1,
                    origin: ((lo - KIT_ENDS.0 * per_count) * Q16).round() as i32,
                    per_count: (per_count * Q32).round() as i32,
                }
            }),
        }
    }

    /// The counts the kit reads with the joints at `q` (the simulated
    /// kit: exact positions, rounded to the nearest count and clamped to
    /// the ADC's range).
    pub fn counts(&self, q: &[f64; 4]) -> [u16; 4] {
        std::array::from_fn(|j| {
            let c = &self.channels[j];
            let counts = (q[j] - f64::from(c.origin) / Q16) / (f64::from(c.per_count) / Q32);
            counts.round().clamp(0.0, f64::from(KIT_FULL_SCALE)) as u16
        })
    }
}

/// Joint velocities of `traj` at time `t`, linearly interpolated.
fn velocity_at(traj: &Trajectory, t: f64) -> [f64; 4] {
    let x = (t / traj.dt).max(0.0);
    let i = (x.floor() as usize).min(traj.qd.len() - 1);
    let j = (i + 1).min(traj.qd.len() - 1);
    let w = (x - i as f64).clamp(0.0, 1.0);
    std::array::from_fn(|k| (1.0 - w) * traj.qd[i][k] + w * traj.qd[j][k])
}

/// The commissioning plan of `traj`: per tick the planned positions, the
/// planned velocities a valve lag ahead and the cylinder moment arms at
/// the planned positions; the tracking `gains` and following-error limits; the `inverse`'s
/// overlap and openings per cylinder speed; the following-error limits;
/// the `kit`'s channels; the bake's `fingerprint`.
pub fn commissioning_plan(
    traj: &Trajectory,
    inverse: &dyn ValveInverse,
    kit: &Kit,
    gains: &TrackingGains,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Vec<u8>, SimError> {
    if traj.q.len() < 2 || traj.qd.len() != traj.q.len() {
        return Err(SimError::Invalid(format!(
            "commissioning plan: a trajectory of {} positions and {} velocities",
            traj.q.len(),
            traj.qd.len()
        )));
    }
    let damping = damping_terms(gains, traj.dt)?;
    let lag = inverse.valve_lag_s();
    let rows = traj
        .t
        .iter()
        .zip(&traj.q)
        .map(|(&t, q)| {
            let v = velocity_at(traj, t + lag);
            PlanRow {
                q: q.map(JointPos::from_f64),
                v: v.map(|v| (v * Q16).round() as i32),
                arm: std::array::from_fn(|j| (inverse.moment_arm(j, q[j]) * Q24).round() as i32),
            }
        })
        .collect();
    let spec = PlanSpec {
        period_us: (traj.dt * 1e6).round() as u32,
        fingerprint,
        position_gain: (gains.position_gain * Q16).round() as i32,
        integral_gain: (gains.integral_gain * Q16).round() as i32,
        integral_limit: (INTEGRAL_LIMIT * Q16).round() as i32,
        damping_low_pass: damping.0,
        joints: std::array::from_fn(|j| {
            let (overlap, per_speed) = inverse.inverse_terms(j);
            JointTracking {
                overlap: crane_core::ValveCommand::from_f64(overlap).raw(),
                damping: damping.1[j],
                per_speed: per_speed.map(|s| (s * Q24).round() as i32),
                following_error: (gains.following_error[j] * Q16).round() as i32,
            }
        }),
        kit: kit.channels,
        rows,
    };
    encode(&spec).map_err(|e| SimError::Invalid(format!("commissioning plan: {e}")))
}

/// The weight α·2¹⁶ per tick of a one-pole low-pass at `cutoff_hz` for a
/// tick period `period_s`: α = 1 − exp(−2π f_c T), the step-invariant
/// discrete equivalent, rounded and held to 1 … 65535 (the table's ΔP
/// filter stages and the plan's damping low-pass both take it).
pub fn one_pole_alpha_q16(cutoff_hz: f64, period_s: f64) -> u16 {
    let alpha = 1.0 - (-2.0 * std::f64::consts::PI * cutoff_hz * period_s).exp();
    (alpha * Q16).round().clamp(1.0, 65535.0) as u16
}

/// The damping's fields of a plan at period `period_s`: the low-pass
/// coefficient ([`one_pole_alpha_q16`]) and each joint's gain, Q0.16 both;
/// an error for a gain outside 0 … 65535 / 65536 full scale per MPa or a
/// cut-off that is not positive.
fn damping_terms(gains: &TrackingGains, period_s: f64) -> Result<(u16, [u16; 4]), SimError> {
    let fc = gains.damping_cutoff_hz;
    if !(fc.is_finite() && fc > 0.0) {
        return Err(SimError::Invalid(format!(
            "commissioning plan: damping cut-off {fc} Hz is not positive"
        )));
    }
    let low_pass = one_pole_alpha_q16(fc, period_s);
    let mut per_joint = [0u16; 4];
    for (j, (out, g)) in per_joint.iter_mut().zip(gains.damping_per_mpa).enumerate() {
        let q = (g * Q16).round();
        if !(0.0..=65535.0).contains(&q) {
            return Err(SimError::Invalid(format!(
                "commissioning plan: {} damping {g} full scale per MPa is outside 0 … 0.99998",
                JOINT_LABELS[j]
            )));
        }
        *out = q as u16;
    }
    Ok((low_pass, per_joint))
}

/// The positions the kit's `counts` stand for [rad, m]: the tracker's
/// fixed-point reading for a plausible count, the channel's linear map
/// beyond (which the recordings refuse: `recording`).
pub fn kit_positions(kit: &[KitChannel; 4], counts: &[u16; 4]) -> [f64; 4] {
    std::array::from_fn(|j| {
        kit[j].position(counts[j]).map_or_else(
            || {
                f64::from(kit[j].origin) / Q16
                    + f64::from(counts[j]) * f64::from(kit[j].per_count) / Q32
            },
            JointPos::to_f64,
        )
    })
}
