//! The generated URDF loads with a standard parser (urdf-rs), and chaining
//! its joint origins and motions by hand gives the DH forward kinematics
//! at random configurations within the limits; the committed URDF of the
//! default crane is what the generator writes.

use std::path::Path;

use crane_motions::crane::Crane;
use crane_motions::urdf::{urdf, PlantBodies, URDF_JOINTS};
use nalgebra::{Matrix4, Rotation3, Translation3, Vector3};
use proptest::prelude::*;

fn repo(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

fn bodies() -> PlantBodies {
    PlantBodies::from_file(&repo("host-sim/params/umea-lab-hydraulics.toml")).unwrap()
}

/// The transform of a URDF `<origin>`: translation, then R = Rz(y)·Ry(p)·Rx(r).
fn pose(p: &urdf_rs::Pose) -> Matrix4<f64> {
    let r = Rotation3::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]).to_homogeneous() * r.to_homogeneous()
}

/// Base-to-tip transform of the parsed URDF at joint values `q`, chained
/// from the root through each joint's origin and motion.
fn urdf_tip(robot: &urdf_rs::Robot, q: &[f64; 4]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    let mut link = "base".to_string();
    while link != "tip" {
        let joint = robot
            .joints
            .iter()
            .find(|j| j.parent.link == link)
            .unwrap_or_else(|| panic!("no joint below {link}"));
        let axis = Vector3::new(joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]);
        let motion = match joint.joint_type {
            urdf_rs::JointType::Fixed => Matrix4::identity(),
            urdf_rs::JointType::Revolute => {
                let k = URDF_JOINTS.iter().position(|n| *n == joint.name).unwrap();
                Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), q[k])
                    .to_homogeneous()
            }
            urdf_rs::JointType::Prismatic => {
                let k = URDF_JOINTS.iter().position(|n| *n == joint.name).unwrap();
                Translation3::from(axis * q[k]).to_homogeneous()
            }
            ref other => panic!("unexpected joint type {other:?}"),
        };
        t = t * pose(&joint.origin) * motion;
        link = joint.child.link.clone();
    }
    t
}

#[test]
fn the_urdf_loads_and_carries_the_limits() {
    let crane = Crane::umea_lab();
    let robot = urdf_rs::read_from_string(&urdf(&crane, Some(&bodies()))).unwrap();
    assert_eq!(robot.name, "umea-lab");
    for (k, name) in URDF_JOINTS.iter().enumerate() {
        let j = robot.joints.iter().find(|j| j.name == *name).unwrap();
        assert_eq!(j.limit.lower, crane.limits.q_min[k]);
        assert_eq!(j.limit.upper, crane.limits.q_max[k]);
        let v = crane.limits.qd_min[k].abs().max(crane.limits.qd_max[k]);
        assert_eq!(j.limit.velocity, v);
    }
    // the payload and the four links carry the plant's masses
    let mass: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
    let b = bodies();
    let expected: f64 = b.links.iter().map(|l| l.mass_kg).sum::<f64>() + b.payload_kg;
    assert!((mass - expected).abs() < 1e-9, "{mass} vs {expected}");
    // without a plant file: no mass anywhere, the same joints
    let bare = urdf_rs::read_from_string(&urdf(&crane, None)).unwrap();
    assert!(bare.links.iter().all(|l| l.inertial.mass.value == 0.0));
    assert_eq!(bare.joints.len(), robot.joints.len() - 1);
}

#[test]
fn the_committed_urdf_is_what_the_generator_writes() {
    let committed = std::fs::read_to_string(repo("motions/cranes/umea-lab.urdf")).unwrap();
    assert!(
        committed == urdf(&Crane::umea_lab(), Some(&bodies())),
        "motions/cranes/umea-lab.urdf is stale: run `cargo run -p crane-motions -- urdf motions/cranes/umea-lab.toml --plant host-sim/params/umea-lab-hydraulics.toml --out motions/cranes/umea-lab.urdf`"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// The URDF chain reproduces the DH tip within 1e-9 m, and its tip
    /// frame is DH frame 4 (rotation within 1e-9).
    #[test]
    fn urdf_forward_kinematics_is_the_dh_forward_kinematics(
        f in prop::array::uniform4(0.0f64..=1.0)
    ) {
        let crane = Crane::umea_lab();
        let l = &crane.limits;
        let q: [f64; 4] = std::array::from_fn(|j| l.q_min[j] + f[j] * (l.q_max[j] - l.q_min[j]));
        let robot = urdf_rs::read_from_string(&urdf(&crane, Some(&bodies()))).unwrap();
        let t = urdf_tip(&robot, &q);
        let dh = crane.frames(&q)[4];
        prop_assert!((t - dh).abs().max() < 1e-9, "{t} vs {dh}");
    }
}

/// The joint efforts of the committed URDF, derived by hand from the plant
/// file at its 18 MPa supply: the slew's rotary actuator 18e6 Pa × 1e-3
/// m³/rad = 18,000 N·m; a boom cylinder's largest moment arm is its
/// triangle's shorter side (cylinder square to it, reached inside the
/// joint's range: q2 near 0.46 rad, q3 near −1.48 rad). The inner boom's is
/// its base pin's distance from the pivot, √(0.438² + 0.241²) m (frame 1's
/// origin is on the pivot), so 18e6 · π/4 · 0.08² · 0.49992 = 45,232 N·m;
/// the outer boom's is its eye pin's distance from the elbow: the pin is
/// 0.295 m along the tube and 0.155 m below it, and the tube runs 0.104 m
/// above the elbow (DH a3), so √(0.295² + 0.051²) m and 18e6 · π/4 · 0.07²
/// · 0.29938 = 20,738 N·m; the telescope 18e6 · π/4 · 0.05² = 35,343 N.
/// None is 0, which Gazebo or ros2_control take as "no force".
#[test]
fn efforts_are_the_actuators_at_the_supply_pressure() {
    let committed = std::fs::read_to_string(repo("motions/cranes/umea-lab.urdf")).unwrap();
    let efforts: Vec<f64> = committed
        .split("effort=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap().parse().unwrap())
        .collect();
    let p = 18e6;
    let area = |bore: f64| std::f64::consts::PI / 4.0 * bore * bore;
    let expected = [
        p * 1e-3,
        p * area(0.08) * 0.438f64.hypot(0.241),
        p * area(0.07) * 0.295f64.hypot(0.155 - 0.104),
        p * area(0.05),
    ];
    assert_eq!(efforts.len(), 4);
    for (got, want) in efforts.iter().zip(expected) {
        assert!((got - want).abs() <= 0.5, "{got} vs {want}");
    }
}
