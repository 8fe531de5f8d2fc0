//! What positioning the booms onto the table's start before it plays would
//! buy (a design study for the next step of the telescope's and the booms'
//! start, README "A working day in figures"; not in the product). The
//! working day's healthy draws 0 … 999 (every condition drawn, starts
//! within ±0.02 rad/m on every joint) and the residual-rule study's weak
//! valves (draws 50,000 … 50,099, the inner and the outer boom at 70% and
//! 85% of the command, from the start and from mid-motion), each played
//! twice on the committed library:
//!
//! - as the product plays them today, from the drawn start;
//! - from the start an ideal positioning move would leave: the booms (q2,
//!   q3) moved by the deviation the controller's rest estimate reads at
//!   the start (what the start check judges), so that what is left on
//!   them is the rest estimate's own error; the slew and the telescope as
//!   drawn (the pressures cannot place them at rest).
//!
//! Printed per motion: the tip's distance to the plan on the first running
//! tick and over the run, the healthy runs past 0.15 m, the rest
//! estimate's error on the booms, and the weak valves stopped or finished
//! within 0.15 m. Run from the repository root: `cargo run --release -p
//! crane-sim --example start_positioning_study`.

use crane_core::State;
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::{
    ReplayLog, Scenario, Tick, ValveFault, ValveFaultKind, DEFAULT_START_TICK,
};
use crane_sim::sim::cranes::SimCrane;
use crane_sim::studies::working_day::{draw, replay_drawn, Draw, Vary};
use rayon::prelude::*;

/// The product's bound on the tip's distance to the plan \[m\].
const TIP_BOUND_M: f64 = 0.15;
/// Healthy draws.
const HEALTHY_RUNS: u64 = 1000;
/// First weak-valve draw (the residual-limit study's) and draws per case.
const WEAK_FIRST_RUN: u64 = 50_000;
const WEAK_RUNS: u64 = 100;

/// One play's tip on its first running tick and its largest over the run
/// \[m\], and whether it finished.
struct Tip {
    start: f64,
    max: f64,
}

fn tip(log: &ReplayLog) -> Tip {
    let running = || log.ticks.iter().filter(|t| t.state == State::Running);
    Tip {
        start: running().next().and_then(Tick::tip_off_plan).unwrap_or(0.0),
        max: running().filter_map(Tick::tip_off_plan).fold(0.0, f64::max),
    }
}

/// One healthy draw played as drawn and with the booms positioned, and
/// the rest estimate's error on q2 and q3 [rad].
struct Healthy {
    as_drawn: Tip,
    positioned: Tip,
    rest_error: [f64; 2],
}

/// `draw` with its booms moved by what the rest estimate read on `log`'s
/// first running tick (the start check's estimate), and that estimate's
/// error on q2 and q3 [rad].
fn positioned(draw: &Draw, log: &ReplayLog) -> Option<(Draw, [f64; 2])> {
    let first = log.ticks.iter().find(|t| t.state == State::Running)?;
    let (estimate, nominal) = (first.estimate?, first.q_nominal?);
    let mut moved = *draw;
    let mut error = [0.0; 2];
    for (k, j) in [1usize, 2].into_iter().enumerate() {
        let read = estimate[j] - nominal[j];
        error[k] = read - draw.start[j];
        moved.start[j] = draw.start[j] - read;
    }
    Some((moved, error))
}

fn play(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
    d: &Draw,
    faults: Vec<ValveFault>,
) -> ReplayLog {
    let scenario = Scenario {
        valve_faults: faults,
        ..Scenario::NOMINAL
    };
    replay_drawn(table, crane, nominal, d, &scenario).expect("a library table")
}

fn main() {
    let nominal = PlantParams::default_lab();
    let crane =
        crane_sim::sim::cranes::build("lab", &nominal, &crane_motions::crane::Crane::umea_lab())
            .expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let table =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let healthy: Vec<Healthy> = (0..HEALTHY_RUNS)
            .into_par_iter()
            .filter_map(|run| {
                let d = draw(&crane, &envelope, Vary::ALL, run);
                let log = play(&table, &crane, &nominal, &d, Vec::new());
                let (moved, error) = positioned(&d, &log)?;
                let after = play(&table, &crane, &nominal, &moved, Vec::new());
                Some(Healthy {
                    as_drawn: tip(&log),
                    positioned: tip(&after),
                    rest_error: error,
                })
            })
            .collect();
        let largest = |f: &dyn Fn(&Healthy) -> f64| healthy.iter().map(f).fold(0.0, f64::max);
        let past =
            |f: &dyn Fn(&Healthy) -> f64| healthy.iter().filter(|h| f(h) >= TIP_BOUND_M).count();
        let rms = |k: usize| {
            (healthy.iter().map(|h| h.rest_error[k].powi(2)).sum::<f64>()
                / healthy.len().max(1) as f64)
                .sqrt()
        };
        println!(
            "{motion}: {} healthy runs started; as drawn: tip at the start up to {:.0} mm, over the run {:.0}, {} past 0.15 m; booms positioned: {:.0}, {:.0}, {}; rest estimate error q2 / q3 RMS {:.4} / {:.4}, largest {:.4} / {:.4} rad",
            healthy.len(),
            largest(&|h| h.as_drawn.start) * 1e3,
            largest(&|h| h.as_drawn.max) * 1e3,
            past(&|h| h.as_drawn.max),
            largest(&|h| h.positioned.start) * 1e3,
            largest(&|h| h.positioned.max) * 1e3,
            past(&|h| h.positioned.max),
            rms(0),
            rms(1),
            largest(&|h| h.rest_error[0].abs()),
            largest(&|h| h.rest_error[1].abs()),
        );
        let samples = crane_core::MotionTable::parse(&table)
            .expect("a table")
            .header()
            .sample_count as usize;
        let (mut as_drawn, mut after) = (0, 0);
        for valve in [1usize, 2] {
            for gain in [0.7, 0.85] {
                for mid in [false, true] {
                    let fault = ValveFault {
                        valve,
                        from_tick: DEFAULT_START_TICK + if mid { samples / 2 } else { 0 },
                        kind: ValveFaultKind::Weak { gain },
                    };
                    let oks: Vec<(bool, bool)> = (0..WEAK_RUNS)
                        .into_par_iter()
                        .filter_map(|k| {
                            let d = draw(&crane, &envelope, Vary::ALL, WEAK_FIRST_RUN + k);
                            let log = play(&table, &crane, &nominal, &d, vec![fault]);
                            let (moved, _) = positioned(&d, &log)?;
                            let moved_log = play(&table, &crane, &nominal, &moved, vec![fault]);
                            Some((
                                tip(&log).max < TIP_BOUND_M,
                                tip(&moved_log).max < TIP_BOUND_M,
                            ))
                        })
                        .collect();
                    as_drawn += oks.iter().filter(|o| o.0).count();
                    after += oks.iter().filter(|o| o.1).count();
                }
            }
        }
        println!(
            "  weak valves stopped or finished within 0.15 m: {as_drawn} of {} as drawn, {after} with the booms positioned",
            8 * WEAK_RUNS
        );
    }
}
