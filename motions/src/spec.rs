//! Motion specs: the TOML files in `motions/specs/` that say which path the
//! boom tip follows, how the telescope redundancy is parameterized and
//! optimized, how the velocity profile is built, and how the motion starts
//! and ends. The format is documented in `motions/specs/README.md`; unknown
//! keys are rejected, every number is range-checked, and errors name the file
//! and the field.

use std::path::{Path as FsPath, PathBuf};

use serde::Deserialize;

use crate::crane::{Crane, DEFAULT_CRANE_NAME};
use crate::error::{FieldError, FileError};
use crate::optimize::{Objective, OptimizerSettings};
use crate::path::{CartesianPath, Circle, Parabola, Spline};
use crate::telescope::TelescopeKind;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    crane: Option<String>,
    path: PathSpec,
    telescope: TelescopeSpec,
    #[serde(default)]
    optimization: OptimizationSpec,
    #[serde(default)]
    margins: MarginsSpec,
    #[serde(default)]
    profile: ProfileSpec,
    #[serde(default)]
    motion: MotionSpecSection,
    #[serde(default)]
    control: ControlSection,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ControlSection {
    mode: ControlChoice,
    positioning: bool,
}

/// How the controller plays the baked table (`[control] mode`): the
/// paper's open loop, or with the pressure-feedback trim that corrects the
/// feed-forward from the pressure estimate (`crane_core::trim`; the bake
/// chooses its gains and bounds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlChoice {
    /// The recorded feed-forward only (the default, the paper's).
    #[default]
    OpenLoop,
    /// The feed-forward plus the bounded trim.
    Trim,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum PathSpec {
    Circle {
        radius_m: f64,
        center_xz_m: [f64; 2],
    },
    Parabola {
        slew_angle_rad: f64,
        x_range_m: [f64; 2],
        z_range_m: [f64; 2],
    },
    Spline {
        waypoints_m: Vec<[f64; 3]>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TelescopeSpec {
    kind: TelescopeKindName,
    #[serde(default)]
    order: Option<usize>,
    #[serde(default)]
    coefficients: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum TelescopeKindName {
    Constant,
    Fourier,
    Bezier,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct OptimizationSpec {
    objective: Objective,
    seed: u64,
    max_evaluations: usize,
    grid_points: usize,
}

impl Default for OptimizationSpec {
    fn default() -> Self {
        OptimizationSpec {
            objective: Objective::Time,
            seed: 1,
            max_evaluations: 2500,
            grid_points: 120,
        }
    }
}

/// Largest `optimization.max_evaluations`: CMA-ES at 120 grid points costs
/// ~0.1 ms per evaluation, so this bounds a plan's optimization at a few
/// seconds.
pub const MAX_EVALUATIONS: usize = 50_000;

/// Shortest `motion.sample_period_s` \[s\]: 0.1 ms, ten times faster than
/// the board's fastest control period (1 kHz); below it a table only grows.
pub const MIN_SAMPLE_PERIOD_S: f64 = 1e-4;

/// Most θ grid points one motion is planned on (revolutions × grid
/// points): 80,000. Measured on this 2-core machine (`crane-motions plan`
/// of the parabola, jerk-limited): 100,000 points take 10.3 s and 128 MB,
/// 250,000 take 25 s and 314 MB, about 0.1 ms and 1.3 kB a point; 80,000
/// stay near 8 s, inside the 10 s every accepted input must finish in.
/// The library plans 600 a revolution (the 10-revolution study circle:
/// 6,000).
pub const MAX_MOTION_GRID_POINTS: usize = 80_000;

/// Most telescope-optimization work one plan may ask for,
/// `optimization.max_evaluations × optimization.grid_points`: 12.5 million.
/// Measured on this 2-core machine (the parabola, 2,500 evaluations): 120
/// grid points 0.37 s, 1,000 1.8 s, 5,000 9.0 s, about 0.7 µs an
/// evaluation and point; 2,500 × 5,000 = 12.5 million is the most that
/// finishes inside 10 s (the defaults: 2,500 × 120 = 0.3 million).
pub const MAX_OPTIMIZATION_WORK: usize = 12_500_000;

/// Smallest `path.radius_m` of a circle \[m\]: a 1 cm circle is already
/// below what open-loop hydraulics position repeatably (the library's
/// drift is ~10 mm); smaller ones are input mistakes.
pub const MIN_CIRCLE_RADIUS_M: f64 = 0.01;

/// Most waypoints of a spline path: 1,000. Measured on this 2-core
/// machine (`crane-motions plan`, pile-to-bunk's path through N points):
/// 1,000 plan in 0.32 s and 9 MB, 5,000 in 0.50 s and 39 MB, 20,000 in
/// 3.5 s and 432 MB (the spline's memory grows with the square of N);
/// pile-to-bunk has 5. More than 1,000 is a recording, not a path.
pub const MAX_SPLINE_WAYPOINTS: usize = 1000;

/// Largest coordinate or size of a path \[m\]: 100. A forestry crane reaches
/// 10–12 m (the lab crane 4.8 m); a path beyond this is an input mistake,
/// refused with its field rather than reported as out of reach.
pub const MAX_PATH_COORDINATE_M: f64 = 100.0;

/// Default `margins.position`: with 2% of each range (36 mrad on q2, 31 mm
/// on q4) 10 of 20 held-out open-loop circle replays from ±0.02 starts
/// reached an end stop, with 3.5% none did (`crane-sim demo`, estimation
/// section, measured when the margin was introduced).
pub const DEFAULT_POSITION_MARGIN: f64 = 0.035;

/// Default `margins.velocity_fraction`: see `MarginsSpec` and the specs
/// README for the measurement behind it.
pub const DEFAULT_VELOCITY_FRACTION: f64 = 0.9;

/// The bounds of `margins.velocity_fraction` (and of a planner's override
/// of it): 0.5 … 1. Above 1 the plan leaves Table II; below 0.5 a motion
/// takes twice its time, which no crane's valves call for.
pub const VELOCITY_FRACTION_RANGE: (f64, f64) = (0.5, 1.0);

/// Room kept from the limits: first-class because open loop drifts and the
/// bake's tracking loop needs valve authority beyond the plan.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct MarginsSpec {
    position: f64,
    velocity_fraction: f64,
}

impl Default for MarginsSpec {
    fn default() -> Self {
        MarginsSpec {
            position: DEFAULT_POSITION_MARGIN,
            velocity_fraction: DEFAULT_VELOCITY_FRACTION,
        }
    }
}

/// How the velocity profile is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProfileMethod {
    /// Time-optimal by reachability analysis (TOPP-RA), rest to rest by its
    /// boundary conditions.
    Toppra,
    /// TOPP-RA shaped by a moving average in time so that joint jerk stays
    /// within the crane's `qddd_max` ([`crate::shaper`]); rest to rest only.
    #[serde(rename = "jerk-limited")]
    JerkLimited,
    /// The paper's smooth curve under the envelope, with the quintic
    /// transitions of Section V.
    Paper,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ProfileSpec {
    method: ProfileMethod,
    acceleration_limits: bool,
    grid_points: usize,
    paper_fraction: f64,
    limit_fraction: f64,
}

impl Default for ProfileSpec {
    fn default() -> Self {
        ProfileSpec {
            method: ProfileMethod::JerkLimited,
            acceleration_limits: true,
            grid_points: 600,
            paper_fraction: 0.9,
            limit_fraction: 0.99,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct MotionSpecSection {
    revolutions: usize,
    start_from_rest: bool,
    sample_period_s: f64,
    transition_fraction: f64,
}

impl Default for MotionSpecSection {
    fn default() -> Self {
        MotionSpecSection {
            revolutions: 3,
            start_from_rest: true,
            sample_period_s: 0.01,
            transition_fraction: 0.05,
        }
    }
}

/// Validated profile settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileSettings {
    /// Construction method.
    pub method: ProfileMethod,
    /// Whether joint acceleration limits (crane `qdd_max`) are honoured.
    pub acceleration_limits: bool,
    /// θ grid points over the path domain (per revolution when periodic).
    pub grid_points: usize,
    /// The paper's profile runs at this fraction of the envelope (0.9).
    pub paper_fraction: f64,
    /// TOPP-RA and the jerk-limited profile use this fraction of each
    /// acceleration and jerk limit.
    pub limit_fraction: f64,
    /// Fraction of each Table II velocity limit the plan may use; the rest
    /// is headroom for tracking (`margins.velocity_fraction`).
    pub velocity_fraction: f64,
}

/// Validated start/stop and sampling settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSettings {
    /// Revolutions of a periodic path (ignored for open paths).
    pub revolutions: usize,
    /// Start (and end) at rest (Section V); off gives the motion that starts
    /// and ends on the profile at speed, for comparison.
    pub start_from_rest: bool,
    /// Trajectory sample period \[s\].
    pub sample_period_s: f64,
    /// The paper's transitions join the profile at this fraction of the span
    /// from each end (eq. 16: 0.05).
    pub transition_fraction: f64,
}

impl MotionSettings {
    /// Revolutions for a periodic path, 1 for an open one.
    pub fn revolutions_or_one(&self, periodic: bool) -> usize {
        if periodic {
            self.revolutions
        } else {
            1
        }
    }
}

/// A validated motion spec.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSpec {
    /// Motion name (also the table name).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Where the spec came from.
    pub origin: String,
    /// The crane.
    pub crane: Crane,
    /// The tip path.
    pub path: CartesianPath,
    /// Telescope parameterization.
    pub telescope: TelescopeKind,
    /// Fixed telescope coefficients (skips optimization) if given.
    pub telescope_coefficients: Option<Vec<f64>>,
    /// Optimizer settings.
    pub optimizer: OptimizerSettings,
    /// Profile settings.
    pub profile: ProfileSettings,
    /// Motion settings.
    pub motion: MotionSettings,
    /// Control mode of the baked table.
    pub control: ControlChoice,
    /// Whether the controller moves the booms onto the table's start
    /// (`[control] positioning`, default false) when the rest estimate
    /// reads them off it by more than the bake's tolerance, before the
    /// table plays (`crane_core::positioning`).
    pub positioning: bool,
}

fn invalid(origin: &str, field: &str, reason: String) -> FileError {
    FileError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        reason,
    }
}

/// A number as a user wrote it: plain, or in exponent form when plain would
/// be unreadable (1e-300 prints 300 zeros).
/// Every value within ±[`MAX_PATH_COORDINATE_M`].
fn within_reach(origin: &str, field: &str, values: &[f64]) -> Result<(), FileError> {
    match values.iter().find(|v| v.abs() > MAX_PATH_COORDINATE_M) {
        Some(v) => Err(invalid(
            origin,
            field,
            format!(
                "must be within ±{MAX_PATH_COORDINATE_M} m (no crane reaches farther), got {}",
                crate::error::shown(*v)
            ),
        )),
        None => Ok(()),
    }
}

fn finite(origin: &str, field: &str, values: &[f64]) -> Result<(), FileError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(invalid(origin, field, format!("must be finite, got {v}"))),
        None => Ok(()),
    }
}

