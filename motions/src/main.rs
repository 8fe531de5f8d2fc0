//! `crane-motions`: command-line front end of the planner.
//!
//! Exit codes: 0 success; 1 a user error (bad spec, unwritable output) or an
//! infeasible motion, reported as one `error:` line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crane_motions::error::MotionsError;
use crane_motions::feasibility::geometric_findings;
use crane_motions::optimize::Objective;
use crane_motions::output::telescope_text;
use crane_motions::plan::{plan_spec, plan_with_telescope, telescope_for};
use crane_motions::plot::write_phase_plane;
use crane_motions::spec::{MotionSpec, ProfileMethod};
use crane_motions::telescope::TelescopeKind;

/// `println!` through [`crane_motions::output::print_line`]: a closed pipe
/// ends the program quietly, a failed write with an `error:` line.
macro_rules! say {
    () => {
        crane_motions::output::print_line(format_args!(""))
    };
    ($($arg:tt)*) => {
        crane_motions::output::print_line(format_args!($($arg)*))
    };
}

#[derive(Parser)]
#[command(
    name = "crane-motions",
    version,
    about = "Plan time-efficient, path-constrained crane motions"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a motion and write the sampled trajectory as JSON.
    Plan {
        /// Motion spec (TOML).
        spec: PathBuf,
        /// Output file (JSON).
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the phase plane (envelope, forbidden region, profile, transitions) as SVG.
    Envelope {
        /// Motion spec (TOML).
        spec: PathBuf,
        /// Output file (SVG).
        #[arg(long)]
        svg: PathBuf,
    },
    /// Report feasibility (reach, joint limits, envelope); exit 1 when infeasible.
    Check {
        /// Motion spec (TOML).
        spec: PathBuf,
    },
    /// Write the crane as URDF: DH rows as joint origins, Table II limits,
    /// visual cylinders, and with `--plant` the links' mass properties.
    Urdf {
        /// Crane file (TOML).
        crane: PathBuf,
        /// Output file (URDF).
        #[arg(long)]
        out: PathBuf,
        /// Plant file whose `[[links]]` and `payload_kg` give the inertial
        /// elements (e.g. host-sim/params/umea-lab-hydraulics.toml).
        #[arg(long)]
        plant: Option<PathBuf>,
    },
    /// Per telescope order and objective (envelope time, product cycle
    /// time): envelope time, velocity-only time and the planned cycle time.
    CompareObjectives {
        /// Motion spec (TOML).
        spec: PathBuf,
        /// Optimizer evaluations per telescope coefficient for each row
        /// (capped at the spec format's 50,000 and its optimization work,
        /// 12.5 million evaluation-points: each row under 10 s; up to 25
        /// rows, printed as they finish): high orders need more than the
        /// spec's budget (Fourier M = 10 reaches its optimum with ~20,000).
        #[arg(long, default_value_t = 1000)]
        evaluations_per_coefficient: usize,
    },
}

fn load(path: &std::path::Path) -> Result<MotionSpec, MotionsError> {
    Ok(MotionSpec::from_file(path)?)
}

/// The first of a plan's limit violations as the error, if any.
fn refuse_violations(
    spec: &MotionSpec,
    plan: &crane_motions::plan::Plan,
) -> Result<(), MotionsError> {
    match plan.violations.first() {
        Some(first) => Err(MotionsError::Violations {
            origin: spec.origin.clone(),
            count: plan.violations.len(),
            first: *first,
        }),
        None => Ok(()),
    }
}

