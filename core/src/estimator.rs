//! Joint positions from differential pressure, two kinds (FORMAT.md,
//! "Estimators"):
//!
//! - **paper Bezier** (paper Section VI): along a known motion, each joint is
//!   a Bezier polynomial (eq. 15) of the normalized raw ΔP of one actuator;
//!   the table may hold several segments, each valid for a window of
//!   samples, so that a ΔP that is not monotonic over the whole motion can be
//!   used piecewise;
//! - **pressure map**: every actuator's ΔP is low-pass filtered
//!   ([`DpFilter`]), and per time window the deviation of the joints from
//!   their nominal positions is an affine function of the deviation of the
//!   filtered ΔPs from their nominal values, q̂ = q_nom(t) + b_w +
//!   K_w·(ΔP_f − ΔP_nom(t)), calibrated by the bake on the crane itself.
//!
//! Either way, a joint the table marks as not observed gets its nominal
//! position, flagged, never a number that pretends to be a measurement.
//!
//! Fixed-point scheme of the Bezier kind (bound derived in FORMAT.md):
//! - parameter s = (ΔP − ΔP_low)/(ΔP_high − ΔP_low) clamped to [0, 1], in
//!   Q30 (floor division; error < 2⁻³⁰);
//! - the Bernstein basis b_i = C(N,i)(1−s)^(N−i)s^i in Q30, built once per
//!   tick and shared by the four joints, by raising the degree one level at a
//!   time: u_i = round(s·b_i), b_i ← b_i − u_i + u_{i−1}. The basis stays
//!   non-negative and sums to exactly 2³⁰ at every level (the updates
//!   telescope), and each level adds at most one rounding per value;
//! - each joint is the dot product of its Q16.16 control points with the
//!   basis, accumulated exactly in i64 and rounded once to Q16.16.
//!
//! Cost on the Cortex-M4: N(N+1)/2 multiplies for the basis and 4(N+1)
//! multiply-accumulates, against 4·N(N+1)/2 for de Casteljau per joint.
//!
//! Magnitudes (why the wrapping operations are exact): table values are
//! limited to |v| ≤ 64·2¹⁶ = 2²² by the parser, basis values to [0, 2³⁰], so
//! each product is below 2⁵², a joint's sum below 9·2⁵² < 2⁵⁶, and
//! s·b_i ≤ 2⁶⁰.

use crate::fixed::{JointPos, Kilograms, Pascal};
use crate::table::{MotionTable, Segment, WindowLayout};
use crate::JOINT_COUNT;

/// Fractional bits of the normalized parameter and of the basis values.
pub const PARAM_BITS: u32 = 30;
const ONE: i64 = 1 << PARAM_BITS;
const HALF: i64 = 1 << (PARAM_BITS - 1);

/// An estimate of every joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Estimate {
    /// Estimated positions.
    pub joints: [JointPos; JOINT_COUNT],
    /// Bit j set: an input of joint j's estimate was outside the domain the
    /// estimator was fitted on and was clamped to it (the value is then a
    /// bound, not a measurement).
    pub out_of_domain: u8,
    /// Bit j set: the pressures carry no information on joint j (the table
    /// says so) and no reference switch measured it yet; its value is the
    /// nominal position.
    pub unobserved: u8,
}

impl Estimate {
    /// Whether joint `j`'s value is a measurement inside the fitted domain.
    pub fn is_measured(&self, j: usize) -> bool {
        let bit = 1u8.checked_shl(u32::try_from(j).unwrap_or(8)).unwrap_or(0);
        bit != 0 && (self.out_of_domain | self.unobserved) & bit == 0
    }
}

/// Fractional bits of the ΔP filter state.
pub const FILTER_BITS: u32 = 4;

/// Largest |ΔP| the filter takes \[Pa\]: 2²⁶ Pa ≈ 67 MPa, three times the
/// relief setting (readings beyond are held at it); keeps the state, in
/// Pa·2⁴, inside i32.
pub const FILTER_INPUT_LIMIT: i32 = 1 << 26;

/// Most rest readings the rest average weighs equally (2.56 s at 100 Hz);
/// beyond, it becomes an exponential average with that horizon.
pub const REST_AVERAGE_MAX: u32 = 256;

/// The ΔP filter of the pressure map, per actuator, in fixed point (state
/// in Pa·2⁴, i32; inputs held to ±[`FILTER_INPUT_LIMIT`]):
///
/// - **at rest** (every tick the controller is not running, valves
///   neutral): the running mean of the readings since the crane came to
///   rest, y ← y + ⌊w_n(x − y)⌋ with w_n = ⌊2¹⁶/n⌋/2¹⁶ for the n-th reading
///   (n ≤ [`REST_AVERAGE_MAX`], then a fixed 1/256 weight), both stages
///   equal: a static ΔP measured with the noise averaged down by √n;
/// - **moving**: two first-order stages, y₁ ← y₁ + ⌊α₁(x − y₁)⌋,
///   y₂ ← y₂ + ⌊α₂(y₁ − y₂)⌋ (α in Q16), started from the rest average.
///
/// Each stage stays within 2⁻⁴/α Pa of its exact recursion (floor of each
/// update: 3.4 Pa for the 0.3 Hz stage at 100 Hz, against the ADC's 7.6 kPa
/// step). Magnitudes: |x|, |y| ≤ 2³⁰, so |x − y| < 2³¹ and one 32×32→64
/// multiply (`smull`) per update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DpFilter {
    first: [i32; JOINT_COUNT],
    second: [i32; JOINT_COUNT],
    rest_count: u32,
}

