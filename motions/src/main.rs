//! `crane-motions`: command-line front end of the planner.
//!
//! Exit codes: 0 success; 1 a user error (bad spec, unwritable output) or an
//! infeasible motion, reported as one `error:` line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crane_motions::feasibility::geometric_findings;
use crane_motions::optimize::Objective;
use crane_motions::output::telescope_text;
use crane_motions::plan::{plan, plan_with_telescope, telescope_for, Plan};
use crane_motions::plot::write_phase_plane;
use crane_motions::spec::MotionSpec;
use crane_motions::telescope::TelescopeKind;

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
    /// Cycle/traversal times of the best constant telescope and of the
    /// spec's parameterization optimized for area and for time.
    CompareObjectives {
        /// Motion spec (TOML).
        spec: PathBuf,
    },
}

fn load(path: &std::path::Path) -> Result<MotionSpec, String> {
    MotionSpec::from_file(path).map_err(|e| e.to_string())
}

fn plan_spec(spec: &MotionSpec) -> Result<Plan, String> {
    plan(spec).map_err(|e| format!("{}: {e}", spec.origin))
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Plan { spec, out } => {
            let spec = load(&spec)?;
            let plan = plan_spec(&spec)?;
            for line in plan.summary_lines() {
                println!("{line}");
            }
            if !plan.violations.is_empty() {
                return Err(format!(
                    "{}: the planned trajectory violates {} limit(s), first: {}",
                    spec.origin,
                    plan.violations.len(),
                    plan.violations[0]
                ));
            }
            plan.write_json(&out).map_err(|e| e.to_string())?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Envelope { spec, svg } => {
            let spec = load(&spec)?;
            let plan = plan_spec(&spec)?;
            write_phase_plane(&plan, &svg).map_err(|e| e.to_string())?;
            println!("wrote {}", svg.display());
            Ok(())
        }
        Command::Check { spec } => check(&load(&spec)?),
        Command::CompareObjectives { spec } => compare(&load(&spec)?),
    }
}

fn check(spec: &MotionSpec) -> Result<(), String> {
    let findings = geometric_findings(&spec.crane, &spec.path, 1001);
    if !findings.is_empty() {
        println!(
            "{}: INFEASIBLE path for crane {}",
            spec.origin, spec.crane.name
        );
        for f in &findings {
            println!("  {}", f.message);
        }
        return Err(format!(
            "{}: infeasible: {}",
            spec.origin, findings[0].message
        ));
    }
    let plan = plan_spec(spec)?;
    let env_min = plan
        .envelope
        .iter()
        .min_by(|a, b| a.value.total_cmp(&b.value))
        .ok_or("empty envelope")?;
    println!("{}: feasible for crane {}", spec.origin, spec.crane.name);
    println!("  reach and slew limits: inside along the whole path");
    println!("  telescope: {}", telescope_text(&plan.telescope));
    println!(
        "  joint position limits: inside at all {} grid points",
        plan.joint_grid.len()
    );
    println!(
        "  envelope minimum: {:.4} {}/s at θ = {:.4}, set by {}",
        env_min.value,
        spec.path.theta_unit(),
        env_min.theta,
        crane_motions::crane::JOINT_NAMES[env_min.limiting_joint]
    );
    for line in plan.summary_lines().iter().skip(1) {
        println!("{line}");
    }
    if plan.violations.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}: {} limit violation(s), first: {}",
            spec.origin,
            plan.violations.len(),
            plan.violations[0]
        ))
    }
}

fn compare(spec: &MotionSpec) -> Result<(), String> {
    let variants: [(&str, TelescopeKind, Objective); 3] = [
        (
            "best constant telescope",
            TelescopeKind::Constant,
            Objective::Time,
        ),
        ("area objective (paper)", spec.telescope, Objective::Area),
        ("time objective", spec.telescope, Objective::Time),
    ];
    let periodic = spec.path.is_periodic();
    println!(
        "{}: {} profile, velocity{} limits",
        spec.origin,
        if spec.profile.method == crane_motions::spec::ProfileMethod::Paper {
            "paper"
        } else {
            "toppra"
        },
        if spec.profile.acceleration_limits {
            " and acceleration"
        } else {
            ""
        }
    );
    println!(
        "| variant | telescope | envelope area | ∫dθ/envelope [s] | {} [s] |",
        if periodic { "cycle time" } else { "duration" }
    );
    println!("|---|---|---|---|---|");
    for (label, kind, objective) in variants {
        let mut s = spec.clone();
        s.telescope = kind;
        s.telescope_coefficients = None;
        s.optimizer.objective = objective;
        let (telescope, opt) =
            telescope_for(&s).map_err(|e| format!("{}: {label}: {e}", s.origin))?;
        let plan = plan_with_telescope(&s, telescope, opt)
            .map_err(|e| format!("{}: {label}: {e}", s.origin))?;
        let time = if periodic {
            plan.cycle_time_s.unwrap_or(f64::NAN)
        } else {
            plan.trajectory.duration()
        };
        println!(
            "| {label} | {} | {:.4} | {:.3} | {:.3} |",
            telescope_text(&plan.telescope),
            plan.envelope_area,
            plan.envelope_time_s,
            time
        );
    }
    Ok(())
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
