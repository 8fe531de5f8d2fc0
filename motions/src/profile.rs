//! Velocity profiles θ̇ = f(θ) in the phase plane (eqs. 12–13).
//!
//! A profile is stored on a θ grid as x_i = θ̇_i²; between grid points θ̈ is
//! constant (x is linear in θ, since dx/dθ = 2θ̈), which makes the time of a
//! segment exact: Δt = 2Δθ / (θ̇_i + θ̇_{i+1}).
//!
//! Two constructions:
//! - [`paper_profile`]: the paper's smooth curve under the envelope, at a
//!   fraction (default 90%) of it, velocity limits only;
//! - [`time_optimal_profile`]: time-optimal under joint velocity and
//!   acceleration limits by reachability analysis (TOPP-RA, Pham & Pham
//!   2018): a backward pass computes the controllable set of θ̇² at every grid
//!   point, a forward pass takes the largest admissible θ̈ that stays in it.
//!   Constraints are imposed at both ends of each segment (the "first-order
//!   interpolation" scheme), so they hold at every grid point.

use serde::Serialize;

use crate::crane::JointLimits;
use crate::envelope::ENVELOPE_CAP;
use crate::error::PlanError;
use crate::joint_path::JointPoint;
use crate::JOINTS;

/// A velocity profile on a θ grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseProfile {
    /// Grid of the path parameter, increasing.
    pub theta: Vec<f64>,
    /// θ̇² at each grid point.
    pub x: Vec<f64>,
}

impl PhaseProfile {
    /// θ̇ at grid point i.
    pub fn speed(&self, i: usize) -> f64 {
        self.x[i].max(0.0).sqrt()
    }

    /// θ̈ on segment i (constant): (x_{i+1} − x_i) / (2Δθ).
    pub fn acceleration(&self, i: usize) -> f64 {
        (self.x[i + 1] - self.x[i]) / (2.0 * (self.theta[i + 1] - self.theta[i]))
    }

    /// θ, θ̇ and θ̈ `tau` seconds into segment i (θ̈ is constant there).
    pub fn state_in_segment(&self, i: usize, tau: f64) -> (f64, f64, f64) {
        let (v, u) = (self.speed(i), self.acceleration(i));
        (
            self.theta[i] + v * tau + 0.5 * u * tau * tau,
            v + u * tau,
            u,
        )
    }

    /// ∫θ dt over the first `tau` seconds of segment i [s·θ unit].
    pub fn integral_in_segment(&self, i: usize, tau: f64) -> f64 {
        let (v, u) = (self.speed(i), self.acceleration(i));
        tau * (self.theta[i] + tau * (v / 2.0 + tau * u / 6.0))
    }

    /// Time at each grid point from the first \[s\]; `None` if the profile
    /// stops (θ̇ = 0 at both ends of a segment) before the end.
    pub fn times(&self) -> Option<Vec<f64>> {
        let mut t = Vec::with_capacity(self.theta.len());
        t.push(0.0);
        for i in 0..self.theta.len() - 1 {
            let v = self.speed(i) + self.speed(i + 1);
            if v <= 1e-12 {
                return None;
            }
            t.push(t[i] + 2.0 * (self.theta[i + 1] - self.theta[i]) / v);
        }
        Some(t)
    }

    /// θ̇ at any θ in the grid's range (x interpolated linearly, exact for
    /// this representation).
    pub fn speed_at(&self, theta: f64) -> f64 {
        let n = self.theta.len();
        let i = self.theta[1..n - 1].partition_point(|&t| t <= theta);
        let w = ((theta - self.theta[i]) / (self.theta[i + 1] - self.theta[i])).clamp(0.0, 1.0);
        ((1.0 - w) * self.x[i] + w * self.x[i + 1]).max(0.0).sqrt()
    }

    /// The profile restricted to [from, to] (inside the grid's range), with
    /// the end values interpolated (exactly, as x is linear per segment).
    pub fn slice(&self, from: f64, to: f64) -> PhaseProfile {
        let mut theta = vec![from];
        let mut x = vec![self.speed_at(from).powi(2)];
        for (t, v) in self.theta.iter().zip(&self.x) {
            if *t > from + 1e-12 && *t < to - 1e-12 {
                theta.push(*t);
                x.push(*v);
            }
        }
        theta.push(to);
        x.push(self.speed_at(to).powi(2));
        PhaseProfile { theta, x }
    }

