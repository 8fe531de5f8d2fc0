//! `crane-sim`: the main job. `crane-sim demo` runs the product end to end on
//! the default motions and writes everything under `out/`.
//!
//! Today the chain stops after planning (issue 4 adds baking on the simulated
//! crane and open-loop replay through `crane-core`): `demo` plans every
//! default spec, writes the trajectory JSON and the phase-plane SVG of each,
//! and prints the summary figures.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crane_motions::plan::plan;
use crane_motions::plot::write_phase_plane;
use crane_motions::spec::MotionSpec;

#[derive(Parser)]
#[command(
    name = "crane-sim",
    version,
    about = "Simulated hydraulic crane: the product's main job"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan the default motions and write results (JSON, SVG) into OUT.
    Demo {
        /// Folder of motion specs.
        #[arg(long, default_value = default_specs())]
        specs: PathBuf,
        /// Output folder (created if missing).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

fn default_specs() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/specs")
}

/// The default motions, in the order they are reported.
const DEFAULT_MOTIONS: [&str; 4] = ["circle", "circle-paper", "parabola", "pile-to-bunk"];

fn demo(specs: &Path, out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    for name in DEFAULT_MOTIONS {
        let spec = MotionSpec::from_file(&specs.join(format!("{name}.toml")))
            .map_err(|e| e.to_string())?;
        let plan = plan(&spec).map_err(|e| format!("{}: {e}", spec.origin))?;
        for line in plan.summary_lines() {
            println!("{line}");
        }
        if let Some(v) = plan.violations.first() {
            return Err(format!(
                "{}: planned motion violates a limit: {v}",
                spec.origin
            ));
        }
        let json = out.join(format!("{name}.json"));
        let svg = out.join(format!("{name}-phase.svg"));
        plan.write_json(&json).map_err(|e| e.to_string())?;
        write_phase_plane(&plan, &svg).map_err(|e| e.to_string())?;
        println!("  wrote {} and {}\n", json.display(), svg.display());
    }
    println!("baking on the simulated crane and open-loop replay: not built yet (issue 4)");
    Ok(())
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Demo { specs, out } => demo(&specs, &out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
