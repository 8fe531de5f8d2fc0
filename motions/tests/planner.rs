//! Planner behaviour against independent facts: the sampled motion follows
//! the tip path exactly, starts and ends at rest, respects every limit, is
//! time-optimal in the sense of TOPP-RA (some limit active at almost every
//! instant), and the objectives and profiles order as theory says.

use std::path::Path;

use crane_motions::envelope::traversal_time;
use crane_motions::optimize::Objective;
use crane_motions::plan::{plan, plan_with_telescope, telescope_for, Plan};
use crane_motions::spec::{MotionSpec, ProfileMethod};

fn spec(name: &str) -> MotionSpec {
    MotionSpec::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("specs/{name}.toml")))
        .unwrap()
}

const DEFAULT_SPECS: [&str; 4] = ["circle", "circle-paper", "parabola", "pile-to-bunk"];

fn check_plan(p: &Plan) {
    let tr = &p.trajectory;
    assert!(
        p.violations.is_empty(),
        "{}: {:?}",
        p.spec.name,
        p.violations.first()
    );
    // rest to rest
    let last = tr.t.len() - 1;
    assert_eq!(tr.theta_dot[0], 0.0, "{}", p.spec.name);
    assert!(tr.theta_dot[last].abs() < 1e-9, "{}", p.spec.name);
    for j in 0..4 {
        assert!(tr.qd[0][j].abs() < 1e-12 && tr.qd[last][j].abs() < 1e-9);
    }
    // ends where the path ends
    let (t0, t1) = p.spec.path.domain();
    let end = if p.spec.path.is_periodic() {
        t0 + (t1 - t0) * p.spec.motion.revolutions as f64
    } else {
        t1
    };
    assert!((tr.theta[0] - t0).abs() < 1e-12);
    assert!(
        (tr.theta[last] - end).abs() < 1e-9,
        "{} ends at {}",
        p.spec.name,
        tr.theta[last]
    );
    // the tip is on the path, and θ never goes backwards
    for k in 0..tr.t.len() {
        let on_path = p.spec.path.eval(tr.theta[k]).p;
        let tip = p.spec.crane.forward(&tr.q[k]);
        assert!(
            (tip - on_path).norm() < 1e-9,
            "{} at t = {}",
            p.spec.name,
            tr.t[k]
        );
        assert!(tr.theta_dot[k] >= -1e-9);
        assert!((tr.t[k] - k as f64 * tr.dt).abs() < 1e-9);
    }
    // q̇ is the time derivative of q (central differences at 10 ms)
    for k in 1..last {
        for j in 0..4 {
            let fd = (tr.q[k + 1][j] - tr.q[k - 1][j]) / (2.0 * tr.dt);
            let scale = p.spec.crane.limits.qd_max[j];
            assert!(
                (fd - tr.qd[k][j]).abs() < 0.05 * scale,
                "{} joint {j} at {}: {fd} vs {}",
                p.spec.name,
                tr.t[k],
                tr.qd[k][j]
            );
        }
    }
}

#[test]
fn default_specs_plan_valid_rest_to_rest_motions() {
    for name in DEFAULT_SPECS {
        check_plan(&plan(&spec(name)).unwrap());
    }
}

#[test]
fn planning_is_deterministic() {
    for name in ["circle", "parabola"] {
        let a = serde_json::to_string(&plan(&spec(name)).unwrap().document()).unwrap();
        let b = serde_json::to_string(&plan(&spec(name)).unwrap().document()).unwrap();
        assert!(a == b, "{name}: two plans differ");
    }
}

/// TOPP-RA is time-optimal: at every instant some velocity or acceleration
/// limit is (nearly) active. Checked on the sampled trajectory, allowing the
/// few samples where the profile switches between limits.
#[test]
fn toppra_motion_rides_a_limit_almost_always() {
    for name in ["circle", "parabola", "pile-to-bunk"] {
        let mut s = spec(name);
        s.profile.method = ProfileMethod::Toppra;
        let p = plan(&s).unwrap();
        let l = &p.spec.crane.limits;
        let fv = p.spec.profile.velocity_fraction;
        let tr = &p.trajectory;
        let active = (1..tr.t.len() - 1)
            .filter(|&k| {
                (0..4).any(|j| {
                    let v = if tr.qd[k][j] > 0.0 {
                        tr.qd[k][j] / (fv * l.qd_max[j])
                    } else {
                        tr.qd[k][j] / (fv * l.qd_min[j])
                    };
                    let a = tr.qdd[k][j].abs() / l.qdd_max[j];
                    v.max(a) > 0.95
                })
            })
            .count();
        let share = active as f64 / (tr.t.len() - 2) as f64;
        assert!(
            share > 0.9,
            "{name}: a limit is active in only {:.1}% of samples",
            100.0 * share
        );
    }
}

