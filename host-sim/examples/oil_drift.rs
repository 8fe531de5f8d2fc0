//! What the booms' oil drift rows do for the estimate (core/FORMAT.md "Oil
//! points", step 4). For each library motion at 146 kg, at 20, 30, 55 and
//! 70 °C against the 40 °C reference, 24 held-out runs from the working
//! day's starts (zeros not shifted): the booms' estimate error, its mean
//! over the runs at each tick (the bias, RMS over the motion), the booms'
//! mean departure from their reference-temperature motion (what the
//! drift rows stand for), and the same with the table's drift rows zeroed
//! (the table before format version 12, whose estimate was biased by
//! about minus that departure). Run from the repository root:
//! `cargo run --release -p crane-sim --example oil_drift`.

use crane_core::State;
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::Scenario;
use crane_sim::studies::working_day::{draw, replay_drawn, Vary};

/// Runs per temperature.
const RUNS: u64 = 24;
/// The tip mass [kg]: the lab envelope's middle.
const TIP_MASS_KG: f64 = 146.0;
/// The oil's reference temperature and the others tried [°C].
const REFERENCE_C: f64 = 40.0;
const OTHERS_C: [f64; 4] = [20.0, 30.0, 55.0, 70.0];
/// Working-day draws from this one on (none of the bake's seeds).
const FIRST_DRAW: u64 = 5000;

/// Per running tick, summed over the runs: estimate − true and true −
/// nominal of q2 and q3, and the runs that reached it.
#[derive(Default)]
struct Sums {
    error: Vec<[f64; 2]>,
    deviation: Vec<[f64; 2]>,
    squared: [f64; 2],
    runs: Vec<f64>,
    ticks: f64,
}

impl Sums {
    fn mean(v: &[[f64; 2]], n: &[f64], j: usize) -> Vec<f64> {
        v.iter().zip(n).map(|(s, k)| s[j] / k).collect()
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn main() {
    let nominal = PlantParams::default_lab();
    let kinematics = crane_motions::crane::Crane::umea_lab();
    let crane = crane_sim::sim::cranes::build("lab", &nominal, &kinematics).expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let bytes =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let zeroed = without_drift(&bytes);
        let play = |table: &[u8], oil: f64| {
            let mut s = Sums::default();
            for run in 0..RUNS {
                let mut d = draw(&crane, &envelope, Vary::ALL, FIRST_DRAW + run);
                d.payload_kg = TIP_MASS_KG;
                d.oil_temperature_c = oil;
                d.zero_shift_pa = [0.0; 8];
                let log = replay_drawn(table, &crane, &nominal, &d, &Scenario::NOMINAL)
                    .expect("a replay");
                let running = log.ticks.iter().filter(|t| t.state == State::Running);
                for (i, t) in running.enumerate() {
                    let (Some(e), Some(n)) = (t.estimate, t.q_nominal) else {
                        continue;
                    };
                    if s.error.len() <= i {
                        s.error.push([0.0; 2]);
                        s.deviation.push([0.0; 2]);
                        s.runs.push(0.0);
                    }
                    for j in 0..2 {
                        s.error[i][j] += e[j + 1] - t.q[j + 1];
                        s.deviation[i][j] += t.q[j + 1] - n[j + 1];
                        s.squared[j] += (e[j + 1] - t.q[j + 1]).powi(2);
                    }
                    s.runs[i] += 1.0;
                    s.ticks += 1.0;
                }
            }
            s
        };
        let reference = play(&bytes, REFERENCE_C);
        println!("{motion}, {TIP_MASS_KG} kg, {RUNS} runs a temperature, q2 / q3 [rad]:");
        for oil in OTHERS_C {
            let with = play(&bytes, oil);
            let without = play(&zeroed, oil);
            let cells: Vec<String> = (0..2)
                .map(|j| {
                    let departure: Vec<f64> = Sums::mean(&with.deviation, &with.runs, j)
                        .iter()
                        .zip(Sums::mean(&reference.deviation, &reference.runs, j))
                        .map(|(a, r)| a - r)
                        .collect();
                    format!(
                        "estimate RMS {:.4} (drift zeroed {:.4}), bias {:.4} ({:.4}), departure from {REFERENCE_C} °C {:.4}",
                        (with.squared[j] / with.ticks).sqrt(),
                        (without.squared[j] / without.ticks).sqrt(),
                        rms(&Sums::mean(&with.error, &with.runs, j)),
                        rms(&Sums::mean(&without.error, &without.runs, j)),
                        rms(&departure),
                    )
                })
                .collect();
            println!("  {oil} °C: q2 {}; q3 {}", cells[0], cells[1]);
        }
    }
}

/// `bytes` (a table, its signature already checked and dropped by
/// `library::table`) with its oil drift rows' booms zeroed, the CRC fixed.
fn without_drift(bytes: &[u8]) -> Vec<u8> {
    let table = crane_core::MotionTable::parse(bytes).expect("a library table");
    let h = table.header();
    let rows = ((h.sample_count - 1) / u32::from(h.nominal_stride) + 1) as usize;
    let oil_rows = crane_core::table::oil_row_count(rows, usize::from(h.oil.row_stride));
    let residual = table.residual_bytes(0).len() * usize::from(h.estimator_count);
    let len = bytes.len();
    let mut zeroed = bytes.to_vec();
    // the drift rows come last before the residual models and the CRC
    let end = len - 4 - residual;
    let start = end - usize::from(h.oil.count) * 6 * oil_rows;
    for row in zeroed[start..end].chunks_mut(6) {
        row[..4].fill(0);
    }
    crane_core::encode::fix_crc(&mut zeroed);
    zeroed
}
