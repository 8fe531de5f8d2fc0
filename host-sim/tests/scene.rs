//! The replay log's 3D scene, read back: `crane-sim replay` of the
//! library's parabola writes `/tf` and `/scene` in Foxglove's published
//! schemas, and chaining each `/tf` message's transforms from `world` to
//! the tip gives the DH forward kinematics of the joints logged at the same
//! time, for the true and the nominal crane, within 1e-6 m.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use crane_motions::crane::Crane;
use nalgebra::{Matrix4, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

/// The 4×4 transform of a `foxglove.FrameTransform`.
fn transform(t: &Value) -> Matrix4<f64> {
    let v = |o: &Value, k: &str| o[k].as_f64().unwrap();
    let (p, r) = (&t["translation"], &t["rotation"]);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        v(r, "w"),
        v(r, "x"),
        v(r, "y"),
        v(r, "z"),
    ));
    Translation3::new(v(p, "x"), v(p, "y"), v(p, "z")).to_homogeneous() * q.to_homogeneous()
}

/// `world` → `<crane>/<frame>` by chaining the message's transforms child
/// by child; `None` if the message has no such chain.
fn chain_to(transforms: &[Value], crane: &str, frame: &str) -> Option<Matrix4<f64>> {
    let mut at = "world".to_string();
    let mut t = Matrix4::identity();
    let target = format!("{crane}/{frame}");
    while at != target {
        let next = transforms.iter().find(|x| {
            x["parent_frame_id"] == at.as_str()
                && x["child_frame_id"]
                    .as_str()
                    .is_some_and(|c| c.starts_with(crane))
        })?;
        t *= transform(next);
        at = next["child_frame_id"].as_str().unwrap().to_string();
    }
    Some(t)
}

/// `world` → `<crane>/tip`.
fn chain_to_tip(transforms: &[Value], crane: &str) -> Option<Matrix4<f64>> {
    chain_to(transforms, crane, "tip")
}

