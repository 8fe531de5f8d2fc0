//! Baking a motion (paper Sections V and VI): track the planned trajectory
//! in closed loop on the nominal plant with full state feedback and record
//! the valve commands that achieve it (the nominal input signals) and the
//! chamber pressures; fit the pressure-to-position estimator; encode the
//! `crane-core` table. Baking is deterministic: the nominal plant has no
//! noise, and the same spec gives the same bytes.

use crane_core::encode::{encode, SegmentSpec, TableSpec};
use crane_core::{JointPos, Pascal, SensorCalibration, ValveCommand};
use crane_motions::plan::{plan, Plan};
use crane_motions::spec::MotionSpec;
use crane_motions::telescope::bernstein;
use crane_motions::trajectory::Trajectory;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::error::SimError;
use crate::plant::{Plant, PlantState, DEFAULT_DT};

/// Settings of a bake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeSettings {
    /// Integration step of the nominal plant [s].
    pub dt: f64,
    /// Position gain of the tracking controller [1/s]: commanded velocity =
    /// planned velocity + gain × position error.
    pub position_gain: f64,
    /// Nominal positions are stored every this many samples.
    pub nominal_stride: u16,
    /// Bezier order of the estimator polynomials.
    pub bezier_order: usize,
    /// Start tolerance per joint [rad or m].
    pub start_tolerance: f64,
    /// Floor of the supervisor's deviation limit [rad or m].
    pub min_deviation_limit: f64,
    /// Ticks the deviation may exceed its limit before an abort.
    pub deviation_ticks: u16,
    /// Margin of the allowed ΔP range beyond the nominal motion's [Pa].
    pub dp_margin_pa: f64,
    /// Start the nominal plant moving at the planned initial velocity (to
    /// record a motion that was not re-planned to start from rest).
    pub start_moving: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            dt: DEFAULT_DT,
            position_gain: 5.0,
            nominal_stride: 5,
            bezier_order: 5,
            start_tolerance: 0.05,
            min_deviation_limit: 0.08,
            deviation_ticks: 50,
            dp_margin_pa: 3.0e6,
            start_moving: false,
        }
    }
}

/// What the closed-loop tracking recorded, one entry per controller tick
/// (the state at the start of the tick and the command applied during it).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Recording {
    /// Tick period [s].
    pub period_s: f64,
    /// Plant state at each tick.
    pub states: Vec<PlantState>,
    /// Commands (−1 … 1) applied during each tick.
    pub commands: Vec<[f64; 4]>,
}

/// Estimator fit quality.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    /// Segments: (first sample, end sample, actuator).
    pub segments: Vec<(u32, u32, u8)>,
    /// RMS fit error per joint over the motion [rad, rad, rad, m].
    pub rms: [f64; 4],
    /// Largest fit error per joint.
    pub max: [f64; 4],
}

/// A baked motion.
#[derive(Debug, Clone)]
pub struct Baked {
    /// The plan it came from.
    pub plan: Plan,
    /// The closed-loop recording on the nominal plant.
    pub recording: Recording,
    /// The estimator fit.
    pub fit: FitReport,
    /// Largest tracking error of the closed loop per joint.
    pub tracking_max: [f64; 4],
    /// The encoded table.
    pub table: Vec<u8>,
}

/// Planned velocity at time `t` by linear interpolation of the samples.
fn velocity_at(traj: &Trajectory, t: f64) -> [f64; 4] {
    let x = (t / traj.dt).max(0.0);
    let i = (x.floor() as usize).min(traj.qd.len() - 1);
    let j = (i + 1).min(traj.qd.len() - 1);
    let w = (x - i as f64).clamp(0.0, 1.0);
    std::array::from_fn(|k| (1.0 - w) * traj.qd[i][k] + w * traj.qd[j][k])
}