/// y + ⌊w·(x − y)/2¹⁶⌋ (0 ≤ w ≤ 2¹⁶; |x|, |y| ≤ 2³⁰, so the result stays
/// between y and x): one update of a first-order stage.
pub(crate) fn toward(y: i32, x: i32, weight_q16: i32) -> i32 {
    let step = i64::from(x.wrapping_sub(y)).wrapping_mul(i64::from(weight_q16)) >> 16;
    y.wrapping_add(i32::try_from(step).unwrap_or(0))
}

/// A reading in the filter's fixed point.
fn filter_input(dp: Pascal) -> i32 {
    dp.0.clamp(-FILTER_INPUT_LIMIT, FILTER_INPUT_LIMIT)
        .wrapping_shl(FILTER_BITS)
}

impl DpFilter {
    /// A filter that has seen no reading yet.
    pub const fn new() -> DpFilter {
        DpFilter {
            first: [0; JOINT_COUNT],
            second: [0; JOINT_COUNT],
            rest_count: 0,
        }
    }

    /// Feeds one reading taken with the crane at rest (valves neutral).
    pub fn update_rest(&mut self, dp: &[Pascal; JOINT_COUNT]) {
        self.rest_count = self.rest_count.saturating_add(1).min(REST_AVERAGE_MAX);
        // 2^16/n: the n-th reading gets weight 1/n (n = 1 replaces the state)
        let weight = (1i32 << 16)
            .checked_div(i32::try_from(self.rest_count).unwrap_or(1))
            .unwrap_or(0);
        for ((y1, y2), x) in self.first.iter_mut().zip(self.second.iter_mut()).zip(dp) {
            *y1 = toward(*y1, filter_input(*x), weight);
            *y2 = *y1;
        }
    }

    /// Feeds one reading taken while the crane moves, with stage weights
    /// `alpha1_q16`, `alpha2_q16` (/2¹⁶). The stages start from the rest
    /// average: the controller always has one (it arms only on valid
    /// readings, each of which updates it).
    pub fn update_moving(&mut self, dp: &[Pascal; JOINT_COUNT], alpha1_q16: u16, alpha2_q16: u16) {
        self.rest_count = 0;
        let (w1, w2) = (i32::from(alpha1_q16), i32::from(alpha2_q16));
        for ((y1, y2), x) in self.first.iter_mut().zip(self.second.iter_mut()).zip(dp) {
            *y1 = toward(*y1, filter_input(*x), w1);
            *y2 = toward(*y2, *y1, w2);
        }
    }

    /// Readings averaged in the current rest period (0 while moving).
    pub fn rest_count(&self) -> u32 {
        self.rest_count
    }

    /// The filtered ΔP (second stage), rounded to the nearest pascal.
    pub fn output(&self) -> [Pascal; JOINT_COUNT] {
        // |y| ≤ 2^30: adding half a unit cannot wrap
        self.second
            .map(|y| Pascal(y.wrapping_add(1 << (FILTER_BITS - 1)) >> FILTER_BITS))
    }
}

/// Largest start deviation the prior term takes [Q16 rad or m]: ±16.
pub const PRIOR_INPUT_LIMIT: i32 = 16 << 16;
/// Fractional bits of a prior weight (raw = round(M·2²⁴)).
pub const PRIOR_BITS: u32 = 24;
/// Fractional bits of a load bias (raw = round(c·2²⁴), c in rad or m per
/// [`LOAD_UNIT_KG`] of tip mass).
pub const LOAD_BIAS_BITS: u32 = 24;
/// Unit of the load input δm of a pressure-map window \[kg\]: 100 kg, so that
/// δm·x stays within i32 over the format's 1,000 kg and 2²⁶ Pa.
pub const LOAD_UNIT_KG: i32 = 100;
/// Shift from a Q16 × Q24 product to the accumulator's Q48.
const PRIOR_SHIFT: u32 = 16 + GAIN_BITS - 16 - PRIOR_BITS;

/// Bits by which a pressure-map gain is scaled beyond Q16: a gain of
/// K rad/Pa (or m/Pa) is stored as round(K·2⁴⁸).
pub const GAIN_BITS: u32 = 32;

/// What a pressure-map window gives for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapEstimate {
    /// The joint estimate.
    pub estimate: Estimate,
    /// Bit a set: actuator a's x_a = ΔP_f,a − ΔP_nom,a was outside the
    /// window's domain, the band of ΔP the calibration runs showed there
    /// (widened by the baker's margin), whether or not a joint's map uses
    /// it: the supervisor's expected-ΔP band rule (FORMAT.md).
    pub off_band: u8,
    /// Every actuator's x_a = ΔP_f,a − ΔP_nom,a clamped to the window's
    /// domain: the map's inputs, which the pressure-residual rule judges
    /// (0 for the Bezier kind and a window of the wrong length).
    pub inputs: [i32; JOINT_COUNT],
}

/// Every actuator's map input x_a = ΔP_f,a − ΔP_nom,a clamped to the
/// window's domain (`lows`, `highs`: its little-endian words), and the
/// bits of the actuators outside it or outside it narrowed to
/// `band_scale_q16` of its width ([`band_scale_q16`]).
fn domain_inputs(
    lows: &[u8],
    highs: &[u8],
    nominal_dp: &[Pascal; JOINT_COUNT],
    filtered_dp: &[Pascal; JOINT_COUNT],
    band_scale_q16: i32,
) -> ([i32; JOINT_COUNT], u8) {
    let mut x = [0i32; JOINT_COUNT];
    let mut off_band = 0u8;
    for ((((slot, f), n), (lo, hi)), bit) in x
        .iter_mut()
        .zip(filtered_dp)
        .zip(nominal_dp)
        .zip(lows.chunks_exact(4).zip(highs.chunks_exact(4)))
        .zip([1u8, 2, 4, 8])
    {
        let (input, off) = clamped_input(*f, *n, le_word(lo), le_word(hi), band_scale_q16);
        *slot = input;
        if off {
            off_band |= bit;
        }
    }
    (x, off_band)
}

