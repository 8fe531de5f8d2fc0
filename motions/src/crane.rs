//! The crane description: Denavit-Hartenberg links (paper Table I) and joint
//! limits (Table II plus our acceleration limits), loaded from a TOML crane
//! file and validated.
//!
//! The default crane is `motions/cranes/umea-lab.toml`, compiled in, so the
//! paper's numbers live in exactly one place.

use std::path::Path as FsPath;

use serde::{Deserialize, Serialize};

use crate::error::{FieldError, FileError};
use crate::JOINTS;

/// Human-readable joint names, in joint order.
pub const JOINT_NAMES: [&str; JOINTS] = [
    "q1 (slew)",
    "q2 (inner boom)",
    "q3 (outer boom)",
    "q4 (telescope)",
];

/// Unit of each joint's position (velocity and acceleration add /s and /s²).
pub const JOINT_UNITS: [&str; JOINTS] = ["rad", "rad", "rad", "m"];

/// The built-in crane file (paper Tables I and II).
pub const DEFAULT_CRANE_TOML: &str = include_str!("../cranes/umea-lab.toml");

/// Name of the built-in crane, usable as `crane = "umea-lab"` in a spec.
pub const DEFAULT_CRANE_NAME: &str = "umea-lab";

/// Kind of a joint in the DH chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// θ_i = q_i + `theta`.
    Revolute,
    /// d_i = q_i + `d`.
    Prismatic,
}

/// One row of the DH table, A_i = Rot_z(θ) Trans_z(d) Trans_x(a) Rot_x(α) (eq. 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// Whether q_i adds to θ (revolute) or to d (prismatic).
    pub joint: JointKind,
    /// Joint angle θ_i, or its constant offset for a revolute joint \[rad\].
    pub theta: f64,
    /// Link offset d_i, or its constant offset for a prismatic joint \[m\].
    pub d: f64,
    /// Link length a_i \[m\].
    pub a: f64,
    /// Link twist α_i \[rad\].
    pub alpha: f64,
}

/// Joint limits. Positions in rad (q1..q3) and m (q4); derivatives per second.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    /// Lower position limit per joint (Table II, q_min).
    pub q_min: [f64; JOINTS],
    /// Upper position limit per joint (Table II, q_max).
    pub q_max: [f64; JOINTS],
    /// Lower (negative) velocity limit per joint (Table II, q̇_min).
    pub qd_min: [f64; JOINTS],
    /// Upper (positive) velocity limit per joint (Table II, q̇_max).
    pub qd_max: [f64; JOINTS],
    /// Symmetric acceleration limit |q̈| ≤ qdd_max per joint (our assumption,
    /// not in the paper; see the crane file for the reasoning).
    pub qdd_max: [f64; JOINTS],
    /// Symmetric jerk limit |d³q/dt³| ≤ qddd_max per joint (our assumption,
    /// not in the paper; see the crane file for the reasoning). Used by the
    /// jerk-limited profile.
    pub qddd_max: [f64; JOINTS],
}

/// A validated crane: name, DH chain and limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crane {
    /// Short identifier, e.g. `umea-lab`.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// DH links, base to tip (exactly four).
    pub links: Vec<DhLink>,
    /// Joint limits.
    pub limits: JointLimits,
}

impl Crane {
    /// The paper's crane (Tables I and II, our acceleration limits).
    pub fn umea_lab() -> Crane {
        match Crane::from_toml_str(DEFAULT_CRANE_TOML, "<built-in umea-lab>") {
            Ok(crane) => crane,
            // The built-in file is tested (`default_crane_parses`); reaching
            // this would be a build defect, not a user error.
            Err(e) => unreachable!("built-in crane file is invalid: {e}"),
        }
    }

    /// Parses and validates a crane from TOML text; `origin` names the source
    /// in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Crane, FileError> {
        let crane: Crane = toml::from_str(text).map_err(|e| FileError::toml(origin, text, &e))?;
        crane
            .validate()
            .map_err(|FieldError { field, reason }| FileError::Invalid {
                origin: origin.to_string(),
                field,
                reason,
            })?;
        Ok(crane)
    }

    /// Reads a crane file.
    pub fn from_file(path: &FsPath) -> Result<Crane, FileError> {
        let text = crate::input::read_text(path).map_err(|e| FileError::Io {
            origin: path.display().to_string(),
            source: e,
        })?;
        Crane::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every number; returns (field, reason) of the first problem.
    fn validate(&self) -> Result<(), FieldError> {
        if self.links.len() != JOINTS {
            return Err(FieldError::new(
                "links".into(),
                format!(
                    "exactly {JOINTS} links are needed, found {}",
                    self.links.len()
                ),
            ));
        }
        for (i, link) in self.links.iter().enumerate() {
            validate_link(i, link)?;
        }
        for j in 0..JOINTS {
            validate_joint_limits(&self.limits, j)?;
        }
        crate::kinematics::check_structure(&self.links)
    }
}

