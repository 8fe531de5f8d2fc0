//! The planner's output: the motion sampled at a fixed period (t, θ, θ̇, θ̈,
//! q, q̇, q̈, q⃛, tip position), and the validation pass that reports every
//! limit violation with its time and joint.
//!
//! Joint jerk is q⃛ = Φ'θ⃛ + 3Φ''θ̇θ̈ + Φ'''θ̇³; Φ''' is the central
//! difference of Φ'' over ±[`THIRD_DERIVATIVE_STEP`] in θ (truncation error
//! ~h²·Φ⁽⁵⁾ ≈ 1e-8, rounding of the Φ'' difference ~1e-10/h ≈ 1e-6).

use serde::Serialize;

use crate::crane::{JointLimits, JOINT_NAMES, JOINT_UNITS};
use crate::error::{Bound, PlanError};
use crate::joint_path::JointPath;
use crate::kinematics::JointVector;
use crate::timeline::Timeline;
use crate::JOINTS;

/// A motion sampled every `dt` seconds. Arrays are parallel, one entry per
/// sample; the last sample is at rest at the end of the path (or at speed
/// when the motion does not stop).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// Sample period \[s\].
    pub dt: f64,
    /// Time \[s\].
    pub t: Vec<f64>,
    /// Path parameter θ.
    pub theta: Vec<f64>,
    /// θ̇.
    pub theta_dot: Vec<f64>,
    /// θ̈.
    pub theta_ddot: Vec<f64>,
    /// Joint positions [rad, rad, rad, m].
    pub q: Vec<JointVector>,
    /// Joint velocities [rad/s, m/s].
    pub qd: Vec<JointVector>,
    /// Joint accelerations [rad/s², m/s²].
    pub qdd: Vec<JointVector>,
    /// Joint jerks [rad/s³, m/s³].
    pub qddd: Vec<JointVector>,
    /// Boom-tip position \[m\].
    pub tip: Vec<[f64; 3]>,
}

/// Which quantity a violation concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Quantity {
    /// q.
    Position,
    /// q̇.
    Velocity,
    /// q̈.
    Acceleration,
    /// q⃛.
    Jerk,
}

/// One sample where a joint exceeds a limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Violation {
    /// Time \[s\].
    pub t: f64,
    /// Joint index.
    pub joint: usize,
    /// What is exceeded.
    pub quantity: Quantity,
    /// The value.
    pub value: f64,
    /// The limit crossed.
    pub limit: f64,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (what, suffix) = match self.quantity {
            Quantity::Position => ("position", ""),
            Quantity::Velocity => ("velocity", "/s"),
            Quantity::Acceleration => ("acceleration", "/s²"),
            Quantity::Jerk => ("jerk", "/s³"),
        };
        let bound = if self.value < self.limit {
            Bound::Min
        } else {
            Bound::Max
        };
        write!(
            f,
            "t = {:.3} s: {} {what} {:.5} {}{suffix} is {bound} {:.5}",
            self.t, JOINT_NAMES[self.joint], self.value, JOINT_UNITS[self.joint], self.limit
        )
    }
}

/// Most samples one trajectory holds (a 10 ms motion of 2.8 hours; ~100 B
/// per sample, so 100 MB).
pub const MAX_SAMPLES: usize = 1_000_000;

/// Step in θ of the central difference that gives Φ''' (θ in rad or m).
pub const THIRD_DERIVATIVE_STEP: f64 = 1e-4;

/// Which derivative limits a validation checks beyond position and velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked {
    /// |q̈| ≤ qdd_max.
    pub acceleration: bool,
    /// |q⃛| ≤ qddd_max.
    pub jerk: bool,
}