/// The map's inputs `x` in the window's column order with their actuator
/// bits, and the observed joints' start deviations in its row order.
fn ordered_inputs(
    layout: &WindowLayout,
    x: &[i32; JOINT_COUNT],
    start_deviation: &[i32; JOINT_COUNT],
) -> ([(i32, u8); JOINT_COUNT], [i32; JOINT_COUNT]) {
    let mut inputs = [(0i32, 0u8); JOINT_COUNT];
    for (slot, a) in inputs.iter_mut().zip(layout.column_actuators()) {
        let a = a & 3;
        *slot = (x.get(usize::from(a)).copied().unwrap_or(0), 1 << a);
    }
    let mut starts = [0i32; JOINT_COUNT];
    for (slot, j) in starts.iter_mut().zip(layout.row_joints()) {
        let d = start_deviation
            .get(usize::from(j & 3))
            .copied()
            .unwrap_or(0);
        *slot = prior_input(d);
    }
    (inputs, starts)
}

/// Evaluates a pressure-map window (the [`WindowLayout::len`] bytes of
/// [`MotionTable::window_bytes`], laid out as `layout` says): per observed
/// joint j,
/// q̂_j = q_nom,j + round((b_j·2³² + Σ_a K_ja·clamp(x_a) + Σ_k M_jk·d_k·2⁸) / 2³²)
/// with a over the map actuators, x_a = ΔP_f,a − ΔP_nom,a clamped to the
/// window's domain [lo_a, hi_a], k over the observed joints and d_k the
/// start deviation of joint k (Q16, held to ±16) that the rest window
/// measured when the run started. Joints outside `layout.joints` get
/// `nominal`, flagged unobserved. Every actuator outside its domain (map
/// actuator or not), or outside it narrowed to `band_scale_q16` of its
/// width at the run's tip mass ([`band_scale_q16`]; 2¹⁶: not narrowed),
/// is reported in [`MapEstimate::off_band`]. Magnitudes:
/// |clamp(x)| ≤ 2²⁶ (parser), |K| < 2³¹, |b| ≤ 2²²: the sum stays below
/// 2⁶⁰, exact in i64.
// the window, its layout, the nominal motion and ΔP, the measured ΔP, and
// the run's start deviation, tip mass and band scale: each an input of
// the same evaluation, none derived from another
#[allow(clippy::too_many_arguments)]
pub fn estimate_map(
    window: &[u8],
    layout: &WindowLayout,
    nominal: &[JointPos; JOINT_COUNT],
    nominal_dp: &[Pascal; JOINT_COUNT],
    filtered_dp: &[Pascal; JOINT_COUNT],
    start_deviation: &[i32; JOINT_COUNT],
    load_dm: i32,
    band_scale_q16: i32,
) -> MapEstimate {
    let dm = load_dm.clamp(-LOAD_INPUT_LIMIT, LOAD_INPUT_LIMIT);
    // the baker's layout with every offset known at compile time
    if layout.joints() == BAKER_LAYOUT && layout.actuators() == BAKER_LAYOUT {
        if let Ok(window) = <&[u8; BAKER_WINDOW_LEN]>::try_from(window) {
            return estimate_baker_layout(
                window,
                nominal,
                nominal_dp,
                filtered_dp,
                start_deviation,
                dm,
                band_scale_q16,
            );
        }
    }
    if window.len() != layout.len() {
        return MapEstimate {
            estimate: Estimate {
                joints: *nominal,
                out_of_domain: 0,
                unobserved: crate::table::ALL_JOINTS,
            },
            off_band: 0,
            inputs: [0; JOINT_COUNT],
        };
    }
    let section = |from: usize, to: usize| window.get(from..to).unwrap_or(&[]);
    let (x, off_band) = domain_inputs(
        section(layout.domain_low(), layout.domain_high()),
        section(layout.domain_high(), layout.prior()),
        nominal_dp,
        filtered_dp,
        band_scale_q16,
    );
    let (inputs, starts) = ordered_inputs(layout, &x, start_deviation);
    let gains = section(layout.gains(), layout.domain_low());
    let priors = section(layout.prior(), layout.load_gains());
    let load_gains = section(layout.load_gains(), layout.load_bias());
    let load_bias = section(layout.load_bias(), layout.len());
    let bias = section(WindowLayout::BIAS, layout.gains());
    let mut joints = *nominal;
    let mut loaded = [0i32; JOINT_COUNT];
    for (z, (x, _)) in loaded.iter_mut().zip(&inputs) {
        *z = load_input(*x, dm);
    }
    let rows = Rows {
        inputs: &inputs,
        starts: &starts,
        loaded: &loaded,
        dm: dm.wrapping_shl(LOAD_BIAS_SHIFT),
        off_band,
    };
    let out_of_domain = rows.any(
        &RowSections {
            bias,
            gains,
            priors,
            load_gains,
            load_bias,
        },
        layout,
        &mut joints,
    );
    MapEstimate {
        estimate: Estimate {
            joints,
            out_of_domain,
            unobserved: !layout.joints() & crate::table::ALL_JOINTS,
        },
        off_band,
        inputs: x,
    }
}

