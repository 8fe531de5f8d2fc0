//! What sets the pressure-residual rule's healthy tail (core/FORMAT.md
//! "Supervision: the pressure residual", "What limits it"): each run's
//! largest smoothed d̄² on healthy runs that vary one condition at a time.
//!
//! For each library motion on the lab crane, with the committed table and
//! its residual limit lifted out of the way (so that no run is stopped and
//! its whole course is seen), 200 working-day draws (20,000 … 20,199) with
//! only the transducers' noise varying (the crane's own tip mass and oil,
//! nominal start, no zero shift), then with the start offset (±0.02), the
//! tip mass, the oil temperature or the transducer zeros drawn too, and
//! with all of them drawn: the median, 90th percentile and largest of the
//! runs' largest d̄², next to the table's limit at the first load and oil
//! point. If noise alone reaches the top of the tail, the limit is set by
//! the transducers' noise as the controller's ΔP filter passes it, not by
//! what the model leaves unexplained of the conditions. Run from the
//! repository root:
//! `cargo run --release -p crane-sim --example residual_noise_floor`.

use crane_sim::params::PlantParams;
use crane_sim::replays::replay::Scenario;
use crane_sim::studies::working_day::{draw, replay_drawn, Vary};
use rayon::prelude::*;

/// First working-day run of the draws (no seed the bake or the other
/// studies use).
const FIRST_RUN: u64 = 20_000;

/// Runs per variant.
const RUNS: u64 = 200;

/// `table` with its residual limit at the format's largest and flat, so
/// that the rule never stops a run.
fn limit_lifted(table: &[u8]) -> Vec<u8> {
    let mut t = table.to_vec();
    let at = crane_core::table::offset::RESIDUAL_LIMIT;
    t[at..at + 2].copy_from_slice(&u16::MAX.to_le_bytes());
    let slopes = crane_core::table::offset::RESIDUAL_LIMIT_SLOPES;
    t[slopes..slopes + 2].fill(0);
    crane_core::encode::fix_crc(&mut t);
    t
}

fn main() {
    let nominal = PlantParams::default_lab();
    let crane =
        crane_sim::sim::cranes::build("lab", &nominal, &crane_motions::crane::Crane::umea_lab())
            .expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    let nothing = Vary::NONE;
    let variants: [(&str, Vary, bool); 6] = [
        ("noise only", nothing, false),
        ("start ±0.02", nothing, true),
        (
            "tip mass",
            Vary {
                payload: true,
                ..nothing
            },
            false,
        ),
        (
            "oil temperature",
            Vary {
                oil: true,
                ..nothing
            },
            false,
        ),
        (
            "transducer zeros",
            Vary {
                zeros: true,
                ..nothing
            },
            false,
        ),
        ("all drawn", Vary::ALL, true),
    ];
    println!(
        "lab crane, committed library, draws {FIRST_RUN} … {}: each run's largest d̄²",
        FIRST_RUN + RUNS - 1
    );
    println!("| motion | limit at the first points | varied | median | 90% | largest |");
    println!("|---|---|---|---|---|---|");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let table =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let limit = f64::from(
            crane_core::MotionTable::parse(&table)
                .expect("a library table")
                .header()
                .residual_limit_q8,
        ) / 256.0;
        let lifted = limit_lifted(&table);
        for (name, vary, start) in variants {
            let mut maxima: Vec<f64> = (FIRST_RUN..FIRST_RUN + RUNS)
                .into_par_iter()
                .map(|run| {
                    let mut d = draw(&crane, &envelope, vary, run);
                    if !start {
                        d.start = [0.0; 4];
                    }
                    replay_drawn(&lifted, &crane, &nominal, &d, &Scenario::NOMINAL)
                        .expect("a replay")
                        .ticks
                        .iter()
                        .map(|t| t.residual)
                        .fold(0.0, f64::max)
                })
                .collect();
            maxima.sort_by(f64::total_cmp);
            let at = |q: f64| maxima[((q * RUNS as f64) as usize).min(maxima.len() - 1)];
            println!(
                "| {motion} | {limit:.1} | {name} | {:.1} | {:.1} | {:.1} |",
                at(0.5),
                at(0.9),
                maxima[maxima.len() - 1]
            );
        }
    }
}
