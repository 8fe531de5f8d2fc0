//! Calibration of the pressure-map estimator (estimator kind 2, FORMAT.md)
//! on the crane the table is recorded on, as the paper's lab did with
//! encoders: the table is replayed open loop from seeded perturbed starts,
//! the controller's filtered ΔP and the encoders' true positions are logged,
//! and per time window a ridge least-squares fit gives the map
//! q − q_nom(t) = b_w + K_w·(ΔP_f − ΔP_nom(t)) + M_w·d, with d the start
//! deviation the rest window measured (FORMAT.md). Two passes: the rest
//! window first (from the static poses and every run's armed ticks), then
//! each run's d as the controller will take it (the rest window at the run's
//! start tick), then the moving windows with d as three more regressors.
//! Measured on the held-out lab runs, the prior took the circle's RMS from
//! 0.0022 / 0.0027 / 0.0043 to 0.0013 / 0.0014 / 0.0019 and its maximum from
//! 0.011 / 0.012 / 0.027 to 0.011 / 0.009 / 0.013 (q2 / q3 / q4).
//!
//! Choices (measured with `crane-sim demo`, which reports the fit on
//! held-out runs next to the nominal-positions baseline):
//! - regressors: the ΔP of the inner-boom, outer-boom and telescope
//!   cylinders; the slew's ΔP is left out (it carries the slew's
//!   acceleration and friction, not the booms' configuration, and only adds
//!   noise to the fit);
//! - the slew itself is not observed: it carries no gravity load about its
//!   vertical axis, so its "estimate" is the nominal position, flagged;
//! - rest window (sample 0): the last [`REST_TICKS_USED`] armed ticks before
//!   start, when the controller's rest average has seen most of the rest
//!   period;
//! - ridge on the standardized regressors, weight [`RIDGE`], so that a
//!   window whose pressures barely vary gets small gains instead of noise;
//! - domain of each window: the calibration range of ΔP_f − ΔP_nom widened
//!   by [`DOMAIN_MARGIN`] of its span plus [`DOMAIN_MARGIN_PA`], over the
//!   first [`BAND_RUNS`] moving runs and every static pose.

use crane_core::encode::WindowSpec;
use crane_core::mirror::{LOAD_BIAS_BITS, MAX_DOMAIN_PA, PRIOR_BITS};
use crane_core::State;
use crane_core::{JointPos, MotionTable, Pascal};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::build::sessions::{interpolated, CraneDescription, SessionTick};