/// The baker's layout (`host-sim/src/build/calibrate.rs`): the booms and the
/// telescope observed (joints 1–3), on the ΔP of their own actuators
/// (actuators 1–3), three rows of three columns.
const BAKER_LAYOUT: u8 = 0b1110;
/// Bytes of a window in the baker's layout (FORMAT.md): 3 biases, 3×3
/// gains, 4 + 4 band bounds, 3×3 prior weights, 3×3 load gains, 3 load
/// biases, 4 bytes each.
const BAKER_WINDOW_LEN: usize = 164;

/// Largest |δm| the load terms take [Q16 of LOAD_UNIT_KG]: ±16 units
/// (1,600 kg, beyond the format's 1,000 kg), so that δm·x and δm·2⁸ fit.
pub const LOAD_INPUT_LIMIT: i32 = 16 << 16;
/// Shift from a Q24 load bias × Q16 δm (Q40) to the accumulator's Q48.
const LOAD_BIAS_SHIFT: u32 = 16 + GAIN_BITS - LOAD_BIAS_BITS - 16;

/// The load term's input z = x·δm (δm in Q16 units of [`LOAD_UNIT_KG`]):
/// |x| ≤ 2²⁶ and |δm| ≤ 2²⁰, so |z| ≤ 2³⁰ after the shift, an i32 whose
/// product with a gain is one `smlal`.
#[inline(always)]
fn load_input(x: i32, dm: i32) -> i32 {
    let z = i64::from(x).wrapping_mul(i64::from(dm)) >> 16;
    i32::try_from(z).unwrap_or(0)
}

/// The expected-ΔP band's width at tip mass `load`, Q16 of its stored
/// width (FORMAT.md "Supervision: the expected-ΔP band"): (M₀ + m̂) /
/// (M₀ + m_max) with M₀ the table's `band_mass` (the booms' equivalent
/// tip mass) and m_max its heaviest load point, at most 1 (a table only
/// narrows the band it was measured with); 1 for `band_mass` 0 (not
/// scaled). The ΔP a pose error makes grows with the mass the booms hold,
/// so a band measured over every load is wider than a light crane needs.
pub fn band_scale_q16(band_mass: Kilograms, load: Kilograms, heaviest: Kilograms) -> i32 {
    const ONE: i32 = 1 << 16;
    let m0 = i64::from(band_mass.raw());
    if m0 <= 0 {
        return ONE;
    }
    // masses within ±2^26 Q16 (parser, estimate clamp): no overflow
    let num = m0.saturating_add(i64::from(load.raw().max(0)));
    let den = m0.saturating_add(i64::from(heaviest.raw().max(0)));
    let scale = num
        .saturating_mul(i64::from(ONE))
        .checked_div(den)
        .unwrap_or(i64::from(ONE));
    i32::try_from(scale.clamp(0, i64::from(ONE))).unwrap_or(ONE)
}

/// Whether the ΔP deviation `x` lies outside the band [lo, hi]
/// narrowed about its middle to `scale_q16` of its width
/// ([`band_scale_q16`]): |2x − (lo + hi)| > (hi − lo)·scale. With x and
/// the band ends within ±2²⁷ Pa (parser, filter), 2x − (lo + hi) stays
/// within ±2²⁹ and (hi − lo)·scale within 2⁴⁵.
#[inline(always)]
fn outside_narrowed(x: i32, lo: i32, hi: i32, scale_q16: i32) -> bool {
    let from_middle = x
        .wrapping_mul(2)
        .wrapping_sub(lo.wrapping_add(hi))
        .unsigned_abs();
    let scaled_width = i64::from(hi.wrapping_sub(lo)).wrapping_mul(i64::from(scale_q16)) >> 16;
    i64::from(from_middle) > scaled_width
}

/// A little-endian i32 of a 4-byte slice (0 for another length).
#[inline(always)]
fn le_word(b: &[u8]) -> i32 {
    b.try_into().map_or(0, i32::from_le_bytes)
}

/// The i32 at byte `at` of a fixed-size window (the table's reader); with
/// a constant `at` its bounds check folds away.
#[inline(always)]
pub(crate) fn word_at<const N: usize>(window: &[u8; N], at: usize) -> i32 {
    crate::table::read_i32(window, at).unwrap_or(0)
}

/// x = ΔP_f − ΔP_nom clamped to the band [lo, hi], and whether it had to
/// be clamped. i32 throughout, so that the products after are single
/// `smlal`s: saturating cannot change the clamped value (|lo|, |hi| ≤ 2²⁶).
#[inline(always)]
fn clamped_input(
    filtered: Pascal,
    nominal: Pascal,
    lo: i32,
    hi: i32,
    band_scale_q16: i32,
) -> (i32, bool) {
    let raw = filtered.0.saturating_sub(nominal.0);
    let off = raw < lo
        || raw > hi
        || (band_scale_q16 < 1 << 16 && outside_narrowed(raw, lo, hi, band_scale_q16));
    (raw.min(hi).max(lo), off)
}

/// A start deviation as the prior term takes it: held to ±16 rad/m (2²⁰ in
/// Q16) and scaled by 2⁸ from the prior's Q40 to the accumulator's Q48
/// here, once, so that each prior product is a single `smlal`:
/// |d·2⁸| ≤ 2²⁸ fits i32.
#[inline(always)]
fn prior_input(d: i32) -> i32 {
    d.clamp(-PRIOR_INPUT_LIMIT, PRIOR_INPUT_LIMIT)
        .wrapping_shl(PRIOR_SHIFT)
}