    /// θ̈ at θ: the segment's constant value, or at a grid point the mean
    /// of the two segments meeting there.
    pub fn smooth_acceleration_at(&self, theta: f64) -> f64 {
        let n = self.theta.len();
        let i = self.theta[1..n - 1].partition_point(|&t| t <= theta);
        if i > 0 && (self.theta[i] - theta).abs() < 1e-12 {
            0.5 * (self.acceleration(i - 1) + self.acceleration(i))
        } else {
            self.acceleration(i)
        }
    }

    /// θ̈ at any θ in the grid's range (the segment's constant value).
    pub fn acceleration_at(&self, theta: f64) -> f64 {
        let n = self.theta.len();
        let i = self.theta[1..n - 1].partition_point(|&t| t <= theta);
        self.acceleration(i)
    }
}

/// Gaussian blur with edge replication (open) or wrap-around (periodic).
fn blur(values: &[f64], sigma_points: f64, periodic: bool) -> Vec<f64> {
    let n = values.len() as isize;
    let half = (3.0 * sigma_points).ceil() as isize;
    let kernel: Vec<f64> = (-half..=half)
        .map(|k| (-0.5 * (k as f64 / sigma_points).powi(2)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    (0..n)
        .map(|i| {
            (-half..=half)
                .zip(&kernel)
                .map(|(k, w)| {
                    let j = i + k;
                    let j = if periodic {
                        // the last grid point repeats the first on a closed path
                        j.rem_euclid(n - 1)
                    } else {
                        j.clamp(0, n - 1)
                    };
                    w * values[j as usize]
                })
                .sum::<f64>()
                / norm
        })
        .collect()
}

/// The paper's profile (Section IV-B): a smooth curve below `fraction` of the
/// envelope `envelope[i]` on grid `theta`, which on an open path starts and
/// ends at `fraction` of the envelope there.
///
/// Construction: g = fraction·envelope; iterate f ← min(g, blur(f)) until it
/// settles (a curve that touches g only where g is lowest and is smooth
/// elsewhere), then blur once more and scale down so that f ≤ g everywhere.
/// The blur width is 2% of the grid.
pub fn paper_profile(
    theta: &[f64],
    envelope: &[f64],
    fraction: f64,
    periodic: bool,
) -> PhaseProfile {
    let g: Vec<f64> = envelope
        .iter()
        .map(|e| fraction * e.min(ENVELOPE_CAP))
        .collect();
    let sigma = (0.02 * theta.len() as f64).max(1.0);
    let mut f = g.clone();
    for _ in 0..60 {
        f = blur(&f, sigma, periodic)
            .iter()
            .zip(&g)
            .map(|(a, b)| a.min(*b))
            .collect();
    }
    let mut smooth = blur(&f, sigma, periodic);
    let scale = smooth
        .iter()
        .zip(&g)
        .map(|(s, b)| if *s > 0.0 { b / s } else { 1.0 })
        .fold(1.0f64, f64::min);
    for s in &mut smooth {
        *s *= scale;
    }
    if !periodic {
        // Lift each end towards fraction·envelope there (the paper's initial
        // and ending points) with a smooth Gaussian bump, as far as the bump
        // stays under g everywhere.
        let n = smooth.len();
        for end in [0, n - 1] {
            let bump: Vec<f64> = (0..n)
                .map(|i| (-0.5 * ((i as f64 - end as f64) / sigma).powi(2)).exp())
                .collect();
            let lift = (0..n)
                .filter(|&i| bump[i] > 1e-12)
                .map(|i| (g[i] - smooth[i]) / bump[i])
                .fold(f64::INFINITY, f64::min)
                .max(0.0);
            for i in 0..n {
                smooth[i] += lift * bump[i];
            }
        }
    }
    PhaseProfile {
        theta: theta.to_vec(),
        x: smooth.iter().map(|v| v * v).collect(),
    }
}

/// Boundary condition of the time-optimal profile at one end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// θ̇ = 0.
    Rest,
    /// As fast as the limits allow.
    Free,
}

/// Settings of the time-optimal parameterization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToppraSettings {
    /// Whether joint acceleration limits apply (else velocity limits only).
    pub acceleration_limits: bool,
    /// Fraction of each velocity limit that the profile may use (1 = all of
    /// it; less leaves the tracking headroom).
    pub velocity_fraction: f64,
    /// Fraction of each acceleration limit that the profile may use.
    pub acceleration_fraction: f64,
    /// Start condition.
    pub start: Boundary,
    /// End condition.
    pub end: Boundary,
}

