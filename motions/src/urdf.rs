//! The crane as URDF (`crane-motions urdf`), for Foxglove, RViz, MoveIt and
//! the planners that load one.
//!
//! The DH chain becomes URDF joints. DH frame i is
//! T_i = T_{i−1}·Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i), with the joint variable in
//! θ_i (revolute) or d_i (prismatic). URDF moves a joint last, after its
//! fixed origin, so joint i's origin is X_{i−1}·Tz(d_i)·Rz(θ_i) and its
//! motion a rotation about, or translation along, its z axis. Here
//! X_{i−1} = Tx(a_{i−1})·Rx(α_{i−1}) is the previous row's constant part,
//! and the identity for the first joint. Rz and Tz commute, so the
//! product is the DH chain.
//!
//! URDF link `link<i>` is therefore DH frame i without its X_i. A fixed
//! joint with origin X_4 ends the chain in link `tip`, which is DH frame 4:
//! the boom tip.
//!
//! Limits are Table II's positions. URDF has one velocity limit per joint,
//! so it gets the larger magnitude of q̇_min and q̇_max. With a plant file
//! the effort is the actuator's largest force or torque at the supply
//! pressure over the joint's range (the boom cylinders' through their
//! largest moment arm); without one it is 0, which tools read as "no
//! force": give `--plant`.
//!
//! With a plant file (`--plant`), each link gets the inertial element of
//! the plant's `[[links]]` (mass, centre of mass and principal inertia in
//! DH frame i, moved into the URDF link frame by X_i). The payload becomes
//! a point mass in link `payload`, fixed at the tip.
//!
//! Visual elements are cylinders of 0.06 m radius along each link's
//! segment to the next joint origin. The telescope's is its travel behind
//! the tip. They are for seeing the crane, not for collision checking.

use std::fmt::Write as _;
use std::path::Path as FsPath;

use nalgebra::{Matrix3, Matrix4, Vector3};
use serde::{Deserialize, Serialize};

use crate::crane::{Crane, DhLink, JointKind, JOINT_NAMES};
use crate::error::FileError;
use crate::linkage::CylinderPins;
use crate::JOINTS;

/// Radius of the visual cylinders [m]: about a forestry boom's half-width.
const VISUAL_RADIUS_M: f64 = 0.06;

/// One link's mass properties, in its DH frame: a plant file's
/// `[[links]]` entry (the simulator's rigid body reads the same type).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInertia {
    /// Mass \[kg\].
    pub mass_kg: f64,
    /// Centre of mass in DH frame i \[m\].
    pub com_m: [f64; 3],
    /// Principal inertia about the centre of mass, frame-i axes [kg·m²].
    pub inertia_kgm2: [f64; 3],
}

/// The parts of a plant file the URDF uses: the links' mass properties,
/// the payload, and the actuators and supply pressure its joint efforts
/// come from. The other keys are the simulator's and are ignored.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct PlantBodies {
    /// One per link, in chain order.
    pub links: Vec<LinkInertia>,
    /// Payload at the tip \[kg\].
    pub payload_kg: f64,
    /// The pump's setting (`[supply] pressure_pa`).
    pub supply: Option<Supply>,
    /// One per joint, in chain order (`[[actuators]]`).
    #[serde(default)]
    pub actuators: Vec<ActuatorGeometry>,
}

/// A plant file's `[supply]`, the part the URDF uses.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct Supply {
    /// Pump pressure \[Pa\].
    pub pressure_pa: f64,
}

/// A plant file's `[[actuators]]` entry, the parts a joint's effort
/// depends on (the simulator's `hydraulics` reads the whole entry).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct ActuatorGeometry {
    /// Displacement of a rotary actuator [m³/rad].
    pub displacement_m3_rad: Option<f64>,
    /// Cylinder bore \[m\].
    pub bore_m: Option<f64>,
    /// A boom cylinder's base pin in DH frame j − 1 \[m\] ([`crate::linkage`]).
    pub base_pin_m: Option<[f64; 3]>,
    /// A boom cylinder's eye pin in DH frame j \[m\] ([`crate::linkage`]).
    pub eye_pin_m: Option<[f64; 3]>,
}

