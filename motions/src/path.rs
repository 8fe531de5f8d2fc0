//! Boom-tip paths p⁰(θ) with first and second derivatives and their domain
//! (paper Section IV): the circle of eqs. (4)–(5), the parabola of eqs.
//! (6)–(8), and a natural cubic spline through user waypoints.

use std::f64::consts::PI;

use nalgebra::Vector3;
use serde::Serialize;

/// The tip position and its derivatives with respect to the path parameter
/// at one θ: p \[m\], dp/dθ, d²p/dθ² (units m per unit of θ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// p⁰(θ) \[m\].
    pub p: Vector3<f64>,
    /// dp⁰/dθ.
    pub dp: Vector3<f64>,
    /// d²p⁰/dθ².
    pub ddp: Vector3<f64>,
}

/// Circle in the x-z plane of the base frame, eq. (4): p = c + R·[cos θ, 0, sin θ],
/// θ ∈ [−π, π] rad (the angle of eq. 5), periodic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Circle {
    /// Radius R \[m\] (paper: 0.7).
    pub radius: f64,
    /// Centre x_C \[m\] (paper: 3).
    pub center_x: f64,
    /// Centre z_C \[m\] (paper: 2.5).
    pub center_z: f64,
}

/// Parabola of eqs. (6)–(8) with θ = x \[m\]:
/// p = [θ, tan(α)·θ, (θ − h)²/(4a) + k], h = (x0 + x_end)/2, k = z_max,
/// a = (x0 − h)²/(4(z_min − k)) < 0.
///
/// Equation (7) as printed has (θ + h)²; with a from eq. (8) only (θ − h)²
/// puts the vertex at θ = h with z = z_max and gives z(x0) = z(x_end) = z_min,
/// which is what the text describes, so (θ − h)² is what we implement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Parabola {
    /// Constant slew angle α of the vertical plane the parabola lies in \[rad\]
    /// (paper: −π/3).
    pub slew_angle: f64,
    /// x0 \[m\] (paper: 1.6).
    pub x_start: f64,
    /// x_end \[m\] (paper: 3.07).
    pub x_end: f64,
    /// z_min, the height at both ends \[m\] (paper: 1.5).
    pub z_min: f64,
    /// z_max, the height of the vertex \[m\] (paper: 3).
    pub z_max: f64,
}

impl Parabola {
    /// h of eq. (7): the x of the vertex \[m\].
    pub fn vertex_x(&self) -> f64 {
        0.5 * (self.x_start + self.x_end)
    }

    /// a of eq. (8) \[m\], negative.
    pub fn focal_parameter(&self) -> f64 {
        let h = self.vertex_x();
        (self.x_start - h).powi(2) / (4.0 * (self.z_min - self.z_max))
    }
}

/// Natural cubic spline through waypoints, parameterized by cumulative chord
/// length θ ∈ [0, Σ|w_{i+1} − w_i|] m, so θ is close to arc length.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spline {
    /// Waypoints \[m\].
    pub waypoints: Vec<[f64; 3]>,
    /// Chord-length knot of each waypoint [m].
    knots: Vec<f64>,
    /// Second derivative of each coordinate at each knot.
    curvature: Vec<[f64; 3]>,
}

impl Spline {
    /// Builds the spline; needs at least two waypoints with distinct
    /// consecutive points (checked by the spec reader, which reports the field).
    pub fn new(waypoints: Vec<[f64; 3]>) -> Spline {
        let n = waypoints.len();
        let mut knots = vec![0.0; n];
        for i in 1..n {
            let d: f64 = (0..3)
                .map(|k| (waypoints[i][k] - waypoints[i - 1][k]).powi(2))
                .sum::<f64>()
                .sqrt();
            knots[i] = knots[i - 1] + d;
        }
        let mut curvature = vec![[0.0; 3]; n];
        if n > 2 {
            // Tridiagonal system for the interior second derivatives (natural
            // end conditions M_0 = M_{n-1} = 0), solved by the Thomas algorithm.
            for k in 0..3 {
                let m = n - 2;
                let mut diag = vec![0.0; m];
                let mut upper = vec![0.0; m];
                let mut rhs = vec![0.0; m];
                for r in 0..m {
                    let i = r + 1;
                    let h0 = knots[i] - knots[i - 1];
                    let h1 = knots[i + 1] - knots[i];
                    diag[r] = 2.0 * (h0 + h1);
                    upper[r] = h1;
                    rhs[r] = 6.0
                        * ((waypoints[i + 1][k] - waypoints[i][k]) / h1
                            - (waypoints[i][k] - waypoints[i - 1][k]) / h0);
                }
                for r in 1..m {
                    let lower = knots[r + 1] - knots[r];
                    let w = lower / diag[r - 1];
                    diag[r] -= w * upper[r - 1];
                    rhs[r] -= w * rhs[r - 1];
                }
                let mut sol = vec![0.0; m];
                for r in (0..m).rev() {
                    let next = if r + 1 < m {
                        upper[r] * sol[r + 1]
                    } else {
                        0.0
                    };
                    sol[r] = (rhs[r] - next) / diag[r];
                }
                for r in 0..m {
                    curvature[r + 1][k] = sol[r];
                }
            }
        }
        Spline {
            waypoints,
            knots,
            curvature,
        }
    }

