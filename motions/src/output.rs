//! Export of a plan: the trajectory JSON document (format in `docs/cli.md`,
//! "Trajectory JSON") and the human-readable summary the CLI prints.
//! Files are written to a temporary sibling and renamed, so a failed write
//! never leaves a half-written file behind under the requested name; a
//! target that exists and is not a regular file (a device node, a symlink,
//! a folder) is refused, never replaced. [`print_line`] is the CLIs'
//! standard output: a closed pipe ends the program quietly.

use std::path::Path as FsPath;

use serde::Serialize;

use crate::crane::JOINT_NAMES;
use crate::kinematics::JointVector;
use crate::optimize::Objective;
use crate::plan::{Plan, TransitionReport};
use crate::shaper::JerkReport;
use crate::spec::ProfileMethod;
use crate::telescope::TelescopeProfile;
use crate::trajectory::Trajectory;

/// Identifies the document format.
pub const TRAJECTORY_FORMAT: &str = "crane-motions/trajectory/v1";

/// The limits the plan honoured.
#[derive(Debug, Clone, Serialize)]
pub struct LimitsDoc {
    /// [rad, rad, rad, m].
    pub q_min: JointVector,
    /// [rad, rad, rad, m].
    pub q_max: JointVector,
    /// [rad/s, m/s].
    pub qd_min: JointVector,
    /// [rad/s, m/s].
    pub qd_max: JointVector,
    /// |q̈| limit [rad/s², m/s²]; absent when the plan used velocity limits only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qdd_max: Option<JointVector>,
    /// |q⃛| limit [rad/s³, m/s³]; present when the plan is jerk-limited.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jerk_max: Option<JointVector>,
    /// Share of each velocity limit the plan may use (the rest is tracking
    /// headroom).
    pub velocity_fraction: f64,
    /// Share of each acceleration and jerk limit the plan may use.
    pub limit_fraction: f64,
    /// Position margin kept from every limit, as a fraction of each joint's
    /// range (enforced on the telescope optimizer's grid).
    pub position_margin: f64,
}

/// Summary figures of a plan.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Motion duration, first to last sample \[s\].
    pub duration_s: f64,
    /// One revolution on the cyclic profile (periodic paths) \[s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycle_time_s: Option<f64>,
    /// Revolutions (periodic paths).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub revolutions: Option<usize>,
    /// ∫ dθ / envelope over one path domain \[s\].
    pub envelope_time_s: f64,
    /// Area under the envelope over one path domain.
    pub envelope_area: f64,
    /// `jerk-limited`, `toppra` or `paper`.
    pub profile_method: &'static str,
    /// The jerk-limited search's outcome (that method only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jerk: Option<JerkReport>,
    /// Smallest distance of any sample to a position limit, as a fraction
    /// of that joint's range, and the joint.
    pub closest_to_limit: (f64, usize),
    /// Starts and ends at rest.
    pub start_from_rest: bool,
    /// Objective used for the telescope, if optimized.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objective: Option<Objective>,
    /// Objective evaluations, if optimized.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimizer_evaluations: Option<usize>,
    /// The telescope profile φ4.
    pub telescope: TelescopeProfile,
    /// Section-V transitions.
    pub transitions: Vec<TransitionReport>,
    /// Number of limit violations in the sampled trajectory.
    pub violations: usize,
    /// Planner remarks.
    pub notes: Vec<String>,
}

/// The trajectory JSON document.
#[derive(Debug, Clone, Serialize)]
pub struct TrajectoryDocument<'a> {
    /// [`TRAJECTORY_FORMAT`].
    pub format: &'static str,
    /// Motion name.
    pub name: &'a str,
    /// Crane name.
    pub crane: &'a str,
    /// The samples (dt, t, theta, theta_dot, theta_ddot, q, qd, qdd, tip).
    #[serde(flatten)]
    pub trajectory: &'a Trajectory,
    /// Limits honoured.
    pub limits: LimitsDoc,
    /// Summary.
    pub summary: Summary,
}

