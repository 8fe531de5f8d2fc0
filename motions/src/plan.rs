//! The planning pipeline, spec to trajectory:
//! 1. the telescope profile φ4 (fixed, or optimized: Section IV-B);
//! 2. the joint path Φ(θ) on a fine grid, with position limits checked at
//!    every grid θ (eq. 9), and the velocity envelope (eq. 11);
//! 3. the velocity profile: time-optimal (TOPP-RA) with rest-to-rest
//!    boundary conditions, or the paper's smooth profile joined to rest by the
//!    quintic transitions of Section V (eqs. 16–17);
//! 4. the trajectory sampled at the controller period, and its validation.
//!
//! Periodic paths (the circle) are unrolled over the requested number of
//! revolutions: θ ∈ [θ0, θ0 + 2π·n].

use serde::Serialize;

use crate::envelope::{area, envelope, traversal_time, EnvelopePoint};
use crate::error::PlanError;
use crate::joint_path::{unroll, JointPath, JointPoint};
use crate::optimize::{optimize_telescope, OptimizedTelescope};
use crate::profile::{paper_profile, time_optimal_profile, Boundary, PhaseProfile, ToppraSettings};
use crate::shaper::{jerk_limited_timeline, JerkReport, JerkSettings};
use crate::spec::{MotionSpec, ProfileMethod};
use crate::telescope::TelescopeProfile;
use crate::timeline::{PathState, Piece, Quintic, Timeline};
use crate::trajectory::{Checked, Trajectory, Violation};

/// Which of the two Section-V transitions: from rest onto the profile, or
/// from the profile to rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Transition {
    /// From rest onto the profile.
    Start,
    /// From the profile to rest.
    Stop,
}

impl std::fmt::Display for Transition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Transition::Start => "start",
            Transition::Stop => "stop",
        })
    }
}

/// How a Section-V transition was fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TransitionReport {
    /// Which transition (`"start"` or `"stop"` in the JSON).
    pub which: Transition,
    /// θ where it leaves or joins the profile (eq. 16).
    pub theta_join: f64,
    /// The duration the original profile takes over the same stretch \[s\]
    /// (the paper's choice of transition time).
    pub profile_time_s: f64,
    /// The duration used \[s\]; differs from `profile_time_s` when that one
    /// violates a limit (see `notes`).
    pub duration_s: f64,
}

/// A planned motion with everything an engineer needs to trust it.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The spec it was planned from.
    pub spec: MotionSpec,
    /// The telescope profile used.
    pub telescope: TelescopeProfile,
    /// The optimization result, when the coefficients were optimized.
    pub optimization: Option<OptimizedTelescope>,
    /// The joint path on the fine grid over one path domain (one revolution).
    pub joint_grid: Vec<JointPoint>,
    /// The velocity envelope on that grid.
    pub envelope: Vec<EnvelopePoint>,
    /// The profile the motion cruises on, over one path domain: the paper's
    /// curve, or for TOPP-RA on a periodic path the cyclic profile (a middle
    /// revolution of a free-boundary three-revolution solution), or for
    /// TOPP-RA on an open path the whole rest-to-rest profile.
    pub cruise: PhaseProfile,
    /// θ(t) of the whole motion.
    pub timeline: Timeline,
    /// The Section-V transitions (paper method, from rest only).
    pub transitions: Vec<TransitionReport>,
    /// Time of one revolution on the cyclic profile (periodic paths) \[s\].
    pub cycle_time_s: Option<f64>,
    /// ∫ dθ/envelope over one path domain: the velocity-limited minimum \[s\].
    pub envelope_time_s: f64,
    /// Area under the envelope over one path domain.
    pub envelope_area: f64,
    /// The sampled trajectory.
    pub trajectory: Trajectory,
    /// What the jerk-limited search settled on (that method only).
    pub jerk: Option<JerkReport>,
    /// Limit violations found by the validation pass (empty when valid).
    pub violations: Vec<Violation>,
    /// Adjustments and remarks made while planning.
    pub notes: Vec<String>,
}