    /// Total chord length \[m\].
    pub fn length(&self) -> f64 {
        self.knots.last().copied().unwrap_or(0.0)
    }

    fn eval(&self, theta: f64) -> PathPoint {
        let n = self.knots.len();
        let t = theta.clamp(0.0, self.length());
        let seg = self.knots[1..n - 1].partition_point(|&k| k <= t);
        let (t0, t1) = (self.knots[seg], self.knots[seg + 1]);
        let h = t1 - t0;
        let (a, b) = (t1 - t, t - t0);
        let mut out = [[0.0; 3]; 3];
        // k indexes the coordinate in five parallel arrays
        #[allow(clippy::needless_range_loop)]
        for k in 0..3 {
            let (m0, m1) = (self.curvature[seg][k], self.curvature[seg + 1][k]);
            let (y0, y1) = (self.waypoints[seg][k], self.waypoints[seg + 1][k]);
            let c0 = y0 / h - m0 * h / 6.0;
            let c1 = y1 / h - m1 * h / 6.0;
            out[0][k] = m0 * a.powi(3) / (6.0 * h) + m1 * b.powi(3) / (6.0 * h) + c0 * a + c1 * b;
            out[1][k] = -m0 * a * a / (2.0 * h) + m1 * b * b / (2.0 * h) - c0 + c1;
            out[2][k] = m0 * a / h + m1 * b / h;
        }
        PathPoint {
            p: Vector3::from(out[0]),
            dp: Vector3::from(out[1]),
            ddp: Vector3::from(out[2]),
        }
    }
}

/// A boom-tip path.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum CartesianPath {
    /// Eq. (4).
    Circle(Circle),
    /// Eqs. (6)–(8).
    Parabola(Parabola),
    /// Through user waypoints.
    Spline(Spline),
}

impl CartesianPath {
    /// Domain [θ_start, θ_end] of the path parameter.
    pub fn domain(&self) -> (f64, f64) {
        match self {
            CartesianPath::Circle(_) => (-PI, PI),
            CartesianPath::Parabola(p) => (p.x_start, p.x_end),
            CartesianPath::Spline(s) => (0.0, s.length()),
        }
    }

    /// Whether p(θ + span) = p(θ) (the circle): such motions can repeat
    /// revolutions and use a Fourier telescope.
    pub fn is_periodic(&self) -> bool {
        matches!(self, CartesianPath::Circle(_))
    }

