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
    /// The duration the original profile takes over the same stretch [s]
    /// (the paper's choice of transition time).
    pub profile_time_s: f64,
    /// The duration used [s]; differs from `profile_time_s` when that one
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
    /// Time of one revolution on the cyclic profile (periodic paths) [s].
    pub cycle_time_s: Option<f64>,
    /// ∫ dθ/envelope over one path domain: the velocity-limited minimum [s].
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

/// Plans a spec with a given telescope profile.
pub fn plan_with_telescope(
    spec: &MotionSpec,
    telescope: TelescopeProfile,
    optimization: Option<OptimizedTelescope>,
) -> Result<Plan, PlanError> {
    let crane = &spec.crane;
    let limits = &crane.limits;
    let jp = JointPath {
        crane,
        path: &spec.path,
        telescope: &telescope,
    };
    let domain = spec.path.domain();
    let span = domain.1 - domain.0;
    let n = spec.profile.grid_points;
    let joint_grid = jp.sample(&grid(domain, n), true)?;
    let env = envelope(&joint_grid, limits);
    let envelope_time_s = traversal_time(&env);
    let envelope_area = area(&env);
    let periodic = spec.path.is_periodic();
    let revolutions = spec.motion.revolutions_or_one(periodic);
    let motion_points = unroll(&joint_grid, revolutions, span);
    let rest = spec.motion.start_from_rest;
    let boundary = if rest { Boundary::Rest } else { Boundary::Free };
    let toppra_at = |points: &[JointPoint], start, end, fv, fa| {
        time_optimal_profile(
            points,
            limits,
            ToppraSettings {
                acceleration_limits: spec.profile.acceleration_limits,
                velocity_fraction: fv,
                acceleration_fraction: fa,
                start,
                end,
            },
        )
    };
    let (fv, fa) = (spec.profile.velocity_fraction, spec.profile.limit_fraction);
    let toppra = |points: &[JointPoint], start, end| toppra_at(points, start, end, fv, fa);
    // The cyclic profile of a periodic path: the middle revolution of a
    // free-boundary solution over three revolutions.
    let cyclic = |fv, fa| -> Result<PhaseProfile, PlanError> {
        let three = unroll(&joint_grid, 3, span);
        let free = toppra_at(&three, Boundary::Free, Boundary::Free, fv, fa)?;
        Ok(PhaseProfile {
            theta: joint_grid.iter().map(|p| p.theta).collect(),
            x: free.x[n - 1..2 * n - 1].to_vec(),
        })
    };
    let mut notes = Vec::new();
    let mut transitions = Vec::new();
    let mut jerk = None;
    // the jerk-limited search hands back the trajectory it verified
    let mut verified = None;
    let (cruise, timeline) = match spec.profile.method {
        ProfileMethod::JerkLimited if !rest => return Err(PlanError::JerkLimitedAtSpeed),
        ProfileMethod::JerkLimited => {
            let (shaped, trajectory, report) = jerk_limited_timeline(
                &motion_points,
                &jp,
                JerkSettings {
                    velocity_fraction: fv,
                    limit_fraction: fa,
                    sample_period_s: spec.motion.sample_period_s,
                },
            )?;
            // the cruise: the base's middle revolution, whose period the
            // shaped motion keeps; with fewer than three revolutions there
            // is no cruising one, and the cyclic TOPP-RA profile stands in
            let cruise = if periodic && revolutions >= 3 {
                let per_rev = n - 1;
                let middle = revolutions / 2;
                PhaseProfile {
                    theta: joint_grid.iter().map(|p| p.theta).collect(),
                    x: shaped.profile.x[middle * per_rev..=(middle + 1) * per_rev].to_vec(),
                }
            } else if periodic {
                cyclic(fv, fa)?
            } else {
                shaped.profile.clone()
            };
            jerk = Some(report);
            verified = Some(trajectory);
            let timeline = Timeline {
                pieces: vec![Piece::Shaped(shaped)],
            };
            (cruise, timeline)
        }
        ProfileMethod::Toppra => {
            let full = toppra(&motion_points, boundary, boundary)?;
            let times = full
                .times()
                .ok_or(PlanError::NotControllable { theta: domain.0 })?;
            let cruise = if periodic {
                cyclic(fv, fa)?
            } else {
                full.clone()
            };
            (
                cruise,
                Timeline {
                    pieces: vec![Piece::Profile {
                        profile: full,
                        times,
                    }],
                },
            )
        }
        ProfileMethod::Paper => {
            let values: Vec<f64> = env.iter().map(|e| e.value).collect();
            let thetas: Vec<f64> = joint_grid.iter().map(|p| p.theta).collect();
            let fraction = spec.profile.paper_fraction * fv;
            let cruise = paper_profile(&thetas, &values, fraction, periodic);
            let per_rev = n - 1;
            let mut x = Vec::with_capacity(per_rev * revolutions + 1);
            for _ in 0..revolutions {
                x.extend_from_slice(&cruise.x[..per_rev]);
            }
            x.push(cruise.x[per_rev]);
            let full = PhaseProfile {
                theta: motion_points.iter().map(|p| p.theta).collect(),
                x,
            };
            let timeline = if rest {
                paper_timeline_from_rest(spec, &jp, &full, &mut transitions, &mut notes)?
            } else {
                let times = full
                    .times()
                    .ok_or(PlanError::NotControllable { theta: domain.0 })?;
                Timeline {
                    pieces: vec![Piece::Profile {
                        profile: full,
                        times,
                    }],
                }
            };
            (cruise, timeline)
        }
    };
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
        joint_grid,
        envelope: env,
        cruise,
        timeline,
        transitions,
        cycle_time_s,
        envelope_time_s,
        envelope_area,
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