/// Row `R` (0 … 2: joints 1 … 3) of a window in the baker's layout at its
/// compile-time offsets (bias 4R, gains 12 + 12R, prior weights 80 + 12R,
/// load gains 116 + 12R, load bias 152 + 4R): `q` plus the rounded
/// deviation, and the actuators its nonzero gains use (bit a). Products as
/// in `Rows::apply`: |k| < 2³¹, |x| ≤ 2²⁶; |m| < 2³¹, |d| ≤ 2²⁸; |l| < 2³¹,
/// |z| ≤ 2³⁰; |c| < 2³¹, |δm·2⁸| ≤ 2²⁸: every product below 2⁶¹.
#[inline(always)]
fn baker_row<const R: usize>(
    window: &[u8; BAKER_WINDOW_LEN],
    inputs: &[i32; 3],
    starts: &[i32; 3],
    loaded: &[i32; 3],
    dm8: i32,
    q: JointPos,
) -> (JointPos, u8) {
    // offsets below 116: no wrap
    let row = R.wrapping_mul(12);
    let gain = |c: usize| word_at(window, row.wrapping_add(12).wrapping_add(c.wrapping_mul(4)));
    let prior = |c: usize| word_at(window, row.wrapping_add(80).wrapping_add(c.wrapping_mul(4)));
    let load = |c: usize| {
        word_at(
            window,
            row.wrapping_add(116).wrapping_add(c.wrapping_mul(4)),
        )
    };
    let (k1, k2, k3) = (gain(0), gain(1), gain(2));
    let [x1, x2, x3] = *inputs;
    let [d1, d2, d3] = *starts;
    let [z1, z2, z3] = *loaded;
    let acc = (i64::from(word_at(window, R.wrapping_mul(4))) << GAIN_BITS)
        .wrapping_add(i64::from(k1).wrapping_mul(i64::from(x1)))
        .wrapping_add(i64::from(k2).wrapping_mul(i64::from(x2)))
        .wrapping_add(i64::from(k3).wrapping_mul(i64::from(x3)))
        .wrapping_add(i64::from(prior(0)).wrapping_mul(i64::from(d1)))
        .wrapping_add(i64::from(prior(1)).wrapping_mul(i64::from(d2)))
        .wrapping_add(i64::from(prior(2)).wrapping_mul(i64::from(d3)))
        .wrapping_add(i64::from(load(0)).wrapping_mul(i64::from(z1)))
        .wrapping_add(i64::from(load(1)).wrapping_mul(i64::from(z2)))
        .wrapping_add(i64::from(load(2)).wrapping_mul(i64::from(z3)))
        .wrapping_add(
            i64::from(word_at(window, 152usize.wrapping_add(R.wrapping_mul(4))))
                .wrapping_mul(i64::from(dm8)),
        );
    let deviation = acc.wrapping_add(1 << (GAIN_BITS - 1)) >> GAIN_BITS;
    let q = JointPos(i32::try_from(i64::from(q.0).wrapping_add(deviation)).unwrap_or(q.0));
    let uses = (u8::from(k1 != 0) << 1) | (u8::from(k2 != 0) << 2) | (u8::from(k3 != 0) << 3);
    (q, uses)
}

/// [`estimate_map`] for a window in the baker's layout: the same sums in
/// the same order, with the offsets of FORMAT.md's bracketed column
/// (bias 0, gains 12, band lows 48, highs 64, prior weights 80) known at
/// compile time, so that the loops unroll and no read is bounds-checked at
/// run time.
fn estimate_baker_layout(
    window: &[u8; BAKER_WINDOW_LEN],
    nominal: &[JointPos; JOINT_COUNT],
    nominal_dp: &[Pascal; JOINT_COUNT],
    filtered_dp: &[Pascal; JOINT_COUNT],
    start_deviation: &[i32; JOINT_COUNT],
    dm: i32,
    band_scale_q16: i32,
) -> MapEstimate {
    const LOWS: usize = 48;
    const HIGHS: usize = 64;
    let mut x = [0i32; JOINT_COUNT];
    let mut off_band = 0u8;
    for (a, ((slot, f), n)) in x.iter_mut().zip(filtered_dp).zip(nominal_dp).enumerate() {
        let at = a.wrapping_mul(4);
        let (lo, hi) = (
            word_at(window, LOWS.wrapping_add(at)),
            word_at(window, HIGHS.wrapping_add(at)),
        );
        let (input, off) = clamped_input(*f, *n, lo, hi, band_scale_q16);
        *slot = input;
        if off {
            off_band |= 1 << a;
        }
    }
    let inputs = [x[1], x[2], x[3]];
    let starts = [start_deviation[1], start_deviation[2], start_deviation[3]].map(prior_input);
    let loaded = inputs.map(|x| load_input(x, dm));
    let dm8 = dm.wrapping_shl(LOAD_BIAS_SHIFT);
    let [q0, q1, q2, q3] = *nominal;
    let (q1, uses1) = baker_row::<0>(window, &inputs, &starts, &loaded, dm8, q1);
    let (q2, uses2) = baker_row::<1>(window, &inputs, &starts, &loaded, dm8, q2);
    let (q3, uses3) = baker_row::<2>(window, &inputs, &starts, &loaded, dm8, q3);
    let joints = [q0, q1, q2, q3];
    let flag = |uses: u8, bit: u8| if uses & off_band != 0 { bit } else { 0 };
    let out_of_domain = flag(uses1, 2) | flag(uses2, 4) | flag(uses3, 8);
    MapEstimate {
        estimate: Estimate {
            joints,
            out_of_domain,
            unobserved: !BAKER_LAYOUT & crate::table::ALL_JOINTS,
        },
        off_band,
        inputs: x,
    }
}

