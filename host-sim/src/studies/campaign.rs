//! The fault campaign (`crane-sim campaign`): every library motion replayed
//! on a crane (the lab's by default; `--crane`, with its own tables) in its
//! table's control mode (open loop, or with the
//! trim) under a matrix of faults and operator actions, with what the
//! controller did about each.
//!
//! The matrix, per motion:
//! - every pressure channel × open wire, short, stuck, drift 1 MPa/s, spike
//!   5 MPa, from 10%, 40% and 75% of the motion;
//! - every valve dead, stuck at +0.3 and weak (its spool following 70% and
//!   85% of the command), from the start and from mid-motion;
//! - a start offset of 0.01, 0.05 and 0.1 on each joint (the slew's through
//!   the slew reference switch: it is not observable from pressure at
//!   rest);
//! - the slew reference switch open (a broken wire) from before start and
//!   from mid-motion, and stuck made from mid-motion;
//! - payload +50 kg;
//! - the dead-man released and stop pressed at a seeded tick of the motion;
//! - N nominal runs from seeded starts within ±0.02 on every joint,
//!   streamed: each is made when it runs and folded into its motion's
//!   summary ([`NominalSummary`]) as it ends, keeping the first
//!   [`LISTED_NOMINAL_FAILURES`] that are not ok, so memory and the report
//!   stay bounded whatever N (30,462 runs: 8 MB peak, a 270 kB JSON).
//!
//! Each scenario says whether the controller should stop the run (every
//! fault, and a start ≥ 0.05 off) and whether it did: the fault, the
//! detection latency in ticks from the fault's first tick, the tip's largest
//! distance to the plan and any end-stop contact. A fault run is ok when the
//! tip stayed within 0.15 m of the plan and no joint reached an end stop
//! while it ran, whether it was stopped (a stop counts as safe only if the
//! crane was still near its plan) or finished (a sensor fault on a channel
//! the motion holds still, a valve the motion does not use). A start ≥ 0.05
//! off is ok when it is refused at start. The nominal runs count false
//! aborts.

use std::fmt::Write as _;
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crane_core::State;

use crate::error::SimError;
use crate::replays::replay::{
    metrics, parse_table, replay, seeded_start, Scenario, SensorFault, SensorFaultKind, ValveFault,
    ValveFaultKind,
};
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;

/// Largest tip distance to the plan of a fault run, stopped or finished,
/// for it to count as ok \[m\]: 0.15 m, the product's bound on how far from
/// its plan a crane may be when a fault stops it (a stop is safe only if
/// the crane was still near its plan).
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
    #[serde(serialize_with = "crate::replays::replay::serialize_state")]
    pub final_state: State,
    /// Abort reason, if aborted.
    pub fault: Option<String>,
    /// Ticks from the fault's first tick to the abort.
    pub latency_ticks: Option<i64>,
    /// Largest tip distance to the plan over the run \[m\].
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
    /// ticks \[Pa\] (the margin of the firmware's reading-step limit).
    pub largest_reading_step_pa: f64,
}

/// The campaign's result.
#[derive(Debug, Clone, Serialize)]
pub struct Campaign {
    /// The crane it ran on (its label).
    pub crane: String,
    /// Every fault and operator scenario.
    pub outcomes: Vec<Outcome>,
    /// The nominal runs of each motion, summarized.
    pub nominal: Vec<NominalSummary>,
}

impl Campaign {
    /// Runs in all: the scenarios and the nominal runs.
    pub fn runs(&self) -> usize {
        self.outcomes.len() + self.nominal.iter().map(|n| n.runs).sum::<usize>()
    }

    /// Per transducer fault kind over every motion and channel: its label,
    /// the runs, how many were stopped, and the slowest stop (its latency
    /// in ticks and its scenario).
    pub fn sensor_kinds(&self) -> Vec<SensorKindSummary<'_>> {
        SENSOR_FAULTS
            .iter()
            .map(|(label, _)| {
                let tag = format!(" {label} at ");
                let runs: Vec<&Outcome> = self
                    .outcomes
                    .iter()
                    .filter(|o| o.category == "sensor" && o.name.contains(&tag))
                    .collect();
                SensorKindSummary {
                    label,
                    runs: runs.len(),
                    stopped: runs
                        .iter()
                        .filter(|o| o.final_state == State::Aborted)
                        .count(),
                    slowest: runs
                        .iter()
                        .filter_map(|o| o.latency_ticks.map(|l| (l, *o)))
                        .max_by_key(|(l, _)| *l),
                }
            })
            .collect()
    }

    /// Runs that are ok (fault scenarios and nominal runs).
    pub fn ok(&self) -> usize {
        self.outcomes.iter().filter(|o| o.ok).count()
            + self.nominal.iter().map(|n| n.ok).sum::<usize>()
    }
}

