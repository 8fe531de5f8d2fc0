//! A working day on the crane the library was made for (`crane-sim
//! working-day`): every library motion replayed from held-out seeds with
//! the conditions of real logging work drawn across the crane's stated
//! envelope (its plant file's `[envelope]`): the tip mass uniform from the
//! empty grapple to the rated load, the oil temperature uniform over its
//! range, every transducer's zero shifted uniformly within the stated
//! spread, and the start within ±0.02 rad/m on every joint. Reported per
//! motion against the trivial baseline (the table's nominal positions as
//! the estimate) on the same runs: how many finish, are refused at start
//! or stopped once running, the tip's largest distance to the plan, the
//! pooled estimation RMS per joint and per payload decile, and the error of
//! the tip mass the controller estimated at rest.
//!
//! And the transducers' zeros one at a time: a 50 kPa shift on each channel
//! (both signs) at the crane's own conditions, with what the controller did.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crane_core::State;

use crate::error::SimError;
use crate::params::PlantParams;
use crate::replays::replay::{
    metrics, replay, seeded_start, Scenario, SensorFault, SensorFaultKind,
};
use crate::sim::conditions::Conditions;
use crate::sim::cranes::SimCrane;
use crate::studies::campaign::TOLERATED_TIP_M;
use crate::studies::estimation::accuracy;

/// Seed base of the working day's runs, apart from the bake's
/// calibration, validation and start-check seeds and from the demo's.
pub const WORKING_DAY_SEED: u64 = 0x0DA7_0000;

/// Start offsets of the working day [rad, m]: ±0.02 on every joint.
pub const START_OFFSET: f64 = 0.02;

/// Payload deciles the estimation is pooled in.
pub const DECILES: usize = 10;

/// Zero shift of the one-channel runs \[Pa\]: 50 kPa, the envelope's spread.
pub const ZERO_SHIFT_PA: f64 = 50e3;

/// Which conditions a working day varies (the others stay at the crane's
/// own: its plant file's tip mass, its oil's reference temperature, its
/// transducers' zeros).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Vary {
    /// The tip mass, over the envelope.
    pub payload: bool,
    /// The oil temperature, over the envelope.
    pub oil: bool,
    /// Every transducer's zero, within the envelope's spread.
    pub zeros: bool,
    /// The lower chambers' level the crane rests at before the start
    /// (`plant::REST_PRELOAD_RANGE_PA`: what the move before it left).
    pub preload: bool,
}

impl Vary {
    /// The conditions named in `list` (comma-separated: payload, oil,
    /// zeros, preload), or the first unknown name.
    pub fn parse(list: &str) -> Result<Vary, String> {
        let mut v = Vary::NONE;
        for c in list.split(',').map(str::trim) {
            match c {
                "payload" => v.payload = true,
                "oil" => v.oil = true,
                "zeros" => v.zeros = true,
                "preload" => v.preload = true,
                other => return Err(other.to_string()),
            }
        }
        Ok(v)
    }

    /// The conditions varied, comma-separated in the order payload, oil,
    /// zeros, preload ("none" for none): what [`Vary::parse`] reads.
    pub fn label(&self) -> String {
        let names: Vec<&str> = [
            (self.payload, "payload"),
            (self.oil, "oil"),
            (self.zeros, "zeros"),
            (self.preload, "preload"),
        ]
        .iter()
        .filter(|(on, _)| *on)
        .map(|(_, name)| *name)
        .collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(",")
        }
    }

    /// No condition.
    pub const NONE: Vary = Vary {
        payload: false,
        oil: false,
        zeros: false,
        preload: false,
    };

    /// Every condition.
    pub const ALL: Vary = Vary {
        payload: true,
        oil: true,
        zeros: true,
        preload: true,
    };
}

