//! The fault campaign (`crane-sim campaign`): every library motion replayed
//! open loop on the lab crane under a matrix of faults and operator actions,
//! with what the controller did about each.
//!
//! The matrix, per motion:
//! - every pressure channel × open wire, short, stuck, drift 1 MPa/s, spike
//!   5 MPa, from 10%, 40% and 75% of the motion;
//! - every valve dead and stuck at +0.3, from the start and from mid-motion;
//! - a start offset of 0.01, 0.05 and 0.1 on each joint (the slew's through
//!   the slew reference switch: it is not observable from pressure at
//!   rest);
//! - the slew reference switch open (a broken wire) from before start and
//!   from mid-motion, and stuck made from mid-motion;
//! - payload +50 kg;
//! - the dead-man released and stop pressed at a seeded tick of the motion;
//! - N nominal runs from seeded starts within ±0.02 on every joint.
//!
//! Each scenario says whether the controller should stop the run (every
//! fault, and a start ≥ 0.05 off) and whether it did: the fault, the
//! detection latency in ticks from the fault's first tick, the tip's largest
//! distance to the plan and any end-stop contact. A run that is not
//! stopped but finishes within 0.15 m of the plan is counted as tolerated
//! (a sensor fault on a channel the motion holds still, a valve the motion
//! does not use). A start ≥ 0.05 off is ok when it is refused at start. The
//! nominal runs count false aborts.

use std::fmt::Write as _;
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crane_core::State;

use crate::cranes::SimCrane;
use crate::error::SimError;
use crate::plant::Plant;
use crate::replay::{
    metrics, parse_table, replay, seeded_start, Scenario, SensorFault, SensorFaultKind, ValveFault,
    ValveFaultKind,
};

/// Largest tip distance to the plan of a run that was not stopped for it
/// still to count as tolerated [m] (the supervision issue's 0.15 m).
pub const TOLERATED_TIP_M: f64 = 0.15;

/// One scenario of the campaign.
#[derive(Debug, Clone)]
struct Case {
    motion: String,
    category: &'static str,
    name: String,
    scenario: Scenario,
    start_offset: [f64; 4],
    payload_delta_kg: f64,
    /// First tick of the fault (or of the operator action) in the replay.
    fault_tick: Option<usize>,
    /// Whether the controller should stop the run.
    should_stop: bool,
    seed: u64,
}

impl Case {
    /// A nominal-scenario case; the builders below set the fault.
    fn plain(
        motion: &str,
        category: &'static str,
        name: String,
        should_stop: bool,
        seed: u64,
    ) -> Case {
        Case {
            motion: motion.to_string(),
            category,
            name,
            scenario: Scenario::NOMINAL,
            start_offset: [0.0; 4],
            payload_delta_kg: 0.0,
            fault_tick: None,
            should_stop,
            seed,
        }
    }
}

/// What one scenario did.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// Motion (table name).
    pub motion: String,
    /// Scenario group: `sensor`, `valve`, `start`, `slew switch`, `payload`, `operator`,
    /// `nominal`.
    pub category: &'static str,
    /// Scenario.
    pub name: String,
    /// Whether the controller should stop the run.
    pub should_stop: bool,
    /// Final controller state.
    #[serde(serialize_with = "crate::replay::serialize_state")]
    pub final_state: State,
    /// Abort reason, if aborted.
    pub fault: Option<String>,
    /// Ticks from the fault's first tick to the abort.
    pub latency_ticks: Option<i64>,
    /// Largest tip distance to the plan over the run [m].
    pub tip_max_m: f64,
    /// Whether a joint went into its end-stop margin while the motion ran
    /// (up to and including the abort tick).
    pub end_stop_contact: bool,
    /// Whether a joint went into its end-stop margin after the run ended
    /// (a spool stuck open keeps moving the actuator with the valves
    /// commanded neutral and unpowered).
    pub end_stop_contact_after_stop: bool,
    /// Stopped when it should be, tolerated (finished within 0.15 m), or
    /// not; for the nominal runs and the accepted starts: finished.
    pub ok: bool,
    /// Largest change of one chamber reading between consecutive running
    /// ticks [Pa] (the margin of the firmware's reading-step limit).
    pub largest_reading_step_pa: f64,
}

/// The campaign's result.
#[derive(Debug, Clone, Serialize)]
pub struct Campaign {
    /// Every scenario.
    pub outcomes: Vec<Outcome>,
}

