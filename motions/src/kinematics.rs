//! Forward kinematics by the DH product of equations (1)–(2), the analytic
//! inverse kinematics q = F(p, q4) of equation (3) with all solution branches,
//! and the boom-tip position Jacobian.
//!
//! Geometry used by the inverse kinematics (derived from Table I): the slew
//! q1 turns a vertical plane; in it, with r the horizontal distance from the
//! slew axis and h the height above the inner-boom pivot (at d1),
//!   β = q2 + θ2      (inner boom angle from horizontal, length a2)
//!   φ = β + q3 + θ3 − π/2   (outer boom axis angle)
//!   [r, h] = a2·[cos β, sin β] + a3·[−sin φ, cos φ] + (d4 + q4)·[cos φ, sin φ]
//! The outer part a3·(…) + d4·(…) is a vector of length L = √(a3² + d4²) at
//! angle φ + γ with γ = atan2(a3, d4), so (β, φ) solve a two-link planar
//! problem by the law of cosines: two elbow branches, times two slew branches
//! (r of either sign).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix3, Matrix3x4, Matrix4, Vector3};

use crate::crane::{Crane, DhLink, JointKind, JointLimits};
use crate::error::{Bound, FieldError, KinematicsError};
use crate::JOINTS;

/// Joint vector [q1, q2, q3, q4] in rad, rad, rad, m.
pub type JointVector = [f64; JOINTS];

const STRUCTURE_TOL: f64 = 1e-6;

/// Checks that a DH chain has the structure the analytic inverse kinematics
/// solves: revolute slew about the vertical axis, two parallel revolute boom
/// joints, a prismatic telescope along the outer boom.
pub(crate) fn check_structure(links: &[DhLink]) -> Result<(), FieldError> {
    let kinds = [
        JointKind::Revolute,
        JointKind::Revolute,
        JointKind::Revolute,
        JointKind::Prismatic,
    ];
    for (i, (link, kind)) in links.iter().zip(kinds).enumerate() {
        if link.joint != kind {
            return Err(FieldError::new(
                format!("links[{i}].joint"),
                format!(
                    "the inverse kinematics solves slew/boom/boom/telescope cranes: \
                     link {} must be {kind:?}",
                    i + 1
                ),
            ));
        }
    }
    let fixed: [(usize, &str, f64, f64); 7] = [
        (0, "a", links[0].a, 0.0),
        (0, "alpha", links[0].alpha, FRAC_PI_2),
        (1, "d", links[1].d, 0.0),
        (1, "alpha", links[1].alpha, 0.0),
        (2, "d", links[2].d, 0.0),
        (2, "alpha", links[2].alpha, FRAC_PI_2),
        (3, "a", links[3].a, 0.0),
    ];
    for (i, name, value, expected) in fixed {
        if (value - expected).abs() > STRUCTURE_TOL {
            return Err(FieldError::new(
                format!("links[{i}].{name}"),
                format!(
                    "the inverse kinematics needs {expected} here (slew/boom/boom/telescope \
                     structure of Table I), got {}",
                    crate::error::shown(value)
                ),
            ));
        }
    }
    if (links[3].theta).abs() > STRUCTURE_TOL {
        return Err(FieldError::new(
            "links[3].theta".into(),
            format!(
                "the telescope must not twist the tip frame (0 needed), got {}",
                links[3].theta
            ),
        ));
    }
    if links[1].a <= 0.0 {
        return Err(FieldError::new(
            "links[1].a".into(),
            format!("inner boom length must be positive, got {}", links[1].a),
        ));
    }
    Ok(())
}

