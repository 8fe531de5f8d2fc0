//! Whole chain, planner side: every default spec in `motions/specs/` plans
//! to a valid motion, its JSON export reads back to the same samples, and the
//! joint count matches what `crane-core` will play back.

use crane_motions::plan::plan;
use crane_motions::spec::MotionSpec;
use crane_tests::{repo_root, spec};

#[test]
fn every_default_spec_is_planned_or_rejected_as_documented() {
    let dir = repo_root().join("motions/specs");
    let mut planned = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let s = MotionSpec::from_file(&path).unwrap();
        let result = plan(&s);
        if s.name == "parabola-paper" {
            // documented as infeasible (see its header and docs/design.md)
            let e = result.unwrap_err().to_string();
            assert!(e.contains("q1 (slew)"), "{e}");
            continue;
        }
        let p = result.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(p.violations.is_empty(), "{}: {:?}", s.name, p.violations[0]);
        planned += 1;
    }
    assert!(
        planned >= 4,
        "expected at least four feasible default specs, got {planned}"
    );
}

#[test]
fn json_export_round_trips() {
    let p = plan(&MotionSpec::from_file(&spec("parabola")).unwrap()).unwrap();
    let dir = std::env::temp_dir().join(format!("crane-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("parabola.json");
    p.write_json(&file).unwrap();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(doc["format"], "crane-motions/trajectory/v1");
    let q = doc["q"].as_array().unwrap();
    assert_eq!(q.len(), p.trajectory.q.len());
    for (k, row) in q.iter().enumerate() {
        let row = row.as_array().unwrap();
        assert_eq!(row.len(), crane_core::JOINT_COUNT);
        for (j, value) in row.iter().enumerate() {
            assert_eq!(value.as_f64().unwrap(), p.trajectory.q[k][j], "q[{k}][{j}]");
        }
    }
    assert_eq!(
        doc["summary"]["duration_s"].as_f64().unwrap(),
        p.trajectory.duration()
    );
}
