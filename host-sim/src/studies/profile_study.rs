//! The profile study of the demo: time-optimal (TOPP-RA) tables against
//! the product's jerk-limited ones with margins and headroom, on the
//! nominal crane, as the bake sees them (closed-loop tracking on the commissioning kit).
//!
//! Two figures per motion, side by side:
//! - **ΔP ripple above 2 Hz**: RMS over the motion of each actuator's
//!   chamber-pressure difference p_A − p_B minus its centred 0.5 s moving
//!   average. A 0.5 s box has its first spectral zero at 2 Hz, so the
//!   residual keeps what is above ~2 Hz (the boom mode at 4.5–5 Hz is
//!   passed almost whole) and drops the slow, load-following part.
//! - **Tracking error**: largest tip distance \[m\] and joint errors between
//!   the tracked crane and the plan, the error the bake records into a table.
//!
//! The same ripple of a replay's running ticks is [`replay_ripple`] (the
//! trim study and its stability test).

use std::fmt::Write as _;

use crane_motions::plan::Plan;

use crate::error::SimError;
use crate::sim::sim_sessions::track;
use crate::studies::study::{Context, Report};

/// Window of the moving average whose residual is the ripple \[s\]: its first
/// spectral zero is at 1 / 0.5 s = 2 Hz.
pub const RIPPLE_WINDOW_S: f64 = 0.5;

/// Figures of one plan tracked on the nominal crane.
#[derive(Debug, Clone, Copy)]
pub struct TrackedFigures {
    /// Motion duration \[s\].
    pub duration_s: f64,
    /// RMS of p_A − p_B above ~2 Hz per actuator \[Pa\].
    pub ripple_pa: [f64; 4],
    /// Largest tip distance to the plan \[m\].
    pub tip_max_m: f64,
    /// Largest joint error per joint [rad, rad, rad, m].
    pub joint_max: [f64; 4],
}

/// RMS of `x` minus its centred moving average over `window` samples
/// (shrunk symmetrically at the ends, so that a linear trend leaves no
/// residual anywhere).
pub fn ripple_rms(x: &[f64], window: usize) -> f64 {
    let n = x.len();
    if n == 0 {
        return 0.0;
    }
    let half = window / 2;
    let mut prefix = vec![0.0; n + 1];
    for (i, v) in x.iter().enumerate() {
        prefix[i + 1] = prefix[i] + v;
    }
    let sum: f64 = (0..n)
        .map(|i| {
            let h = half.min(i).min(n - 1 - i);
            let (lo, hi) = (i - h, i + h + 1);
            let mean = (prefix[hi] - prefix[lo]) / (hi - lo) as f64;
            (x[i] - mean).powi(2)
        })
        .sum();
    (sum / n as f64).sqrt()
}

/// The ΔP ripple above ~2 Hz of `log`'s running ticks per actuator \[Pa\]:
/// RMS of the true p_A − p_B minus its centred 0.5 s moving average
/// ([`ripple_rms`]).
pub fn replay_ripple(log: &crate::replays::replay::ReplayLog) -> [f64; 4] {
    let period = f64::from(log.period_us) * 1e-6;
    let window = (RIPPLE_WINDOW_S / period).round() as usize;
    std::array::from_fn(|j| {
        let dp: Vec<f64> = log
            .ticks
            .iter()
            .filter(|t| t.sample.is_some())
            .map(|t| t.pressures[2 * j] - t.pressures[2 * j + 1])
            .collect();
        ripple_rms(&dp, window)
    })
}

/// Tracks `plan` on the nominal crane as the bake does and measures it.
pub fn tracked_figures(ctx: &Context, plan: &Plan) -> Result<TrackedFigures, SimError> {
    let traj = &plan.trajectory;
    let rec = track(&ctx.nominal, &ctx.nominal, traj, &ctx.settings)?;
    let window = (RIPPLE_WINDOW_S / traj.dt).round() as usize;
    let ripple_pa = std::array::from_fn(|j| {
        let dp: Vec<f64> = rec.states.iter().map(|s| s.pa[j] - s.pb[j]).collect();
        ripple_rms(&dp, window)
    });
    let mut tip_max_m: f64 = 0.0;
    let mut joint_max = [0.0f64; 4];
    for (k, s) in rec.states.iter().enumerate() {
        let tip = plan.spec.crane.forward(&s.q);
        let planned = traj.tip[k];
        let d = ((tip.x - planned[0]).powi(2)
            + (tip.y - planned[1]).powi(2)
            + (tip.z - planned[2]).powi(2))
        .sqrt();
        tip_max_m = tip_max_m.max(d);
        for j in 0..4 {
            joint_max[j] = joint_max[j].max((s.q[j] - traj.q[k][j]).abs());
        }
    }
    Ok(TrackedFigures {
        duration_s: traj.duration(),
        ripple_pa,
        tip_max_m,
        joint_max,
    })
}