#[test]
fn time_objective_beats_area_objective_on_traversal_time() {
    let base = spec("circle-paper");
    let mut results = Vec::new();
    for objective in [Objective::Area, Objective::Time] {
        let mut s = base.clone();
        s.optimizer.objective = objective;
        let (t, opt) = telescope_for(&s).unwrap();
        let p = plan_with_telescope(&s, t, opt).unwrap();
        results.push((p.envelope_time_s, p.envelope_area, p.cycle_time_s.unwrap()));
    }
    let (area_run, time_run) = (results[0], results[1]);
    assert!(
        time_run.0 < area_run.0,
        "envelope time {time_run:?} vs {area_run:?}"
    );
    assert!(
        time_run.2 < area_run.2,
        "cycle time {time_run:?} vs {area_run:?}"
    );
    assert!(area_run.1 > time_run.1, "area {time_run:?} vs {area_run:?}");
}

/// With velocity limits only, the time-optimal cyclic profile rides the
/// envelope, so its revolution takes ∫dθ/envelope (scaled by the limit
/// fraction); the paper's 90% profile is slower, by at least 1/0.9.
#[test]
fn velocity_only_toppra_reaches_the_envelope_bound() {
    let mut s = spec("circle-paper");
    s.profile.method = ProfileMethod::Toppra;
    s.profile.limit_fraction = 1.0;
    let (t, opt) = telescope_for(&s).unwrap();
    let toppra = plan_with_telescope(&s, t.clone(), opt.clone()).unwrap();
    let bound = traversal_time(&toppra.envelope);
    let cycle = toppra.cycle_time_s.unwrap();
    assert!((cycle - bound).abs() < 2e-3 * bound, "{cycle} vs {bound}");
    let paper = plan_with_telescope(&spec("circle-paper"), t, opt).unwrap();
    assert!(
        paper.cycle_time_s.unwrap() > cycle / 0.9,
        "{:?} vs {cycle}",
        paper.cycle_time_s
    );
}

/// The paper's velocity-only setting at all of Table II with the
/// time-optimal profile plans, at Fourier orders 2 and 10: its sampled
/// trajectory keeps every velocity limit between the grid points too (the
/// profile rides the envelope everywhere; the grid points held under the
/// envelope's dips between them, or order 10 exceeded q4's limit by 0.15%
/// at 1,286 samples), and the revolution still takes the envelope's
/// traversal time within 0.5%.
#[test]
fn velocity_only_toppra_at_all_of_table_ii_plans_within_every_limit() {
    for order in [2, 10] {
        let mut s = spec("circle-paper");
        s.profile.method = ProfileMethod::Toppra;
        s.profile.limit_fraction = 1.0;
        s.profile.velocity_fraction = 1.0;
        s.telescope = crane_motions::telescope::TelescopeKind::Fourier { order };
        s.telescope_coefficients = None;
        let p = plan(&s).unwrap();
        assert!(
            p.violations.is_empty(),
            "order {order}: {:?}",
            p.violations.first()
        );
        let bound = traversal_time(&p.envelope);
        let cycle = p.cycle_time_s.unwrap();
        assert!(
            cycle >= bound * (1.0 - 1e-9),
            "order {order}: {cycle} vs {bound}"
        );
        assert!(cycle < bound * 1.005, "order {order}: {cycle} vs {bound}");
    }
}

