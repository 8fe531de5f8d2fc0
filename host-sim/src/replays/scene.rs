//! The replay logs' 3D scene, in Foxglove's published JSON schemas
//! (`host-sim/foxglove/schemas/`, from foxglove/schemas; MIT). There are
//! two channels.
//!
//! `/tf` carries `foxglove.FrameTransforms`. Every tick it sends, for the
//! true crane and for the nominal one, the transform from `world` to
//! `<crane>/base`, then one per URDF joint (`crane_motions::urdf`):
//! `<crane>/base` → `<crane>/link1` … `<crane>/link4` → `<crane>/tip`. The
//! frames are the URDF's links, so the committed URDF with frame prefix
//! `true/` or `nominal/` sits on them. The nominal crane is sent every tick
//! too: at the plan's start before the table plays, at its end after.
//!
//! `/scene` carries `foxglove.SceneUpdate`, with the static parts sent
//! once, at the first tick:
//! - each crane's links as cylinders locked to their frames (the URDF's
//!   visual segments), the true crane opaque and the nominal one a
//!   translucent ghost;
//! - the planned tip path as a line strip in `world`.
//!
//! The real tip's trail follows every 0.1 s of log: a line strip of those
//! points, joined to the previous piece, added as a new entity, so each
//! point is sent once.
//!
//! The hydraulic cylinders of the booms are sent every tick, as lines in
//! `world` between their pins: the base pin on the link before the joint
//! (DH frame j − 1), the eye pin on the link it turns (DH frame j), both
//! as the plant file states them (`crane_motions::linkage`), so each end
//! sits on its link and the drawn length is the plant's cylinder length
//! (tested).

use nalgebra::{Matrix4, Rotation3, UnitQuaternion, Vector3, Vector4};
use serde_json::{json, Value};

use crane_motions::crane::Crane;
use crane_motions::linkage::CylinderPins;
use crane_motions::urdf::{link_transforms, visual_segments};

/// The published `foxglove.FrameTransforms` JSON Schema.
pub const FRAME_TRANSFORMS_SCHEMA: &str =
    include_str!("../../foxglove/schemas/FrameTransforms.json");

/// The published `foxglove.SceneUpdate` JSON Schema.
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../../foxglove/schemas/SceneUpdate.json");

/// The root frame of both cranes.
pub const WORLD: &str = "world";

/// The URDF link frames of one crane, root to tip, after `<crane>/base`.
pub const LINK_FRAMES: [&str; 5] = ["link1", "link2", "link3", "link4", "tip"];

/// Radius of the drawn booms [m]: the URDF's visual cylinders'.
const BOOM_RADIUS_M: f64 = 0.06;

/// Width of the drawn tip path and trail [m]: thin beside the 0.12 m booms.
const TRAIL_THICKNESS_M: f64 = 0.02;

/// Width of the drawn hydraulic cylinders [m]: about an 80 mm bore.
const CYLINDER_THICKNESS_M: f64 = 0.05;

/// Seconds between two sends of the tip trail \[s\]: 0.1, so the trail's
/// end is never more than 0.1 s of motion behind the tip (at the lab
/// crane's fastest tip speed, about 0.5 m/s, 5 cm).
pub const TRAIL_PERIOD_S: f64 = 0.1;

/// A time as Foxglove's {sec, nsec} (t ≥ 0).
pub fn timestamp(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// `v` rounded to a multiple of `step` (shorter JSON; see the callers for
/// the step each quantity can afford).
fn rounded(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// A position, to 0.1 µm: far below the 1 µm the logs promise (the /tf
/// read-back test chains five of them).
fn vector(v: &Vector3<f64>) -> Value {
    json!({"x": rounded(v.x, 1e-7), "y": rounded(v.y, 1e-7), "z": rounded(v.z, 1e-7)})
}

/// A rotation, each component to 1e-9: under 0.01 µm at the 5 m reach.
fn quaternion(q: &UnitQuaternion<f64>) -> Value {
    json!({
        "x": rounded(q.i, 1e-9),
        "y": rounded(q.j, 1e-9),
        "z": rounded(q.k, 1e-9),
        "w": rounded(q.w, 1e-9),
    })
}

/// One `foxglove.FrameTransform` of a 4×4 transform.
fn transform(t: f64, parent: &str, child: &str, m: &Matrix4<f64>) -> Value {
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        m.fixed_view::<3, 3>(0, 0).into_owned(),
    ));
    json!({
        "timestamp": timestamp(t),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vector(&Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])),
        "rotation": quaternion(&rotation),
    })
}

/// The transforms of the crane `prefix` (`true`, `nominal`) at joints `q`:
/// `world` → base, then each URDF joint.
pub fn crane_transforms(t: f64, crane: &Crane, prefix: &str, q: &[f64; 4]) -> Vec<Value> {
    let base = format!("{prefix}/base");
    let mut out = vec![transform(t, WORLD, &base, &Matrix4::identity())];
    let mut parent = base;
    for (m, link) in link_transforms(crane, q).iter().zip(LINK_FRAMES) {
        let child = format!("{prefix}/{link}");
        out.push(transform(t, &parent, &child, m));
        parent = child;
    }
    out
}