/// Actuators whose filtered ΔP enter the map (see the module docs).
pub const MAP_ACTUATORS: [usize; 3] = [1, 2, 3];
/// Bit a set for each actuator of [`MAP_ACTUATORS`]: the table's
/// `map_actuators` (its windows store gain columns for these only).
pub const MAP_ACTUATOR_BITS: u8 = {
    let mut bits = 0u8;
    let mut i = 0;
    while i < MAP_ACTUATORS.len() {
        bits |= 1 << MAP_ACTUATORS[i];
        i += 1;
    }
    bits
};
/// Joints the map of a one-load table estimates (bit mask): inner boom,
/// outer boom, telescope.
pub const OBSERVED_JOINTS: u8 = 0b1110;
/// Joints the map of a table of several load points estimates: the booms.
/// The telescope's extension shows in the pressures only through the boom
/// torques of the mass at the tip, which is what the load points vary: at
/// rest the three ΔPs cannot tell a telescope offset from a few kilograms
/// more (measured on the lab crane's parabola over 72–220 kg: rest-window
/// q4 error up to 0.051 m at ±0.06 poses, moving windows 0.0052 m RMS on
/// the calibration runs, and a deviation limit of 0.077 m from the
/// validation runs against the firmware's 0.06), so its estimate would be
/// a number that pretends to be a measurement.
pub const OBSERVED_JOINTS_ANY_LOAD: u8 = 0b0110;
/// Armed ticks before start used for the rest window: the last 10 of the
/// 200 (the rest average then holds 190–200 readings; more rows of one run
/// would only repeat the same average).
pub const REST_TICKS_USED: usize = 10;
/// Ridge weight on the standardized regressors (dimensionless, relative to
/// the number of rows): 1e-3 shrinks a gain whose regressor explains less
/// than about 0.1% of the variance, and leaves well-determined gains alone.
pub const RIDGE: f64 = 1e-3;
/// Widening of a window's domain beyond the calibration range, as a fraction
/// of its span.
pub const DOMAIN_MARGIN: f64 = 0.25;
/// Widening of a window's domain beyond the calibration range \[Pa\]:
/// 40 kPa, about eight times the filtered noise of one ΔP (2 × 20 kPa per
/// chamber through the 1 Hz filter ≈ 5 kPa). Measured against 20 kPa
/// (four times), on 2,000 held-out working-day runs per motion (runs
/// 10,000–11,999, every condition drawn) on the lab crane, fleet:1 and
/// fleet:9, each with its own library: 20 kPa let 1 / 10 / 4 healthy runs
/// leave the band (`PressureOffBand`, 9 of the 15 on the trimmed
/// parabola, heavy loads), 40 kPa none; weak valves
/// (`--example residual_limit`) and the campaign's dead and stuck valves
/// at the envelope's corners were stopped as before, the pressure-residual
/// rule now being what stops weak valves first (one fleet:1 weak valve
/// 0.1501 m off instead of within 0.15). Before that rule the band was
/// what stopped them, and 40 kPa cost the trimmed parabola's weak valves.
pub const DOMAIN_MARGIN_PA: f64 = 40e3;
/// Moving calibration runs a window's domain (the expected-ΔP band) is
/// taken from: the first 20, however many the map is fitted on. The band
/// is the range the runs showed, so every run more widens it (extreme
/// values): with all 80 of the bake's runs a circle whose outer-boom valve
/// stuck at −0.3 was stopped 0.156 m off the plan instead of within 0.15;
/// 20 runs are what the bands were measured with against false aborts (0
/// in the campaign's 100 healthy runs of every motion). The static poses
/// (the rest window's rows) all count.
pub const BAND_RUNS: usize = 20;

/// Band runs at the booms' corners of the start box: the 4 sign patterns
/// of q2 and q3, at the heaviest load point.
const CORNER_RUNS: usize = 4;

/// Where an open-loop table's corner runs put the booms: at the corners
/// of the start box (a fraction 1 of its half-width; see [`band_run`]).
pub const OPEN_LOOP_CORNER: f64 = 1.0;

/// Where a trim table's corner runs put the booms: at half the start box's
/// half-width (0.01 rad of ±0.02). The trim pulls a start offset in, and
/// its correction's ΔP transient grows with the offset and the tip mass,
/// so its healthy runs that left the band were heavy ones started with
/// both booms 0.01–0.02 off (`crane-sim working-day`: 3 of 1,000, and 14
/// of 3,000 more held-out draws, at 172–218 kg; the campaign's envelope
/// corners 11 of 200 at 220 kg). Measured over the corner's size (the
/// trimmed parabola; healthy runs stopped of 4,000 held-out working-day
/// draws; the campaign's valve stuck at +0.3 at 72 kg and 70 °C, where a
/// wider band is caught latest):
///
/// | corner | healthy stops | stuck valve |
/// |---|---|---|
/// | none (drawn) | 17 | within 0.15 m |
/// | **0.5** | **3** | within 0.15 m |
/// | 0.6 | 2 | within 0.15 m |
/// | 0.75 | 0 | 0.32 m |
/// | 1 | 0 of the first 1,000 | 0.36 m |
///
/// 0.5 keeps clear of the stuck valve's cliff, for one more weak valve
/// (85% of the inner boom's command from mid-motion) stopped 0.164 m off
/// the plan instead of within 0.15.
pub const TRIM_CORNER: f64 = 0.5;