impl MotionSpec {
    /// Reads and validates a spec file; a relative `crane` path is resolved
    /// against the spec's folder.
    pub fn from_file(path: &FsPath) -> Result<MotionSpec, FileError> {
        let origin = path.display().to_string();
        let text = crate::input::read_text(path).map_err(|e| FileError::Io {
            origin: origin.clone(),
            source: e,
        })?;
        let dir = path.parent().map(FsPath::to_path_buf).unwrap_or_default();
        MotionSpec::from_toml_str(&text, &origin, &dir)
    }

    /// Parses and validates spec text; `origin` names it in errors and `dir`
    /// resolves a relative crane path.
    pub fn from_toml_str(text: &str, origin: &str, dir: &FsPath) -> Result<MotionSpec, FileError> {
        let file: SpecFile = toml::from_str(text).map_err(|e| FileError::toml(origin, text, &e))?;
        if file.name.trim().is_empty() {
            return Err(invalid(origin, "name", "must not be empty".into()));
        }
        let crane = match file.crane.as_deref() {
            None | Some(DEFAULT_CRANE_NAME) => Crane::umea_lab(),
            Some(p) => {
                let path: PathBuf = dir.join(p);
                Crane::from_file(&path)?
            }
        };
        let path = build_path(&file.path, origin)?;
        let (telescope, telescope_coefficients) = build_telescope(&file.telescope, &path, origin)?;

        let (o, margins, p, m) = (
            &file.optimization,
            &file.margins,
            &file.profile,
            &file.motion,
        );
        check_optimization(o, origin)?;
        check_margins(margins, origin)?;
        check_profile(p, origin)?;
        check_motion(m, p, path.is_periodic(), origin)?;
        Ok(MotionSpec {
            name: file.name,
            description: file.description,
            origin: origin.to_string(),
            crane,
            path,
            telescope,
            telescope_coefficients,
            optimizer: OptimizerSettings {
                objective: o.objective,
                seed: o.seed,
                max_evaluations: o.max_evaluations,
                grid_points: o.grid_points,
                limit_margin: margins.position,
                velocity_fraction: margins.velocity_fraction,
                // velocity only: the cycle objective leaves θ̈ unbounded too
                acceleration_fraction: if p.acceleration_limits {
                    p.limit_fraction
                } else {
                    f64::INFINITY
                },
            },
            profile: ProfileSettings {
                method: p.method,
                acceleration_limits: p.acceleration_limits,
                grid_points: p.grid_points,
                paper_fraction: p.paper_fraction,
                limit_fraction: p.limit_fraction,
                velocity_fraction: margins.velocity_fraction,
            },
            motion: MotionSettings {
                revolutions: m.revolutions,
                start_from_rest: m.start_from_rest,
                sample_period_s: m.sample_period_s,
                transition_fraction: m.transition_fraction,
            },
            control: file.control.mode,
            positioning: file.control.positioning,
        })
    }
}