fn grid(domain: (f64, f64), points: usize) -> Vec<f64> {
    (0..points)
        .map(|i| domain.0 + (domain.1 - domain.0) * i as f64 / (points - 1) as f64)
        .collect()
}

/// The telescope profile of a spec: its fixed coefficients, or optimized.
pub fn telescope_for(
    spec: &MotionSpec,
) -> Result<(TelescopeProfile, Option<OptimizedTelescope>), PlanError> {
    match &spec.telescope_coefficients {
        Some(c) => Ok((spec.telescope.profile(c, spec.path.domain()), None)),
        None => {
            let opt = optimize_telescope(&spec.crane, &spec.path, spec.telescope, spec.optimizer)?;
            Ok((opt.profile.clone(), Some(opt)))
        }
    }
}

/// Plans a spec.
pub fn plan(spec: &MotionSpec) -> Result<Plan, PlanError> {
    let (telescope, optimization) = telescope_for(spec)?;
    plan_with_telescope(spec, telescope, optimization)
}

/// Plans a spec, naming its file in the error (the CLIs' form of [`plan`]).
pub fn plan_spec(spec: &MotionSpec) -> Result<Plan, crate::error::MotionsError> {
    plan(spec).map_err(|source| crate::error::MotionsError::Plan {
        origin: spec.origin.clone(),
        source,
    })
}

/// Plans a spec and refuses a plan whose sampled trajectory crosses a
/// limit, naming the spec's file in the error.
pub fn plan_within_limits(spec: &MotionSpec) -> Result<Plan, crate::error::MotionsError> {
    let plan = plan_spec(spec)?;
    match plan.violations.first() {
        Some(first) => Err(crate::error::MotionsError::Violations {
            origin: spec.origin.clone(),
            count: plan.violations.len(),
            first: *first,
        }),
        None => Ok(plan),
    }
}

/// The sampled path a profile method plans over: one path domain on the
/// planning grid with its velocity envelope, and the whole motion (every
/// revolution of a periodic path) on the same grid.
struct PathGrid<'a> {
    spec: &'a MotionSpec,
    jp: &'a JointPath<'a>,
    joint_grid: &'a [JointPoint],
    envelope: &'a [EnvelopePoint],
    motion_points: &'a [JointPoint],
    periodic: bool,
    revolutions: usize,
}

/// What a profile method returns: the cruise profile (one revolution of a
/// periodic path, the whole profile of an open one), the timeline, and, for
/// the jerk-limited method, its report and the trajectory it verified.
struct Profiled {
    cruise: PhaseProfile,
    timeline: Timeline,
    jerk: Option<JerkReport>,
    verified: Option<Trajectory>,
}

