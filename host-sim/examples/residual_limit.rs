//! What the pressure-residual rule's limit (core/FORMAT.md "Supervision:
//! the pressure residual") trades: healthy runs it stops against weak
//! valves it stops in time, on held-out runs across the crane's envelope.
//!
//! For every table of a library, played on its crane:
//! - **healthy**: the working day's draws (tip mass, oil temperature,
//!   transducer zeros, start within ±0.02; `crane-sim working-day`, runs
//!   0 … N−1, seeds the bake never used), how many the rule stopped, and
//!   each run's largest smoothed d² against its own limit (the table's
//!   limit at the conditions the run read at rest): the median, 99th and
//!   99.9th percentile and largest of their ratio;
//! - **weak valves**: the working day's draws 50,000 … 50,099 with the inner
//!   or the outer boom's spool following 70% or 85% of the command from the
//!   start or from mid-motion; a run is ok if the tip never passed 0.15 m
//!   from the plan while it ran. Counted with the table as it is and with
//!   the rule off (its limit 0: the other rules alone). The runs whose
//!   start offset alone puts the tip 0.15 m off (pile-to-bunk's long reach)
//!   are counted apart: no rule can make those ok.
//!
//! Run from the repository root:
//! `cargo run --release -p crane-sim --example residual_limit [CRANE LIBRARY HEALTHY_RUNS FIRST_RUN]`
//! (default: `lab motions/library 1000 0`, the healthy runs FIRST_RUN …
//! FIRST_RUN + HEALTHY_RUNS − 1 of the working day; a fleet crane with its own
//! library: `fleet:1 DIR`, DIR written by `crane-sim library --crane
//! fleet:1 --out DIR`).

use crane_core::{MotionTable, State};
use crane_sim::params::{Envelope, PlantParams};
use crane_sim::replays::replay::{
    ReplayLog, Scenario, Tick, ValveFault, ValveFaultKind, DEFAULT_START_TICK,
};
use crane_sim::sim::cranes::SimCrane;
use crane_sim::studies::working_day::{draw, replay_drawn, Draw, Vary};
use rayon::prelude::*;

/// The campaign's bound on the tip's distance to the plan \[m\].
const TIP_BOUND_M: f64 = 0.15;

/// First working-day run of the weak-valve draws: far from the healthy
/// runs' 0 … N−1, so the two sets share no seed.
const WEAK_FIRST_RUN: u64 = 50_000;

/// Runs per weak-valve case.
const WEAK_RUNS: u64 = 100;

/// `table` replayed on `crane` under `draw`'s conditions with `faults`.
fn play(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
    draw: &Draw,
    faults: Vec<ValveFault>,
) -> ReplayLog {
    let scenario = Scenario {
        valve_faults: faults,
        ..Scenario::NOMINAL
    };
    replay_drawn(table, crane, nominal, draw, &scenario).expect("a library table")
}

/// Whether the tip stayed within [`TIP_BOUND_M`] while `log` ran.
fn ok(log: &ReplayLog) -> bool {
    !log.ticks
        .iter()
        .filter(|t| t.state == State::Running)
        .any(|t| t.tip_off_plan().is_some_and(|d| d >= TIP_BOUND_M))
}

/// `q` quantile of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let crane_name = args.get(1).map_or("lab", String::as_str);
    let library = args.get(2).map_or("motions/library", String::as_str);
    let healthy_runs: u64 = args
        .get(3)
        .map_or(1000, |n| n.parse().expect("a run count"));
    let first_run: u64 = args.get(4).map_or(0, |n| n.parse().expect("a run index"));
    let nominal = PlantParams::default_lab();
    let crane = crane_sim::sim::cranes::build(
        crane_name,
        &nominal,
        &crane_motions::crane::Crane::umea_lab(),
    )
    .expect("a crane");
    let envelope: Envelope = crane.params.envelope.expect("a crane with an envelope");
    println!("crane {crane_name}, library {library}: {healthy_runs} healthy runs, {WEAK_RUNS} per weak valve case");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let table = crane_sim::build::library::table(std::path::Path::new(library), motion)
            .expect("a library table");
        let header = *MotionTable::parse(&table).expect("a table").header();
        let mut rule_off = table.clone();
        let at = crane_core::table::offset::RESIDUAL_LIMIT;
        rule_off[at..at + 2].fill(0);
        crane_core::encode::fix_crc(&mut rule_off);
        let healthy: Vec<(f64, bool)> = (first_run..first_run + healthy_runs)
            .into_par_iter()
            .map(|run| {
                let d = draw(&crane, &envelope, Vary::ALL, run);
                let log = play(&table, &crane, &nominal, &d, Vec::new());
                let ratio = log
                    .ticks
                    .iter()
                    .filter(|t| t.residual_limit > 0.0)
                    .map(|t| t.residual / t.residual_limit)
                    .fold(0.0, f64::max);
                (ratio, log.fault.as_deref() == Some("PressureResidual"))
            })
            .collect();
        let mut ratios: Vec<f64> = healthy.iter().map(|h| h.0).collect();
        ratios.sort_by(f64::total_cmp);
        let stopped = healthy.iter().filter(|h| h.1).count();
        println!(
            "{motion}: limit {:.1} at the first load and oil point, slopes {:+} / {:+} (1/128ths over the load / oil span); healthy largest d̄² over its run's limit: median {:.2}, 99% {:.2}, 99.9% {:.2}, largest {:.2}; {stopped} of {healthy_runs} stopped by the rule",
            f64::from(header.residual_limit_q8) / 256.0,
            header.residual_limit_slopes[0],
            header.residual_limit_slopes[1],
            quantile(&ratios, 0.5),
            quantile(&ratios, 0.99),
            quantile(&ratios, 0.999),
            ratios.last().copied().unwrap_or(0.0),
        );
        let samples = header.sample_count as usize;
        let (mut with_rule, mut without) = (0, 0);
        for valve in [1usize, 2] {
            for gain in [0.7, 0.85] {
                for mid in [false, true] {
                    let from_tick = DEFAULT_START_TICK + if mid { samples / 2 } else { 0 };
                    let fault = ValveFault {
                        valve,
                        from_tick,
                        kind: ValveFaultKind::Weak { gain },
                    };
                    let oks: Vec<(bool, bool, bool)> = (0..WEAK_RUNS)
                        .into_par_iter()
                        .map(|k| {
                            let d = draw(&crane, &envelope, Vary::ALL, WEAK_FIRST_RUN + k);
                            let log = play(&table, &crane, &nominal, &d, vec![fault]);
                            let off = play(&rule_off, &crane, &nominal, &d, vec![fault]);
                            let first = log.ticks.iter().find(|t| t.state == State::Running);
                            let starts_off = first
                                .and_then(Tick::tip_off_plan)
                                .is_some_and(|d| d >= TIP_BOUND_M);
                            (ok(&log), ok(&off), starts_off)
                        })
                        .collect();
                    let a = oks.iter().filter(|o| o.0).count();
                    let b = oks.iter().filter(|o| o.1).count();
                    let c = oks.iter().filter(|o| o.2).count();
                    println!(
                        "  valve q{} at {:.0}% from {}: ok {a} / {WEAK_RUNS} (rule off: {b}; starting 0.15 m off: {c})",
                        valve + 1,
                        gain * 100.0,
                        if mid { "mid-motion" } else { "the start" },
                    );
                    with_rule += a;
                    without += b;
                }
            }
        }
        println!(
            "  weak valves ok: {with_rule} / {} (rule off: {without})",
            8 * WEAK_RUNS
        );
    }
}
