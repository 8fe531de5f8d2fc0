//! Telescope-independent feasibility of a tip path: whether the slew angle
//! the path needs is inside the slew limits, and whether each point is within
//! the booms' reach for some telescope extension. These findings say exactly
//! which limit fails over which stretch of θ, before any optimization.

use crate::crane::Crane;
use crate::error::Bound;
use crate::path::CartesianPath;

/// One limit failing over a stretch of the path.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// First θ of the stretch.
    pub theta_from: f64,
    /// Last θ of the stretch.
    pub theta_to: f64,
    /// What fails, with the worst value over the stretch.
    pub message: String,
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Slew(Bound),
    BeyondReach,
    InsideReach,
}

/// Scans `points` samples of the path's domain.
pub fn geometric_findings(crane: &Crane, path: &CartesianPath, points: usize) -> Vec<Finding> {
    let (t0, t1) = path.domain();
    let l = &crane.links;
    let lim = &crane.limits;
    let (a2, a3) = (l[1].a, l[2].a);
    let outer = |q4: f64| a3.hypot(l[3].d + q4);
    let (o_min, o_max) = (outer(lim.q_min[3]), outer(lim.q_max[3]));
    let reach_max = a2 + o_max;
    // smallest |a2 − L(q4)| over the stroke
    let reach_min = if (o_min..=o_max).contains(&a2) {
        0.0
    } else {
        (a2 - o_min).abs().min((a2 - o_max).abs())
    };
    let mut findings: Vec<(Kind, f64, f64, f64)> = Vec::new(); // kind, from, to, worst value
    for i in 0..points {
        let theta = t0 + (t1 - t0) * i as f64 / (points - 1) as f64;
        let p = path.eval(theta).p;
        let mut kinds = Vec::new();
        let q1 = crate::kinematics::wrap_angle(p.y.atan2(p.x) - l[0].theta);
        let q1_flipped = crate::kinematics::wrap_angle(q1 + std::f64::consts::PI);
        let inside = |q: f64| q >= lim.q_min[0] && q <= lim.q_max[0];
        if !inside(q1) && !inside(q1_flipped) {
            let bound = if q1 < lim.q_min[0] {
                Bound::Min
            } else {
                Bound::Max
            };
            kinds.push((Kind::Slew(bound), q1));
        }
        let distance = p.xy().norm().hypot(p.z - l[0].d);
        if distance > reach_max {
            kinds.push((Kind::BeyondReach, distance));
        } else if distance < reach_min {
            kinds.push((Kind::InsideReach, distance));
        }
        for (kind, value) in kinds {
            match findings.iter_mut().rev().find(|f| f.0 == kind) {
                Some(f) if f.2 >= theta - 1.5 * (t1 - t0) / (points - 1) as f64 => {
                    f.2 = theta;
                    f.3 = match kind {
                        Kind::Slew(Bound::Min) | Kind::InsideReach => f.3.min(value),
                        _ => f.3.max(value),
                    };
                }
                _ => findings.push((kind, theta, theta, value)),
            }
        }
    }
    let unit = path.theta_unit();
    findings
        .into_iter()
        .map(|(kind, from, to, worst)| {
            let message = match kind {
                Kind::Slew(bound) => {
                    let limit = if bound == Bound::Min { lim.q_min[0] } else { lim.q_max[0] };
                    format!(
                        "joint q1 (slew) would be at {worst:.4} rad, {bound} {limit} rad, \
                         for θ ∈ [{from:.4}, {to:.4}] {unit}"
                    )
                }
                Kind::BeyondReach => format!(
                    "the tip would be {worst:.4} m from the inner-boom pivot, beyond the crane's reach \
                     {reach_max:.4} m at full telescope extension, for θ ∈ [{from:.4}, {to:.4}] {unit}"
                ),
                Kind::InsideReach => format!(
                    "the tip would be {worst:.4} m from the inner-boom pivot, inside the crane's minimum \
                     reach {reach_min:.4} m, for θ ∈ [{from:.4}, {to:.4}] {unit}"
                ),
            };
            Finding {
                theta_from: from,
                theta_to: to,
                message,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::{Circle, Parabola};

    #[test]
    fn printed_parabola_fails_slew_and_reach() {
        let path = CartesianPath::Parabola(Parabola {
            slew_angle: -std::f64::consts::FRAC_PI_3,
            x_start: 1.6,
            x_end: 3.07,
            z_min: 1.5,
            z_max: 3.0,
        });
        let f = geometric_findings(&Crane::umea_lab(), &path, 301);
        assert_eq!(f.len(), 2, "{f:?}");
        assert_eq!(
            f[0].message,
            "joint q1 (slew) would be at -1.0472 rad, below its minimum -1 rad, for θ ∈ [1.6000, 3.0700] m"
        );
        assert!(
            f[1].message.contains("beyond the crane's reach 4.7646 m"),
            "{}",
            f[1].message
        );
        // radial distance 2x, height (x−h)²/4a + 3: beyond reach from about x = 2.3 m on
        assert!(f[1].theta_from > 2.0 && f[1].theta_from < 2.6, "{:?}", f[1]);
        assert_eq!(f[1].theta_to, 3.07);
    }

    #[test]
    fn paper_circle_is_geometrically_feasible() {
        let path = CartesianPath::Circle(Circle {
            radius: 0.7,
            center_x: 3.0,
            center_z: 2.5,
        });
        assert!(geometric_findings(&Crane::umea_lab(), &path, 361).is_empty());
    }
}