/// Standard DH homogeneous transform of eq. (1).
fn dh_matrix(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

impl JointLimits {
    /// The first joint outside its position limits, if any (with tolerance
    /// `tol` in the joint's unit).
    pub fn position_violation(&self, q: &JointVector, tol: f64) -> Option<(usize, Bound, f64)> {
        (0..JOINTS).find_map(|j| {
            if q[j] < self.q_min[j] - tol {
                Some((j, Bound::Min, self.q_min[j]))
            } else if q[j] > self.q_max[j] + tol {
                Some((j, Bound::Max, self.q_max[j]))
            } else {
                None
            }
        })
    }

    /// Sum over joints of how far q lies outside the limits shrunk by
    /// `margin` (a fraction of each joint's range); 0 when inside.
    pub fn position_excess(&self, q: &JointVector, margin: f64) -> f64 {
        (0..JOINTS)
            .map(|j| {
                let m = margin * (self.q_max[j] - self.q_min[j]);
                (self.q_min[j] + m - q[j]).max(0.0) + (q[j] - self.q_max[j] + m).max(0.0)
            })
            .sum()
    }
}

impl DhLink {
    /// A_i at joint value `q` (eq. 1): DH frame i in frame i − 1.
    pub fn transform(&self, q: f64) -> Matrix4<f64> {
        let (theta, d) = match self.joint {
            JointKind::Revolute => (self.theta + q, self.d),
            JointKind::Prismatic => (self.theta, self.d + q),
        };
        dh_matrix(theta, d, self.a, self.alpha)
    }
}

impl Crane {
    /// Homogeneous transforms T_0^0 … T_4^0 of every frame (eq. 2 is the last).
    pub fn frames(&self, q: &JointVector) -> [Matrix4<f64>; JOINTS + 1] {
        let mut frames = [Matrix4::identity(); JOINTS + 1];
        for (i, link) in self.links.iter().enumerate() {
            frames[i + 1] = frames[i] * link.transform(q[i]);
        }
        frames
    }

    /// Boom-tip position p⁰ in the base frame \[m\] (eqs. 1–2).
    pub fn forward(&self, q: &JointVector) -> Vector3<f64> {
        let t = self.frames(q)[JOINTS];
        Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)])
    }

    /// Position Jacobian ∂p⁰/∂q (3×4): z_{i−1} × (p − o_{i−1}) for revolute
    /// joints, z_{i−1} for prismatic ones.
    pub fn jacobian(&self, q: &JointVector) -> Matrix3x4<f64> {
        let frames = self.frames(q);
        let tip = frames[JOINTS].fixed_view::<3, 1>(0, 3).into_owned();
        let mut jac = Matrix3x4::zeros();
        for (i, link) in self.links.iter().enumerate() {
            let z = frames[i].fixed_view::<3, 1>(0, 2).into_owned();
            let o = frames[i].fixed_view::<3, 1>(0, 3).into_owned();
            let col = match link.joint {
                JointKind::Revolute => z.cross(&(tip - o)),
                JointKind::Prismatic => z,
            };
            jac.set_column(i, &col);
        }
        jac
    }

    /// All inverse-kinematics solutions q = F(p, q4) (eq. 3), up to four
    /// (two slew branches × two elbow branches), angles wrapped to (−π, π],
    /// whether or not they respect the joint limits.
    pub fn inverse_all(
        &self,
        p: &Vector3<f64>,
        q4: f64,
    ) -> Result<Vec<JointVector>, KinematicsError> {
        let l = &self.links;
        let radius = p.x.hypot(p.y);
        if radius < 1e-9 {
            return Err(KinematicsError::OnSlewAxis { radius });
        }
        let a2 = l[1].a;
        let a3 = l[2].a;
        let d4 = l[3].d + q4;
        let outer = a3.hypot(d4);
        let gamma = a3.atan2(d4);
        let h = p.z - l[0].d;
        let mut solutions = Vec::with_capacity(4);
        let mut reach_error = None;
        for slew_flipped in [false, true] {
            let (q1, r) = if slew_flipped {
                ((-p.y).atan2(-p.x) - l[0].theta, -radius)
            } else {
                (p.y.atan2(p.x) - l[0].theta, radius)
            };
            let dist2 = r * r + h * h;
            let cos_delta = (dist2 - a2 * a2 - outer * outer) / (2.0 * a2 * outer);
            if !(-1.0..=1.0).contains(&cos_delta) {
                reach_error = Some(KinematicsError::Unreachable {
                    distance: dist2.sqrt(),
                    min: (a2 - outer).abs(),
                    max: a2 + outer,
                });
                continue;
            }
            let delta_abs = cos_delta.acos();
            for delta in [delta_abs, -delta_abs] {
                let beta = h.atan2(r) - (outer * delta.sin()).atan2(a2 + outer * delta.cos());
                let phi = beta + delta - gamma;
                let q2 = beta - l[1].theta;
                let q3 = phi - beta - l[2].theta + FRAC_PI_2;
                solutions.push([wrap_angle(q1), wrap_angle(q2), wrap_angle(q3), q4]);
                if delta_abs == 0.0 {
                    break;
                }
            }
        }
        match (solutions.is_empty(), reach_error) {
            (true, Some(e)) => Err(e),
            _ => Ok(solutions),
        }
    }

    /// The inverse-kinematics solution inside the joint limits; when several
    /// are, the one closest to `near` (or the first). When none is, the error
    /// names the joint and limit of the branch that misses the limits least.
    pub fn inverse(
        &self,
        p: &Vector3<f64>,
        q4: f64,
        near: Option<&JointVector>,
    ) -> Result<JointVector, KinematicsError> {
        let solutions = self.inverse_all(p, q4)?;
        let lim = &self.limits;
        let distance = |q: &JointVector| {
            near.map_or(0.0, |n| {
                (0..JOINTS).map(|j| (q[j] - n[j]).powi(2)).sum::<f64>()
            })
        };
        let best = solutions
            .iter()
            .filter(|q| lim.position_violation(q, 1e-12).is_none())
            .min_by(|a, b| distance(a).total_cmp(&distance(b)));
        if let Some(q) = best {
            return Ok(*q);
        }
        let nearest = solutions
            .iter()
            .min_by(|a, b| {
                lim.position_excess(a, 0.0)
                    .total_cmp(&lim.position_excess(b, 0.0))
            })
            .copied()
            .unwrap_or([f64::NAN; JOINTS]);
        let (joint, bound, limit) =
            lim.position_violation(&nearest, 1e-12)
                .unwrap_or((0, Bound::Min, lim.q_min[0]));
        Err(KinematicsError::OutOfLimits {
            joint,
            value: nearest[joint],
            bound,
            limit,
        })
    }

    /// Solves J_{1..3} ẋ = b for the boom joints given the telescope part:
    /// returns the full joint derivative [q1', q2', q3', q4'] such that
    /// J q' = `tip_rate` with q4' = `telescope_rate`.
    pub fn joint_rates(
        &self,
        jac: &Matrix3x4<f64>,
        tip_rate: &Vector3<f64>,
        telescope_rate: f64,
    ) -> Result<JointVector, KinematicsError> {
        let booms: Matrix3<f64> = jac.fixed_view::<3, 3>(0, 0).into_owned();
        let rhs = tip_rate - jac.column(3) * telescope_rate;
        let lu = booms.lu();
        let x = lu.solve(&rhs).ok_or(KinematicsError::Singular)?;
        if !x.iter().all(|v| v.is_finite()) || booms.determinant().abs() < 1e-12 {
            return Err(KinematicsError::Singular);
        }
        Ok([x[0], x[1], x[2], telescope_rate])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn crane() -> Crane {
        Crane::umea_lab()
    }

    /// Hand derivation from Table I at q = 0: the slew plane is x-z; the inner
    /// boom points at θ2,0 above horizontal from (0, 2.202); the outer boom
    /// frame is turned by π/2 − θ2,0 so a3 = 0.104 points straight up and the
    /// telescope axis (z3) horizontal, carrying d4,0 = 1.813 m:
    ///   x = 1.4·cos(0.1192) + 1.813 = 3.203066…
    ///   z = 2.202 + 1.4·sin(0.1192) + 0.104 = 2.472485…
    #[test]
    fn forward_at_zero_matches_hand_derivation() {
        let p = crane().forward(&[0.0; 4]);
        let x = 1.4 * 0.1192f64.cos() + 1.813;
        let z = 2.202 + 1.4 * 0.1192f64.sin() + 0.104;
        assert!((x - 3.203_066).abs() < 1e-6);
        assert!((z - 2.472_485).abs() < 1e-6);
        assert!((p.x - x).abs() < 1e-12, "{p}");
        assert!(p.y.abs() < 1e-12, "{p}");
        assert!((p.z - z).abs() < 1e-12, "{p}");
    }

    #[test]
    fn slew_turns_about_vertical_axis() {
        let c = crane();
        let p0 = c.forward(&[0.0, 0.3, -1.0, 0.5]);
        let p1 = c.forward(&[0.4, 0.3, -1.0, 0.5]);
        assert!((p0.z - p1.z).abs() < 1e-12);
        assert!((p0.xy().norm() - p1.xy().norm()).abs() < 1e-12);
        assert!((p1.y.atan2(p1.x) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn telescope_extends_along_outer_boom() {
        let c = crane();
        let q = [0.2, 0.5, -1.2, 0.3];
        let mut q2 = q;
        q2[3] += 0.1;
        let dp = (c.forward(&q2) - c.forward(&q)) / 0.1;
        assert!((dp - c.jacobian(&q).column(3)).norm() < 1e-12);
        assert!((dp.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = crane();
        let q = [-0.3, 0.7, -1.6, 0.9];
        let jac = c.jacobian(&q);
        for j in 0..4 {
            let h = 1e-6;
            let mut qp = q;
            let mut qm = q;
            qp[j] += h;
            qm[j] -= h;
            let col = (c.forward(&qp) - c.forward(&qm)) / (2.0 * h);
            assert!((col - jac.column(j)).norm() < 1e-8, "joint {j}");
        }
    }

    fn in_limits() -> impl Strategy<Value = JointVector> {
        let l = Crane::umea_lab().limits;
        (
            l.q_min[0]..l.q_max[0],
            l.q_min[1]..l.q_max[1],
            l.q_min[2]..l.q_max[2],
            l.q_min[3]..l.q_max[3],
        )
            .prop_map(|(a, b, c, d)| [a, b, c, d])
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 5000, ..ProptestConfig::default() })]

        /// FK∘IK round trip: the in-limits branch reproduces the tip within
        /// 1e-9 m and recovers the configuration it came from.
        #[test]
        fn inverse_round_trips(q in in_limits()) {
            let c = crane();
            let p = c.forward(&q);
            let all = c.inverse_all(&p, q[3]).unwrap();
            prop_assert!(!all.is_empty());
            for s in &all {
                prop_assert!((c.forward(s) - p).norm() < 1e-9, "{s:?}");
            }
            let back = c.inverse(&p, q[3], Some(&q)).unwrap();
            prop_assert!((c.forward(&back) - p).norm() < 1e-9);
            for j in 0..4 {
                prop_assert!((back[j] - q[j]).abs() < 1e-7, "joint {j}: {back:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn four_branches_for_a_generic_point() {
        let c = crane();
        let p = c.forward(&[0.1, 0.4, -1.3, 0.5]);
        let all = c.inverse_all(&p, 0.5).unwrap();
        assert_eq!(all.len(), 4);
    }

    #[test]
    fn unreachable_point_reports_reach() {
        let c = crane();
        let e = c
            .inverse(&Vector3::new(8.0, 0.0, 2.2), 1.55, None)
            .unwrap_err();
        assert!(matches!(e, KinematicsError::Unreachable { .. }), "{e:?}");
        let s = e.to_string();
        assert!(s.contains("outside the reach"), "{s}");
        assert!(s.contains("[1.9646, 4.7646] m"), "{s}");
    }

    #[test]
    fn out_of_limit_slew_is_named() {
        let c = crane();
        // The printed parabola's slew angle α = −π/3 is below q1,min = −1 rad.
        let a = -std::f64::consts::FRAC_PI_3;
        let p = Vector3::new(2.0 * a.cos(), 2.0 * a.sin(), 2.5);
        let e = c.inverse(&p, 0.5, None).unwrap_err();
        match e {
            KinematicsError::OutOfLimits {
                joint,
                value,
                bound,
                limit,
            } => {
                assert_eq!((joint, bound, limit), (0, Bound::Min, -1.0));
                assert!((value - a).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            e.to_string(),
            "joint q1 (slew) would be at -1.0472 rad, below its minimum -1 rad"
        );
    }

    #[test]
    fn on_axis_point_is_rejected() {
        let e = crane()
            .inverse(&Vector3::new(0.0, 0.0, 3.0), 0.5, None)
            .unwrap_err();
        assert!(e.to_string().contains("slew axis"), "{e}");
    }

    #[test]
    fn joint_rates_reproduce_tip_velocity() {
        let c = crane();
        let q = [0.1, 0.5, -1.4, 0.6];
        let jac = c.jacobian(&q);
        let v = Vector3::new(0.1, -0.05, 0.2);
        let rates = c.joint_rates(&jac, &v, 0.07).unwrap();
        let back = jac * nalgebra::Vector4::from(rates);
        assert!((back - v).norm() < 1e-12);
        assert_eq!(rates[3], 0.07);
    }
}