#[test]
fn tf_reproduces_the_dh_forward_kinematics_of_the_logged_joints() {
    let dir = std::env::temp_dir().join(format!("crane-sim-scene-{}", std::process::id()));
    let table = Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library/parabola.bin");
    let out = Command::new(env!("CARGO_BIN_EXE_crane-sim"))
        .args([
            "replay",
            table.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(dir.join("parabola.mcap")).unwrap();
    let mut joints: BTreeMap<(String, u64), [f64; 4]> = BTreeMap::new();
    let mut tf: Vec<(u64, Vec<Value>)> = Vec::new();
    let mut scenes: Vec<Value> = Vec::new();
    let mut scene_times: Vec<u64> = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let msg: Value = serde_json::from_slice(&m.data).unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        match m.channel.topic.as_str() {
            "/joints/true" | "/joints/nominal" => {
                let q: Vec<f64> = serde_json::from_value(msg["q"].clone()).unwrap();
                let key = (m.channel.topic.clone(), m.log_time);
                joints.insert(key, [q[0], q[1], q[2], q[3]]);
            }
            "/tf" => {
                assert_eq!(schema.name, "foxglove.FrameTransforms");
                assert_eq!(schema.encoding, "jsonschema");
                tf.push((m.log_time, msg["transforms"].as_array().unwrap().clone()));
            }
            "/scene" => {
                assert_eq!(schema.name, "foxglove.SceneUpdate");
                scenes.push(msg);
                scene_times.push(m.log_time);
            }
            _ => {}
        }
    }
    let crane = Crane::umea_lab();
    let (mut checked_true, mut checked_nominal, mut worst) = (0, 0, 0.0f64);
    for (time, transforms) in &tf {
        for (prefix, topic, count) in [
            ("true", "/joints/true", &mut checked_true),
            ("nominal", "/joints/nominal", &mut checked_nominal),
        ] {
            let Some(q) = joints.get(&(topic.to_string(), *time)) else {
                continue;
            };
            let t = chain_to_tip(transforms, prefix).expect("a transform chain to the tip");
            let tip = crane.forward(q);
            let error = (Translation3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]).vector - tip).norm();
            worst = worst.max(error);
            *count += 1;
        }
    }
    assert!(checked_true > 700, "{checked_true} ticks checked");
    assert!(checked_nominal > 400, "{checked_nominal} ticks checked");
    eprintln!("largest tip difference {worst:e} m over {checked_true} + {checked_nominal} ticks");
    assert!(worst < 1e-6, "largest tip difference {worst} m");
    // the static scene first: both cranes' links and the planned path
    let first = &scenes[0]["entities"];
    let ids: Vec<&str> = first
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    for id in [
        "true/base",
        "true/link2",
        "nominal/link4",
        "planned tip path",
    ] {
        assert!(ids.contains(&id), "{id} missing from {ids:?}");
    }
    assert!(scenes.len() > 5, "{} scene updates", scenes.len());
    // the hydraulic cylinders, at every tick: each end on its pin, found
    // by chaining this tick's /tf transforms to the link's frame, and the
    // drawn length the plant's cylinder length at the logged joint angle
    let params = crane_sim::params::PlantParams::default_lab();
    let lab = crane_sim::sim::cranes::build("lab", &params, &crane).unwrap();
    let tf_at: BTreeMap<u64, &Vec<Value>> = tf.iter().map(|(t, x)| (*t, x)).collect();
    let (mut cylinders_checked, mut worst_end) = (0, 0.0f64);
    for (time, msg) in scene_times.iter().zip(&scenes) {
        for e in msg["entities"].as_array().unwrap() {
            let id = e["id"].as_str().unwrap();
            let Some(j) = id
                .strip_prefix("true/cylinder")
                .and_then(|n| n.parse::<usize>().ok())
            else {
                continue;
            };
            assert_eq!(e["frame_id"], "world", "{id}");
            let pins = params.actuators[j - 1].pins().expect("a boom cylinder");
            let p = e["lines"][0]["points"].as_array().unwrap();
            let point = |k: usize| {
                Vector3::new(
                    p[k]["x"].as_f64().unwrap(),
                    p[k]["y"].as_f64().unwrap(),
                    p[k]["z"].as_f64().unwrap(),
                )
            };
            // the URDF frame of link j is DH frame j − 1 turned by the
            // joint (Tz(d)·Rz(θ + q)); DH frame j is that frame · Tx(a)·Rx(α)
            let transforms = tf_at[time];
            let urdf_link = |k: usize| chain_to(transforms, "true", &format!("link{k}")).unwrap();
            let q = joints[&("/joints/true".to_string(), *time)];
            let link = &crane.links[j - 1];
            let turn = Translation3::new(0.0, 0.0, link.d).to_homogeneous()
                * Rotation3::from_axis_angle(&Vector3::z_axis(), link.theta + q[j - 1])
                    .to_homogeneous();
            let row_end = Translation3::new(link.a, 0.0, 0.0).to_homogeneous()
                * Rotation3::from_axis_angle(&Vector3::x_axis(), link.alpha).to_homogeneous();
            let dh_before = urdf_link(j) * turn.try_inverse().unwrap();
            let dh_after = urdf_link(j) * row_end;
            let at = |frame: Matrix4<f64>, [x, y, z]: [f64; 3]| {
                (frame * nalgebra::Vector4::new(x, y, z, 1.0)).xyz()
            };
            let ends = [
                (point(0) - at(dh_before, pins.base_m)).norm(),
                (point(1) - at(dh_after, pins.eye_m)).norm(),
            ];
            worst_end = ends.into_iter().fold(worst_end, f64::max);
            let crane_sim::sim::hydraulics::Geometry::Triangle {
                base,
                arm,
                angle_offset,
                ..
            } = lab.plant.hydraulics.actuators[j - 1].geometry
            else {
                panic!("{id}: joint {j} has no triangle");
            };
            let drawn = (point(1) - point(0)).norm();
            let model = (base * base + arm * arm
                - 2.0 * base * arm * (angle_offset + q[j - 1]).cos())
            .sqrt();
            assert!(
                (drawn - model).abs() < 1e-6,
                "{id} at {time}: {drawn} vs {model}"
            );
            cylinders_checked += 1;
        }
    }
    eprintln!("largest cylinder end off its pin {worst_end:e} m");
    assert!(worst_end < 1e-6, "a cylinder end {worst_end} m off its pin");
    // both boom cylinders of the true crane, at every /tf tick
    assert_eq!(
        cylinders_checked,
        2 * tf.len(),
        "cylinders drawn every tick"
    );
    // the nominal ghost's frames exist from the first tick to the last
    for (time, transforms) in &tf {
        assert!(
            chain_to_tip(transforms, "nominal").is_some(),
            "no nominal frames at {time}"
        );
    }
    // the tip trail: a piece at least every 0.1 s of log (and one tick),
    // the last at the last tick, so its end is within 0.1 s of the tip
    let trail_times: Vec<u64> = scene_times
        .iter()
        .zip(&scenes)
        .filter(|(_, msg)| {
            msg["entities"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e["id"].as_str().unwrap().starts_with("tip trail"))
        })
        .map(|(t, _)| *t)
        .collect();
    let tick_ns = 10_000_000;
    let first_tick = tf.first().unwrap().0;
    let last_tick = tf.last().unwrap().0;
    assert_eq!(trail_times.last(), Some(&last_tick));
    let mut previous = first_tick;
    for t in &trail_times {
        assert!(
            t - previous <= 100_000_000 + tick_ns,
            "trail pieces {previous} → {t} ns"
        );
        previous = *t;
    }
}

