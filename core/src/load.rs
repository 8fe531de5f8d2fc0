//! Load points: a table recorded at several tip masses (grapple and load),
//! and the tip mass the controller estimates at rest before it starts
//! (FORMAT.md, "Load points").
//!
//! A table holds its feed-forward and its nominal filtered ΔP once per load
//! point (tip masses m₀ < m₁ < … < m_{K−1}, K ≤ [`MAX_LOAD_POINTS`]). While
//! the crane is armed at rest the controller estimates the tip mass from
//! the rest average of the ΔPs,
//! m̂ = m₀ + b + Σ_a g_a·(ΔP_rest,a − ΔP_nom,a(m₀, sample 0)),
//! with the bias b and the gains g_a [kg/Pa] the bake fitted on static poses
//! across the load range. A start with m̂ outside the table's accepted
//! range is refused (`Fault::PayloadOutOfRange`); otherwise m̂ is frozen at
//! start, and every row the controller reads (valve commands, nominal ΔP)
//! is the linear interpolation between the two load points around m̂
//! ([`Blend`]), clamped to the end points. A table of one load point
//! plays as before.
//!
//! Fixed point: gains are Q32 kg/Pa (raw = round(g·2³²), |g| < 0.5 kg/Pa);
//! the sum Σ g_a·x_a with |x_a| ≤ 2²⁷ (ΔP limit of the parser and filter)
//! stays below 4·2⁵⁸, exact in i64; the result is rounded once to Q16 kg.
//! The blend weight is Q16 (0 … 65535), one 64-bit division per armed
//! tick.

use crate::fixed::{Kilograms, Pascal};
use crate::JOINT_COUNT;

/// Most load points a table holds.
pub const MAX_LOAD_POINTS: usize = 9;

/// Fractional bits of a rest-load gain beyond kg/Pa.
pub const REST_GAIN_BITS: u32 = 32;

/// What a table says about the load it was recorded at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LoadModel {
    /// Load points in use (1 … [`MAX_LOAD_POINTS`]).
    pub count: u8,
    /// Tip mass of each load point, increasing (unused entries 0).
    pub points: [Kilograms; MAX_LOAD_POINTS],
    /// Estimated tip masses a start is accepted at: [low, high].
    pub range: (Kilograms, Kilograms),
    /// Bias b of the rest estimate.
    pub rest_bias: Kilograms,
    /// Gains g_a of the rest estimate on each actuator's rest ΔP deviation
    /// (Q32 kg/Pa).
    pub rest_gain: [i32; JOINT_COUNT],
}

/// Where a value lies among a table's points (a tip mass among the load
/// points, an oil temperature among the oil points): the lower point and
/// the Q16 weight of the next one (0 at or below the first point, and at
/// or above the last).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Blend {
    /// Index of the lower load point.
    pub lower: u8,
    /// Weight of load point `lower + 1`, Q16 (0 … 65535).
    pub weight_q16: i32,
}

impl LoadModel {
    /// The heaviest load point's tip mass (the last in use).
    pub fn heaviest(&self) -> Kilograms {
        self.points
            .get(usize::from(self.count.saturating_sub(1)))
            .copied()
            .unwrap_or_default()
    }

    /// The tip mass the rest ΔPs `rest` say, against the first load
    /// point's nominal ΔP at sample 0 `nominal_rest`.
    pub fn estimate(
        &self,
        rest: &[Pascal; JOINT_COUNT],
        nominal_rest: &[Pascal; JOINT_COUNT],
    ) -> Kilograms {
        let base = i64::from(self.points[0].raw()).wrapping_add(i64::from(self.rest_bias.raw()));
        // Q16 kg << 32 = Q48; each gain·x is Q32·Pa = Q32 kg, << 16 = Q48:
        // instead, shift the base to Q32 and drop 16 bits at the end
        let mut acc = base.wrapping_shl(REST_GAIN_BITS - Kilograms::FRAC_BITS);
        for ((g, r), n) in self.rest_gain.iter().zip(rest).zip(nominal_rest) {
            // |x| ≤ 2^27 and |g| < 2^31: below 2^58 each
            let x = i64::from(r.raw()).wrapping_sub(i64::from(n.raw()));
            acc = acc.wrapping_add(i64::from(*g).wrapping_mul(x));
        }
        let half = 1i64 << (REST_GAIN_BITS - Kilograms::FRAC_BITS - 1);
        let q16 = acc.wrapping_add(half) >> (REST_GAIN_BITS - Kilograms::FRAC_BITS);
        Kilograms::from_raw(
            i32::try_from(q16.clamp(i64::from(i32::MIN), i64::from(i32::MAX))).unwrap_or(0),
        )
    }

    /// Whether a start at estimated tip mass `m` is accepted.
    pub fn accepts(&self, m: Kilograms) -> bool {
        m >= self.range.0 && m <= self.range.1
    }

    /// The load points around `m` and the weight of the upper one.
    pub fn blend(&self, m: Kilograms) -> Blend {
        blend_among(used(&self.points, self.count).map(Kilograms::raw), m.raw())
    }
}

/// The first `count` of a table's `points` (at least one, at most all).
pub fn used<T: Copy>(points: &[T], count: u8) -> impl Iterator<Item = T> + Clone + '_ {
    let n = usize::from(count).clamp(1, points.len().max(1));
    points.get(..n).unwrap_or(&[]).iter().copied()
}

