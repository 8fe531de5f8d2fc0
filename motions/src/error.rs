//! Error types of the planner. Every variant names what went wrong, where
//! (file and field, joint, or path parameter θ) and why, so that a CLI can
//! print it as one line.

use thiserror::Error;

use crate::crane::JOINT_NAMES;

/// One invalid value of a file: the dotted path of the field and why it is
/// rejected. The validators return it; the file's error adds the origin.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// Dotted path of the offending field, e.g. `limits.qd_max[0]`.
    pub field: String,
    /// Why it is rejected.
    pub reason: String,
}

impl FieldError {
    /// The field and the reason.
    pub fn new(field: String, reason: String) -> FieldError {
        FieldError { field, reason }
    }

    /// The one range check of every file validation: `v` if it is finite
    /// and within [lo, hi] (both included), else the field's error
    /// `must be in [lo, hi] UNIT, got V` (numbers as [`shown`]; no unit
    /// word when `unit` is empty).
    pub fn check_range(
        field: &str,
        v: f64,
        (lo, hi): (f64, f64),
        unit: &str,
    ) -> Result<f64, FieldError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            return Ok(v);
        }
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        Err(FieldError::new(
            field.to_string(),
            format!(
                "must be in [{}, {}]{unit}, got {}",
                shown(lo),
                shown(hi),
                shown(v)
            ),
        ))
    }
}

/// An input file (a crane file, a motion spec, a plant file read for its
/// mass properties) could not be read or is invalid: one type for every
/// file the planner reads, each error naming the file it is about.
#[derive(Debug, Error)]
pub enum FileError {
    /// The file could not be read.
    #[error("{origin}: cannot read: {source}")]
    Io {
        /// File name.
        origin: String,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// Malformed TOML, an unknown key or kind, or a missing field.
    #[error("{origin}: {}{message}", span.as_ref().map(|s| format!("{s}: ")).unwrap_or_default())]
    Parse {
        /// File name.
        origin: String,
        /// What the TOML reader reported.
        message: String,
        /// "line L, column C" where known.
        span: Option<String>,
    },
    /// A value out of its allowed range (negative, NaN, empty, zero-length),
    /// or a crane whose DH chain is not of the slew / boom / boom /
    /// telescope structure the inverse kinematics solves.
    #[error("{origin}: {field}: {reason}")]
    Invalid {
        /// File name.
        origin: String,
        /// Dotted path of the offending field, e.g. `limits.qd_max[0]`.
        field: String,
        /// Why it is rejected.
        reason: String,
    },
}

impl FileError {
    /// The TOML reader's error `e` on `text`, the contents of `origin`,
    /// with its line and column.
    pub fn toml(origin: &str, text: &str, e: &toml::de::Error) -> FileError {
        FileError::Parse {
            origin: origin.to_string(),
            message: e.message().to_string(),
            span: e.span().map(|s| crate::crane::line_col(text, s.start)),
        }
    }
}

/// Which side of a limit was crossed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// Below the lower limit.
    Min,
    /// Above the upper limit.
    Max,
}

impl std::fmt::Display for Bound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Bound::Min => "below its minimum",
            Bound::Max => "above its maximum",
        })
    }
}

/// Inverse kinematics failed for one boom-tip position.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// The point is outside the annulus the two booms can reach with this
    /// telescope extension.
    #[error(
        "point is {distance:.4} m from the inner-boom pivot, outside the reach \
         [{min:.4}, {max:.4}] m of the booms at this telescope extension"
    )]
    Unreachable {
        /// Distance from the inner-boom pivot to the point \[m\].
        distance: f64,
        /// Smallest reachable distance \[m\].
        min: f64,
        /// Largest reachable distance \[m\].
        max: f64,
    },
    /// The point is on the slew axis, where the slew angle is undefined.
    #[error(
        "point is on the slew axis (horizontal distance {radius:.2e} m): slew angle undefined"
    )]
    OnSlewAxis {
        /// Horizontal distance from the slew axis \[m\].
        radius: f64,
    },
    /// Every solution branch puts some joint outside its position limit; this
    /// is the branch closest to the limits.
    #[error(
        "joint {} would be at {value:.4} {}, {bound} {limit} {}",
        JOINT_NAMES[*joint], crate::crane::JOINT_UNITS[*joint], crate::crane::JOINT_UNITS[*joint]
    )]
    OutOfLimits {
        /// Joint index 0..4.
        joint: usize,
        /// The joint value the nearest solution needs.
        value: f64,
        /// Which limit is crossed.
        bound: Bound,
        /// The limit value.
        limit: f64,
    },
    /// The Jacobian of the boom joints q1..q3 is singular, so joint
    /// velocities along the path are undefined (e.g. booms stretched straight).
    #[error("the booms' Jacobian is singular here: joint velocities along the path are undefined")]
    Singular,
}

