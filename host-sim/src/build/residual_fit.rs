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
//! - [`limit_q8`]: from each (other) validation run's largest smoothed d²
//!   ([`run_maxima_q16`], computed by the core's own `Residual` on the
//!   encoded model), the level a healthy run passes with odds of
//!   [`FALSE_STOP_ODDS`] under a log-normal fit of those maxima.

use crane_core::encode::ResidualWindow;
use crane_core::residual::Residual;
use crane_core::{MotionTable, Pascal, State};
use nalgebra::{DMatrix, Matrix3};

use crate::build::sessions::{interpolated, SessionTick};

/// Smallest standard deviation of a window's residual per actuator \[Pa\]:
/// 1 kPa, a fifth of the filtered ΔP's noise (2 × 20 kPa per chamber
/// through the filter ≈ 5 kPa), so that a window whose runs all agree
/// (the rest window, where x = x(0)) does not whiten by a huge factor.
pub const RESIDUAL_FLOOR_PA: f64 = 1.0e3;

/// The odds that a healthy run's largest smoothed d² passes the limit,
/// under the log-normal fit [`limit_q8`] makes: 10⁻⁴ per run (about one
/// false stop in 100 working days of 100 cycles of one motion). The
/// logarithms of the runs' maxima are close to normal: on 1,000 held-out
/// working-day runs per motion on three cranes (lab, fleet:1, fleet:9, each
/// with its own library) their 99.9th percentile is within 10% of the
/// normal fit's. The tail is a little heavier than the fit's (the
/// fleet:1 circle's largest of 1,000 is where the fit puts 10⁻⁵), so the
/// true odds are somewhat higher; a higher limit costs weak-valve stops
/// (README "Weak valves").
pub const FALSE_STOP_ODDS: f64 = 1.0e-4;

/// The standard normal's quantile at 1 − [`FALSE_STOP_ODDS`]
/// (`scipy.stats.norm.ppf(1 - 1e-4)`, Python's
/// `statistics.NormalDist().inv_cdf(1 - 1e-4)`).
const FALSE_STOP_QUANTILE: f64 = 3.719_016_485_455_68;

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

/// The table's limit (d̄² ×2⁸) for healthy runs whose largest smoothed d²
/// are `maxima_q16` ([`run_maxima_q16`]): exp(μ + z·σ) of their
/// logarithms' mean μ and standard deviation σ, z the normal quantile at
/// [`FALSE_STOP_ODDS`]; never below the largest of them (no run the limit
/// was taken on is stopped), at least 1, at most the format's u16. Runs
/// that never ran (0) are left out; with fewer than two runs left the
/// limit is 0, the rule off (too little is known to judge).
pub fn limit_q8(maxima_q16: &[i64]) -> u16 {
    let logs: Vec<f64> = maxima_q16
        .iter()
        .filter(|&&m| m > 0)
        .map(|&m| (m as f64 / 65536.0).ln())
        .collect();
    if logs.len() < 2 {
        return 0;
    }
    let n = logs.len() as f64;
    let mean = logs.iter().sum::<f64>() / n;
    let sd = (logs.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let largest = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let limit = (mean + FALSE_STOP_QUANTILE * sd).max(largest).exp() * 256.0;
    // rounded up, less the exp∘ln round trip's last-bit noise (a run at
    // exactly 10 gives 2560, not 2561)
    (limit * (1.0 - 1.0e-12))
        .ceil()
        .clamp(1.0, f64::from(u16::MAX)) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    /// d̄² = `v` in Q16.
    fn q16(v: f64) -> i64 {
        (v * 65536.0).round() as i64
    }

    #[test]
    fn the_limit_is_the_log_normal_quantile_of_the_run_maxima() {
        // ln d̄² = 0 and 0.2: μ = 0.1, σ = √0.02 = 0.141421; exp(0.1 +
        // 3.719016 × 0.141421) = exp(0.625948) = 1.869968, × 2⁸ = 478.7
        assert_eq!(limit_q8(&[q16(1.0), q16(0.2f64.exp())]), 479);
        // equal maxima: σ = 0, the limit is that maximum (10 × 2⁸)
        assert_eq!(limit_q8(&[q16(10.0); 5]), 2560);
        // runs that never ran are left out
        assert_eq!(limit_q8(&[q16(10.0), 0, q16(10.0), 0]), 2560);
    }

    #[test]
    fn the_limit_is_never_below_a_run_it_was_taken_on_and_fits_the_format() {
        // one run far above the others still passes
        let mut maxima = vec![q16(1.0); 200];
        maxima.push(q16(60.0));
        assert!(i64::from(limit_q8(&maxima)) * 256 >= q16(60.0));
        // a spread the format cannot hold saturates at its largest
        assert_eq!(limit_q8(&[q16(1.0), q16(1.0e4)]), u16::MAX);
    }

    #[test]
    fn too_few_runs_turn_the_rule_off() {
        assert_eq!(limit_q8(&[]), 0);
        assert_eq!(limit_q8(&[q16(5.0)]), 0);
        assert_eq!(limit_q8(&[0, 0, q16(5.0)]), 0);
    }
}