/// What every row of a pressure-map window is evaluated with: the map's
/// inputs in column order with their actuator bits, the observed joints'
/// start deviations in row order, and the actuators off their band.
struct Rows<'a> {
    inputs: &'a [(i32, u8); JOINT_COUNT],
    starts: &'a [i32; JOINT_COUNT],
    /// The load terms' inputs z = x·δm, in column order.
    loaded: &'a [i32; JOINT_COUNT],
    /// δm·2⁸ for the load bias.
    dm: i32,
    off_band: u8,
}

/// The parts of a window every row takes its coefficients from.
struct RowSections<'a> {
    bias: &'a [u8],
    gains: &'a [u8],
    priors: &'a [u8],
    load_gains: &'a [u8],
    load_bias: &'a [u8],
}

impl Rows<'_> {
    /// One row: its bias (4 bytes), gains and prior weights (4 bytes per
    /// column); adds the rounded deviation to `q` and returns the actuators
    /// its nonzero gains use.
    fn apply(
        &self,
        (b, c): (&[u8], &[u8]),
        k_row: &[u8],
        m_row: &[u8],
        l_row: &[u8],
        q: &mut JointPos,
    ) -> u8 {
        let word = le_word;
        let mut acc = (i64::from(word(b)) << GAIN_BITS)
            .wrapping_add(i64::from(word(c)).wrapping_mul(i64::from(self.dm)));
        for (l, z) in l_row.chunks_exact(4).zip(self.loaded) {
            // |l| < 2^31, |z| ≤ 2^30
            acc = acc.wrapping_add(i64::from(word(l)).wrapping_mul(i64::from(*z)));
        }
        let mut uses = 0u8;
        for (k, (x, a)) in k_row.chunks_exact(4).zip(self.inputs) {
            let k = word(k);
            if k != 0 {
                uses |= a;
            }
            // 32×32→64 (`smlal`): |k| < 2^31, |x| ≤ 2^26
            acc = acc.wrapping_add(i64::from(k).wrapping_mul(i64::from(*x)));
        }
        for (m, d) in m_row.chunks_exact(4).zip(self.starts) {
            // Q24 × (Q16·2^8) = Q48: |m| < 2^31, |d| ≤ 2^28, below 2^59
            acc = acc.wrapping_add(i64::from(word(m)).wrapping_mul(i64::from(*d)));
        }
        let deviation = acc.wrapping_add(1 << (GAIN_BITS - 1)) >> GAIN_BITS;
        let v = i64::from(q.0).wrapping_add(deviation);
        *q = JointPos(i32::try_from(v).unwrap_or(q.0));
        uses
    }

    /// The out-of-domain bit of joint `j` given the actuators its row uses.
    fn flag(&self, uses: u8, j: u8) -> u8 {
        if uses & self.off_band != 0 {
            1 << (j & 3)
        } else {
            0
        }
    }

    /// Every row of a window in any `layout`.
    fn any(
        &self,
        sections: &RowSections<'_>,
        layout: &WindowLayout,
        joints: &mut [JointPos; JOINT_COUNT],
    ) -> u8 {
        let (gain_row, prior_row) = (
            layout.columns().saturating_mul(4),
            layout.rows().saturating_mul(4),
        );
        fn row(part: &[u8], width: usize, r: usize) -> &[u8] {
            let from = r.saturating_mul(width);
            part.get(from..from.saturating_add(width)).unwrap_or(&[])
        }
        let mut out_of_domain = 0u8;
        let s = sections;
        for (r, ((b, c), &j)) in s
            .bias
            .chunks_exact(4)
            .zip(s.load_bias.chunks_exact(4))
            .zip(layout.row_joints())
            .enumerate()
        {
            let (k_row, m_row) = (row(s.gains, gain_row, r), row(s.priors, prior_row, r));
            let l_row = row(s.load_gains, gain_row, r);
            if let Some(q) = joints.get_mut(usize::from(j & 3)) {
                out_of_domain |= self.flag(self.apply((b, c), k_row, m_row, l_row, q), j);
            }
        }
        out_of_domain
    }
}

/// s = (ΔP − low)/(high − low) in Q30, clamped to [0, 1]; `true` when it
/// had to be clamped. `inv_span` is ⌊2⁶²/(high − low)⌋
/// ([`inverse_span`](crate::table::inverse_span), stored per segment by the
/// parser): s = ⌊(ΔP − low)·inv_span / 2³²⌋, two 32×32 multiplies and no
/// division, within one unit (2⁻³⁰) below the exact quotient.
pub(crate) fn normalized_parameter(
    dp: Pascal,
    low: Pascal,
    high: Pascal,
    inv_span: u64,
) -> (i64, bool) {
    if dp <= low {
        return (0, dp < low);
    }
    if dp >= high {
        return (ONE, dp > high);
    }
    // low < dp < high: 0 < x < high − low < 2^32
    let x = u64::try_from(i64::from(dp.0).wrapping_sub(i64::from(low.0))).unwrap_or(0);
    // x·inv_span / 2^32 = x·hi + (x·lo) / 2^32 with inv_span = hi·2^32 + lo;
    // hi ≤ 2^30, so x·hi < 2^62 and the sum cannot wrap
    let (hi, lo) = (inv_span >> 32, inv_span & 0xffff_ffff);
    let s = x.wrapping_mul(hi).wrapping_add(x.wrapping_mul(lo) >> 32);
    (i64::try_from(s).unwrap_or(0).clamp(0, ONE), false)
}