impl ActuatorGeometry {
    /// A boom cylinder's pins, if the entry has both.
    pub fn pins(&self) -> Option<CylinderPins> {
        Some(CylinderPins {
            base_m: self.base_pin_m?,
            eye_m: self.eye_pin_m?,
        })
    }

    /// The largest force or torque the actuator on `link` makes at
    /// `pressure` on its larger area, over the joint range `q` [N·m or N]:
    /// a rotary actuator p·D; a boom cylinder p·A_bore times its largest
    /// moment arm a·b·sin(φ0 + q) / L(q) over the range (the triangle of
    /// its pins, [`crate::linkage`]); a telescope cylinder p·A_bore. `None`
    /// when the entry lacks what its kind needs.
    pub fn max_effort(
        &self,
        pressure: f64,
        (q_min, q_max): (f64, f64),
        link: &DhLink,
    ) -> Option<f64> {
        if let Some(d) = self.displacement_m3_rad {
            return Some(pressure * d);
        }
        let area = std::f64::consts::PI / 4.0 * self.bore_m?.powi(2);
        let force = pressure * area;
        let Some(pins) = self.pins() else {
            return Some(force);
        };
        let t = pins.triangle(link);
        let (a, b) = (t.base_m, t.arm_m);
        let arm = |q: f64| a * b * (t.angle_offset_rad + q).sin().abs() / t.length(q);
        // sampled finely: the arm is smooth over a joint's range
        let largest = (0..=1000)
            .map(|k| arm(q_min + (q_max - q_min) * f64::from(k) / 1000.0))
            .fold(0.0, f64::max);
        Some(force * largest)
    }
}

impl PlantBodies {
    /// Reads the link masses and the payload of a plant file.
    pub fn from_file(path: &FsPath) -> Result<PlantBodies, FileError> {
        let origin = path.display().to_string();
        let text = crate::input::read_text(path).map_err(|source| FileError::Io {
            origin: origin.clone(),
            source,
        })?;
        let bodies: PlantBodies =
            toml::from_str(&text).map_err(|e| FileError::toml(&origin, &text, &e))?;
        let invalid = |field: String, reason: String| FileError::Invalid {
            origin: origin.clone(),
            field,
            reason,
        };
        if bodies.links.len() != JOINTS {
            return Err(invalid(
                "links".into(),
                format!(
                    "exactly {JOINTS} links are needed, found {}",
                    bodies.links.len()
                ),
            ));
        }
        for (i, l) in bodies.links.iter().enumerate() {
            let values = [l.mass_kg].into_iter().chain(l.com_m).chain(l.inertia_kgm2);
            if values.clone().any(|v| !v.is_finite())
                || l.mass_kg <= 0.0
                || l.inertia_kgm2.iter().any(|v| *v < 0.0)
            {
                return Err(invalid(
                    format!("links[{i}]"),
                    "mass must be positive, inertia non-negative, every value finite".into(),
                ));
            }
        }
        if let Some(supply) = bodies.supply {
            if !(supply.pressure_pa.is_finite()
                && supply.pressure_pa > 0.0
                && supply.pressure_pa <= 100e6)
            {
                return Err(invalid(
                    "supply.pressure_pa".into(),
                    format!(
                        "must be in (0, 100 MPa], got {}",
                        crate::error::shown(supply.pressure_pa)
                    ),
                ));
            }
        }
        if !bodies.actuators.is_empty() && bodies.actuators.len() != JOINTS {
            return Err(invalid(
                "actuators".into(),
                format!(
                    "one per joint ({JOINTS}) is needed, found {}",
                    bodies.actuators.len()
                ),
            ));
        }
        for (i, a) in bodies.actuators.iter().enumerate() {
            let values = [a.displacement_m3_rad, a.bore_m];
            let pins = a.base_pin_m.iter().chain(&a.eye_pin_m).flatten();
            if values
                .iter()
                .flatten()
                .any(|v| !(v.is_finite() && *v > 0.0))
                || pins.copied().any(|v| !v.is_finite())
            {
                return Err(invalid(
                    format!("actuators[{i}]"),
                    "displacement and bore must be positive, every value finite".into(),
                ));
            }
        }
        if !(bodies.payload_kg.is_finite() && bodies.payload_kg >= 0.0) {
            return Err(invalid(
                "payload_kg".into(),
                format!("must be finite and non-negative, got {}", bodies.payload_kg),
            ));
        }
        Ok(bodies)
    }
}

