//! Rigid-body dynamics of the four links on the planner's DH frames (built
//! from cached DH rows): inverse dynamics τ = M(q)q̈ + h(q, q̇) by recursive
//! Newton-Euler, the mass matrix by the composite-rigid-body algorithm, and
//! forward dynamics.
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
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the link frame \[m\].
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
    /// The constant part of each DH row of `crane`, for [`Chain::frames`].
    rows: [DhRow; 4],
}

/// The constant part of one DH row: cos α, sin α, a, and the θ and d the
/// joint variable adds to.
#[derive(Debug, Clone, Copy)]
struct DhRow {
    cos_alpha: f64,
    sin_alpha: f64,
    a: f64,
    d: f64,
    theta: f64,
    /// sin θ, cos θ: the whole rotation of a prismatic joint's row.
    theta_sin_cos: (f64, f64),
    joint: JointKind,
}

/// Frame data needed by the recursion, computed once per configuration:
/// joint axes and origins, and each link's COM offset and inertia in base
/// coordinates.
pub struct Frames {
    axis: [Vector3<f64>; 4],
    origin: [Vector3<f64>; 5],
    com_offset: [Vector3<f64>; 4],
    inertia: [Matrix3<f64>; 4],
    /// origin[i + 1] − origin[i]: joint i to joint i + 1.
    link: [Vector3<f64>; 4],
    /// origin[i + 1] + com_offset[i] − origin[i]: joint i to link i's COM.
    com_lever: [Vector3<f64>; 4],
}

impl Frames {
    /// Σ tr(inertia) (benchmarks only).
    pub fn inertia_trace(&self) -> f64 {
        self.inertia.iter().map(|m| m.trace()).sum()
    }

    /// The derived levers, once the origins and COM offsets are set.
    fn with_levers(mut self) -> Frames {
        for i in 0..4 {
            self.link[i] = self.origin[i + 1] - self.origin[i];
            self.com_lever[i] = self.link[i] + self.com_offset[i];
        }
        self
    }
}

impl Chain {
    /// The rigid-body chain of the plant file `params` on `crane`'s
    /// kinematics: its links' inertias, the tip mass on the last.
    pub fn of(params: &crate::params::PlantParams, crane: &Crane) -> Chain {
        let mut bodies = [Body::from_params(&params.links[0]); 4];
        for (b, l) in bodies.iter_mut().zip(&params.links) {
            *b = Body::from_params(l);
        }
        bodies[3] = bodies[3].with_point_mass(params.payload_kg, Vector3::zeros());
        Chain::new(crane.clone(), bodies, params.gravity_m_s2)
    }

    /// The chain of `crane`'s kinematics with these bodies.
    pub fn new(crane: Crane, bodies: [Body; 4], gravity: f64) -> Chain {
        let rows = std::array::from_fn(|i| {
            let link = &crane.links[i];
            let (sin_alpha, cos_alpha) = link.alpha.sin_cos();
            DhRow {
                cos_alpha,
                sin_alpha,
                a: link.a,
                d: link.d,
                theta: link.theta,
                theta_sin_cos: link.theta.sin_cos(),
                joint: link.joint,
            }
        });
        Chain {
            crane,
            bodies,
            gravity,
            rows,
        }
    }

    /// Frame data at q: each frame's rotation and origin chained from the
    /// cached DH rows (one sin/cos per joint), the same frames as
    /// `Crane::frames` (tested).
    pub fn frames(&self, q: &[f64; 4]) -> Frames {
        let mut rot = Matrix3::identity();
        let mut origin = Vector3::zeros();
        let mut frames = Frames {
            axis: [Vector3::zeros(); 4],
            origin: [Vector3::zeros(); 5],
            com_offset: [Vector3::zeros(); 4],
            inertia: [Matrix3::zeros(); 4],
            link: [Vector3::zeros(); 4],
            com_lever: [Vector3::zeros(); 4],
        };
        for (i, row) in self.rows.iter().enumerate() {
            frames.axis[i] = rot.column(2).into_owned();
            frames.origin[i] = origin;
            let ((st, ct), d) = match row.joint {
                JointKind::Revolute => ((row.theta + q[i]).sin_cos(), row.d),
                JointKind::Prismatic => (row.theta_sin_cos, row.d + q[i]),
            };
            let (ca, sa) = (row.cos_alpha, row.sin_alpha);
            let link = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
            origin += rot * Vector3::new(row.a * ct, row.a * st, d);
            rot *= link;
            let body = &self.bodies[i];
            frames.com_offset[i] = rot * body.com;
            frames.inertia[i] = rot * body.inertia * rot.transpose();
        }
        frames.origin[4] = origin;
        frames.with_levers()
    }