/// One run's conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Draw {
    /// Tip mass \[kg\].
    pub payload_kg: f64,
    /// Oil temperature [°C].
    pub oil_temperature_c: f64,
    /// Zero shift of each transducer \[Pa\].
    pub zero_shift_pa: [f64; 8],
    /// The lower chambers' pressure at rest before the start \[Pa\].
    pub rest_preload_pa: f64,
    /// Start offset [rad, m].
    pub start: [f64; 4],
    /// Sensor-noise seed.
    pub seed: u64,
}

/// The conditions of run `run` on `crane`, the ones `vary` names drawn
/// over its envelope (every draw is made, so a run's other conditions do
/// not change with what is varied).
pub fn draw(crane: &SimCrane, envelope: &crate::params::Envelope, vary: Vary, run: u64) -> Draw {
    let seed = WORKING_DAY_SEED.wrapping_add(run);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_DA7A);
    let [cold, hot] = envelope.oil_temperature_c;
    let spread = envelope.transducer_zero_spread_pa;
    let payload_kg = rng.gen_range(envelope.grapple_kg..=envelope.rated_payload_kg);
    let oil_temperature_c = rng.gen_range(cold..=hot);
    let zero_shift_pa: [f64; 8] = std::array::from_fn(|_| rng.gen_range(-spread..=spread));
    // (drawn last: the draws before it are those of the working days
    // before the preload was drawn)
    let [low, high] = crate::sim::plant::REST_PRELOAD_RANGE_PA;
    let rest_preload_pa = rng.gen_range(low..=high);
    Draw {
        payload_kg: if vary.payload {
            payload_kg
        } else {
            crane.params.payload_kg
        },
        oil_temperature_c: if vary.oil {
            oil_temperature_c
        } else {
            own_oil_temperature(crane)
        },
        zero_shift_pa: if vary.zeros { zero_shift_pa } else { [0.0; 8] },
        rest_preload_pa: if vary.preload {
            rest_preload_pa
        } else {
            crate::sim::plant::REST_PRELOAD_PA
        },
        start: seeded_start(seed, START_OFFSET),
        seed,
    }
}

/// The oil temperature the crane's plant file holds at [°C] (40 without an
/// `[oil]` section: the VG grades' reference).
fn own_oil_temperature(crane: &SimCrane) -> f64 {
    crane.params.oil.map_or(40.0, |o| o.reference_temperature_c)
}

/// What one run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    /// Its conditions.
    pub draw: Draw,
    /// Finished, refused at start (no running tick), or stopped running.
    pub state: &'static str,
    /// The fault's name, if stopped.
    pub fault: Option<String>,
    /// Largest tip distance to the plan \[m\].
    pub tip_max_m: f64,
    /// The tip's distance to the plan on the first running tick \[m\]
    /// (the start offset alone; 0 if the run never ran).
    pub tip_start_m: f64,
    /// Σ (estimate − true)² per joint over the running ticks (pooled as
    /// `estimation::accuracy` pools them).
    pub estimate_sq: [f64; 4],
    /// The baseline's sum of squares.
    pub baseline_sq: [f64; 4],
    /// Running ticks with an estimate.
    pub samples: usize,
    /// The tip mass the controller estimated at rest − the true one \[kg\].
    pub load_error_kg: f64,
}

/// The crane `crane` under `draw`'s tip mass and oil temperature, valves
/// sized on `nominal`, with its sensors' zeros shifted, plays `table` in
/// `scenario` from `draw`'s start: one working-day run's replay.
pub fn replay_drawn(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
    draw: &Draw,
    scenario: &Scenario,
) -> Result<crate::replays::replay::ReplayLog, SimError> {
    let conditions = Conditions {
        payload_kg: Some(draw.payload_kg),
        oil_temperature_c: Some(draw.oil_temperature_c),
        ..Conditions::default()
    };
    let plant = crane
        .under(&conditions, nominal, "")
        .map_err(|e| SimError::Invalid(format!("working day: {}: {}", e.field, e.reason)))?
        .plant;
    let mut sensors = crane.sensors(draw.seed);
    for (o, d) in sensors.offsets_pa.iter_mut().zip(draw.zero_shift_pa) {
        *o += d;
    }
    let scenario = Scenario {
        rest_preload_pa: Some(draw.rest_preload_pa),
        ..scenario.clone()
    };
    replay(table, &plant, &mut sensors, draw.start, &scenario)
}

