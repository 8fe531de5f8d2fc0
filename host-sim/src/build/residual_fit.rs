//! The pressure-residual rule's model and limit (`crane_core::residual`,
//! core/FORMAT.md "Supervision: the pressure residual"), from healthy runs
//! of the finished table across the crane's envelope.
//!
//! - [`map_inputs`]: the map's inputs x = ΔP_f − ΔP_nom (load points and
//!   oil offsets blended as the controller blends them at the run's tip
//!   mass and oil temperature at rest, clamped to each window's band) of
//!   every running tick of a session, from what a session records (the
//!   filtered ΔP, the tip mass estimated at rest, the oil transmitter's
//!   counts): a mirror of the controller's arithmetic in f64, within a few
//!   pascals of it.
//! - [`fit`]: per window, least squares x ≈ G·x(0) + c + h·δm + k·δT over
//!   the runs' ticks in it (x(0): each run's first running tick; δm, δT
//!   its tip mass and oil temperature at rest above the table's first load
//!   and oil points), and the whitening
//!   U of what that leaves (UᵀU the inverse of its covariance, floored at
//!   [`RESIDUAL_FLOOR_PA`]² per actuator).
//! - [`limit`]: from each (other) validation run's largest smoothed d²
//!   ([`run_maxima_q16`], computed by the core's own `Residual` on the
//!   encoded model) and its conditions, the level a healthy run at given
//!   conditions passes with odds of [`FALSE_STOP_ODDS`], the logarithms
//!   of the maxima fitted as a plane over the tip mass and the oil
//!   temperature: the table's limit at the first load and oil point and
//!   its slopes (`crane_core::residual::LimitPlane`).

use crane_core::encode::ResidualWindow;
use crane_core::residual::{LimitPlane, Residual};
use crane_core::{MotionTable, Pascal, State};
use nalgebra::{DMatrix, Matrix3};

use crate::build::sessions::{interpolated, SessionTick};

/// Smallest standard deviation of a window's residual per actuator \[Pa\]:
/// 1 kPa, a fifth of the filtered ΔP's noise (2 × 20 kPa per chamber
/// through the filter ≈ 5 kPa), so that a window whose runs all agree
/// (the rest window, where x = x(0)) does not whiten by a huge factor.
pub const RESIDUAL_FLOOR_PA: f64 = 1.0e3;

/// The odds that a healthy run's largest smoothed d² passes its limit,
/// under the fit [`limit`] makes: 10⁻⁵ per run. Why that low: the issue's
/// targets count thousands of healthy runs with none stopped (1,000 per
/// motion on each crane, 100 per campaign condition), and the tail of the
/// maxima is a little heavier than the fit's (fleet:1's circle showed one
/// run in 3,000 where the fit puts 10⁻⁵). Measured on 1,000 held-out
/// working-day runs per motion on the lab crane, fleet:1 and fleet:9 (each
/// with its own library, `--example residual_limit`): at 10⁻⁴ one healthy
/// run of 12,000 was stopped (that fleet:1 circle run) and every
/// campaign condition was ok; at 10⁻⁵ none was stopped, the largest
/// healthy d̄² at 0.92 of its run's limit, and fleet:1's campaign kept
/// three weak valves stopped 0.150–0.183 m off; the lab's weak valves
/// 784 / 794 / 795 / 749 of 800 against 793 / 797 / 799 / 764.
pub const FALSE_STOP_ODDS: f64 = 1.0e-5;

/// The standard normal's quantile at 1 − [`FALSE_STOP_ODDS`]
/// (`scipy.stats.norm.ppf(1 - 1e-5)`, Python's
/// `statistics.NormalDist().inv_cdf(1 - 1e-5)`).
const FALSE_STOP_QUANTILE: f64 = 4.264_890_793_922_825;

/// One run's map inputs as the controller computed them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunInputs {
    /// δm (Q16 kg) and δT (0.01 °C) of the run, as
    /// `crane_core::residual::Residual::update` takes them.
    pub conditions: [i32; 2],
    /// Every running tick's sample and x per actuator \[Pa\].
    pub ticks: Vec<(u32, [f64; 4])>,
}

