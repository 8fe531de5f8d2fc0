//! Physical invariants of the simulated crane: valve sizing reproduces the
//! Table II velocities within ±15% in mid-range configurations; a crane
//! with closed valves holds its load apart from leakage drift; steady
//! chamber pressures balance the gravity moment; halving the step changes
//! the result by less than a stated tolerance; end-stop contact and relief
//! opening at the default (largest) step agree with fixed 0.25 ms steps.

use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::sim::plant::{Plant, PlantState, DEFAULT_DT};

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

/// Tick `k` of 2 s of varying valve commands (10 ms ticks).
fn varying_command(k: usize) -> [f64; 4] {
    let t = k as f64 * 0.01;
    [
        0.6 * (2.0 * t).sin(),
        0.8 * (1.3 * t).cos(),
        -0.7 * (1.7 * t).sin(),
        0.5 * (2.3 * t).sin(),
    ]
}

fn run(dt: f64) -> PlantState {
    let (plant, _) = plant();
    let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
    for k in 0..200 {
        plant
            .advance(&mut s, &varying_command(k), 0.01, dt)
            .unwrap();
    }
    s
}

/// Every joint of `a` and `b` within `dq` (rad or m), every chamber within
/// `dp` [Pa].
fn assert_close(a: &PlantState, b: &PlantState, dq: f64, dp: f64) {
    for j in 0..4 {
        assert!(
            (a.q[j] - b.q[j]).abs() < dq,
            "joint {j}: {} vs {}",
            a.q[j],
            b.q[j]
        );
        assert!(
            (a.pa[j] - b.pa[j]).abs() < dp,
            "pa {j}: {} vs {}",
            a.pa[j],
            b.pa[j]
        );
        assert!(
            (a.pb[j] - b.pb[j]).abs() < dp,
            "pb {j}: {} vs {}",
            a.pb[j],
            b.pb[j]
        );
    }
}

/// 2 s of varying commands: the default largest step (10 ms) and half of
/// it agree within 2e-4 rad (m) on every joint and 0.2 MPa on every
/// chamber.
#[test]
fn halving_the_step_changes_the_result_by_less_than_the_tolerance() {
    assert_close(&run(DEFAULT_DT), &run(DEFAULT_DT / 2.0), 2e-4, 2e5);
}

#[test]
fn too_long_a_fixed_step_is_reported_as_unstable() {
    let (plant, _) = plant();
    let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
    let e = (0..20)
        .try_for_each(|_| plant.step(&mut s, &[1.0, 1.0, 1.0, 1.0], 0.05))
        .unwrap_err();
    assert!(e.to_string().contains("integrator became unstable"), "{e}");
}

/// The integrator halves a largest step of 50 ms (ρ·h ≈ 10 at rest) where
/// the physics needs it: the result agrees with fixed 0.25 ms steps.
#[test]
fn a_largest_step_beyond_stability_is_halved_where_needed() {
    let (plant, _) = plant();
    let run = |dt: f64| {
        let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
        plant
            .advance(&mut s, &[0.5, 0.5, -0.5, 0.5], 1.0, dt)
            .unwrap();
        s
    };
    let (a, b) = (run(0.05), run(2.5e-4));
    for j in 0..4 {
        assert!(
            (a.q[j] - b.q[j]).abs() < 1e-3,
            "joint {j}: {} vs {}",
            a.q[j],
            b.q[j]
        );
    }
}

/// The largest |difference| of q (rad or m) and of the chamber pressures
/// [Pa] of joint `j` between two runs of the same ticks.
fn largest_difference(a: &[PlantState], b: &[PlantState], j: usize) -> (f64, f64) {
    a.iter().zip(b).fold((0.0, 0.0), |(dq, dp), (x, y)| {
        (
            dq.max((x.q[j] - y.q[j]).abs()),
            dp.max((x.pa[j] - y.pa[j]).abs())
                .max((x.pb[j] - y.pb[j]).abs()),
        )
    })
}

/// 10 ms ticks of `u(tick)` from rest at `q0`, integrated with largest step
/// `dt`: the state after every tick.
fn ticks(
    plant: &Plant,
    q0: [f64; 4],
    n: usize,
    u: impl Fn(usize) -> [f64; 4],
    dt: f64,
) -> Vec<PlantState> {
    let mut s = plant.at_rest(q0, 2e6);
    (0..n)
        .map(|k| {
            plant.advance(&mut s, &u(k), 0.01, dt).unwrap();
            s
        })
        .collect()
}

