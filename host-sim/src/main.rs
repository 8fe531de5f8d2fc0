//! `crane-sim`: the simulated crane's command line.
//!
//! - `demo`: the main job — plans, bakes and replays the default motions,
//!   runs the experiments, writes everything under `out/` and the tables
//!   under `motions/library/`, and prints the summary;
//! - `bake SPEC`: plan and bake one motion into a table;
//! - `replay TABLE --out DIR`: open-loop replay on the "real crane";
//! - `bench`: real-time factor and Monte Carlo throughput;
//! - `golden record --out DIR` / `golden compare EXPECTED ACTUAL`: golden
//!   vectors for the firmware's bit-exact check.
//!
//! Errors are one `error:` line and exit code 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};

use crane_motions::crane::Crane;
use crane_motions::spec::MotionSpec;
use crane_sim::bake::{bake, BakeSettings};
use crane_sim::error::{read_file, SimError};
use crane_sim::experiments::{run_all, Context};
use crane_sim::mcap_log::write_mcap;
use crane_sim::params::PlantParams;
use crane_sim::plant::{Plant, DEFAULT_DT};
use crane_sim::replay::{metrics, real_plant, replay, Mismatch};
use crane_sim::sensors::PressureSensors;

#[derive(Parser)]
#[command(
    name = "crane-sim",
    version,
    about = "Simulated hydraulic crane: bake, replay, experiments"
)]
struct Cli {
    /// Plant parameter file (default: the built-in lab crane).
    #[arg(long, global = true)]
    params: Option<PathBuf>,
    /// Integration step [s].
    #[arg(long, global = true, default_value_t = DEFAULT_DT)]
    dt: f64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan, bake and replay the default motions; write results into OUT.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Folder of motion specs.
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/specs"))]
        specs: PathBuf,
        /// Folder for the baked tables.
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/library"))]
        library: PathBuf,
        /// Monte Carlo runs.
        #[arg(long, default_value_t = 100)]
        runs: usize,
    },
    /// Plan and bake a motion spec into a motion table.
    Bake {
        /// Motion spec (TOML).
        spec: PathBuf,
        /// Table file (default: motions/library/NAME.bin).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Replay a motion table open loop on the mismatched "real crane".
    Replay {
        /// Motion table.
        table: PathBuf,
        /// Output folder (MCAP log and metrics).
        #[arg(long)]
        out: PathBuf,
        /// Replay on the nominal crane (no mismatch, no noise).
        #[arg(long)]
        nominal: bool,
    },
    /// Real-time factor and Monte Carlo throughput.
    Bench,
    /// Golden vectors for the firmware: record them, or compare outputs.
    #[command(subcommand)]
    Golden(GoldenCommand),
}

#[derive(Subcommand)]
enum GoldenCommand {
    /// Replay the library's motions and write inputs + host outputs to OUT.
    Record {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Folder of the baked tables.
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/library"))]
        library: PathBuf,
    },
    /// Require ACTUAL output records to equal EXPECTED bit for bit.
    Compare {
        /// The host's output records (`NAME.expected`).
        expected: PathBuf,
        /// The firmware's output records.
        actual: PathBuf,
    },
}

fn load_params(path: Option<&Path>) -> Result<PlantParams, SimError> {
    match path {
        Some(p) => PlantParams::from_file(p),
        None => Ok(PlantParams::default_lab()),
    }
}

