//! The velocity envelope of eq. (11): the largest path speed θ̇ ≥ 0 that each
//! joint's velocity limit allows at θ, and their minimum, plus the two
//! optimization objectives computed from it (area under the envelope, and the
//! traversal time riding the envelope).

use serde::Serialize;

use crate::crane::JointLimits;
use crate::joint_path::JointPoint;
use crate::JOINTS;

/// Speeds above this are treated as this in integrals (a joint that does not
/// move along the path does not limit θ̇ at all; its limit is +∞).
pub const ENVELOPE_CAP: f64 = 1e3;

/// Eq. (11) for one joint: θ̇_max = max(q̇_max/φ', q̇_min/φ'); +∞ where φ' = 0.
pub fn joint_speed_limit(dq: f64, qd_min: f64, qd_max: f64) -> f64 {
    if dq > 0.0 {
        qd_max / dq
    } else if dq < 0.0 {
        qd_min / dq
    } else {
        f64::INFINITY
    }
}

/// The envelope at one θ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnvelopePoint {
    /// Path parameter.
    pub theta: f64,
    /// θ̇ limit of each joint (+∞ when the joint does not move).
    pub per_joint: [f64; JOINTS],
    /// min over joints: the envelope value.
    pub value: f64,
    /// Index of the joint that sets it.
    pub limiting_joint: usize,
}

/// The envelope at a joint-path point.
pub fn envelope_at(point: &JointPoint, limits: &JointLimits) -> EnvelopePoint {
    let per_joint: [f64; JOINTS] =
        std::array::from_fn(|j| joint_speed_limit(point.dq[j], limits.qd_min[j], limits.qd_max[j]));
    let (limiting_joint, value) = per_joint
        .iter()
        .copied()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, f64::INFINITY));
    EnvelopePoint {
        theta: point.theta,
        per_joint,
        value,
        limiting_joint,
    }
}

/// The envelope along sampled joint-path points.
pub fn envelope(points: &[JointPoint], limits: &JointLimits) -> Vec<EnvelopePoint> {
    points.iter().map(|p| envelope_at(p, limits)).collect()
}

/// Area ∫ min(envelope, cap) dθ by the trapezoidal rule (the paper's
/// objective, Section IV-B).
pub fn area(env: &[EnvelopePoint]) -> f64 {
    env.windows(2)
        .map(|w| {
            0.5 * (w[0].value.min(ENVELOPE_CAP) + w[1].value.min(ENVELOPE_CAP))
                * (w[1].theta - w[0].theta)
        })
        .sum()
}

/// Traversal time ∫ dθ / envelope(θ) by the trapezoidal rule \[s\]: the time
/// to traverse the path riding the envelope, the shortest possible under the
/// velocity limits alone.
pub fn traversal_time(env: &[EnvelopePoint]) -> f64 {
    env.windows(2)
        .map(|w| 0.5 * (1.0 / w[0].value + 1.0 / w[1].value) * (w[1].theta - w[0].theta))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq11_picks_the_limit_in_the_direction_of_motion() {
        assert_eq!(joint_speed_limit(0.5, -0.4, 0.2), 0.4);
        assert_eq!(joint_speed_limit(-0.5, -0.4, 0.2), 0.8);
        assert_eq!(joint_speed_limit(0.0, -0.4, 0.2), f64::INFINITY);
    }

    #[test]
    fn envelope_is_min_over_joints_and_integrals_are_exact_for_constants() {
        let limits = crate::crane::Crane::umea_lab().limits;
        let pts: Vec<JointPoint> = (0..11)
            .map(|i| JointPoint {
                theta: i as f64 * 0.1,
                q: [0.0; 4],
                dq: [0.0, 0.42, -0.2, 0.0],
                ddq: [0.0; 4],
            })
            .collect();
        let env = envelope(&pts, &limits);
        // q2: 0.21/0.42 = 0.5; q3: -0.43/-0.2 = 2.15 → q2 limits
        assert!((env[3].value - 0.5).abs() < 1e-15);
        assert_eq!(env[3].limiting_joint, 1);
        assert!((area(&env) - 0.5).abs() < 1e-12);
        assert!((traversal_time(&env) - 2.0).abs() < 1e-12);
    }
}