/// The cyclic profile is what the middle revolution of the rest-to-rest
/// motion rides on.
#[test]
fn middle_revolution_rides_the_cyclic_profile() {
    let p = plan(&spec("circle")).unwrap();
    let tr = &p.trajectory;
    let two_pi = 2.0 * std::f64::consts::PI;
    let start = tr.theta[0];
    let time_at = |theta: f64| {
        let k = tr.theta.iter().position(|&t| t >= theta).unwrap();
        // linear interpolation between samples
        let (t0, t1) = (tr.theta[k - 1], tr.theta[k]);
        tr.t[k - 1] + tr.dt * (theta - t0) / (t1 - t0)
    };
    let middle = time_at(start + 2.0 * two_pi) - time_at(start + two_pi);
    let cycle = p.cycle_time_s.unwrap();
    assert!((middle - cycle).abs() < 0.01 * cycle, "{middle} vs {cycle}");
    // and the whole motion is one revolution of acceleration, one cruise, one
    // of braking: longer than three cruising revolutions
    assert!(tr.t[tr.t.len() - 1] > 3.0 * cycle);
}

#[test]
fn motion_without_rest_starts_at_speed() {
    let mut s = spec("circle");
    s.motion.start_from_rest = false;
    s.profile.method = ProfileMethod::Toppra;
    let p = plan(&s).unwrap();
    assert!(
        p.trajectory.theta_dot[0] > 0.5,
        "{}",
        p.trajectory.theta_dot[0]
    );
    assert!(p.violations.is_empty());
    let mut s = spec("circle-paper");
    s.motion.start_from_rest = false;
    let p = plan(&s).unwrap();
    assert!(p.trajectory.theta_dot[0] > 0.5);
    assert!(p.transitions.is_empty());
}

/// The paper's transitions (eq. 16) join the profile at 5% and 95% of the
/// span and meet position, velocity and acceleration there (eq. 17).
#[test]
fn paper_transitions_join_at_five_and_ninety_five_percent() {
    let p = plan(&spec("circle-paper")).unwrap();
    assert_eq!(p.transitions.len(), 2);
    let two_pi = 2.0 * std::f64::consts::PI;
    let start = -std::f64::consts::PI;
    assert!((p.transitions[0].theta_join - (start + 0.05 * two_pi)).abs() < 1e-9);
    let end = start + 3.0 * two_pi;
    assert!((p.transitions[1].theta_join - (end - 0.05 * two_pi)).abs() < 1e-9);
    // θ, θ̇ continuous across both joins; θ̈ continuous up to the
    // piecewise-constant θ̈ of the gridded profile
    let pieces = &p.timeline.pieces;
    assert_eq!(pieces.len(), 3);
    let mut boundary = 0.0;
    for piece in &pieces[..2] {
        boundary += piece.duration();
        let (a, b) = (
            p.timeline.eval(boundary - 1e-9),
            p.timeline.eval(boundary + 1e-9),
        );
        assert!((a.theta - b.theta).abs() < 1e-7, "{a:?} {b:?}");
        assert!((a.theta_dot - b.theta_dot).abs() < 1e-6, "{a:?} {b:?}");
        assert!(
            (a.theta_ddot - b.theta_ddot).abs() < 0.05 * a.theta_ddot.abs().max(0.1),
            "{a:?} {b:?}"
        );
    }
}

#[test]
fn fixed_coefficients_skip_the_optimizer() {
    let mut s = spec("parabola");
    s.telescope_coefficients = Some(vec![0.7, 0.2, 0.7, 0.7, 1.4]);
    let p = plan(&s).unwrap();
    assert!(p.optimization.is_none());
    check_plan(&p);
}

