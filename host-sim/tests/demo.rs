//! The command line: the main job (`demo`), `bake`, `replay`, and every bad
//! input (missing or corrupted table, a table for another crane, invalid
//! parameters, a step the integrator cannot keep stable, an unwritable output
//! folder): one `error:` line, exit 1, no panic, no half-written output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crane-sim"))
        .args(args)
        .output()
        .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("crane-sim-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn spec(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../motions/specs/{name}.toml"))
        .display()
        .to_string()
}

fn assert_error(out: &Output, parts: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    for p in parts {
        assert!(stderr.contains(p), "missing {p:?} in {stderr}");
    }
}

#[test]
fn demo_writes_every_result() {
    let out = scratch("demo");
    let lib = scratch("demo-lib");
    let r = run(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--library",
        lib.to_str().unwrap(),
        "--runs",
        "8",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in [
        "summary.md",
        "circle.mcap",
        "circle-no-replan.mcap",
        "parabola.mcap",
        "monte-carlo-worst.mcap",
        "circle-xz.svg",
        "circle-deviation.svg",
        "parabola-joints.svg",
        "parabola-estimation.svg",
        "monte-carlo-envelope.svg",
        "circle.json",
        "parabola-phase.svg",
    ] {
        let p = out.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 100).unwrap_or(false),
            "{f} missing or empty"
        );
    }
    for f in ["circle.bin", "parabola.bin"] {
        let bytes = std::fs::read(lib.join(f)).unwrap();
        crane_core::MotionTable::parse(&bytes).unwrap();
    }
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(stdout.contains("per revolution"), "{stdout}");
    assert!(stdout.contains("monte carlo: 8 runs"), "{stdout}");
}

#[test]
fn bake_then_replay() {
    let dir = scratch("bake");
    let table = dir.join("parabola.bin");
    let r = run(&["bake", &spec("parabola"), "--out", table.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = run(&[
        "replay",
        table.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stdout).contains("finished"));
    assert!(dir.join("parabola.mcap").exists());
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("parabola-metrics.json")).unwrap())
            .unwrap();
    assert!(metrics["metrics"]["tip_max_m"].as_f64().unwrap() < 0.1);
}

#[test]
fn missing_table() {
    assert_error(
        &run(&["replay", "/nonexistent/t.bin", "--out", "/tmp"]),
        &["/nonexistent/t.bin: cannot read"],
    );
}

#[test]
fn corrupted_table() {
    let dir = scratch("corrupt");
    let table = dir.join("p.bin");
    assert!(
        run(&["bake", &spec("parabola"), "--out", table.to_str().unwrap()])
            .status
            .success()
    );
    let mut bytes = std::fs::read(&table).unwrap();
    bytes[300] ^= 0x40;
    std::fs::write(&table, &bytes).unwrap();
    assert_error(
        &run(&[
            "replay",
            table.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]),
        &["p.bin: CRC mismatch"],
    );
    std::fs::write(&table, b"not a table at all").unwrap();
    assert_error(
        &run(&[
            "replay",
            table.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]),
        &["p.bin: table truncated"],
    );
}

