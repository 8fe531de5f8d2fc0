//! The pressure-residual rule (FORMAT.md "Supervision: the pressure
//! residual"): whether the map's inputs still look like a healthy crane's
//! from this run's start.
//!
//! A healthy crane carries its start along: the map inputs
//! x = ΔP_f − ΔP_nom of a run (the band's, clamped to the window's domain)
//! are, window by window, close to a linear function of their value x(0)
//! at the first running tick and of the run's conditions read at rest,
//! x ≈ G·x(0) + c + h·δm + k·δT (δm the tip mass above the first load
//! point's, δT the oil temperature above the first oil point's). What
//! that does not explain, r = x − G·x(0) − c − h·δm − k·δT, the bake
//! measured on healthy runs across
//! the envelope and stores as the whitening U (UᵀU = the inverse of its
//! covariance), so that d² = |U·r|² is about 3 (one per map actuator) on a
//! healthy crane whatever the window. The rule smooths d² over the
//! running ticks (an exponential mean, weight 2⁻³ per tick: 8 ticks, 80 ms
//! at 10 ms) and aborts when the mean d̄² exceeds the table's limit.
//!
//! Why: a weak valve (its spool following a fraction of the command) is a
//! flow fault. At a pose the chamber pressures hardly depend on the spool's
//! opening, so the estimate of the pose it leads to grows slowly and the
//! deviation-growth rule fires late, but the pressures' course over the
//! motion (how they build as the booms accelerate and brake) differs from
//! every healthy run's from the same start within tens of ticks. The three
//! ΔPs give three numbers per tick; the map spends two or three of them on
//! the pose, and this rule judges all three against what the start
//! predicts.
//!
//! Cost per running tick: the prediction once per window (c² + 2c
//! multiplies), then c² + c multiplies for z and d² (c = 3 map actuators).
//! Fixed point: x and the prediction in Pa (|x| ≤ 2²⁶, the domain's
//! bound), G in Q16, h as round(h·2⁸) Pa per kg on δm in Q16 kg, k as
//! round(k·2¹⁶) Pa per 0.01 °C on δT in 0.01 °C, U as round(U·2³²) per Pa,
//! the prediction and r held to ±2²⁷ Pa, z in Q16 held to ±2²³ (128)
//! before it is squared, d² and its mean in Q16 (at most 3·2³⁰, a u32):
//! every sum exact in i64.

use crate::estimator::word_at;
use crate::JOINT_COUNT;

/// Weight of a tick's d² in the smoothed mean: 2⁻³ (a time constant of
/// 8 ticks, 80 ms at the product's 10 ms period; the weight the bake's
/// study measured the detection with).
pub const SMOOTHING_SHIFT: u32 = 3;

/// Largest |z| per component in Q16 before it is squared: 128, far past any
/// limit (a table's limit is below 256 in d̄², one component's z² at 128
/// is 16,384), so that d² and its mean stay within u32 in Q16 (at most
/// 3·2³⁰).
const Z_LIMIT_Q16: i64 = 1 << 23;
/// [`Z_LIMIT_Q16`] as an i32.
const Z_LIMIT_Q16_I32: i32 = 1 << 23;

/// [`Residual`]'s limit before it is worked out: no plane gives it (its
/// largest is 65,535 · 382 / 128 < 2¹⁸).
const LIMIT_DUE: u32 = u32::MAX;

/// One run's residual state: the start's inputs, the prediction of the
/// window last seen, and the smoothed d².
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Residual {
    /// x(0) per actuator \[Pa\]: the first running tick's inputs.
    start: [i32; JOINT_COUNT],
    /// δm (Q16 kg) and δT (0.01 °C) of the run.
    conditions: [i32; 2],
    /// Whether `start` holds this run's first inputs.
    started: bool,
    /// The window `predicted` is of (u32::MAX: none yet).
    window: u32,
    /// G·x(0) + c + h·δm + k·δT per map column \[Pa\], held to
    /// ±[`R_LIMIT`] (i32: the controller's state stays word-sized).
    predicted: [i32; JOINT_COUNT],
    /// The smoothed d², Q16.
    mean_q16: u32,
    /// This run's limit of the smoothed d², ×2⁸ ([`LimitPlane::at`]),
    /// worked out on its first judged tick ([`LIMIT_DUE`] before).
    limit_q8: u32,
}

