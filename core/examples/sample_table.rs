//! Writes a small valid motion table (60 samples, two estimator segments),
//! e.g. to seed the fuzzer's corpus:
//! `cargo run -p crane-core --features alloc --example sample_table -- FILE`.

use crane_core::encode::{encode, SegmentSpec, TableSpec};
use crane_core::{JointPos, Pascal, SensorCalibration, ValveCommand};

fn main() -> std::process::ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: sample_table FILE");
        return std::process::ExitCode::FAILURE;
    };
    let samples = 60usize;
    let line = |a: f64, b: f64| {
        vec![
            JointPos::from_f64(a),
            JointPos::from_f64(0.5 * (a + b)),
            JointPos::from_f64(b),
        ]
    };
    let spec = TableSpec {
        name: "sample".into(),
        table_period_us: 10_000,
        valve_commands: (0..samples)
            .map(|k| {
                std::array::from_fn(|v| ValveCommand::from_f64(((k * (v + 1)) as f64 * 0.05).sin()))
            })
            .collect(),
        nominal_stride: 4,
        nominal: (0..(samples - 1) / 4 + 1)
            .map(|r| [JointPos::from_f64(0.01 * r as f64); 4])
            .collect(),
        initial: [JointPos(0); 4],
        start_tolerance: [JointPos::from_f64(0.05); 4],
        max_deviation: [JointPos::from_f64(0.2); 4],
        deviation_ticks: 5,
        dp_allowed: [(Pascal(-25_000_000), Pascal(25_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        segments: vec![
            SegmentSpec {
                start: 0,
                end: 30,
                actuator: 1,
                dp_low: Pascal(-1_000_000),
                dp_high: Pascal(4_000_000),
                control_points: std::array::from_fn(|_| line(0.0, 0.15)),
            },
            SegmentSpec {
                start: 30,
                end: 60,
                actuator: 2,
                dp_low: Pascal(0),
                dp_high: Pascal(3_000_000),
                control_points: std::array::from_fn(|_| line(0.15, 0.3)),
            },
        ],
    };
    match encode(&spec)
        .map_err(|e| e.to_string())
        .and_then(|b| std::fs::write(&path, b).map_err(|e| e.to_string()))
    {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