/// Bound on |θ̈| when no constraint limits it (velocity-only setting).
const MAX_PATH_ACCELERATION: f64 = 1e4;

/// The profile keeps this fraction below every limit it is given: between
/// grid points Φ' and Φ'' vary while the constraints hold only at the grid
/// points, and at 600 points per circle revolution a profile at 100% of the
/// limits exceeded them by up to 6e-5 (relative) between grid points. Twice
/// that leaves the sampled trajectory inside.
const INTERPOLATION_GUARD: f64 = 1.2e-4;

/// One half-plane g_x·x + g_u·u ≤ h in the (x = θ̇², u = θ̈) plane.
#[derive(Debug, Clone, Copy)]
struct Row {
    gx: f64,
    gu: f64,
    h: f64,
}

/// Maximizes c·(x, u) over the polygon of `rows` by vertex enumeration (the
/// polygons here have at most ~20 edges). `None` if empty.
fn lp2(rows: &[Row], cx: f64, cu: f64) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64, f64)> = None;
    for (i, a) in rows.iter().enumerate() {
        for b in &rows[i + 1..] {
            let det = a.gx * b.gu - a.gu * b.gx;
            if det.abs() < 1e-14 * (a.gx.abs() + a.gu.abs()) * (b.gx.abs() + b.gu.abs()) {
                continue;
            }
            let x = (a.h * b.gu - a.gu * b.h) / det;
            let u = (a.gx * b.h - a.h * b.gx) / det;
            let feasible = rows
                .iter()
                .all(|r| r.gx * x + r.gu * u <= r.h + 1e-9 * (1.0 + r.h.abs()));
            if feasible {
                let value = cx * x + cu * u;
                if best.is_none_or(|(v, _, _)| value > v) {
                    best = Some((value, x, u));
                }
            }
        }
    }
    best.map(|(_, x, u)| (x, u))
}

/// Constraint rows on (x_i, u_i) for segment i → i+1 (or the single point i
/// when it is the last one), excluding the next-set bounds.
fn segment_rows(
    points: &[JointPoint],
    i: usize,
    xv: &[f64],
    limits: &JointLimits,
    settings: &ToppraSettings,
    acceleration_scale: f64,
) -> Vec<Row> {
    let mut rows = vec![
        Row {
            gx: -1.0,
            gu: 0.0,
            h: 0.0,
        },
        Row {
            gx: 1.0,
            gu: 0.0,
            h: xv[i],
        },
        Row {
            gx: 0.0,
            gu: 1.0,
            h: MAX_PATH_ACCELERATION,
        },
        Row {
            gx: 0.0,
            gu: -1.0,
            h: MAX_PATH_ACCELERATION,
        },
    ];
    if settings.acceleration_limits {
        let delta = points.get(i + 1).map(|p| p.theta - points[i].theta);
        for j in 0..JOINTS {
            let amax = (1.0 - INTERPOLATION_GUARD)
                * settings.acceleration_fraction
                * acceleration_scale
                * limits.qdd_max[j];
            // q̈_j = φ'_j·u + φ''_j·x at θ_i …
            let (a, b) = (points[i].dq[j], points[i].ddq[j]);
            let mut pairs = vec![(b, a)];
            // … and at θ_{i+1}, where x_{i+1} = x + 2Δ·u.
            if let Some(d) = delta {
                let (a1, b1) = (points[i + 1].dq[j], points[i + 1].ddq[j]);
                pairs.push((b1, a1 + 2.0 * d * b1));
            }
            for (gx, gu) in pairs {
                if gx.abs() + gu.abs() > 1e-12 {
                    rows.push(Row { gx, gu, h: amax });
                    rows.push(Row {
                        gx: -gx,
                        gu: -gu,
                        h: amax,
                    });
                }
            }
        }
    }
    rows
}

/// Squared envelope per grid point, scaled by the limit fraction.
fn squared_speed_limits(points: &[JointPoint], limits: &JointLimits, fraction: f64) -> Vec<f64> {
    points
        .iter()
        .map(|p| {
            let e = crate::envelope::envelope_at(p, limits)
                .value
                .min(ENVELOPE_CAP);
            (fraction * e).powi(2)
        })
        .collect()
}

