//! Host time per `Controller::step` while running a table with four joints
//! and interpolation at 4 ticks per sample, with the paper's estimator
//! (Bezier segments of order 6) and with the pressure map (0.1 s windows)
//! (`cargo bench -p crane-core --features alloc,f64 --bench step`; criterion
//! reports the time of 1000 ticks and their throughput).

use crane_core::encode::{encode, EstimatorSpec, SegmentSpec, TableSpec, WindowSpec};
use crane_core::{
    Controller, JointPos, MotionTable, OperatorInputs, Pascal, SensorCalibration, SensorReadings,
    ValveCommand,
};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn table(map: bool) -> Vec<u8> {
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
        dp_allowed: [(Pascal::from_raw(-30_000_000), Pascal::from_raw(30_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        area_ratio_q15: crane_core::PLAIN_DP,
        positioning: crane_core::PositioningParams::default(),
        nominal_dp: vec![[Pascal::from_raw(1_000_000); 4]; samples],
        observed_joints: if map {
            0b1110
        } else {
            crane_core::table::ALL_JOINTS
        },
        filter_alpha_q16: 4_000,
        filter2_alpha_q16: 4_000,
        fingerprint: [0; 16],
        slew_reference_window: JointPos::from_f64(0.035),
        telescope_reference_window: JointPos::from_f64(0.03),
        band_mass: crane_core::Kilograms::from_raw(0),
        residual: crane_core::encode::ResidualSpec::default(),
        max_deviation_growth: [JointPos::from_raw(0); 4],
        control: crane_core::ControlMode::OpenLoop,
        load: Default::default(),
        oil: Default::default(),
        estimator: if map {
            EstimatorSpec::PressureMap {
                window_samples: 10,
                map_actuators: 0b1110,
                windows: {
                    let mut w = vec![
                        WindowSpec {
                            bias: [
                                JointPos::from_raw(0),
                                JointPos::from_raw(30),
                                JointPos::from_raw(-20),
                                JointPos::from_raw(5)
                            ],
                            gains: [
                                [0; 4],
                                [0, 1 << 20, -(1 << 19), 1 << 18],
                                [0, 1 << 19, 1 << 20, 0],
                                [0, 0, 1 << 18, 1 << 21]
                            ],
                            domain: [(Pascal::from_raw(-2_000_000), Pascal::from_raw(2_000_000));
                                4],
                            prior: [
                                [0; 4],
                                [0, 1 << 24, 0, 0],
                                [0, 0, 1 << 24, 0],
                                [0, 0, 0, 1 << 24]
                            ],
                            ..WindowSpec::default()
                        };
                        31
                    ];
                    // the rest window measures the start deviation: no prior
                    w[0].prior = [[0; 4]; 4];
                    w
                },
            }
        } else {
            EstimatorSpec::PaperBezier(vec![SegmentSpec {
                start: 0,
                end: samples as u32,
                actuator: 1,
                dp_low: Pascal::from_raw(0),
                dp_high: Pascal::from_raw(10_000_000),
                control_points: std::array::from_fn(|j| points(0.4 + 0.1 * j as f64)),
            }])
        },
    })
    .expect("bench table encodes")
}

fn bench_step(c: &mut Criterion) {
    for (name, map) in [("step_x1000", false), ("step_x1000_pressure_map", true)] {
        bench_kind(c, name, &table(map));
    }
}

fn bench_kind(c: &mut Criterion, name: &str, bytes: &[u8]) {
    let enable = OperatorInputs {
        enable: true,
        slew_reference: true,
        telescope_reference: true,
        ..OperatorInputs::default()
    };
    let start = OperatorInputs {
        start: true,
        ..enable
    };
    let mut group = c.benchmark_group("controller");
    group.throughput(Throughput::Elements(1000));
    group.bench_function(name, |b| {
        b.iter(|| {
            let table = MotionTable::parse(bytes).expect("valid");
            let mut ctl = Controller::new(table, 2_500).expect("valid period");
            let mut r = SensorReadings {
                counts: [1500; 8],
                oil_counts: 0,
            };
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
