//! Rigid-body dynamics of the four links by recursive Newton-Euler on the
//! planner's DH frames: inverse dynamics τ = M(q)q̈ + h(q, q̇), the mass
//! matrix by unit accelerations (n + 1 passes), and forward dynamics.
//!
//! Vectors are in base coordinates. Gravity enters as an upward base
//! acceleration of g. The payload is a point mass at the boom tip, merged
//! into link 4 by the parallel-axis theorem.

use crane_motions::crane::{Crane, JointKind};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

use crate::params::LinkInertia;

/// Mass properties of one link in its own DH frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass [kg].
    pub mass: f64,
    /// Centre of mass in the link frame [m].
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, link-frame axes [kg·m²].
    pub inertia: Matrix3<f64>,
}

impl Body {
    /// From the parameter file's description.
    pub fn from_params(p: &LinkInertia) -> Body {
        Body {
            mass: p.mass_kg,
            com: Vector3::from(p.com_m),
            inertia: Matrix3::from_diagonal(&Vector3::from(p.inertia_kgm2)),
        }
    }

    /// This body with a point mass `mass` at `at` (link frame) merged in.
    pub fn with_point_mass(&self, mass: f64, at: Vector3<f64>) -> Body {
        let total = self.mass + mass;
        if total <= 0.0 {
            return *self;
        }
        let com = (self.com * self.mass + at * mass) / total;
        let shift = |m: f64, r: Vector3<f64>| {
            m * (Matrix3::identity() * r.norm_squared() - r * r.transpose())
        };
        Body {
            mass: total,
            com,
            inertia: self.inertia + shift(self.mass, self.com - com) + shift(mass, at - com),
        }
    }
}

/// The articulated chain: crane kinematics plus link bodies.
#[derive(Debug, Clone)]
pub struct Chain {
    /// DH model (shared with the planner).
    pub crane: Crane,
    /// One body per link (payload merged into the last).
    pub bodies: [Body; 4],
    /// Gravitational acceleration [m/s²].
    pub gravity: f64,
}

/// Frame data needed by the recursion, computed once per configuration:
/// joint axes and origins, and each link's COM offset and inertia in base
/// coordinates.
pub struct Frames {
    axis: [Vector3<f64>; 4],
    origin: [Vector3<f64>; 5],
    com_offset: [Vector3<f64>; 4],
    inertia: [Matrix3<f64>; 4],
}

impl Chain {
    /// Frame data at q.
    pub fn frames(&self, q: &[f64; 4]) -> Frames {
        let frames: [Matrix4<f64>; 5] = self.crane.frames(q);
        let col = |i: usize, c: usize| frames[i].fixed_view::<3, 1>(0, c).into_owned();
        let rot = |i: usize| frames[i].fixed_view::<3, 3>(0, 0).into_owned();
        Frames {
            axis: std::array::from_fn(|i| col(i, 2)),
            origin: std::array::from_fn(|i| col(i, 3)),
            com_offset: std::array::from_fn(|i| rot(i + 1) * self.bodies[i].com),
            inertia: std::array::from_fn(|i| {
                let r = rot(i + 1);
                r * self.bodies[i].inertia * r.transpose()
            }),
        }
    }

    /// Inverse dynamics by recursive Newton-Euler: the joint torques
    /// (forces for the telescope) for q̇, q̈ at the configuration of
    /// `frames`, with or without gravity.
    pub fn rne(&self, f: &Frames, qd: &[f64; 4], qdd: &[f64; 4], with_gravity: bool) -> [f64; 4] {
        let mut omega = Vector3::zeros();
        let mut alpha = Vector3::zeros();
        let mut acc = if with_gravity {
            Vector3::new(0.0, 0.0, self.gravity)
        } else {
            Vector3::zeros()
        };
        let mut com_acc = [Vector3::zeros(); 4];
        let mut omegas = [Vector3::zeros(); 4];
        let mut alphas = [Vector3::zeros(); 4];
        for i in 0..4 {
            let axis = f.axis[i];
            let r = f.origin[i + 1] - f.origin[i];
            match self.crane.links[i].joint {
                JointKind::Revolute => {
                    let prev = omega;
                    omega += axis * qd[i];
                    alpha += axis * qdd[i] + prev.cross(&(axis * qd[i]));
                    acc += alpha.cross(&r) + omega.cross(&omega.cross(&r));
                }
                JointKind::Prismatic => {
                    acc += alpha.cross(&r)
                        + omega.cross(&omega.cross(&r))
                        + 2.0 * omega.cross(&(axis * qd[i]))
                        + axis * qdd[i];
                }
            }
            let c = f.com_offset[i];
            com_acc[i] = acc + alpha.cross(&c) + omega.cross(&omega.cross(&c));
            omegas[i] = omega;
            alphas[i] = alpha;
        }
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        let mut tau = [0.0; 4];
        for i in (0..4).rev() {
            let inertia = &f.inertia[i];
            let f_link = com_acc[i] * self.bodies[i].mass;
            let com = f.origin[i + 1] + f.com_offset[i];
            moment = moment
                + (f.origin[i + 1] - f.origin[i]).cross(&force)
                + (com - f.origin[i]).cross(&f_link)
                + inertia * alphas[i]
                + omegas[i].cross(&(inertia * omegas[i]));
            force += f_link;
            tau[i] = match self.crane.links[i].joint {
                JointKind::Revolute => moment.dot(&f.axis[i]),
                JointKind::Prismatic => force.dot(&f.axis[i]),
            };
        }
        tau
    }

