//! Planning wall time of each default spec, optimization included
//! (`cargo bench -p crane-motions --bench plan`).

use crane_motions::plan::plan;
use crane_motions::spec::MotionSpec;
use criterion::{criterion_group, criterion_main, Criterion};

fn bench_specs(c: &mut Criterion) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("specs");
    let mut group = c.benchmark_group("plan");
    group.sample_size(10);
    for name in ["circle", "circle-paper", "parabola", "pile-to-bunk"] {
        let spec =
            MotionSpec::from_file(&dir.join(format!("{name}.toml"))).expect("default spec parses");
        group.bench_function(name, |b| {
            b.iter(|| plan(&spec).expect("default spec plans"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_specs);
criterion_main!(benches);