/// Joint `i`'s effort limit [N·m or N]: its actuator's largest force or
/// torque at the supply pressure ([`ActuatorGeometry::max_effort`]); 0
/// without a plant file (the crane file alone says nothing of the
/// hydraulics).
fn effort(crane: &Crane, bodies: Option<&PlantBodies>, i: usize, range: (f64, f64)) -> f64 {
    bodies
        .and_then(|b| {
            Some((
                b.supply?.pressure_pa,
                b.actuators.get(i)?,
                crane.links.get(i)?,
            ))
        })
        .and_then(|(p, a, link)| a.max_effort(p, range, link))
        .unwrap_or(0.0)
}

/// The URDF joint names, chain order.
pub const URDF_JOINTS: [&str; JOINTS] = ["slew", "inner_boom", "outer_boom", "telescope"];

fn rot_x(a: f64) -> Matrix4<f64> {
    let (s, c) = a.sin_cos();
    Matrix4::new(
        1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0,
    )
}

fn rot_z(a: f64) -> Matrix4<f64> {
    let (s, c) = a.sin_cos();
    Matrix4::new(
        c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    )
}

fn translation(x: f64, y: f64, z: f64) -> Matrix4<f64> {
    Matrix4::new_translation(&Vector3::new(x, y, z))
}

/// The fixed origin of each URDF joint, parent link frame to joint frame
/// (X_{i−1}·Tz(d_i)·Rz(θ_i)), and of the fixed tip joint (X_4).
pub fn joint_origins(crane: &Crane) -> ([Matrix4<f64>; JOINTS], Matrix4<f64>) {
    let x = row_ends(crane);
    let origins = std::array::from_fn(|i| {
        let before = if i == 0 {
            Matrix4::identity()
        } else {
            x[i - 1]
        };
        let link = &crane.links[i];
        before * translation(0.0, 0.0, link.d) * rot_z(link.theta)
    });
    (origins, x[JOINTS - 1])
}

/// X_i = Tx(a_i)·Rx(α_i): the constant end of each DH row.
fn row_ends(crane: &Crane) -> [Matrix4<f64>; JOINTS] {
    std::array::from_fn(|i| {
        let l = &crane.links[i];
        translation(l.a, 0.0, 0.0) * rot_x(l.alpha)
    })
}

/// Parent-to-child transform of each URDF joint at joint values `q`:
/// `base`→`link1` … `link3`→`link4`, then `link4`→`tip`. Their product is
/// DH frame 4 (`Crane::frames`, tested).
pub fn link_transforms(crane: &Crane, q: &[f64; JOINTS]) -> [Matrix4<f64>; JOINTS + 1] {
    let (origins, tip) = joint_origins(crane);
    std::array::from_fn(|i| {
        if i == JOINTS {
            return tip;
        }
        let motion = match crane.links[i].joint {
            JointKind::Revolute => rot_z(q[i]),
            JointKind::Prismatic => translation(0.0, 0.0, q[i]),
        };
        origins[i] * motion
    })
}

/// Roll, pitch, yaw of a rotation, URDF's convention: R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).atan2((r[(0, 0)] * r[(0, 0)] + r[(1, 0)] * r[(1, 0)]).sqrt());
    if r[(2, 0)].abs() > 1.0 - 1e-12 {
        // gimbal lock: roll and yaw turn about the same axis; put it in roll
        [(-r[(1, 2)]).atan2(r[(1, 1)]), pitch, 0.0]
    } else {
        [
            r[(2, 1)].atan2(r[(2, 2)]),
            pitch,
            r[(1, 0)].atan2(r[(0, 0)]),
        ]
    }
}

/// A number as URDF text: the shortest decimal that reads back to the same
/// f64, with rounding noise below 1e-12 (sin π/2 and the like) written as 0.
fn num(v: f64) -> String {
    if v.abs() < 1e-12 {
        "0".into()
    } else {
        format!("{v}")
    }
}

