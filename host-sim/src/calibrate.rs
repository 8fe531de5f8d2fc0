//! Calibration of the pressure-map estimator (estimator kind 2, FORMAT.md)
//! on the crane the table is recorded on, as the paper's lab did with
//! encoders: the table is replayed open loop from seeded perturbed starts,
//! the controller's filtered ΔP and the encoders' true positions are logged,
//! and per time window a ridge least-squares fit gives the map
//! q − q_nom(t) = b_w + K_w·(ΔP_f − ΔP_nom(t)).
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
//!   by [`DOMAIN_MARGIN`] of its span plus [`DOMAIN_MARGIN_PA`].

use crane_core::encode::WindowSpec;
use crane_core::table::MAX_DOMAIN_PA;
use crane_core::{JointPos, MotionTable, Pascal};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::replay::ReplayLog;

/// Actuators whose filtered ΔP enter the map (see the module docs).
pub const MAP_ACTUATORS: [usize; 3] = [1, 2, 3];
/// Joints the map estimates (bit mask): inner boom, outer boom, telescope.
pub const OBSERVED_JOINTS: u8 = 0b1110;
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
/// Widening of a window's domain beyond the calibration range [Pa]: about
/// four times the filtered noise of one ΔP (2 × 20 kPa per chamber through
/// the 1 Hz filter ≈ 5 kPa).
pub const DOMAIN_MARGIN_PA: f64 = 20e3;

/// One calibration row: the window, the filtered-ΔP deviation and the true
/// position deviation.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Window index.
    pub window: usize,
    /// ΔP_f − ΔP_nom per actuator [Pa].
    pub x: [f64; 4],
    /// q − q_nom per joint [rad, m].
    pub y: [f64; 4],
}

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
    /// Windows whose gains had to be saturated to the format's range.
    pub saturated_windows: usize,
}

/// Linear interpolation of the table's rows at `sample` (the controller
/// interpolates the same rows in fixed point).
fn interpolated(table: &MotionTable<'_>, sample: u32, row: impl Fn(u32) -> [f64; 4]) -> [f64; 4] {
    let stride = u32::from(table.header().nominal_stride);
    let (r, within) = (sample / stride, sample % stride);
    let (a, b) = (row(r), row(r + 1));
    let w = f64::from(within) / f64::from(stride);
    std::array::from_fn(|j| (1.0 - w) * a[j] + w * b[j])
}

/// The calibration rows of one replay log of `table` on `plant`. Ticks with
/// a joint in its end stop (the encoders show it past its limit by more
/// than the stop margin) are left out: the pressures there measure the
/// stop's force, not the configuration.
pub fn rows_of(
    table: &MotionTable<'_>,
    log: &ReplayLog,
    start_at: usize,
    plant: &crate::plant::Plant,
) -> Vec<Row> {
    let limits = &plant.chain.crane.limits;
    let margin = plant.hydraulics.params.end_stops.margin;
    let in_stop = |q: &[f64; 4]| {
        (0..4).any(|j| q[j] < limits.q_min[j] - margin || q[j] > limits.q_max[j] + margin)
    };
    let q_nom = |s: u32| interpolated(table, s, |r| table.nominal_row(r).map(JointPos::to_f64));
    let dp_nom = |s: u32| {
        interpolated(table, s, |r| {
            table.nominal_dp_row(r).map(|p| f64::from(p.0))
        })
    };
    let mut rows = Vec::with_capacity(log.ticks.len());
    for (k, t) in log.ticks.iter().enumerate() {
        if in_stop(&t.q) {
            continue;
        }
        let sample = match t.sample {
            Some(s) => s,
            None if t.state == "armed" && k + REST_TICKS_USED >= start_at && k < start_at => 0,
            None => continue,
        };
        let (qn, dn) = (q_nom(sample), dp_nom(sample));
        rows.push(Row {
            window: table.window_index(sample) as usize,
            x: std::array::from_fn(|a| f64::from(t.filtered_dp[a]) - dn[a]),
            y: std::array::from_fn(|j| t.q[j] - qn[j]),
        });
    }
    rows
}

