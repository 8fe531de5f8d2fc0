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
//! - [`limit_q8`]: the largest smoothed d² the (other) validation runs show,
//!   computed by the core's own `Residual` on the encoded model, times
//!   [`LIMIT_FACTOR`].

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

/// The limit is this many times the largest smoothed d² of the validation
/// runs: 2. Measured on the library's four motions on the lab crane
/// (200 held-out healthy runs each across the envelope, against 80 fit
/// runs): the held-out maximum was 1.38–1.60 times the fit runs' own, and
/// at twice it no held-out run was stopped while 743–790 of 800 weak-valve
/// runs per motion were stopped before the tip was 0.15 m off (519–673 by
/// the other rules alone).
pub const LIMIT_FACTOR: f64 = 2.0;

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

/// The largest smoothed d² (Q16) `table`'s residual model gives the runs
/// `runs` ([`map_inputs`] of each), computed with the controller's own
/// `Residual`.
pub fn largest_mean_q16(table: &MotionTable<'_>, runs: &[RunInputs]) -> i64 {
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
        .max()
        .unwrap_or(0)
}

/// The table's limit (d̄² ×2⁸) for runs whose largest smoothed d² is
/// `largest_q16`: [`LIMIT_FACTOR`] times it, at least 1, at most the
/// format's u16.
pub fn limit_q8(largest_q16: i64) -> u16 {
    let limit = LIMIT_FACTOR * largest_q16 as f64 / 256.0;
    limit.ceil().clamp(1.0, f64::from(u16::MAX)) as u16
}
