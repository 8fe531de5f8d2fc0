//! What a move leaves in the chambers (`plant::REST_PRELOAD_RANGE_PA`):
//! each library motion played on the lab crane from 20 of the working
//! day's draws (tip mass, oil, zeros and start drawn; the chambers at
//! the 2 MPa a crane set down holds before it), and the pressure of every
//! cylinder's lower chamber (the side not holding the load) half a
//! second after the motion's end, the valves neutral: the level the next
//! start would see. Run from the repository root: `cargo run --release
//! -p crane-sim --example rest_preload`.

use crane_sim::params::PlantParams;
use crane_sim::replays::replay::Scenario;
use crane_sim::studies::working_day::{draw, replay_drawn, Vary};

/// Draws per motion.
const RUNS: u64 = 20;

fn main() {
    let nominal = PlantParams::default_lab();
    let crane =
        crane_sim::sim::cranes::build("lab", &nominal, &crane_motions::crane::Crane::umea_lab())
            .expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    let (mut lowest, mut highest) = (f64::INFINITY, 0.0f64);
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let table =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let (mut low, mut high) = (f64::INFINITY, 0.0f64);
        for run in 0..RUNS {
            let mut d = draw(&crane, &envelope, Vary::ALL, run);
            d.rest_preload_pa = crane_sim::sim::plant::REST_PRELOAD_PA;
            let log =
                replay_drawn(&table, &crane, &nominal, &d, &Scenario::NOMINAL).expect("a replay");
            // the last tick: the replay's tail after the end, valves neutral
            let Some(last) = log.ticks.last() else {
                continue;
            };
            // the cylinders (the slew's motor has no lower chamber)
            for j in 1..4 {
                let lower = last.pressures[2 * j].min(last.pressures[2 * j + 1]);
                low = low.min(lower);
                high = high.max(lower);
            }
        }
        println!(
            "{motion}: lower chambers after the end {:.2} … {:.2} MPa",
            low * 1e-6,
            high * 1e-6
        );
        lowest = lowest.min(low);
        highest = highest.max(high);
    }
    println!(
        "every motion: {:.2} … {:.2} MPa (a crane set down: {:.1} MPa)",
        lowest * 1e-6,
        highest * 1e-6,
        crane_sim::sim::plant::REST_PRELOAD_PA * 1e-6
    );
}
