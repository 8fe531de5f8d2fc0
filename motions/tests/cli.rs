//! The `crane-motions` command line: each subcommand on a default spec, and
//! every bad input a user can give, which must produce one clear `error:`
//! line naming the file, field and reason, a non-zero exit and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_crane-motions"))
}

fn specs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("specs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crane-motions-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

/// Asserts a failure with exactly one stderr line, starting with `error: `,
/// containing every one of `parts`, and no panic.
fn assert_error(out: &Output, parts: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure, stderr: {stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one error line expected: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    for p in parts {
        assert!(lines[0].contains(p), "missing {p:?} in {stderr}");
    }
    stderr
}

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const GOOD: &str = r#"
name = "t"
[path]
kind = "circle"
radius_m = 0.7
center_xz_m = [3.0, 2.5]
[telescope]
kind = "fourier"
order = 1
[optimization]
max_evaluations = 300
[motion]
revolutions = 1
"#;

#[test]
fn plan_writes_the_documented_json() {
    let dir = scratch("plan");
    let out_file = dir.join("circle.json");
    let spec = specs().join("circle.toml");
    let out = run(&[
        "plan",
        spec.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("cycle time"), "{stdout}");
    assert!(stdout.contains("limit violations    0"), "{stdout}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    for key in [
        "dt",
        "t",
        "theta",
        "theta_dot",
        "q",
        "qd",
        "limits",
        "summary",
    ] {
        assert!(doc.get(key).is_some(), "missing {key}");
    }
    assert_eq!(doc["dt"], 0.01);
    let n = doc["t"].as_array().unwrap().len();
    assert_eq!(doc["q"].as_array().unwrap().len(), n);
    assert_eq!(doc["q"][0].as_array().unwrap().len(), 4);
    assert_eq!(doc["qd"][n - 1].as_array().unwrap().len(), 4);
    for key in ["q_min", "q_max", "qd_min", "qd_max", "qdd_max"] {
        assert_eq!(doc["limits"][key].as_array().unwrap().len(), 4, "{key}");
    }
    assert_eq!(doc["limits"]["q_min"][0], -1.0);
    assert!(doc["summary"]["duration_s"].as_f64().unwrap() > 1.0);
    assert!(doc["summary"]["cycle_time_s"].as_f64().unwrap() > 1.0);
    assert_eq!(doc["theta_dot"][0], 0.0);
}

#[test]
fn paper_setting_has_no_acceleration_limits_in_json() {
    let dir = scratch("paper");
    let out_file = dir.join("p.json");
    let spec = specs().join("circle-paper.toml");
    let out = run(&[
        "plan",
        spec.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    assert!(doc["limits"].get("qdd_max").is_none());
}

#[test]
fn envelope_writes_an_svg() {
    let dir = scratch("svg");
    let svg = dir.join("p.svg");
    let spec = specs().join("parabola.toml");
    let out = run(&[
        "envelope",
        spec.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    assert!(text.contains("envelope (min over joints)"));
    assert!(text.contains("forbidden"));
    assert!(text.trim_end().ends_with("</svg>"));
}

#[test]
fn check_accepts_feasible_and_rejects_the_printed_parabola() {
    let ok = run(&["check", specs().join("parabola.toml").to_str().unwrap()]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("feasible for crane umea-lab"));
    let bad = run(&[
        "check",
        specs().join("parabola-paper.toml").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&bad.stdout);
    assert!(stdout.contains("INFEASIBLE"), "{stdout}");
    assert!(
        stdout.contains("beyond the crane's reach 4.7646 m"),
        "{stdout}"
    );
    assert_error(
        &bad,
        &[
            "parabola-paper.toml",
            "joint q1 (slew)",
            "below its minimum -1 rad",
            "θ ∈ [1.6000, 3.0700] m",
        ],
    );
}

#[test]
fn plan_of_printed_parabola_fails_with_reason() {
    let dir = scratch("pp");
    let spec = specs().join("parabola-paper.toml");
    let out = run(&[
        "plan",
        spec.to_str().unwrap(),
        "--out",
        dir.join("x.json").to_str().unwrap(),
    ]);
    assert_error(
        &out,
        &[
            "parabola-paper.toml",
            "no feasible telescope profile",
            "q1 (slew)",
        ],
    );
    assert!(!dir.join("x.json").exists());
}

#[test]
fn malformed_toml() {
    let dir = scratch("malformed");
    let p = write_spec(&dir, "bad.toml", "name = \"x\"\n[path\nkind = 1\n");
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["bad.toml", "line 2"],
    );
}

#[test]
fn unknown_path_kind() {
    let dir = scratch("kind");
    let p = write_spec(&dir, "k.toml", &GOOD.replace("\"circle\"", "\"ellipse\""));
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["k.toml", "unknown variant `ellipse`", "circle"],
    );
}

#[test]
fn unknown_key() {
    let dir = scratch("key");
    let p = write_spec(
        &dir,
        "k.toml",
        &GOOD.replace("[motion]", "[motion]\nspeed = 2"),
    );
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["k.toml", "unknown field `speed`"],
    );
}

#[test]
fn nan_value() {
    let dir = scratch("nan");
    let p = write_spec(
        &dir,
        "n.toml",
        &GOOD.replace("radius_m = 0.7", "radius_m = nan"),
    );
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["n.toml: path.radius_m: must be finite, got NaN"],
    );
}

#[test]
fn empty_and_zero_length_paths() {
    let dir = scratch("empty");
    let spline = |w: &str| {
        format!("name = \"s\"\n[path]\nkind = \"spline\"\nwaypoints_m = {w}\n[telescope]\nkind = \"bezier\"\norder = 2\n")
    };
    let p = write_spec(&dir, "e.toml", &spline("[]"));
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["e.toml: path.waypoints_m: needs 2 … 1000 waypoints, got 0"],
    );
    let p = write_spec(
        &dir,
        "z.toml",
        &spline("[[3.0, 0.0, 2.0], [3.0, 0.0, 2.0]]"),
    );
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["z.toml: path.waypoints_m[1]: repeats the previous waypoint (zero-length segment)"],
    );
    let p = write_spec(
        &dir,
        "r.toml",
        &GOOD.replace("radius_m = 0.7", "radius_m = 0.0"),
    );
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["r.toml: path.radius_m: must be positive, got 0"],
    );
}

fn crane_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let text = include_str!("../cranes/umea-lab.toml");
    assert!(text.contains(from), "{from}");
    let p = dir.join("crane.toml");
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    write_spec(
        dir,
        "s.toml",
        &GOOD.replace("name = \"t\"", "name = \"t\"\ncrane = \"crane.toml\""),
    )
}