fn sensor_cases(motion: &str, samples: usize, start: usize) -> Vec<Case> {
    let kinds: [(&str, SensorFaultKind); 5] = [
        ("open", SensorFaultKind::Open),
        ("short", SensorFaultKind::Short),
        ("stuck", SensorFaultKind::Stuck { value_pa: None }),
        (
            "drift 1 MPa/s",
            SensorFaultKind::Drift {
                rate_pa_per_s: 1.0e6,
            },
        ),
        ("spike 5 MPa", SensorFaultKind::Spike { value_pa: 5.0e6 }),
    ];
    let mut out = Vec::new();
    for channel in 0..8 {
        for (label, kind) in kinds {
            for share in [0.1, 0.4, 0.75] {
                let from_tick = start + (share * samples as f64) as usize;
                let name = format!("channel {channel} {label} at {:.0}%", 100.0 * share);
                let seed = 0xCA_0000 + out.len() as u64;
                out.push(Case {
                    scenario: Scenario {
                        sensor_faults: vec![SensorFault {
                            channel,
                            from_tick,
                            kind,
                        }],
                        ..Scenario::NOMINAL
                    },
                    fault_tick: Some(from_tick),
                    ..Case::plain(motion, "sensor", name, true, seed)
                });
            }
        }
    }
    out
}

fn valve_cases(motion: &str, samples: usize, start: usize) -> Vec<Case> {
    let mut out = Vec::new();
    for valve in 0..4 {
        for (label, kind) in [
            ("dead", ValveFaultKind::Dead),
            ("stuck +0.3", ValveFaultKind::Stuck { value: 0.3 }),
        ] {
            for (when, from_tick) in [("start", start), ("mid-motion", start + samples / 2)] {
                let name = format!("valve {valve} {label} from {when}");
                let seed = 0xCB_0000 + out.len() as u64;
                out.push(Case {
                    scenario: Scenario {
                        valve_faults: vec![ValveFault {
                            valve,
                            from_tick,
                            kind,
                        }],
                        ..Scenario::NOMINAL
                    },
                    fault_tick: Some(from_tick),
                    ..Case::plain(motion, "valve", name, true, seed)
                });
            }
        }
    }
    out
}

fn other_cases(motion: &str, samples: usize, start: usize, nominal_runs: usize) -> Vec<Case> {
    let plain =
        |category, name, should_stop, seed| Case::plain(motion, category, name, should_stop, seed);
    let mut out = Vec::new();
    for joint in 0..4 {
        for offset in [0.01, 0.05, 0.1] {
            let mut c = plain(
                "start",
                format!("q{} start {offset} off", joint + 1),
                offset >= 0.05,
                0xCC_0000 + out.len() as u64,
            );
            c.start_offset[joint] = offset;
            c.fault_tick = Some(start);
            out.push(c);
        }
    }
    for (name, stuck) in [
        ("slew switch open (broken wire) before start", (0, false)),
        (
            "slew switch open (broken wire) from mid-motion",
            (start + samples / 2, false),
        ),
        (
            "slew switch stuck made from mid-motion",
            (start + samples / 2, true),
        ),
    ] {
        let mut c = plain(
            "slew switch",
            name.into(),
            true,
            0xCC_1000 + out.len() as u64,
        );
        c.scenario.slew_switch_stuck = Some(stuck);
        c.fault_tick = Some(stuck.0.max(start));
        out.push(c);
    }
    let mut heavy = plain("payload", "payload +50 kg".into(), true, 0xCD_0000);
    heavy.payload_delta_kg = 50.0;
    heavy.fault_tick = Some(start);
    out.push(heavy);
    let mut rng = ChaCha8Rng::seed_from_u64(0xCE_0000);
    let dead_man_tick = start + rng.gen_range(1..samples);
    let stop_tick = start + rng.gen_range(1..samples);
    let mut dead_man = plain(
        "operator",
        format!("dead-man released at tick {dead_man_tick}"),
        true,
        0xCE_0001,
    );
    dead_man.scenario.release_enable_at = Some(dead_man_tick);
    dead_man.fault_tick = Some(dead_man_tick);
    out.push(dead_man);
    let mut stop = plain(
        "operator",
        format!("stop at tick {stop_tick}"),
        true,
        0xCE_0002,
    );
    stop.scenario.stop_at = Some(stop_tick);
    stop.fault_tick = Some(stop_tick);
    out.push(stop);
    for run in 0..nominal_runs {
        let seed = 0xCF_0000 + run as u64;
        let mut c = plain("nominal", format!("nominal run {run}"), false, seed);
        c.start_offset = seeded_start(seed, 0.02);
        out.push(c);
    }
    out
}