impl PathGrid<'_> {
    /// Grid points per path domain.
    fn n(&self) -> usize {
        self.joint_grid.len()
    }

    /// Path parameters of one domain's grid.
    fn thetas(&self) -> Vec<f64> {
        self.joint_grid.iter().map(|p| p.theta).collect()
    }

    /// TOPP-RA over `points` with the spec's acceleration setting and the
    /// fractions `fv` (velocity) and `fa` (acceleration) of the limits.
    fn toppra(
        &self,
        points: &[JointPoint],
        start: Boundary,
        end: Boundary,
        fv: f64,
        fa: f64,
    ) -> Result<PhaseProfile, PlanError> {
        time_optimal_profile(
            points,
            &self.spec.crane.limits,
            ToppraSettings {
                acceleration_limits: self.spec.profile.acceleration_limits,
                velocity_fraction: fv,
                acceleration_fraction: fa,
                start,
                end,
            },
        )
    }

    /// The cyclic profile of a periodic path: the middle revolution of a
    /// free-boundary solution over three revolutions.
    fn cyclic(&self, fv: f64, fa: f64) -> Result<PhaseProfile, PlanError> {
        let n = self.n();
        let span = self.spec.path.domain().1 - self.spec.path.domain().0;
        let three = unroll(self.joint_grid, 3, span);
        let free = self.toppra(&three, Boundary::Free, Boundary::Free, fv, fa)?;
        Ok(PhaseProfile {
            theta: self.thetas(),
            x: free.x[n - 1..2 * n - 1].to_vec(),
        })
    }

    /// A timeline of one phase profile, timed by integrating it.
    fn profile_timeline(&self, profile: PhaseProfile) -> Result<Timeline, PlanError> {
        let times = profile.times().ok_or(PlanError::NotControllable {
            theta: self.spec.path.domain().0,
        })?;
        Ok(Timeline {
            pieces: vec![Piece::Profile { profile, times }],
        })
    }

    /// The jerk-limited method (rest to rest only): the shaped TOPP-RA
    /// profile, verified by the shaper itself.
    fn jerk_limited(&self) -> Result<Profiled, PlanError> {
        let spec = self.spec;
        if !spec.motion.start_from_rest {
            return Err(PlanError::JerkLimitedAtSpeed);
        }
        let (fv, fa) = (spec.profile.velocity_fraction, spec.profile.limit_fraction);
        let (shaped, trajectory, report) = jerk_limited_timeline(
            self.motion_points,
            self.jp,
            JerkSettings {
                velocity_fraction: fv,
                limit_fraction: fa,
                sample_period_s: spec.motion.sample_period_s,
            },
        )?;
        // the cruise: the base's middle revolution, whose period the
        // shaped motion keeps; with fewer than three revolutions there is
        // no cruising one, and the cyclic TOPP-RA profile stands in
        let cruise = if self.periodic && self.revolutions >= 3 {
            let per_rev = self.n() - 1;
            let middle = self.revolutions / 2;
            PhaseProfile {
                theta: self.thetas(),
                x: shaped.profile.x[middle * per_rev..=(middle + 1) * per_rev].to_vec(),
            }
        } else if self.periodic {
            self.cyclic(fv, fa)?
        } else {
            shaped.profile.clone()
        };
        Ok(Profiled {
            cruise,
            timeline: Timeline {
                pieces: vec![Piece::Shaped(shaped)],
            },
            jerk: Some(report),
            verified: Some(trajectory),
        })
    }

    /// TOPP-RA over the whole motion, rest to rest or at speed.
    fn time_optimal(&self) -> Result<Profiled, PlanError> {
        let spec = self.spec;
        let (fv, fa) = (spec.profile.velocity_fraction, spec.profile.limit_fraction);
        let boundary = if spec.motion.start_from_rest {
            Boundary::Rest
        } else {
            Boundary::Free
        };
        let full = self.toppra(self.motion_points, boundary, boundary, fv, fa)?;
        let cruise = if self.periodic {
            self.cyclic(fv, fa)?
        } else {
            full.clone()
        };
        Ok(Profiled {
            cruise,
            timeline: self.profile_timeline(full)?,
            jerk: None,
            verified: None,
        })
    }

    /// The paper's smooth profile under the envelope, repeated every
    /// revolution, joined to rest by the Section-V transitions.
    fn paper(
        &self,
        transitions: &mut Vec<TransitionReport>,
        notes: &mut Vec<String>,
    ) -> Result<Profiled, PlanError> {
        let spec = self.spec;
        let values: Vec<f64> = self.envelope.iter().map(|e| e.value).collect();
        let fraction = spec.profile.paper_fraction * spec.profile.velocity_fraction;
        let cruise = paper_profile(&self.thetas(), &values, fraction, self.periodic);
        let per_rev = self.n() - 1;
        let mut x = Vec::with_capacity(per_rev * self.revolutions + 1);
        for _ in 0..self.revolutions {
            x.extend_from_slice(&cruise.x[..per_rev]);
        }
        x.push(cruise.x[per_rev]);
        let full = PhaseProfile {
            theta: self.motion_points.iter().map(|p| p.theta).collect(),
            x,
        };
        let timeline = if spec.motion.start_from_rest {
            paper_timeline_from_rest(spec, self.jp, &full, transitions, notes)?
        } else {
            self.profile_timeline(full)?
        };
        Ok(Profiled {
            cruise,
            timeline,
            jerk: None,
            verified: None,
        })
    }
}