impl Default for Residual {
    fn default() -> Self {
        Residual::new()
    }
}

impl Residual {
    /// The state before a run's first running tick.
    pub const fn new() -> Residual {
        Residual {
            start: [0; JOINT_COUNT],
            conditions: [0; 2],
            started: false,
            window: u32::MAX,
            predicted: [0; JOINT_COUNT],
            mean_q16: 0,
            limit_q8: LIMIT_DUE,
        }
    }

    /// The state before the first running tick of a run whose conditions
    /// read at rest are `conditions`: δm (the tip mass estimated at rest
    /// above the first load point's, Q16 kg) and δT (the oil temperature
    /// read at rest above the first oil point's, 0.01 °C).
    pub const fn starting(conditions: [i32; 2]) -> Residual {
        Residual {
            conditions,
            ..Residual::new()
        }
    }

    /// Whether the smoothed d² `mean_q16` exceeds this run's limit on
    /// `plane` at its conditions. Nothing is judged before a tick has
    /// been (the first running tick only records x(0)); the limit, unless
    /// set before the run ([`Self::set_limit`]), is worked out on the first
    /// judged tick and kept.
    #[inline]
    pub fn exceeds_limit(&mut self, mean_q16: i64, plane: &LimitPlane) -> bool {
        if self.window == u32::MAX {
            return false;
        }
        if self.limit_q8 == LIMIT_DUE {
            self.limit_q8 = plane.at(self.conditions);
        }
        exceeds(mean_q16, self.limit_q8)
    }

    /// Sets this run's limit, ×2⁸ (worked out before the run: see
    /// `Controller`'s armed ticks); [`Self::exceeds_limit`] works it out on
    /// the first judged tick otherwise.
    pub fn set_limit(&mut self, limit_q8: u32) {
        self.limit_q8 = limit_q8;
    }

    /// This run's limit, ×2⁸, once worked out (0 before, or when not
    /// judged).
    pub fn limit_q8(&self) -> u32 {
        if self.limit_q8 == LIMIT_DUE {
            0
        } else {
            self.limit_q8
        }
    }

    /// The smoothed d² so far, Q16 (0 before the first running tick).
    pub fn mean_q16(&self) -> i64 {
        i64::from(self.mean_q16)
    }

    /// Whether this is the run's first running tick, whose `inputs` it
    /// records as x(0): that tick judges nothing (x(0)'s residual against
    /// itself is 0 by construction), which keeps the rule off the start
    /// check's tick, the controller's heaviest.
    fn records_start(&mut self, inputs: &[i32; JOINT_COUNT]) -> bool {
        if self.started {
            return false;
        }
        self.start = *inputs;
        self.started = true;
        true
    }

    /// The mean after a tick of d² `d2_q16` (at most 3·2³⁰).
    fn smoothed(&mut self, d2_q16: i64) -> i64 {
        let mean = i64::from(self.mean_q16);
        let next = mean.wrapping_add(d2_q16.wrapping_sub(mean) >> SMOOTHING_SHIFT);
        self.mean_q16 = u32::try_from(next).unwrap_or(u32::MAX);
        next
    }

    /// [`Self::update`] for a model in the baker's layout (map actuators
    /// 1–3: `MotionTable::baker_residual_model`), its offsets known at
    /// compile time: the controller's every tick. Not inlined: inlined into
    /// `Controller::step` its registers cost the rest of the tick about 200
    /// instructions on the Cortex-M4 (QEMU), far more than the call.
    #[inline(never)]
    pub fn update_baker(
        &mut self,
        model: &[u8; BAKER_MODEL_LEN],
        window: u32,
        inputs: &[i32; JOINT_COUNT],
    ) -> i64 {
        if self.records_start(inputs) {
            return self.mean_q16();
        }
        if window != self.window {
            self.window = window;
            let [p1, p2, p3] = predict_baker(model, &self.start, self.conditions);
            self.predicted = [held(p1), held(p2), held(p3), 0];
        }
        let d2 = d2_baker(model, inputs, &self.predicted);
        self.smoothed(d2)
    }