/// "x y z" of three numbers.
fn triple(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

/// An `<origin>` element of a transform.
fn origin(t: &Matrix4<f64>) -> String {
    let r = t.fixed_view::<3, 3>(0, 0).into_owned();
    format!(
        r#"<origin xyz="{}" rpy="{}"/>"#,
        triple([t[(0, 3)], t[(1, 3)], t[(2, 3)]]),
        triple(rpy(&r))
    )
}

/// A visual cylinder from `from` to `to` (link frame).
fn segment_visual(from: Vector3<f64>, to: Vector3<f64>) -> String {
    let v = to - from;
    let length = v.norm();
    if length < 1e-9 {
        return String::new();
    }
    let mid = from + 0.5 * v;
    let pitch = (v.x.hypot(v.y)).atan2(v.z);
    let yaw = v.y.atan2(v.x);
    format!(
        r#"    <visual>
      <origin xyz="{}" rpy="{}"/>
      <geometry><cylinder radius="{VISUAL_RADIUS_M}" length="{}"/></geometry>
      <material name="boom"/>
    </visual>
"#,
        triple([mid.x, mid.y, mid.z]),
        triple([0.0, pitch, yaw]),
        num(length)
    )
}

/// An `<inertial>` element: mass, centre of mass and principal inertia in
/// the frame `frame` (link frame of the frame the values are given in).
fn inertial(frame: &Matrix4<f64>, mass: f64, com: [f64; 3], inertia: [f64; 3]) -> String {
    let at = frame * translation(com[0], com[1], com[2]);
    format!(
        r#"    <inertial>
      {}
      <mass value="{}"/>
      <inertia ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{}"/>
    </inertial>
"#,
        origin(&at),
        num(mass),
        num(inertia[0]),
        num(inertia[1]),
        num(inertia[2])
    )
}

/// The visual segments of each URDF link, in its own frame: (link name,
/// from, to) \[m\]. The base carries the slew column up to the slew joint;
/// each boom link the segment to the next joint's origin (at q = 0); the
/// telescope its travel behind the tip. The logs' 3D scene draws the same.
pub fn visual_segments(crane: &Crane) -> Vec<(String, Vector3<f64>, Vector3<f64>)> {
    let x = row_ends(crane);
    let mut out = vec![(
        "base".to_string(),
        Vector3::zeros(),
        Vector3::new(0.0, 0.0, crane.links[0].d),
    )];
    for (i, link) in crane.links.iter().enumerate() {
        let name = format!("link{}", i + 1);
        let (from, to) = if link.joint == JointKind::Prismatic {
            let travel = crane.limits.q_max[i] - crane.limits.q_min[i];
            (Vector3::new(0.0, 0.0, -travel), Vector3::zeros())
        } else {
            let next = if i + 1 < JOINTS {
                x[i] * translation(0.0, 0.0, crane.links[i + 1].d)
            } else {
                x[i]
            };
            (
                Vector3::zeros(),
                Vector3::new(next[(0, 3)], next[(1, 3)], next[(2, 3)]),
            )
        };
        if (to - from).norm() > 1e-9 {
            out.push((name, from, to));
        }
    }
    out
}

/// The URDF document of `crane`, with the mass properties of `bodies` if
/// given (module documentation).
pub fn urdf(crane: &Crane, bodies: Option<&PlantBodies>) -> String {
    let links = &crane.links;
    let x = row_ends(crane);
    let (origins, _) = joint_origins(crane);
    let mut out = String::new();
    let _ = writeln!(out, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(
        out,
        "<!-- {}: generated by `crane-motions urdf` from the crane file's DH rows and Table II limits{}; do not edit. -->",
        crane.name,
        if bodies.is_some() {
            " and the plant file's link masses"
        } else {
            ""
        }
    );
    let _ = writeln!(out, r#"<robot name="{}">"#, xml_escape(&crane.name));
    let _ = writeln!(
        out,
        r#"  <material name="boom"><color rgba="0.85 0.55 0.1 1"/></material>"#
    );
    let segments = visual_segments(crane);
    let visuals = |link: &str| -> String {
        segments
            .iter()
            .filter(|(name, _, _)| name == link)
            .map(|(_, from, to)| segment_visual(*from, *to))
            .collect()
    };
    let _ = writeln!(out, r#"  <link name="base">"#);
    out.push_str(&visuals("base"));
    let _ = writeln!(out, "  </link>");
    for (i, link) in links.iter().enumerate() {
        let name = format!("link{}", i + 1);
        let _ = writeln!(out, r#"  <link name="{name}">"#);
        out.push_str(&visuals(&name));
        if let Some(b) = bodies {
            let l = &b.links[i];
            out.push_str(&inertial(&x[i], l.mass_kg, l.com_m, l.inertia_kgm2));
        }
        let _ = writeln!(out, "  </link>");
        out.push_str(&joint_element(crane, bodies, i, link.joint, &origins[i]));
    }
    let _ = writeln!(out, r#"  <link name="tip"/>"#);
    let _ = writeln!(
        out,
        r#"  <joint name="tip" type="fixed">
    <parent link="link{JOINTS}"/>
    <child link="tip"/>
    {}
  </joint>"#,
        origin(&x[JOINTS - 1])
    );
    if let Some(b) = bodies {
        out.push_str(&payload_elements(b));
    }
    let _ = writeln!(out, "</robot>");
    out
}

/// Joint `i`'s element: its parent and child links, the fixed transform
/// `fixed` to its frame, its axis and its limits (the effort from the
/// actuator's force and arm, `effort`).
fn joint_element(
    crane: &Crane,
    bodies: Option<&PlantBodies>,
    i: usize,
    joint: JointKind,
    fixed: &Matrix4<f64>,
) -> String {
    let name = format!("link{}", i + 1);
    let parent = if i == 0 {
        "base".to_string()
    } else {
        format!("link{i}")
    };
    let kind = match joint {
        JointKind::Revolute => "revolute",
        JointKind::Prismatic => "prismatic",
    };
    let (lower, upper) = (crane.limits.q_min[i], crane.limits.q_max[i]);
    let velocity = crane.limits.qd_min[i]
        .abs()
        .max(crane.limits.qd_max[i].abs());
    format!(
        r#"  <!-- {} -->
  <joint name="{}" type="{kind}">
    <parent link="{parent}"/>
    <child link="{name}"/>
    {}
    <axis xyz="0 0 1"/>
    <limit lower="{}" upper="{}" velocity="{}" effort="{}"/>
  </joint>
"#,
        JOINT_NAMES[i],
        URDF_JOINTS[i],
        origin(fixed),
        num(lower),
        num(upper),
        num(velocity),
        num(effort(crane, bodies, i, (lower, upper)).round())
    )
}

/// The payload as a point mass fixed at the tip.
fn payload_elements(b: &PlantBodies) -> String {
    format!(
        r#"  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="payload" type="fixed">
    <parent link="tip"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
"#,
        num(b.payload_kg)
    )
}

/// `s` with the five XML special characters escaped.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotation(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
        let r = |m: Matrix4<f64>| m.fixed_view::<3, 3>(0, 0).into_owned();
        let (sp, cp) = pitch.sin_cos();
        let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
        r(rot_z(yaw)) * ry * r(rot_x(roll))
    }

    #[test]
    fn rpy_inverts_the_urdf_rotation() {
        for (roll, pitch, yaw) in [
            (0.3, -0.4, 1.2),
            (-2.0, 1.0, -3.0),
            (std::f64::consts::FRAC_PI_2, 0.0, 0.1192),
            (0.2, std::f64::consts::FRAC_PI_2, 0.0),
        ] {
            let r = rotation(roll, pitch, yaw);
            let [a, b, c] = rpy(&r);
            assert!(
                (rotation(a, b, c) - r).norm() < 1e-12,
                "{roll} {pitch} {yaw}"
            );
        }
    }

    #[test]
    fn link_transforms_chain_to_the_dh_tip_frame() {
        let crane = Crane::umea_lab();
        for q in [
            [0.2, 0.9, -1.5, 0.7],
            [-1.0, -0.45, -2.7, 0.0],
            [0.5, 1.37, -0.1, 1.55],
        ] {
            let t = link_transforms(&crane, &q)
                .iter()
                .fold(Matrix4::identity(), |acc, m| acc * m);
            assert!((t - crane.frames(&q)[JOINTS]).abs().max() < 1e-12);
        }
    }

    #[test]
    fn names_are_escaped() {
        assert_eq!(xml_escape(r#"a<b>&"c'"#), "a&lt;b&gt;&amp;&quot;c&apos;");
    }
}