/// Plans a spec with a given telescope profile: the joint path on the
/// grid and its envelope, the velocity profile of the spec's method, the
/// trajectory sampled at the controller period, and its validation.
pub fn plan_with_telescope(
    spec: &MotionSpec,
    telescope: TelescopeProfile,
    optimization: Option<OptimizedTelescope>,
) -> Result<Plan, PlanError> {
    let limits = &spec.crane.limits;
    let jp = JointPath {
        crane: &spec.crane,
        path: &spec.path,
        telescope: &telescope,
    };
    let domain = spec.path.domain();
    let joint_grid = jp.sample(&grid(domain, spec.profile.grid_points), true)?;
    let env = envelope(&joint_grid, limits);
    let periodic = spec.path.is_periodic();
    let revolutions = spec.motion.revolutions_or_one(periodic);
    let motion_points = unroll(&joint_grid, revolutions, domain.1 - domain.0);
    let path_grid = PathGrid {
        spec,
        jp: &jp,
        joint_grid: &joint_grid,
        envelope: &env,
        motion_points: &motion_points,
        periodic,
        revolutions,
    };
    let mut notes = Vec::new();
    let mut transitions = Vec::new();
    let profiled = match spec.profile.method {
        ProfileMethod::JerkLimited => path_grid.jerk_limited()?,
        ProfileMethod::Toppra => path_grid.time_optimal()?,
        ProfileMethod::Paper => path_grid.paper(&mut transitions, &mut notes)?,
    };
    let Profiled {
        cruise,
        timeline,
        jerk,
        verified,
    } = profiled;
    let cycle_time_s = if periodic {
        cruise.times().and_then(|t| t.last().copied())
    } else {
        None
    };
    let trajectory = match verified {
        Some(t) => t,
        None => Trajectory::sample(&timeline, &jp, spec.motion.sample_period_s)?,
    };
    let accel = spec.profile.acceleration_limits;
    let checked = Checked {
        acceleration: accel,
        jerk: spec.profile.method == ProfileMethod::JerkLimited,
    };
    let violations = trajectory.validate(limits, checked);
    if spec.profile.method == ProfileMethod::Paper && !accel {
        notes.push(
            "velocity limits only (the paper's setting): joint accelerations are not limited"
                .into(),
        );
    }
    Ok(Plan {
        spec: spec.clone(),
        telescope,
        optimization,
        envelope_time_s: traversal_time(&env),
        envelope_area: area(&env),
        joint_grid,
        envelope: env,
        cruise,
        timeline,
        transitions,
        cycle_time_s,
        trajectory,
        jerk,
        violations,
        notes,
    })
}

/// Whether a transition quintic keeps θ̇ ≥ 0 and every joint within its
/// velocity (and, if enabled, acceleration) limits; checked at 400 instants.
fn transition_respects_limits(quintic: &Quintic, jp: &JointPath<'_>, accel: bool) -> bool {
    let limits = &jp.crane.limits;
    let mut near = None;
    (0..=400).all(|k| {
        let s = quintic.eval(quintic.duration * k as f64 / 400.0);
        if s.theta_dot < -1e-9 {
            return false;
        }
        let Ok(p) = jp.eval(s.theta, near.as_ref(), true) else {
            return false;
        };
        near = Some(p.q);
        (0..crate::JOINTS).all(|j| {
            let qd = p.dq[j] * s.theta_dot;
            let qdd = p.dq[j] * s.theta_ddot + p.ddq[j] * s.theta_dot * s.theta_dot;
            let v_ok =
                qd >= limits.qd_min[j] * (1.0 + 1e-9) && qd <= limits.qd_max[j] * (1.0 + 1e-9);
            v_ok && (!accel || qdd.abs() <= limits.qdd_max[j] * (1.0 + 1e-9))
        })
    })
}