/// Writing an output file failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file system refused the write or the rename.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// File.
        path: String,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The target is not something a file may be written over (a device,
    /// a link, a folder, a path without a file name).
    #[error("{path}: cannot write: {reason}")]
    Refused {
        /// File.
        path: String,
        /// Why.
        reason: &'static str,
    },
    /// The document could not be made.
    #[error("{path}: cannot write: {source}")]
    Document {
        /// File.
        path: String,
        /// What failed to produce it.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl Plan {
    /// The summary figures.
    pub fn summary(&self) -> Summary {
        Summary {
            duration_s: self.trajectory.duration(),
            cycle_time_s: self.cycle_time_s,
            revolutions: self
                .spec
                .path
                .is_periodic()
                .then_some(self.spec.motion.revolutions),
            envelope_time_s: self.envelope_time_s,
            envelope_area: self.envelope_area,
            profile_method: match self.spec.profile.method {
                ProfileMethod::JerkLimited => "jerk-limited",
                ProfileMethod::Toppra => "toppra",
                ProfileMethod::Paper => "paper",
            },
            jerk: self.jerk,
            closest_to_limit: self.closest_to_limit(),
            start_from_rest: self.spec.motion.start_from_rest,
            objective: self
                .optimization
                .as_ref()
                .map(|_| self.spec.optimizer.objective),
            optimizer_evaluations: self.optimization.as_ref().map(|o| o.evaluations),
            telescope: self.telescope.clone(),
            transitions: self.transitions.clone(),
            violations: self.violations.len(),
            notes: self.notes.clone(),
        }
    }

    /// The JSON document.
    pub fn document(&self) -> TrajectoryDocument<'_> {
        let l = &self.spec.crane.limits;
        TrajectoryDocument {
            format: TRAJECTORY_FORMAT,
            name: &self.spec.name,
            crane: &self.spec.crane.name,
            trajectory: &self.trajectory,
            limits: LimitsDoc {
                q_min: l.q_min,
                q_max: l.q_max,
                qd_min: l.qd_min,
                qd_max: l.qd_max,
                qdd_max: self.spec.profile.acceleration_limits.then_some(l.qdd_max),
                jerk_max: self.jerk.map(|_| l.qddd_max),
                velocity_fraction: self.spec.profile.velocity_fraction,
                limit_fraction: self.spec.profile.limit_fraction,
                position_margin: self.spec.optimizer.limit_margin,
            },
            summary: self.summary(),
        }
    }

    /// Human-readable summary, one fact per line.
    pub fn summary_lines(&self) -> Vec<String> {
        let s = self.summary();
        let unit = self.spec.path.theta_unit();
        let mut out = vec![format!(
            "{}: {} profile, {} samples at {} s",
            self.spec.name,
            s.profile_method,
            self.trajectory.t.len(),
            self.trajectory.dt
        )];
        out.push(format!("  duration            {:.3} s", s.duration_s));
        if let (Some(c), Some(r)) = (s.cycle_time_s, s.revolutions) {
            out.push(format!(
                "  cycle time          {c:.3} s per revolution ({r} revolutions)"
            ));
        }
        out.push(format!(
            "  envelope time       {:.3} s (∫dθ/envelope, one pass)",
            s.envelope_time_s
        ));
        out.push(format!(
            "  envelope area       {:.4} {unit}²/s",
            s.envelope_area
        ));
        if let Some(j) = &s.jerk {
            out.push(format!(
                "  jerk limiting       window {:.3} s; {:.3} s vs {:.3} s acceleration-limited \
                 TOPP-RA (gap ≤ {:.1}%)",
                j.window_s,
                j.duration_s,
                j.toppra_duration_s,
                100.0 * j.gap()
            ));
        }
        out.push(format!(
            "  margins             velocity {:.0}% of Table II, position {:.1}% of each range \
             (closest sample: {:.2}%, {})",
            100.0 * self.spec.profile.velocity_fraction,
            100.0 * self.spec.optimizer.limit_margin,
            100.0 * s.closest_to_limit.0,
            JOINT_NAMES[s.closest_to_limit.1]
        ));
        if let (Some(o), Some(e)) = (s.objective, s.optimizer_evaluations) {
            out.push(format!(
                "  telescope           optimized for {o:?} objective, {e} evaluations"
            ));
        }
        out.push(format!(
            "  telescope profile   {}",
            telescope_text(&s.telescope)
        ));
        for t in &s.transitions {
            out.push(format!(
                "  {} transition    joins at θ = {:.4} {unit}, {:.3} s (profile: {:.3} s)",
                t.which, t.theta_join, t.duration_s, t.profile_time_s
            ));
        }
        let minmax = |j: usize| {
            let (lo, hi) = self
                .trajectory
                .q
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                    (a.min(q[j]), b.max(q[j]))
                });
            format!("[{lo:.4}, {hi:.4}]")
        };
        for (j, name) in JOINT_NAMES.iter().enumerate() {
            out.push(format!("  {name:<17}   range {}", minmax(j)));
        }
        out.push(format!("  limit violations    {}", s.violations));
        for v in self.violations.iter().take(10) {
            out.push(format!("    {v}"));
        }
        for n in &s.notes {
            out.push(format!("  note: {n}"));
        }
        out
    }

    /// Smallest distance of any sample to a position limit as a fraction of
    /// that joint's range, and the joint.
    pub fn closest_to_limit(&self) -> (f64, usize) {
        let l = &self.spec.crane.limits;
        let mut closest = (f64::INFINITY, 0);
        for q in &self.trajectory.q {
            for j in 0..crate::JOINTS {
                let range = l.q_max[j] - l.q_min[j];
                let d = (q[j] - l.q_min[j]).min(l.q_max[j] - q[j]) / range;
                if d < closest.0 {
                    closest = (d, j);
                }
            }
        }
        closest
    }

    /// Writes the JSON document to `path`.
    pub fn write_json(&self, path: &FsPath) -> Result<(), OutputError> {
        let text = serde_json::to_string(&self.document()).map_err(|e| OutputError::Document {
            path: path.display().to_string(),
            source: Box::new(e),
        })?;
        write_atomically(path, text.as_bytes())
    }
}