/// The start and the tip mass (a fraction of the load points' span) of
/// band run `k` (below [`BAND_RUNS`]) seeded `seed`. The first
/// four (`CORNER_RUNS`) put both booms at `corner`·`offset` with each sign
/// pattern (the slew and the telescope drawn within ±`offset`) at the
/// heaviest load point; the others are drawn within the box at tip masses
/// spread evenly over the span, the ends included. Why: the band is the
/// range its runs show, and the healthy runs that left it were the ones
/// whose booms started near a corner with a heavy tip (open loop: the
/// working day's 10 running stops of 4,000, at 129–212 kg with q2 and q3
/// both ±0.015–0.02; the campaign's 15 of 600 at the envelope's corners):
/// with these four runs none of them stops, for 3 more weak valves not
/// stopped within 0.15 m (9 of 1,092 against 6). Corners at both ends of
/// the span (8 runs) stopped none either but let 11 through, a dead valve
/// among them; corners of q2, q3 and q4 at both ends (16 runs) let 18
/// through. A trim table's corners are nearer ([`TRIM_CORNER`]).
pub fn band_run(k: usize, seed: u64, offset: f64, corner: f64) -> ([f64; 4], f64) {
    let mut start = crate::build::sessions::seeded_start(seed, offset);
    if k < CORNER_RUNS {
        let sign = |bit: usize| if k & (1 << bit) == 0 { -1.0 } else { 1.0 };
        start[1] = sign(0) * corner * offset;
        start[2] = sign(1) * corner * offset;
        (start, 1.0)
    } else {
        let spread = BAND_RUNS.saturating_sub(CORNER_RUNS + 1).max(1);
        (start, (k - CORNER_RUNS) as f64 / spread as f64)
    }
}

/// How much of a band's width its own runs may use at the scaled band
/// before they count against it: 1/1.5, the share the baker's band leaves
/// the data it is taken from at the span's end (its margin is a quarter
/// of the span on each side, [`DOMAIN_MARGIN`]), so that the narrowed band
/// keeps that margin at every tip mass.
pub const BAND_SCALE_HEADROOM: f64 = 1.5;

/// The booms' equivalent tip mass M₀ of the band's scale
/// (`crane_core::estimator::band_scale_q16`, FORMAT.md "Supervision: the
/// expected-ΔP band") \[kg\]: the smallest M₀ with which every band row
/// (the first [`BAND_RUNS`] moving runs and the static poses, `rows` at
/// tip masses the controller estimated, the first load point
/// `first_kg` plus δm) keeps `BAND_SCALE_HEADROOM` × its distance from its
/// window's band middle within the band narrowed to (M₀ + m̂)/(M₀ +
/// `heaviest_kg`), at most the format's 1000 kg (a light row that would
/// need more keeps less headroom, never less than its own band: the
/// narrowed band still holds every band row); 0 (not scaled) when a light
/// row needs the whole width or no row is lighter than the heaviest
/// point.
///
/// Measured (open-loop tables; trim tables are not scaled, see the
/// bake): the lab library's M₀ 214 kg (circle), 303 (parabola), 395
/// (pile-to-bunk), 0.66–0.76 of the width at 72 kg (with the band's
/// margin at 20 kPa, [`DOMAIN_MARGIN_PA`], 362 / 627 / 987 kg and
/// 0.75–0.88: a wider margin leaves a light row more room). With that
/// 20 kPa margin, fleet crane 1's own
/// pile-to-bunk at 1000 kg (its 36 kg empty grapple, 0.85): its outer-boom
/// valve dead at 36 kg stopped 0.154 m off the plan instead of 0.257;
/// no healthy run of these tables stopped in 5,000 working-day runs per
/// motion on either crane (`crane-sim working-day`'s five variants).
pub fn band_mass(
    rows: &[Row],
    windows: &[WindowSpec],
    moving_runs: usize,
    first_kg: f64,
    heaviest_kg: f64,
) -> f64 {
    let mut m0 = 0.0f64;
    let mut light_rows = false;
    for r in rows
        .iter()
        .filter(|r| r.run < BAND_RUNS || r.run >= moving_runs)
    {
        let Some(w) = windows.get(r.window) else {
            continue;
        };
        let m = first_kg + r.dm * LOAD_UNIT_KG;
        if m >= heaviest_kg {
            continue;
        }
        for a in 0..4 {
            let (lo, hi) = (
                f64::from(w.domain[a].0.raw()),
                f64::from(w.domain[a].1.raw()),
            );
            let half = 0.5 * (hi - lo);
            if half <= 0.0 {
                continue;
            }
            let needed = BAND_SCALE_HEADROOM * (r.x[a] - 0.5 * (lo + hi)).abs() / half;
            light_rows = true;
            if needed >= 1.0 {
                return 0.0;
            }
            // (M0 + m) / (M0 + m_max) >= needed
            m0 = m0.max((needed * heaviest_kg - m) / (1.0 - needed));
        }
    }
    if !light_rows {
        0.0
    } else {
        // at least 1 kg: 0 means not scaled
        m0.clamp(1.0, 1000.0)
    }
}