fn run(cli: Cli) -> Result<(), MotionsError> {
    match cli.command {
        Command::Plan { spec, out } => {
            let spec = load(&spec)?;
            let plan = plan_spec(&spec)?;
            for line in plan.summary_lines() {
                say!("{line}");
            }
            refuse_violations(&spec, &plan)?;
            plan.write_json(&out)?;
            say!("wrote {}", out.display());
            Ok(())
        }
        Command::Envelope { spec, svg } => {
            let spec = load(&spec)?;
            let plan = plan_spec(&spec)?;
            write_phase_plane(&plan, &svg)?;
            say!("wrote {}", svg.display());
            Ok(())
        }
        Command::Check { spec } => check(&load(&spec)?),
        Command::Urdf { crane, out, plant } => {
            crane_motions::output::check_replaceable(&out)?;
            let crane = crane_motions::crane::Crane::from_file(&crane)?;
            let bodies = plant
                .as_deref()
                .map(crane_motions::urdf::PlantBodies::from_file)
                .transpose()?;
            let text = crane_motions::urdf::urdf(&crane, bodies.as_ref());
            crane_motions::output::write_atomically(&out, text.as_bytes())?;
            say!("wrote {}", out.display());
            Ok(())
        }
        Command::CompareObjectives {
            spec,
            evaluations_per_coefficient,
        } => compare(&load(&spec)?, evaluations_per_coefficient),
    }
}

fn check(spec: &MotionSpec) -> Result<(), MotionsError> {
    let findings = geometric_findings(&spec.crane, &spec.path, 1001);
    if !findings.is_empty() {
        say!(
            "{}: INFEASIBLE path for crane {}",
            spec.origin,
            spec.crane.name
        );
        for f in &findings {
            say!("  {}", f.message);
        }
        return Err(MotionsError::Infeasible {
            origin: spec.origin.clone(),
            first: findings[0].message.clone(),
        });
    }
    let plan = plan_spec(spec)?;
    let env_min = plan
        .envelope
        .iter()
        .min_by(|a, b| a.value.total_cmp(&b.value))
        .ok_or_else(|| {
            MotionsError::Argument(format!("{}: the plan has an empty envelope", spec.origin))
        })?;
    say!("{}: feasible for crane {}", spec.origin, spec.crane.name);
    say!("  reach and slew limits: inside along the whole path");
    say!("  telescope: {}", telescope_text(&plan.telescope));
    say!(
        "  joint position limits: inside at all {} grid points",
        plan.joint_grid.len()
    );
    say!(
        "  envelope minimum: {:.4} {}/s at θ = {:.4}, set by {}",
        env_min.value,
        spec.path.theta_unit(),
        env_min.theta,
        crane_motions::crane::JOINT_NAMES[env_min.limiting_joint]
    );
    for line in plan.summary_lines().iter().skip(1) {
        say!("{line}");
    }
    refuse_violations(spec, &plan)
}

/// Highest order `compare-objectives` tries per telescope kind (the spec
/// format's limits: Fourier M ≤ 10, Bezier N ≤ 12).
fn orders(kind: TelescopeKind) -> Vec<TelescopeKind> {
    match kind {
        TelescopeKind::Constant => vec![TelescopeKind::Constant],
        TelescopeKind::Fourier { .. } => (1..=10)
            .map(|order| TelescopeKind::Fourier { order })
            .collect(),
        TelescopeKind::Bezier { .. } => (1..=12)
            .map(|order| TelescopeKind::Bezier { order })
            .collect(),
    }
}

/// The rows of [`compare`]: the constant telescope, then every other
/// order of the spec's kind with each objective (velocity only, the cycle
/// objective is the envelope time: one row).
fn compare_variants(spec: &MotionSpec) -> Vec<(TelescopeKind, Objective)> {
    let objectives: &[Objective] = if spec.profile.acceleration_limits {
        &[Objective::Time, Objective::Cycle]
    } else {
        &[Objective::Time]
    };
    let mut variants = vec![(TelescopeKind::Constant, Objective::Time)];
    for kind in orders(spec.telescope) {
        if kind != TelescopeKind::Constant {
            variants.extend(objectives.iter().map(|o| (kind, *o)));
        }
    }
    variants
}

