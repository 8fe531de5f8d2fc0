//! How much of a weak valve the pressures show: the measurement behind the
//! weak valves the supervision stops late (core/FORMAT.md "Supervision: the
//! pressure residual", "What limits it").
//!
//! Each library motion on the lab crane with its committed table, at the
//! working day's held-out draws 50,000 … 50,099 (tip mass, oil, transducer
//! zeros, start within ±0.02: the `residual_limit` example's weak-valve
//! draws), the inner or the outer boom's spool following 70% or 85% of the
//! command from the start or from mid-motion. Every faulty run is played
//! next to its **healthy twin**: the same draw and the same sensor noise
//! without the fault, so that their difference is the fault's own effect:
//! - the fault's **share** of the tip's distance to the plan: the distance
//!   between the faulty run's tip and its twin's (the start offset's part
//!   is the twin's);
//! - its **signature** in the pressures: s = the faulty run's filtered ΔP
//!   less the twin's, per map actuator. The residual rule's prediction is
//!   the same for both (same x(0), same conditions) while the fault starts
//!   after the first running tick, so |U·s|² (U the window's whitening) is
//!   the fault's own part of d², set against the run's limit;
//! - the **estimate's share**: the estimate's fault part (faulty estimate −
//!   twin's) over the joint's true fault part (faulty q − twin's), on the
//!   faulty joint.
//!
//! Printed per case: how many of the 100 runs were stopped or finished
//! with the tip within 0.15 m; the fault's share at the stop (median,
//! largest); the median |U·s|²/limit at the largest tick before the share
//! reaches 0.10 m (the onset), and at the ticks it reaches 0.05 and 0.10 m
//! (the pose the fault has led to); the estimate's median share there.
//!
//! A weak valve is a flow fault: at a pose the chamber pressures hardly
//! depend on the spool's opening (orifice flow at the load's pressure), so
//! what the pressures show of it is the onset's transient (the booms
//! braking to the slower speed) and then only the pose it leads to; where
//! the pressures barely change with that pose, no rule reading them can
//! stop it early. Run from the repository root:
//! `cargo run --release -p crane-sim --example weak_valve_observability`.

use crane_core::{MotionTable, State};
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::{
    ReplayLog, Scenario, ValveFault, ValveFaultKind, DEFAULT_START_TICK,
};
use crane_sim::studies::working_day::{draw, replay_drawn, Vary};
use rayon::prelude::*;

/// The campaign's bound on the tip's distance to the plan \[m\].
const TIP_BOUND_M: f64 = 0.15;

/// The fault's shares of the tip distance the signature is read at \[m\]:
/// a third and two thirds of the bound.
const SHARES_M: [f64; 2] = [0.05, 0.10];

/// First working-day run of the draws (the `residual_limit` example's
/// weak-valve draws: no seed the bake or the healthy studies use).
const FIRST_RUN: u64 = 50_000;

/// Runs per case.
const RUNS: u64 = 100;

/// Word offset of the whitening U in a baker-layout residual model (G 3×3,
/// c, h, k, then U 3×3 row-major: core/src/residual.rs `d2_baker`).
const U_WORD: usize = 18;

/// What one faulty run and its twin show.
struct Pair {
    /// The faulty run's tip stayed within the bound while it ran.
    ok: bool,
    /// The fault's share of the tip distance on its last running tick \[m\].
    share_at_stop: f64,
    /// The largest |U·s|²/limit before the share reaches 0.10 m.
    onset: f64,
    /// |U·s|²/limit at the first tick of each of [`SHARES_M`] (NaN if the
    /// share never reaches it while both run).
    at_share: [f64; 2],
    /// The estimate's share of the faulty joint's fault part there.
    estimate_share: [f64; 2],
}

/// Distance between two points \[m\].
fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// |U·s|² of the fault signature `s` (Pa, map actuators 1–3) in the
/// residual model `model` (baker layout, U as round(U·2³²) per Pa).
fn whitened_sq(model: &[u8], s: [f64; 3]) -> f64 {
    let word = |k: usize| {
        let b = &model[4 * k..4 * k + 4];
        f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])) / 2f64.powi(32)
    };
    (0..3)
        .map(|r| {
            (0..3)
                .map(|c| word(U_WORD + 3 * r + c) * s[c])
                .sum::<f64>()
                .powi(2)
        })
        .sum()
}