/// Planning failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// The path cannot be followed at parameter θ.
    #[error("path infeasible at θ = {theta:.4}: {source}")]
    Infeasible {
        /// Path parameter where it fails (rad for the circle, m for the
        /// parabola, m of chord length for a spline).
        theta: f64,
        /// Why.
        source: KinematicsError,
    },
    /// No telescope profile the optimizer tried keeps every joint in its
    /// limits along the whole path.
    #[error(
        "no feasible telescope profile found ({evaluations} evaluations); best attempt: {detail}"
    )]
    NoFeasibleTelescope {
        /// Objective evaluations spent.
        evaluations: usize,
        /// The failure of the best candidate.
        detail: String,
    },
    /// Time-optimal parameterization found no profile: the path cannot be
    /// traversed (from rest to rest, if asked) within the limits.
    #[error(
        "no velocity profile satisfies the limits: the controllable set is empty at θ = {theta:.4}"
    )]
    NotControllable {
        /// Path parameter where the set becomes empty.
        theta: f64,
    },
    /// A rest-to-profile transition (Section V) respects the limits for no
    /// duration tried.
    #[error("the {which} transition from θ = {from:.4} to θ = {to:.4} violates the limits for every duration tried")]
    TransitionInfeasible {
        /// Which transition.
        which: crate::plan::Transition,
        /// Transition start parameter.
        from: f64,
        /// Transition end parameter.
        to: f64,
    },
    /// The jerk-limited search found no window and limit fractions whose
    /// sampled motion stays within every limit.
    #[error(
        "no jerk-limited profile within the limits after {iterations} iterations of the search"
    )]
    JerkInfeasible {
        /// Iterations spent.
        iterations: usize,
    },
    /// The jerk-limited profile was asked to start or end at speed; it plans
    /// rest to rest only (the spec parser refuses this too).
    #[error(
        "the jerk-limited profile plans rest to rest; a motion at speed needs the toppra method"
    )]
    JerkLimitedAtSpeed,
    /// The motion would need more trajectory samples than are kept.
    #[error("the motion lasts {duration_s:.3} s: at {period_s} s per sample that is more than {max} samples")]
    TooManySamples {
        /// Motion duration \[s\].
        duration_s: f64,
        /// Sample period \[s\].
        period_s: f64,
        /// The most samples kept.
        max: usize,
    },
    /// The optimizer could not be configured (a bug in the options).
    #[error("optimizer setup failed: {0}")]
    Optimizer(String),
}

/// Why a planner command failed: the one error of the `crane-motions` CLI
/// and of the tools that plan through the library, each cause kept as its
/// source.
#[derive(Debug, Error)]
pub enum MotionsError {
    /// An input file (the motion spec, the crane file it names, a crane or
    /// plant file given on the command line) is unreadable or invalid.
    #[error(transparent)]
    File(#[from] FileError),
    /// Planning the spec failed.
    #[error("{origin}: {source}")]
    Plan {
        /// The spec file.
        origin: String,
        /// Why the planner failed.
        source: PlanError,
    },
    /// The plan was made, but its sampled trajectory crosses a limit.
    #[error("{origin}: the planned trajectory violates {count} limit(s), first: {first}")]
    Violations {
        /// The spec file.
        origin: String,
        /// How many samples cross a limit.
        count: usize,
        /// The first of them.
        first: crate::trajectory::Violation,
    },
    /// The path leaves the crane's reach or slew range (`check`).
    #[error("{origin}: infeasible: {first}")]
    Infeasible {
        /// The spec file.
        origin: String,
        /// The first geometric finding.
        first: String,
    },
    /// An output file could not be written.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// A command-line value is out of its range.
    #[error("{0}")]
    Argument(String),
}

/// A number for an error message: in scientific notation when tiny or
/// huge (a typo of 1e300 is not printed as 301 digits), plainly otherwise.
pub fn shown(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (v.abs() < 1e-3 || v.abs() >= 1e9) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