/// [`replay_drawn`] with the sensor faults `faults`: one working-day run.
pub fn run_one(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
    draw: &Draw,
    faults: &[SensorFault],
) -> Result<RunOutcome, SimError> {
    let scenario = Scenario {
        sensor_faults: faults.to_vec(),
        ..Scenario::NOMINAL
    };
    let log = replay_drawn(table, crane, nominal, draw, &scenario)?;
    let m = metrics(&log);
    // this run's sums of squares, from the held-out study's pooling
    let a = accuracy(std::slice::from_ref(&log), &crane.plant.chain.crane.limits);
    let sum_of_squares = |rms: [f64; 4]| rms.map(|r| r * r * a.ticks as f64);
    let ran = log.ticks.iter().any(|t| t.state == State::Running);
    let state = match log.final_state {
        State::Finished => "finished",
        _ if !ran => "refused",
        _ => "stopped",
    };
    let at_start = log
        .ticks
        .get(Scenario::NOMINAL.start_at)
        .map_or(f64::NAN, |t| t.load.to_f64());
    Ok(RunOutcome {
        draw: *draw,
        state,
        fault: log.fault.clone(),
        tip_max_m: m.tip_max_m,
        tip_start_m: m.tip_start_m,
        estimate_sq: sum_of_squares(a.estimate_rms),
        baseline_sq: sum_of_squares(a.baseline_rms),
        samples: a.ticks,
        load_error_kg: at_start - draw.payload_kg,
    })
}

/// One motion's working day.
#[derive(Debug, Clone, Serialize)]
pub struct MotionDay {
    /// Table name.
    pub motion: String,
    /// Runs.
    pub runs: usize,
    /// Finished, refused at start, stopped running.
    pub finished: usize,
    /// Refused at start.
    pub refused: usize,
    /// Stopped once running.
    pub stopped: usize,
    /// The faults of the runs that did not finish, with their counts.
    pub faults: Vec<(String, usize)>,
    /// Largest tip distance to the plan of a finished run \[m\].
    pub tip_max_m: f64,
    /// Finished runs whose tip passed [`TOLERATED_TIP_M`] from the plan.
    pub past_bound: usize,
    /// The smallest and the largest tip distance at the start among them
    /// \[m\] (how much of the bound the start offset alone took).
    pub past_bound_start_m: [f64; 2],
    /// Pooled estimation RMS per joint over the finished runs.
    pub estimate_rms: [f64; 4],
    /// The baseline's.
    pub baseline_rms: [f64; 4],
    /// Per payload decile (lightest first): estimation RMS and baseline
    /// RMS per joint.
    pub deciles: Vec<([f64; 4], [f64; 4])>,
    /// RMS of the tip-mass estimate's error \[kg\], over every run.
    pub load_rms_kg: f64,
    /// Largest |error| \[kg\].
    pub load_max_kg: f64,
}

fn rms(sq: [f64; 4], n: usize) -> [f64; 4] {
    sq.map(|s| if n > 0 { (s / n as f64).sqrt() } else { 0.0 })
}