    /// One running tick in window `window`, whose residual model is
    /// `model` (the table's `residual_bytes`: G row-major, c, h, k, U
    /// row-major over the map actuators `columns`), with the map's inputs
    /// `inputs` (every actuator's, Pa). The first call of a run takes
    /// `inputs` as x(0) and judges nothing (the residual of x(0) against
    /// itself). Returns the smoothed d², Q16. A model of the wrong length
    /// (a Bezier table) judges nothing: the mean stays 0.
    #[inline(never)]
    pub fn update(
        &mut self,
        model: &[u8],
        window: u32,
        columns: &[u8],
        inputs: &[i32; JOINT_COUNT],
    ) -> i64 {
        if self.records_start(inputs) {
            return self.mean_q16();
        }
        let c = columns.len().min(JOINT_COUNT);
        // c ≤ 4: every index below is at most 4·(2·4 + 3) = 44 words
        let words = c.wrapping_mul(c.wrapping_mul(2).wrapping_add(3));
        if c == 0 || model.len() != words.wrapping_mul(4) {
            return self.mean_q16();
        }
        if let (true, Ok(model)) = (
            columns == BAKER_COLUMNS,
            <&[u8; BAKER_MODEL_LEN]>::try_from(model),
        ) {
            return self.update_baker(model, window, inputs);
        }
        let word = |k: usize| {
            let at = k.wrapping_mul(4);
            model
                .get(at..at.wrapping_add(4))
                .and_then(|b| <[u8; 4]>::try_from(b).ok())
                .map_or(0, i32::from_le_bytes)
        };
        let input =
            |v: &[i32; JOINT_COUNT], a: u8| i64::from(v.get(usize::from(a)).copied().unwrap_or(0));
        let (offset_at, load_at, oil_at, whiten_at) = (
            c.wrapping_mul(c),
            c.wrapping_mul(c.wrapping_add(1)),
            c.wrapping_mul(c.wrapping_add(2)),
            c.wrapping_mul(c.wrapping_add(3)),
        );
        if window != self.window {
            self.window = window;
            let [dm, dt] = self.conditions.map(i64::from);
            for (i, slot) in self.predicted.iter_mut().take(c).enumerate() {
                let row = i.wrapping_mul(c);
                let carried = columns.iter().enumerate().fold(0i64, |sum, (b, a)| {
                    sum.wrapping_add(
                        i64::from(word(row.wrapping_add(b))).wrapping_mul(input(&self.start, *a)),
                    )
                });
                let load = i64::from(word(load_at.wrapping_add(i))).wrapping_mul(dm) >> 24;
                let oil = i64::from(word(oil_at.wrapping_add(i))).wrapping_mul(dt) >> 16;
                *slot = held(
                    (carried >> 16)
                        .wrapping_add(i64::from(word(offset_at.wrapping_add(i))))
                        .wrapping_add(load)
                        .wrapping_add(oil),
                );
            }
        }
        let mut r = [0i64; JOINT_COUNT];
        for ((slot, a), p) in r.iter_mut().zip(columns).zip(&self.predicted) {
            *slot = input(inputs, *a)
                .wrapping_sub(i64::from(*p))
                .clamp(-R_LIMIT, R_LIMIT);
        }
        let mut d2 = 0i64;
        for i in 0..c {
            let row = whiten_at.wrapping_add(i.wrapping_mul(c));
            let z = r.iter().take(c).enumerate().fold(0i64, |sum, (a, ra)| {
                sum.wrapping_add(i64::from(word(row.wrapping_add(a))).wrapping_mul(*ra))
            }) >> 16;
            let z = z.clamp(-Z_LIMIT_Q16, Z_LIMIT_Q16);
            d2 = d2.wrapping_add(z.wrapping_mul(z) >> 16);
        }
        self.smoothed(d2)
    }
}

/// A prediction held to ±[`R_LIMIT`] as an i32 (x itself is within ±2²⁶).
#[inline(always)]
fn held(p: i64) -> i32 {
    i32::try_from(p.clamp(-R_LIMIT, R_LIMIT)).unwrap_or(0)
}

/// The baker's map actuators (`host-sim/src/build/calibrate.rs`): the
/// booms and the telescope.
const BAKER_COLUMNS: [u8; 3] = [1, 2, 3];
/// Bytes of a residual model over three map actuators: 27 words.
pub const BAKER_MODEL_LEN: usize = 108;
/// Largest |r| a component keeps before it is whitened \[Pa\]: 2²⁷, twice
/// the domain's bound on x (only a table's wild prediction reaches it), so
/// that every product below is an i32 × i32 (one `smlal` each).
const R_LIMIT: i64 = 1 << 27;