/// Points at which the envelope is evaluated inside one grid interval.
const ENVELOPE_SUBSAMPLES: usize = 8;

/// The between-point rows keep this fraction below the envelope on top of
/// [`INTERPOLATION_GUARD`]: the cubic Hermite of Φ' misses the exact joint
/// path by up to about 1.4e-4 (relative) inside an interval at a Fourier
/// telescope of order 10 (one sample 2e-5 over q2's limit with the guard
/// alone); 5e-4 leaves room, and costs the velocity-only profile 0.05%.
const HERMITE_GUARD: f64 = 5e-4;

/// Rows keeping x under the envelope inside segment i, not only at its
/// ends: at fractions t of the interval, x(θ_i + tδ) = x + 2tδ·u (x is
/// linear in θ between grid points) must stay below the squared envelope
/// there, each joint's Φ' there by the cubic Hermite of its values and
/// slopes (Φ'') at the ends (error of order δ⁴). The velocity-only profile
/// rides the envelope everywhere: held at the grid points alone, at all of
/// Table II with a Fourier telescope of order 10 it exceeded q4's limit by
/// up to 0.15% between them (1,286 samples), past the
/// [`INTERPOLATION_GUARD`]. With acceleration limits the guard alone keeps
/// every library motion within its limits at the controller period (the
/// plan's validation); the rows are not added there, and the tables baked
/// from those plans stay as they are.
fn between_point_rows(
    points: &[JointPoint],
    i: usize,
    limits: &JointLimits,
    fraction: f64,
) -> Vec<Row> {
    let (Some(a), Some(b)) = (points.get(i), points.get(i + 1)) else {
        return Vec::new();
    };
    let h = b.theta - a.theta;
    (1..ENVELOPE_SUBSAMPLES)
        .filter_map(|k| {
            let t = k as f64 / ENVELOPE_SUBSAMPLES as f64;
            let (t2, t3) = (t * t, t * t * t);
            let (h00, h10) = (2.0 * t3 - 3.0 * t2 + 1.0, t3 - 2.0 * t2 + t);
            let (h01, h11) = (-2.0 * t3 + 3.0 * t2, t3 - t2);
            let envelope = (0..JOINTS)
                .map(|j| {
                    let dq =
                        h00 * a.dq[j] + h10 * h * a.ddq[j] + h01 * b.dq[j] + h11 * h * b.ddq[j];
                    crate::envelope::joint_speed_limit(dq, limits.qd_min[j], limits.qd_max[j])
                })
                .fold(f64::INFINITY, f64::min)
                .min(ENVELOPE_CAP);
            envelope.is_finite().then(|| Row {
                gx: 1.0,
                gu: 2.0 * t * h,
                h: ((1.0 - HERMITE_GUARD) * fraction * envelope).powi(2),
            })
        })
        .collect()
}

/// Time-optimal θ̇(θ) along `points` (a grid with Φ' and Φ'') under the
/// crane's limits, by reachability analysis.
pub fn time_optimal_profile(
    points: &[JointPoint],
    limits: &JointLimits,
    settings: ToppraSettings,
) -> Result<PhaseProfile, PlanError> {
    time_optimal_profile_scaled(points, limits, settings, None)
}

/// Per-grid-point scales (velocity, acceleration) on the limits of
/// [`time_optimal_profile_scaled`], each in (0, 1].
pub type PointScales = (Vec<f64>, Vec<f64>);