/// Tracks `traj` on `plant` in closed loop at the trajectory's sample period.
pub fn track(
    plant: &Plant,
    traj: &Trajectory,
    settings: &BakeSettings,
) -> Result<Recording, SimError> {
    let period = traj.dt;
    let mut state = plant.at_rest(traj.q[0], 2e6);
    let lead = 1.0 / (2.0 * std::f64::consts::PI * plant.hydraulics.params.valves.bandwidth_hz);
    if settings.start_moving {
        state.qd = traj.qd[0];
        for j in 0..4 {
            state.spool[j] = plant
                .hydraulics
                .command_for_velocity(j, traj.q[0][j], traj.qd[0][j]);
        }
    }
    let mut rec = Recording {
        period_s: period,
        states: Vec::with_capacity(traj.t.len()),
        commands: Vec::with_capacity(traj.t.len()),
    };
    for k in 0..traj.t.len() {
        let v_ref = velocity_at(traj, traj.t[k] + lead);
        let u: [f64; 4] = std::array::from_fn(|j| {
            let v = v_ref[j] + settings.position_gain * (traj.q[k][j] - state.q[j]);
            plant.hydraulics.command_for_velocity(j, state.q[j], v)
        });
        // the table stores the command as the controller will play it
        let u = u.map(|c| ValveCommand::from_f64(c).to_f64());
        rec.states.push(state);
        rec.commands.push(u);
        plant.advance(&mut state, &u, period, settings.dt)?;
    }
    Ok(rec)
}

/// Turning points of x (indices where a monotonic run ends), ignoring
/// reversals smaller than `hysteresis`.
fn monotonic_runs(x: &[f64], hysteresis: f64) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = 0;
    let mut extreme = 0;
    let mut direction = 0i8;
    for i in 1..x.len() {
        match direction {
            0 => {
                if (x[i] - x[start]).abs() > hysteresis {
                    direction = if x[i] > x[start] { 1 } else { -1 };
                    extreme = i;
                }
            }
            d => {
                let beyond = if d > 0 {
                    x[i] >= x[extreme]
                } else {
                    x[i] <= x[extreme]
                };
                if beyond {
                    extreme = i;
                } else if (x[i] - x[extreme]).abs() > hysteresis {
                    runs.push((start, extreme + 1));
                    start = extreme + 1;
                    extreme = i;
                    direction = -d;
                }
            }
        }
    }
    runs.push((start, x.len()));
    runs.retain(|(a, b)| b > a);
    runs
}

/// Least-squares Bezier fit of y(s) of order n (tiny ridge for conditioning).
fn fit_bezier(s: &[f64], y: &[f64], n: usize) -> Vec<f64> {
    let rows = s.len();
    let a = DMatrix::from_fn(rows, n + 1, |r, c| bernstein(n, s[r])[c]);
    let ata = a.transpose() * &a;
    let ridge = 1e-9 * ata.trace().max(1e-12);
    let lhs = ata + DMatrix::identity(n + 1, n + 1) * ridge;
    let rhs = a.transpose() * DVector::from_column_slice(y);
    match lhs.cholesky() {
        Some(c) => c.solve(&rhs).iter().copied().collect(),
        None => vec![y.iter().sum::<f64>() / rows as f64; n + 1],
    }
}

/// Monotonic windows of actuator `j`'s ΔP (reversals under 2% of its span
/// ignored), at most [`crane_core::table::MAX_SEGMENTS`].
fn windows(dp: &[[f64; 4]], j: usize) -> (Vec<(usize, usize)>, f64) {
    let x: Vec<f64> = dp.iter().map(|d| d[j]).collect();
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let span = hi - lo;
    let mut runs = monotonic_runs(&x, (0.02 * span).max(5e4));
    while runs.len() > crane_core::table::MAX_SEGMENTS {
        // merge the shortest window into its neighbour
        let k = runs
            .iter()
            .enumerate()
            .min_by_key(|(_, (a, b))| b - a)
            .map_or(0, |(k, _)| k);
        if k + 1 < runs.len() {
            runs[k + 1].0 = runs[k].0;
        } else if k > 0 {
            runs[k - 1].1 = runs[k].1;
        }
        runs.remove(k);
    }
    (runs, span)
}

