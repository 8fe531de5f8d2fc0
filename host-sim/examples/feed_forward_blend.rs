//! The study behind the bake's load points (`BakeSettings::load_points`):
//! the feed-forward of each library motion recorded on the lab crane at
//! two tip masses, blended halfway, played open loop at the mass between
//! them, against the table recorded at that mass and against the lighter
//! recording alone (largest tip deviation from the plan).
//! Run from the repository root:
//! `cargo run --release -p crane-sim --example feed_forward_blend`.

use crane_sim::sim::plant::{Plant, REST_PRELOAD_PA};
fn main() {
    let crane = crane_motions::crane::Crane::umea_lab();
    let nominal = crane_sim::params::PlantParams::default_lab();
    let lab = crane_sim::sim::cranes::build("lab", &nominal, &crane).unwrap();
    let model = Plant::new(&nominal, &crane);
    let plant_at = |kg: f64| {
        let mut p = lab.params.clone();
        p.payload_kg = kg;
        Plant::build(&p, &crane, &nominal)
    };
    for m in ["circle", "parabola", "pile-to-bunk"] {
        let spec = crane_motions::spec::MotionSpec::from_file(std::path::Path::new(&format!(
            "motions/specs/{m}.toml"
        )))
        .unwrap();
        let traj = crane_motions::plan::plan_within_limits(&spec)
            .unwrap()
            .trajectory;
        let rec = |kg: f64| {
            crane_sim::sim::sim_sessions::track(
                &model,
                &plant_at(kg),
                &traj,
                &crane_sim::build::bake::BakeSettings::default(),
            )
            .unwrap()
            .commands
        };
        let open = |plant: &Plant, cmds: &Vec<[f64; 4]>| {
            let mut s = plant.at_rest(traj.q[0], REST_PRELOAD_PA);
            let mut worst: f64 = 0.0;
            for (k, u) in cmds.iter().enumerate() {
                let tip = plant.chain.tip(&s.q);
                let tn = plant.chain.tip(&traj.q[k.min(traj.q.len() - 1)]);
                worst = worst.max((tip - tn).norm());
                plant.advance(&mut s, u, traj.dt, plant.step_s).unwrap();
            }
            worst
        };
        for (lo, hi) in [(72.0, 146.0), (146.0, 220.0), (72.0, 220.0)] {
            let (a, b) = (rec(lo), rec(hi));
            let mid = 0.5 * (lo + hi);
            let c = rec(mid);
            let blend: Vec<[f64; 4]> = a
                .iter()
                .zip(&b)
                .map(|(x, y)| std::array::from_fn(|j| 0.5 * (x[j] + y[j])))
                .collect();
            let p = plant_at(mid);
            println!("{m} at {mid} kg: own table {:.1} mm, blend of {lo}/{hi} {:.1} mm, table of {lo} {:.1} mm", 1e3*open(&p, &c), 1e3*open(&p, &blend), 1e3*open(&p, &a));
        }
    }
}