#[test]
fn missing_limit_in_crane_file() {
    let dir = scratch("missing-limit");
    let p = crane_with(&dir, "qd_max = [0.4, 0.21, 0.39, 0.5]", "");
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["crane.toml", "missing field `qd_max`"],
    );
}

#[test]
fn negative_limit_in_crane_file() {
    let dir = scratch("negative-limit");
    let p = crane_with(
        &dir,
        "qdd_max = [0.5, 0.5, 1.0, 1.5]",
        "qdd_max = [0.5, -0.5, 1.0, 1.5]",
    );
    assert_error(
        &run(&["check", p.to_str().unwrap()]),
        &["crane.toml: limits.qdd_max[1]: must be positive, got -0.5"],
    );
}

#[test]
fn missing_spec_file() {
    assert_error(
        &run(&["check", "/nonexistent/x.toml"]),
        &["/nonexistent/x.toml: cannot read"],
    );
}

#[test]
fn unwritable_output_file() {
    let dir = scratch("unwritable");
    let p = write_spec(&dir, "g.toml", GOOD);
    let out = run(&[
        "plan",
        p.to_str().unwrap(),
        "--out",
        "/nonexistent-dir/out.json",
    ]);
    assert_error(&out, &["/nonexistent-dir/out.json: cannot write"]);
    let out = run(&[
        "envelope",
        p.to_str().unwrap(),
        "--svg",
        "/nonexistent-dir/out.svg",
    ]);
    assert_error(&out, &["/nonexistent-dir/out.svg: cannot write"]);
}