/// The map inputs of every running tick of `ticks` (a session of `table`),
/// as the controller computed them; no tick if the session never ran.
pub fn map_inputs(table: &MotionTable<'_>, ticks: &[SessionTick]) -> RunInputs {
    let Some(first) = ticks.iter().position(|t| t.state == State::Running) else {
        return RunInputs::default();
    };
    let h = table.header();
    // the tip mass frozen at start, and the oil temperature read at rest
    // (the last armed tick's reading: the controller's average of a
    // transmitter whose noise is below its resolution)
    let load = ticks[first].load;
    let blend = h.load.blend(load);
    let anchors = h.oil.anchor_blend(blend, h.load.count);
    let oil_counts = ticks[..first]
        .iter()
        .rev()
        .find(|t| t.state == State::Armed)
        .map_or(ticks[first].oil_counts, |t| t.oil_counts);
    let temperature = h.oil.sensor.to_celsius_q16(i64::from(oil_counts) << 16);
    let oil_blend = h.oil.blend(temperature);
    let reads_oil = h.oil.reads_temperature();
    let conditions = [
        load.raw().saturating_sub(h.load.points[0].raw()),
        if reads_oil {
            temperature.raw().saturating_sub(h.oil.points[0].raw())
        } else {
            0
        },
    ];
    let limit = f64::from(crane_core::table::MAX_DOMAIN_PA);
    let expected_row = |r: u32| -> [f64; 4] {
        let dp = table.nominal_dp_row_blended(blend, r);
        let offset = if reads_oil {
            table.oil_dp_offset_row_blended(anchors, oil_blend, r)
        } else {
            [Pascal::from_raw(0); 4]
        };
        std::array::from_fn(|a| {
            (f64::from(dp[a].raw()) + f64::from(offset[a].raw())).clamp(-limit, limit)
        })
    };
    let layout = table.window_layout();
    let ticks = ticks[first..]
        .iter()
        .filter(|t| t.state == State::Running)
        .filter_map(|t| {
            let s = t.sample?;
            let expected = interpolated(table, s, expected_row);
            let window = table.window_bytes(table.window_index(s));
            let word = |at: usize| {
                window
                    .get(at..at + 4)
                    .and_then(|b| <[u8; 4]>::try_from(b).ok())
                    .map_or(0.0, |b| f64::from(i32::from_le_bytes(b)))
            };
            let x = std::array::from_fn(|a| {
                let (lo, hi) = (
                    word(layout.domain_low() + 4 * a),
                    word(layout.domain_high() + 4 * a),
                );
                (f64::from(t.filtered_dp[a]) - expected[a]).clamp(lo, hi.max(lo))
            });
            Some((s, x))
        })
        .collect();
    RunInputs { conditions, ticks }
}

/// The residual model of each of `table`'s windows from healthy runs'
/// map inputs `runs` (one entry per run, [`map_inputs`]); a window no
/// run reached, and every window of a map on other than three actuators
/// (the baker's layout is three), gets zeros (it judges nothing).
pub fn fit(table: &MotionTable<'_>, runs: &[RunInputs]) -> Vec<ResidualWindow> {
    let windows = usize::from(table.header().estimator_count);
    let columns: Vec<usize> = table
        .window_layout()
        .column_actuators()
        .iter()
        .map(|a| usize::from(*a))
        .collect();
    let c = columns.len();
    // per window: the regressors (x(0) of the run, δm [kg], δT [0.01 °C])
    // and x of every tick
    let mut by_window: Vec<Vec<Row>> = vec![Vec::new(); windows];
    for run in runs {
        let Some(&(_, start)) = run.ticks.first() else {
            continue;
        };
        let [dm, dt] = run.conditions.map(f64::from);
        for &(s, x) in &run.ticks {
            if let Some(w) = by_window.get_mut(table.window_index(s) as usize) {
                w.push(Row {
                    start,
                    dm_kg: dm / 65536.0,
                    dt,
                    x,
                });
            }
        }
    }
    if c != 3 {
        return vec![ResidualWindow::default(); windows];
    }
    by_window
        .iter()
        .map(|rows| fit_window(rows, &columns).unwrap_or_default())
        .collect()
}

/// One tick of a run in a window: its regressors and its inputs.
#[derive(Debug, Clone, Copy)]
struct Row {
    /// x(0) of the run \[Pa\].
    start: [f64; 4],
    /// δm \[kg\].
    dm_kg: f64,
    /// δT \[0.01 °C\].
    dt: f64,
    /// x \[Pa\].
    x: [f64; 4],
}