/// Summarizes one motion's runs (estimation pooled over the runs that
/// ran, finished or stopped late, so that a run cut short counts).
pub fn summarize(
    motion: &str,
    runs: &[RunOutcome],
    envelope: &crate::params::Envelope,
) -> MotionDay {
    let count = |s: &str| runs.iter().filter(|r| r.state == s).count();
    let mut faults: Vec<(String, usize)> = Vec::new();
    for r in runs.iter().filter(|r| r.state != "finished") {
        let f = r.fault.as_deref().unwrap_or("none");
        match faults.iter_mut().find(|(n, _)| n == f) {
            Some(e) => e.1 += 1,
            None => faults.push((f.to_string(), 1)),
        }
    }
    let pooled = |rs: &mut dyn Iterator<Item = &RunOutcome>| {
        let (mut e, mut b, mut n) = ([0.0; 4], [0.0; 4], 0);
        for r in rs {
            for j in 0..4 {
                e[j] += r.estimate_sq[j];
                b[j] += r.baseline_sq[j];
            }
            n += r.samples;
        }
        (rms(e, n), rms(b, n))
    };
    let (estimate_rms, baseline_rms) = pooled(&mut runs.iter());
    let span = (envelope.rated_payload_kg - envelope.grapple_kg).max(1e-9);
    let deciles = (0..DECILES)
        .map(|d| {
            pooled(&mut runs.iter().filter(|r| {
                let k =
                    ((r.draw.payload_kg - envelope.grapple_kg) / span * DECILES as f64) as usize;
                k.min(DECILES - 1) == d
            }))
        })
        .collect();
    let load: Vec<f64> = runs
        .iter()
        .map(|r| r.load_error_kg)
        .filter(|e| e.is_finite())
        .collect();
    let past: Vec<f64> = runs
        .iter()
        .filter(|r| r.state == "finished" && r.tip_max_m > TOLERATED_TIP_M)
        .map(|r| r.tip_start_m)
        .collect();
    MotionDay {
        motion: motion.to_string(),
        runs: runs.len(),
        finished: count("finished"),
        refused: count("refused"),
        stopped: count("stopped"),
        faults,
        tip_max_m: runs
            .iter()
            .filter(|r| r.state == "finished")
            .map(|r| r.tip_max_m)
            .fold(0.0, f64::max),
        past_bound: past.len(),
        past_bound_start_m: [
            past.iter().copied().fold(f64::INFINITY, f64::min),
            past.iter().copied().fold(0.0, f64::max),
        ],
        estimate_rms,
        baseline_rms,
        deciles,
        load_rms_kg: (load.iter().map(|e| e * e).sum::<f64>() / load.len().max(1) as f64).sqrt(),
        load_max_kg: load.iter().fold(0.0, |m, e| m.max(e.abs())),
    }
}

/// `runs` held-out runs of `table` on `crane` across its envelope.
pub fn working_day(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
    runs: usize,
    vary: Vary,
) -> Result<Vec<RunOutcome>, SimError> {
    let envelope = crane.params.envelope.ok_or_else(|| {
        SimError::Invalid(format!(
            "crane {}: its plant file states no [envelope] to draw a working day from",
            crane.label
        ))
    })?;
    let runs: Vec<_> = (0..runs as u64)
        .into_par_iter()
        .map(|run| {
            run_one(
                table,
                crane,
                nominal,
                &draw(crane, &envelope, vary, run),
                &[],
            )
        })
        .collect::<Vec<_>>();
    crate::error::in_order(runs)
}

/// A 50 kPa zero shift, both signs, on each channel in turn from key-on, at
/// the crane's own conditions and the nominal start: what each run did.
pub fn zero_shifts(
    table: &[u8],
    crane: &SimCrane,
    nominal: &PlantParams,
) -> Result<Vec<(usize, f64, RunOutcome)>, SimError> {
    let cases: Vec<(usize, f64)> = (0..8)
        .flat_map(|ch| [(ch, ZERO_SHIFT_PA), (ch, -ZERO_SHIFT_PA)])
        .collect();
    let runs: Vec<_> = cases
        .par_iter()
        .map(|&(channel, shift)| {
            let base = Draw {
                payload_kg: crane.params.payload_kg,
                oil_temperature_c: own_oil_temperature(crane),
                zero_shift_pa: [0.0; 8],
                rest_preload_pa: crate::sim::plant::REST_PRELOAD_PA,
                start: [0.0; 4],
                seed: WORKING_DAY_SEED ^ 0x2E50 ^ channel as u64,
            };
            let fault = SensorFault {
                channel,
                from_tick: 0,
                kind: SensorFaultKind::Offset { value_pa: shift },
            };
            Ok((
                channel,
                shift,
                run_one(table, crane, nominal, &base, &[fault])?,
            ))
        })
        .collect::<Vec<_>>();
    crate::error::in_order(runs)
}

