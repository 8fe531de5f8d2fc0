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
//! exactly. The search therefore checks every candidate at the controller
//! period and corrects the base where it fails:
//! - T starts at max_j a_j/J_j, the time a joint needs to ramp from rest to
//!   its full acceleration at its jerk limit (0.25 s for the lab crane);
//! - where a sample exceeds its velocity, acceleration or jerk limit, the
//!   base's velocity or acceleration limit is lowered by the excess on the
//!   grid points that sample's window averages (TOPP-RA with per-point
//!   scales), so the base slows down or switches gentler only there;
//! - the check interpolates Φ', Φ'', Φ''' on the grid (cheap); a candidate
//!   that passes it is sampled with the exact joint path and kept only if
//!   every limit holds there too. Jerk is checked both at the samples and
//!   as the change of q̈ between samples (the table as it is played).
//!
//! If this local search does not settle, the fallback widens T globally by
//! the jerk excess (and lowers the base's fractions by the others).
//!
//! # Optimality gap
//!
//! A jerk-limited motion cannot be faster than the acceleration-limited
//! time-optimal one at the same velocity and acceleration limits, so
//! (t_shaped − t_toppra)/t_toppra, which [`JerkReport`] carries and the plan
//! summary prints, bounds the gap from above: 4.0% on the product circle,
//! 7.2% on the parabola, 7.4% on pile-to-bunk (`crane-motions plan
//! motions/specs/NAME.toml`). Most of it is the window itself: even a 1-D
//! rest-to-rest move that reaches its acceleration limit a needs a/J more
//! than bang-coast-bang, 0.25 s here, 5.3% of the parabola.

use crate::crane::JointLimits;
use crate::error::PlanError;
use crate::joint_path::{JointPath, JointPoint};
use crate::profile::{
    time_optimal_profile_scaled, Boundary, PhaseProfile, PointScales, ToppraSettings,
};
use crate::timeline::{PathState, Piece, Timeline};
use crate::trajectory::Trajectory;
use crate::JOINTS;

/// A rest-to-rest phase-plane profile averaged over a window in time.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ShapedProfile {
    /// The time-optimal base profile.
    pub profile: PhaseProfile,
    /// Times of its grid points \[s\], from 0.
    pub times: Vec<f64>,
    /// ∫₀^{t_i} θ_b dt at each grid time [s·θ unit].
    integral: Vec<f64>,
    /// Averaging window T \[s\].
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
            integral.push(integral[i] + profile.integral_in_segment(i, times[i + 1] - times[i]));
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

    /// Duration of the shaped motion: base plus window \[s\].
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
        let (theta, theta_dot, theta_ddot) = self.profile.state_in_segment(i, tau);
        BaseState {
            theta,
            theta_dot,
            theta_ddot,
            integral: self.integral[i] + self.profile.integral_in_segment(i, tau),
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
    /// Trajectory sample period at which the limits are verified \[s\].
    pub sample_period_s: f64,
}

/// What the search settled on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JerkReport {
    /// Averaging window T \[s\].
    pub window_s: f64,
    /// Velocity fraction of the base profile after verification.
    pub base_velocity_fraction: f64,
    /// Acceleration fraction of the base profile after verification.
    pub base_acceleration_fraction: f64,
    /// Rest-to-rest duration of TOPP-RA at the requested velocity and
    /// acceleration fractions, no jerk limit: the lower bound \[s\].
    pub toppra_duration_s: f64,
    /// Duration of the shaped motion \[s\].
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
    /// max |q⃛| / (fraction · qddd_max), q⃛ taken both at the samples and
    /// as the change of q̈ between consecutive samples over the period (the
    /// jerk of the table as it is played).
    pub jerk: f64,
}

