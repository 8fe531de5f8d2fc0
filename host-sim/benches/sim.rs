//! Simulator speed (`cargo bench -p crane-sim --bench sim`): one simulated
//! second of the plant under varying commands at the default step, and one
//! open-loop replay of the parabola baked on the lab crane through
//! crane-core (2 s armed at rest, then the motion). The CLI's
//! `crane-sim bench` prints the real-time factor and Monte Carlo throughput.

use crane_motions::crane::Crane;
use crane_motions::spec::MotionSpec;
use crane_sim::build::bake::BakeSettings;
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::{replay, Scenario};
use crane_sim::sim::cranes;
use crane_sim::sim::plant::{Plant, DEFAULT_DT};
use crane_sim::sim::sim_sessions::bake;
use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let params = PlantParams::default_lab();
    let plant = Plant::new(&params, &Crane::umea_lab());
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.bench_function("plant_1s", |b| {
        b.iter(|| {
            let mut s = plant.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
            for k in 0..100 {
                let t = k as f64 * 0.01;
                let u = [
                    0.3 * t.sin(),
                    0.4 * (0.7 * t).sin(),
                    -0.4 * t.sin(),
                    0.3 * (1.3 * t).sin(),
                ];
                plant.advance(&mut s, &u, 0.01, DEFAULT_DT).expect("stable");
            }
            s.q
        })
    });
    let spec = MotionSpec::from_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/specs/parabola.toml"),
    )
    .expect("spec");
    let lab = cranes::build("lab", &params, &Crane::umea_lab()).expect("lab crane");
    let baked = bake(&spec, &plant, &lab, &BakeSettings::default(), [0; 16]).expect("bakes");
    group.bench_function("replay_parabola", |b| {
        b.iter(|| {
            let mut sensors = lab.sensors(7);
            replay(
                &baked.table,
                &lab.plant,
                &mut sensors,
                [0.0; 4],
                &Scenario::NOMINAL,
            )
            .expect("replays")
            .ticks
            .len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