    /// Mass matrix M(q) (columns by unit accelerations, no gravity, at rest).
    pub fn mass_matrix(&self, f: &Frames) -> nalgebra::Matrix4<f64> {
        let mut m = nalgebra::Matrix4::zeros();
        for j in 0..4 {
            let mut e = [0.0; 4];
            e[j] = 1.0;
            let col = self.rne(f, &[0.0; 4], &e, false);
            m.set_column(j, &Vector4::from(col));
        }
        m
    }

    /// Joint torques gravity needs at q (at rest).
    pub fn gravity_torques(&self, q: &[f64; 4]) -> [f64; 4] {
        self.rne(&self.frames(q), &[0.0; 4], &[0.0; 4], true)
    }

    /// q̈ = M⁻¹ (τ − h(q, q̇)) with a given factorized M (the caller may
    /// hold M over a short integration step, where q barely changes).
    pub fn forward_with(
        &self,
        mass: &nalgebra::Cholesky<f64, nalgebra::Const<4>>,
        q: &[f64; 4],
        qd: &[f64; 4],
        tau: &[f64; 4],
    ) -> [f64; 4] {
        let h = self.rne(&self.frames(q), qd, &[0.0; 4], true);
        let x = mass.solve(&(Vector4::from(*tau) - Vector4::from(h)));
        [x[0], x[1], x[2], x[3]]
    }

    /// Factorized mass matrix at q; `None` if not positive definite.
    pub fn factorized_mass(
        &self,
        q: &[f64; 4],
    ) -> Option<nalgebra::Cholesky<f64, nalgebra::Const<4>>> {
        self.mass_matrix(&self.frames(q)).cholesky()
    }

    /// q̈ = M⁻¹ (τ − h(q, q̇)); `None` if M is singular.
    pub fn forward(&self, q: &[f64; 4], qd: &[f64; 4], tau: &[f64; 4]) -> Option<[f64; 4]> {
        let f = self.frames(q);
        let h = self.rne(&f, qd, &[0.0; 4], true);
        let m = self.mass_matrix(&f);
        let rhs = Vector4::from(*tau) - Vector4::from(h);
        let x = m.cholesky()?.solve(&rhs);
        Some([x[0], x[1], x[2], x[3]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::PlantParams;

    fn chain() -> Chain {
        PlantParams::default_lab().chain(&Crane::umea_lab())
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        let c = chain();
        let f = c.frames(&[0.2, 0.9, -1.5, 0.7]);
        let m = c.mass_matrix(&f);
        assert!((m - m.transpose()).norm() < 1e-9 * m.norm(), "{m}");
        assert!(m.cholesky().is_some());
    }

    /// Gravity torque equals the derivative of the potential energy
    /// Σ m g z_com: an independent check of the recursion.
    #[test]
    fn gravity_torque_is_gradient_of_potential_energy() {
        let c = chain();
        let q = [0.3, 0.8, -1.4, 0.6];
        let potential = |q: &[f64; 4]| {
            let frames = c.crane.frames(q);
            (0..4)
                .map(|i| {
                    let r = frames[i + 1].fixed_view::<3, 3>(0, 0) * c.bodies[i].com;
                    c.bodies[i].mass * c.gravity * (frames[i + 1][(2, 3)] + r.z)
                })
                .sum::<f64>()
        };
        let g = c.gravity_torques(&q);
        for j in 0..4 {
            let h = 1e-6;
            let (mut a, mut b) = (q, q);
            a[j] += h;
            b[j] -= h;
            let grad = (potential(&a) - potential(&b)) / (2.0 * h);
            assert!(
                (grad - g[j]).abs() < 1e-4 * (1.0 + grad.abs()),
                "joint {j}: {grad} vs {}",
                g[j]
            );
        }
        // no gravity torque about the vertical slew axis
        assert!(g[0].abs() < 1e-9);
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ is conserved by the free (no gravity, no
    /// torque) dynamics: integrate a short while with RK4 and compare.
    #[test]
    fn free_motion_conserves_kinetic_energy() {
        let mut c = chain();
        c.gravity = 0.0;
        let energy = |q: &[f64; 4], qd: &[f64; 4]| {
            let m = c.mass_matrix(&c.frames(q));
            0.5 * (Vector4::from(*qd).transpose() * m * Vector4::from(*qd))[0]
        };
        let (mut q, mut qd) = ([0.0, 0.8, -1.4, 0.6], [0.3, 0.1, -0.2, 0.05]);
        let e0 = energy(&q, &qd);
        let dt = 1e-3;
        for _ in 0..500 {
            let f = |q: &[f64; 4], qd: &[f64; 4]| c.forward(q, qd, &[0.0; 4]).unwrap();
            let add = |a: &[f64; 4], b: &[f64; 4], h: f64| {
                std::array::from_fn::<f64, 4, _>(|i| a[i] + h * b[i])
            };
            let k1v = f(&q, &qd);
            let k1x = qd;
            let k2x = add(&qd, &k1v, dt / 2.0);
            let k2v = f(&add(&q, &k1x, dt / 2.0), &k2x);
            let k3x = add(&qd, &k2v, dt / 2.0);
            let k3v = f(&add(&q, &k2x, dt / 2.0), &k3x);
            let k4x = add(&qd, &k3v, dt);
            let k4v = f(&add(&q, &k3x, dt), &k4x);
            for i in 0..4 {
                q[i] += dt / 6.0 * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i]);
                qd[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
            }
        }
        let e1 = energy(&q, &qd);
        assert!((e1 - e0).abs() < 1e-6 * e0, "{e0} → {e1}");
    }
}
