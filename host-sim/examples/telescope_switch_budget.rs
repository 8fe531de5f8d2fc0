//! Where the telescope's estimate error comes from once its reference
//! switch measures it (core/FORMAT.md, "The telescope reference switch"):
//! 100 held-out runs per library motion on the lab crane, tip mass drawn
//! over 72 … 220 kg, starts within ±0.02 on every joint, the oil at the
//! crane's own temperature or drawn over 20 … 70 °C. It prints the share
//! of running ticks before the first edge (where the estimate is the
//! nominal, off by the start offset), the RMS error there and after it,
//! and how well the edge itself measures the offset (its error at the
//! edge): what a better edge measurement could still win and what it
//! cannot (the offset before the edge, the open-loop scatter after it
//! that the table's drift rows, "Oil points" step 4, do not hold).
//! Run from the repository root:
//! `cargo run --release -p crane-sim --example telescope_switch_budget`.

use crane_sim::replays::replay::{replay, Scenario};
use crane_sim::sim::conditions::Conditions;
use rand::{Rng, SeedableRng};

/// Runs per motion and oil setting.
const RUNS: u64 = 100;

/// Sums of squared q4 errors [m²] and tick counts, before and after the
/// first edge, and at the edge.
#[derive(Default)]
struct Budget {
    before: (f64, usize),
    after: (f64, usize),
    at_edge: (f64, usize),
    baseline: f64,
}

impl Budget {
    fn add(&mut self, log: &crane_sim::replays::replay::ReplayLog) {
        let mut edged = false;
        for t in &log.ticks {
            let (Some(e), Some(n)) = (t.estimate, t.q_nominal) else {
                continue;
            };
            let error = (e[3] - t.q[3]).powi(2);
            self.baseline += (n[3] - t.q[3]).powi(2);
            let observed = t.estimate_unobserved & 8 == 0;
            if observed && !edged {
                edged = true;
                self.at_edge.0 += error;
                self.at_edge.1 += 1;
            }
            let slot = if observed {
                &mut self.after
            } else {
                &mut self.before
            };
            slot.0 += error;
            slot.1 += 1;
        }
    }

    fn line(&self, motion: &str, oil: &str) -> String {
        let rms = |(sq, n): (f64, usize)| (sq / n.max(1) as f64).sqrt();
        let ticks = self.before.1 + self.after.1;
        format!(
            "| {motion} | {oil} | {:.4} ({:.4}) | {:.2} | {:.4} | {:.4} | {} of {RUNS} | {:.4} |",
            rms((self.before.0 + self.after.0, ticks)),
            rms((self.baseline, ticks)),
            self.before.1 as f64 / ticks.max(1) as f64,
            rms(self.before),
            rms(self.after),
            self.at_edge.1,
            rms(self.at_edge),
        )
    }
}

fn main() {
    let crane = crane_motions::crane::Crane::umea_lab();
    let nominal = crane_sim::params::PlantParams::default_lab();
    let lab = crane_sim::sim::cranes::build("lab", &nominal, &crane).expect("the lab crane");
    println!("| motion | oil | q4 RMS (nominal's) [m] | ticks before the first edge | RMS before | RMS after | runs with an edge | error at the edge |");
    println!("|---|---|---|---|---|---|---|---|");
    for motion in ["circle", "parabola", "parabola-trim", "pile-to-bunk"] {
        let path = format!("motions/library/{motion}.bin");
        let table = crane_sim::build::signing::read_table(std::path::Path::new(&path))
            .expect("a committed library table");
        for (oil, drawn) in [("the crane's own", false), ("20 … 70 °C", true)] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x7E1E_5C0B);
            let mut budget = Budget::default();
            for run in 0..RUNS {
                let payload_kg = rng.gen_range(72.0..=220.0);
                let oil_c = rng.gen_range(20.0..=70.0);
                let start: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-0.02..=0.02));
                let conditions = Conditions {
                    payload_kg: Some(payload_kg),
                    oil_temperature_c: drawn.then_some(oil_c),
                    ..Conditions::default()
                };
                let plant = lab
                    .under(&conditions, &nominal, "")
                    .expect("in range")
                    .plant;
                let mut sensors = lab.sensors(0x7E1E_0000 + run);
                let log = replay(&table, &plant, &mut sensors, start, &Scenario::NOMINAL)
                    .expect("a replay");
                budget.add(&log);
            }
            println!("{}", budget.line(motion, oil));
        }
    }
}