/// One window's model from its rows over the map actuators `columns` (3:
/// the baker's layout); `None` with too few rows to fit.
fn fit_window(rows: &[Row], columns: &[usize]) -> Option<ResidualWindow> {
    let c = columns.len();
    // regressors: x(0) over the columns, δm, δT and 1
    let m = c + 3;
    if c != 3 || rows.len() < 4 * m {
        return None;
    }
    let n = rows.len();
    let regressor = |r: &Row, k: usize| match k {
        k if k < c => r.start[columns[k]],
        k if k == c => r.dm_kg,
        k if k == c + 1 => r.dt,
        _ => 1.0,
    };
    let a = DMatrix::from_fn(n, m, |r, k| regressor(&rows[r], k));
    let y = DMatrix::from_fn(n, c, |r, k| rows[r].x[columns[k]]);
    // scaled normal equations with a tiny ridge (the start inputs of a
    // window whose runs all started alike are nearly collinear)
    let scale: Vec<f64> = (0..m)
        .map(|k| {
            (a.column(k).iter().map(|v| v * v).sum::<f64>() / n as f64)
                .sqrt()
                .max(1.0)
        })
        .collect();
    let a_s = DMatrix::from_fn(n, m, |r, k| a[(r, k)] / scale[k]);
    let lhs = a_s.transpose() * &a_s + DMatrix::identity(m, m) * (1e-6 * n as f64);
    let beta = lhs.cholesky()?.solve(&(a_s.transpose() * &y));
    let coef = DMatrix::from_fn(m, c, |k, i| beta[(k, i)] / scale[k]);
    let residual = &y - &a * &coef;
    let mut cov = Matrix3::<f64>::zeros();
    for r in 0..n {
        for i in 0..3 {
            for j in 0..3 {
                cov[(i, j)] += residual[(r, i)] * residual[(r, j)] / n as f64;
            }
        }
    }
    cov += Matrix3::identity() * RESIDUAL_FLOOR_PA * RESIDUAL_FLOOR_PA;
    let inverse = cov.try_inverse()?;
    // U = Lᵀ with L Lᵀ = C⁻¹: UᵀU = L Lᵀ = C⁻¹
    let u = inverse.cholesky()?.l().transpose();
    let clamp = |v: f64| v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    let mut w = ResidualWindow::default();
    for (i, &ai) in columns.iter().enumerate() {
        for (k, &ak) in columns.iter().enumerate() {
            // G_ab: actuator a's x per the start's x_b (coef row b, column a)
            w.carry[ai][ak] = clamp(coef[(k, i)] * 65536.0);
            w.whiten[ai][ak] = clamp(u[(i, k)] * 4_294_967_296.0);
        }
        w.load[ai] = clamp(coef[(c, i)] * 256.0);
        w.oil[ai] = clamp(coef[(c + 1, i)] * 65536.0);
        w.offset[ai] = Pascal::from_raw(clamp(coef[(c + 2, i)]));
    }
    Some(w)
}

/// Each run's largest smoothed d² (Q16) under `table`'s residual model
/// (`runs`: [`map_inputs`] of each), computed with the controller's own
/// `Residual`; 0 for a run that never ran.
pub fn run_maxima_q16(table: &MotionTable<'_>, runs: &[RunInputs]) -> Vec<i64> {
    let columns = table.window_layout().column_actuators();
    runs.iter()
        .map(|run| {
            let mut r = Residual::starting(run.conditions);
            run.ticks
                .iter()
                .map(|&(s, x)| {
                    let w = table.window_index(s);
                    let x = x.map(|v| v.round() as i32);
                    r.update(table.residual_bytes(w), w, columns, &x)
                })
                .max()
                .unwrap_or(0)
        })
        .collect()
}