/// DH row `i`: every parameter finite and within ±[`MAX_LINK_PARAMETER`].
fn validate_link(i: usize, link: &DhLink) -> Result<(), FieldError> {
    for (name, v) in [
        ("theta", link.theta),
        ("d", link.d),
        ("a", link.a),
        ("alpha", link.alpha),
    ] {
        if !v.is_finite() {
            return Err(FieldError::new(
                format!("links[{i}].{name}"),
                format!("must be finite, got {v}"),
            ));
        }
        if v.abs() > MAX_LINK_PARAMETER {
            return Err(FieldError::new(
                format!("links[{i}].{name}"),
                format!(
                    "must be within ±{MAX_LINK_PARAMETER}, got {}",
                    crate::error::shown(v)
                ),
            ));
        }
    }
    Ok(())
}

/// Joint `j`'s limits: finite, of magnitudes a crane has, ordered
/// (q_min < q_max, qd_min < 0 < qd_max, positive acceleration and jerk)
/// and each rate limit at least [`MIN_RATE_LIMIT`] in size.
fn validate_joint_limits(l: &JointLimits, j: usize) -> Result<(), FieldError> {
    let checks = [
        ("q_min", l.q_min[j]),
        ("q_max", l.q_max[j]),
        ("qd_min", l.qd_min[j]),
        ("qd_max", l.qd_max[j]),
        ("qdd_max", l.qdd_max[j]),
        ("qddd_max", l.qddd_max[j]),
    ];
    for (name, v) in checks {
        if !v.is_finite() {
            return Err(FieldError::new(
                format!("limits.{name}[{j}]"),
                format!("must be finite, got {v}"),
            ));
        }
    }
    // magnitudes no crane has: the lab crane's are 1–3 orders below
    for (name, v, bound) in [
        ("q_min", l.q_min[j], MAX_POSITION),
        ("q_max", l.q_max[j], MAX_POSITION),
        ("qd_min", l.qd_min[j], MAX_VELOCITY),
        ("qd_max", l.qd_max[j], MAX_VELOCITY),
        ("qdd_max", l.qdd_max[j], MAX_ACCELERATION),
        ("qddd_max", l.qddd_max[j], MAX_JERK),
    ] {
        if v.abs() > bound {
            return Err(FieldError::new(
                format!("limits.{name}[{j}]"),
                format!("must be within ±{bound}, got {}", crate::error::shown(v)),
            ));
        }
    }
    if l.q_min[j] >= l.q_max[j] {
        return Err(FieldError::new(
            format!("limits.q_min[{j}]"),
            format!(
                "must be below limits.q_max[{j}] = {}, got {}",
                l.q_max[j], l.q_min[j]
            ),
        ));
    }
    if l.qd_min[j] >= 0.0 {
        return Err(FieldError::new(
            format!("limits.qd_min[{j}]"),
            format!("must be negative, got {}", l.qd_min[j]),
        ));
    }
    if l.qd_max[j] <= 0.0 {
        return Err(FieldError::new(
            format!("limits.qd_max[{j}]"),
            format!("must be positive, got {}", l.qd_max[j]),
        ));
    }
    for (name, v) in [("qdd_max", l.qdd_max[j]), ("qddd_max", l.qddd_max[j])] {
        if v <= 0.0 {
            return Err(FieldError::new(
                format!("limits.{name}[{j}]"),
                format!("must be positive, got {v}"),
            ));
        }
    }
    for (name, v) in [
        ("qd_min", -l.qd_min[j]),
        ("qd_max", l.qd_max[j]),
        ("qdd_max", l.qdd_max[j]),
        ("qddd_max", l.qddd_max[j]),
    ] {
        if v < MIN_RATE_LIMIT {
            return Err(FieldError::new(
                format!("limits.{name}[{j}]"),
                format!(
                    "must be at least {MIN_RATE_LIMIT} in size, got {}",
                    crate::error::shown(if name == "qd_min" { -v } else { v })
                ),
            ));
        }
    }
    Ok(())
}

/// Largest |θ|, |d|, |a|, |α| of a DH row [m or rad]: 100. A forestry
/// crane reaches 10–12 m (the lab crane's longest row is 2.2 m) and its
/// angles lie within ±π; beyond this a file is a typo, not a crane.
pub const MAX_LINK_PARAMETER: f64 = 100.0;

/// Largest |q_min|, |q_max| [rad or m]: 100 (the lab crane's are within
/// 2.7; a slew of ±100 rad or a 100 m telescope is no crane).
pub const MAX_POSITION: f64 = 100.0;

/// Largest |qd| limit [rad/s or m/s]: 10, about 25 times the lab crane's
/// fastest joint (0.67 m/s): a hydraulic crane joint at 10 rad/s would
/// turn 1.6 revolutions a second.
pub const MAX_VELOCITY: f64 = 10.0;

/// Largest qdd limit [rad/s² or m/s²]: 100, about 70 times the lab crane's
/// (1.5).
pub const MAX_ACCELERATION: f64 = 100.0;