/// The study on the circle and the parabola.
pub fn report(ctx: &Context) -> Result<Report, SimError> {
    let mut md = String::from(
        "\n## Profiles: TOPP-RA against jerk-limited with margins and headroom\n\n\
         Nominal crane, the bake's closed-loop tracking (the commissioning kit, fixed-point feed-forward plus PI, booms damped on ΔP). \
         ΔP ripple: RMS of p_A − p_B above ~2 Hz (residual of a centred 0.5 s moving average). \
         TOPP-RA: the time-optimal profile without a jerk limit (`motions/specs/NAME-toppra.toml`: \
         99% of every velocity and acceleration limit, no jerk limit); jerk-limited: the product spec \
         (`crane-motions plan motions/specs/NAME.toml`).\n\n\
         | motion | profile | duration [s] | ΔP ripple q2 / q3 / q4 [MPa] | tip tracking max [mm] | q2 / q3 [mrad] / q4 [mm] max |\n|---|---|---|---|---|---|\n",
    );
    let mut lines = Vec::new();
    for name in ["circle", "parabola"] {
        let reference = ctx.spec(&format!("{name}-toppra"))?;
        let product = ctx.spec(name)?;
        let mut rows = Vec::new();
        for (label, spec) in [("TOPP-RA 99%", reference), ("jerk-limited", product)] {
            let plan = crane_motions::plan::plan_spec(&spec)?;
            let f = tracked_figures(ctx, &plan)?;
            let _ = writeln!(
                md,
                "| {name} | {label} | {:.2} | {:.3} / {:.3} / {:.3} | {:.1} | {:.1} / {:.1} / {:.1} |",
                f.duration_s,
                f.ripple_pa[1] / 1e6,
                f.ripple_pa[2] / 1e6,
                f.ripple_pa[3] / 1e6,
                1e3 * f.tip_max_m,
                1e3 * f.joint_max[1],
                1e3 * f.joint_max[2],
                1e3 * f.joint_max[3]
            );
            rows.push(f);
        }
        let ratio = |j: usize| rows[0].ripple_pa[j] / rows[1].ripple_pa[j].max(1.0);
        lines.push(format!(
            "profiles {name}: ΔP ripple >2 Hz TOPP-RA/jerk-limited q2 {:.1}× q3 {:.1}× q4 {:.1}×; tip tracking {:.1} → {:.1} mm; duration {:.2} → {:.2} s",
            ratio(1),
            ratio(2),
            ratio(3),
            1e3 * rows[0].tip_max_m,
            1e3 * rows[1].tip_max_m,
            rows[0].duration_s,
            rows[1].duration_s
        ));
    }
    Ok(Report {
        markdown: md,
        lines,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow ramp has no ripple; a 5 Hz sine of amplitude A on top of it
    /// has RMS ≈ A/√2 (the 0.5 s average of 2.5 periods keeps a residual of
    /// sinc(2.5) ≈ 0.13 of it).
    #[test]
    fn ripple_passes_the_boom_mode_and_drops_slow_trends() {
        let dt = 0.01;
        let ramp: Vec<f64> = (0..1000).map(|k| 1e6 * k as f64 * dt / 10.0).collect();
        assert!(ripple_rms(&ramp, 50) < 1e3, "{}", ripple_rms(&ramp, 50));
        let a = 1e5;
        let sine: Vec<f64> = ramp
            .iter()
            .enumerate()
            .map(|(k, r)| r + a * (2.0 * std::f64::consts::PI * 5.0 * k as f64 * dt).sin())
            .collect();
        let rms = ripple_rms(&sine, 50);
        assert!((rms / (a / 2f64.sqrt()) - 1.0).abs() < 0.15, "{rms}");
    }
}
