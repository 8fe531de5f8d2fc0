use crane_sim::replays::replay::{replay, ReplayLog, Scenario, ValveFault, ValveFaultKind};
use crane_sim::sim::conditions::Conditions;
use rand::{Rng, SeedableRng};
fn growth(log: &ReplayLog) -> Vec<([f64; 2], f64)> {
    let mut e0 = None;
    let mut out = vec![];
    for t in log
        .ticks
        .iter()
        .filter(|t| t.state == crane_core::State::Running)
    {
        let (Some(e), Some(n), Some(tn)) = (t.estimate, t.q_nominal, t.tip_nominal) else {
            continue;
        };
        let d = [e[1] - n[1], e[2] - n[2]];
        let d0 = *e0.get_or_insert(d);
        let tip =
            ((t.tip[0] - tn[0]).powi(2) + (t.tip[1] - tn[1]).powi(2) + (t.tip[2] - tn[2]).powi(2))
                .sqrt();
        out.push(([d[0] - d0[0], d[1] - d0[1]], tip));
    }
    out
}
fn main() {
    let crane = crane_motions::crane::Crane::umea_lab();
    let nominal = crane_sim::params::PlantParams::default_lab();
    let lab = crane_sim::sim::cranes::build("lab", &nominal, &crane).unwrap();
    for motion in ["circle", "parabola", "parabola-trim", "pile-to-bunk"] {
        let table = crane_sim::build::signing::read_table(std::path::Path::new(&format!(
            "motions/library/{motion}.bin"
        )))
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut gmax = [0.0f64; 2];
        for run in 0..200u64 {
            let kg = rng.gen_range(72.0..220.0);
            let oil = rng.gen_range(20.0..70.0);
            let start: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-0.02..0.02));
            let c = Conditions {
                payload_kg: Some(kg),
                oil_temperature_c: Some(oil),
                ..Conditions::default()
            };
            let plant = lab.under(&c, &nominal, "").unwrap().plant;
            let mut sensors = lab.sensors(9000 + run);
            let log = replay(&table, &plant, &mut sensors, start, &Scenario::NOMINAL).unwrap();
            if log.final_state != crane_core::State::Finished {
                continue;
            }
            for (g, _) in growth(&log) {
                for j in 0..2 {
                    gmax[j] = gmax[j].max(g[j].abs());
                }
            }
        }
        let mut line = format!(
            "{motion}: healthy growth max q2 {:.4} q3 {:.4};",
            gmax[0], gmax[1]
        );
        for valve in [1usize, 2] {
            for gain in [0.7, 0.85] {
                let scenario = Scenario {
                    valve_faults: vec![ValveFault {
                        valve,
                        from_tick: Scenario::NOMINAL.start_at,
                        kind: ValveFaultKind::Weak { gain },
                    }],
                    ..Scenario::NOMINAL
                };
                let mut sensors = lab.sensors(77);
                let log = replay(&table, &lab.plant, &mut sensors, [0.0; 4], &scenario).unwrap();
                let g = growth(&log);
                let hit = g
                    .iter()
                    .position(|(d, _)| d[0].abs() > gmax[0] * 1.2 || d[1].abs() > gmax[1] * 1.2);
                let tipmax = g.iter().map(|x| x.1).fold(0.0, f64::max);
                line += &format!(
                    " v{valve}@{gain}: {} tip at growth-trip {} (run tip max {:.3});",
                    log.fault.clone().unwrap_or("fin".into()),
                    hit.map_or("never".into(), |k| format!("{:.3} at tick {k}", g[k].1)),
                    tipmax
                );
            }
        }
        println!("{line}");
    }
}
