//! The rated load, checked against the simulator itself: the holding
//! pressure the rating computes from the rigid body's inverse dynamics is
//! the one the plant settles to at rest (another code path: the plant's
//! gravity torques and its own force balance); the bake's closed-loop
//! tracking at the plant file's rated tip mass keeps 20% margin to the
//! relief along the limiting motion, and at the rigid body's rating it
//! opens the relief (why the tracked rating is needed).

use crane_motions::crane::Crane;
use crane_motions::trajectory::Trajectory;
use crane_sim::params::PlantParams;
use crane_sim::sim::cranes;
use crane_sim::sim::plant::Plant;
use crane_sim::studies::envelope::{
    largest_payload, pressure_limits, rate, rated_payload_kg, tracked_peak,
};

/// A trajectory of one sample at rest at `q`.
fn at_rest(q: [f64; 4]) -> Trajectory {
    Trajectory {
        dt: 0.01,
        t: vec![0.0],
        theta: vec![0.0],
        theta_dot: vec![0.0],
        theta_ddot: vec![0.0],
        q: vec![q],
        qd: vec![[0.0; 4]],
        qdd: vec![[0.0; 4]],
        qddd: vec![[0.0; 4]],
        tip: vec![[0.0; 3]],
    }
}

#[test]
fn the_rated_holding_pressure_is_the_plants_own_at_rest() {
    let crane = Crane::umea_lab();
    let lab = cranes::build("lab", &PlantParams::default_lab(), &crane).unwrap();
    let (relief, _) = pressure_limits(&lab.params);
    let back = lab.params.valves.min_back_pressure_pa;
    // the outer boom stretched out, the inner boom at mid-range: the load
    // hangs far out
    for q in [[0.0, 0.3, -0.6, 1.2], [0.5, 0.8, -1.4, 0.4]] {
        let limit = largest_payload(&lab.params, &lab.plant, &at_rest(q), relief);
        let at = limit.limiting.expect("some chamber limits the load");
        let mut p = lab.params.clone();
        p.payload_kg = limit.payload_kg;
        let plant = Plant::build(&p, &crane, &PlantParams::default_lab());
        // the plant at rest with the unloaded chamber at the back pressure
        let s = plant.at_rest(q, back);
        let loaded = if at.chamber == 'A' {
            s.pa[at.joint]
        } else {
            s.pb[at.joint]
        };
        assert!(
            (loaded / relief - 1.0).abs() < 1e-3,
            "{q:?}: joint {} chamber {} at {:.0} kg holds {loaded:.0} Pa, limit {relief:.0}",
            at.joint,
            at.chamber,
            limit.payload_kg
        );
    }
}

#[test]
fn tracking_at_the_rated_load_keeps_the_margin_and_the_rigid_bodys_rating_does_not() {
    let crane = Crane::umea_lab();
    let nominal = PlantParams::default_lab();
    let lab = cranes::build("lab", &nominal, &crane).unwrap();
    let spec = crane_motions::spec::MotionSpec::from_file(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../motions/specs/pile-to-bunk.toml"
    )))
    .unwrap();
    let traj = crane_motions::plan::plan_within_limits(&spec)
        .unwrap()
        .trajectory;
    let (relief, _) = pressure_limits(&lab.params);
    let stated = lab.params.envelope.unwrap().rated_payload_kg;
    // at the plant file's rated tip mass the tracked crane keeps 20% margin
    let (peak, at) = tracked_peak(&lab.params, &nominal, &crane, &traj, stated).unwrap();
    assert!(peak <= relief, "{stated} kg: peak {peak:.0} Pa at {at:?}");
    // at the rigid body's own rating it does not: lowering the outer boom's
    // overrunning load rings the boom past the 20% margin (undamped
    // tracking opened the relief itself; the booms' damping keeps it
    // below, 18.2 of 21 MPa)
    let rigid = rated_payload_kg(&rate(
        &lab.params,
        &lab.plant,
        &[("pile-to-bunk".into(), traj.clone())],
    ));
    assert!(rigid > 1.5 * stated, "{rigid}");
    let (peak, at) = tracked_peak(&lab.params, &nominal, &crane, &traj, rigid).unwrap();
    assert!(peak > relief, "{rigid} kg: peak {peak:.0} Pa at {at:?}");
    assert_eq!((at.joint, at.chamber), (2, 'A'));
}
