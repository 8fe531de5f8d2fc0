//! What the tracking controller's pressure-feedback damping does to the
//! bake's tracking gate across the fleet (`BakeSettings::damping_per_mpa`,
//! README "Commissioning a fleet crane").
//!
//! For each crane (the lab crane and `fleet:1` … `fleet:11`) and each
//! library motion, the bake's own tracking sessions (every load point,
//! the bake's tracking seeds, the crane's transducers: what `crane-sim
//! library --crane …` records) at boom damping gains 0 … 0.1 of valve full
//! scale per MPa of high-passed ΔP (1 Hz cut-off, the slew and telescope
//! undamped as in the bake). Per case it prints the largest tracking error
//! of every joint over the sessions as a fraction of the bake's gate
//! (> 1: the bake refuses the crane), or the tracker's stop. Run from the
//! repository root (about 30 s for the lab crane and fleet:1–11 on 2
//! cores):
//! `cargo run --release -p crane-sim --example tracking_damping [CRANE …]`.

use crane_sim::build::bake::{fingerprint, tracking_plan, tracking_requests, BakeSettings};
use crane_sim::build::sessions::Sessions;
use crane_sim::params::PlantParams;
use crane_sim::sim::plant::Plant;
use crane_sim::sim::sim_sessions::SimSessions;
use rayon::prelude::*;

/// Boom damping gains tried [valve full scale per MPa]: none, half the
/// bake's, the bake's 0.025, twice and four times it.
const GAINS: [f64; 5] = [0.0, 0.0125, 0.025, 0.05, 0.1];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cranes: Vec<String> = if args.is_empty() {
        std::iter::once("lab".to_string())
            .chain((1..=11).map(|s| format!("fleet:{s}")))
            .collect()
    } else {
        args
    };
    let nominal = PlantParams::default_lab();
    let kinematics = crane_motions::crane::Crane::umea_lab();
    let model = Plant::new(&nominal, &kinematics);
    println!("largest tracking error / the bake's gate (slew 0.05, booms 0.02 rad, telescope 0.04 m), over every load point's sessions");
    println!(
        "{:<9} {:<14} {}",
        "crane",
        "motion",
        GAINS
            .map(|g| format!("{:<31}", format!("boom damping {g}")))
            .join("")
    );
    for name in &cranes {
        let crane = match crane_sim::sim::cranes::build(name, &nominal, &kinematics) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        };
        let described = crane.description();
        for (motion, _, _) in crane_sim::build::library::LIBRARY {
            let path = format!("motions/specs/{motion}.toml");
            let spec = crane_motions::spec::MotionSpec::from_file(std::path::Path::new(&path))
                .expect("a library spec (run from the repository root)");
            let plan = crane_motions::plan::plan_within_limits(&spec).expect("a library plan");
            let cells: Vec<String> = GAINS
                .iter()
                .map(|&g| {
                    let settings = BakeSettings {
                        damping_per_mpa: [0.0, g, g, 0.0],
                        ..BakeSettings::default()
                    };
                    let sessions = SimSessions {
                        model: &model,
                        crane: &crane,
                        settings: &settings,
                    };
                    let fp = fingerprint(&spec, &nominal, &described, &settings);
                    let commissioning = tracking_plan(
                        &plan.trajectory,
                        &model.hydraulics,
                        &described,
                        &settings,
                        fp,
                    )
                    .expect("a commissioning plan");
                    let (_, requests) = tracking_requests(&described, &settings);
                    let worst: Result<Vec<[f64; 4]>, String> = requests
                        .par_iter()
                        .map(|r| {
                            let log = sessions
                                .track(&commissioning, r)
                                .map_err(|e| format!("load point {}: {e}", r.load_point))?;
                            let mut m = [0.0f64; 4];
                            for (s, q) in log.ticks.iter().zip(&plan.trajectory.q) {
                                for j in 0..4 {
                                    m[j] = m[j].max((s.q[j] - q[j]).abs());
                                }
                            }
                            Ok(m)
                        })
                        .collect();
                    match worst {
                        Ok(all) => {
                            let mut m = [0.0f64; 4];
                            for x in &all {
                                for j in 0..4 {
                                    m[j] = m[j].max(x[j] / settings.tracking_gate[j]);
                                }
                            }
                            let flag = if m.iter().any(|x| *x > 1.0) { '!' } else { ' ' };
                            format!(
                                "{:.2} {:.2} {:.2} {:.2}{flag}          ",
                                m[0], m[1], m[2], m[3]
                            )
                        }
                        Err(e) => {
                            eprintln!("{name} {motion} damping {g}: {e}");
                            format!("{:<31}", "stopped")
                        }
                    }
                })
                .collect();
            println!("{name:<9} {motion:<14} {}", cells.join(""));
        }
    }
}