/// φ4 as one line.
pub fn telescope_text(t: &TelescopeProfile) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|c| format!("{c:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match t {
        TelescopeProfile::Constant { value } => format!("constant {value:.4} m"),
        TelescopeProfile::Fourier { mean, cos, sin } => {
            format!(
                "Fourier mean {mean:.4} m, cos [{}], sin [{}]",
                list(cos),
                list(sin)
            )
        }
        TelescopeProfile::Bezier { points, .. } => format!("Bezier points [{}] m", list(points)),
    }
}

/// Writes `bytes` to a temporary file beside `path` and renames it over
/// `path`. A `path` that exists and is not a regular file (a device node
/// such as `/dev/full`, a symbolic link, a folder) is refused: renaming
/// over it would replace it.
pub fn write_atomically(path: &FsPath, bytes: &[u8]) -> Result<(), OutputError> {
    use std::io::Write as _;
    let err = |source: std::io::Error| OutputError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut tmp = temp_beside(path)?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.flush())
        .map_err(err)?;
    persist(tmp, path)
}

/// A uniquely named temporary file beside `path` (in its folder, so that
/// the rename is atomic), deleted when dropped: two writers of one output
/// never share it, and a failed write leaves nothing behind. `path` must be
/// replaceable ([`check_replaceable`]).
pub fn temp_beside(path: &FsPath) -> Result<tempfile::NamedTempFile, OutputError> {
    check_replaceable(path)?;
    let name = path.file_name().ok_or_else(|| OutputError::Refused {
        path: path.display().to_string(),
        reason: "not a file name",
    })?;
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".");
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => FsPath::new("."),
    };
    tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .tempfile_in(folder)
        .map_err(|source| OutputError::Io {
            path: path.display().to_string(),
            source,
        })
}

/// Renames the finished temporary file `tmp` over `path` (deleting it if
/// the rename fails).
pub fn persist(tmp: tempfile::NamedTempFile, path: &FsPath) -> Result<(), OutputError> {
    tmp.persist(path).map(|_| ()).map_err(|e| OutputError::Io {
        path: path.display().to_string(),
        source: e.error,
    })
}

/// Whether [`write_atomically`] may write `path`: it does not exist or is a
/// regular file. The CLIs call it before they start work on an output.
pub fn check_replaceable(path: &FsPath) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if !meta.file_type().is_file() => Err(OutputError::Refused {
            path: path.display().to_string(),
            reason:
                "exists and is not a regular file (a device, a link or a folder): not replacing it",
        }),
        _ => Ok(()),
    }
}

/// Prints one line on standard output for the CLIs (their `say!`). A
/// closed pipe (`crane-sim bench | head -1`) ends the program quietly with
/// status 0: the reader has what it wanted. Any other failure to write
/// (standard output on a full device) prints one `error:` line on standard
/// error and exits with status 1.
pub fn print_line(line: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{line}").and_then(|()| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: cannot write to standard output: {e}");
        std::process::exit(1);
    }
}