/// One calibration row: the window, the filtered-ΔP deviation and the true
/// position deviation.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Window index.
    pub window: usize,
    /// ΔP_f − ΔP_nom per actuator \[Pa\].
    pub x: [f64; 4],
    /// q − q_nom per joint [rad, m].
    pub y: [f64; 4],
    /// The calibration run it belongs to.
    pub run: usize,
    /// Whether this is the run's start tick (the estimate the start check
    /// judges, from which the controller takes the start deviation).
    pub start: bool,
    /// The controller's tip-mass estimate less the table's first load
    /// point, in units of [`LOAD_UNIT_KG`].
    pub dm: f64,
}

/// Unit of the load regressor δm \[kg\] (the estimator's).
pub const LOAD_UNIT_KG: f64 = crane_core::mirror::LOAD_UNIT_KG as f64;

/// Fit quality on the calibration runs (the training data).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MapFitReport {
    /// Calibration runs used.
    pub runs: usize,
    /// Rows (ticks) used.
    pub rows: usize,
    /// Windows (rest window included).
    pub windows: usize,
    /// RMS residual per joint over the rows [rad, m].
    pub rms: [f64; 4],
    /// Largest residual per joint.
    pub max: [f64; 4],
    /// Largest residual in the rest window (the start estimate).
    pub rest_max: [f64; 4],
    /// RMS residual per joint over the moving windows' rows.
    pub moving_rms: [f64; 4],
    /// RMS of q − q_nom per joint over the moving windows' rows [rad, m]:
    /// how far the calibration runs themselves left the plan (what a trim
    /// played on them shrinks).
    pub moving_deviation_rms: [f64; 4],
    /// Whether the moving windows took the start deviation as regressors
    /// (the prior).
    pub prior: bool,
    /// Refits on runs played with the trim (0: fitted on open-loop runs).
    pub trim_refits: usize,
    /// Windows whose gains had to be saturated to the format's range.
    pub saturated_windows: usize,
}

/// The calibration rows of one play of `table` (`ticks`, started at
/// `start_at`) on `crane` (its joint limits and end-stop margin).
/// Ticks with a joint in its end stop (the position sensors show it past
/// its limit by more than the stop margin) are left out: the pressures
/// there measure the stop's force, not the configuration.
pub fn rows_of(
    table: &MotionTable<'_>,
    ticks: &[SessionTick],
    start_at: usize,
    crane: &CraneDescription<'_>,
    run: usize,
) -> Vec<Row> {
    let limits = &crane.kinematics.limits;
    let margin = crane.params.end_stops.margin;
    let in_stop = |q: &[f64; 4]| {
        (0..4).any(|j| q[j] < limits.q_min[j] - margin || q[j] > limits.q_max[j] + margin)
    };
    let q_nom = |s: u32| interpolated(table, s, |r| table.nominal_row(r).map(JointPos::to_f64));
    // the nominal ΔP of the load points the controller blended at the
    // tip mass it estimated
    let model = table.header().load;
    let dp_nom = |s: u32, load: crane_core::Kilograms| {
        let blend = model.blend(load);
        interpolated(table, s, |r| {
            table
                .nominal_dp_row_blended(blend, r)
                .map(|p| f64::from(p.raw()))
        })
    };
    let mut rows = Vec::with_capacity(ticks.len());
    for (k, t) in ticks.iter().enumerate() {
        if in_stop(&t.q) {
            continue;
        }
        let sample = match t.sample {
            Some(s) => s,
            None if t.state == State::Armed && k + REST_TICKS_USED >= start_at && k < start_at => 0,
            None => continue,
        };
        let (qn, dn) = (q_nom(sample), dp_nom(sample, t.load));
        rows.push(Row {
            window: table.window_index(sample) as usize,
            x: std::array::from_fn(|a| f64::from(t.filtered_dp[a]) - dn[a]),
            y: std::array::from_fn(|j| t.q[j] - qn[j]),
            run,
            start: k == start_at,
            dm: (t.load.to_f64() - model.points[0].to_f64()) / LOAD_UNIT_KG,
        });
    }
    rows
}