/// `[optimization]`: the evaluation budget and its work bound.
fn check_optimization(o: &OptimizationSpec, origin: &str) -> Result<(), FileError> {
    if !(10..=MAX_EVALUATIONS).contains(&o.max_evaluations) {
        return Err(invalid(
            origin,
            "optimization.max_evaluations",
            format!(
                "must be in 10..={MAX_EVALUATIONS}, got {}",
                o.max_evaluations
            ),
        ));
    }
    if !(16..=100_000).contains(&o.grid_points) {
        return Err(invalid(
            origin,
            "optimization.grid_points",
            format!("must be in 16..=100000, got {}", o.grid_points),
        ));
    }
    let work = o.max_evaluations.saturating_mul(o.grid_points);
    if work > MAX_OPTIMIZATION_WORK {
        return Err(invalid(
            origin,
            "optimization.grid_points",
            format!(
                "{} evaluations × {} grid points = {work}; at most {MAX_OPTIMIZATION_WORK} \
                 (about 10 s of optimization)",
                o.max_evaluations, o.grid_points
            ),
        ));
    }
    Ok(())
}

/// `[margins]`: the position margin and the velocity fraction.
fn check_margins(margins: &MarginsSpec, origin: &str) -> Result<(), FileError> {
    finite(origin, "margins.position", &[margins.position])?;
    finite(
        origin,
        "margins.velocity_fraction",
        &[margins.velocity_fraction],
    )?;
    if !(0.0..0.25).contains(&margins.position) {
        return Err(invalid(
            origin,
            "margins.position",
            format!("must be in [0, 0.25), got {}", margins.position),
        ));
    }
    FieldError::check_range(
        "margins.velocity_fraction",
        margins.velocity_fraction,
        VELOCITY_FRACTION_RANGE,
        "",
    )
    .map_err(|e| invalid(origin, &e.field, e.reason))?;
    Ok(())
}

