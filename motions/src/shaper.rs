//! Jerk-limited near-time-optimal profiles: the TOPP-RA profile passed
//! through a moving-average shaper in time, with the limits re-verified on
//! the sampled trajectory.
//!
//! # Method
//!
//! The time-optimal profile θ_b(t) (reachability analysis, [`crate::profile`])
//! is bang-bang: θ̈_b is constant between grid points and jumps at the
//! switches, so joint accelerations step and the joint jerk is unbounded.
//! The shaped motion is the moving average of θ_b over a window T:
//!
//! θ(t) = (1/T) ∫_{t−T}^{t} θ_b(τ) dτ,   t ∈ [0, t_b + T],
//!
//! with θ_b held at its rest values before 0 and after t_b. Then exactly
//! θ̇ = (θ_b(t) − θ_b(t−T))/T, θ̈ = (θ̇_b(t) − θ̇_b(t−T))/T and
//! d³θ/dt³ = (θ̈_b(t) − θ̈_b(t−T))/T: θ̈ is continuous and starts and ends at
//! 0, the path jerk is bounded by the largest θ̈_b jump over T, the path is
//! traversed in the same order (θ is monotone, the geometry is untouched),
//! and on a periodic path the cruise keeps the base's period (the average of
//! a θ_b that advances one revolution per period P advances one per P too).
//! A window T equal to the period of a structural mode is also the classic
//! zero-vibration input shaper for that mode.
//!
//! Joint limits are in joint space, where q̇ = Φ'θ̇, q̈ = Φ'θ̈ + Φ''θ̇² and
//! q⃛ = Φ'θ⃛ + 3Φ''θ̇θ̈ + Φ'''θ̇³, so the averaging does not bound them
//! exactly. The search therefore samples the shaped motion at the
//! controller period and, while a limit is exceeded by the ratio r, widens
//! T (jerk), or lowers the base's velocity or acceleration fraction, by r;
//! and narrows T while jerk has room. Every iterate is verified; only a
//! verified one is returned.
//!
//! # Optimality gap
//!
//! A jerk-limited motion cannot be faster than the acceleration-limited
//! time-optimal one at the same velocity and acceleration limits, so
//! (t_shaped − t_toppra)/t_toppra, which [`JerkReport`] carries and the plan
//! summary prints, bounds the gap from above. On the product specs it is the
//! window T plus the limit reductions the verification needed (see the
//! README's planner figures).

use crate::crane::JointLimits;
use crate::error::PlanError;
use crate::joint_path::{JointPath, JointPoint};
use crate::profile::{time_optimal_profile, Boundary, PhaseProfile, ToppraSettings};
use crate::timeline::{PathState, Piece, Timeline};
use crate::trajectory::Trajectory;
use crate::JOINTS;

/// A rest-to-rest phase-plane profile averaged over a window in time.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ShapedProfile {
    /// The time-optimal base profile.
    pub profile: PhaseProfile,
    /// Times of its grid points [s], from 0.
    pub times: Vec<f64>,
    /// ∫₀^{t_i} θ_b dt at each grid time [s·θ unit].
    integral: Vec<f64>,
    /// Averaging window T [s].
    pub window_s: f64,
}

/// θ_b, θ̇_b, θ̈_b and ∫θ_b at one time of the base (held at rest outside it).
#[derive(Debug, Clone, Copy)]
struct BaseState {
    theta: f64,
    theta_dot: f64,
    theta_ddot: f64,
    integral: f64,
}

impl ShapedProfile {
    /// Shapes `profile` (which must start and end at rest) with `window_s`.
    pub fn new(profile: PhaseProfile, times: Vec<f64>, window_s: f64) -> ShapedProfile {
        let mut integral = Vec::with_capacity(times.len());
        integral.push(0.0);
        for i in 0..times.len() - 1 {
            let tau = times[i + 1] - times[i];
            let (v, u) = (profile.speed(i), profile.acceleration(i));
            let theta = profile.theta[i];
            integral.push(integral[i] + tau * (theta + tau * (v / 2.0 + tau * u / 6.0)));
        }
        ShapedProfile {
            profile,
            times,
            integral,
            window_s,
        }
    }