    /// Unit of θ, for reports.
    pub fn theta_unit(&self) -> &'static str {
        match self {
            CartesianPath::Circle(_) => "rad",
            CartesianPath::Parabola(_) | CartesianPath::Spline(_) => "m",
        }
    }

    /// p⁰(θ) and its derivatives. A periodic path accepts any θ; an open
    /// path is evaluated at θ clamped to its domain.
    pub fn eval(&self, theta: f64) -> PathPoint {
        match self {
            CartesianPath::Circle(c) => {
                let (s, co) = theta.sin_cos();
                PathPoint {
                    p: Vector3::new(c.center_x + c.radius * co, 0.0, c.center_z + c.radius * s),
                    dp: Vector3::new(-c.radius * s, 0.0, c.radius * co),
                    ddp: Vector3::new(-c.radius * co, 0.0, -c.radius * s),
                }
            }
            CartesianPath::Parabola(p) => {
                let x = theta.clamp(p.x_start, p.x_end);
                let h = p.vertex_x();
                let a = p.focal_parameter();
                let tan = p.slew_angle.tan();
                PathPoint {
                    p: Vector3::new(x, tan * x, (x - h).powi(2) / (4.0 * a) + p.z_max),
                    dp: Vector3::new(1.0, tan, (x - h) / (2.0 * a)),
                    ddp: Vector3::new(0.0, 0.0, 1.0 / (2.0 * a)),
                }
            }
            CartesianPath::Spline(s) => s.eval(theta),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(path: &CartesianPath, thetas: &[f64]) {
        for &t in thetas {
            let h = 1e-5;
            let (a, b, c) = (path.eval(t - h), path.eval(t), path.eval(t + h));
            assert!(((c.p - a.p) / (2.0 * h) - b.dp).norm() < 1e-7, "dp at {t}");
            assert!(
                ((c.dp - a.dp) / (2.0 * h) - b.ddp).norm() < 1e-6,
                "ddp at {t}"
            );
        }
    }

    #[test]
    fn circle_matches_eq4_and_eq5() {
        let path = CartesianPath::Circle(Circle {
            radius: 0.7,
            center_x: 3.0,
            center_z: 2.5,
        });
        assert_eq!(path.domain(), (-PI, PI));
        for k in 0..16 {
            let theta = -PI + k as f64 * 0.39;
            let p = path.eval(theta).p;
            assert!(((p - Vector3::new(3.0, 0.0, 2.5)).norm() - 0.7).abs() < 1e-12);
            // eq. (5) recovers θ
            let back = (p.z - 2.5).atan2(p.x - 3.0);
            assert!(crate::kinematics::wrap_angle(back - theta).abs() < 1e-12);
        }
        check_derivatives(&path, &[-2.0, -0.3, 0.0, 1.1, 3.0]);
    }

    #[test]
    fn parabola_vertex_and_ends() {
        let para = Parabola {
            slew_angle: -std::f64::consts::FRAC_PI_3,
            x_start: 1.6,
            x_end: 3.07,
            z_min: 1.5,
            z_max: 3.0,
        };
        assert!(para.focal_parameter() < 0.0);
        let path = CartesianPath::Parabola(para);
        assert!((path.eval(1.6).p.z - 1.5).abs() < 1e-12);
        assert!((path.eval(3.07).p.z - 1.5).abs() < 1e-12);
        let v = path.eval(para.vertex_x());
        assert!((v.p.z - 3.0).abs() < 1e-12);
        assert!(v.dp.z.abs() < 1e-12);
        // y = tan(α)·x, so the radial distance at x_end is 2·3.07 m.
        let end = path.eval(3.07).p;
        assert!((end.xy().norm() - 6.14).abs() < 1e-9);
        check_derivatives(&path, &[1.8, 2.3, 2.9]);
    }

    #[test]
    fn spline_interpolates_waypoints_and_is_c2() {
        let w = vec![
            [2.0, -1.0, 1.8],
            [2.8, -0.6, 2.6],
            [3.4, 0.0, 2.9],
            [3.0, 0.8, 2.2],
            [2.4, 1.0, 1.7],
        ];
        let s = Spline::new(w.clone());
        let path = CartesianPath::Spline(s.clone());
        for (i, wp) in w.iter().enumerate() {
            let p = path.eval(s.knots[i]).p;
            assert!((p - Vector3::from(*wp)).norm() < 1e-12, "waypoint {i}");
        }
        // natural ends
        assert!(path.eval(0.0).ddp.norm() < 1e-12);
        assert!(path.eval(s.length()).ddp.norm() < 1e-12);
        // continuity of the first and second derivative across knots
        for &k in &s.knots[1..4] {
            let (a, b) = (path.eval(k - 1e-9), path.eval(k + 1e-9));
            assert!((a.dp - b.dp).norm() < 1e-6);
            assert!((a.ddp - b.ddp).norm() < 1e-6);
        }
        check_derivatives(&path, &[0.3, 1.0, 1.7, 2.5]);
    }

    #[test]
    fn two_point_spline_is_a_line() {
        let s = Spline::new(vec![[2.0, 0.0, 2.0], [3.0, 0.0, 2.0]]);
        let path = CartesianPath::Spline(s);
        let p = path.eval(0.25);
        assert!((p.p - Vector3::new(2.25, 0.0, 2.0)).norm() < 1e-12);
        assert!((p.dp - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    }
}
