//! How well the tables' estimators know where the crane is, judged as the
//! issue asks: on held-out open-loop replays (seeds the calibration never
//! used) from seeded ±0.02 rad/m starts, each figure next to the trivial
//! baseline of taking the table's nominal positions as the estimate, on the
//! lab crane the tables were calibrated on and on fleet cranes they were
//! not; plus the start estimate with the crane at rest 0.05 off on one
//! joint.

use crane_core::State;
use std::fmt::Write as _;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::SimError;
use crate::replays::replay::{replay, seeded_start, ReplayLog, Scenario};
use crate::sim::cranes::SimCrane;
use crate::studies::study::{Context, Report};

/// Seeds of the held-out runs: disjoint from the bake's calibration seeds
/// (`BakeSettings::calibration_seed` + 0 … runs).
pub const HELD_OUT_SEED: u64 = 0x4E1D_0000;
/// Held-out runs per motion and crane.
pub const HELD_OUT_RUNS: usize = 20;
/// Largest start offset of a held-out run [rad, m].
pub const HELD_OUT_OFFSET: f64 = 0.02;

/// Estimation error against the nominal-positions baseline, pooled over
/// the running ticks of several replays.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Accuracy {
    /// Replays.
    pub runs: usize,
    /// Replays that finished.
    pub finished: usize,
    /// Replays whose start the controller refused (`StartOutOfTolerance`).
    pub refused: usize,
    /// Largest |estimate − true| at rest on the last armed tick before
    /// start (what the start check judges), per joint.
    pub rest_max: [f64; 4],
    /// Running ticks pooled.
    pub ticks: usize,
    /// RMS of estimate − true per joint [rad, m].
    pub estimate_rms: [f64; 4],
    /// Largest |estimate − true|.
    pub estimate_max: [f64; 4],
    /// RMS of nominal − true (the baseline).
    pub baseline_rms: [f64; 4],
    /// Largest |nominal − true|.
    pub baseline_max: [f64; 4],
    /// Fraction of ticks with the estimate clamped to the fitted domain.
    pub out_of_domain: [f64; 4],
    /// Largest |estimate − true| over the runs whose joints all stayed
    /// inside their limits (at an end stop the pressures measure the stop,
    /// and the motion after it is one no calibration run made).
    pub estimate_max_clear_runs: [f64; 4],
    /// Runs in which a joint went past its limit.
    pub runs_past_limits: usize,
}

/// Pools the running ticks of `logs` of a crane with joint `limits`.
pub fn accuracy(logs: &[ReplayLog], limits: &crane_motions::crane::JointLimits) -> Accuracy {
    let mut a = Accuracy {
        runs: logs.len(),
        ..Accuracy::default()
    };
    let (mut e_sq, mut b_sq) = ([0.0; 4], [0.0; 4]);
    for log in logs {
        a.finished += usize::from(log.final_state == State::Finished);
        a.refused += usize::from(log.fault.as_deref() == Some("StartOutOfTolerance"));
        let clear = log
            .ticks
            .iter()
            .filter(|t| t.sample.is_some())
            .all(|t| (0..4).all(|j| t.q[j] >= limits.q_min[j] && t.q[j] <= limits.q_max[j]));
        a.runs_past_limits += usize::from(!clear);
        if let Some(t) = log.ticks.get(Scenario::NOMINAL.start_at.saturating_sub(1)) {
            if let Some(est) = t.output.status.estimate {
                for j in 0..4 {
                    a.rest_max[j] = a.rest_max[j].max((est.joints[j].to_f64() - t.q[j]).abs());
                }
            }
        }
        for t in &log.ticks {
            let (Some(est), Some(qn)) = (t.estimate, t.q_nominal) else {
                continue;
            };
            a.ticks += 1;
            for j in 0..4 {
                if clear {
                    a.estimate_max_clear_runs[j] =
                        a.estimate_max_clear_runs[j].max((est[j] - t.q[j]).abs());
                }
                let e = est[j] - t.q[j];
                let b = qn[j] - t.q[j];
                e_sq[j] += e * e;
                b_sq[j] += b * b;
                a.estimate_max[j] = a.estimate_max[j].max(e.abs());
                a.baseline_max[j] = a.baseline_max[j].max(b.abs());
                if t.estimate_out_of_domain & (1 << j) != 0 {
                    a.out_of_domain[j] += 1.0;
                }
            }
        }
    }
    if a.ticks > 0 {
        let n = a.ticks as f64;
        a.estimate_rms = e_sq.map(|v| (v / n).sqrt());
        a.baseline_rms = b_sq.map(|v| (v / n).sqrt());
        a.out_of_domain = a.out_of_domain.map(|v| v / n);
    }
    a
}