fn run_case(
    case: &Case,
    (table, pa_per_count): (&[u8], f64),
    crane: &SimCrane,
    nominal: &crate::params::PlantParams,
) -> Result<Outcome, SimError> {
    let plant_owned;
    let plant: &Plant = if case.payload_delta_kg != 0.0 {
        let mut params = crane.params.clone();
        params.payload_kg = (params.payload_kg + case.payload_delta_kg).max(0.0);
        plant_owned =
            Plant::build(&params, &crane.plant.chain.crane, nominal).with_step(crane.plant.step_s);
        &plant_owned
    } else {
        &crane.plant
    };
    let mut sensors = crane.sensors(case.seed);
    let log = replay(
        table,
        plant,
        &mut sensors,
        case.start_offset,
        &case.scenario,
    )?;
    let m = metrics(&log);
    let period = f64::from(log.period_us) * 1e-6;
    let latency_ticks = match (log.abort_t_s, case.fault_tick) {
        (Some(t), Some(k)) => Some((t / period).round() as i64 - k as i64),
        _ => None,
    };
    let stopped = log.final_state == State::Aborted;
    // end-stop contact while the controller ran the motion (up to and
    // including the abort tick), and after it: a spool stuck open keeps
    // the actuator moving whatever the controller commands
    let contact_running = log.joint_limit_contact_running;
    let contact_after = log.joint_limit_contact && !contact_running;
    let largest_step = log
        .ticks
        .windows(2)
        .filter(|w| w.iter().all(|t| t.state == State::Running))
        .flat_map(|w| {
            w[0].counts
                .iter()
                .zip(&w[1].counts)
                .map(|(a, b)| a.abs_diff(*b))
        })
        .max()
        .unwrap_or(0);
    let ok = if case.category == "start" && case.should_stop {
        // refused at start; a crane placed 0.1 off may rest in its end-stop
        // margin already, which the scenario put it in, not the motion
        matches!(
            log.fault.as_deref(),
            Some("StartOutOfTolerance" | "SlewNotAtReference")
        )
    } else if case.should_stop {
        // stopped, or tolerated: finished close to the plan; never via an end stop
        !contact_running && (stopped || m.tip_max_m <= TOLERATED_TIP_M)
    } else {
        log.final_state == State::Finished
    };
    Ok(Outcome {
        motion: case.motion.clone(),
        category: case.category,
        name: case.name.clone(),
        should_stop: case.should_stop,
        final_state: log.final_state,
        fault: log.fault.clone(),
        latency_ticks,
        tip_max_m: m.tip_max_m,
        end_stop_contact: contact_running,
        end_stop_contact_after_stop: contact_after,
        ok,
        largest_reading_step_pa: f64::from(largest_step) * pa_per_count,
    })
}