/// `[profile]`: the grid and the fractions.
fn check_profile(p: &ProfileSpec, origin: &str) -> Result<(), FileError> {
    finite(origin, "profile.paper_fraction", &[p.paper_fraction])?;
    finite(origin, "profile.limit_fraction", &[p.limit_fraction])?;
    if !(16..=MAX_MOTION_GRID_POINTS).contains(&p.grid_points) {
        return Err(invalid(
            origin,
            "profile.grid_points",
            format!(
                "must be in 16..={MAX_MOTION_GRID_POINTS}, got {}",
                p.grid_points
            ),
        ));
    }
    for (field, v) in [
        ("profile.paper_fraction", p.paper_fraction),
        ("profile.limit_fraction", p.limit_fraction),
    ] {
        if !(v > 0.0 && v <= 1.0) {
            return Err(invalid(
                origin,
                field,
                format!("must be in (0, 1], got {v}"),
            ));
        }
    }
    Ok(())
}

/// `[motion]` with the profile it is planned by: the sample period, the
/// revolutions within the grid bound, the transitions, and what the
/// jerk-limited profile needs.
fn check_motion(
    m: &MotionSpecSection,
    p: &ProfileSpec,
    periodic: bool,
    origin: &str,
) -> Result<(), FileError> {
    finite(origin, "motion.sample_period_s", &[m.sample_period_s])?;
    finite(
        origin,
        "motion.transition_fraction",
        &[m.transition_fraction],
    )?;
    FieldError::check_range(
        "motion.sample_period_s",
        m.sample_period_s,
        (MIN_SAMPLE_PERIOD_S, 1.0),
        "s",
    )
    .map_err(|e| invalid(origin, &e.field, e.reason))?;
    if !(1..=1000).contains(&m.revolutions) {
        return Err(invalid(
            origin,
            "motion.revolutions",
            format!("must be in 1..=1000, got {}", m.revolutions),
        ));
    }
    let revolutions = if periodic { m.revolutions } else { 1 };
    if revolutions.saturating_mul(p.grid_points) > MAX_MOTION_GRID_POINTS {
        return Err(invalid(
            origin,
            "profile.grid_points",
            format!(
                "{} points per revolution × {revolutions} revolutions = {} grid points; at most \
                 {MAX_MOTION_GRID_POINTS} are planned",
                p.grid_points,
                revolutions.saturating_mul(p.grid_points)
            ),
        ));
    }
    if p.method == ProfileMethod::JerkLimited && !m.start_from_rest {
        return Err(invalid(
            origin,
            "motion.start_from_rest",
            "the jerk-limited profile plans rest to rest; use method = \"toppra\" \
             to start and end at speed"
                .into(),
        ));
    }
    if p.method == ProfileMethod::JerkLimited && !p.acceleration_limits {
        return Err(invalid(
            origin,
            "profile.acceleration_limits",
            "the jerk-limited profile honours the acceleration limits; it cannot be false".into(),
        ));
    }
    if !(m.transition_fraction > 0.0 && m.transition_fraction < 0.5) {
        return Err(invalid(
            origin,
            "motion.transition_fraction",
            format!("must be in (0, 0.5), got {}", m.transition_fraction),
        ));
    }
    Ok(())
}