fn check_dt(dt: f64) -> Result<(), SimError> {
    if !(dt.is_finite() && dt > 0.0 && dt <= 0.01) {
        return Err(SimError::Invalid(format!(
            "--dt: must be in (0, 0.01] s, got {dt}"
        )));
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), SimError> {
    check_dt(cli.dt)?;
    let params = load_params(cli.params.as_deref())?;
    let crane = Crane::umea_lab();
    let nominal = Plant::new(&params, &crane);
    let settings = BakeSettings {
        dt: cli.dt,
        ..BakeSettings::default()
    };
    match cli.command {
        Command::Demo {
            out,
            specs,
            library,
            runs,
        } => {
            let started = Instant::now();
            // plans and phase-plane pictures of every default motion
            crane_sim::error::create_dir(&out)?;
            for name in ["circle", "circle-paper", "parabola", "pile-to-bunk"] {
                let spec = MotionSpec::from_file(&specs.join(format!("{name}.toml")))
                    .map_err(|e| SimError::Plan(e.to_string()))?;
                let plan = crane_motions::plan::plan(&spec)
                    .map_err(|e| SimError::Plan(format!("{}: {e}", spec.origin)))?;
                for line in plan.summary_lines().iter().take(3) {
                    println!("{line}");
                }
                plan.write_json(&out.join(format!("{name}.json")))
                    .map_err(SimError::from)?;
                crane_motions::plot::write_phase_plane(
                    &plan,
                    &out.join(format!("{name}-phase.svg")),
                )
                .map_err(SimError::from)?;
            }
            let ctx = Context {
                params: params.clone(),
                nominal,
                specs,
                library: Some(library),
                out: out.clone(),
                settings,
                mismatch: Mismatch::REAL_CRANE,
                monte_carlo_runs: runs,
                monte_carlo_offset: 0.02,
                progress: true,
            };
            let lines = run_all(&ctx)?;
            println!();
            for l in lines {
                println!("{l}");
            }
            println!(
                "wrote {} (summary.md, MCAP logs, SVG figures) in {:.1} s",
                out.display(),
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Bake { spec, out } => {
            let spec = MotionSpec::from_file(&spec).map_err(|e| SimError::Plan(e.to_string()))?;
            let baked = bake(&spec, &nominal, &settings)?;
            let path = out.unwrap_or_else(|| {
                Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/library"))
                    .join(format!("{}.bin", spec.name))
            });
            crane_motions::output::write_atomically(&path, &baked.table).map_err(|e| {
                SimError::Io {
                    path: e.path,
                    message: e.message,
                }
            })?;
            println!(
                "{}: {} samples, {} bytes",
                spec.name,
                baked.recording.commands.len(),
                baked.table.len()
            );
            println!(
                "  closed-loop tracking error max: q1 {:.4} q2 {:.4} q3 {:.4} rad, q4 {:.4} m",
                baked.tracking_max[0],
                baked.tracking_max[1],
                baked.tracking_max[2],
                baked.tracking_max[3]
            );
            println!(
                "  estimator: ΔP of actuator {} in {} window(s); fit RMS {:?}, max {:?}",
                baked.fit.segments.first().map_or(0, |s| s.2),
                baked.fit.segments.len(),
                baked.fit.rms.map(|v| (v * 1e4).round() / 1e4),
                baked.fit.max.map(|v| (v * 1e4).round() / 1e4)
            );
            println!("wrote {}", path.display());
            Ok(())
        }
        Command::Replay {
            table,
            out,
            nominal: on_nominal,
        } => {
            let bytes = read_file(&table)?;
            let parsed = crane_core::MotionTable::parse(&bytes).map_err(|e| SimError::Table {
                path: table.display().to_string(),
                message: e.to_string(),
            })?;
            let initial = parsed.header().initial.map(|v| v.to_f64());
            if let Some((joint, bound, limit)) = crane.limits.position_violation(&initial, 1e-6) {
                return Err(SimError::Table {
                    path: table.display().to_string(),
                    message: format!(
                        "made for another crane: its initial {} = {:.4} is {bound} {limit} of crane {}",
                        crane_motions::crane::JOINT_NAMES[joint],
                        initial[joint],
                        crane.name
                    ),
                });
            }
            crane_sim::error::create_dir(&out)?;
            let m = if on_nominal {
                Mismatch::NONE
            } else {
                Mismatch::REAL_CRANE
            };
            let plant = real_plant(&params, &nominal, &m);
            let mut sensors = PressureSensors::new(
                params.sensors.range_pa,
                m.sensor_noise_pa,
                m.sensor_offset_pa,
                m.seed,
            );
            let log = replay(&bytes, &plant, &mut sensors, m.initial_offset)?;
            let name = log.name.clone();
            write_mcap(&log, &out.join(format!("{name}.mcap")))?;
            let me = metrics(&log);
            let text = serde_json::to_string_pretty(&serde_json::json!({"motion": name, "final_state": log.final_state, "events": log.events, "metrics": me}))
                .map_err(|e| SimError::Invalid(e.to_string()))?;
            crane_motions::output::write_atomically(
                &out.join(format!("{name}-metrics.json")),
                text.as_bytes(),
            )
            .map_err(SimError::from)?;
            println!(
                "{name}: {} ({} running samples)",
                log.final_state, me.samples
            );
            println!(
                "  tip deviation max {:.1} mm, RMS {:.1} mm",
                1e3 * me.tip_max_m,
                1e3 * me.tip_rms_m
            );
            println!(
                "  estimator error RMS {:?}",
                me.estimate_rms.map(|v| (v * 1e4).round() / 1e4)
            );
            for e in &log.events {
                println!("  t = {:.2} s: {}", e.t, e.message);
            }
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Bench => {
            // 60 simulated seconds of varying commands, best of three runs
            let sim_seconds = 60.0;
            let mut best = f64::INFINITY;
            for _ in 0..3 {
                let mut state = nominal.at_rest([0.0, 0.5, -1.4, 0.8], 2e6);
                let started = Instant::now();
                for k in 0..(sim_seconds / 0.01) as usize {
                    let t = k as f64 * 0.01;
                    let u = [
                        0.3 * (0.5 * t).sin(),
                        0.4 * (0.3 * t).sin(),
                        -0.4 * (0.4 * t).sin(),
                        0.3 * (0.6 * t).sin(),
                    ];
                    nominal.advance(&mut state, &u, 0.01, cli.dt)?;
                }
                best = best.min(started.elapsed().as_secs_f64());
            }
            println!(
                "real-time factor: {:.0} (simulated {sim_seconds} s in {best:.3} s, best of 3, one thread, dt = {} s)",
                sim_seconds / best,
                cli.dt
            );
            let spec = MotionSpec::from_file(Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../motions/specs/parabola.toml"
            )))
            .map_err(|e| SimError::Plan(e.to_string()))?;
            let baked = bake(&spec, &nominal, &settings)?;
            let ctx = Context {
                params: params.clone(),
                nominal: nominal.clone(),
                specs: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/specs")),
                library: None,
                out: std::env::temp_dir().join("crane-sim-bench"),
                settings,
                mismatch: Mismatch::REAL_CRANE,
                monte_carlo_runs: 100,
                monte_carlo_offset: 0.02,
                progress: false,
            };
            crane_sim::error::create_dir(&ctx.out)?;
            let lines = crane_sim::experiments::monte_carlo(&ctx, &baked)?.lines;
            for l in lines {
                println!("{l}");
            }
            Ok(())
        }
        Command::Golden(GoldenCommand::Record { out, library }) => {
            for line in crane_sim::golden::write_cases(&params, &nominal, &library, &out)? {
                println!("{line}");
            }
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Golden(GoldenCommand::Compare { expected, actual }) => {
            let ticks = crane_sim::golden::compare(&read_file(&expected)?, &read_file(&actual)?)
                .map_err(|e| match e {
                    SimError::GoldenMismatch { .. } | SimError::Invalid(_) => SimError::Invalid(
                        format!("{} vs {}: {e}", actual.display(), expected.display()),
                    ),
                    e => e,
                })?;
            println!("{}: {ticks} ticks identical", actual.display());
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