/// The N values of the Bernstein basis of degree N − 1 at s (Q30, 0 … 2³⁰),
/// in Q30; they sum to exactly 2³⁰. Fixed size, so the loops unroll; 32-bit
/// values and 32×32→64 products: one `umull` per update on the Cortex-M4.
fn basis_of<const N: usize>(s: i64) -> [u32; N] {
    let s = u32::try_from(s.clamp(0, ONE)).unwrap_or(0);
    let mut basis = [0u32; N];
    if let Some(first) = basis.first_mut() {
        *first = 1 << PARAM_BITS;
    }
    for degree in 1..N {
        let mut carry = 0u32;
        for b in basis.iter_mut().take(degree.saturating_add(1)) {
            // b ≤ 2^30 and s ≤ 2^30: the product is at most 2^60 and
            // u = round(s·b) ≤ b, so b − u + carry stays in [0, 2^30]
            let product = u64::from(*b).wrapping_mul(u64::from(s));
            let u = u32::try_from(product.wrapping_add(HALF_U64) >> PARAM_BITS).unwrap_or(0);
            *b = b.wrapping_sub(u).wrapping_add(carry);
            carry = u;
        }
    }
    basis
}

const HALF_U64: u64 = 1 << (PARAM_BITS - 1);

/// Evaluates `segment` of `table` (estimator kind 1) at the actuators' raw
/// differential pressures; joints the table does not observe get `nominal`.
pub fn estimate(
    table: &MotionTable<'_>,
    segment: &Segment,
    dp: &[Pascal; JOINT_COUNT],
    nominal: &[JointPos; JOINT_COUNT],
) -> Estimate {
    let x = dp
        .get(usize::from(segment.actuator))
        .copied()
        .unwrap_or(Pascal(0));
    let (s, clamped) = normalized_parameter(x, segment.dp_low, segment.dp_high, segment.inv_span());
    let block = table.control_point_bytes(segment);
    let joints = match segment.order {
        0 => joints_of::<1>(block, s),
        1 => joints_of::<2>(block, s),
        2 => joints_of::<3>(block, s),
        3 => joints_of::<4>(block, s),
        4 => joints_of::<5>(block, s),
        5 => joints_of::<6>(block, s),
        6 => joints_of::<7>(block, s),
        7 => joints_of::<8>(block, s),
        _ => joints_of::<9>(block, s),
    };
    let observed = table.header().observed_joints;
    let mut out = Estimate {
        joints,
        out_of_domain: if clamped { observed } else { 0 },
        unobserved: !observed & crate::table::ALL_JOINTS,
    };
    for (j, (q, n)) in out.joints.iter_mut().zip(nominal).enumerate() {
        if observed & (1 << j) == 0 {
            *q = *n;
        }
    }
    out
}

/// The joints of a segment with N control points per joint (`block`: the
/// control points, joint after joint) at s.
fn joints_of<const N: usize>(block: &[u8], s: i64) -> [JointPos; JOINT_COUNT] {
    let basis = basis_of::<N>(s);
    let mut joints = [JointPos(0); JOINT_COUNT];
    for (out, points) in joints
        .iter_mut()
        .zip(block.chunks_exact(N.saturating_mul(4)))
    {
        let mut acc = 0i64;
        for (p, b) in points.chunks_exact(4).zip(basis) {
            let c = p.try_into().map_or(0, i32::from_le_bytes);
            // |c| ≤ 2^22, 0 ≤ b ≤ 2^30 (32×32→64, `smlal`); nine products
            // sum below 2^56
            acc = acc.wrapping_add(i64::from(c).wrapping_mul(i64::from(b)));
        }
        let rounded = acc.wrapping_add(HALF) >> PARAM_BITS;
        *out = JointPos(i32::try_from(rounded).unwrap_or(0));
    }
    joints
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::cast_precision_loss,
    clippy::float_arithmetic,
    clippy::cast_possible_truncation,
    clippy::cast_possible_wrap,
    clippy::cast_sign_loss
)]
mod tests {
    use super::*;
    use crate::table::MAX_ORDER;

    fn kg(m: i32) -> Kilograms {
        Kilograms::from_raw(m << 16)
    }

    /// (M₀ + m) / (M₀ + m_max): 300 kg of booms, 100 of 200 kg → 400/500;
    /// at or above the heaviest point 1 (never wider); M₀ 0: not scaled.
    #[test]
    fn the_band_scale_is_the_mass_ratio_at_most_one() {
        assert_eq!(band_scale_q16(kg(300), kg(100), kg(200)), 52_428);
        assert_eq!(band_scale_q16(kg(300), kg(200), kg(200)), 1 << 16);
        assert_eq!(band_scale_q16(kg(300), kg(250), kg(200)), 1 << 16);
        assert_eq!(band_scale_q16(kg(0), kg(10), kg(200)), 1 << 16);
        assert_eq!(band_scale_q16(kg(300), kg(-5), kg(200)), 39_321);
        let extreme = band_scale_q16(Kilograms::from_raw(i32::MAX), kg(0), kg(1000));
        assert!((0..=1 << 16).contains(&extreme));
    }