fn build_path(spec: &PathSpec, origin: &str) -> Result<CartesianPath, FileError> {
    match spec {
        PathSpec::Circle {
            radius_m,
            center_xz_m,
        } => circle_path(*radius_m, center_xz_m, origin),
        PathSpec::Parabola {
            slew_angle_rad,
            x_range_m,
            z_range_m,
        } => parabola_path(*slew_angle_rad, x_range_m, z_range_m, origin),
        PathSpec::Spline { waypoints_m } => spline_path(waypoints_m, origin),
    }
}

/// The circle of the spec's `path` (eq. 4): radius and centre finite,
/// within reach, and the radius at least [`MIN_CIRCLE_RADIUS_M`].
fn circle_path(
    radius_m: f64,
    center_xz_m: &[f64; 2],
    origin: &str,
) -> Result<CartesianPath, FileError> {
    finite(origin, "path.radius_m", &[radius_m])?;
    finite(origin, "path.center_xz_m", center_xz_m)?;
    within_reach(origin, "path.radius_m", &[radius_m])?;
    within_reach(origin, "path.center_xz_m", center_xz_m)?;
    if radius_m <= 0.0 {
        return Err(invalid(
            origin,
            "path.radius_m",
            format!("must be positive, got {radius_m}"),
        ));
    }
    if radius_m < MIN_CIRCLE_RADIUS_M {
        return Err(invalid(
            origin,
            "path.radius_m",
            format!(
                "must be at least {MIN_CIRCLE_RADIUS_M} m, got {}",
                crate::error::shown(radius_m)
            ),
        ));
    }
    Ok(CartesianPath::Circle(Circle {
        radius: radius_m,
        center_x: center_xz_m[0],
        center_z: center_xz_m[1],
    }))
}

