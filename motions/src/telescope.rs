//! Parameterizations of the redundant telescope q4 = φ4(θ) (Section IV-B):
//! a constant extension, the truncated Fourier series of eq. (14) for
//! periodic paths, and the Bezier polynomial of eq. (15) for open paths.
//!
//! Each parameterization maps a flat coefficient vector to a profile, so the
//! optimizer can search over it; `bounds` gives the search box.

use serde::{Deserialize, Serialize};

use crate::crane::JointLimits;

/// q4 = φ4(θ) with its derivatives.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum TelescopeProfile {
    /// q4 = value \[m\].
    Constant {
        /// Extension \[m\].
        value: f64,
    },
    /// Eq. (14): φ40 + Σ_{i=1..M} (a_i cos iθ + b_i sin iθ) \[m\], θ in rad.
    Fourier {
        /// φ40 \[m\].
        mean: f64,
        /// φ4a,i \[m\].
        cos: Vec<f64>,
        /// φ4b,i \[m\].
        sin: Vec<f64>,
    },
    /// Eq. (15) in the normalized s = (θ − θ0)/(θ1 − θ0) ∈ [0, 1]:
    /// Σ_{i=0..N} C(N,i) (1−s)^{N−i} s^i P_i \[m\].
    Bezier {
        /// θ0 and θ1, the path domain.
        domain: (f64, f64),
        /// Control points P_0..P_N \[m\].
        points: Vec<f64>,
    },
}

/// The kind and order of a telescope parameterization, as a spec names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum TelescopeKind {
    /// One free value.
    Constant,
    /// Order M ≥ 1: 2M + 1 coefficients.
    Fourier {
        /// M of eq. (14).
        order: usize,
    },
    /// Order N ≥ 1: N + 1 control points.
    Bezier {
        /// N of eq. (15).
        order: usize,
    },
}

impl TelescopeKind {
    /// Number of coefficients.
    pub fn dimension(&self) -> usize {
        match *self {
            TelescopeKind::Constant => 1,
            TelescopeKind::Fourier { order } => 2 * order + 1,
            TelescopeKind::Bezier { order } => order + 1,
        }
    }

    /// Search box per coefficient. Constant values and Bezier control points
    /// span the telescope's stroke (the convex-hull property keeps a Bezier
    /// inside it); Fourier harmonics up to half the stroke each.
    pub fn bounds(&self, limits: &JointLimits) -> Vec<(f64, f64)> {
        let (lo, hi) = (limits.q_min[3], limits.q_max[3]);
        let half = 0.5 * (hi - lo);
        match *self {
            TelescopeKind::Constant => vec![(lo, hi)],
            TelescopeKind::Bezier { order } => vec![(lo, hi); order + 1],
            TelescopeKind::Fourier { order } => {
                let mut b = vec![(lo, hi)];
                b.extend(std::iter::repeat_n((-half, half), 2 * order));
                b
            }
        }
    }

    /// The profile for coefficients `c` (length `dimension()`), on a path with
    /// domain `domain`.
    pub fn profile(&self, c: &[f64], domain: (f64, f64)) -> TelescopeProfile {
        match *self {
            TelescopeKind::Constant => TelescopeProfile::Constant { value: c[0] },
            TelescopeKind::Fourier { order } => TelescopeProfile::Fourier {
                mean: c[0],
                cos: (0..order).map(|i| c[1 + 2 * i]).collect(),
                sin: (0..order).map(|i| c[2 + 2 * i]).collect(),
            },
            TelescopeKind::Bezier { .. } => TelescopeProfile::Bezier {
                domain,
                points: c.to_vec(),
            },
        }
    }
}

/// Bernstein basis values B_{i,n}(s), i = 0..=n, by de Casteljau's recurrence.
pub fn bernstein(n: usize, s: f64) -> Vec<f64> {
    let mut b = vec![0.0; n + 1];
    b[0] = 1.0;
    for k in 1..=n {
        for i in (0..=k).rev() {
            let left = if i > 0 { b[i - 1] } else { 0.0 };
            b[i] = (1.0 - s) * b[i] + s * left;
        }
    }
    b
}