/// Fits every joint over `runs` of actuator `actuator`'s ΔP.
fn fit_windows(
    rec: &Recording,
    dp: &[[f64; 4]],
    actuator: usize,
    runs: &[(usize, usize)],
    order: usize,
) -> (Vec<SegmentSpec>, FitReport) {
    let n = rec.states.len();
    let mut segments = Vec::new();
    let mut sq = [0.0; 4];
    let mut max = [0.0f64; 4];
    let mut report_segments = Vec::new();
    for &(a, b) in runs {
        let x: Vec<f64> = dp[a..b].iter().map(|d| d[actuator]).collect();
        let (mut lo, mut hi) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        if hi - lo < 2e3 {
            lo -= 1e3;
            hi += 1e3;
        }
        let (lo_pa, hi_pa) = (lo.floor() as i32, hi.ceil() as i32);
        let s: Vec<f64> = x
            .iter()
            .map(|v| (v - f64::from(lo_pa)) / f64::from(hi_pa - lo_pa))
            .collect();
        let k = order.min(b - a - 1);
        let mut control_points: [Vec<JointPos>; 4] = Default::default();
        for (j, cp) in control_points.iter_mut().enumerate() {
            let y: Vec<f64> = rec.states[a..b].iter().map(|st| st.q[j]).collect();
            let coeffs: Vec<f64> = fit_bezier(&s, &y, k)
                .iter()
                .map(|c| c.clamp(-60.0, 60.0))
                .collect();
            for (si, yi) in s.iter().zip(&y) {
                let e: f64 = bernstein(k, *si)
                    .iter()
                    .zip(&coeffs)
                    .map(|(bv, c)| bv * c)
                    .sum::<f64>()
                    - yi;
                sq[j] += e * e;
                max[j] = max[j].max(e.abs());
            }
            *cp = coeffs.iter().map(|c| JointPos::from_f64(*c)).collect();
        }
        segments.push(SegmentSpec {
            start: a as u32,
            end: b as u32,
            actuator: actuator as u8,
            dp_low: Pascal(lo_pa),
            dp_high: Pascal(hi_pa),
            control_points,
        });
        report_segments.push((a as u32, b as u32, actuator as u8));
    }
    let rms = sq.map(|v| (v / n as f64).sqrt());
    (
        segments,
        FitReport {
            segments: report_segments,
            rms,
            max,
        },
    )
}

/// Chooses the differential pressure and its monotonic windows, and fits
/// every joint's Bezier polynomial in it by least squares: every actuator
/// whose ΔP varies by at least 0.3 MPa is tried, split into its monotonic
/// windows, and the one with the smallest fit error (largest error per joint
/// relative to the joint's motion range, summed) is kept.
pub fn fit_estimator(rec: &Recording, order: usize) -> (Vec<SegmentSpec>, FitReport) {
    let dp: Vec<[f64; 4]> = rec
        .states
        .iter()
        .map(|s| s.differential_pressures())
        .collect();
    let range: [f64; 4] = std::array::from_fn(|j| {
        let (lo, hi) = rec
            .states
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
                (a.min(s.q[j]), b.max(s.q[j]))
            });
        (hi - lo).max(1e-3)
    });
    let mut best: Option<(f64, (Vec<SegmentSpec>, FitReport))> = None;
    for j in 0..4 {
        let (runs, span) = windows(&dp, j);
        if span < 3e5 {
            continue;
        }
        let fit = fit_windows(rec, &dp, j, &runs, order);
        let score: f64 = (0..4).map(|k| fit.1.max[k] / range[k]).sum();
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, fit));
        }
    }
    match best {
        Some((_, fit)) => fit,
        None => fit_windows(rec, &dp, 1, &[(0, rec.states.len())], order),
    }
}

/// Plans, tracks, fits and encodes `spec` on the nominal `plant`.
pub fn bake(spec: &MotionSpec, plant: &Plant, settings: &BakeSettings) -> Result<Baked, SimError> {
    let plan = plan(spec).map_err(|e| SimError::Plan(format!("{}: {e}", spec.origin)))?;
    if let Some(v) = plan.violations.first() {
        return Err(SimError::Plan(format!(
            "{}: planned motion violates a limit: {v}",
            spec.origin
        )));
    }
    bake_plan(plan, plant, settings)
}