/// Ridge least squares with an intercept: y ≈ b + Σ k_a x_a over the rows,
/// on standardized regressors. Returns (b, k).
fn ridge_fit(x: &[[f64; 3]], y: &[f64]) -> (f64, [f64; 3]) {
    let n = y.len();
    if n == 0 {
        return (0.0, [0.0; 3]);
    }
    let nf = n as f64;
    let mean_y = y.iter().sum::<f64>() / nf;
    let mean_x: [f64; 3] = std::array::from_fn(|a| x.iter().map(|r| r[a]).sum::<f64>() / nf);
    let sd: [f64; 3] = std::array::from_fn(|a| {
        (x.iter().map(|r| (r[a] - mean_x[a]).powi(2)).sum::<f64>() / nf)
            .sqrt()
            .max(1.0) // 1 Pa: below the ADC's resolution, a constant regressor
    });
    let z = DMatrix::from_fn(n, 3, |r, a| (x[r][a] - mean_x[a]) / sd[a]);
    let lhs = z.transpose() * &z + DMatrix::identity(3, 3) * (RIDGE * nf);
    let rhs = z.transpose() * DVector::from_iterator(n, y.iter().map(|v| v - mean_y));
    let beta = lhs
        .cholesky()
        .map_or_else(|| DVector::zeros(3), |c| c.solve(&rhs));
    let k: [f64; 3] = std::array::from_fn(|a| beta[a] / sd[a]);
    let b = mean_y - (0..3).map(|a| k[a] * mean_x[a]).sum::<f64>();
    (b, k)
}

/// Fits every window of the map from `rows` (of `runs` replays).
pub fn fit_map(rows: &[Row], windows: usize, runs: usize) -> (Vec<WindowSpec>, MapFitReport) {
    let mut specs = vec![WindowSpec::default(); windows];
    let mut report = MapFitReport {
        runs,
        rows: rows.len(),
        windows,
        ..MapFitReport::default()
    };
    let mut sq = [0.0; 4];
    for (w, spec) in specs.iter_mut().enumerate() {
        let in_window: Vec<&Row> = rows.iter().filter(|r| r.window == w).collect();
        let x: Vec<[f64; 3]> = in_window
            .iter()
            .map(|r| MAP_ACTUATORS.map(|a| r.x[a]))
            .collect();
        // domain
        for a in 0..4 {
            let (lo, hi) = in_window
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| {
                    (l.min(r.x[a]), h.max(r.x[a]))
                });
            let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
            let m = DOMAIN_MARGIN * (hi - lo) + DOMAIN_MARGIN_PA;
            let limit = f64::from(MAX_DOMAIN_PA);
            spec.domain[a] = (
                Pascal((lo - m).max(-limit).floor() as i32),
                Pascal((hi + m).min(limit).ceil() as i32),
            );
        }
        let mut saturated = false;
        for j in 0..4 {
            if OBSERVED_JOINTS & (1 << j) == 0 {
                continue;
            }
            let y: Vec<f64> = in_window.iter().map(|r| r.y[j]).collect();
            let (b, k) = ridge_fit(&x, &y);
            spec.bias[j] = JointPos::from_f64(b.clamp(-60.0, 60.0));
            for (slot, a) in k.iter().zip(MAP_ACTUATORS) {
                let raw = (slot * 2f64.powi(48)).round();
                saturated |= raw.abs() > f64::from(i32::MAX);
                spec.gains[j][a] = raw.clamp(-f64::from(i32::MAX), f64::from(i32::MAX)) as i32;
            }
            // residuals with the quantized coefficients, inputs clamped to
            // the domain as the controller clamps them
            for r in &in_window {
                let mut e = spec.bias[j].to_f64() - r.y[j];
                for a in MAP_ACTUATORS {
                    let (lo, hi) = spec.domain[a];
                    let xa = r.x[a].clamp(f64::from(lo.0), f64::from(hi.0));
                    e += f64::from(spec.gains[j][a]) * xa / 2f64.powi(48);
                }
                sq[j] += e * e;
                report.max[j] = report.max[j].max(e.abs());
                if w == 0 {
                    report.rest_max[j] = report.rest_max[j].max(e.abs());
                }
            }
        }
        report.saturated_windows += usize::from(saturated);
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
        let x: Vec<[f64; 3]> = (0..200)
            .map(|i| {
                let f = i as f64;
                [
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
        let (b, k) = ridge_fit(&x, &y);
        assert!((b - 0.01).abs() < 1e-4, "{b}");
        for (got, want) in k.iter().zip([2e-7, -1e-7, 5e-8]) {
            assert!((got - want).abs() < 0.01 * want.abs(), "{got} vs {want}");
        }
    }
}