/// The baker's model's prediction G·x(0) + c + h·δm + k·δT per column,
/// with its offsets known at compile time (as the estimator's
/// `estimate_baker_layout`): the same sums as [`Residual::update`]'s.
#[inline(always)]
fn predict_baker(
    model: &[u8; BAKER_MODEL_LEN],
    start: &[i32; JOINT_COUNT],
    conditions: [i32; 2],
) -> [i64; 3] {
    let w = |k: usize| i64::from(word_at(model, k.wrapping_mul(4)));
    let [_, x1, x2, x3] = start.map(i64::from);
    let [dm, dt] = conditions.map(i64::from);
    let row = |i: usize| {
        let g = i.wrapping_mul(3);
        let carried = w(g)
            .wrapping_mul(x1)
            .wrapping_add(w(g.wrapping_add(1)).wrapping_mul(x2))
            .wrapping_add(w(g.wrapping_add(2)).wrapping_mul(x3));
        (carried >> 16)
            .wrapping_add(w(9usize.wrapping_add(i)))
            .wrapping_add(w(12usize.wrapping_add(i)).wrapping_mul(dm) >> 24)
            .wrapping_add(w(15usize.wrapping_add(i)).wrapping_mul(dt) >> 16)
    };
    [row(0), row(1), row(2)]
}

/// The baker's model's d² (Q16) of `inputs` against `predicted`:
/// z = U·r held to ±[`Z_LIMIT_Q16`], Σ z² in Q16 (the general loop's, whose
/// r clamp never acts on inputs within the domain).
#[inline(always)]
fn d2_baker(
    model: &[u8; BAKER_MODEL_LEN],
    inputs: &[i32; JOINT_COUNT],
    predicted: &[i32; JOINT_COUNT],
) -> i64 {
    let w = |k: usize| i64::from(word_at(model, k.wrapping_mul(4)));
    // |x| ≤ 2²⁶ (the domain's clamp) and |p| ≤ 2²⁷ (held): r fits i32
    // without a clamp, and every product is an i32 × i32 (`smull`/`smlal`)
    let [_, x1, x2, x3] = *inputs;
    let [p1, p2, p3, _] = *predicted;
    let (r1, r2, r3) = (
        i64::from(x1.wrapping_sub(p1)),
        i64::from(x2.wrapping_sub(p2)),
        i64::from(x3.wrapping_sub(p3)),
    );
    let z = |i: usize| {
        let u = 18usize.wrapping_add(i.wrapping_mul(3));
        let sum = w(u)
            .wrapping_mul(r1)
            .wrapping_add(w(u.wrapping_add(1)).wrapping_mul(r2))
            .wrapping_add(w(u.wrapping_add(2)).wrapping_mul(r3));
        // held to ±2²³ through an i32 (a 32-bit clamp, not a 64-bit one)
        let z = i32::try_from(sum >> 16)
            .unwrap_or(if sum < 0 { i32::MIN } else { i32::MAX })
            .clamp(-Z_LIMIT_Q16_I32, Z_LIMIT_Q16_I32);
        i64::from(z).wrapping_mul(i64::from(z)) >> 16
    };
    z(0).wrapping_add(z(1)).wrapping_add(z(2))
}

/// Whether the smoothed d² `mean_q16` exceeds the limit `limit_q8`
/// (d̄² ×2⁸; 0: not judged).
pub fn exceeds(mean_q16: i64, limit_q8: u32) -> bool {
    limit_q8 != 0 && mean_q16 > i64::from(limit_q8) << 8
}

/// The spans a table's residual-limit slopes are over: its load points'
/// (the last less the first, Q16 kg) and, for a table that reads the oil,
/// its oil points' (0.01 °C); 0 where there is one point.
pub fn condition_spans(h: &crate::table::TableHeader) -> [i32; 2] {
    let span = |first: Option<i32>, last: Option<i32>| match (first, last) {
        (Some(f), Some(l)) => l.saturating_sub(f),
        _ => 0,
    };
    let loads = &h.load.points;
    let load = span(
        loads.first().map(|p| p.raw()),
        loads
            .get(usize::from(h.load.count).saturating_sub(1))
            .map(|p| p.raw()),
    );
    let oil = if h.oil.reads_temperature() {
        let points = &h.oil.points;
        span(
            points.first().map(|p| p.raw()),
            points
                .get(usize::from(h.oil.count).saturating_sub(1))
                .map(|p| p.raw()),
        )
    } else {
        0
    };
    [load, oil]
}