/// The product specs plan jerk-limited motions: q̈ starts and ends at 0 and
/// is continuous (its change over one sample bounded by the jerk limit),
/// the jerk taken by finite differences of the sampled q̈ stays within
/// qddd_max, velocities within the velocity fraction, positions outside the
/// margin, and the motion is no faster than the acceleration-limited
/// time-optimal one at the same limits (which it cannot beat).
#[test]
fn product_specs_are_jerk_limited() {
    for name in ["circle", "parabola", "pile-to-bunk"] {
        let p = plan(&spec(name)).unwrap();
        assert_eq!(p.spec.profile.method, ProfileMethod::JerkLimited, "{name}");
        let l = &p.spec.crane.limits;
        let tr = &p.trajectory;
        let last = tr.t.len() - 1;
        let fv = p.spec.profile.velocity_fraction;
        let margin = p.spec.optimizer.limit_margin;
        for j in 0..4 {
            assert!(
                tr.qdd[0][j].abs() < 1e-9,
                "{name}: q̈{j} at start {}",
                tr.qdd[0][j]
            );
            assert!(
                tr.qdd[last][j].abs() < 1e-9,
                "{name}: q̈{j} at end {}",
                tr.qdd[last][j]
            );
            for k in 0..last {
                let fd = (tr.qdd[k + 1][j] - tr.qdd[k][j]) / tr.dt;
                assert!(
                    fd.abs() <= l.qddd_max[j] * (1.0 + 1e-6),
                    "{name}: joint {j} jerk {fd} at t = {} over {}",
                    tr.t[k],
                    l.qddd_max[j]
                );
            }
            for k in 0..=last {
                assert!(tr.qd[k][j] <= fv * l.qd_max[j] * (1.0 + 1e-9));
                assert!(tr.qd[k][j] >= fv * l.qd_min[j] * (1.0 + 1e-9));
                assert!(tr.qdd[k][j].abs() <= l.qdd_max[j] * (1.0 + 1e-9));
                let range = l.q_max[j] - l.q_min[j];
                // the optimizer enforces the margin on its grid; between its
                // points the path may come 0.1% of the range closer
                let kept = (tr.q[k][j] - l.q_min[j]).min(l.q_max[j] - tr.q[k][j]) / range;
                assert!(
                    kept >= margin - 1e-3,
                    "{name}: joint {j} {kept} from a limit"
                );
            }
        }
        let report = p.jerk.expect("jerk report");
        assert!(report.duration_s >= report.toppra_duration_s, "{name}");
        assert!((report.duration_s - (tr.duration() - tr.dt)).abs() <= tr.dt + 1e-9);
    }
}

/// Bad planner inputs: the whole of each limit (fraction 1)
/// validates between grid points; the evaluation budget is a cap; a motion
/// that ends at speed is not stamped past its end.
#[test]
fn full_limits_budget_cap_and_end_at_speed() {
    let mut s = spec("circle");
    s.profile.method = ProfileMethod::Toppra;
    s.profile.limit_fraction = 1.0;
    s.profile.velocity_fraction = 1.0;
    let p = plan(&s).unwrap();
    assert!(p.violations.is_empty(), "{:?}", p.violations.first());

    for (objective, budget) in [
        (Objective::Time, 200),
        (Objective::Cycle, 200),
        (Objective::Time, 37),
    ] {
        let mut s = spec("parabola");
        s.optimizer.objective = objective;
        s.optimizer.max_evaluations = budget;
        let (_, opt) = telescope_for(&s).unwrap();
        let spent = opt.unwrap().evaluations;
        assert!(
            spent <= budget,
            "{objective:?}: {spent} evaluations for a budget of {budget}"
        );
    }

    let mut s = spec("circle");
    s.profile.method = ProfileMethod::Toppra;
    s.motion.start_from_rest = false;
    let p = plan(&s).unwrap();
    let end = p.timeline.duration();
    assert!(
        p.trajectory.duration() <= end + 1e-9,
        "{} after {end}",
        p.trajectory.duration()
    );
    assert!(end - p.trajectory.duration() < p.trajectory.dt);
}

#[test]
fn plan_errors_keep_the_planner_error_as_their_source() {
    use std::error::Error as _;
    // the paper's printed parabola leaves the slew range (Section VII)
    let e = crane_motions::plan::plan_spec(&spec("parabola-paper")).unwrap_err();
    let text = e.to_string();
    assert!(text.starts_with(&spec("parabola-paper").origin), "{text}");
    let source = e
        .source()
        .and_then(|s| s.downcast_ref::<crane_motions::error::PlanError>())
        .expect("the PlanError is the source");
    assert!(
        matches!(
            source,
            crane_motions::error::PlanError::NoFeasibleTelescope { .. }
        ),
        "{source:?}"
    );
    assert!(text.ends_with(&source.to_string()), "{text}");
}

#[test]
fn a_missing_spec_keeps_the_io_error_as_its_source() {
    use std::error::Error as _;
    let e = MotionSpec::from_file(Path::new("/nonexistent/crane-motions/spec.toml")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/crane-motions/spec.toml: cannot read: "),
        "{e}"
    );
    let io = e
        .source()
        .and_then(|s| s.downcast_ref::<std::io::Error>())
        .expect("the io::Error is the source");
    assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
}