/// What [`compare`] plans, and its table's header.
fn compare_header(spec: &MotionSpec, rows: usize) {
    let method = match spec.profile.method {
        ProfileMethod::Paper => "paper",
        ProfileMethod::Toppra => "toppra",
        ProfileMethod::JerkLimited => "jerk-limited",
    };
    say!(
        "{}: {method} profile, velocity fraction {}, position margin {}, {}",
        spec.origin,
        spec.profile.velocity_fraction,
        spec.optimizer.limit_margin,
        if spec.profile.acceleration_limits {
            "acceleration limits"
        } else {
            "velocity limits only"
        }
    );
    say!(
        "{rows} rows, printed as each finishes (at most {} optimizer evaluations a row: under 10 s a row on a 2-core machine)",
        crane_motions::spec::MAX_EVALUATIONS
            .min(crane_motions::spec::MAX_OPTIMIZATION_WORK / spec.optimizer.grid_points.max(1))
    );
    let what = if spec.path.is_periodic() {
        "cycle time"
    } else {
        "duration"
    };
    say!(
        "| telescope | objective | ∫dθ/envelope [s] | velocity-only at {:.0}% [s] | planned {what} [s] |",
        100.0 * spec.profile.velocity_fraction
    );
    say!("|---|---|---|---|---|");
}

/// The spec of one [`compare`] row: the telescope `kind` optimized for
/// `objective`, with `evaluations_per_coefficient` optimizer evaluations
/// per coefficient within the spec format's bounds (at most
/// MAX_EVALUATIONS, and at most MAX_OPTIMIZATION_WORK over the grid: each
/// row then plans in under 10 s on a 2-core machine).
fn compare_spec(
    spec: &MotionSpec,
    kind: TelescopeKind,
    objective: Objective,
    evaluations_per_coefficient: usize,
) -> MotionSpec {
    let mut s = spec.clone();
    s.telescope = kind;
    s.telescope_coefficients = None;
    s.optimizer.objective = objective;
    let work_cap = crane_motions::spec::MAX_OPTIMIZATION_WORK / s.optimizer.grid_points.max(1);
    s.optimizer.max_evaluations = evaluations_per_coefficient
        .saturating_mul(kind.dimension())
        .min(work_cap)
        .clamp(10, crane_motions::spec::MAX_EVALUATIONS);
    s
}

/// One row per telescope order and objective: envelope time (∫dθ/envelope,
/// all of Table II), the velocity-only time at the spec's velocity fraction
/// (the envelope time ÷ the fraction: with unlimited acceleration the
/// profile rides the scaled envelope), and the cycle time (periodic) or
/// duration (open) of the motion the spec's profile method plans. A row
/// whose plan fails says why; the command fails only when every row does.
fn compare(spec: &MotionSpec, evaluations_per_coefficient: usize) -> Result<(), MotionsError> {
    if evaluations_per_coefficient == 0 {
        return Err(MotionsError::Argument(
            "--evaluations-per-coefficient must be at least 1".into(),
        ));
    }
    let periodic = spec.path.is_periodic();
    let variants = compare_variants(spec);
    compare_header(spec, variants.len());
    let mut planned = 0;
    let mut first_error = None;
    for (kind, objective) in variants {
        let s = compare_spec(spec, kind, objective, evaluations_per_coefficient);
        let label = match kind {
            TelescopeKind::Constant => "constant".to_string(),
            TelescopeKind::Fourier { order } => format!("Fourier M = {order}"),
            TelescopeKind::Bezier { order } => format!("Bezier N = {order}"),
        };
        let result = telescope_for(&s).and_then(|(t, o)| plan_with_telescope(&s, t, o));
        match result {
            Ok(plan) => {
                planned += 1;
                let time = if periodic {
                    plan.cycle_time_s.unwrap_or(f64::NAN)
                } else {
                    plan.trajectory.duration()
                };
                say!(
                    "| {label} | {objective:?} | {:.3} | {:.3} | {:.3} |",
                    plan.envelope_time_s,
                    plan.envelope_time_s / spec.profile.velocity_fraction,
                    time
                );
            }
            Err(e) => {
                say!("| {label} | {objective:?} | infeasible: {e} | | |");
                first_error.get_or_insert(MotionsError::Plan {
                    origin: format!("{}: {label}", s.origin),
                    source: e,
                });
            }
        }
    }
    match (planned, first_error) {
        (0, Some(e)) => Err(e),
        _ => Ok(()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