#[test]
fn compare_objectives_prints_a_row_per_order_and_objective() {
    let dir = scratch("compare");
    let p = write_spec(&dir, "g.toml", GOOD);
    let out = run(&[
        "compare-objectives",
        p.to_str().unwrap(),
        "--evaluations-per-coefficient",
        "60",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| constant | Time |"), "{stdout}");
    for order in 1..=10 {
        for objective in ["Time", "Cycle"] {
            let row = format!("| Fourier M = {order} | {objective} |");
            assert!(stdout.contains(&row), "{row} missing:\n{stdout}");
        }
    }
    // the first order plans (the default spec's neighbourhood): four numbers
    let row = stdout
        .lines()
        .find(|l| l.starts_with("| Fourier M = 1 | Cycle |"))
        .unwrap();
    let numbers = row
        .split('|')
        .filter(|c| c.trim().parse::<f64>().is_ok())
        .count();
    assert_eq!(numbers, 3, "{row}");
    let out = run(&[
        "compare-objectives",
        p.to_str().unwrap(),
        "--evaluations-per-coefficient",
        "0",
    ]);
    assert_error(&out, &["--evaluations-per-coefficient must be at least 1"]);
}

/// Standard output full, an output that is a device node: one `error:`
/// line each, and the device is left alone (before: a panic in `println!`,
/// and `--out /dev/full` was renamed over).
#[test]
fn full_standard_output_and_a_device_as_output() {
    let spec = specs().join("parabola.toml");
    let dir = scratch("stdout");
    let json = dir.join("p.json");
    let full = std::fs::File::create("/dev/full").unwrap();
    let out = bin()
        .args([
            "plan",
            spec.to_str().unwrap(),
            "--out",
            json.to_str().unwrap(),
        ])
        .stdout(full)
        .output()
        .unwrap();
    assert_error(&out, &["cannot write to standard output"]);
    let out = run(&["plan", spec.to_str().unwrap(), "--out", "/dev/full"]);
    assert_error(&out, &["/dev/full", "not a regular file"]);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/full")
        .unwrap()
        .file_type()
        .is_char_device());
}

#[test]
fn urdf_writes_the_committed_file_and_refuses_bad_inputs() {
    let dir = scratch("urdf");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let crane = root.join("motions/cranes/umea-lab.toml");
    let plant = root.join("host-sim/params/umea-lab-hydraulics.toml");
    let out = dir.join("crane.urdf");
    let ok = run(&[
        "urdf",
        crane.to_str().unwrap(),
        "--plant",
        plant.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(root.join("motions/cranes/umea-lab.urdf")).unwrap()
    );
    assert_error(
        &run(&["urdf", "/nonexistent.toml", "--out", out.to_str().unwrap()]),
        &["/nonexistent.toml", "cannot read"],
    );
    // a plant file without link masses
    let bad = write_spec(&dir, "plant.toml", "payload_kg = 10.0\n");
    assert_error(
        &run(&[
            "urdf",
            crane.to_str().unwrap(),
            "--plant",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &["plant.toml", "links"],
    );
    let negative = write_spec(
        &dir,
        "negative.toml",
        "payload_kg = 10.0\n[[links]]\nmass_kg = -1.0\ncom_m = [0.0, 0.0, 0.0]\ninertia_kgm2 = [1.0, 1.0, 1.0]\n",
    );
    assert_error(
        &run(&[
            "urdf",
            crane.to_str().unwrap(),
            "--plant",
            negative.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &["negative.toml", "links"],
    );
    assert_error(
        &run(&["urdf", crane.to_str().unwrap(), "--out", "/dev/full"]),
        &["/dev/full", "not a regular file"],
    );
}