/// Tracks, fits and encodes an existing plan.
pub fn bake_plan(plan: Plan, plant: &Plant, settings: &BakeSettings) -> Result<Baked, SimError> {
    let traj = &plan.trajectory;
    let rec = track(plant, traj, settings)?;
    let mut tracking_max = [0.0f64; 4];
    for (s, q) in rec.states.iter().zip(&traj.q) {
        for j in 0..4 {
            tracking_max[j] = tracking_max[j].max((s.q[j] - q[j]).abs());
        }
    }
    let (segments, fit) = fit_estimator(&rec, settings.bezier_order);
    let stride = settings.nominal_stride.max(1);
    let nominal: Vec<[JointPos; 4]> = traj
        .q
        .iter()
        .step_by(usize::from(stride))
        .map(|q| q.map(JointPos::from_f64))
        .collect();
    let mut dp_lo = [f64::INFINITY; 4];
    let mut dp_hi = [f64::NEG_INFINITY; 4];
    for s in &rec.states {
        for (j, d) in s.differential_pressures().iter().enumerate() {
            dp_lo[j] = dp_lo[j].min(*d);
            dp_hi[j] = dp_hi[j].max(*d);
        }
    }
    let relief = plant.hydraulics.params.supply.relief_pa;
    let dp_allowed = std::array::from_fn(|j| {
        (
            Pascal((dp_lo[j] - settings.dp_margin_pa).max(-relief).floor() as i32),
            Pascal((dp_hi[j] + settings.dp_margin_pa).min(relief).ceil() as i32),
        )
    });
    let max_deviation = std::array::from_fn(|j| {
        JointPos::from_f64(settings.min_deviation_limit.max(3.0 * fit.max[j]))
    });
    let start_tolerance =
        std::array::from_fn(|j| JointPos::from_f64(settings.start_tolerance + fit.max[j]));
    let mut name = plan.spec.name.clone();
    name.truncate(crane_core::table::NAME_LEN);
    let table_spec = TableSpec {
        name,
        table_period_us: (traj.dt * 1e6).round() as u32,
        valve_commands: rec
            .commands
            .iter()
            .map(|u| u.map(ValveCommand::from_f64))
            .collect(),
        nominal_stride: stride,
        nominal,
        initial: traj.q[0].map(JointPos::from_f64),
        start_tolerance,
        max_deviation,
        deviation_ticks: settings.deviation_ticks,
        dp_allowed,
        sensor: SensorCalibration::REFERENCE,
        segments,
    };
    let table =
        encode(&table_spec).map_err(|e| SimError::Invalid(format!("encoding the table: {e}")))?;
    Ok(Baked {
        plan,
        recording: rec,
        fit,
        tracking_max,
        table,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_runs_split_at_reversals_and_ignore_small_wiggles() {
        let x = [0.0, 1.0, 2.0, 1.99, 3.0, 2.0, 1.0, 0.0, 0.5, 1.0];
        assert_eq!(monotonic_runs(&x, 0.1), vec![(0, 5), (5, 8), (8, 10)]);
        assert_eq!(monotonic_runs(&[1.0, 1.0, 1.0], 0.1), vec![(0, 3)]);
    }

    #[test]
    fn bezier_fit_reproduces_a_cubic() {
        let s: Vec<f64> = (0..50).map(|i| i as f64 / 49.0).collect();
        let y: Vec<f64> = s.iter().map(|v| 0.3 - v + 2.0 * v * v * v).collect();
        let c = fit_bezier(&s, &y, 3);
        for (si, yi) in s.iter().zip(&y) {
            let e: f64 = bernstein(3, *si)
                .iter()
                .zip(&c)
                .map(|(b, c)| b * c)
                .sum::<f64>()
                - yi;
            assert!(e.abs() < 1e-6, "{e}");
        }
    }
}