/// The variants `crane-sim working-day --report` writes, in order: each
/// condition alone, the tip mass with the oil, all four.
pub const REPORT_VARIANTS: [Vary; 6] = [
    Vary {
        payload: true,
        ..Vary::NONE
    },
    Vary {
        oil: true,
        ..Vary::NONE
    },
    Vary {
        zeros: true,
        ..Vary::NONE
    },
    Vary {
        preload: true,
        ..Vary::NONE
    },
    Vary {
        payload: true,
        oil: true,
        ..Vary::NONE
    },
    Vary::ALL,
];

/// A working day's report on one crane: the library's tables (name,
/// bytes), the crane, the nominal model its valves are sized on, its
/// envelope, and the runs per motion.
pub struct Report<'a> {
    /// The tables, in the library's order.
    pub tables: &'a [(&'a str, Vec<u8>)],
    /// The crane played.
    pub crane: &'a SimCrane,
    /// The nominal plant file.
    pub nominal: &'a PlantParams,
    /// The crane's envelope, which the conditions are drawn over.
    pub envelope: &'a crate::params::Envelope,
    /// Runs per motion.
    pub runs: usize,
}

impl Report<'_> {
    /// One variant's section in markdown: what was drawn, a row per
    /// motion, and with `zero_shift_line` the 50 kPa zero shift on each
    /// channel.
    pub fn section(&self, vary: Vary, zero_shift_line: bool) -> Result<String, SimError> {
        use std::fmt::Write as _;
        let (crane, envelope, runs) = (self.crane, self.envelope, self.runs);
        let label = vary.label();
        let mut out = String::new();
        let _ = writeln!(out, "## Varied: {label}\n");
        let _ = writeln!(
            out,
            "working day on crane {}: {runs} held-out runs per motion, varying {label} (tip mass uniform {:.0} … {:.0} kg, oil {:.0} … {:.0} °C, transducer zeros ±{:.0} kPa, lower chambers at rest {:.2} … {:.2} MPa; the others the crane's own, the chambers {:.1} MPa), starts ±{} rad/m\n",
            crane.label,
            envelope.grapple_kg,
            envelope.rated_payload_kg,
            envelope.oil_temperature_c[0],
            envelope.oil_temperature_c[1],
            envelope.transducer_zero_spread_pa * 1e-3,
            crate::sim::plant::REST_PRELOAD_RANGE_PA[0] * 1e-6,
            crate::sim::plant::REST_PRELOAD_RANGE_PA[1] * 1e-6,
            crate::sim::plant::REST_PRELOAD_PA * 1e-6,
            START_OFFSET
        );
        let _ = writeln!(out, "| motion | finished | refused at start | stopped running (the faults of every run not finished) | tip max of finished [mm]; finished past 0.15 m (their tip at the start [mm]) | estimate RMS q2 / q3 / q4 (baseline) | worst decile estimate / baseline q2 / q3 / q4 | tip mass at rest: RMS / max error [kg] (% of rated) |");
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
        for (name, table) in self.tables {
            let outcomes = working_day(table, crane, self.nominal, runs, vary)?;
            let _ = writeln!(
                out,
                "{}",
                table_row(&summarize(name, &outcomes, envelope), envelope)
            );
        }
        if zero_shift_line {
            let _ = writeln!(out, "\n50 kPa zero shift on one channel from key-on (crane's own tip mass and oil, nominal start): channel ±: outcome\n");
            for (name, table) in self.tables {
                let cases = zero_shifts(table, crane, self.nominal)?;
                let line: Vec<String> = cases
                    .iter()
                    .map(|(ch, shift, o)| {
                        format!(
                            "{ch}{} {}",
                            if *shift > 0.0 { "+" } else { "−" },
                            o.fault.as_deref().unwrap_or(o.state)
                        )
                    })
                    .collect();
                let _ = writeln!(out, "- {name}: {}", line.join(", "));
            }
        }
        Ok(out)
    }
}

