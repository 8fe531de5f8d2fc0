//! θ(t): the motion generator of eq. (13) as a sequence of pieces in time —
//! quintic polynomials (eq. 17, the transitions from and to rest) and
//! phase-plane profiles (constant θ̈ between grid points).

use serde::Serialize;

use crate::profile::PhaseProfile;
use crate::shaper::ShapedProfile;

/// θ(t) = Σ_{k=0..5} c_k t^k on t ∈ [0, duration] (eq. 17).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quintic {
    /// Duration \[s\].
    pub duration: f64,
    /// Coefficients c_0..c_5.
    pub coeffs: [f64; 6],
}

/// Position, speed, acceleration and jerk of θ.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathState {
    /// θ.
    pub theta: f64,
    /// θ̇.
    pub theta_dot: f64,
    /// θ̈.
    pub theta_ddot: f64,
    /// d³θ/dt³ (a quintic's, a shaped profile's; zero inside a phase-plane
    /// segment, whose θ̈ is constant and jumps at grid points). Ignored as an
    /// input of [`Quintic::new`].
    pub theta_dddot: f64,
}

impl Quintic {
    /// The quintic meeting position, velocity and acceleration at both ends
    /// (the six constraints of Section V) over `duration` seconds.
    pub fn new(start: PathState, end: PathState, duration: f64) -> Quintic {
        let t = duration;
        let h = end.theta - start.theta;
        let (v0, a0, v1, a1) = (
            start.theta_dot,
            start.theta_ddot,
            end.theta_dot,
            end.theta_ddot,
        );
        Quintic {
            duration,
            coeffs: [
                start.theta,
                v0,
                0.5 * a0,
                (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t)
                    / (2.0 * t.powi(3)),
                (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t)
                    / (2.0 * t.powi(4)),
                (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t * t) / (2.0 * t.powi(5)),
            ],
        }
    }

    /// State at time `t` ∈ [0, duration] (clamped).
    pub fn eval(&self, t: f64) -> PathState {
        let t = t.clamp(0.0, self.duration);
        let c = &self.coeffs;
        PathState {
            theta: c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5])))),
            theta_dot: c[1]
                + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5]))),
            theta_ddot: 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5])),
            theta_dddot: 6.0 * c[3] + t * (24.0 * c[4] + t * 60.0 * c[5]),
        }
    }
}

/// One piece of θ(t).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Piece {
    /// A transition polynomial.
    Quintic(Quintic),
    /// A stretch of phase-plane profile, with the time of each grid point
    /// from the piece's start.
    Profile {
        /// The profile.
        profile: PhaseProfile,
        /// Times of its grid points \[s\], from 0.
        times: Vec<f64>,
    },
    /// A rest-to-rest profile averaged over a window in time (jerk-limited).
    Shaped(ShapedProfile),
}

impl Piece {
    /// Duration \[s\].
    pub fn duration(&self) -> f64 {
        match self {
            Piece::Quintic(q) => q.duration,
            Piece::Profile { times, .. } => times.last().copied().unwrap_or(0.0),
            Piece::Shaped(s) => s.duration(),
        }
    }

    /// State `t` seconds into the piece (clamped).
    pub fn eval(&self, t: f64) -> PathState {
        match self {
            Piece::Quintic(q) => q.eval(t),
            Piece::Shaped(s) => s.eval(t),
            Piece::Profile { profile, times } => {
                let n = times.len();
                let t = t.clamp(0.0, times[n - 1]);
                let i = times[1..n - 1].partition_point(|&ti| ti <= t);
                let (theta, theta_dot, theta_ddot) = profile.state_in_segment(i, t - times[i]);
                PathState {
                    theta,
                    theta_dot,
                    theta_ddot,
                    theta_dddot: 0.0,
                }
            }
        }
    }
}

/// θ(t) over the whole motion.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Timeline {
    /// Pieces in time order; each starts where the previous one ends.
    pub pieces: Vec<Piece>,
}

impl Timeline {
    /// Total duration \[s\].
    pub fn duration(&self) -> f64 {
        self.pieces.iter().map(Piece::duration).sum()
    }

    /// State at time `t` (clamped to the motion).
    pub fn eval(&self, t: f64) -> PathState {
        let mut start = 0.0;
        for (k, piece) in self.pieces.iter().enumerate() {
            let d = piece.duration();
            if t < start + d || k + 1 == self.pieces.len() {
                return piece.eval(t - start);
            }
            start += d;
        }
        PathState::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_meets_all_six_conditions() {
        let a = PathState {
            theta: -1.0,
            theta_dot: 0.0,
            ..PathState::default()
        };
        let b = PathState {
            theta: 0.5,
            theta_dot: 0.8,
            theta_ddot: -0.3,
            ..PathState::default()
        };
        let q = Quintic::new(a, b, 2.5);
        let s = q.eval(0.0);
        assert_eq!((s.theta, s.theta_dot, s.theta_ddot), (-1.0, 0.0, 0.0));
        let e = q.eval(2.5);
        assert!((e.theta - 0.5).abs() < 1e-12);
        assert!((e.theta_dot - 0.8).abs() < 1e-12);
        assert!((e.theta_ddot + 0.3).abs() < 1e-12);
    }

    #[test]
    fn profile_piece_is_continuous_and_ends_at_grid_end() {
        let profile = PhaseProfile {
            theta: vec![0.0, 0.5, 1.0],
            x: vec![0.0, 0.25, 0.25],
        };
        let times = profile.times().unwrap();
        // 0 → 0.5 at constant acceleration from rest to 0.5: t = 2·0.5/0.5 = 2 s;
        // then 0.5 at 0.5/s: 1 s.
        assert!((times[1] - 2.0).abs() < 1e-12 && (times[2] - 3.0).abs() < 1e-12);
        let piece = Piece::Profile { profile, times };
        let s = piece.eval(2.0);
        assert!((s.theta - 0.5).abs() < 1e-12 && (s.theta_dot - 0.5).abs() < 1e-12);
        assert!((piece.eval(3.0).theta - 1.0).abs() < 1e-12);
        assert!((piece.eval(1.0).theta - 0.125).abs() < 1e-12);
    }
}