impl TelescopeProfile {
    /// φ4(θ), φ4'(θ), φ4''(θ) [m, m per unit θ, m per unit θ²].
    pub fn eval(&self, theta: f64) -> (f64, f64, f64) {
        match self {
            TelescopeProfile::Constant { value } => (*value, 0.0, 0.0),
            TelescopeProfile::Fourier { mean, cos, sin } => {
                let (mut v, mut d, mut dd) = (*mean, 0.0, 0.0);
                for (i, (a, b)) in cos.iter().zip(sin).enumerate() {
                    let k = (i + 1) as f64;
                    let (s, c) = (k * theta).sin_cos();
                    v += a * c + b * s;
                    d += k * (-a * s + b * c);
                    dd -= k * k * (a * c + b * s);
                }
                (v, d, dd)
            }
            TelescopeProfile::Bezier { domain, points } => {
                let span = domain.1 - domain.0;
                let s = ((theta - domain.0) / span).clamp(0.0, 1.0);
                let n = points.len() - 1;
                let v = bernstein(n, s).iter().zip(points).map(|(b, p)| b * p).sum();
                let d = if n >= 1 {
                    bernstein(n - 1, s)
                        .iter()
                        .enumerate()
                        .map(|(i, b)| b * (points[i + 1] - points[i]))
                        .sum::<f64>()
                        * n as f64
                        / span
                } else {
                    0.0
                };
                let dd = if n >= 2 {
                    bernstein(n - 2, s)
                        .iter()
                        .enumerate()
                        .map(|(i, b)| b * (points[i + 2] - 2.0 * points[i + 1] + points[i]))
                        .sum::<f64>()
                        * (n * (n - 1)) as f64
                        / (span * span)
                } else {
                    0.0
                };
                (v, d, dd)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(profile: &TelescopeProfile, thetas: &[f64]) {
        for &t in thetas {
            let h = 1e-5;
            let (a, b, c) = (profile.eval(t - h), profile.eval(t), profile.eval(t + h));
            assert!(((c.0 - a.0) / (2.0 * h) - b.1).abs() < 1e-7, "d at {t}");
            assert!(((c.1 - a.1) / (2.0 * h) - b.2).abs() < 1e-6, "dd at {t}");
        }
    }

    #[test]
    fn fourier_derivatives_and_periodicity() {
        let p =
            TelescopeKind::Fourier { order: 2 }.profile(&[0.7, 0.1, -0.2, 0.05, 0.03], (0.0, 1.0));
        check(&p, &[-2.0, 0.0, 1.0, 2.5]);
        let pi2 = 2.0 * std::f64::consts::PI;
        assert!((p.eval(0.3).0 - p.eval(0.3 + pi2).0).abs() < 1e-12);
        assert!((p.eval(0.0).0 - (0.7 + 0.1 + 0.05)).abs() < 1e-12);
    }

    #[test]
    fn bezier_hits_end_points_and_matches_bernstein_formula() {
        let pts = [0.2, 1.4, 0.1, 0.9];
        let p = TelescopeKind::Bezier { order: 3 }.profile(&pts, (1.6, 3.07));
        assert!((p.eval(1.6).0 - 0.2).abs() < 1e-12);
        assert!((p.eval(3.07).0 - 0.9).abs() < 1e-12);
        // eq. (15) written out for N = 3 at s = 0.4
        let s: f64 = 0.4;
        let direct = (1.0 - s).powi(3) * pts[0]
            + 3.0 * (1.0 - s).powi(2) * s * pts[1]
            + 3.0 * (1.0 - s) * s * s * pts[2]
            + s.powi(3) * pts[3];
        assert!((p.eval(1.6 + 0.4 * 1.47).0 - direct).abs() < 1e-12);
        check(&p, &[1.8, 2.2, 2.9]);
    }

    #[test]
    fn bounds_match_dimension() {
        let l = crate::crane::Crane::umea_lab().limits;
        for k in [
            TelescopeKind::Constant,
            TelescopeKind::Fourier { order: 3 },
            TelescopeKind::Bezier { order: 5 },
        ] {
            assert_eq!(k.bounds(&l).len(), k.dimension());
        }
    }
}
