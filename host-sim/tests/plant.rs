//! Physical invariants of the simulated crane: valve sizing reproduces the
//! Table II velocities within ±15% in mid-range configurations; a crane
//! with closed valves holds its load apart from leakage drift; steady
//! chamber pressures balance the gravity moment; halving the step changes
//! the result by less than a stated tolerance.

use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::plant::{Plant, PlantState, DEFAULT_DT};

fn plant() -> (Plant, Crane) {
    let crane = Crane::umea_lab();
    (Plant::new(&PlantParams::default_lab(), &crane), crane)
}

/// Mid-range: three configurations across the middle fifth of every
/// joint's range (the motion during the measurement stays inside the
/// middle half).
fn mid_range_configs(crane: &Crane) -> Vec<[f64; 4]> {
    let l = &crane.limits;
    [0.4, 0.5, 0.6]
        .iter()
        .map(|f| std::array::from_fn(|j| l.q_min[j] + f * (l.q_max[j] - l.q_min[j])))
        .collect()
}

#[test]
fn full_opening_reproduces_table_ii_velocities_within_15_percent() {
    let (plant, crane) = plant();
    let mut worst: f64 = 0.0;
    for q0 in mid_range_configs(&crane) {
        for j in 0..4 {
            for (u, rated) in [
                (1.0, crane.limits.qd_max[j]),
                (-1.0, crane.limits.qd_min[j]),
            ] {
                let mut s = plant.at_rest(q0, 2e6);
                let mut cmd = [0.0; 4];
                cmd[j] = u;
                // spool, pressure and (slew) inertia transients settle within
                // ~0.45 s; then average over 0.3 s (no joint reaches a limit)
                plant.advance(&mut s, &cmd, 0.45, DEFAULT_DT).unwrap();
                let start = s.q[j];
                plant.advance(&mut s, &cmd, 0.3, DEFAULT_DT).unwrap();
                let mean = (s.q[j] - start) / 0.3;
                let ratio = mean / rated;
                worst = worst.max((ratio - 1.0).abs());
                assert!(
                    (0.85..=1.15).contains(&ratio),
                    "joint {j} u {u} at {q0:?}: {mean:.4} vs rated {rated} (ratio {ratio:.3})"
                );
            }
        }
    }
    println!(
        "worst velocity deviation from Table II: {:.1}%",
        100.0 * worst
    );
}

#[test]
fn closed_valves_hold_the_load_apart_from_leakage_drift() {
    let (plant, crane) = plant();
    for q0 in mid_range_configs(&crane) {
        let mut s = plant.at_rest(q0, 2e6);
        plant.advance(&mut s, &[0.0; 4], 10.0, DEFAULT_DT).unwrap();
        for j in 0..4 {
            // leakage 2e-14 m³/(s·Pa) across ≤ 15 MPa over ≥ 1.9e-3 m² drifts
            // < 0.2 mm/s: under 3 mrad (or mm) in 10 s
            assert!(
                (s.q[j] - q0[j]).abs() < 3e-3,
                "joint {j} drifted {}",
                s.q[j] - q0[j]
            );
            assert!(s.qd[j].abs() < 2e-4, "joint {j} still moving {}", s.qd[j]);
        }
    }
}

#[test]
fn steady_pressures_balance_the_gravity_moment() {
    let (plant, _) = plant();
    let q0 = [0.1, 0.6, -1.3, 0.9];
    let mut s = plant.at_rest(q0, 2e6);
    // disturb: move a little, then close the valves and let it settle
    plant
        .advance(&mut s, &[0.3, 0.4, -0.3, 0.3], 0.3, DEFAULT_DT)
        .unwrap();
    plant.advance(&mut s, &[0.0; 4], 3.0, DEFAULT_DT).unwrap();
    let gravity = plant.chain.gravity_torques(&s.q);
    for j in 1..4 {
        let act = &plant.hydraulics.actuators[j];
        let (_, arm) = act.geometry.at(s.q[j]);
        let hydraulic = arm * (s.pa[j] * act.area_a - s.pb[j] * act.area_b);
        // Coulomb friction may hold part of the load at rest
        let friction = arm * act.friction_coulomb;
        assert!(
            (hydraulic - gravity[j]).abs() <= friction + 1e-3 * gravity[j].abs(),
            "joint {j}: hydraulic {hydraulic:.1} vs gravity {:.1} (friction band {friction:.1})",
            gravity[j]
        );
    }
}

fn run(dt: f64) -> PlantState {
    let (plant, _) = plant();
    let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
    for k in 0..200 {
        let t = k as f64 * 0.01;
        let u = [
            0.6 * (2.0 * t).sin(),
            0.8 * (1.3 * t).cos(),
            -0.7 * (1.7 * t).sin(),
            0.5 * (2.3 * t).sin(),
        ];
        plant.advance(&mut s, &u, 0.01, dt).unwrap();
    }
    s
}

/// 2 s of varying commands: the default step (1 ms) and half of it agree
/// within 2e-4 rad (m) on every joint and 0.2 MPa on every chamber.
#[test]
fn halving_the_step_changes_the_result_by_less_than_the_tolerance() {
    let a = run(DEFAULT_DT);
    let b = run(DEFAULT_DT / 2.0);
    for j in 0..4 {
        assert!(
            (a.q[j] - b.q[j]).abs() < 2e-4,
            "joint {j}: {} vs {}",
            a.q[j],
            b.q[j]
        );
        assert!(
            (a.pa[j] - b.pa[j]).abs() < 2e5,
            "pa {j}: {} vs {}",
            a.pa[j],
            b.pa[j]
        );
        assert!(
            (a.pb[j] - b.pb[j]).abs() < 2e5,
            "pb {j}: {} vs {}",
            a.pb[j],
            b.pb[j]
        );
    }
}

#[test]
fn too_long_a_step_is_reported_as_unstable() {
    let (plant, _) = plant();
    let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
    let e = plant
        .advance(&mut s, &[1.0, 1.0, 1.0, 1.0], 1.0, 0.05)
        .unwrap_err();
    assert!(e.to_string().contains("integrator became unstable"), "{e}");
}