    /// Duration of the base [s].
    fn base_duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Duration of the shaped motion: base plus window [s].
    pub fn duration(&self) -> f64 {
        self.base_duration() + self.window_s
    }

    fn base(&self, t: f64) -> BaseState {
        let n = self.times.len();
        let end = self.base_duration();
        if t <= 0.0 {
            let theta = self.profile.theta[0];
            return BaseState {
                theta,
                theta_dot: 0.0,
                theta_ddot: 0.0,
                integral: theta * t,
            };
        }
        if t >= end {
            let theta = self.profile.theta[n - 1];
            return BaseState {
                theta,
                theta_dot: 0.0,
                theta_ddot: 0.0,
                integral: self.integral[n - 1] + theta * (t - end),
            };
        }
        let i = self.times[1..n - 1].partition_point(|&ti| ti <= t);
        let tau = t - self.times[i];
        let (v, u) = (self.profile.speed(i), self.profile.acceleration(i));
        let theta = self.profile.theta[i];
        BaseState {
            theta: theta + v * tau + 0.5 * u * tau * tau,
            theta_dot: v + u * tau,
            theta_ddot: u,
            integral: self.integral[i] + tau * (theta + tau * (v / 2.0 + tau * u / 6.0)),
        }
    }

    /// State `t` seconds into the shaped motion (clamped to it).
    pub fn eval(&self, t: f64) -> PathState {
        let t = t.clamp(0.0, self.duration());
        let w = self.window_s;
        let (now, before) = (self.base(t), self.base(t - w));
        PathState {
            theta: (now.integral - before.integral) / w,
            theta_dot: (now.theta - before.theta) / w,
            theta_ddot: (now.theta_dot - before.theta_dot) / w,
            theta_dddot: (now.theta_ddot - before.theta_ddot) / w,
        }
    }
}

/// Settings of the jerk-limited profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JerkSettings {
    /// Fraction of each Table II velocity limit the motion may use (the rest
    /// is the tracking headroom).
    pub velocity_fraction: f64,
    /// Fraction of each acceleration and jerk limit the motion may use.
    pub limit_fraction: f64,
    /// Trajectory sample period at which the limits are verified [s].
    pub sample_period_s: f64,
}

/// What the search settled on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JerkReport {
    /// Averaging window T [s].
    pub window_s: f64,
    /// Velocity fraction of the base profile after verification.
    pub base_velocity_fraction: f64,
    /// Acceleration fraction of the base profile after verification.
    pub base_acceleration_fraction: f64,
    /// Rest-to-rest duration of TOPP-RA at the requested velocity and
    /// acceleration fractions, no jerk limit: the lower bound [s].
    pub toppra_duration_s: f64,
    /// Duration of the shaped motion [s].
    pub duration_s: f64,
    /// Iterations of the search.
    pub iterations: usize,
}

impl JerkReport {
    /// Upper bound on the optimality gap: duration over the
    /// acceleration-limited time-optimal duration, minus 1.
    pub fn gap(&self) -> f64 {
        self.duration_s / self.toppra_duration_s - 1.0
    }
}

/// Largest use of each kind of limit by a sampled trajectory, as a ratio of
/// the allowed value (1 = at the limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitUse {
    /// max over samples and joints of q̇ / (velocity fraction · Table II).
    pub velocity: f64,
    /// max |q̈| / (fraction · qdd_max).
    pub acceleration: f64,
    /// max |q⃛| / (fraction · qddd_max).
    pub jerk: f64,
}