/// `runs` held-out replays of `table` on `crane` from seeded starts offset
/// uniformly by up to ±`offset` on every joint.
pub fn held_out(
    table: &[u8],
    crane: &SimCrane,
    runs: usize,
    offset: f64,
) -> Result<Accuracy, SimError> {
    let logs: Vec<Result<ReplayLog, SimError>> = (0..runs)
        .into_par_iter()
        .map(|run| {
            let seed = HELD_OUT_SEED + run as u64;
            let start = seeded_start(seed, offset);
            let mut sensors = crane.sensors(seed);
            replay(table, &crane.plant, &mut sensors, start, &Scenario::NOMINAL)
        })
        .collect();
    Ok(accuracy(
        &crate::error::in_order(logs)?,
        &crane.plant.chain.crane.limits,
    ))
}

/// The start estimate: the crane at rest at the table's initial
/// configuration plus `offset` on joint `joint`; returns |estimate − true|
/// of every joint on the last armed tick before start (the estimate the
/// start check judges).
pub fn start_error(
    table: &[u8],
    crane: &SimCrane,
    joint: usize,
    offset: f64,
) -> Result<[f64; 4], SimError> {
    let mut start = [0.0; 4];
    start[joint] = offset;
    // the replay ends before the start: only the crane at rest is needed
    let scenario = Scenario {
        end_at: Some(Scenario::NOMINAL.start_at),
        ..Scenario::NOMINAL
    };
    let mut sensors = crane.sensors(HELD_OUT_SEED ^ 0x57A7);
    let log = replay(table, &crane.plant, &mut sensors, start, &scenario)?;
    let tick = log
        .ticks
        .get(scenario.start_at.saturating_sub(1))
        .ok_or_else(|| SimError::Invalid("start-estimate replay ended early".into()))?;
    let est = tick
        .output
        .status
        .estimate
        .ok_or_else(|| SimError::Invalid("no estimate at rest".into()))?;
    Ok(std::array::from_fn(|j| {
        (est.joints[j].to_f64() - tick.q[j]).abs()
    }))
}

fn row(md: &mut String, motion: &str, crane: &str, a: &Accuracy) {
    let cell = |j: usize| {
        format!(
            "{:.4} / {:.4} ({:.4} / {:.4})",
            a.estimate_rms[j], a.estimate_max[j], a.baseline_rms[j], a.baseline_max[j]
        )
    };
    let moving = |j: usize| {
        if a.ticks == 0 {
            "no run started".to_string()
        } else {
            cell(j)
        }
    };
    let _ = writeln!(
        md,
        "| {motion} | {crane} | {} / {} / {} | {:.4} / {:.4} / {:.4} | {} | {} | {} | {:.0}% / {:.0}% / {:.0}% |",
        a.finished,
        a.refused,
        a.runs,
        a.rest_max[1],
        a.rest_max[2],
        a.rest_max[3],
        moving(1),
        moving(2),
        moving(3),
        100.0 * a.out_of_domain[1],
        100.0 * a.out_of_domain[2],
        100.0 * a.out_of_domain[3]
    );
}