/// Ridge least squares with an intercept: y ≈ b + Σ k_i z_i over the rows,
/// on standardized regressors (`scale` floors each regressor's spread: its
/// unit's resolution, below which it counts as constant). Returns (b, k).
fn ridge_fit(z: &[Vec<f64>], y: &[f64], scale: &[f64]) -> (f64, Vec<f64>) {
    let n = y.len();
    let m = scale.len();
    if n == 0 {
        return (0.0, vec![0.0; m]);
    }
    let nf = n as f64;
    let mean_y = y.iter().sum::<f64>() / nf;
    let mean: Vec<f64> = (0..m)
        .map(|i| z.iter().map(|r| r[i]).sum::<f64>() / nf)
        .collect();
    let sd: Vec<f64> = (0..m)
        .map(|i| {
            (z.iter().map(|r| (r[i] - mean[i]).powi(2)).sum::<f64>() / nf)
                .sqrt()
                .max(scale[i])
        })
        .collect();
    let a = DMatrix::from_fn(n, m, |r, i| (z[r][i] - mean[i]) / sd[i]);
    let lhs = a.transpose() * &a + DMatrix::identity(m, m) * (RIDGE * nf);
    let rhs = a.transpose() * DVector::from_iterator(n, y.iter().map(|v| v - mean_y));
    let beta = lhs
        .cholesky()
        .map_or_else(|| DVector::zeros(m), |c| c.solve(&rhs));
    let k: Vec<f64> = (0..m).map(|i| beta[i] / sd[i]).collect();
    let b = mean_y - (0..m).map(|i| k[i] * mean[i]).sum::<f64>();
    (b, k)
}

/// Observed joints, in joint order.
fn observed(mask: u8) -> impl Iterator<Item = usize> {
    (0..4).filter(move |j| mask & (1 << j) != 0)
}