/// How much of each limit `trajectory` uses.
pub fn limit_use(
    trajectory: &Trajectory,
    limits: &JointLimits,
    settings: &JerkSettings,
) -> LimitUse {
    let mut use_ = LimitUse {
        velocity: 0.0,
        acceleration: 0.0,
        jerk: 0.0,
    };
    let (fv, fa) = (settings.velocity_fraction, settings.limit_fraction);
    for k in 0..trajectory.t.len() {
        for j in 0..JOINTS {
            let qd = trajectory.qd[k][j];
            let v = if qd >= 0.0 {
                qd / (fv * limits.qd_max[j])
            } else {
                qd / (fv * limits.qd_min[j])
            };
            use_.velocity = use_.velocity.max(v);
            use_.acceleration = use_
                .acceleration
                .max(trajectory.qdd[k][j].abs() / (fa * limits.qdd_max[j]));
            use_.jerk = use_
                .jerk
                .max(trajectory.qddd[k][j].abs() / (fa * limits.qddd_max[j]));
        }
    }
    use_
}

/// First window tried [s]: the time the stiffest joint needs to ramp its
/// acceleration from 0 to its limit at its jerk limit (max_j a_j / J_j).
fn initial_window(limits: &JointLimits) -> f64 {
    (0..JOINTS)
        .map(|j| limits.qdd_max[j] / limits.qddd_max[j])
        .fold(0.0, f64::max)
}

/// Iterations of the search before it gives up (each one TOPP-RA run at
/// most and one sampling pass; the product specs settle in 3–6).
const MAX_ITERATIONS: usize = 24;

/// Limit uses within this of 1 count as converged when narrowing T (the
/// search stops narrowing once jerk is within 2% of its limit).
const NARROWING_TOLERANCE: f64 = 0.02;

/// Acceleration fractions (of the requested one) the base is tried at: a
/// gentler base has smaller θ̈ jumps and so needs a narrower window, which
/// can win back more than its longer acceleration phases cost (for a 1-D
/// rest-to-rest move the best base acceleration is √(v·J/2)).
const BASE_ACCELERATION_SCALES: [f64; 3] = [1.0, 0.85, 0.7];