    /// The boom tip (origin of the last DH frame) at q \[m\], base
    /// coordinates: `Crane::forward` from the cached rows (tested).
    pub fn tip(&self, q: &[f64; 4]) -> Vector3<f64> {
        let mut rot = Matrix3::identity();
        let mut origin = Vector3::zeros();
        for (i, row) in self.rows.iter().enumerate() {
            let ((st, ct), d) = match row.joint {
                JointKind::Revolute => ((row.theta + q[i]).sin_cos(), row.d),
                JointKind::Prismatic => (row.theta_sin_cos, row.d + q[i]),
            };
            origin += rot * Vector3::new(row.a * ct, row.a * st, d);
            if i < 3 {
                let (ca, sa) = (row.cos_alpha, row.sin_alpha);
                rot *= Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
            }
        }
        origin
    }

    /// Frame data at q from the planner's 4×4 DH frames (the reference
    /// [`Chain::frames`] is tested against).
    pub fn frames_from_dh(&self, q: &[f64; 4]) -> Frames {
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
            link: [Vector3::zeros(); 4],
            com_lever: [Vector3::zeros(); 4],
        }
        .with_levers()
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
            let r = f.link[i];
            match self.rows[i].joint {
                JointKind::Revolute => {
                    let spin = axis * qd[i];
                    alpha += axis * qdd[i] + omega.cross(&spin);
                    omega += spin;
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
            moment += f.link[i].cross(&force)
                + f.com_lever[i].cross(&f_link)
                + inertia * alphas[i]
                + omegas[i].cross(&(inertia * omegas[i]));
            force += f_link;
            tau[i] = match self.rows[i].joint {
                JointKind::Revolute => moment.dot(&f.axis[i]),
                JointKind::Prismatic => force.dot(&f.axis[i]),
            };
        }
        tau
    }

    /// Mass matrix M(q) by the composite-rigid-body algorithm. The links
    /// from joint j outward form one body (mass m, first moment h = Σ m·c
    /// and rotational inertia J about the base origin, base axes). Its force
    /// and moment for joint j's unit motion (ω, v) are f = m·v + ω × h and
    /// n = J·ω + h × v, and M_ij = ω_i·n + v_i·f for i ≤ j, where (ω, v) of
    /// a revolute joint about axis z through o is (z, o × z) and of a
    /// prismatic one (0, z). Equal to the columns of unit accelerations
    /// through [`Chain::rne`] (tested) at a quarter of the cost.
    pub fn mass_matrix(&self, f: &Frames) -> nalgebra::Matrix4<f64> {
        let motion: [(Vector3<f64>, Vector3<f64>); 4] =
            std::array::from_fn(|i| match self.rows[i].joint {
                JointKind::Revolute => (f.axis[i], f.origin[i].cross(&f.axis[i])),
                JointKind::Prismatic => (Vector3::zeros(), f.axis[i]),
            });
        let mut mass = 0.0;
        let mut first_moment = Vector3::zeros();
        let mut inertia = Matrix3::zeros();
        let mut m = nalgebra::Matrix4::zeros();
        for j in (0..4).rev() {
            let body = &self.bodies[j];
            let c = f.origin[j + 1] + f.com_offset[j];
            mass += body.mass;
            first_moment += c * body.mass;
            inertia += f.inertia[j]
                + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * body.mass;
            let (w, v) = motion[j];
            let force = v * mass + w.cross(&first_moment);
            let moment = inertia * w + first_moment.cross(&v);
            for (i, (wi, vi)) in motion.iter().enumerate().take(j + 1) {
                let mij = wi.dot(&moment) + vi.dot(&force);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
        }
        m
    }

    /// Joint torques gravity needs at q (at rest).
    pub fn gravity_torques(&self, q: &[f64; 4]) -> [f64; 4] {
        self.rne(&self.frames(q), &[0.0; 4], &[0.0; 4], true)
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
        Chain::of(&PlantParams::default_lab(), &Crane::umea_lab())
    }

    #[test]
    fn frames_match_the_planners_dh_frames() {
        let c = chain();
        for q in [[0.2, 0.9, -1.5, 0.7], [-1.0, 0.1, -2.5, 0.05], [0.0; 4]] {
            assert!((c.tip(&q) - c.crane.forward(&q)).norm() < 1e-12);
            let (a, b) = (c.frames(&q), c.frames_from_dh(&q));
            for i in 0..4 {
                assert!((a.axis[i] - b.axis[i]).norm() < 1e-12);
                assert!((a.origin[i + 1] - b.origin[i + 1]).norm() < 1e-12);
                assert!((a.com_offset[i] - b.com_offset[i]).norm() < 1e-12);
                assert!((a.inertia[i] - b.inertia[i]).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn mass_matrix_columns_are_the_general_recursion_at_rest() {
        let c = chain();
        let f = c.frames(&[0.2, 0.9, -1.5, 0.7]);
        let m = c.mass_matrix(&f);
        for j in 0..4 {
            let mut e = [0.0; 4];
            e[j] = 1.0;
            let col = c.rne(&f, &[0.0; 4], &e, false);
            for i in 0..4 {
                assert!((m[(i, j)] - col[i]).abs() <= 1e-12 * m.norm(), "{i},{j}");
            }
        }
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