/// A window's domain from its rows' ΔP deviations.
fn domain(rows: &[&Row], moving_runs: usize) -> [(Pascal, Pascal); 4] {
    std::array::from_fn(|a| {
        let (lo, hi) = rows
            .iter()
            .filter(|r| r.run < BAND_RUNS || r.run >= moving_runs)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| {
                (l.min(r.x[a]), h.max(r.x[a]))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        let m = DOMAIN_MARGIN * (hi - lo) + DOMAIN_MARGIN_PA;
        let limit = f64::from(MAX_DOMAIN_PA);
        (
            Pascal::from_raw((lo - m).max(-limit).floor() as i32),
            Pascal::from_raw((hi + m).min(limit).ceil() as i32),
        )
    })
}

/// The deviation of joint `j` a window gives (its quantized coefficients,
/// inputs clamped to its domain as the controller clamps them).
fn evaluate(spec: &WindowSpec, j: usize, x: &[f64; 4], start: &[f64; 4], dm: f64) -> f64 {
    let mut v = spec.bias[j].to_f64();
    for a in MAP_ACTUATORS {
        let (lo, hi) = spec.domain[a];
        let x = x[a].clamp(f64::from(lo.raw()), f64::from(hi.raw()));
        v += f64::from(spec.gains[j][a]) * x / 2f64.powi(48);
        v += f64::from(spec.load_gains[j][a]) * x * dm / 2f64.powi(48);
    }
    v += f64::from(spec.load_bias[j]) * dm / 2f64.powi(LOAD_BIAS_BITS as i32);
    for k in 0..4 {
        v += f64::from(spec.prior[j][k]) * start[k] / 2f64.powi(PRIOR_BITS as i32);
    }
    v
}

/// round(v·2^bits), saturated to i32; `true` when it had to be saturated.
fn raw(v: f64, bits: u32) -> (i32, bool) {
    let r = (v * 2f64.powi(bits as i32)).round();
    let limit = f64::from(i32::MAX);
    (r.clamp(-limit, limit) as i32, r.abs() > limit)
}

/// Fits one window from its rows: per observed joint, the deviation from
/// the ΔP deviations of [`MAP_ACTUATORS`] and, when `starts` is given (every
/// window but the rest window), the start deviations of the observed
/// joints of the row's run.
fn fit_window(
    rows: &[&Row],
    starts: Option<&[[f64; 4]]>,
    load: bool,
    joints: u8,
    moving_runs: usize,
) -> (WindowSpec, bool) {
    let mut spec = WindowSpec {
        domain: domain(rows, moving_runs),
        ..WindowSpec::default()
    };
    let mut saturated = false;
    let observed_joints: Vec<usize> = observed(joints).collect();
    let z: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            let mut v: Vec<f64> = MAP_ACTUATORS.iter().map(|a| r.x[*a]).collect();
            if let Some(s) = starts {
                v.extend(observed_joints.iter().map(|k| s[r.run][*k]));
            }
            if load {
                v.extend(MAP_ACTUATORS.iter().map(|a| r.x[*a] * r.dm));
                v.push(r.dm);
            }
            v
        })
        .collect();
    // spreads below 1 Pa or 1 µrad are no information
    let mut scale = vec![1.0; MAP_ACTUATORS.len()];
    if starts.is_some() {
        scale.extend(std::iter::repeat_n(1e-6, observed_joints.len()));
    }
    if load {
        // 1 Pa·(100 kg) and 1e-6·(100 kg): below, no information
        scale.extend(std::iter::repeat_n(1e-2, MAP_ACTUATORS.len()));
        scale.push(1e-6);
    }
    for j in observed(joints) {
        let y: Vec<f64> = rows.iter().map(|r| r.y[j]).collect();
        let (b, k) = ridge_fit(&z, &y, &scale);
        spec.bias[j] = JointPos::from_f64(b.clamp(-60.0, 60.0));
        for (i, a) in MAP_ACTUATORS.iter().enumerate() {
            let (v, sat) = raw(k[i], 48);
            spec.gains[j][*a] = v;
            saturated |= sat;
        }
        let mut next = MAP_ACTUATORS.len();
        if starts.is_some() {
            for (i, kk) in observed_joints.iter().enumerate() {
                let (v, sat) = raw(k[next + i], PRIOR_BITS);
                spec.prior[j][*kk] = v;
                saturated |= sat;
            }
            next += observed_joints.len();
        }
        if load {
            for (i, a) in MAP_ACTUATORS.iter().enumerate() {
                let (v, sat) = raw(k[next + i], 48);
                spec.load_gains[j][*a] = v;
                saturated |= sat;
            }
            let (v, sat) = raw(k[next + MAP_ACTUATORS.len()], LOAD_BIAS_BITS);
            spec.load_bias[j] = v;
            saturated |= sat;
        }
    }
    (spec, saturated)
}

