//! The main job, `crane-sim demo`: writes a trajectory and a phase-plane
//! picture for every default motion, and fails cleanly on an unusable
//! output folder.

use std::process::Command;

#[test]
fn demo_writes_every_default_motion() {
    let out = std::env::temp_dir().join(format!("crane-sim-demo-{}", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_crane-sim"))
        .args(["demo", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for name in ["circle", "circle-paper", "parabola", "pile-to-bunk"] {
        let json = std::fs::read_to_string(out.join(format!("{name}.json"))).unwrap();
        assert!(
            json.starts_with('{') && json.contains("\"summary\""),
            "{name}"
        );
        let svg = std::fs::read_to_string(out.join(format!("{name}-phase.svg"))).unwrap();
        assert!(svg.trim_end().ends_with("</svg>"), "{name}");
    }
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("cycle time"), "{stdout}");
}

#[test]
fn demo_reports_an_unusable_output_folder() {
    let file = std::env::temp_dir().join(format!("crane-sim-demo-file-{}", std::process::id()));
    std::fs::write(&file, "not a folder").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_crane-sim"))
        .args(["demo", "--out", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.starts_with("error: ") && stderr.contains("cannot create"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
}