/// The shipped Foxglove layout: valid JSON; every panel the layout tree
/// names is configured; the 3D panel shows `/scene` from `world`; every
/// plotted path is a logged topic and one of its array fields.
#[test]
fn the_foxglove_layout_names_only_logged_topics_and_fields() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("foxglove/crane-layout.json");
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let config = layout["configById"].as_object().unwrap();
    fn panels<'a>(node: &'a Value, out: &mut Vec<&'a str>) {
        match node {
            Value::String(id) => out.push(id),
            Value::Object(o) => {
                panels(&o["first"], out);
                panels(&o["second"], out);
            }
            other => panic!("unexpected layout node {other}"),
        }
    }
    let mut ids = Vec::new();
    panels(&layout["layout"], &mut ids);
    for id in &ids {
        assert!(config.contains_key(*id), "{id} not configured");
    }
    let scene = &config["3D!scene"];
    assert_eq!(scene["followTf"], "world");
    assert_eq!(scene["topics"]["/scene"]["visible"], true);
    // the array fields of each plotted topic (their JSON schemas in mcap_log)
    let fields = |topic: &str| -> &[&str] {
        match topic {
            "/joints/true" | "/joints/nominal" | "/joints/estimate" => &["q"],
            "/pressures" => &["pa"],
            "/valves" => &["command", "trim"],
            "/dp" => &["dp", "filtered"],
            _ => &[],
        }
    };
    let mut plotted = 0;
    for (id, panel) in config {
        if !id.starts_with("Plot!") {
            continue;
        }
        for p in panel["paths"].as_array().unwrap() {
            let value = p["value"].as_str().unwrap();
            let (topic, field) = value.split_once('.').unwrap();
            let name = field.split('[').next().unwrap();
            assert!(
                crane_sim::replays::mcap_log::TOPICS.contains(&topic),
                "{value}: {topic} is not logged"
            );
            assert!(fields(topic).contains(&name), "{value}: no field {name}");
            plotted += 1;
        }
    }
    assert!(plotted >= 24, "{plotted} plotted paths");
    let events = config
        .iter()
        .find(|(id, _)| id.starts_with("RawMessages!"))
        .unwrap()
        .1;
    assert_eq!(events["topicPath"], "/events");
}
