//! Joint paths Φ(θ) of eq. (9): the tip path and the telescope profile give
//! q(θ) by inverse kinematics, Φ'(θ) of eq. (10) by solving the Jacobian, and
//! Φ''(θ) for the acceleration constraints.
//!
//! Φ' solves J_{1..3}·q' = p' − J_4·φ4'. Differentiating once more,
//! J·q'' + (dJ/dθ)·q' = p'', so q'' = J_{1..3}⁻¹ (p'' − J_4·φ4'' − (dJ/dθ)·q'),
//! where dJ/dθ is the directional derivative of J along q', taken by a central
//! difference in joint space (h = 1e-6, truncation error ~1e-12 relative).

use nalgebra::Vector4;

use crate::crane::Crane;
use crate::error::{KinematicsError, PlanError};
use crate::kinematics::JointVector;
use crate::path::CartesianPath;
use crate::telescope::TelescopeProfile;
use crate::JOINTS;

/// Φ and its derivatives at one θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointPoint {
    /// Path parameter.
    pub theta: f64,
    /// q = Φ(θ) [rad, rad, rad, m].
    pub q: JointVector,
    /// Φ'(θ).
    pub dq: JointVector,
    /// Φ''(θ) (zero when only first order was asked).
    pub ddq: JointVector,
}

/// The joint path of one crane following one tip path with one telescope
/// profile.
#[derive(Debug, Clone, Copy)]
pub struct JointPath<'a> {
    /// The crane.
    pub crane: &'a Crane,
    /// The tip path.
    pub path: &'a CartesianPath,
    /// q4 = φ4(θ).
    pub telescope: &'a TelescopeProfile,
}

impl JointPath<'_> {
    /// Φ(θ), Φ'(θ) and, if `second_order`, Φ''(θ). `near` selects the IK
    /// branch closest to the previous point, so sampled paths are continuous.
    pub fn eval(
        &self,
        theta: f64,
        near: Option<&JointVector>,
        second_order: bool,
    ) -> Result<JointPoint, KinematicsError> {
        let pp = self.path.eval(theta);
        let (q4, dq4, ddq4) = self.telescope.eval(theta);
        let q = self.crane.inverse(&pp.p, q4, near)?;
        let jac = self.crane.jacobian(&q);
        let dq = self.crane.joint_rates(&jac, &pp.dp, dq4)?;
        let ddq = if second_order {
            let h = 1e-6;
            let shifted = |sign: f64| {
                let mut qs = q;
                for j in 0..JOINTS {
                    qs[j] += sign * h * dq[j];
                }
                self.crane.jacobian(&qs)
            };
            let jdot = (shifted(1.0) - shifted(-1.0)) / (2.0 * h);
            let rhs = pp.ddp - jdot * Vector4::from(dq);
            self.crane.joint_rates(&jac, &rhs, ddq4)?
        } else {
            [0.0; JOINTS]
        };
        Ok(JointPoint { theta, q, dq, ddq })
    }

    /// Φ along a grid of θ, branch-continuous, failing at the first θ where
    /// the path leaves the reach or the joint limits.
    pub fn sample(&self, thetas: &[f64], second_order: bool) -> Result<Vec<JointPoint>, PlanError> {
        let mut out: Vec<JointPoint> = Vec::with_capacity(thetas.len());
        for &theta in thetas {
            let near = out.last().map(|p| p.q);
            let point = self
                .eval(theta, near.as_ref(), second_order)
                .map_err(|source| PlanError::Infeasible { theta, source })?;
            out.push(point);
        }
        Ok(out)
    }

    /// For the optimizer: the samples (second order if asked) when every θ
    /// of the grid is inside the limits shrunk by `margin` (a fraction of
    /// each joint's range), otherwise the total amount by which the grid
    /// violates them (unreachable points count 1 plus the reach gap,
    /// singular points 1).
    pub fn penalized_samples(
        &self,
        thetas: &[f64],
        margin: f64,
        second_order: bool,
    ) -> Result<Vec<JointPoint>, f64> {
        let mut out: Vec<JointPoint> = Vec::with_capacity(thetas.len());
        let mut excess = 0.0;
        for &theta in thetas {
            let near = out.last().map(|p| p.q);
            match self.eval(theta, near.as_ref(), second_order) {
                Ok(point) => {
                    excess += self.crane.limits.position_excess(&point.q, margin);
                    out.push(point);
                }
                Err(e) => excess += self.violation(theta, &e, margin),
            }
        }
        if excess > 0.0 {
            Err(excess)
        } else {
            Ok(out)
        }
    }

    fn violation(&self, theta: f64, error: &KinematicsError, margin: f64) -> f64 {
        match *error {
            KinematicsError::Unreachable { distance, min, max } => {
                1.0 + (distance - max).max(0.0) + (min - distance).max(0.0)
            }
            KinematicsError::OutOfLimits { .. } => {
                let pp = self.path.eval(theta);
                let q4 = self.telescope.eval(theta).0;
                self.crane
                    .inverse_all(&pp.p, q4)
                    .ok()
                    .and_then(|all| {
                        all.iter()
                            .map(|q| self.crane.limits.position_excess(q, margin))
                            .min_by(f64::total_cmp)
                    })
                    .unwrap_or(1.0)
            }
            KinematicsError::OnSlewAxis { .. } | KinematicsError::Singular => 1.0,
        }
    }
}

/// Repeats one revolution's grid points `revolutions` times, shifting θ by
/// `period` per revolution (a periodic path's grid, unrolled over a motion).
pub fn unroll(points: &[JointPoint], revolutions: usize, period: f64) -> Vec<JointPoint> {
    let per_rev = points.len() - 1;
    let mut out = Vec::with_capacity(per_rev * revolutions + 1);
    for r in 0..revolutions {
        for p in &points[..per_rev] {
            out.push(JointPoint {
                theta: p.theta + period * r as f64,
                ..*p
            });
        }
    }
    let last = points[per_rev];
    out.push(JointPoint {
        theta: last.theta + period * (revolutions - 1) as f64,
        ..last
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::Circle;

    #[test]
    fn derivatives_match_finite_differences() {
        let crane = Crane::umea_lab();
        let path = CartesianPath::Circle(Circle {
            radius: 0.7,
            center_x: 3.0,
            center_z: 2.5,
        });
        let telescope = TelescopeProfile::Fourier {
            mean: 1.05,
            cos: vec![0.45],
            sin: vec![-0.17],
        };
        let jp = JointPath {
            crane: &crane,
            path: &path,
            telescope: &telescope,
        };
        for theta in [-2.5, -1.0, 0.0, 0.7, 2.9] {
            let h = 1e-5;
            let c = jp.eval(theta, None, true).unwrap();
            let a = jp.eval(theta - h, Some(&c.q), true).unwrap();
            let b = jp.eval(theta + h, Some(&c.q), true).unwrap();
            for j in 0..JOINTS {
                assert!(
                    ((b.q[j] - a.q[j]) / (2.0 * h) - c.dq[j]).abs() < 1e-7,
                    "dq{j} at {theta}"
                );
                assert!(
                    ((b.dq[j] - a.dq[j]) / (2.0 * h) - c.ddq[j]).abs() < 1e-5,
                    "ddq{j} at {theta}"
                );
            }
            // the chain reproduces the path
            assert!((crane.forward(&c.q) - path.eval(theta).p).norm() < 1e-9);
        }
    }
}
