//! Writes a small valid motion table (60 samples, two Bezier estimator
//! segments; with `--map`, a pressure-map estimator of 4 windows instead).
//! With `--fuzz-seed` the file starts with the fuzz target's mode byte
//! (1: fix the CRC before parsing), to seed the fuzzer's corpus:
//! `cargo run -p crane-core --features alloc,f64 --example sample_table -- --fuzz-seed FILE`.
//! With `--loose` the table is well formed but its deviation limit (64 rad)
//! loosens the firmware's safety limits: the firmware build must refuse it
//! (`firmware/scripts/bad-library.sh`). With `--sign KEYFILE` the table is
//! signed with the key in KEYFILE (64 hex digits, `#` comments: the format
//! of `keys/development-signing-key.txt`), as the bake signs.

use crane_core::encode::{encode, EstimatorSpec, SegmentSpec, TableSpec, WindowSpec};
use crane_core::{JointPos, Pascal, SensorCalibration, ValveCommand};

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let map = args.iter().any(|a| a == "--map");
    let fuzz_seed = args.iter().any(|a| a == "--fuzz-seed");
    let loose = args.iter().any(|a| a == "--loose");
    let key_file = args
        .iter()
        .position(|a| a == "--sign")
        .and_then(|i| args.get(i + 1).cloned());
    let Some(path) = args
        .iter()
        .enumerate()
        .find(|(i, a)| {
            !a.starts_with("--")
                && args.get(i.wrapping_sub(1)).map(String::as_str) != Some("--sign")
        })
        .map(|(_, a)| a.clone())
    else {
        eprintln!("usage: sample_table [--map] [--fuzz-seed] [--loose] [--sign KEYFILE] FILE");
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
        initial: [JointPos::from_raw(0); 4],
        start_tolerance: [JointPos::from_f64(0.04); 4],
        max_deviation: [JointPos::from_f64(if loose { 64.0 } else { 0.05 }); 4],
        deviation_ticks: 5,
        dp_allowed: [(Pascal::from_raw(-25_000_000), Pascal::from_raw(25_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        area_ratio_q15: crane_core::PLAIN_DP,
        positioning: crane_core::PositioningParams::default(),
        nominal_dp: (0..(samples - 1) / 4 + 1)
            .map(|r| [Pascal::from_raw(100_000 * r as i32); 4])
            .collect(),
        observed_joints: 0b1110,
        filter_alpha_q16: 4_000,
        filter2_alpha_q16: 4_000,
        fingerprint: *b"sample-table-fp!",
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
                window_samples: 20,
                map_actuators: 0b1111,
                windows: (0..4)
                    .map(|w| WindowSpec {
                        bias: [
                            JointPos::from_raw(0),
                            JointPos::from_raw(100 * w),
                            JointPos::from_raw(-50),
                            JointPos::from_raw(7),
                        ],
                        gains: [
                            [0; 4],
                            [1_000_000, -200_000, 0, 0],
                            [0, 5_000_000, 0, 0],
                            [0, 0, 0, 9_000_000],
                        ],
                        domain: [(Pascal::from_raw(-2_000_000), Pascal::from_raw(2_000_000)); 4],
                        prior: [[0; 4]; 4],
                        ..WindowSpec::default()
                    })
                    .collect(),
            }
        } else {
            EstimatorSpec::PaperBezier(segments(line))
        },
    };
    match encode(&spec)
        .map_err(|e| e.to_string())
        .and_then(|b| match &key_file {
            Some(k) => sign(b, k),
            None => Ok(b),
        })
        .map(|b| {
            if fuzz_seed {
                [&[1u8][..], &b].concat()
            } else {
                b
            }
        })
        .and_then(|b| std::fs::write(&path, b).map_err(|e| e.to_string()))
    {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// `table` followed by its signature trailer, signed with the key file.
fn sign(table: Vec<u8>, key_file: &str) -> Result<Vec<u8>, String> {
    use ed25519_dalek::Signer as _;
    let text = std::fs::read_to_string(key_file).map_err(|e| format!("{key_file}: {e}"))?;
    let seed =
        crane_core::signature::key_from_text(&text).map_err(|e| format!("{key_file}: {e}"))?;
    let key = ed25519_dalek::SigningKey::from_bytes(&seed);
    let public = crane_core::signature::PublicKey(key.verifying_key().to_bytes());
    let signature = key.sign(&table).to_bytes();
    let mut file = table;
    file.extend_from_slice(&crane_core::signature::trailer(&public, &signature));
    Ok(file)
}

/// Two Bezier segments on the inner- and outer-boom ΔP.
fn segments(line: impl Fn(f64, f64) -> Vec<JointPos>) -> Vec<SegmentSpec> {
    vec![
        SegmentSpec {
            start: 0,
            end: 30,
            actuator: 1,
            dp_low: Pascal::from_raw(-1_000_000),
            dp_high: Pascal::from_raw(4_000_000),
            control_points: std::array::from_fn(|_| line(0.0, 0.15)),
        },
        SegmentSpec {
            start: 30,
            end: 60,
            actuator: 2,
            dp_low: Pascal::from_raw(0),
            dp_high: Pascal::from_raw(3_000_000),
            control_points: std::array::from_fn(|_| line(0.15, 0.3)),
        },
    ]
}
