//! A boom cylinder's linkage: where its two pins sit on the links it joins,
//! and the triangle its length and moment arm follow from.
//!
//! A boom cylinder joins a base pin on link j − 1 to an eye pin on link j,
//! and joint j turns link j about the z axis of DH frame j − 1. The base
//! pin is stated in DH frame j − 1, the eye pin in DH frame j (the frames a
//! plant file's centres of mass are stated in: frame i is at the far end of
//! link i). With both pins in one plane normal to the joint axis, the
//! cylinder is the third side of a triangle with the joint: sides a (joint
//! axis to base pin) and b (joint axis to eye pin) at the included angle
//! φ0 + q, so its length is L = √(a² + b² − 2ab·cos(φ0 + q)) and its moment
//! arm dL/dq = ab·sin(φ0 + q)/L. φ0 is the eye pin's angle about the joint
//! axis at q = 0 less the base pin's, in [0, 2π).

use std::f64::consts::{PI, TAU};

use nalgebra::{Vector3, Vector4};

use crate::crane::{DhLink, JointKind};

/// How far apart along the joint axis the two pins may be \[m\]: 1 mm. The
/// triangle is planar; a 1 mm skew changes a 0.5 m cylinder's length by
/// (1e-3)²/(2·0.5) = 1 µm, and a larger one is a drawing error, not a
/// linkage the model describes.
pub const PIN_PLANE_TOLERANCE_M: f64 = 1e-3;

/// Distances from the joint axis a pin may have \[m\]: a crane's boom
/// linkages, 5 cm (a pin on the joint itself has no lever) to 5 m.
pub const PIN_DISTANCE_M: (f64, f64) = (0.05, 5.0);

/// A boom cylinder's pins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CylinderPins {
    /// The base pin in DH frame j − 1 (on the link the joint turns from) \[m\].
    pub base_m: [f64; 3],
    /// The eye pin in DH frame j (on the link the cylinder turns) \[m\].
    pub eye_m: [f64; 3],
}

/// The triangle of a boom cylinder and its joint (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// a: the joint axis to the base pin \[m\].
    pub base_m: f64,
    /// b: the joint axis to the eye pin \[m\].
    pub arm_m: f64,
    /// φ0: the included angle at q = 0 \[rad\], in [0, 2π).
    pub angle_offset_rad: f64,
}

impl Triangle {
    /// The cylinder's pin-to-pin length at joint angle `q` \[m\].
    pub fn length(&self, q: f64) -> f64 {
        let (a, b) = (self.base_m, self.arm_m);
        (a * a + b * b - 2.0 * a * b * (self.angle_offset_rad + q).cos()).sqrt()
    }
}

impl CylinderPins {
    /// The eye pin in DH frame j − 1 at joint angle `q` of `link` (link j).
    pub fn eye_in_parent(&self, link: &DhLink, q: f64) -> Vector3<f64> {
        let [x, y, z] = self.eye_m;
        let p = link.transform(q) * Vector4::new(x, y, z, 1.0);
        Vector3::new(p.x, p.y, p.z)
    }

    /// The triangle the pins make with `link`'s joint (module
    /// documentation); [`CylinderPins::check`] says whether it is one.
    pub fn triangle(&self, link: &DhLink) -> Triangle {
        let [bx, by, _] = self.base_m;
        let eye = self.eye_in_parent(link, 0.0);
        Triangle {
            base_m: bx.hypot(by),
            arm_m: eye.x.hypot(eye.y),
            angle_offset_rad: (eye.y.atan2(eye.x) - by.atan2(bx)).rem_euclid(TAU),
        }
    }