/// The estimation section of the demo: held-out accuracy of every library
/// motion (pressure map) and of `parabola-bezier` (the paper's estimator)
/// on the lab crane and the fleet, and the start estimate.
pub fn report(ctx: &Context) -> Result<Report, SimError> {
    let mut md = format!(
        "## Estimation on held-out runs (Figs. 5, 8, in the paper's protocol)\n\n{HELD_OUT_RUNS} open-loop replays per motion and crane from seeded starts offset uniformly by up to ±{HELD_OUT_OFFSET} rad/m on every joint; none of them was used in the calibration (seeds {HELD_OUT_SEED:#x}+). Each cell: estimate RMS / max (nominal-positions baseline RMS / max), rad for q2 and q3, m for q4, pooled over every running tick. The slew (q1) is not observed: its estimate is the nominal position, flagged as such. Nor do the pressures of a table of several load points place the telescope (q4; core/FORMAT.md, \"Load points\": at rest its extension and a few kilograms look alike): its reference switch does (core/FORMAT.md, \"The telescope reference switch\"), its estimate the nominal position until the switch's first edge and the nominal plus the offset the edge measured after it. Target on the lab crane: RMS ≤ 0.005, max ≤ 0.02, RMS at most half the baseline's. The fleet cranes were not calibrated: no target, honest figures; a fleet crane's payload and transducer offsets change its static pressures, which the rest map reads as a pose offset, so the start check refuses many of its starts (column: finished / refused at start / runs; rest max: |estimate − true| at rest before start).\n\n| motion (estimator) | crane | finished / refused / runs | rest max q2 / q3 / q4 | q2 | q3 | q4 | clamped q2 / q3 / q4 |\n|---|---|---|---|---|---|---|---|\n"
    );
    let mut lines = Vec::new();
    let mut within = Vec::new();
    for (motion, label) in [
        ("circle", "circle (pressure map)"),
        ("parabola", "parabola (pressure map)"),
        ("parabola-trim", "parabola-trim (pressure map, trim)"),
        ("pile-to-bunk", "pile-to-bunk (pressure map)"),
        ("parabola-bezier", "parabola (paper's Bezier)"),
    ] {
        let table = ctx.table(motion)?;
        let lab = held_out(&table, &ctx.lab, HELD_OUT_RUNS, HELD_OUT_OFFSET)?;
        row(&mut md, label, "lab", &lab);
        within.push(format!(
            "| {label} | {} of {} | {:.4} / {:.4} / {:.4} |",
            lab.runs_past_limits,
            lab.runs,
            lab.estimate_max_clear_runs[1],
            lab.estimate_max_clear_runs[2],
            lab.estimate_max_clear_runs[3]
        ));
        lines.push(format!(
            "estimation {label}, {HELD_OUT_RUNS} held-out lab runs: RMS q2 {:.4} q3 {:.4} q4 {:.4} (nominal positions {:.4} / {:.4} / {:.4}); max {:.4} / {:.4} / {:.4}",
            lab.estimate_rms[1], lab.estimate_rms[2], lab.estimate_rms[3],
            lab.baseline_rms[1], lab.baseline_rms[2], lab.baseline_rms[3],
            lab.estimate_max[1], lab.estimate_max[2], lab.estimate_max[3]
        ));
        for f in &ctx.fleet {
            let a = held_out(&table, f, HELD_OUT_RUNS, HELD_OUT_OFFSET)?;
            row(&mut md, label, &f.label, &a);
        }
    }
    let _ = writeln!(
        md,
        "\nA run in which a joint drifts past its limit toward the end stop (0.01 rad/m further) has its pressures measure the stop's force, and the motion after it is one no calibration run made. How many held-out runs did, and the maximum over the others:\n\n| motion (estimator) | runs with a joint past its limit | max q2 / q3 / q4 over the other runs |\n|---|---|---|\n{}",
        within.join("\n")
    );
    let _ = writeln!(
        md,
        "\nStart estimate (crane at rest at the table's initial configuration plus 0.05 on one joint; |estimate − true| on the last armed tick, target ≤ 0.01):\n\n| motion | offset on | q2 | q3 | q4 |\n|---|---|---|---|---|"
    );
    for (motion, _, _) in crate::build::library::LIBRARY {
        let table = ctx.table(motion)?;
        for j in 1..4 {
            let e = start_error(&table, &ctx.lab, j, 0.05)?;
            let _ = writeln!(
                md,
                "| {motion} | q{} | {:.4} | {:.4} | {:.4} |",
                j + 1,
                e[1],
                e[2],
                e[3]
            );
            lines.push(format!(
                "start estimate {motion}, q{} +0.05: error q2 {:.4} q3 {:.4} q4 {:.4}",
                j + 1,
                e[1],
                e[2],
                e[3]
            ));
        }
    }
    md.push('\n');
    Ok(Report {
        markdown: md,
        lines,
    })
}
