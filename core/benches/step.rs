//! Host time per `Controller::step` while running a table with four joints,
//! estimator segments of order 6 and interpolation at 4 ticks per sample
//! (`cargo bench -p crane-core --features alloc --bench step`; criterion
//! reports the time of 1000 ticks and their throughput).

use crane_core::encode::{encode, EstimatorSpec, SegmentSpec, TableSpec};
use crane_core::{
    Controller, JointPos, MotionTable, OperatorInputs, Pascal, SensorCalibration, SensorReadings,
    ValveCommand,
};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn table() -> Vec<u8> {
    let samples = 300;
    let points = |a: f64| {
        (0..7)
            .map(|i| JointPos::from_f64(a + 0.01 * f64::from(i)))
            .collect::<Vec<_>>()
    };
    encode(&TableSpec {
        name: "bench".into(),
        table_period_us: 10_000,
        valve_commands: (0..samples)
            .map(|k| std::array::from_fn(|v| ValveCommand::from_f64(((k + v) as f64 * 0.01).sin())))
            .collect(),
        nominal_stride: 1,
        nominal: vec![[JointPos::from_f64(0.5); 4]; samples],
        initial: [JointPos::from_f64(0.5); 4],
        start_tolerance: [JointPos::from_f64(10.0); 4],
        max_deviation: [JointPos::from_f64(10.0); 4],
        deviation_ticks: 5,
        dp_allowed: [(Pascal(-30_000_000), Pascal(30_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        nominal_dp: vec![[Pascal(1_000_000); 4]; samples],
        observed_joints: crane_core::table::ALL_JOINTS,
        filter_alpha_q16: 4_000,
        filter2_alpha_q16: 4_000,
        fingerprint: [0; 16],
        estimator: EstimatorSpec::PaperBezier(vec![SegmentSpec {
            start: 0,
            end: samples as u32,
            actuator: 1,
            dp_low: Pascal(0),
            dp_high: Pascal(10_000_000),
            control_points: std::array::from_fn(|j| points(0.4 + 0.1 * j as f64)),
        }]),
    })
    .expect("bench table encodes")
}

fn bench_step(c: &mut Criterion) {
    let bytes = table();
    let enable = OperatorInputs {
        enable: true,
        ..OperatorInputs::default()
    };
    let start = OperatorInputs {
        start: true,
        ..enable
    };
    let mut group = c.benchmark_group("controller");
    group.throughput(Throughput::Elements(1000));
    group.bench_function("step_x1000", |b| {
        b.iter(|| {
            let table = MotionTable::parse(&bytes).expect("valid");
            let mut ctl = Controller::new(table, 2_500).expect("valid period");
            let mut r = SensorReadings { counts: [1500; 8] };
            ctl.step(&r, enable);
            ctl.step(&r, start);
            let mut acc = 0i32;
            for k in 0..1000u16 {
                r.counts[2] = 1200 + (k % 400);
                let out = ctl.step(std::hint::black_box(&r), enable);
                acc = acc.wrapping_add(i32::from(out.valves[1].raw()));
            }
            acc
        })
    });
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