    /// A band [−100, 300] kPa (middle 100, half-width 200) narrowed to a
    /// half: [0, 200]; x = 210 and −1 kPa are off it, 190 and 0 on it;
    /// at a scale of 1 the whole band.
    #[test]
    fn the_narrowed_band_keeps_its_middle() {
        let layout = WindowLayout::new(0b0110, 0b1110);
        assert_eq!(layout.len(), 112);
        let mut window = [0u8; 112];
        for a in 0..JOINT_COUNT {
            window[layout.domain_low() + 4 * a..][..4]
                .copy_from_slice(&(-100_000i32).to_le_bytes());
            window[layout.domain_high() + 4 * a..][..4].copy_from_slice(&300_000i32.to_le_bytes());
        }
        let nominal = [Pascal(1_000_000); JOINT_COUNT];
        let filtered = [
            Pascal(1_210_000),
            Pascal(1_190_000),
            Pascal(1_000_000),
            Pascal(999_000),
        ];
        let off = |scale: i32| {
            estimate_map(
                &window,
                &layout,
                &[JointPos(0); JOINT_COUNT],
                &nominal,
                &filtered,
                &[0; JOINT_COUNT],
                0,
                scale,
            )
            .off_band
        };
        assert_eq!(off(1 << 15), 0b1001);
        assert_eq!(off(1 << 16), 0);
        assert!(outside_narrowed(-1, 0, 10, 1 << 16));
        assert!(!outside_narrowed(0, 0, 10, 1 << 16));
    }

    /// The basis of degree `order` (`basis_of` dispatched like `estimate`),
    /// padded with zeros to MAX_ORDER + 1 entries.
    fn bernstein_basis(order: usize, s: i64) -> [u32; MAX_ORDER + 1] {
        fn padded<const N: usize>(s: i64) -> [u32; MAX_ORDER + 1] {
            let mut out = [0u32; MAX_ORDER + 1];
            out[..N].copy_from_slice(&basis_of::<N>(s));
            out
        }
        match order {
            0 => padded::<1>(s),
            1 => padded::<2>(s),
            2 => padded::<3>(s),
            3 => padded::<4>(s),
            4 => padded::<5>(s),
            5 => padded::<6>(s),
            6 => padded::<7>(s),
            7 => padded::<8>(s),
            _ => padded::<9>(s),
        }
    }

    #[test]
    fn parameter_is_clamped_and_flagged() {
        let (lo, hi) = (Pascal(-1000), Pascal(3000));
        let inv = crate::table::inverse_span(lo, hi);
        assert_eq!(inv, (1u64 << 62) / 4000);
        assert_eq!(normalized_parameter(Pascal(-1000), lo, hi, inv), (0, false));
        assert_eq!(normalized_parameter(Pascal(-5000), lo, hi, inv), (0, true));
        assert_eq!(
            normalized_parameter(Pascal(3000), lo, hi, inv),
            (ONE, false)
        );
        assert_eq!(normalized_parameter(Pascal(9000), lo, hi, inv), (ONE, true));
        // exact 1/2 lands one unit below (the reciprocal is floored)
        let (half, _) = normalized_parameter(Pascal(1000), lo, hi, inv);
        assert!(ONE / 2 - half <= 1, "{half}");
    }

    #[test]
    fn parameter_is_within_one_unit_below_the_exact_quotient() {
        // spans from 1 Pa to the largest the format allows, many points each
        for (lo, hi) in [
            (0, 1),
            (-7, 9),
            (-20_000_000, 20_000_000),
            (i32::MIN, i32::MAX),
            (5, 1_000_003),
        ] {
            let (lo, hi) = (Pascal(lo), Pascal(hi));
            let inv = crate::table::inverse_span(lo, hi);
            let span = i128::from(hi.0) - i128::from(lo.0);
            for k in 1..200i128 {
                let dp = i128::from(lo.0) + span * k / 200;
                if dp <= i128::from(lo.0) || dp >= i128::from(hi.0) {
                    continue;
                }
                let (s, clamped) = normalized_parameter(Pascal(dp as i32), lo, hi, inv);
                let exact = ((dp - i128::from(lo.0)) << 30) / span;
                assert!(!clamped);
                assert!(
                    exact - i128::from(s) <= 1 && i128::from(s) <= exact,
                    "{lo:?}..{hi:?} at {dp}: {s} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn basis_sums_to_one_exactly_and_matches_the_binomial_terms() {
        for order in 0..=MAX_ORDER {
            for k in 0..=64 {
                let s = ONE * k / 64;
                let b = bernstein_basis(order, s);
                assert_eq!(
                    b.iter().map(|v| i64::from(*v)).sum::<i64>(),
                    ONE,
                    "order {order} s {k}/64"
                );
                assert!(b.iter().all(|v| i64::from(*v) <= ONE));
                assert!(b[order + 1..].iter().all(|v| *v == 0));
                let sf = k as f64 / 64.0;
                for (i, v) in b.iter().take(order + 1).enumerate() {
                    let binom = (0..i).fold(1.0, |c, m| c * (order - m) as f64 / (m + 1) as f64);
                    let exact = binom * sf.powi(i as i32) * (1.0 - sf).powi((order - i) as i32);
                    let err = (f64::from(*v) / ONE as f64 - exact).abs();
                    assert!(
                        err <= order as f64 * 2f64.powi(-30),
                        "order {order} i {i}: {err}"
                    );
                }
            }
        }
    }

    #[test]
    fn end_points_are_exact() {
        let one = 1u32 << 30;
        assert_eq!(bernstein_basis(3, 0)[..4], [one, 0, 0, 0]);
        assert_eq!(bernstein_basis(3, ONE)[..4], [0, 0, 0, one]);
        assert_eq!(
            bernstein_basis(2, ONE / 2)[..3],
            [one / 4, one / 2, one / 4]
        );
    }
}