/// [`time_optimal_profile`] with the velocity and acceleration limits at
/// grid point i further scaled by `scales` (velocity, acceleration) there:
/// how the jerk-limited search slows the base only where its shaped motion
/// exceeded a limit.
pub fn time_optimal_profile_scaled(
    points: &[JointPoint],
    limits: &JointLimits,
    settings: ToppraSettings,
    scales: Option<&PointScales>,
) -> Result<PhaseProfile, PlanError> {
    let n = points.len();
    let velocity_fraction = (1.0 - INTERPOLATION_GUARD) * settings.velocity_fraction;
    let mut xv = squared_speed_limits(points, limits, velocity_fraction);
    if let Some((velocity, _)) = scales {
        for (x, s) in xv.iter_mut().zip(velocity) {
            *x *= s * s;
        }
    }
    let rows: Vec<Vec<Row>> = (0..n)
        .map(|i| {
            let acceleration_scale = scales.map_or(1.0, |(_, a)| a[i]);
            let mut rows = segment_rows(points, i, &xv, limits, &settings, acceleration_scale);
            if !settings.acceleration_limits {
                let scale = scales.map_or(1.0, |(v, _)| v[i]);
                rows.extend(between_point_rows(
                    points,
                    i,
                    limits,
                    velocity_fraction * scale,
                ));
            }
            rows
        })
        .collect();
    let end = match settings.end {
        Boundary::Rest => (0.0, 0.0),
        Boundary::Free => (0.0, xv[n - 1]),
    };
    let sets = controllable_sets(points, &rows, end)?;
    let x0 = match settings.start {
        Boundary::Rest => {
            if sets[0].0 > 1e-12 {
                return Err(PlanError::NotControllable {
                    theta: points[0].theta,
                });
            }
            0.0
        }
        Boundary::Free => sets[0].1,
    };
    Ok(PhaseProfile {
        theta: points.iter().map(|p| p.theta).collect(),
        x: greedy_forward(points, &rows, &sets, x0),
    })
}

/// Backward pass of TOPP-RA: the controllable sets K_i = [lo_i, hi_i] of
/// x_i = θ̇² under each segment's constraint `rows`, from the last point's
/// `end` set back.
fn controllable_sets(
    points: &[JointPoint],
    rows: &[Vec<Row>],
    end: (f64, f64),
) -> Result<Vec<(f64, f64)>, PlanError> {
    let n = points.len();
    let mut sets = vec![(0.0, 0.0); n];
    sets[n - 1] = end;
    for i in (0..n - 1).rev() {
        let delta = points[i + 1].theta - points[i].theta;
        let (lo, hi) = sets[i + 1];
        let mut rows = rows[i].clone();
        rows.push(Row {
            gx: 1.0,
            gu: 2.0 * delta,
            h: hi,
        });
        rows.push(Row {
            gx: -1.0,
            gu: -2.0 * delta,
            h: -lo,
        });
        let top = lp2(&rows, 1.0, 0.0);
        let bottom = lp2(&rows, -1.0, 0.0);
        match (bottom, top) {
            (Some((xl, _)), Some((xh, _))) => sets[i] = (xl.max(0.0), xh.max(0.0)),
            _ => {
                return Err(PlanError::NotControllable {
                    theta: points[i].theta,
                })
            }
        }
    }
    Ok(sets)
}

/// Forward pass of TOPP-RA from x_0 = `x0`: at each segment the greedy
/// largest θ̈ its constraint `rows` allow that keeps x in the controllable
/// `sets`.
fn greedy_forward(
    points: &[JointPoint],
    rows: &[Vec<Row>],
    sets: &[(f64, f64)],
    x0: f64,
) -> Vec<f64> {
    let n = points.len();
    let mut x = vec![0.0; n];
    x[0] = x0;
    for i in 0..n - 1 {
        let delta = points[i + 1].theta - points[i].theta;
        let (lo, hi) = sets[i + 1];
        let mut upper = (hi - x[i]) / (2.0 * delta);
        let mut lower = (lo - x[i]) / (2.0 * delta);
        for r in &rows[i] {
            let slack = r.h - r.gx * x[i];
            if r.gu > 0.0 {
                upper = upper.min(slack / r.gu);
            } else if r.gu < 0.0 {
                lower = lower.max(slack / r.gu);
            }
        }
        // Take the upper bound (the fastest admissible step). Rounding can
        // leave lower a hair above upper although the controllable set
        // guarantees a solution: then their midpoint. Clamp either way.
        let u = if upper >= lower {
            upper
        } else {
            0.5 * (upper + lower)
        };
        x[i + 1] = (x[i] + 2.0 * delta * u).clamp(lo, hi);
    }
    x
}