/// Fits a transition quintic (Section V): the paper's duration (the time the
/// profile takes over the same stretch) when it respects the limits, else
/// the first that does of the longer ones up to 4× that duration, then the
/// shorter ones down to 0.5× (1% steps, in that order: a slower transition
/// is preferred to a faster one).
fn fit_transition(
    which: Transition,
    start: PathState,
    end: PathState,
    profile_time: f64,
    jp: &JointPath<'_>,
    accel: bool,
) -> Result<(Quintic, f64), PlanError> {
    let candidates = (0..=300)
        .map(|k| profile_time * (1.0 + 0.01 * k as f64))
        .chain((1..=50).map(|k| profile_time * (1.0 - 0.01 * k as f64)));
    for duration in candidates {
        let q = Quintic::new(start, end, duration);
        if transition_respects_limits(&q, jp, accel) {
            return Ok((q, duration));
        }
    }
    Err(PlanError::TransitionInfeasible {
        which,
        from: start.theta,
        to: end.theta,
    })
}

/// The paper's motion: quintic from rest to the profile at 5% of the span
/// (eq. 16), the profile, and a quintic from the profile at 95% of the last
/// span to rest.
fn paper_timeline_from_rest(
    spec: &MotionSpec,
    jp: &JointPath<'_>,
    full: &PhaseProfile,
    transitions: &mut Vec<TransitionReport>,
    notes: &mut Vec<String>,
) -> Result<Timeline, PlanError> {
    let n_full = full.theta.len();
    let span = (full.theta[n_full - 1] - full.theta[0])
        / spec.motion.revolutions_or_one(spec.path.is_periodic()) as f64;
    let frac = spec.motion.transition_fraction;
    // eq. (16): join at inf + 5% of the span and leave at inf + 95% (of the
    // last revolution for periodic paths)
    let theta_in = full.theta[0] + frac * span;
    let theta_out = full.theta[n_full - 1] - frac * span;
    let head = full.slice(full.theta[0], theta_in);
    let tail = full.slice(theta_out, full.theta[n_full - 1]);
    let join_start = PathState {
        theta: theta_in,
        theta_dot: full.speed_at(theta_in),
        theta_ddot: full.smooth_acceleration_at(theta_in),
        theta_dddot: 0.0,
    };
    let join_end = PathState {
        theta: theta_out,
        theta_dot: full.speed_at(theta_out),
        theta_ddot: full.smooth_acceleration_at(theta_out),
        theta_dddot: 0.0,
    };
    let rest_start = PathState {
        theta: full.theta[0],
        ..PathState::default()
    };
    let rest_end = PathState {
        theta: full.theta[n_full - 1],
        ..rest_start
    };
    let accel = spec.profile.acceleration_limits;
    let profile_time = |p: &PhaseProfile| {
        p.times()
            .and_then(|t| t.last().copied())
            .ok_or(PlanError::NotControllable { theta: p.theta[0] })
    };
    let t_start = profile_time(&head)?;
    let t_stop = profile_time(&tail)?;
    let (q_start, d_start) = fit_transition(
        Transition::Start,
        rest_start,
        join_start,
        t_start,
        jp,
        accel,
    )?;
    let (q_stop, d_stop) = fit_transition(Transition::Stop, join_end, rest_end, t_stop, jp, accel)?;
    for (which, theta, t0, d) in [
        (Transition::Start, join_start.theta, t_start, d_start),
        (Transition::Stop, join_end.theta, t_stop, d_stop),
    ] {
        transitions.push(TransitionReport {
            which,
            theta_join: theta,
            profile_time_s: t0,
            duration_s: d,
        });
        if (d - t0).abs() > 1e-12 {
            notes.push(format!(
                "{which} transition: the paper's duration {t0:.3} s (the profile's time over the same \
                 stretch) violates a limit; adjusted to {d:.3} s"
            ));
        }
    }
    let cruise = full.slice(theta_in, theta_out);
    let cruise_times = cruise.times().ok_or(PlanError::NotControllable {
        theta: cruise.theta[0],
    })?;
    Ok(Timeline {
        pieces: vec![
            Piece::Quintic(q_start),
            Piece::Profile {
                profile: cruise,
                times: cruise_times,
            },
            Piece::Quintic(q_stop),
        ],
    })
}
