//! Joint positions from differential pressure (paper Section VI): along a
//! known motion, each joint is a Bezier polynomial (eq. 15) of the normalized
//! ΔP of one actuator; the table may hold several segments, each valid for a
//! window of samples, so that a ΔP that is not monotonic over the whole
//! motion can be used piecewise.
//!
//! Fixed-point scheme (bound derived in FORMAT.md, "Estimator accuracy"):
//! - parameter s = (ΔP − ΔP_low)/(ΔP_high − ΔP_low) clamped to [0, 1], in
//!   Q24 (floor division; error < 2⁻²⁴);
//! - control points widened from Q16 to Q24 (8 guard bits);
//! - de Casteljau's recurrence b ← b_i + (b_{i+1} − b_i)·s, each step rounded
//!   to nearest in Q24 (error ≤ 2⁻²⁵ per level, and the levels' errors do not
//!   grow: each level is a convex combination of the previous one);
//! - the result rounded to Q16: total error ≤ 2⁻¹⁷ + N·2⁻²⁵ + (spread)·2⁻²⁴
//!   units ≈ 8 µrad, far below the 1e-4 target.
//!
//! Magnitudes: table values are limited to |v| ≤ 64·2¹⁶, so widened values
//! are below 2³⁰, differences below 2³¹ and products with s (≤ 2²⁴) below
//! 2⁵⁵: no i64 overflow; the code still uses saturating operations.

use crate::fixed::{JointPos, Pascal};
use crate::table::{MotionTable, Segment, MAX_ORDER};
use crate::JOINT_COUNT;

/// Fractional bits of the normalized parameter.
pub const PARAM_BITS: u32 = 24;
/// Guard bits added to control points during evaluation.
const GUARD_BITS: u32 = 8;
const ONE: i64 = 1 << PARAM_BITS;
const HALF: i64 = 1 << (PARAM_BITS - 1);

/// An estimate of every joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Estimate {
    /// Estimated positions.
    pub joints: [JointPos; JOINT_COUNT],
    /// ΔP was outside the segment's domain and was clamped to it.
    pub clamped: bool,
}

/// s = (ΔP − low)/(high − low) in Q24, clamped to [0, 1]; `true` when it
/// had to be clamped.
pub fn normalized_parameter(dp: Pascal, low: Pascal, high: Pascal) -> (i64, bool) {
    if dp <= low {
        return (0, dp < low);
    }
    if dp >= high {
        return (ONE, dp > high);
    }
    // low < dp < high: 0 < dp − low < high − low < 2^32, so the shifted
    // numerator is below 2^56 and nothing wraps.
    let num = i64::from(dp.0).wrapping_sub(i64::from(low.0)).wrapping_shl(PARAM_BITS);
    let den = i64::from(high.0).wrapping_sub(i64::from(low.0)).max(1);
    (num.checked_div(den).unwrap_or(0).clamp(0, ONE), false)
}

/// de Casteljau evaluation at s (Q24) of control points widened to Q24;
/// returns Q24.
///
/// Bounds (why the wrapping operations are exact): control points are
/// Q16.16 within ±[`JointPos::TABLE_LIMIT`] = ±64 (checked by the parser), so widened to Q24
/// they are below 2^30 in magnitude. Every level is a convex combination
/// (0 ≤ s ≤ 1) rounded to nearest, so values stay within the points' range
/// plus one unit per level: |b − a| < 2^31 + 16 and |(b − a)·s| < 2^56.
fn de_casteljau(points: &mut [i64], s: i64) -> i64 {
    let n = points.len();
    for level in 1..n {
        let active = n.saturating_sub(level).saturating_add(1);
        let mut previous: Option<&mut i64> = None;
        for current in points.iter_mut().take(active) {
            if let Some(a) = previous {
                let b = *current;
                let step = b.wrapping_sub(*a).wrapping_mul(s).wrapping_add(HALF) >> PARAM_BITS;
                *a = a.wrapping_add(step);
            }
            previous = Some(current);
        }
    }
    points.first().copied().unwrap_or(0)
}

/// Evaluates `segment` of `table` at the actuators' differential pressures.
pub fn estimate(
    table: &MotionTable<'_>,
    segment: &Segment,
    dp: &[Pascal; JOINT_COUNT],
) -> Estimate {
    let x = dp
        .get(usize::from(segment.actuator))
        .copied()
        .unwrap_or(Pascal(0));
    let (s, clamped) = normalized_parameter(x, segment.dp_low, segment.dp_high);
    let count = usize::from(segment.order)
        .saturating_add(1)
        .min(MAX_ORDER + 1);
    let mut joints = [JointPos(0); JOINT_COUNT];
    for (j, out) in joints.iter_mut().enumerate() {
        let mut points = [0i64; MAX_ORDER + 1];
        for (i, p) in points.iter_mut().take(count).enumerate() {
            *p = i64::from(table.control_point(segment, j, i)) << GUARD_BITS;
        }
        let value = de_casteljau(points.get_mut(..count).unwrap_or(&mut []), s);
        let rounded = value.saturating_add(1 << (GUARD_BITS - 1)) >> GUARD_BITS;
        *out = JointPos(i32::try_from(rounded).unwrap_or(0));
    }
    Estimate { joints, clamped }
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::cast_precision_loss
)]
mod tests {
    use super::*;

    #[test]
    fn parameter_is_clamped_and_flagged() {
        let (lo, hi) = (Pascal(-1000), Pascal(3000));
        assert_eq!(normalized_parameter(Pascal(-1000), lo, hi), (0, false));
        assert_eq!(normalized_parameter(Pascal(-5000), lo, hi), (0, true));
        assert_eq!(normalized_parameter(Pascal(3000), lo, hi), (ONE, false));
        assert_eq!(normalized_parameter(Pascal(9000), lo, hi), (ONE, true));
        assert_eq!(normalized_parameter(Pascal(1000), lo, hi), (ONE / 2, false));
    }

    #[test]
    fn de_casteljau_reproduces_a_line_and_end_points() {
        let mut pts = [0i64, 1 << 24];
        assert_eq!(de_casteljau(&mut pts, ONE / 4), 1 << 22);
        let mut pts = [5i64 << 24, -3 << 24, 7 << 24];
        assert_eq!(de_casteljau(&mut pts, 0), 5 << 24);
        let mut pts = [5i64 << 24, -3 << 24, 7 << 24];
        assert_eq!(de_casteljau(&mut pts, ONE), 7 << 24);
    }
}