/// The faulty run `faulty` against its twin `twin`, `joint` the faulty
/// valve's joint, from tick `from` (the fault's first).
fn compare(
    table: &MotionTable<'_>,
    faulty: &ReplayLog,
    twin: &ReplayLog,
    joint: usize,
    from: usize,
) -> Pair {
    let ok = !faulty
        .ticks
        .iter()
        .filter(|t| t.state == State::Running)
        .any(|t| t.tip_off_plan().is_some_and(|d| d >= TIP_BOUND_M));
    let mut pair = Pair {
        ok,
        share_at_stop: 0.0,
        onset: 0.0,
        at_share: [f64::NAN; 2],
        estimate_share: [f64::NAN; 2],
    };
    for (a, b) in faulty.ticks.iter().zip(&twin.ticks).skip(from) {
        if a.state != State::Running || b.state != State::Running {
            break;
        }
        let (Some(sample), Some(ea), Some(eb)) = (a.sample, a.estimate, b.estimate) else {
            continue;
        };
        let share = distance(&a.tip, &b.tip);
        pair.share_at_stop = share;
        let s = [1, 2, 3].map(|j| f64::from(a.filtered_dp[j] - b.filtered_dp[j]));
        let model = table.residual_bytes(table.window_index(sample));
        let ratio = whitened_sq(model, s) / a.residual_limit.max(f64::MIN_POSITIVE);
        if share < SHARES_M[1] {
            pair.onset = pair.onset.max(ratio);
        }
        for (k, &at) in SHARES_M.iter().enumerate() {
            if share >= at && pair.at_share[k].is_nan() {
                pair.at_share[k] = ratio;
                let truth = a.q[joint] - b.q[joint];
                pair.estimate_share[k] = (ea[joint] - eb[joint]) / truth;
            }
        }
    }
    pair
}

/// Median of the finite values of `v`, or NaN.
fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// A median as printed, with how many runs it is of.
fn cell(v: impl Iterator<Item = f64> + Clone) -> String {
    let n = v.clone().filter(|x| x.is_finite()).count();
    if n == 0 {
        "–".to_string()
    } else {
        format!("{:.2} ({n})", median(v))
    }
}

fn main() {
    let nominal = PlantParams::default_lab();
    let crane =
        crane_sim::sim::cranes::build("lab", &nominal, &crane_motions::crane::Crane::umea_lab())
            .expect("the lab crane");
    let envelope = crane.params.envelope.expect("the lab crane's envelope");
    println!("lab crane, committed library, draws {FIRST_RUN} … {}: each faulty run against its healthy twin (medians; in brackets the runs whose fault share reached the distance)", FIRST_RUN + RUNS - 1);
    println!("| motion | valve | follows | from | ok | fault's share at the stop: median / largest [m] | \\|U·s\\|²/limit: onset | at 0.05 m | at 0.10 m | estimate's share at 0.05 m | at 0.10 m |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let bytes =
            crane_sim::build::library::table(std::path::Path::new("motions/library"), motion)
                .expect("the committed library (run from the repository root)");
        let table = MotionTable::parse(&bytes).expect("a library table");
        let samples = table.header().sample_count as usize;
        for valve in [1usize, 2] {
            for gain in [0.7, 0.85] {
                for mid in [false, true] {
                    let from = DEFAULT_START_TICK + if mid { samples / 2 } else { 0 };
                    let fault = Scenario {
                        valve_faults: vec![ValveFault {
                            valve,
                            from_tick: from,
                            kind: ValveFaultKind::Weak { gain },
                        }],
                        ..Scenario::NOMINAL
                    };
                    let pairs: Vec<Pair> = (FIRST_RUN..FIRST_RUN + RUNS)
                        .into_par_iter()
                        .map(|run| {
                            let d = draw(&crane, &envelope, Vary::ALL, run);
                            let play = |s: &Scenario| {
                                replay_drawn(&bytes, &crane, &nominal, &d, s).expect("a replay")
                            };
                            compare(
                                &table,
                                &play(&fault),
                                &play(&Scenario::NOMINAL),
                                valve,
                                from,
                            )
                        })
                        .collect();
                    let shares = pairs.iter().map(|p| p.share_at_stop);
                    println!(
                        "| {motion} | q{} | {:.0}% | {} | {} | {:.3} / {:.3} | {} | {} | {} | {} | {} |",
                        valve + 1,
                        gain * 100.0,
                        if mid { "mid-motion" } else { "start" },
                        pairs.iter().filter(|p| p.ok).count(),
                        median(shares.clone()),
                        shares.fold(0.0, f64::max),
                        cell(pairs.iter().map(|p| p.onset)),
                        cell(pairs.iter().map(|p| p.at_share[0])),
                        cell(pairs.iter().map(|p| p.at_share[1])),
                        cell(pairs.iter().map(|p| p.estimate_share[0])),
                        cell(pairs.iter().map(|p| p.estimate_share[1])),
                    );
                }
            }
        }
    }
}