/// The table's residual limit as a plane over a run's conditions
/// (FORMAT.md "Supervision: the pressure residual"), with its spans'
/// reciprocals worked out once (`LimitPlane::new`, at table selection), so
/// that a run's limit ([`LimitPlane::at`], on its first judged tick:
/// [`Residual::exceeds_limit`]) takes multiplies only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitPlane {
    /// The limit at the first load point and the first oil point, ×2⁸
    /// (0: the rule off).
    base_q8: u16,
    /// Its change over each span, in 1/128ths of it.
    slopes: [i8; 2],
    /// The spans ([`condition_spans`]): Q16 kg and 0.01 °C.
    spans: [i32; 2],
    /// ⌈2⁴⁸ / span⌉ per span (0 for an empty span).
    reciprocals: [i64; 2],
}

impl LimitPlane {
    /// The plane of `base_q8` and `slopes` over `spans` (two divisions:
    /// once per table, at selection).
    pub fn new(base_q8: u16, slopes: [i8; 2], spans: [i32; 2]) -> LimitPlane {
        let reciprocal = |span: i32| {
            if span <= 0 {
                return 0;
            }
            let s = i64::from(span);
            (1i64 << 48)
                .wrapping_add(s.wrapping_sub(1))
                .checked_div(s)
                .unwrap_or(0)
        };
        LimitPlane {
            base_q8,
            slopes,
            spans,
            reciprocals: spans.map(reciprocal),
        }
    }

    /// The plane a table's header holds.
    pub fn of(h: &crate::table::TableHeader) -> LimitPlane {
        LimitPlane::new(
            h.residual_limit_q8,
            h.residual_limit_slopes,
            condition_spans(h),
        )
    }

    /// A run's limit of the smoothed d² (×2⁸) at its `conditions` (δm Q16
    /// kg, δT 0.01 °C above the first points, each clamped to its span):
    /// base·(1 + a·fm/128 + b·ft/128), fm and ft the conditions' fractions
    /// of their spans in Q16 (|δ| ≤ 2³¹ times a reciprocal ≤ 2⁴⁸ would not
    /// fit: δ is clamped to the span first, so the product is at most
    /// 2⁴⁸ + 2³¹), through an i64 (|base·factor| < 2⁴¹); at least 1 when the
    /// base is not 0 (a table may tighten the rule to stopping at once,
    /// never turn it off by its slopes); 0 when it is.
    #[inline(never)]
    #[cold]
    pub fn at(&self, conditions: [i32; 2]) -> u32 {
        if self.base_q8 == 0 {
            return 0;
        }
        let fraction = |d: i32, span: i32, reciprocal: i64| {
            if span <= 0 {
                return 0;
            }
            (i64::from(d.clamp(0, span)).wrapping_mul(reciprocal) >> 32).min(1 << 16)
        };
        let ([dm, dt], [sm, st], [rm, rt]) = (conditions, self.spans, self.reciprocals);
        let (fm, ft) = (fraction(dm, sm, rm), fraction(dt, st, rt));
        let [a, b] = self.slopes.map(i64::from);
        let factor = (128i64 << 16)
            .wrapping_add(a.wrapping_mul(fm))
            .wrapping_add(b.wrapping_mul(ft))
            .max(0);
        let limit = i64::from(self.base_q8).wrapping_mul(factor) >> 23;
        u32::try_from(limit.max(1)).unwrap_or(u32::MAX)
    }
}

#[cfg(test)]
#[allow(clippy::arithmetic_side_effects)]
mod tests {
    extern crate alloc;
    use super::*;
    use alloc::vec::Vec;