/// A motion's row of the working day's table.
fn table_row(d: &MotionDay, envelope: &crate::params::Envelope) -> String {
    let faults: Vec<String> = d.faults.iter().map(|(f, n)| format!("{n} {f}")).collect();
    let ratio = |j: usize| {
        d.deciles
            .iter()
            .map(|(e, b)| if b[j] > 0.0 { e[j] / b[j] } else { 0.0 })
            .fold(0.0, f64::max)
    };
    format!(
        "| {} | {} / {} | {} | {}{} | {:.0}; {} | {:.4} / {:.4} / {:.4} ({:.4} / {:.4} / {:.4}) | {:.2} / {:.2} / {:.2} | {:.1} / {:.1} ({:.1}%) |",
        d.motion,
        d.finished,
        d.runs,
        d.refused,
        d.stopped,
        if faults.is_empty() { String::new() } else { format!(" ({})", faults.join(", ")) },
        1e3 * d.tip_max_m,
        if d.past_bound == 0 {
            "0".to_string()
        } else {
            format!(
                "{} ({:.0} … {:.0})",
                d.past_bound,
                1e3 * d.past_bound_start_m[0],
                1e3 * d.past_bound_start_m[1]
            )
        },
        d.estimate_rms[1],
        d.estimate_rms[2],
        d.estimate_rms[3],
        d.baseline_rms[1],
        d.baseline_rms[2],
        d.baseline_rms[3],
        ratio(1),
        ratio(2),
        ratio(3),
        d.load_rms_kg,
        d.load_max_kg,
        100.0 * d.load_rms_kg / envelope.rated_payload_kg
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(state: &'static str, tip_max_m: f64, tip_start_m: f64) -> RunOutcome {
        RunOutcome {
            draw: Draw {
                payload_kg: 100.0,
                oil_temperature_c: 40.0,
                zero_shift_pa: [0.0; 8],
                rest_preload_pa: crate::sim::plant::REST_PRELOAD_PA,
                start: [0.0; 4],
                seed: 0,
            },
            state,
            fault: None,
            tip_max_m,
            tip_start_m,
            estimate_sq: [0.0; 4],
            baseline_sq: [0.0; 4],
            samples: 1,
            load_error_kg: 0.0,
        }
    }

    /// Only finished runs whose tip passed the bound are counted, with
    /// their start's tip distance: a stopped run past it is the
    /// supervision's (counted as stopped), one at the bound is within it.
    #[test]
    fn runs_past_the_tip_bound_are_counted_with_their_start() {
        let envelope = crate::params::Envelope {
            grapple_kg: 72.0,
            rated_payload_kg: 220.0,
            oil_temperature_c: [20.0, 70.0],
            transducer_zero_spread_pa: 50e3,
        };
        let runs = [
            outcome("finished", 0.16, 0.14),
            outcome("finished", 0.155, 0.152),
            outcome("finished", TOLERATED_TIP_M, 0.10),
            outcome("finished", 0.05, 0.04),
            outcome("stopped", 0.30, 0.02),
        ];
        let day = summarize("m", &runs, &envelope);
        assert_eq!(day.past_bound, 2);
        assert_eq!(day.past_bound_start_m, [0.14, 0.152]);
        assert_eq!(day.tip_max_m, 0.16);
        let row = table_row(&day, &envelope);
        assert!(row.contains("| 160; 2 (140 … 152) |"), "{row}");
        let none = summarize("m", &runs[3..4], &envelope);
        assert_eq!(none.past_bound, 0);
        assert!(table_row(&none, &envelope).contains("| 50; 0 |"));
    }
}