/// Largest qddd limit [rad/s³ or m/s³]: 10,000, about 1,700 times the lab
/// crane's (6): the profile's jerk steps stay representable at the
/// planner's 10 ms samples.
pub const MAX_JERK: f64 = 10_000.0;

/// Smallest size of a velocity, acceleration or jerk limit [per s, s², s³]:
/// 0.001. A joint limited to 1 mrad/s needs 17 minutes for one radian
/// (the lab crane's slowest limit is 0.16 rad/s); below it a file is a
/// typo, and a plan would never end.
pub const MIN_RATE_LIMIT: f64 = 1e-3;

/// 1-based "line L, column C" of a byte offset, for error messages (the
/// crane and spec files here, the plant and scenario files of crane-sim).
pub fn line_col(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |s| s.chars().count()) + 1;
    format!("line {line}, column {col}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_crane_parses_with_table_values() {
        let c = Crane::umea_lab();
        assert_eq!(c.name, "umea-lab");
        assert_eq!(c.links[0].d, 2.202);
        assert_eq!(c.links[1].theta, 0.1192);
        assert_eq!(c.links[1].a, 1.4);
        assert_eq!(c.links[2].a, 0.104);
        assert!((c.links[2].theta - (std::f64::consts::FRAC_PI_2 - 0.1192)).abs() < 1e-15);
        assert_eq!(c.links[3].d, 1.813);
        assert_eq!(c.limits.q_min, [-1.0, -0.45, -2.7, 0.0]);
        assert_eq!(c.limits.q_max, [0.5, 1.37, -0.1, 1.55]);
        assert_eq!(c.limits.qd_min, [-0.4, -0.16, -0.43, -0.67]);
        assert_eq!(c.limits.qd_max, [0.4, 0.21, 0.39, 0.5]);
    }

    fn with_replaced(from: &str, to: &str) -> Result<Crane, FileError> {
        assert!(DEFAULT_CRANE_TOML.contains(from), "{from}");
        Crane::from_toml_str(&DEFAULT_CRANE_TOML.replacen(from, to, 1), "test.toml")
    }

    /// Magnitudes no crane has are refused naming the field, and a huge
    /// value is shown in scientific notation, not as 301 digits.
    #[test]
    fn absurd_magnitudes_are_refused() {
        let e = with_replaced("qd_max = [0.4,", "qd_max = [1e30,").unwrap_err();
        assert_eq!(
            e.to_string(),
            "test.toml: limits.qd_max[0]: must be within ±10, got 1e30"
        );
        let e = with_replaced("qddd_max = [2.0,", "qddd_max = [1e5,").unwrap_err();
        assert!(
            e.to_string()
                .contains("limits.qddd_max[0]: must be within ±10000"),
            "{e}"
        );
        let e = with_replaced("a = 0.0\n", "a = 1e300\n").unwrap_err();
        assert!(
            e.to_string().contains("must be within ±100, got 1e300"),
            "{e}"
        );
        assert!(e.to_string().len() < 100, "{e}");
        let e = with_replaced("qd_max = [0.4,", "qd_max = [1e-300,").unwrap_err();
        assert_eq!(
            e.to_string(),
            "test.toml: limits.qd_max[0]: must be at least 0.001 in size, got 1e-300"
        );
        // the lab crane's own values are far inside every bound
        assert!(with_replaced("qd_max = [0.4,", "qd_max = [9.9,").is_ok());
    }

    #[test]
    fn negative_velocity_limit_is_named() {
        let e = with_replaced("qd_max = [0.4,", "qd_max = [-0.4,").unwrap_err();
        assert_eq!(
            e.to_string(),
            "test.toml: limits.qd_max[0]: must be positive, got -0.4"
        );
    }

    #[test]
    fn nan_is_rejected() {
        let e = with_replaced("d = 2.202", "d = nan").unwrap_err();
        assert_eq!(
            e.to_string(),
            "test.toml: links[0].d: must be finite, got NaN"
        );
    }

    #[test]
    fn unknown_key_is_rejected_with_position() {
        let e = with_replaced("[limits]", "[limits]\nq_mni = 1").unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("test.toml: line "), "{s}");
        assert!(s.contains("unknown field `q_mni`"), "{s}");
    }

    #[test]
    fn missing_limit_is_reported() {
        let e = with_replaced("qdd_max = [0.5, 0.5, 1.0, 1.5]", "").unwrap_err();
        assert!(e.to_string().contains("missing field `qdd_max`"), "{e}");
    }

    #[test]
    fn inverted_position_limits_are_rejected() {
        let e = with_replaced("q_min = [-1.0,", "q_min = [1.0,").unwrap_err();
        assert_eq!(
            e.to_string(),
            "test.toml: limits.q_min[0]: must be below limits.q_max[0] = 0.5, got 1"
        );
    }

    #[test]
    fn unsupported_structure_is_rejected() {
        let e = with_replaced("alpha = 0.0", "alpha = 0.3").unwrap_err();
        assert!(e.to_string().contains("links[1].alpha"), "{e}");
    }
}
