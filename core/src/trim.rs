//! The pressure-feedback trim (control mode `trim`, FORMAT.md "Control
//! mode trim"): the valve command is the table's feed-forward plus a
//! bounded proportional correction from the pressure estimate,
//!
//! c_j = clamp(round(g_j·(q_nom,j(t) − q̂_j)/2¹⁶), ±a_j),
//! u_j = u_ff,j(t) + smooth(c_j),
//!
//! with the gain g_j (valve counts per rad, or per m for the telescope) and
//! the authority a_j (valve counts) from the table, within the firmware's
//! [`crate::SafetyLimits`]. The correction passes a first-order low-pass
//! with the table's second ΔP-filter weight α₂ (0.3 Hz from the baker)
//! before it is added (`Smoother`): the pressure map's coefficients
//! change from one 0.1 s window to the next, and the steps they put into
//! the estimate would otherwise reach the valves as a 10 Hz ripple next to
//! the boom mode. A joint the pressures do not observe has no trim (its
//! "estimate" is the nominal position). A correction held at its authority
//! for more than the table's saturation ticks aborts the run
//! ([`crate::Fault::TrimSaturated`]): the crane is further off than the
//! trim may pull it back, the loop oscillates, or the valve does not
//! answer.
//!
//! Integer arithmetic only: one 32×32→64 multiply per joint for the
//! correction and one for the smoother.

use crate::estimator::Estimate;
use crate::fixed::{JointPos, ValveCommand};
use crate::JOINT_COUNT;

pub use crate::table::{ControlMode, TrimParams};

/// The trim's corrections of one tick, and whether one of them is held at
/// its authority.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Correction {
    /// Correction per joint \[raw valve counts\], within ±authority.
    pub valves: [i32; JOINT_COUNT],
    /// Bit j set: joint j's correction was clamped to its authority.
    pub saturated: u8,
}

/// The corrections for the estimate `est` at the nominal positions
/// `nominal`. Joints flagged unobserved get none.
pub fn correction(
    params: &TrimParams,
    est: &Estimate,
    nominal: &[JointPos; JOINT_COUNT],
) -> Correction {
    let mut out = Correction::default();
    for (j, (((slot, gain), limit), (q_hat, q_nom))) in out
        .valves
        .iter_mut()
        .zip(params.gain)
        .zip(params.authority)
        .zip(est.joints.iter().zip(nominal))
        .enumerate()
    {
        if gain == 0 || est.unobserved & (1 << j) != 0 {
            continue;
        }
        // positions within ±2²³ (parser, estimator): the error within ±2²⁴,
        // the product within ±2⁵⁵
        let error = i64::from(q_nom.0.saturating_sub(q_hat.0));
        let raw = i64::from(gain).wrapping_mul(error).wrapping_add(1 << 15) >> 16;
        let limit = i64::from(limit);
        if raw > limit || raw < limit.wrapping_neg() {
            out.saturated |= 1 << j;
        }
        *slot = i32::try_from(raw.clamp(limit.wrapping_neg(), limit)).unwrap_or(0);
    }
    out
}

/// Fractional bits of the smoother's state (valve counts · 2⁴).
const SMOOTH_BITS: u32 = 4;

/// The first-order low-pass the corrections pass through, per joint, in
/// valve counts · 2⁴ (|state| ≤ 2¹⁹: one 32×32→64 multiply per joint).
/// It starts at zero when a run starts, so the first correction ramps in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub(crate) struct Smoother {
    state: [i32; JOINT_COUNT],
}

impl Smoother {
    /// One update toward `target` (valve counts, within ±full scale) with
    /// weight `alpha_q16`/2¹⁶ of the joints in `joints` (bit j; the others'
    /// targets are always 0, so their state and output stay 0); the
    /// smoothed corrections, rounded to counts. Each stays between its
    /// previous value and its target, so within the authority.
    pub fn update(
        &mut self,
        target: &[i32; JOINT_COUNT],
        alpha_q16: u16,
        joints: u8,
    ) -> [i32; JOINT_COUNT] {
        let mut out = [0; JOINT_COUNT];
        for (j, ((y, x), slot)) in self
            .state
            .iter_mut()
            .zip(target)
            .zip(out.iter_mut())
            .enumerate()
        {
            if joints & (1 << j) == 0 {
                continue;
            }
            let full = i32::from(ValveCommand::FULL_SCALE);
            let x = (*x)
                .clamp(full.wrapping_neg(), full)
                .wrapping_shl(SMOOTH_BITS);
            *y = crate::estimator::toward(*y, x, i32::from(alpha_q16));
            // floor toward the target's side never leaves [y, x]; round
            *slot = y.wrapping_add(1 << (SMOOTH_BITS - 1)) >> SMOOTH_BITS;
        }
        out
    }
}

/// The feed-forward `ff` plus the corrections `valves` (valve counts),
/// each held to ±full scale.
pub fn apply(
    ff: [ValveCommand; JOINT_COUNT],
    valves: &[i32; JOINT_COUNT],
) -> [ValveCommand; JOINT_COUNT] {
    let full = i32::from(ValveCommand::FULL_SCALE);
    let mut out = ff;
    for (slot, c) in out.iter_mut().zip(*valves) {
        let v = i32::from(slot.raw())
            .saturating_add(c)
            .clamp(full.wrapping_neg(), full);
        *slot = ValveCommand::from_raw(i16::try_from(v).unwrap_or(0));
    }
    out
}