    /// The triangle, if the pins make one a cylinder can drive over the
    /// joint travel `q0 … q1`: a revolute joint; finite pins in one plane
    /// normal to its axis ([`PIN_PLANE_TOLERANCE_M`]), each
    /// [`PIN_DISTANCE_M`] from it; and no dead point on the way (the
    /// included angle never 0 or π, where the moment arm vanishes and the
    /// cylinder cannot turn the joint). The error says which.
    pub fn check(&self, link: &DhLink, (q0, q1): (f64, f64)) -> Result<Triangle, String> {
        if link.joint != JointKind::Revolute {
            return Err("a boom cylinder turns a revolute joint".into());
        }
        if !self.base_m.iter().chain(&self.eye_m).all(|v| v.is_finite()) {
            return Err("every pin coordinate must be finite".into());
        }
        let skew = self.base_m[2] - self.eye_in_parent(link, 0.0).z;
        if skew.abs() > PIN_PLANE_TOLERANCE_M {
            return Err(format!(
                "the pins are {:.4} m apart along the joint axis (at most {PIN_PLANE_TOLERANCE_M} m: the linkage is planar)",
                skew.abs()
            ));
        }
        let t = self.triangle(link);
        let (lo, hi) = PIN_DISTANCE_M;
        for (pin, d) in [("base", t.base_m), ("eye", t.arm_m)] {
            if !(lo..=hi).contains(&d) {
                return Err(format!(
                    "the {pin} pin is {d:.4} m from the joint axis, outside [{lo}, {hi}] m"
                ));
            }
        }
        // the included angle over the travel, within one half turn
        let (from, to) = (t.angle_offset_rad + q0, t.angle_offset_rad + q1);
        let half_turn = |x: f64| (x / PI).floor();
        if half_turn(from) != half_turn(to) || from.rem_euclid(PI) == 0.0 {
            return Err(format!(
                "the included angle runs {from:.4} … {to:.4} rad over the joint's travel, through a dead point (0 or π, no moment arm)"
            ));
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boom(theta: f64, a: f64, alpha: f64) -> DhLink {
        DhLink {
            joint: JointKind::Revolute,
            theta,
            d: 0.0,
            a,
            alpha,
        }
    }

    #[test]
    fn a_right_angle_by_hand() {
        // link along x of length 2; base pin 0.5 below the joint, eye pin
        // on the link 1 m out: at q = 0 the sides are 0.5 and 1 at 90°
        let link = boom(0.0, 2.0, 0.0);
        let pins = CylinderPins {
            base_m: [0.0, -0.5, 0.0],
            eye_m: [-1.0, 0.0, 0.0],
        };
        let t = pins.check(&link, (-1.0, 1.0)).unwrap();
        assert!((t.base_m - 0.5).abs() < 1e-15 && (t.arm_m - 1.0).abs() < 1e-15);
        assert!((t.angle_offset_rad - PI / 2.0).abs() < 1e-15);
        assert!((t.length(0.0) - 1.25f64.sqrt()).abs() < 1e-15);
        // raising the link by q opens the angle: at q = π/2 the sides are in line
        assert!((t.length(PI / 2.0) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn the_length_is_the_distance_between_the_pins_at_every_angle() {
        // a twisted link (α = π/2) with an offset, as the outer boom's
        let link = boom(1.45, 0.104, PI / 2.0);
        let pins = CylinderPins {
            base_m: [-0.995, -0.101, 0.0],
            eye_m: [-0.155, 0.0, 0.295],
        };
        let t = pins.check(&link, (-2.7, -0.1)).unwrap();
        for k in 0..=100 {
            let q = -2.7 + 2.6 * f64::from(k) / 100.0;
            let base = Vector3::from(pins.base_m);
            let distance = (pins.eye_in_parent(&link, q) - base).norm();
            assert!((distance - t.length(q)).abs() < 1e-12, "{q}");
        }
    }

    #[test]
    fn pins_that_are_no_linkage_are_named() {
        let link = boom(0.0, 2.0, 0.0);
        let good = CylinderPins {
            base_m: [0.0, -0.5, 0.0],
            eye_m: [-1.0, 0.0, 0.0],
        };
        let skewed = CylinderPins {
            eye_m: [-1.0, 0.0, 0.01],
            ..good
        };
        assert!(skewed
            .check(&link, (0.0, 1.0))
            .unwrap_err()
            .contains("along the joint axis"));
        let on_axis = CylinderPins {
            base_m: [0.0, -0.01, 0.0],
            ..good
        };
        assert!(on_axis
            .check(&link, (0.0, 1.0))
            .unwrap_err()
            .contains("base pin"));
        // from 90° the travel of 2 rad passes the straight line at π
        assert!(good
            .check(&link, (0.0, 2.0))
            .unwrap_err()
            .contains("dead point"));
        let nan = CylinderPins {
            base_m: [f64::NAN, 0.0, 0.0],
            ..good
        };
        assert!(nan.check(&link, (0.0, 1.0)).unwrap_err().contains("finite"));
        let telescope = DhLink {
            joint: JointKind::Prismatic,
            ..link
        };
        assert!(good
            .check(&telescope, (0.0, 1.0))
            .unwrap_err()
            .contains("revolute"));
    }
}