/// How much of joint `j`'s limits one sample uses, as (velocity,
/// acceleration, jerk) ratios of the allowed values: q̇, q̈ and q⃛ at the
/// sample, the jerk also as q̈'s change since the sample before
/// (`previous_qdd`, `dt` earlier: the table as it is played).
fn joint_use(
    j: usize,
    (qd, qdd, qddd): (f64, f64, f64),
    previous_qdd: Option<f64>,
    dt: f64,
    limits: &JointLimits,
    settings: &JerkSettings,
) -> (f64, f64, f64) {
    let (fv, fa) = (settings.velocity_fraction, settings.limit_fraction);
    let velocity = if qd >= 0.0 {
        qd / (fv * limits.qd_max[j])
    } else {
        qd / (fv * limits.qd_min[j])
    };
    let mut jerk = qddd.abs();
    if let Some(p) = previous_qdd {
        jerk = jerk.max(((qdd - p) / dt).abs());
    }
    (
        velocity,
        qdd.abs() / (fa * limits.qdd_max[j]),
        jerk / (fa * limits.qddd_max[j]),
    )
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
    for k in 0..trajectory.t.len() {
        for j in 0..JOINTS {
            let sample = (
                trajectory.qd[k][j],
                trajectory.qdd[k][j],
                trajectory.qddd[k][j],
            );
            let previous = k.checked_sub(1).map(|p| trajectory.qdd[p][j]);
            let (v, a, jerk) = joint_use(j, sample, previous, trajectory.dt, limits, settings);
            use_.velocity = use_.velocity.max(v);
            use_.acceleration = use_.acceleration.max(a);
            use_.jerk = use_.jerk.max(jerk);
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

/// Iterations of one search before it gives up (each one TOPP-RA run and
/// one cheap check; the product specs settle in 4–12).
const MAX_ITERATIONS: usize = 24;

/// Limit uses within this of 1 count as converged when narrowing T (the
/// search stops narrowing once jerk is within 2% of its limit).
const NARROWING_TOLERANCE: f64 = 0.02;

/// The cheap check must pass with this much room (relative), so that the
/// exact sampling, whose Φ derivatives differ from the interpolated ones by
/// ~1e-6 relative, passes too.
const CHECK_GUARD: f64 = 1e-3;

/// The searches, in order, as (acceleration fraction of the requested one,
/// jerk handled locally); the first that gives a motion is kept.
/// Handling jerk locally keeps the first window (the time to ramp from
/// rest to the full acceleration) and lowers the base's acceleration only
/// around the switches whose θ̈ jump needs more: on the product specs this
/// gave 3.9% / 7.2% / 7.5% over TOPP-RA (circle, parabola, pile-to-bunk)
/// against 5.8% / 13.0% / 11.4% for the best global window; a narrower
/// first window (0.6×) never won. The global-window searches stay as the
/// fallback (a gentler base has smaller θ̈ jumps and needs a narrower
/// window; for a 1-D rest-to-rest move the best base acceleration is
/// √(v·J/2)).
const SEARCHES: [(f64, bool); 3] = [(1.0, true), (1.0, false), (0.75, false)];

/// Φ', Φ'' and Φ''' at any θ of the unrolled grid: Φ' and Φ'' by cubic
/// Hermite interpolation with their derivatives (Φ''' from central
/// differences of Φ'' on the grid), Φ''' linearly. The search checks its
/// candidates with it; the plan's trajectory is then sampled and validated
/// with the exact joint path.
struct GridDerivatives<'a> {
    points: &'a [JointPoint],
    dddq: Vec<[f64; JOINTS]>,
}

impl<'a> GridDerivatives<'a> {
    fn new(points: &'a [JointPoint]) -> GridDerivatives<'a> {
        let n = points.len();
        let dddq = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                let d = points[b].theta - points[a].theta;
                std::array::from_fn(|j| (points[b].ddq[j] - points[a].ddq[j]) / d)
            })
            .collect();
        GridDerivatives { points, dddq }
    }

    fn eval(&self, theta: f64) -> ([f64; JOINTS], [f64; JOINTS], [f64; JOINTS]) {
        let p = self.points;
        let n = p.len();
        let i = p[1..n - 1].partition_point(|q| q.theta <= theta);
        let h = p[i + 1].theta - p[i].theta;
        let s = ((theta - p[i].theta) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        let hermite =
            |f0: f64, d0: f64, f1: f64, d1: f64| h00 * f0 + h10 * h * d0 + h01 * f1 + h11 * h * d1;
        let (a, b) = (&p[i], &p[i + 1]);
        let (ta, tb) = (&self.dddq[i], &self.dddq[i + 1]);
        (
            std::array::from_fn(|j| hermite(a.dq[j], a.ddq[j], b.dq[j], b.ddq[j])),
            std::array::from_fn(|j| hermite(a.ddq[j], ta[j], b.ddq[j], tb[j])),
            std::array::from_fn(|j| (1.0 - s) * ta[j] + s * tb[j]),
        )
    }
}

/// One sample of the cheap check: limit use and the θ range of the base
/// that the sample's window averages.
struct CheckedSample {
    velocity: f64,
    acceleration: f64,
    jerk: f64,
    theta_range: (f64, f64),
}

/// The cheap check of a shaped candidate at the sample instants: the largest
/// use of each limit, and the samples.
fn check(
    shaped: &ShapedProfile,
    grid: &GridDerivatives<'_>,
    limits: &JointLimits,
    settings: &JerkSettings,
) -> (LimitUse, Vec<CheckedSample>) {
    let dt = settings.sample_period_s;
    let count = (shaped.duration() / dt).ceil() as usize + 1;
    let mut most = LimitUse {
        velocity: 0.0,
        acceleration: 0.0,
        jerk: 0.0,
    };
    let mut samples = Vec::with_capacity(count);
    let mut previous_qdd: Option<[f64; JOINTS]> = None;
    for k in 0..count {
        let t = k as f64 * dt;
        let st = shaped.eval(t);
        let (dq, ddq, dddq) = grid.eval(st.theta);
        let (v, a, jk) = (st.theta_dot, st.theta_ddot, st.theta_dddot);
        let mut sample = CheckedSample {
            velocity: 0.0,
            acceleration: 0.0,
            jerk: 0.0,
            theta_range: (shaped.base(t - shaped.window_s).theta, shaped.base(t).theta),
        };
        let qdd: [f64; JOINTS] = std::array::from_fn(|j| dq[j] * a + ddq[j] * v * v);
        for j in 0..JOINTS {
            let qddd = dq[j] * jk + 3.0 * ddq[j] * v * a + dddq[j] * v * v * v;
            let previous = previous_qdd.map(|p: [f64; JOINTS]| p[j]);
            let (rv, ra, rj) =
                joint_use(j, (dq[j] * v, qdd[j], qddd), previous, dt, limits, settings);
            sample.velocity = sample.velocity.max(rv);
            sample.acceleration = sample.acceleration.max(ra);
            sample.jerk = sample.jerk.max(rj);
        }
        most.jerk = most.jerk.max(sample.jerk);
        previous_qdd = Some(qdd);
        most.velocity = most.velocity.max(sample.velocity);
        most.acceleration = most.acceleration.max(sample.acceleration);
        samples.push(sample);
    }
    (most, samples)
}

/// Slows the base where the checked samples exceed a limit: each grid point
/// inside the averaged θ range of an offending sample gets its velocity
/// (or acceleration) scale divided by the sample's excess; with
/// `local_jerk`, a jerk excess divides the acceleration scale too (smaller
/// θ̈ jumps there instead of a wider window everywhere). Where the
/// acceleration scale is already below one half, the excess is in the Φ''
/// terms, which only a lower speed reduces, so the velocity scale takes
/// √excess as well.
fn slow_down(
    points: &[JointPoint],
    samples: &[CheckedSample],
    scales: &mut PointScales,
    local_jerk: bool,
) {
    let limit = 1.0 - CHECK_GUARD;
    // aim below the check's limit so that the search does not creep up on it
    let target = 1.0 - 2.0 * CHECK_GUARD;
    let n = points.len();
    let mut factor_v = vec![1.0f64; n];
    let mut factor_a = vec![1.0f64; n];
    for s in samples {
        let jerk = if local_jerk { s.jerk } else { 0.0 };
        if s.velocity <= limit && s.acceleration <= limit && jerk <= limit {
            continue;
        }
        let lo = points.partition_point(|p| p.theta < s.theta_range.0);
        let hi = points.partition_point(|p| p.theta <= s.theta_range.1);
        for i in lo.saturating_sub(1)..(hi + 1).min(n) {
            factor_v[i] = factor_v[i].max(s.velocity / target);
            factor_a[i] = factor_a[i].max(s.acceleration.max(jerk) / target);
        }
    }
    let (velocity, acceleration) = scales;
    for i in 0..n {
        if factor_v[i] > 1.0 {
            velocity[i] /= factor_v[i];
        }
        if factor_a[i] > 1.0 {
            if acceleration[i] < 0.5 {
                velocity[i] /= factor_a[i].sqrt();
            }
            acceleration[i] /= factor_a[i];
        }
    }
}

/// The jerk-limited rest-to-rest motion along `points` (the unrolled grid
/// with Φ', Φ''), verified on `joint_path` sampled at the settings' period:
/// the first of the `SEARCHES` that succeeds, with the trajectory it was
/// verified on (the plan's, so it is not sampled twice).
///
/// One search: shape the base with the window T and check it cheaply; while
/// jerk exceeds its limit widen T by the excess, and where velocity or
/// acceleration exceed theirs slow the base there (`slow_down`); once
/// the cheap check passes, sample the motion with the exact joint path and
/// keep it if every limit holds, then narrow T while jerk has room.
pub fn jerk_limited_timeline(
    points: &[JointPoint],
    joint_path: &JointPath<'_>,
    settings: JerkSettings,
) -> Result<(ShapedProfile, Trajectory, JerkReport), PlanError> {
    let mut searches = Searches {
        points,
        joint_path,
        settings,
        grid: GridDerivatives::new(points),
        toppra_duration_s: 0.0,
        iterations: 0,
        best: None,
    };
    let toppra = searches.base(settings.limit_fraction, &searches.ones())?;
    searches.toppra_duration_s = toppra.1.last().copied().unwrap_or(0.0);
    for (scale, local_jerk) in SEARCHES {
        if searches.best.is_some() {
            break;
        }
        let fa = scale * settings.limit_fraction;
        let start = if scale == 1.0 {
            toppra.clone()
        } else {
            searches.base(fa, &searches.ones())?
        };
        searches.run(fa, local_jerk, start)?;
    }
    searches.best.ok_or(PlanError::JerkInfeasible {
        iterations: MAX_ITERATIONS * SEARCHES.len(),
    })
}

/// The searches of [`jerk_limited_timeline`]: what they plan along, and
/// the best verified motion so far.
struct Searches<'a, 'p> {
    points: &'a [JointPoint],
    joint_path: &'a JointPath<'p>,
    settings: JerkSettings,
    grid: GridDerivatives<'a>,
    toppra_duration_s: f64,
    /// Shaping iterations over every search so far.
    iterations: usize,
    best: Option<(ShapedProfile, Trajectory, JerkReport)>,
}

impl Searches<'_, '_> {
    /// Unit velocity and acceleration scales at every point.
    fn ones(&self) -> PointScales {
        let n = self.points.len();
        (vec![1.0; n], vec![1.0; n])
    }

    /// The time-optimal base profile at acceleration fraction `fa` with the
    /// points' `scales`, and its times.
    fn base(&self, fa: f64, scales: &PointScales) -> Result<(PhaseProfile, Vec<f64>), PlanError> {
        let profile = time_optimal_profile_scaled(
            self.points,
            &self.joint_path.crane.limits,
            ToppraSettings {
                acceleration_limits: true,
                velocity_fraction: self.settings.velocity_fraction,
                acceleration_fraction: fa,
                start: Boundary::Rest,
                end: Boundary::Rest,
            },
            Some(scales),
        )?;
        let times = profile.times().ok_or(PlanError::NotControllable {
            theta: self.points[0].theta,
        })?;
        Ok((profile, times))
    }

    /// One search from the base `start` at acceleration fraction `fa`
    /// (`local_jerk`: jerk excesses slow the base where they are instead of
    /// widening the window): each verified motion shorter than the best
    /// becomes the best.
    fn run(
        &mut self,
        fa: f64,
        local_jerk: bool,
        (mut profile, mut times): (PhaseProfile, Vec<f64>),
    ) -> Result<(), PlanError> {
        let limits = &self.joint_path.crane.limits;
        let settings = self.settings;
        let limit = 1.0 - CHECK_GUARD;
        let mut scales = self.ones();
        let mut window = initial_window(limits);
        for _ in 0..MAX_ITERATIONS {
            self.iterations += 1;
            let shaped = ShapedProfile::new(profile.clone(), times.clone(), window);
            let (most, samples) = check(&shaped, &self.grid, limits, &settings);
            if most.velocity > limit || most.acceleration > limit || most.jerk > limit {
                if most.jerk > limit && !local_jerk {
                    window *= most.jerk / (1.0 - 2.0 * CHECK_GUARD);
                }
                slow_down(self.points, &samples, &mut scales, local_jerk);
                (profile, times) = self.base(fa, &scales)?;
                continue;
            }
            let duration_s = shaped.duration();
            let timeline = Timeline {
                pieces: vec![Piece::Shaped(shaped.clone())],
            };
            let trajectory =
                Trajectory::sample(&timeline, self.joint_path, settings.sample_period_s)?;
            let exact = limit_use(&trajectory, limits, &settings);
            if exact.velocity > 1.0 || exact.acceleration > 1.0 || exact.jerk > 1.0 {
                // the interpolation missed an excess: slow down everywhere by it
                let worst = exact.velocity.max(exact.acceleration).max(1.0) * (1.0 + CHECK_GUARD);
                scales.0.iter_mut().for_each(|v| *v /= worst);
                window *= exact.jerk.max(1.0) * (1.0 + CHECK_GUARD);
                (profile, times) = self.base(fa, &scales)?;
                continue;
            }
            if self
                .best
                .as_ref()
                .is_none_or(|(_, _, r)| duration_s < r.duration_s)
            {
                let min = |v: &[f64]| v.iter().copied().fold(1.0, f64::min);
                let report = JerkReport {
                    window_s: window,
                    base_velocity_fraction: settings.velocity_fraction * min(&scales.0),
                    base_acceleration_fraction: fa * min(&scales.1),
                    toppra_duration_s: self.toppra_duration_s,
                    duration_s,
                    iterations: self.iterations,
                };
                self.best = Some((shaped, trajectory, report));
            }
            if local_jerk || most.jerk >= 1.0 - NARROWING_TOLERANCE {
                break;
            }
            // room left in jerk: narrow the window (jerk grows about as 1/T)
            window *= most.jerk.max(0.5) * (1.0 + 0.25 * NARROWING_TOLERANCE);
        }
        Ok(())
    }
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