/// The jerk-limited rest-to-rest motion along `points` (the unrolled grid
/// with Φ', Φ''), verified on `joint_path` sampled at the settings' period:
/// the fastest of the searches from each of [`BASE_ACCELERATION_SCALES`].
pub fn jerk_limited_timeline(
    points: &[JointPoint],
    joint_path: &JointPath<'_>,
    settings: JerkSettings,
) -> Result<(Timeline, JerkReport), PlanError> {
    let limits = &joint_path.crane.limits;
    let base = |fv: f64, fa: f64| -> Result<(PhaseProfile, Vec<f64>), PlanError> {
        let profile = time_optimal_profile(
            points,
            limits,
            ToppraSettings {
                acceleration_limits: true,
                velocity_fraction: fv,
                acceleration_fraction: fa,
                start: Boundary::Rest,
                end: Boundary::Rest,
            },
        )?;
        let times = profile.times().ok_or(PlanError::NotControllable {
            theta: points[0].theta,
        })?;
        Ok((profile, times))
    };
    let toppra = base(settings.velocity_fraction, settings.limit_fraction)?;
    let toppra_duration_s = toppra.1.last().copied().unwrap_or(0.0);
    let mut best: Option<(Timeline, JerkReport)> = None;
    let mut iterations = 0;
    for scale in BASE_ACCELERATION_SCALES {
        let (mut fv, mut fa) = (settings.velocity_fraction, scale * settings.limit_fraction);
        let (mut profile, mut times) = if scale == 1.0 {
            toppra.clone()
        } else {
            base(fv, fa)?
        };
        let mut window = initial_window(limits);
        for _ in 0..MAX_ITERATIONS {
            iterations += 1;
            let shaped = ShapedProfile::new(profile.clone(), times.clone(), window);
            let duration_s = shaped.duration();
            let timeline = Timeline {
                pieces: vec![Piece::Shaped(shaped)],
            };
            let trajectory = Trajectory::sample(&timeline, joint_path, settings.sample_period_s)?;
            let used = limit_use(&trajectory, limits, &settings);
            if used.velocity <= 1.0 && used.acceleration <= 1.0 && used.jerk <= 1.0 {
                if best.as_ref().is_none_or(|(_, r)| duration_s < r.duration_s) {
                    best = Some((
                        timeline,
                        JerkReport {
                            window_s: window,
                            base_velocity_fraction: fv,
                            base_acceleration_fraction: fa,
                            toppra_duration_s,
                            duration_s,
                            iterations,
                        },
                    ));
                }
                if used.jerk >= 1.0 - NARROWING_TOLERANCE {
                    break;
                }
                // room left in jerk: narrow the window (jerk grows about as 1/T)
                window *= used.jerk.max(0.5) * (1.0 + 0.25 * NARROWING_TOLERANCE);
                continue;
            }
            if used.jerk > 1.0 {
                window *= used.jerk * (1.0 + 1e-3);
            }
            if used.velocity > 1.0 || used.acceleration > 1.0 {
                if used.velocity > 1.0 {
                    fv /= used.velocity * (1.0 + 1e-4);
                }
                if used.acceleration > 1.0 {
                    fa /= used.acceleration * (1.0 + 1e-4);
                }
                (profile, times) = base(fv, fa)?;
            }
        }
    }
    best.ok_or(PlanError::JerkInfeasible {
        iterations: MAX_ITERATIONS * BASE_ACCELERATION_SCALES.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A base of constant θ̈ = 1 from rest over 1 s then −1 to rest (θ from 0
    /// to 1): the shaped θ̈ ramps at 1/T, and the shaped θ still ends at 1,
    /// at rest, T later.
    #[test]
    fn shaping_a_bang_bang_base_ramps_the_acceleration() {
        // x = θ̇² on θ ∈ [0, 1]: θ̈ = 1 up to θ = 0.5 (x = 2θ), then −1.
        let theta: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        let x: Vec<f64> = theta
            .iter()
            .map(|&t| if t <= 0.5 { 2.0 * t } else { 2.0 * (1.0 - t) })
            .collect();
        let profile = PhaseProfile { theta, x };
        let times = profile.times().unwrap();
        assert!((times.last().unwrap() - 2.0).abs() < 1e-9);
        let window = 0.25;
        let shaped = ShapedProfile::new(profile, times, window);
        assert!((shaped.duration() - 2.25).abs() < 1e-9);
        let start = shaped.eval(0.0);
        assert_eq!(
            (start.theta, start.theta_dot, start.theta_ddot),
            (0.0, 0.0, 0.0)
        );
        // during the ramp θ̈ = t/T, jerk 1/T
        let s = shaped.eval(0.1);
        assert!((s.theta_ddot - 0.1 / window).abs() < 1e-9, "{s:?}");
        assert!((s.theta_dddot - 1.0 / window).abs() < 1e-9);
        // θ = average of t²/2 over [0, 0.1] held at 0 before: 0.1³/6 / T
        assert!((s.theta - 0.1f64.powi(3) / 6.0 / window).abs() < 1e-12);
        // at the switch θ̈ goes from +1 to −1 over T: jerk −2/T
        let m = shaped.eval(1.1);
        assert!((m.theta_dddot + 2.0 / window).abs() < 1e-9, "{m:?}");
        let end = shaped.eval(2.25);
        assert!((end.theta - 1.0).abs() < 1e-9);
        assert!(end.theta_dot.abs() < 1e-9 && end.theta_ddot.abs() < 1e-9);
        // finite differences agree with the exact derivatives everywhere
        let h = 1e-6;
        for k in 1..200 {
            let t = 2.25 * k as f64 / 200.0;
            let (a, b, c) = (shaped.eval(t - h), shaped.eval(t), shaped.eval(t + h));
            assert!(((c.theta - a.theta) / (2.0 * h) - b.theta_dot).abs() < 1e-6);
            assert!(((c.theta_dot - a.theta_dot) / (2.0 * h) - b.theta_ddot).abs() < 1e-5);
        }
    }
}