#[test]
fn table_for_another_crane() {
    use crane_core::encode::{encode, TableSpec};
    use crane_core::{JointPos, Pascal, SensorCalibration, ValveCommand};
    let dir = scratch("other");
    // a slew angle of 2 rad is outside this crane's q1 range
    let initial = [
        JointPos::from_f64(2.0),
        JointPos::from_f64(0.5),
        JointPos::from_f64(-1.4),
        JointPos::from_f64(0.8),
    ];
    let bytes = encode(&TableSpec {
        name: "other".into(),
        table_period_us: 10_000,
        valve_commands: vec![[ValveCommand::NEUTRAL; 4]; 10],
        nominal_stride: 1,
        nominal: vec![initial; 10],
        initial,
        start_tolerance: [JointPos::from_f64(0.05); 4],
        max_deviation: [JointPos::from_f64(0.1); 4],
        deviation_ticks: 5,
        dp_allowed: [(Pascal(-20_000_000), Pascal(20_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        segments: vec![],
    })
    .unwrap();
    let table = dir.join("other.bin");
    std::fs::write(&table, bytes).unwrap();
    assert_error(
        &run(&[
            "replay",
            table.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]),
        &["other.bin: made for another crane", "q1 (slew)"],
    );
}

#[test]
fn invalid_parameters() {
    let dir = scratch("params");
    let text = include_str!("../params/umea-lab-hydraulics.toml")
        .replace("bulk_modulus_pa = 1.2e9", "bulk_modulus_pa = -1.2e9");
    let p = dir.join("bad.toml");
    std::fs::write(&p, text).unwrap();
    assert_error(
        &run(&[
            "--params",
            p.to_str().unwrap(),
            "bake",
            &spec("parabola"),
            "--out",
            dir.join("x.bin").to_str().unwrap(),
        ]),
        &["bad.toml: fluid.bulk_modulus_pa: must be positive and finite, got -1200000000"],
    );
    assert!(!dir.join("x.bin").exists());
}

#[test]
fn unstable_step_and_bad_step() {
    let dir = scratch("dt");
    assert_error(
        &run(&[
            "--dt",
            "0.01",
            "bake",
            &spec("parabola"),
            "--out",
            dir.join("x.bin").to_str().unwrap(),
        ]),
        &["integrator became unstable"],
    );
    assert!(!dir.join("x.bin").exists());
    assert_error(
        &run(&["--dt=-1", "bench"]),
        &["--dt: must be in (0, 0.01] s, got -1"],
    );
}

#[test]
fn unwritable_output_folder() {
    let file = scratch("unwritable").join("a-file");
    std::fs::write(&file, "x").unwrap();
    assert_error(
        &run(&["demo", "--out", file.to_str().unwrap(), "--runs", "1"]),
        &["cannot create"],
    );
}

#[test]
fn golden_compare_reports_the_first_differing_tick_and_bad_files() {
    let dir = scratch("golden");
    let d = dir.display().to_string();
    let out = run(&["golden", "record", "--out", &d]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tsv = std::fs::read_to_string(dir.join("cases.tsv")).unwrap();
    assert!(tsv.contains("parabola-open-wire\tparabola\taborted\taborted: SensorOutOfRange { channel: 3, counts: 0 }"), "{tsv}");
    assert!(tsv.contains("circle\tcircle\tfinished\tfinished"), "{tsv}");
    let expected = dir.join("circle.expected").display().to_string();
    let same = run(&["golden", "compare", &expected, &expected]);
    assert!(same.status.success());
    assert!(String::from_utf8_lossy(&same.stdout).contains("ticks identical"));

    // one flipped bit in tick 7's sample field
    let mut bytes = std::fs::read(&expected).unwrap();
    bytes[7 * crane_core::vector::OUTPUT_LEN + 9] ^= 1;
    let flipped = dir.join("flipped.out");
    std::fs::write(&flipped, &bytes).unwrap();
    let out = run(&[
        "golden",
        "compare",
        &expected,
        &flipped.display().to_string(),
    ]);
    assert_error(
        &out,
        &["golden vector differs at tick 7", "sample: 6", "sample: 7"],
    );

    // a truncated actual file
    let short = dir.join("short.out");
    let original = std::fs::read(&expected).unwrap();
    std::fs::write(&short, &original[..10 * crane_core::vector::OUTPUT_LEN]).unwrap();
    let out = run(&["golden", "compare", &expected, &short.display().to_string()]);
    assert_error(&out, &["actual outputs have", "(10 ticks)"]);

    // an expected file that is not whole records
    let ragged = dir.join("ragged.expected");
    std::fs::write(&ragged, [0u8; 5]).unwrap();
    let out = run(&[
        "golden",
        "compare",
        &ragged.display().to_string(),
        &expected,
    ]);
    assert_error(&out, &["not a whole number of 37-byte records"]);

    let out = run(&["golden", "compare", &expected, "/nonexistent/actual"]);
    assert_error(&out, &["/nonexistent/actual", "cannot read"]);
    let out = run(&["golden", "record", "--out", &d, "--library", "/nonexistent"]);
    assert_error(&out, &["/nonexistent/circle.bin", "cannot read"]);
}