/// The parabola of the spec's `path` (eqs. 6–8): a slew angle within
/// ±1.5 rad (x is the path parameter) and increasing x and z ranges,
/// finite and within reach.
fn parabola_path(
    slew_angle_rad: f64,
    x_range_m: &[f64; 2],
    z_range_m: &[f64; 2],
    origin: &str,
) -> Result<CartesianPath, FileError> {
    finite(origin, "path.slew_angle_rad", &[slew_angle_rad])?;
    finite(origin, "path.x_range_m", x_range_m)?;
    finite(origin, "path.z_range_m", z_range_m)?;
    within_reach(origin, "path.x_range_m", x_range_m)?;
    within_reach(origin, "path.z_range_m", z_range_m)?;
    if slew_angle_rad.abs() >= 1.5 {
        return Err(invalid(
            origin,
            "path.slew_angle_rad",
            format!("must be within ±1.5 rad (x is the path parameter), got {slew_angle_rad}"),
        ));
    }
    if x_range_m[0] >= x_range_m[1] {
        return Err(invalid(
            origin,
            "path.x_range_m",
            format!("must be increasing with non-zero length, got {x_range_m:?}"),
        ));
    }
    if z_range_m[0] >= z_range_m[1] {
        return Err(invalid(
            origin,
            "path.z_range_m",
            format!("must be [z_min, z_max] with z_min < z_max, got {z_range_m:?}"),
        ));
    }
    Ok(CartesianPath::Parabola(Parabola {
        slew_angle: slew_angle_rad,
        x_start: x_range_m[0],
        x_end: x_range_m[1],
        z_min: z_range_m[0],
        z_max: z_range_m[1],
    }))
}

/// The spline of the spec's `path`: 2 … [`MAX_SPLINE_WAYPOINTS`]
/// waypoints, each finite and within reach, no two in a row the same.
fn spline_path(waypoints_m: &[[f64; 3]], origin: &str) -> Result<CartesianPath, FileError> {
    if !(2..=MAX_SPLINE_WAYPOINTS).contains(&waypoints_m.len()) {
        return Err(invalid(
            origin,
            "path.waypoints_m",
            format!(
                "needs 2 … {MAX_SPLINE_WAYPOINTS} waypoints, got {}",
                waypoints_m.len()
            ),
        ));
    }
    for (i, w) in waypoints_m.iter().enumerate() {
        finite(origin, &format!("path.waypoints_m[{i}]"), w)?;
        within_reach(origin, &format!("path.waypoints_m[{i}]"), w)?;
    }
    for (i, pair) in waypoints_m.windows(2).enumerate() {
        let d: f64 = (0..3)
            .map(|k| (pair[1][k] - pair[0][k]).powi(2))
            .sum::<f64>()
            .sqrt();
        if d < 1e-6 {
            return Err(invalid(
                origin,
                &format!("path.waypoints_m[{}]", i + 1),
                "repeats the previous waypoint (zero-length segment)".into(),
            ));
        }
    }
    Ok(CartesianPath::Spline(Spline::new(waypoints_m.to_vec())))
}