/// A `foxglove.FrameTransforms` message of some transforms.
pub fn frame_transforms(transforms: Vec<Value>) -> Value {
    json!({"transforms": transforms})
}

/// An RGBA color.
fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// The entities of one crane's links: a cylinder per visual segment,
/// locked to its link's frame.
fn crane_entities(t: f64, crane: &Crane, prefix: &str, rgba: Value) -> Vec<Value> {
    visual_segments(crane)
        .into_iter()
        .map(|(link, from, to)| {
            let v = to - from;
            let mid = from + 0.5 * v;
            // the cylinder's axis is its z: turn z onto the segment
            let orientation =
                UnitQuaternion::rotation_between(&Vector3::z(), &v).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            let mut e = entity(
                t,
                &format!("{prefix}/{link}"),
                &format!("{prefix}/{link}"),
                true,
            );
            e["cylinders"] = json!([{
                "pose": {"position": vector(&mid), "orientation": quaternion(&orientation)},
                "size": {"x": 2.0 * BOOM_RADIUS_M, "y": 2.0 * BOOM_RADIUS_M, "z": v.norm()},
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": rgba.clone(),
            }]);
            e
        })
        .collect()
}

/// A `foxglove.SceneEntity` in `frame_id` with no primitives yet, kept
/// until replaced (lifetime 0), moving with its frame if `frame_locked`.
fn entity(t: f64, frame_id: &str, id: &str, frame_locked: bool) -> Value {
    json!({
        "timestamp": timestamp(t),
        "frame_id": frame_id,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    })
}

/// A line strip of `points` [m] in `frame_id`, `thickness` [m] wide, as a
/// scene entity (locked to its frame unless it is `world`).
fn line_entity(
    t: f64,
    frame_id: &str,
    id: &str,
    points: &[[f64; 3]],
    thickness: f64,
    rgba: Value,
) -> Value {
    let mut e = entity(t, frame_id, id, frame_id != WORLD);
    e["lines"] = json!([{
        "type": 0,
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|p| vector(&Vector3::from(*p))).collect::<Vec<_>>(),
        "color": rgba,
        "colors": [],
        "indices": [],
    }]);
    e
}

/// The static scene, sent once: the true crane, the nominal ghost and the
/// planned tip path.
pub fn static_scene(t: f64, crane: &Crane, planned_tip: &[[f64; 3]]) -> Value {
    let mut entities = crane_entities(t, crane, "true", color(0.85, 0.55, 0.1, 1.0));
    entities.extend(crane_entities(
        t,
        crane,
        "nominal",
        color(0.3, 0.5, 0.9, 0.35),
    ));
    entities.push(line_entity(
        t,
        WORLD,
        "planned tip path",
        planned_tip,
        TRAIL_THICKNESS_M,
        color(0.3, 0.5, 0.9, 1.0),
    ));
    json!({"deletions": [], "entities": entities})
}

/// Piece `k` of the real tip's trail: its points (the previous piece's
/// last one first, so that the pieces join).
pub fn tip_trail(t: f64, k: usize, points: &[[f64; 3]]) -> Value {
    json!({"deletions": [], "entities": [line_entity(t, WORLD, &format!("tip trail {k}"), points, TRAIL_THICKNESS_M, color(0.85, 0.2, 0.1, 1.0))]})
}

/// The hydraulic cylinders of the crane `prefix` at joints `q`: per boom
/// joint with pins, a line in `world` from its base pin to its eye pin
/// (module documentation).
pub fn hydraulic_cylinders(
    t: f64,
    crane: &Crane,
    prefix: &str,
    q: &[f64; 4],
    cylinders: &[Option<CylinderPins>; 4],
    rgba: [f64; 4],
) -> Value {
    let frames = crane.frames(q);
    let entities: Vec<Value> = cylinders
        .iter()
        .enumerate()
        .filter_map(|(j, pins)| {
            let [base, eye] = pin_positions(&frames, j, &(*pins)?)?;
            Some(line_entity(
                t,
                WORLD,
                &format!("{prefix}/cylinder{}", j + 1),
                &[[base.x, base.y, base.z], [eye.x, eye.y, eye.z]],
                CYLINDER_THICKNESS_M,
                color(rgba[0], rgba[1], rgba[2], rgba[3]),
            ))
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

/// Joint `j`'s (0-based) cylinder pins in the base frame: the base pin in
/// DH frame j and the eye pin in DH frame j + 1 of `frames`
/// (`Crane::frames`); `None` past the chain.
fn pin_positions(
    frames: &[Matrix4<f64>],
    j: usize,
    pins: &CylinderPins,
) -> Option<[Vector3<f64>; 2]> {
    let at = |frame: &Matrix4<f64>, [x, y, z]: [f64; 3]| {
        let p = frame * Vector4::new(x, y, z, 1.0);
        Vector3::new(p.x, p.y, p.z)
    };
    Some([
        at(frames.get(j)?, pins.base_m),
        at(frames.get(j + 1)?, pins.eye_m),
    ])
}

/// The true crane's cylinders' color, and the nominal ghost's.
pub const CYLINDER_COLORS: [[f64; 4]; 2] = [[0.35, 0.35, 0.4, 1.0], [0.3, 0.5, 0.9, 0.35]];