/// The telescope driven out at full opening into its end stop for 1.5 s:
/// the stop holds it within its margin while the piston-side chamber rises
/// to the pump pressure, and the default step (10 ms, halved on contact)
/// agrees with fixed 0.25 ms steps within 1 mm and 0.5 MPa throughout.
#[test]
fn end_stop_contact_agrees_with_the_fine_step() {
    let (plant, crane) = plant();
    let margin = plant.hydraulics.params.end_stops.margin;
    let supply = plant.hydraulics.params.supply.pressure_pa;
    let q_max = crane.limits.q_max[3];
    let q0 = [0.0, 0.5, -1.4, q_max - 0.05];
    let run = |dt| ticks(&plant, q0, 150, |_| [0.0, 0.0, 0.0, 1.0], dt);
    let (fast, fine) = (run(DEFAULT_DT), run(2.5e-4));
    let last = fine.last().unwrap();
    // beyond the limit (in the stop's margin), compressed by at most 1 mm
    assert!(last.q[3] > q_max, "{} vs limit {q_max}", last.q[3]);
    assert!(last.q[3] < q_max + margin + 1e-3, "{}", last.q[3]);
    assert!(
        (last.pa[3] - supply).abs() < 5e5,
        "{} vs supply {supply}",
        last.pa[3]
    );
    let (dq, dp) = largest_difference(&fast, &fine, 3);
    assert!(dq < 1e-3 && dp < 5e5, "q4 {dq} m, pressure {dp} Pa");
}

/// The slew at full speed for 1 s, then its valve closed, with the port
/// reliefs at 12 MPa: accelerating and then braking the slew's inertia
/// lifts a chamber above the relief setting, and the relief opens and
/// caps it. The default step (halved at the relief) agrees with fixed
/// 0.25 ms steps within 1 mrad and 0.2 MPa throughout (without the relief
/// rule it misses by 0.5 MPa).
#[test]
fn relief_opening_agrees_with_the_fine_step() {
    let crane = Crane::umea_lab();
    let mut params = PlantParams::default_lab();
    params.supply.relief_pa = 12e6;
    let plant = Plant::new(&params, &crane);
    let q0 = [-0.8, 0.5, -1.4, 0.5];
    let u = |k: usize| {
        if k < 100 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            [0.0; 4]
        }
    };
    let run = |dt| ticks(&plant, q0, 200, u, dt);
    let (fast, fine) = (run(DEFAULT_DT), run(2.5e-4));
    let braking_peak = fine[100..]
        .iter()
        .map(|s| s.pa[0].max(s.pb[0]))
        .fold(0.0, f64::max);
    assert!(
        braking_peak > 12e6 && braking_peak < 12.5e6,
        "braking peak {braking_peak} Pa"
    );
    let (dq, dp) = largest_difference(&fast, &fine, 0);
    assert!(dq < 1e-3 && dp < 2e5, "q1 {dq} rad, pressure {dp} Pa");
}

/// The integrator's held quantities (the rigid body over the tick, the
/// bias torques over each step) against an RK4 that evaluates the whole
/// rigid body at every stage (`Plant::derivative`), at fixed 0.5 ms steps:
/// 2 s of varying commands agree within 1e-4 rad (m) on every joint, a
/// tenth of the simulator's 1 mrad accuracy target, and 20 kPa on every chamber, the
/// transducers' noise (measured: 1.5e-5 rad and 0.7 kPa).
#[test]
fn held_rigid_body_terms_agree_with_evaluating_them_at_every_stage() {
    let (plant, _) = plant();
    let exact = {
        let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
        let h = 5e-4;
        for k in 0..200 {
            let input = plant.valve_input(&mut s, &varying_command(k));
            for _ in 0..20 {
                let f = |x: &PlantState| plant.derivative(x, &input).unwrap();
                let add = |x: &PlantState, d: &PlantState, c: f64| {
                    let mut y = *x;
                    for j in 0..4 {
                        y.q[j] += c * d.q[j];
                        y.qd[j] += c * d.qd[j];
                        y.pa[j] += c * d.pa[j];
                        y.pb[j] += c * d.pb[j];
                        y.spool[j] += c * d.spool[j];
                    }
                    y
                };
                let k1 = f(&s);
                let k2 = f(&add(&s, &k1, h / 2.0));
                let k3 = f(&add(&s, &k2, h / 2.0));
                let k4 = f(&add(&s, &k3, h));
                let mut next = add(
                    &add(&add(&add(&s, &k1, h / 6.0), &k2, h / 3.0), &k3, h / 3.0),
                    &k4,
                    h / 6.0,
                );
                // the plant's cavitation floor, 10 kPa
                for j in 0..4 {
                    next.pa[j] = next.pa[j].max(1e4);
                    next.pb[j] = next.pb[j].max(1e4);
                }
                s = next;
            }
        }
        s
    };
    assert_close(&run(DEFAULT_DT), &exact, 1e-4, 2e4);
}
