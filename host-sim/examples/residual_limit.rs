//! What the pressure-residual rule's limit (core/FORMAT.md "Supervision:
//! the pressure residual") trades: healthy runs it would stop against weak
//! valves it stops in time, on held-out runs across the crane's envelope.
//!
//! For every table of a library, played on its crane:
//! - **healthy**: the working day's draws (tip mass, oil temperature,
//!   transducer zeros, start within ±0.02; `crane-sim working-day`, runs
//!   0 … N−1, seeds the bake never used), each run's largest smoothed d²
//!   with the rule never firing (its limit raised to the format's largest),
//!   its median, 99th and 99.9th percentile and largest against the
//!   table's limit, and how many runs pass the limit;
//! - **weak valves**: the working day's draws 50,000 … 50,099 with the inner
//!   or the outer boom's spool following 70% or 85% of the command from the
//!   start or from mid-motion; a run is ok if the tip never passed 0.15 m
//!   from the plan while it ran. Counted at the table's limit and with the
//!   rule off (the other rules alone), from one replay each: until the rule
//!   fires, the run is the same whatever its limit. The runs whose start
//!   offset alone puts the tip 0.15 m off (pile-to-bunk's long reach) are
//!   counted apart: no rule can make those ok.
//!
//! Run from the repository root:
//! `cargo run --release -p crane-sim --example residual_limit [CRANE LIBRARY HEALTHY_RUNS]`
//! (default: `lab motions/library 1000`; a fleet crane with its own
//! library: `fleet:1 DIR`, DIR written by `crane-sim library --crane
//! fleet:1 --out DIR`).

use crane_core::{MotionTable, State};
use crane_sim::params::{Envelope, PlantParams};
use crane_sim::replays::replay::{
    replay, ReplayLog, Scenario, ValveFault, ValveFaultKind, DEFAULT_START_TICK,
};
use crane_sim::sim::conditions::Conditions;
use crane_sim::sim::cranes::SimCrane;
use crane_sim::studies::working_day::{draw, Draw, Vary};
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
    let conditions = Conditions {
        payload_kg: Some(draw.payload_kg),
        oil_temperature_c: Some(draw.oil_temperature_c),
        ..Conditions::default()
    };
    let plant = crane
        .under(&conditions, nominal, "")
        .expect("the envelope's conditions")
        .plant;
    let mut sensors = crane.sensors(draw.seed);
    for (o, z) in sensors.offsets_pa.iter_mut().zip(draw.zero_shift_pa) {
        *o += z;
    }
    let scenario = Scenario {
        valve_faults: faults,
        ..Scenario::NOMINAL
    };
    replay(table, &plant, &mut sensors, draw.start, &scenario).expect("a library table")
}

/// The tip's distance to the plan at `t` \[m\], if it has a plan.
fn tip_off(t: &crane_sim::replays::replay::Tick) -> Option<f64> {
    let n = t.tip_nominal?;
    Some(
        (0..3)
            .map(|i| (t.tip[i] - n[i]).powi(2))
            .sum::<f64>()
            .sqrt(),
    )
}

/// Whether the tip stayed within [`TIP_BOUND_M`] while `log` ran, the run
/// stopped at the first tick whose d̄² passes `limit`.
fn ok_at(log: &ReplayLog, limit: f64) -> bool {
    for t in log.ticks.iter().filter(|t| t.state == State::Running) {
        if t.residual > limit {
            return true;
        }
        if tip_off(t).is_some_and(|d| d >= TIP_BOUND_M) {
            return false;
        }
    }
    true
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
        let mut table = crane_sim::build::library::table(std::path::Path::new(library), motion)
            .expect("a library table");
        let limit = f64::from(
            MotionTable::parse(&table)
                .expect("a table")
                .header()
                .residual_limit_q8,
        ) / 256.0;
        let at = crane_core::table::offset::RESIDUAL_LIMIT;
        table[at..at + 2].copy_from_slice(&u16::MAX.to_le_bytes());
        crane_core::encode::fix_crc(&mut table);
        let mut maxima: Vec<f64> = (0..healthy_runs)
            .into_par_iter()
            .map(|run| {
                let d = draw(&crane, &envelope, Vary::ALL, run);
                let log = play(&table, &crane, &nominal, &d, Vec::new());
                log.ticks.iter().map(|t| t.residual).fold(0.0, f64::max)
            })
            .collect();
        maxima.sort_by(f64::total_cmp);
        let over = maxima.iter().filter(|&&m| m > limit).count();
        println!(
            "{motion}: limit {limit:.1}; healthy largest d̄² median {:.1}, 99% {:.1}, 99.9% {:.1}, largest {:.1}; {over} of {healthy_runs} above the limit",
            quantile(&maxima, 0.5),
            quantile(&maxima, 0.99),
            quantile(&maxima, 0.999),
            maxima.last().copied().unwrap_or(0.0),
        );
        let samples = MotionTable::parse(&table)
            .expect("a table")
            .header()
            .sample_count as usize;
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
                            let first = log.ticks.iter().find(|t| t.state == State::Running);
                            let starts_off =
                                first.and_then(tip_off).is_some_and(|d| d >= TIP_BOUND_M);
                            (ok_at(&log, limit), ok_at(&log, f64::INFINITY), starts_off)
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