impl Trajectory {
    /// Samples `timeline` every `dt` seconds along `joint_path`, from t = 0 to
    /// the first sample at or after the end.
    pub fn sample(
        timeline: &Timeline,
        joint_path: &JointPath<'_>,
        dt: f64,
    ) -> Result<Trajectory, PlanError> {
        let duration = timeline.duration();
        // A motion that ends at rest holds there, so its last sample is the
        // first at or after the end; one that ends at speed cannot be held,
        // so it stops at the last sample within the motion.
        let at_rest = timeline.eval(duration).theta_dot.abs() < 1e-12;
        let steps = if at_rest {
            (duration / dt - 1e-9).ceil()
        } else {
            (duration / dt + 1e-9).floor()
        };
        if !(steps.is_finite() && steps < MAX_SAMPLES as f64) {
            return Err(PlanError::TooManySamples {
                duration_s: duration,
                period_s: dt,
                max: MAX_SAMPLES,
            });
        }
        let count = steps.max(0.0) as usize + 1;
        let mut tr = Trajectory {
            dt,
            t: Vec::with_capacity(count),
            theta: Vec::with_capacity(count),
            theta_dot: Vec::with_capacity(count),
            theta_ddot: Vec::with_capacity(count),
            q: Vec::with_capacity(count),
            qd: Vec::with_capacity(count),
            qdd: Vec::with_capacity(count),
            qddd: Vec::with_capacity(count),
            tip: Vec::with_capacity(count),
        };
        let mut near: Option<JointVector> = None;
        for k in 0..count {
            let t = k as f64 * dt;
            let s = timeline.eval(t);
            let jp = joint_path
                .eval(s.theta, near.as_ref(), true)
                .map_err(|source| PlanError::Infeasible {
                    theta: s.theta,
                    source,
                })?;
            near = Some(jp.q);
            let h = THIRD_DERIVATIVE_STEP;
            let side = |sign: f64| {
                joint_path
                    .eval(s.theta + sign * h, Some(&jp.q), true)
                    .map_err(|source| PlanError::Infeasible {
                        theta: s.theta + sign * h,
                        source,
                    })
            };
            let (below, above) = (side(-1.0)?, side(1.0)?);
            let (v, a, jerk) = (s.theta_dot, s.theta_ddot, s.theta_dddot);
            let qd = std::array::from_fn(|j| jp.dq[j] * v);
            let qdd = std::array::from_fn(|j| jp.dq[j] * a + jp.ddq[j] * v * v);
            let qddd = std::array::from_fn(|j| {
                let dddq = (above.ddq[j] - below.ddq[j]) / (2.0 * h);
                jp.dq[j] * jerk + 3.0 * jp.ddq[j] * v * a + dddq * v * v * v
            });
            let tip = joint_path.crane.forward(&jp.q);
            tr.t.push(t);
            tr.theta.push(s.theta);
            tr.theta_dot.push(s.theta_dot);
            tr.theta_ddot.push(s.theta_ddot);
            tr.q.push(jp.q);
            tr.qd.push(qd);
            tr.qdd.push(qdd);
            tr.qddd.push(qddd);
            tr.tip.push([tip.x, tip.y, tip.z]);
        }
        Ok(tr)
    }

    /// Duration \[s\]: the time of the last sample.
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Every sample and joint outside the position and velocity limits, and
    /// the acceleration and jerk limits that `checked` asks for. Relative
    /// tolerance 1e-6 (rounding only).
    pub fn validate(&self, limits: &JointLimits, checked: Checked) -> Vec<Violation> {
        let mut out = Vec::new();
        let tol = 1e-6;
        for k in 0..self.t.len() {
            for j in 0..JOINTS {
                let mut check = |quantity, value: f64, lo: f64, hi: f64| {
                    if value < lo - tol * lo.abs().max(1e-3) {
                        out.push(Violation {
                            t: self.t[k],
                            joint: j,
                            quantity,
                            value,
                            limit: lo,
                        });
                    } else if value > hi + tol * hi.abs().max(1e-3) {
                        out.push(Violation {
                            t: self.t[k],
                            joint: j,
                            quantity,
                            value,
                            limit: hi,
                        });
                    }
                };
                check(
                    Quantity::Position,
                    self.q[k][j],
                    limits.q_min[j],
                    limits.q_max[j],
                );
                check(
                    Quantity::Velocity,
                    self.qd[k][j],
                    limits.qd_min[j],
                    limits.qd_max[j],
                );
                if checked.acceleration {
                    check(
                        Quantity::Acceleration,
                        self.qdd[k][j],
                        -limits.qdd_max[j],
                        limits.qdd_max[j],
                    );
                }
                if checked.jerk {
                    // at the sample, and as played: q̈'s change since the last one
                    let step = if k > 0 {
                        (self.qdd[k][j] - self.qdd[k - 1][j]) / self.dt
                    } else {
                        0.0
                    };
                    let jerk = if step.abs() > self.qddd[k][j].abs() {
                        step
                    } else {
                        self.qddd[k][j]
                    };
                    check(
                        Quantity::Jerk,
                        jerk,
                        -limits.qddd_max[j],
                        limits.qddd_max[j],
                    );
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn violation_message_names_time_joint_and_limit() {
        let v = Violation {
            t: 1.25,
            joint: 1,
            quantity: Quantity::Velocity,
            value: 0.25,
            limit: 0.21,
        };
        assert_eq!(
            v.to_string(),
            "t = 1.250 s: q2 (inner boom) velocity 0.25000 rad/s is above its maximum 0.21000"
        );
    }
}