/// Fits every window of the map from `rows` (of `runs` replays, run index
/// below `run_count`): first the rest window, then each run's start
/// deviation as the controller will measure it (the rest window at the
/// run's start tick), then every moving window with the start deviations
/// as further regressors (the prior: where a run started largely sets how
/// it drifts, and the rest window measures it to a few mrad).
pub fn fit_map(
    rows: &[Row],
    windows: usize,
    runs: usize,
    run_count: usize,
    prior: bool,
    load: bool,
    joints: u8,
) -> (Vec<WindowSpec>, MapFitReport) {
    let mut report = MapFitReport {
        runs,
        rows: rows.len(),
        windows,
        prior,
        ..MapFitReport::default()
    };
    let mut by_window: Vec<Vec<&Row>> = vec![Vec::new(); windows.max(1)];
    for r in rows {
        if let Some(w) = by_window.get_mut(r.window) {
            w.push(r);
        }
    }
    let mut specs = Vec::with_capacity(windows.max(1));
    let (rest, sat) = fit_window(&by_window[0], None, load, joints, runs);
    report.saturated_windows += usize::from(sat);
    let mut starts = vec![[0.0f64; 4]; run_count];
    for r in rows.iter().filter(|r| r.start) {
        if let Some(s) = starts.get_mut(r.run) {
            for j in observed(joints) {
                s[j] = JointPos::from_f64(evaluate(&rest, j, &r.x, &[0.0; 4], r.dm)).to_f64();
            }
        }
    }
    specs.push(rest);
    for w in by_window.iter().skip(1) {
        let (spec, sat) = fit_window(w, prior.then_some(&starts[..]), load, joints, runs);
        report.saturated_windows += usize::from(sat);
        specs.push(spec);
    }
    let mut sq = [0.0; 4];
    let (mut moving_sq, mut deviation_sq, mut moving_n) = ([0.0; 4], [0.0; 4], 0usize);
    for r in rows {
        let Some(spec) = specs.get(r.window) else {
            continue;
        };
        let start = starts.get(r.run).copied().unwrap_or_default();
        for j in observed(joints) {
            let e = evaluate(spec, j, &r.x, &start, r.dm) - r.y[j];
            sq[j] += e * e;
            report.max[j] = report.max[j].max(e.abs());
            if r.window == 0 {
                report.rest_max[j] = report.rest_max[j].max(e.abs());
            } else {
                moving_sq[j] += e * e;
                deviation_sq[j] += r.y[j] * r.y[j];
            }
        }
        moving_n += usize::from(r.window != 0);
    }
    if moving_n > 0 {
        report.moving_rms = moving_sq.map(|v| (v / moving_n as f64).sqrt());
        report.moving_deviation_rms = deviation_sq.map(|v| (v / moving_n as f64).sqrt());
    }
    if !rows.is_empty() {
        report.rms = sq.map(|v| (v / rows.len() as f64).sqrt());
    }
    (specs, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ridge_fit_recovers_a_plane() {
        // y = 0.01 + 2e-7·x1 − 1e-7·x2 + 5e-8·x3, x spread over ±1 MPa
        let x: Vec<Vec<f64>> = (0..200)
            .map(|i| {
                let f = i as f64;
                vec![
                    1e6 * (0.37 * f).sin(),
                    8e5 * (0.11 * f).cos(),
                    5e5 * (0.23 * f + 1.0).sin(),
                ]
            })
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|r| 0.01 + 2e-7 * r[0] - 1e-7 * r[1] + 5e-8 * r[2])
            .collect();
        let (b, k) = ridge_fit(&x, &y, &[1.0; 3]);
        assert!((b - 0.01).abs() < 1e-4, "{b}");
        for (got, want) in k.iter().zip([2e-7, -1e-7, 5e-8]) {
            assert!((got - want).abs() < 0.01 * want.abs(), "{got} vs {want}");
        }
    }

    /// The band runs: four at the booms' corners of the box at the heaviest
    /// tip mass (each sign pattern once), the rest within the box at tip
    /// masses from the lightest to the heaviest, evenly.
    #[test]
    fn band_runs_cover_the_booms_corners_at_the_heaviest_tip_mass() {
        let runs: Vec<_> = (0..BAND_RUNS)
            .map(|k| band_run(k, 0x5EED + k as u64, 0.02, OPEN_LOOP_CORNER))
            .collect();
        let mut patterns: Vec<_> = runs[..CORNER_RUNS]
            .iter()
            .map(|(start, fraction)| {
                assert_eq!(*fraction, 1.0);
                assert_eq!((start[1].abs(), start[2].abs()), (0.02, 0.02));
                (start[1] > 0.0, start[2] > 0.0)
            })
            .collect();
        patterns.sort();
        patterns.dedup();
        assert_eq!(patterns.len(), 4);
        let fractions: Vec<f64> = runs[CORNER_RUNS..].iter().map(|r| r.1).collect();
        assert_eq!((fractions[0], *fractions.last().unwrap()), (0.0, 1.0));
        assert!(fractions.windows(2).all(|w| w[1] > w[0]));
        for (start, _) in &runs {
            assert!(start.iter().all(|q| q.abs() <= 0.02));
        }
        // a trim table's: the same runs, the booms at half the box
        let trim: Vec<_> = (0..BAND_RUNS)
            .map(|k| band_run(k, 0x5EED + k as u64, 0.02, TRIM_CORNER))
            .collect();
        for (t, r) in trim.iter().zip(&runs).take(CORNER_RUNS) {
            assert_eq!((t.0[1], t.0[2]), (r.0[1] * 0.5, r.0[2] * 0.5));
            assert_eq!(t.1, 1.0);
        }
        assert_eq!(trim[CORNER_RUNS..], runs[CORNER_RUNS..]);
    }
}