fn build_telescope(
    spec: &TelescopeSpec,
    path: &CartesianPath,
    origin: &str,
) -> Result<(TelescopeKind, Option<Vec<f64>>), FileError> {
    let order = |max: usize| -> Result<usize, FileError> {
        match spec.order {
            None => Err(invalid(
                origin,
                "telescope.order",
                "is required for this kind".into(),
            )),
            Some(o) if o == 0 || o > max => Err(invalid(
                origin,
                "telescope.order",
                format!("must be in 1..={max}, got {o}"),
            )),
            Some(o) => Ok(o),
        }
    };
    let kind = match spec.kind {
        TelescopeKindName::Constant => {
            if spec.order.is_some() {
                return Err(invalid(
                    origin,
                    "telescope.order",
                    "a constant telescope has no order".into(),
                ));
            }
            TelescopeKind::Constant
        }
        TelescopeKindName::Fourier => {
            if !path.is_periodic() {
                return Err(invalid(
                    origin,
                    "telescope.kind",
                    "a Fourier series (eq. 14) needs a periodic path; use bezier".into(),
                ));
            }
            TelescopeKind::Fourier { order: order(10)? }
        }
        TelescopeKindName::Bezier => {
            if path.is_periodic() {
                return Err(invalid(
                    origin,
                    "telescope.kind",
                    "a Bezier polynomial (eq. 15) does not close on a periodic path; use fourier"
                        .into(),
                ));
            }
            TelescopeKind::Bezier { order: order(12)? }
        }
    };
    if let Some(c) = &spec.coefficients {
        finite(origin, "telescope.coefficients", c)?;
        if c.len() != kind.dimension() {
            return Err(invalid(
                origin,
                "telescope.coefficients",
                format!(
                    "this kind and order need {} values, got {}",
                    kind.dimension(),
                    c.len()
                ),
            ));
        }
    }
    Ok((kind, spec.coefficients.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const CIRCLE: &str = r#"
name = "c"
[path]
kind = "circle"
radius_m = 0.7
center_xz_m = [3.0, 2.5]
[telescope]
kind = "fourier"
order = 2
"#;

    fn parse(text: &str) -> Result<MotionSpec, FileError> {
        MotionSpec::from_toml_str(text, "s.toml", FsPath::new("."))
    }

    #[test]
    fn minimal_spec_takes_documented_defaults() {
        let s = parse(CIRCLE).unwrap();
        assert_eq!(s.crane.name, "umea-lab");
        assert_eq!(s.motion.sample_period_s, 0.01);
        assert_eq!(s.motion.revolutions, 3);
        assert_eq!(s.profile.method, ProfileMethod::JerkLimited);
        assert_eq!(s.profile.velocity_fraction, DEFAULT_VELOCITY_FRACTION);
        assert_eq!(s.optimizer.limit_margin, DEFAULT_POSITION_MARGIN);
        assert_eq!(s.optimizer.objective, Objective::Time);
        assert_eq!(s.telescope, TelescopeKind::Fourier { order: 2 });
    }

    #[test]
    fn errors_name_file_field_and_reason() {
        let cases: [(&str, &str, &str); 24] = [
            (
                "order = 2\n",
                "order = 2\n[motion]\nsample_period_s = 1e-9\n",
                "s.toml: motion.sample_period_s: must be in [1e-4, 1] s, got 1e-9",
            ),
            (
                "order = 2\n",
                "order = 2\n[motion]\nsample_period_s = 1e-300\n",
                "s.toml: motion.sample_period_s: must be in [1e-4, 1] s, got 1e-300",
            ),
            (
                "order = 2\n",
                "order = 2\n[motion]\nrevolutions = 1000\n[profile]\ngrid_points = 80000\n",
                "s.toml: profile.grid_points: 80000 points per revolution × 1000 revolutions = 80000000 grid points; at most 80000 are planned",
            ),
            (
                "order = 2\n",
                "order = 2\n[profile]\ngrid_points = 250000\n",
                "s.toml: profile.grid_points: must be in 16..=80000, got 250000",
            ),
            (
                "order = 2\n",
                "order = 2\n[optimization]\ngrid_points = 100000\n",
                "s.toml: optimization.grid_points: 2500 evaluations × 100000 grid points = 250000000; at most 12500000 (about 10 s of optimization)",
            ),
            (
                "order = 2\n",
                "order = 2\n[optimization]\ngrid_points = 5000\nmax_evaluations = 2501\n",
                "s.toml: optimization.grid_points: 2501 evaluations × 5000 grid points = 12505000; at most 12500000 (about 10 s of optimization)",
            ),
            (
                "radius_m = 0.7",
                "radius_m = 1e-300",
                "s.toml: path.radius_m: must be at least 0.01 m, got 1e-300",
            ),
            ("radius_m = 0.7", "radius_m = -0.7", "s.toml: path.radius_m: must be positive, got -0.7"),
            ("radius_m = 0.7", "radius_m = nan", "s.toml: path.radius_m: must be finite, got NaN"),
            (
                "radius_m = 0.7",
                "radius_m = 1e308",
                "s.toml: path.radius_m: must be within ±100 m (no crane reaches farther), got 1e308",
            ),
            ("order = 2", "order = 0", "s.toml: telescope.order: must be in 1..=10, got 0"),
            ("order = 2\n", "", "s.toml: telescope.order: is required for this kind"),
            (
                "kind = \"fourier\"",
                "kind = \"bezier\"",
                "s.toml: telescope.kind: a Bezier polynomial (eq. 15) does not close on a periodic path; use fourier",
            ),
            ("name = \"c\"", "name = \" \"", "s.toml: name: must not be empty"),
            (
                "order = 2\n",
                "order = 2\n[motion]\nsample_period_s = 0.0\n",
                "s.toml: motion.sample_period_s: must be in [1e-4, 1] s, got 0",
            ),
            (
                "order = 2\n",
                "order = 2\n[motion]\nrevolutions = 0\n",
                "s.toml: motion.revolutions: must be in 1..=1000, got 0",
            ),
            (
                "order = 2\n",
                "order = 2\ncoefficients = [1.0]\n",
                "s.toml: telescope.coefficients: this kind and order need 5 values, got 1",
            ),
            (
                "order = 2\n",
                "order = 2\n[profile]\npaper_fraction = 1.5\n",
                "s.toml: profile.paper_fraction: must be in (0, 1], got 1.5",
            ),
            (
                "order = 2\n",
                "order = 2\n[optimization]\nmax_evaluations = 3\n",
                "s.toml: optimization.max_evaluations: must be in 10..=50000, got 3",
            ),
            (
                "order = 2\n",
                "order = 2\n[optimization]\nmax_evaluations = 18446744073709551615\n",
                "s.toml: optimization.max_evaluations: must be in 10..=50000, got 18446744073709551615",
            ),
            (
                "order = 2\n",
                "order = 2\n[margins]\nposition = 0.3\n",
                "s.toml: margins.position: must be in [0, 0.25), got 0.3",
            ),
            (
                "order = 2\n",
                "order = 2\n[margins]\nvelocity_fraction = 1.2\n",
                "s.toml: margins.velocity_fraction: must be in [0.5, 1], got 1.2",
            ),
            (
                "order = 2\n",
                "order = 2\n[motion]\nstart_from_rest = false\n",
                "s.toml: motion.start_from_rest: the jerk-limited profile plans rest to rest; use method = \"toppra\" to start and end at speed",
            ),
            (
                "order = 2\n",
                "order = 2\n[profile]\ngrid_points = 2\n",
                "s.toml: profile.grid_points: must be in 16..=80000, got 2",
            ),
        ];
        for (from, to, expected) in cases {
            assert!(CIRCLE.contains(from), "{from}");
            let e = parse(&CIRCLE.replacen(from, to, 1)).unwrap_err();
            assert_eq!(e.to_string(), expected);
        }
    }

    #[test]
    fn unknown_kind_and_key_are_rejected_with_position() {
        let e = parse(&CIRCLE.replace("kind = \"circle\"", "kind = \"ellipse\"")).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("s.toml: line "), "{s}");
        assert!(s.contains("unknown variant `ellipse`"), "{s}");
        let e = parse(&CIRCLE.replace("radius_m", "radius")).unwrap_err();
        assert!(e.to_string().contains("unknown field `radius`"), "{e}");
        let e = parse(&CIRCLE.replace("[telescope]", "[telescop]")).unwrap_err();
        assert!(e.to_string().contains("unknown field `telescop`"), "{e}");
    }

    #[test]
    fn malformed_toml_is_reported() {
        let e = parse("name = \"x\"\n[path\n").unwrap_err();
        assert!(e.to_string().starts_with("s.toml: line 2"), "{e}");
    }

    #[test]
    fn degenerate_paths_are_rejected() {
        let open = |path: &str| {
            format!("name = \"p\"\n[path]\n{path}\n[telescope]\nkind = \"bezier\"\norder = 3\n")
        };
        let e = parse(&open("kind = \"parabola\"\nslew_angle_rad = -0.5\nx_range_m = [2.0, 2.0]\nz_range_m = [1.5, 3.0]")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: path.x_range_m: must be increasing with non-zero length, got [2.0, 2.0]"
        );
        let e = parse(&open("kind = \"spline\"\nwaypoints_m = [[3.0, 0.0, 2.0]]")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: path.waypoints_m: needs 2 … 1000 waypoints, got 1"
        );
        let e = parse(&open(
            "kind = \"spline\"\nwaypoints_m = [[3.0, 0.0, 2.0], [3.0, 0.0, 2.0]]",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: path.waypoints_m[1]: repeats the previous waypoint (zero-length segment)"
        );
        let e = parse(&open("kind = \"spline\"\nwaypoints_m = []")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: path.waypoints_m: needs 2 … 1000 waypoints, got 0"
        );
        let many: Vec<String> = (0..1001)
            .map(|i| format!("[3.0, {}, 2.0]", f64::from(i) * 1e-3))
            .collect();
        let e = parse(&open(&format!(
            "kind = \"spline\"\nwaypoints_m = [{}]",
            many.join(", ")
        )))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: path.waypoints_m: needs 2 … 1000 waypoints, got 1001"
        );
    }

    #[test]
    fn missing_crane_file_is_reported() {
        let e = parse(&CIRCLE.replace("name = \"c\"", "name = \"c\"\ncrane = \"nope.toml\""))
            .unwrap_err();
        assert!(
            e.to_string().starts_with("./nope.toml: cannot read: "),
            "{e}"
        );
    }
}