/// Acceleration-limited traversal time by phase-plane integration: a
/// forward pass at the largest admissible θ̈ and a backward pass at the
/// smallest, each bound taken at the segment's first point (explicit
/// scheme, first order in the grid step), under the velocity limit curve.
/// Cheap (O(points · joints), no LP), so the telescope optimizer can call it
/// thousands of times; it tracks [`time_optimal_profile`] on the same grid
/// to within the step's first-order error (tested below).
///
/// `periodic`: the time of the middle revolution of three with free ends,
/// i.e. the cyclic time; else rest to rest over `points`.
pub fn integrated_time(
    points: &[JointPoint],
    limits: &JointLimits,
    velocity_fraction: f64,
    acceleration_fraction: f64,
    periodic: bool,
) -> f64 {
    let unrolled: Vec<JointPoint>;
    let grid: &[JointPoint] = if periodic {
        let span = points[points.len() - 1].theta - points[0].theta;
        unrolled = crate::joint_path::unroll(points, 3, span);
        &unrolled
    } else {
        points
    };
    let n = grid.len();
    let mut xv = squared_speed_limits(grid, limits, velocity_fraction);
    let amax: [f64; JOINTS] = std::array::from_fn(|j| acceleration_fraction * limits.qdd_max[j]);
    // θ̈ range at x: every joint's |φ'·u + φ''·x| ≤ a_max
    let bounds = |p: &JointPoint, x: f64| -> (f64, f64) {
        let (mut lo, mut hi) = (-MAX_PATH_ACCELERATION, MAX_PATH_ACCELERATION);
        for j in 0..JOINTS {
            let (a, b) = (p.dq[j], p.ddq[j]);
            if a.abs() > 1e-12 {
                let (u1, u2) = ((-amax[j] - b * x) / a, (amax[j] - b * x) / a);
                lo = lo.max(u1.min(u2));
                hi = hi.min(u1.max(u2));
            }
        }
        (lo, hi)
    };
    // where φ'_j ≈ 0 the acceleration limit caps the speed: |φ''·x| ≤ a_max
    for (p, cap) in grid.iter().zip(xv.iter_mut()) {
        for j in 0..JOINTS {
            if p.dq[j].abs() <= 1e-12 && p.ddq[j].abs() > 1e-12 {
                *cap = cap.min(amax[j] / p.ddq[j].abs());
            }
        }
    }
    let mut x = xv.clone();
    if !periodic {
        x[0] = 0.0;
        x[n - 1] = 0.0;
    }
    for i in 0..n - 1 {
        let delta = grid[i + 1].theta - grid[i].theta;
        let (_, hi) = bounds(&grid[i], x[i]);
        x[i + 1] = x[i + 1].min((x[i] + 2.0 * delta * hi).max(0.0));
    }
    for i in (0..n - 1).rev() {
        let delta = grid[i + 1].theta - grid[i].theta;
        let (lo, _) = bounds(&grid[i + 1], x[i + 1]);
        x[i] = x[i].min((x[i + 1] - 2.0 * delta * lo).max(0.0));
    }
    let range = if periodic {
        let per_rev = points.len() - 1;
        per_rev..2 * per_rev
    } else {
        0..n - 1
    };
    range
        .map(|i| {
            let v = x[i].sqrt() + x[i + 1].sqrt();
            2.0 * (grid[i + 1].theta - grid[i].theta) / v.max(1e-12)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight joint path q = [0, θ, 0, 0] (φ' = [0,1,0,0], φ'' = 0): the
    /// time-optimal rest-to-rest profile is bang-coast-bang with the inner
    /// boom's limits, whose duration is known in closed form.
    #[test]
    fn straight_line_is_bang_coast_bang() {
        let limits = crate::crane::Crane::umea_lab().limits;
        let length = 1.0;
        let n = 2001;
        let points: Vec<JointPoint> = (0..n)
            .map(|i| JointPoint {
                theta: length * i as f64 / (n - 1) as f64,
                q: [0.0; 4],
                dq: [0.0, 1.0, 0.0, 0.0],
                ddq: [0.0; 4],
            })
            .collect();
        let profile = time_optimal_profile(
            &points,
            &limits,
            ToppraSettings {
                acceleration_limits: true,
                velocity_fraction: 1.0,
                acceleration_fraction: 1.0,
                start: Boundary::Rest,
                end: Boundary::Rest,
            },
        )
        .unwrap();
        let (v, a) = (limits.qd_max[1], limits.qdd_max[1]);
        let (v, a) = (
            v * (1.0 - INTERPOLATION_GUARD),
            a * (1.0 - INTERPOLATION_GUARD),
        );
        let expected = length / v + v / a;
        let t = *profile.times().unwrap().last().unwrap();
        assert!((t - expected).abs() < 1e-3, "{t} vs {expected}");
        assert_eq!(profile.x[0], 0.0);
        assert_eq!(profile.x[n - 1], 0.0);
        let peak = profile.x.iter().copied().fold(0.0, f64::max).sqrt();
        assert!((peak - v).abs() < 1e-9);
    }

    /// The integrated time tracks TOPP-RA on the same grid: the product
    /// circle (cyclic) and a rest-to-rest pass of it.
    #[test]
    fn integrated_time_tracks_toppra() {
        use crate::joint_path::JointPath;
        use crate::path::{CartesianPath, Circle};
        use crate::telescope::TelescopeProfile;
        let crane = crate::crane::Crane::umea_lab();
        let path = CartesianPath::Circle(Circle {
            radius: 0.7,
            center_x: 3.0,
            center_z: 2.5,
        });
        let telescope = TelescopeProfile::Fourier {
            mean: 1.02,
            cos: vec![0.47, -0.018],
            sin: vec![-0.17, 0.03],
        };
        let jp = JointPath {
            crane: &crane,
            path: &path,
            telescope: &telescope,
        };
        let n = 600;
        let thetas: Vec<f64> = (0..n)
            .map(|i| -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64)
            .collect();
        let points = jp.sample(&thetas, true).unwrap();
        let settings = |start, end| ToppraSettings {
            acceleration_limits: true,
            velocity_fraction: 0.9,
            acceleration_fraction: 0.99,
            start,
            end,
        };
        let rest = time_optimal_profile(
            &points,
            &crane.limits,
            settings(Boundary::Rest, Boundary::Rest),
        )
        .unwrap();
        let exact = *rest.times().unwrap().last().unwrap();
        let fast = integrated_time(&points, &crane.limits, 0.9, 0.99, false);
        assert!(
            (fast / exact - 1.0).abs() < 0.01,
            "rest to rest {fast} vs {exact}"
        );
        let three = crate::joint_path::unroll(&points, 3, 2.0 * std::f64::consts::PI);
        let free = time_optimal_profile(
            &three,
            &crane.limits,
            settings(Boundary::Free, Boundary::Free),
        )
        .unwrap();
        let t = free.times().unwrap();
        let exact = t[2 * (n - 1)] - t[n - 1];
        let fast = integrated_time(&points, &crane.limits, 0.9, 0.99, true);
        assert!(
            (fast / exact - 1.0).abs() < 0.01,
            "cyclic {fast} vs {exact}"
        );
    }

    #[test]
    fn paper_profile_stays_under_fraction_of_envelope() {
        let n = 400;
        let theta: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
        let env: Vec<f64> = theta
            .iter()
            .map(|t| 0.3 + 0.2 * (7.0 * t).sin().abs())
            .collect();
        let p = paper_profile(&theta, &env, 0.9, false);
        for (i, e) in env.iter().enumerate() {
            assert!(p.speed(i) <= 0.9 * e + 1e-12, "at {i}");
            assert!(p.speed(i) > 0.5 * 0.9 * 0.3, "at {i}");
        }
        assert!(
            (p.speed(0) - 0.9 * env[0]).abs() < 0.02 * env[0],
            "{} vs {}",
            p.speed(0),
            0.9 * env[0]
        );
        assert!((p.speed(n - 1) - 0.9 * env[n - 1]).abs() < 0.02 * env[n - 1]);
    }

    #[test]
    fn lp2_finds_box_corner() {
        let rows = [
            Row {
                gx: 1.0,
                gu: 0.0,
                h: 2.0,
            },
            Row {
                gx: -1.0,
                gu: 0.0,
                h: 0.0,
            },
            Row {
                gx: 0.0,
                gu: 1.0,
                h: 3.0,
            },
            Row {
                gx: 0.0,
                gu: -1.0,
                h: 1.0,
            },
            Row {
                gx: 1.0,
                gu: 1.0,
                h: 4.0,
            },
        ];
        assert_eq!(lp2(&rows, 1.0, 0.0).unwrap().0, 2.0);
        let (x, u) = lp2(&rows, 0.0, 1.0).unwrap();
        assert_eq!(u, 3.0);
        assert!(x <= 1.0 + 1e-12);
        assert!(lp2(
            &[
                Row {
                    gx: 1.0,
                    gu: 0.0,
                    h: -1.0
                },
                Row {
                    gx: -1.0,
                    gu: 0.0,
                    h: 0.0
                }
            ],
            1.0,
            0.0
        )
        .is_none());
    }
}