/// The table's limit for healthy runs whose largest smoothed d² are
/// `maxima_q16` ([`run_maxima_q16`]) at conditions `conditions` (each
/// run's δm and δT, as [`RunInputs::conditions`]) over the table's
/// `spans` (`crane_core::residual::condition_spans`): the limit at the
/// first load and oil point (d̄² ×2⁸) and its slopes
/// (`crane_core::residual::LimitPlane`).
///
/// The logarithms of the maxima are fitted by least squares as
/// α + β_m·f_m + β_T·f_T (f the conditions' fractions of their spans; a
/// condition without a span, or that the runs do not vary, left out), and
/// the limit at a run's conditions is exp(α + β_m·f_m + β_T·f_T + z·σ), σ
/// the fit's residual standard deviation and z the normal quantile at
/// [`FALSE_STOP_ODDS`]: the level a healthy run at those conditions passes
/// with those odds if the logarithms are normal about the plane. The
/// table holds it as a plane through its value at the first points and
/// at the ends of each span, raised to lie above it everywhere in the
/// envelope and above every run it was taken on; at least 1, at most the
/// format's u16. Runs that never ran (0) are left out; with fewer than
/// two left the limit is 0, the rule off (too little is known to judge).
pub fn limit(maxima_q16: &[i64], conditions: &[[i32; 2]], spans: [i32; 2]) -> (u16, [i8; 2]) {
    let fraction = |d: i32, span: i32| {
        if span > 0 {
            (f64::from(d) / f64::from(span)).clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    let runs: Vec<(f64, [f64; 2], [i32; 2])> = maxima_q16
        .iter()
        .zip(conditions)
        .filter(|(&m, _)| m > 0)
        .map(|(&m, c)| {
            (
                (m as f64 / 65536.0).ln(),
                [fraction(c[0], spans[0]), fraction(c[1], spans[1])],
                *c,
            )
        })
        .collect();
    if runs.len() < 2 {
        return (0, [0, 0]);
    }
    // the conditions the runs vary, as long as the fit keeps a residual
    let varies = |k: usize| {
        let (lo, hi) = runs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| {
                (l.min(r.1[k]), h.max(r.1[k]))
            });
        hi - lo > 0.1
    };
    let mut used: Vec<usize> = (0..2).filter(|&k| varies(k)).collect();
    used.truncate(runs.len().saturating_sub(2));
    let p = 1 + used.len();
    let a = DMatrix::from_fn(runs.len(), p, |r, c| {
        if c == 0 {
            1.0
        } else {
            runs[r].1[used[c - 1]]
        }
    });
    let y = DMatrix::from_fn(runs.len(), 1, |r, _| runs[r].0);
    let Ok(beta) = a.clone().svd(true, true).solve(&y, 1e-12) else {
        return (0, [0, 0]);
    };
    let residual = &y - &a * &beta;
    let sigma = (residual.iter().map(|e| e * e).sum::<f64>() / (runs.len() - p) as f64).sqrt();
    let mut coef = [0.0f64; 2];
    for (c, &k) in used.iter().enumerate() {
        coef[k] = beta[c + 1];
    }
    let level = |f: [f64; 2]| {
        (beta[0] + coef[0] * f[0] + coef[1] * f[1] + FALSE_STOP_QUANTILE * sigma).exp()
    };
    // the plane through the first points and the ends of each span, its
    // value at every corner of the envelope kept above a quarter of the
    // first points' (a linear factor is smallest at a corner), so that it
    // is the core's factor everywhere (the core floors it at 0 only)
    let base = level([0.0, 0.0]);
    let [mut sa, mut sb] = [level([1.0, 0.0]), level([0.0, 1.0])]
        .map(|l| (128.0 * (l / base - 1.0)).round().clamp(-96.0, 127.0));
    let falling = sa.min(0.0) + sb.min(0.0);
    if falling < -96.0 {
        let shrink = -96.0 / falling;
        [sa, sb] = [sa, sb].map(|v| if v < 0.0 { (v * shrink).ceil() } else { v });
    }
    let slopes = [sa as i8, sb as i8];
    let factor = |f: [f64; 2]| 1.0 + sa * f[0] / 128.0 + sb * f[1] / 128.0;
    // raised to lie above the level over the envelope (a grid of 11 × 11)
    // and above every run it was taken on
    let grid =
        (0..=10).flat_map(|i| (0..=10).map(move |j| [f64::from(i) / 10.0, f64::from(j) / 10.0]));
    let needed = grid
        .map(|f| level(f) / factor(f))
        .chain(runs.iter().map(|r| r.0.exp() / factor(r.1)))
        .fold(0.0f64, f64::max);
    let mut base_q8 = (needed * 256.0 * (1.0 - 1.0e-12))
        .ceil()
        .clamp(1.0, f64::from(u16::MAX)) as u16;
    // the core's own fixed point: every run below the limit at its conditions
    while base_q8 < u16::MAX
        && runs.iter().any(|r| {
            let limit = LimitPlane::new(base_q8, slopes, spans).at(r.2);
            (r.0.exp() * 65536.0).round() as i64 > i64::from(limit) << 8
        })
    {
        base_q8 = base_q8.saturating_add(1);
    }
    (base_q8, slopes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The core's limit of `base` and `slopes` at `c` over [`SPANS`].
    fn run_limit_q8(base: u16, slopes: [i8; 2], c: [i32; 2], spans: [i32; 2]) -> u32 {
        LimitPlane::new(base, slopes, spans).at(c)
    }

    /// d̄² = `v` in Q16.
    fn q16(v: f64) -> i64 {
        (v * 65536.0).round() as i64
    }

    /// Spans of 100 kg (Q16) and 50 °C (0.01 °C).
    const SPANS: [i32; 2] = [100 << 16, 5000];

    /// Conditions at fractions `fm`, `ft` of the spans.
    fn at(fm: f64, ft: f64) -> [i32; 2] {
        [
            (fm * f64::from(SPANS[0])) as i32,
            (ft * f64::from(SPANS[1])) as i32,
        ]
    }

    #[test]
    fn equal_maxima_give_that_limit_everywhere() {
        // σ = 0 and no trend: exp(ln 10) = 10 at every condition
        let conditions = [
            at(0.0, 0.0),
            at(1.0, 0.0),
            at(0.0, 1.0),
            at(0.5, 0.5),
            at(1.0, 1.0),
        ];
        let (base, slopes) = limit(&[q16(10.0); 5], &conditions, SPANS);
        assert_eq!((base, slopes), (2560, [0, 0]));
        // the same without spans (one load point, no oil transmitter)
        assert_eq!(limit(&[q16(10.0); 5], &conditions, [0, 0]), (2560, [0, 0]));
    }

    #[test]
    fn a_trend_with_the_load_becomes_the_slope() {
        // noise-free: d̄² = 10·1.5^fm, ln-linear in the load, none in the oil
        let conditions = [
            at(0.0, 0.0),
            at(0.5, 1.0),
            at(1.0, 0.0),
            at(0.0, 1.0),
            at(1.0, 1.0),
        ];
        let maxima: Vec<i64> = conditions
            .iter()
            .map(|c| q16(10.0 * 1.5f64.powf(f64::from(c[0]) / f64::from(SPANS[0]))))
            .collect();
        let (base, slopes) = limit(&maxima, &conditions, SPANS);
        // 10 at the first points, 15 at the heaviest: +64/128; the plane
        // raised above 10·√1.5 = 12.25 at mid-span (the chord gives 12.5:
        // nothing to raise)
        // (within 2 of 2⁸ per d̄²: the maxima's Q16 rounding leaves the fit
        // a residual of a few 10⁻⁶, and z·σ of it)
        assert_eq!(slopes, [64, 0]);
        assert!((2560..=2562).contains(&base), "{base}");
        assert!((3840..=3843).contains(&run_limit_q8(base, slopes, at(1.0, 0.0), SPANS)));
    }

    #[test]
    fn no_run_the_limit_was_taken_on_passes_it() {
        // one run far above the rest of its corner
        let mut maxima = vec![q16(5.0); 40];
        let mut conditions: Vec<[i32; 2]> = (0..40)
            .map(|k| at(f64::from(k % 5) / 4.0, f64::from(k % 3) / 2.0))
            .collect();
        maxima.push(q16(60.0));
        conditions.push(at(0.3, 0.7));
        let (base, slopes) = limit(&maxima, &conditions, SPANS);
        for (m, c) in maxima.iter().zip(&conditions) {
            assert!(*m <= i64::from(run_limit_q8(base, slopes, *c, SPANS)) << 8);
        }
        // a spread the format cannot hold saturates at its largest
        assert_eq!(
            limit(&[q16(1.0), q16(1.0e4)], &[at(0.0, 0.0); 2], SPANS).0,
            u16::MAX
        );
    }

    #[test]
    fn the_plane_never_falls_below_a_quarter_of_its_base() {
        // maxima falling tenfold with both the load and the oil: each end
        // alone would ask for −96, both together for −192
        let conditions = [
            at(0.0, 0.0),
            at(1.0, 0.0),
            at(0.0, 1.0),
            at(1.0, 1.0),
            at(0.5, 0.5),
        ];
        let maxima: Vec<i64> = conditions
            .iter()
            .map(|c| {
                let f =
                    f64::from(c[0]) / f64::from(SPANS[0]) + f64::from(c[1]) / f64::from(SPANS[1]);
                q16(40.0 * 0.1f64.powf(f))
            })
            .collect();
        let (base, [a, b]) = limit(&maxima, &conditions, SPANS);
        assert!(
            a < 0 && b < 0 && i32::from(a) + i32::from(b) >= -96,
            "{a} {b}"
        );
        let corner = run_limit_q8(base, [a, b], at(1.0, 1.0), SPANS);
        assert!(4 * corner >= u32::from(base) - 3, "{corner} of {base}");
    }

    #[test]
    fn too_few_runs_turn_the_rule_off() {
        assert_eq!(limit(&[], &[], SPANS), (0, [0, 0]));
        assert_eq!(limit(&[q16(5.0)], &[at(0.0, 0.0)], SPANS), (0, [0, 0]));
        assert_eq!(
            limit(&[0, 0, q16(5.0)], &[at(0.0, 0.0); 3], SPANS),
            (0, [0, 0])
        );
    }
}