    /// A model over map actuators 1–3, raw: G = g·I (Q16), c = offset,
    /// h = load, k = oil, U = u·I (2³² per Pa).
    fn model_with(g: i32, offset: i32, load: i32, oil: i32, u: i32) -> Vec<u8> {
        let mut out = Vec::new();
        for i in 0..3 {
            for b in 0..3 {
                let v = if i == b { g } else { 0 };
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for v in [offset, load, oil] {
            for _ in 0..3 {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for i in 0..3 {
            for a in 0..3 {
                let v = if i == a { u } else { 0 };
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    fn model(g: i32, offset: i32, u: i32) -> Vec<u8> {
        model_with(g, offset, 0, 0, u)
    }

    const COLUMNS: [u8; 3] = [1, 2, 3];

    /// U = 2³²/σ for σ = 2¹⁴ Pa (16.384 kPa): exact.
    const U_SIGMA: i32 = 1 << 18;
    /// G = 1 and 0.5 in Q16.
    const ONE: i32 = 1 << 16;

    /// Hand-derived: x(0) = (0, 100, −200, 40) kPa, G = 0.5·I, c = 10 kPa.
    /// The prediction is (60, −90, 30) kPa; inputs one σ above it on the
    /// inner boom leave r = (σ, 0, 0), z = (1, 0, 0), d² = 1, and the mean
    /// after the first moving tick is 1/8 of it (the rest window's tick,
    /// judged against a model that predicts it, adds 0), then
    /// 1/8 + 7/64 after the second.
    #[test]
    fn one_sigma_on_one_actuator_is_a_d2_of_one() {
        let m = model(ONE / 2, 10_000, U_SIGMA);
        let mut r = Residual::new();
        let start = [0, 100_000, -200_000, 40_000];
        let rest = model(ONE, 0, U_SIGMA);
        assert_eq!(r.update(&rest, 0, &COLUMNS, &start), 0);
        let x = [0, 60_000 + 16_384, -90_000, 30_000];
        let one = 1i64 << 16;
        assert_eq!(r.update(&m, 1, &COLUMNS, &x), one >> 3);
        let after = (one >> 3) + ((one - (one >> 3)) >> 3);
        assert_eq!(r.update(&m, 1, &COLUMNS, &x), after);
        // 15360 in Q16 (0.234375): above a limit of 0x3B/2⁸, not above
        // 0x3C/2⁸ (equal) or 0x40/2⁸
        assert_eq!(after, 15_360);
        assert!(exceeds(after, 0x3B) && !exceeds(after, 0x3C) && !exceeds(after, 0x40));
        assert!(exceeds(2 << 16, 0x100) && !exceeds(1 << 16, 0x100));
        assert!(!exceeds(i64::MAX, 0), "0: not judged");
    }

    /// Hand-derived: the run's tip mass 64 kg above the first load point
    /// with h = 128 Pa/kg (raw 128·2⁸), and its oil 10.24 °C above the
    /// first oil point with k = 8 Pa per 0.01 °C (raw 8·2¹⁶), predict
    /// x = 8192 + 8192 Pa = σ: inputs of exactly that give d² = 0; a run
    /// without those conditions reads the same inputs one σ off on each
    /// actuator, d² = 3.
    #[test]
    fn the_load_and_the_oil_move_the_prediction() {
        let m = model_with(0, 0, 128 << 8, 8 << 16, U_SIGMA);
        let x = [0, 16_384, 16_384, 16_384];
        let mut r = Residual::starting([64 << 16, 1024]);
        r.update(&m, 0, &COLUMNS, &x);
        assert_eq!(r.update(&m, 1, &COLUMNS, &x), 0);
        let mut bare = Residual::new();
        let three = 3i64 << 16;
        // the first tick records x(0) and judges nothing
        assert_eq!(bare.update(&m, 0, &COLUMNS, &x), 0);
        assert_eq!(bare.update(&m, 1, &COLUMNS, &x), three >> 3);
    }

    /// The baker's layout's fast path (map actuators 1–3) and the general
    /// loop (the same model on actuators 0–2, the inputs moved along) give
    /// the same means, tick by tick, over windows, conditions and inputs
    /// of every size up to past the limits.
    #[test]
    fn the_fast_path_is_the_general_loop() {
        let mut words = [0i32; 27];
        for (w, k) in words.iter_mut().zip(0i32..) {
            *w = (k * 7919 % 2003 - 1001) * if k >= 18 { 4000 } else { 60 };
        }
        let model: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let conditions = [120 << 16, -1500];
        let (mut fast, mut general) = (
            Residual::starting(conditions),
            Residual::starting(conditions),
        );
        for (tick, window) in (0..400i32).zip((0u32..).map(|k| k / 10)) {
            let x = [
                tick * 977 % 40_000 - 20_000,
                (tick * 131) % (1 << 26) - (1 << 25),
                -tick * 3001,
            ];
            let a = fast.update(&model, window, &COLUMNS, &[0, x[0], x[1], x[2]]);
            let b = general.update(&model, window, &[0, 1, 2], &[x[0], x[1], x[2], 0]);
            assert_eq!(a, b, "tick {tick}");
        }
    }

    /// A residual far beyond any limit saturates instead of overflowing,
    /// and a model of the wrong length judges nothing.
    #[test]
    fn a_huge_residual_saturates_and_a_short_model_judges_nothing() {
        let m = model(0, 0, i32::MAX);
        let mut r = Residual::new();
        let big = [0, 1 << 26, -(1 << 26), 1 << 26];
        r.update(&m, 0, &COLUMNS, &[0; 4]);
        let mean = (0..200).map(|_| r.update(&m, 1, &COLUMNS, &big)).last();
        // three components held at 128: d² = 3·128² = 3·2³⁰ in Q16
        assert!(
            mean.is_some_and(|v| v > 2 << 30 && v <= 3 << 30),
            "{mean:?}"
        );
        let mut s = Residual::new();
        let short = m.get(..8).unwrap_or(&[]);
        assert_eq!(s.update(short, 0, &COLUMNS, &big), 0);
        assert_eq!(s.update(short, 1, &COLUMNS, &big), 0);
        assert_eq!(s.update(&m, 1, &[], &big), 0);
    }

    /// The run's limit from the table's plane, hand-derived.
    #[test]
    fn the_run_limit_follows_the_conditions_over_their_spans() {
        // 100 kg (Q16) and 50 °C (0.01 °C) spans; base 1000, slopes +64 / −32
        let spans = [100 << 16, 5000];
        let plane = LimitPlane::new(1000, [64, -32], spans);
        let at = |dm: i32, dt: i32| plane.at([dm, dt]);
        assert_eq!(at(0, 0), 1000, "at the first points: the base");
        assert_eq!(at(100 << 16, 0), 1500, "heaviest: 1000·(1 + 64/128)");
        assert_eq!(at(0, 5000), 750, "hottest: 1000·(1 − 32/128)");
        assert_eq!(at(50 << 16, 2500), 1125, "mid: 1000·(1 + 0.25 − 0.125)");
        assert_eq!(at(300 << 16, -7000), 1500, "clamped to the spans");
        // no span: that condition leaves the base
        let no_oil = LimitPlane::new(1000, [64, -32], [100 << 16, 0]);
        assert_eq!(no_oil.at([50 << 16, 2500]), 1250);
        // 0: the rule off whatever the slopes; slopes never turn it off
        assert_eq!(
            LimitPlane::new(0, [127, 127], spans).at([50 << 16, 2500]),
            0
        );
        let down = LimitPlane::new(1000, [-128, -128], spans);
        assert_eq!(down.at([100 << 16, 5000]), 1);
        // the largest base and slopes, and the smallest span, stay in range
        let top = LimitPlane::new(u16::MAX, [127, 127], spans).at([100 << 16, 5000]);
        assert_eq!(top, (65535u32 * (128 + 254)) / 128);
        let tiny = LimitPlane::new(u16::MAX, [127, 127], [1, 1]).at([i32::MAX, i32::MAX]);
        assert_eq!(tiny, top);
        assert_eq!(LimitPlane::default().at([1, 1]), 0);
        // the run's state works it out on its first judged tick and keeps it
        let plane = LimitPlane::new(1000, [0, 0], spans);
        let mut r = Residual::starting([0, 0]);
        assert!(!r.exceeds_limit(i64::MAX, &plane), "nothing judged yet");
        let m = model(1 << 16, 0, 1 << 16);
        r.update(&m, 0, &COLUMNS, &[0; 4]);
        assert!(!r.exceeds_limit(i64::MAX, &plane), "x(0) only recorded");
        r.update(&m, 0, &COLUMNS, &[0; 4]);
        assert!(r.exceeds_limit((1000 << 8) + 1, &plane));
        assert!(!r.exceeds_limit(1000 << 8, &plane));
        assert_eq!(r.limit_q8(), 1000);
    }
}