/// Where `x` lies among the increasing `points` (raw values of one
/// quantity, differences below 2²⁷): the lower point and the Q16 weight
/// of the next, clamped to the first and the last point.
pub fn blend_among(points: impl Iterator<Item = i32> + Clone, x: i32) -> Blend {
    let mut last = 0usize;
    for (i, (lo, hi)) in points.clone().zip(points.skip(1)).enumerate() {
        last = i.saturating_add(1);
        if x < hi {
            let lower = u8::try_from(i).unwrap_or(0);
            if x <= lo {
                return Blend {
                    lower,
                    weight_q16: 0,
                };
            }
            // 0 < x − lo < hi − lo ≤ 2^27: the quotient is below 2^16
            let num = i64::from(x.wrapping_sub(lo)).wrapping_shl(16);
            let den = i64::from(hi.wrapping_sub(lo)).max(1);
            let w = num.checked_div(den).unwrap_or(0);
            return Blend {
                lower,
                weight_q16: i32::try_from(w).unwrap_or(0),
            };
        }
    }
    // at or beyond the last point (or the only one)
    Blend {
        lower: u8::try_from(last).unwrap_or(0),
        weight_q16: 0,
    }
}

/// The row `row(point)` of `blend`'s lower point mixed with the next
/// point's by its weight (read once when the weight is 0): the load
/// points' valve commands and nominal ΔP, the oil points' offsets.
pub fn blended(blend: Blend, row: impl Fn(u8) -> [i32; JOINT_COUNT]) -> [i32; JOINT_COUNT] {
    let a = row(blend.lower);
    if blend.weight_q16 == 0 {
        return a;
    }
    blend_rows(a, row(blend.lower.saturating_add(1)), blend.weight_q16)
}

/// Rows `a` and `b` mixed with the Q16 `weight` of `b`, rounded to nearest
/// (|b − a| ≤ 2²⁸ for every row the parser admits, weight < 2¹⁶: one
/// 32×32→64 multiply each, below 2⁴⁴).
pub fn blend_rows(a: [i32; JOINT_COUNT], b: [i32; JOINT_COUNT], weight: i32) -> [i32; JOINT_COUNT] {
    if weight == 0 {
        return a;
    }
    let mut out = a;
    for ((slot, a), b) in out.iter_mut().zip(a).zip(b) {
        let step = i64::from(b.wrapping_sub(a))
            .wrapping_mul(i64::from(weight))
            .wrapping_add(1 << 15)
            >> 16;
        *slot = i32::try_from(i64::from(a).saturating_add(step)).unwrap_or(a);
    }
    out
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::float_arithmetic,
    clippy::cast_possible_truncation
)]
mod tests {
    use super::*;

    fn kg(v: i32) -> Kilograms {
        Kilograms::from_raw(v << 16)
    }

    fn model() -> LoadModel {
        LoadModel {
            count: 3,
            points: [
                kg(72),
                kg(146),
                kg(220),
                kg(0),
                kg(0),
                kg(0),
                kg(0),
                kg(0),
                kg(0),
            ],
            range: (kg(62), kg(230)),
            rest_bias: kg(0),
            rest_gain: [0; JOINT_COUNT],
        }
    }

    #[test]
    fn the_blend_finds_the_points_around_a_mass() {
        let m = model();
        // mass, lower point, weight of the next
        for (mass, lower, weight_q16) in [
            (50, 0, 0),
            (72, 0, 0),
            (109, 0, 32768),
            (146, 1, 0),
            (201, 1, (55 << 16) / 74),
            (220, 2, 0),
            (300, 2, 0),
        ] {
            assert_eq!(m.blend(kg(mass)), Blend { lower, weight_q16 }, "{mass} kg");
        }
        let single = LoadModel {
            count: 1,
            ..model()
        };
        assert_eq!(
            single.blend(kg(150)),
            Blend {
                lower: 0,
                weight_q16: 0
            }
        );
    }

    #[test]
    fn the_rest_estimate_is_the_affine_map() {
        // 1 kg per 10 kPa on actuator 3, −0.5 kg per 10 kPa on actuator 1
        let g = |kg_per_pa: f64| (kg_per_pa * 4294967296.0).round() as i32;
        let m = LoadModel {
            rest_bias: kg(3),
            rest_gain: [0, g(-0.5e-4), 0, g(1e-4)],
            ..model()
        };
        let nominal = [
            Pascal(0),
            Pascal(2_000_000),
            Pascal(3_000_000),
            Pascal(500_000),
        ];
        let rest = [
            Pascal(7),
            Pascal(2_100_000),
            Pascal(3_000_000),
            Pascal(1_000_000),
        ];
        // 72 + 3 − 0.5·10 + 1·50 = 120 kg, within the gains' rounding:
        // 0.5·2⁻³² kg/Pa on 600 kPa of inputs is 7e-5 kg, 4.6 raw units
        let e = m.estimate(&rest, &nominal);
        assert!((e.raw() - (120 << 16)).abs() <= 5, "{e:?}");
        assert!(m.accepts(e) && !m.accepts(kg(231)) && !m.accepts(kg(61)));
    }

    #[test]
    fn rows_blend_to_nearest() {
        assert_eq!(
            blend_rows([0, 10, -10, 5], [100, 20, 10, 5], 32768),
            [50, 15, 0, 5]
        );
        assert_eq!(blend_rows([1, 2, 3, 4], [9, 9, 9, 9], 0), [1, 2, 3, 4]);
    }
}