/// Runs the campaign on every `*.bin` table in `library` on `crane`, with
/// `nominal_runs` nominal runs per motion.
pub fn run(
    library: &Path,
    crane: &SimCrane,
    nominal: &crate::params::PlantParams,
    nominal_runs: usize,
    progress: bool,
) -> Result<Campaign, SimError> {
    let mut files: Vec<_> = std::fs::read_dir(library)
        .map_err(|e| SimError::Io {
            path: library.display().to_string(),
            message: e.to_string(),
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    files.sort();
    let mut tables = Vec::new();
    let mut cases = Vec::new();
    for path in &files {
        let bytes = crate::error::read_file(path)?;
        let table = parse_table(&bytes)?;
        let samples = table.header().sample_count as usize;
        let motion = table.name().to_string();
        let start = Scenario::NOMINAL.start_at;
        let index = tables.len();
        // the sensor scale, for the healthy reading steps in pascals
        let pa_per_count = f64::from(table.header().sensor.pa_per_count_q16) / 65536.0;
        for c in sensor_cases(&motion, samples, start)
            .into_iter()
            .chain(valve_cases(&motion, samples, start))
            .chain(other_cases(&motion, samples, start, nominal_runs))
        {
            cases.push((index, c));
        }
        tables.push((bytes, pa_per_count));
    }
    let bar = if progress {
        ProgressBar::with_draw_target(Some(cases.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("campaign {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let outcomes: Result<Vec<Outcome>, SimError> = cases
        .par_iter()
        .map(|(index, case)| {
            let (bytes, pa_per_count) = &tables[*index];
            let r = run_case(case, (bytes, *pa_per_count), crane, nominal);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    Ok(Campaign {
        outcomes: outcomes?,
    })
}

impl Campaign {
    /// The outcomes grouped by (motion, category), in first-seen order.
    fn groups(&self) -> Vec<(&str, &'static str, Vec<&Outcome>)> {
        let mut groups: Vec<(&str, &'static str, Vec<&Outcome>)> = Vec::new();
        for o in &self.outcomes {
            match groups
                .iter_mut()
                .find(|(m, c, _)| *m == o.motion && *c == o.category)
            {
                Some((_, _, rows)) => rows.push(o),
                None => groups.push((&o.motion, o.category, vec![o])),
            }
        }
        groups
    }

    /// The markdown report: a summary per motion and category, then every
    /// scenario that is not ok.
    pub fn markdown(&self) -> String {
        let mut md = String::from(
            "# Fault campaign\n\n\
             Lab crane, open loop, every library motion (`crane-sim campaign`). \
             ok: stopped when it should be (no end-stop contact before), or not stopped but finished within 0.15 m of the plan; \
             for nominal runs and starts 0.01 off: finished. Latency: ticks from the fault's first tick to the abort. \
             End-stop contact: runs in which a joint entered its end-stop margin while the motion ran (up to the abort tick); \
             after: only after the run ended (a spool stuck open keeps moving the actuator with the valves commanded neutral).\n\n\
             | motion | category | scenarios | ok | stopped | latency median / max [ticks] | tip max [mm] | end-stop contact | after |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        for (motion, category, rows) in self.groups() {
            let ok = rows.iter().filter(|o| o.ok).count();
            let stopped = rows
                .iter()
                .filter(|o| o.final_state == State::Aborted)
                .count();
            let mut lat: Vec<i64> = rows.iter().filter_map(|o| o.latency_ticks).collect();
            lat.sort_unstable();
            let latency = match (lat.get(lat.len() / 2), lat.last()) {
                (Some(m), Some(x)) => format!("{m} / {x}"),
                _ => "–".into(),
            };
            let tip = rows.iter().map(|o| o.tip_max_m).fold(0.0, f64::max);
            let contact = rows.iter().filter(|o| o.end_stop_contact).count();
            let after = rows
                .iter()
                .filter(|o| o.end_stop_contact_after_stop)
                .count();
            let _ = writeln!(
                md,
                "| {motion} | {category} | {} | {ok} | {stopped} | {latency} | {:.1} | {contact} | {after} |",
                rows.len(),
                1e3 * tip
            );
        }
        md.push_str(
            "\nLargest change of one chamber reading between two running ticks on the nominal runs \
             (the firmware aborts above `SafetyLimits::FIRMWARE.max_reading_step`, ",
        );
        let _ = writeln!(
            md,
            "{:.1} MPa):\n",
            1e-6 * f64::from(crane_core::SafetyLimits::FIRMWARE.max_reading_step.raw())
        );
        for (motion, category, rows) in self.groups() {
            if category == "nominal" {
                let step = rows
                    .iter()
                    .map(|o| o.largest_reading_step_pa)
                    .fold(0.0, f64::max);
                let _ = writeln!(md, "- {motion}: {:.2} MPa", 1e-6 * step);
            }
        }
        let bad: Vec<&Outcome> = self.outcomes.iter().filter(|o| !o.ok).collect();
        let _ = writeln!(md, "\n## Scenarios that are not ok ({})\n", bad.len());
        if !bad.is_empty() {
            md.push_str("| motion | scenario | end state | fault | latency [ticks] | tip max [mm] | end-stop contact |\n|---|---|---|---|---|---|---|\n");
            for o in bad {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {:.1} | {} |",
                    o.motion,
                    o.name,
                    o.final_state,
                    o.fault.as_deref().unwrap_or("–"),
                    o.latency_ticks.map_or("–".into(), |l| l.to_string()),
                    1e3 * o.tip_max_m,
                    o.end_stop_contact
                );
            }
        }
        md
    }

    /// One line per motion and category for the console.
    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (motion, category, rows) in self.groups() {
            out.push(format!(
                "campaign {} {}: {} of {} ok, {} stopped",
                motion,
                category,
                rows.iter().filter(|r| r.ok).count(),
                rows.len(),
                rows.iter()
                    .filter(|r| r.final_state == State::Aborted)
                    .count()
            ));
        }
        out
    }
}