/// The transducer faults of the campaign, each with the label its
/// scenarios' names carry ("channel C LABEL at S%").
const SENSOR_FAULTS: [(&str, SensorFaultKind); 5] = [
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

fn sensor_cases(motion: &str, samples: usize, start: usize) -> Vec<Case> {
    let kinds = SENSOR_FAULTS;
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
            (
                "weak (70% of the command)",
                ValveFaultKind::Weak { gain: 0.7 },
            ),
            // 15% lost: the weakest loss the supervision must stop before
            // the tip is 0.15 m off (the campaign's bound)
            (
                "weak (85% of the command)",
                ValveFaultKind::Weak { gain: 0.85 },
            ),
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

fn other_cases(motion: &str, samples: usize, start: usize) -> Vec<Case> {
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
    // the reference switches, each open (a broken wire) before start and
    // from mid-motion, and stuck made from mid-motion. The slew's must
    // disagree with its plan and stop the run; a telescope switch's fault
    // while running is a false edge (an offset of up to the window, or
    // more), which may stop the run or not: either way (the verdict of a
    // fault that must be stopped or finished near the plan) the crane must
    // stay within 0.15 m of its plan
    type Stick = fn(&mut Scenario, (usize, bool));
    let switches: [(&'static str, u64, Stick); 2] = [
        ("slew switch", 0xCC_1000, |s, stuck| {
            s.slew_switch_stuck = Some(stuck)
        }),
        ("telescope switch", 0xCC_2000, |s, stuck| {
            s.telescope_switch_stuck = Some(stuck)
        }),
    ];
    for (switch, seed, stick) in switches {
        for (what, stuck) in [
            ("open (broken wire) before start", (0, false)),
            (
                "open (broken wire) from mid-motion",
                (start + samples / 2, false),
            ),
            ("stuck made from mid-motion", (start + samples / 2, true)),
        ] {
            let mut c = plain(
                switch,
                format!("{switch} {what}"),
                true,
                seed + out.len() as u64,
            );
            stick(&mut c.scenario, stuck);
            c.fault_tick = Some(stuck.0.max(start));
            out.push(c);
        }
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
    out
}

/// Nominal run `run` of `motion`: a seeded start within ±0.02 on every
/// joint, no fault. Made when it runs (the campaign streams them).
fn nominal_case(motion: &str, run: usize) -> Case {
    let seed = 0xCF_0000 + run as u64;
    let mut c = Case::plain(motion, "nominal", format!("nominal run {run}"), false, seed);
    c.start_offset = seeded_start(seed, 0.02);
    c
}

/// Nominal runs not ok that the report lists one by one, per motion; the
/// rest are counted (memory and the report stay bounded whatever `--runs`).
pub const LISTED_NOMINAL_FAILURES: usize = 100;

/// The nominal runs of one motion, folded as they end.
#[derive(Debug, Clone, Serialize)]
pub struct NominalSummary {
    /// Motion (table name).
    pub motion: String,
    /// Runs.
    pub runs: usize,
    /// Runs that finished.
    pub ok: usize,
    /// Runs the controller aborted (refused at start or stopped).
    pub stopped: usize,
    /// Largest tip distance to the plan over every run \[m\].
    pub tip_max_m: f64,
    /// Runs with end-stop contact while running, and only after the end.
    pub end_stop_contact: usize,
    /// Runs with end-stop contact only after the run ended.
    pub end_stop_contact_after_stop: usize,
    /// Largest change of one chamber reading between consecutive running
    /// ticks over every run \[Pa\].
    pub largest_reading_step_pa: f64,
    /// The first [`LISTED_NOMINAL_FAILURES`] runs that were not ok, by run
    /// number.
    pub not_ok: Vec<Outcome>,
}

impl NominalSummary {
    fn new(motion: &str) -> NominalSummary {
        NominalSummary {
            motion: motion.to_string(),
            runs: 0,
            ok: 0,
            stopped: 0,
            tip_max_m: 0.0,
            end_stop_contact: 0,
            end_stop_contact_after_stop: 0,
            largest_reading_step_pa: 0.0,
            not_ok: Vec::new(),
        }
    }

    /// Folds in one run's outcome.
    fn add(mut self, o: Outcome) -> NominalSummary {
        self.runs += 1;
        self.ok += usize::from(o.ok);
        self.stopped += usize::from(o.final_state == State::Aborted);
        self.tip_max_m = self.tip_max_m.max(o.tip_max_m);
        self.end_stop_contact += usize::from(o.end_stop_contact);
        self.end_stop_contact_after_stop += usize::from(o.end_stop_contact_after_stop);
        self.largest_reading_step_pa = self.largest_reading_step_pa.max(o.largest_reading_step_pa);
        if !o.ok {
            self.not_ok.push(o);
            self.keep_first_failures();
        }
        self
    }

    /// Merges two partial summaries of the same motion.
    fn merge(mut self, other: NominalSummary) -> NominalSummary {
        self.runs += other.runs;
        self.ok += other.ok;
        self.stopped += other.stopped;
        self.tip_max_m = self.tip_max_m.max(other.tip_max_m);
        self.end_stop_contact += other.end_stop_contact;
        self.end_stop_contact_after_stop += other.end_stop_contact_after_stop;
        self.largest_reading_step_pa = self
            .largest_reading_step_pa
            .max(other.largest_reading_step_pa);
        self.not_ok.extend(other.not_ok);
        self.keep_first_failures();
        self
    }

    /// The first [`LISTED_NOMINAL_FAILURES`] failures by run number (the
    /// order the parallel runs end in is not the order they were started).
    fn keep_first_failures(&mut self) {
        self.not_ok.sort_by_key(|o| run_number(&o.name));
        self.not_ok.truncate(LISTED_NOMINAL_FAILURES);
    }
}

/// The run number of a nominal outcome's name (`nominal run N`).
fn run_number(name: &str) -> usize {
    name.rsplit(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or(usize::MAX)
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
        // refused at start, whichever start rule refused it (a boom 0.1 off
        // at the lightest tip mass reads as a tip mass below the load
        // points: PayloadOutOfRange); a crane placed 0.1 off may rest in
        // its end-stop margin already, which the scenario put it in, not
        // the motion
        log.final_state == State::Aborted
            && matches!(
                log.fault.as_deref(),
                Some(
                    "StartOutOfTolerance"
                        | "SlewNotAtReference"
                        | "TelescopeNotAtReference"
                        | "PayloadOutOfRange"
                )
            )
    } else if case.should_stop {
        // stopped or finished, either way close to the plan: a stop counts
        // as safe only if the crane was still within 0.15 m of it; never
        // via an end stop
        !contact_running && m.tip_max_m <= TOLERATED_TIP_M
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

/// Runs the campaign on every table of the checked library in `library`
/// (its manifest, [`crate::build::library`]) on `crane`, with `nominal_runs`
/// nominal runs per motion.
pub fn run(
    library: &Path,
    crane: &SimCrane,
    nominal: &crate::params::PlantParams,
    nominal_runs: usize,
    progress: bool,
) -> Result<Campaign, SimError> {
    let mut tables = Vec::new();
    let mut cases = Vec::new();
    for (_, bytes) in crate::build::library::load(library)? {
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
            .chain(other_cases(&motion, samples, start))
        {
            cases.push((index, c));
        }
        tables.push((bytes, pa_per_count, motion));
    }
    let total = cases.len() + tables.len() * nominal_runs;
    let bar = if progress {
        ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("campaign {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let outcomes: Vec<Result<Outcome, SimError>> = cases
        .par_iter()
        .map(|(index, case)| {
            let (bytes, pa_per_count, _) = &tables[*index];
            let r = run_case(case, (bytes, *pa_per_count), crane, nominal);
            bar.inc(1);
            r
        })
        .collect();
    let outcomes = crate::error::in_order(outcomes);
    // the nominal runs, streamed: each is made when it runs and folded into
    // its motion's summary as it ends
    let summaries: Result<Vec<NominalSummary>, SimError> = tables
        .iter()
        .map(|(bytes, pa_per_count, motion)| {
            (0..nominal_runs)
                .into_par_iter()
                .map(|run| {
                    let r = run_case(
                        &nominal_case(motion, run),
                        (bytes, *pa_per_count),
                        crane,
                        nominal,
                    );
                    bar.inc(1);
                    r
                })
                .try_fold(
                    || NominalSummary::new(motion),
                    |acc, o| o.map(|o| acc.add(o)),
                )
                .try_reduce(|| NominalSummary::new(motion), |a, b| Ok(a.merge(b)))
        })
        .collect();
    bar.finish_and_clear();
    Ok(Campaign {
        crane: crane.label.clone(),
        outcomes: outcomes?,
        nominal: summaries?,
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

    /// The summary rows in report order: per motion, its scenario
    /// categories then its nominal runs.
    fn rows(&self) -> Vec<SummaryRow<'_>> {
        let mut rows: Vec<SummaryRow<'_>> = Vec::new();
        for (motion, category, group) in self.groups() {
            let mut lat: Vec<i64> = group.iter().filter_map(|o| o.latency_ticks).collect();
            lat.sort_unstable();
            rows.push(SummaryRow {
                motion,
                category,
                scenarios: group.len(),
                ok: group.iter().filter(|o| o.ok).count(),
                stopped: group
                    .iter()
                    .filter(|o| o.final_state == State::Aborted)
                    .count(),
                latency: match (lat.get(lat.len() / 2), lat.last()) {
                    (Some(m), Some(x)) => format!("{m} / {x}"),
                    _ => "–".into(),
                },
                tip_max_m: group.iter().map(|o| o.tip_max_m).fold(0.0, f64::max),
                contact: group.iter().filter(|o| o.end_stop_contact).count(),
                after: group
                    .iter()
                    .filter(|o| o.end_stop_contact_after_stop)
                    .count(),
            });
            let last_of_motion = self
                .outcomes
                .iter()
                .rposition(|o| o.motion == motion)
                .map(|i| self.outcomes[i].category);
            if last_of_motion == Some(category) {
                if let Some(n) = self.nominal.iter().find(|n| n.motion == motion) {
                    rows.push(SummaryRow::nominal(n));
                }
            }
        }
        // a motion with nominal runs only
        for n in &self.nominal {
            if !self.outcomes.iter().any(|o| o.motion == n.motion) {
                rows.push(SummaryRow::nominal(n));
            }
        }
        rows
    }

    /// The markdown report: a summary per motion and category, then every
    /// scenario that is not ok (nominal runs: the first
    /// [`LISTED_NOMINAL_FAILURES`] per motion, and how many more).
    pub fn markdown(&self) -> String {
        let mut md = format!("# Fault campaign\n\nCrane {}, ", self.crane);
        md.push_str(
            "every library motion played in its table's control mode (open loop, or with the trim: `parabola-trim`; `crane-sim campaign`). \
             ok: a fault run stopped or finished with the tip within 0.15 m of the plan and no end-stop contact while it ran (a stop counts as safe only if the crane was still near its plan); \
             for nominal runs and starts 0.01 off: finished. Latency: ticks from the fault's first tick to the abort. \
             End-stop contact: runs in which a joint entered its end-stop margin while the motion ran (up to the abort tick); \
             after: only after the run ended (a spool stuck open keeps moving the actuator with the valves commanded neutral).\n\n\
             | motion | category | scenarios | ok | stopped | latency median / max [ticks] | tip max [mm] | end-stop contact | after |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in self.rows() {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {:.1} | {} | {} |",
                r.motion,
                r.category,
                r.scenarios,
                r.ok,
                r.stopped,
                r.latency,
                1e3 * r.tip_max_m,
                r.contact,
                r.after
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
        for n in &self.nominal {
            let _ = writeln!(
                md,
                "- {}: {:.2} MPa",
                n.motion,
                1e-6 * n.largest_reading_step_pa
            );
        }
        md.push_str(
            "\nTransducer faults by kind, over every motion, channel and fault time \
             (latency from the fault's first tick, 10 ms per tick):\n\n\
             | kind | runs | stopped | slowest stop [ticks] | its scenario |\n|---|---|---|---|---|\n",
        );
        for k in self.sensor_kinds() {
            let (ticks, scenario) = k.slowest.map_or(("–".into(), "–".into()), |(l, o)| {
                (l.to_string(), format!("{} {}", o.motion, o.name))
            });
            let _ = writeln!(
                md,
                "| {} | {} | {} | {ticks} | {scenario} |",
                k.label, k.runs, k.stopped
            );
        }
        let bad: Vec<&Outcome> = self
            .outcomes
            .iter()
            .chain(self.nominal.iter().flat_map(|n| &n.not_ok))
            .filter(|o| !o.ok)
            .collect();
        let unlisted: usize = self
            .nominal
            .iter()
            .map(|n| n.runs - n.ok - n.not_ok.len())
            .sum();
        let _ = writeln!(
            md,
            "\n## Scenarios that are not ok ({})\n",
            bad.len() + unlisted
        );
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
        if unlisted > 0 {
            let _ = writeln!(
                md,
                "\nand {unlisted} more nominal runs not ok, not listed (the first {LISTED_NOMINAL_FAILURES} per motion are)."
            );
        }
        md
    }

    /// One line per motion and category for the console.
    pub fn lines(&self) -> Vec<String> {
        self.rows()
            .iter()
            .map(|r| {
                format!(
                    "campaign {} {}: {} of {} ok, {} stopped",
                    r.motion, r.category, r.ok, r.scenarios, r.stopped
                )
            })
            .chain(self.sensor_kinds().iter().map(|k| {
                format!(
                    "campaign transducer {}: {} of {} stopped, slowest after {} ticks",
                    k.label,
                    k.stopped,
                    k.runs,
                    k.slowest.map_or("–".into(), |(l, _)| l.to_string())
                )
            }))
            .collect()
    }
}

impl SummaryRow<'_> {
    /// The row of a motion's nominal runs.
    fn nominal(n: &NominalSummary) -> SummaryRow<'_> {
        SummaryRow {
            motion: &n.motion,
            category: "nominal",
            scenarios: n.runs,
            ok: n.ok,
            stopped: n.stopped,
            latency: "–".into(),
            tip_max_m: n.tip_max_m,
            contact: n.end_stop_contact,
            after: n.end_stop_contact_after_stop,
        }
    }
}

/// One transducer fault kind's runs over every motion and channel
/// ([`Campaign::sensor_kinds`]).
#[derive(Debug, Clone, Copy)]
pub struct SensorKindSummary<'a> {
    /// The kind's label (`stuck`, `drift 1 MPa/s`, ...).
    pub label: &'static str,
    /// Its runs.
    pub runs: usize,
    /// Runs the controller stopped.
    pub stopped: usize,
    /// The slowest stop: latency \[ticks\] and its run.
    pub slowest: Option<(i64, &'a Outcome)>,
}

/// One row of the campaign's summary table.
struct SummaryRow<'a> {
    motion: &'a str,
    category: &'a str,
    scenarios: usize,
    ok: usize,
    stopped: usize,
    latency: String,
    tip_max_m: f64,
    contact: usize,
    after: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(run: usize, ok: bool) -> Outcome {
        Outcome {
            motion: "m".into(),
            category: "nominal",
            name: format!("nominal run {run}"),
            should_stop: false,
            final_state: if ok { State::Finished } else { State::Aborted },
            fault: None,
            latency_ticks: None,
            tip_max_m: run as f64 * 1e-3,
            end_stop_contact: false,
            end_stop_contact_after_stop: false,
            ok,
            largest_reading_step_pa: run as f64,
        }
    }

    /// 1,000 runs folded in two halves, in reverse order, every third not
    /// ok: the counts and maxima are those of all runs, and the listed
    /// failures are the first LISTED_NOMINAL_FAILURES by run number.
    #[test]
    fn nominal_summaries_count_everything_and_list_the_first_failures() {
        let fold = |runs: std::ops::Range<usize>| {
            runs.rev().fold(NominalSummary::new("m"), |s, r| {
                s.add(outcome(r, r % 3 != 0))
            })
        };
        let s = fold(500..1000).merge(fold(0..500));
        assert_eq!(s.runs, 1000);
        assert_eq!(s.ok, 1000 - 334);
        assert_eq!(s.stopped, 334);
        assert_eq!(s.largest_reading_step_pa, 999.0);
        assert_eq!(s.not_ok.len(), LISTED_NOMINAL_FAILURES);
        let listed: Vec<usize> = s.not_ok.iter().map(|o| run_number(&o.name)).collect();
        let expected: Vec<usize> = (0..1000).step_by(3).take(LISTED_NOMINAL_FAILURES).collect();
        assert_eq!(listed, expected);
        let campaign = Campaign {
            crane: "lab".into(),
            outcomes: Vec::new(),
            nominal: vec![s],
        };
        assert_eq!(campaign.runs(), 1000);
        let md = campaign.markdown();
        assert!(md.contains("## Scenarios that are not ok (334)"), "{md}");
        assert!(md.contains("and 234 more nominal runs not ok"), "{md}");
        assert!(md.contains("| m | nominal | 1000 | 666 | 334 |"), "{md}");
    }
}
