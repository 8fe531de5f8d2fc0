//! How far a healthy start puts the tip from the plan before the crane
//! moves, and what a start check in tip space would refuse to keep it
//! within the product's 0.15 m (README "A working day in figures").
//!
//! For each library motion, the working day's draws 0 … 999 (`crane-sim
//! working-day`: starts uniform within ±0.02 rad/m on every joint) put
//! through the crane's kinematics at the table's start configuration: the
//! tip's distance to the planned start, the part the booms and the
//! telescope give (q2–q4 offset, the slew at its planned angle: what the
//! pressures can see at rest) and the slew's part (which they cannot).
//! Then, for a tip-space start tolerance on the boom part, how many of the
//! 1,000 starts it would refuse and the largest whole offset it would
//! still accept. Run from the repository root:
//! `cargo run --release -p crane-sim --example start_tip_split`.

use crane_sim::params::PlantParams;
use crane_sim::studies::working_day::{draw, Vary};

/// Runs drawn: the working day's first 1,000.
const RUNS: u64 = 1000;

/// Tip-space tolerances on the boom part tried \[m\].
const TOLERANCES_M: [f64; 5] = [0.08, 0.09, 0.10, 0.11, 0.12];

fn main() {
    let nominal = PlantParams::default_lab();
    let kinematics = crane_motions::crane::Crane::umea_lab();
    let crane = crane_sim::sim::cranes::build("lab", &nominal, &kinematics).expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let bytes =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let table = crane_core::MotionTable::parse(&bytes).expect("a library table");
        let q0: [f64; 4] = table.header().initial.map(|p| p.to_f64());
        let tip = |q: [f64; 4]| kinematics.forward(&q);
        let planned = tip(q0);
        // (whole offset, boom part, slew part) of each start [m]
        let mut starts: Vec<(f64, f64, f64)> = (0..RUNS)
            .map(|run| {
                let offset = draw(&crane, &envelope, Vary::ALL, run).start;
                let with = |joints: &[usize]| {
                    let q: [f64; 4] = std::array::from_fn(|j| {
                        q0[j] + if joints.contains(&j) { offset[j] } else { 0.0 }
                    });
                    (tip(q) - planned).norm()
                };
                (with(&[0, 1, 2, 3]), with(&[1, 2, 3]), with(&[0]))
            })
            .collect();
        starts.sort_by(|a, b| b.0.total_cmp(&a.0));
        let reach = planned[0].hypot(planned[1]);
        let past = starts.iter().filter(|s| s.0 >= 0.15).count();
        println!(
            "{motion}: horizontal reach {reach:.2} m at the start; tip offset of the start up to {:.3} m (booms {:.3}, slew {:.3} m); {past} of {RUNS} starts 0.15 m off or more",
            starts[0].0,
            starts.iter().map(|s| s.1).fold(0.0, f64::max),
            starts.iter().map(|s| s.2).fold(0.0, f64::max),
        );
        for tolerance in TOLERANCES_M {
            let refused = starts.iter().filter(|s| s.1 > tolerance).count();
            let accepted_max = starts
                .iter()
                .filter(|s| s.1 <= tolerance)
                .map(|s| s.0)
                .fold(0.0, f64::max);
            println!(
                "  booms' part at most {tolerance:.2} m: {refused} of {RUNS} refused, accepted starts up to {accepted_max:.3} m off"
            );
        }
    }
}
