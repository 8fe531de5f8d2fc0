//! Golden vectors for the firmware: replays of the library's motions on the
//! lab crane, recorded tick by tick as the raw inputs given to
//! `Controller::step` and the outputs it returned on the host, in the byte
//! records of [`crane_core::vector`]. The firmware (under QEMU, or on a
//! board) plays the inputs through the same tables and writes its outputs;
//! [`compare`] requires them to be identical bit for bit.
//!
//! Files written by [`write_cases`] into a folder:
//! - `NAME.in`: vector header + input records;
//! - `NAME.expected`: the host's output records;
//! - `cases.tsv`: one line per case: name, motion, final state, the
//!   motion's final log event as the firmware prints it (`finished`, or
//!   `aborted: FAULT`), the table's fingerprint (hex) that the firmware
//!   logs on selection, and `ran` or `refused` (whether the motion started:
//!   a refused one logs no "started" line).
//!
//! Every vector starts with the board's key-on zeroing
//! (`crane_core::zeroing::ZERO_TICKS` records of the vented crane, nothing
//! pressed, [`crane_core::ZEROING_OUTPUT`] expected).

use std::path::Path;

use crane_core::commissioning::phase;
use crane_core::vector::{self, VectorHeader, OUTPUT_LEN};
use crane_core::zeroing::ZERO_TICKS;
use crane_core::State;

use crane_motions::output::write_atomically;

use crate::build::signing::find_table;
use crate::error::SimError;
use crate::replays::replay::{
    replay, ReplayLog, Scenario, SensorFault, SensorFaultKind, ValveFault, ValveFaultKind,
    DEFAULT_START_TICK,
};
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;
use crate::sim::sensors::PressureSensors;

/// One recorded case.
#[derive(Debug, Clone, PartialEq)]
pub struct GoldenCase {
    /// File stem.
    pub name: &'static str,
    /// Motion table in the library (`NAME.bin`).
    pub motion: &'static str,
    /// Operator and sensor events.
    pub scenario: Scenario,
    /// Where the crane rests at the start, relative to the table's initial
    /// configuration [rad, m].
    pub offset: [f64; 4],
    /// The crane's operating conditions (tip mass, oil temperature), where
    /// not its own.
    pub conditions: crate::sim::conditions::Conditions,
}

/// A case of `motion` to the end from its initial configuration, nothing
/// else happening.
fn plain(name: &'static str, motion: &'static str) -> GoldenCase {
    GoldenCase {
        name,
        motion,
        scenario: Scenario::NOMINAL,
        offset: [0.0; 4],
        conditions: Default::default(),
    }
}

/// [`plain`] with a tip mass of `kg`.
fn loaded(name: &'static str, motion: &'static str, kg: f64) -> GoldenCase {
    GoldenCase {
        conditions: crate::sim::conditions::Conditions {
            payload_kg: Some(kg),
            ..Default::default()
        },
        ..plain(name, motion)
    }
}

/// [`plain`] with the oil at `celsius`.
fn oil(name: &'static str, motion: &'static str, celsius: f64) -> GoldenCase {
    GoldenCase {
        conditions: crate::sim::conditions::Conditions {
            oil_temperature_c: Some(celsius),
            ..Default::default()
        },
        ..plain(name, motion)
    }
}

/// [`plain`] under `scenario`.
fn with(name: &'static str, motion: &'static str, scenario: Scenario) -> GoldenCase {
    GoldenCase {
        scenario,
        ..plain(name, motion)
    }
}

/// [`plain`] resting `offset` [rad, m] from the initial configuration.
fn resting_off(name: &'static str, motion: &'static str, offset: [f64; 4]) -> GoldenCase {
    GoldenCase {
        offset,
        ..plain(name, motion)
    }
}

/// The nominal scenario with one sensor fault on `channel` from `from_tick`.
fn sensor(channel: usize, from_tick: usize, kind: SensorFaultKind) -> Scenario {
    Scenario {
        sensor_faults: vec![SensorFault {
            channel,
            from_tick,
            kind,
        }],
        ..Scenario::NOMINAL
    }
}

/// The default cases: every library motion to the end (the circle, the
/// parabola and pile-to-bunk, which slews off its reference switch, with the
/// calibrated pressure map; `parabola-trim` with the pressure-feedback
/// trim, from its nominal start and with the inner boom resting 0.02 rad
/// off, which the trim pulls in; pile-to-bunk with both booms resting
/// 0.0195 rad off, which the positioning moves onto the start first; the reference table `parabola-bezier`
/// with the paper's Bezier estimator); runs aborted by an open wire (sensor channel
/// 3 reads 0 from 1.49 s after start), by the operator letting go of the
/// dead-man 3.99 s after start, by the stop button held from 1.99 s
/// after start, and by the inner boom's chamber-A transducer freezing 2 s
/// after start (`SensorStuck`), by a one-tick 5 MPa spike on the inner
/// boom's chamber A 1.5 s after start (`SensorJump`), by the circle's
/// inner-boom valve dead from the start (`PressureOffBand`); a start refused
/// with the outer boom resting 0.05 rad off the circle's initial
/// configuration, and one refused with the slew resting 0.05 rad off the
/// parabola's, outside the slew reference switch's window
/// (`SlewNotAtReference`); the parabola with an empty grapple (72 kg) and
/// the circle at the rated load (220 kg), both to the end, and the parabola
/// with 260 kg refused at start (`PayloadOutOfRange`); the circle with the
/// oil at 70 °C to the end, and the parabola with it at 10 °C refused at
/// start (`OilTemperatureOutOfRange`).
pub fn cases() -> Vec<GoldenCase> {
    let start = DEFAULT_START_TICK;
    vec![
        plain("circle", "circle"),
        plain("parabola", "parabola"),
        plain("parabola-bezier", "parabola-bezier"),
        plain("parabola-trim", "parabola-trim"),
        resting_off(
            "parabola-trim-offset",
            "parabola-trim",
            [0.0, 0.02, 0.0, 0.0],
        ),
        plain("pile-to-bunk", "pile-to-bunk"),
        // both booms resting 0.0195 rad below their start: 0.11 m at the
        // tip, past the table's positioning threshold; moved onto the start
        // before the table plays
        resting_off(
            "pile-to-bunk-positioned",
            "pile-to-bunk",
            [0.0, -0.0195, -0.0195, 0.0],
        ),
        with(
            "parabola-open-wire",
            "parabola",
            sensor(3, start + 149, SensorFaultKind::Open),
        ),
        with(
            "circle-dead-man",
            "circle",
            Scenario {
                release_enable_at: Some(start + 399),
                ..Scenario::NOMINAL
            },
        ),
        with(
            "parabola-stop",
            "parabola",
            Scenario {
                stop_at: Some(start + 199),
                ..Scenario::NOMINAL
            },
        ),
        // frozen 3 s into the motion: where the stuck-channel rule is the
        // first to see it (frozen at 1.5 or 2 s, the pressure residual
        // stops it first since the bake's plays start at drawn chamber
        // levels)
        with(
            "parabola-stuck",
            "parabola",
            sensor(2, start + 300, SensorFaultKind::Stuck { value_pa: None }),
        ),
        resting_off("circle-refused-start", "circle", [0.0, 0.0, 0.05, 0.0]),
        with(
            "parabola-spike",
            "parabola",
            sensor(2, start + 150, SensorFaultKind::Spike { value_pa: 5e6 }),
        ),
        with(
            "circle-dead-valve",
            "circle",
            Scenario {
                valve_faults: vec![ValveFault {
                    valve: 1,
                    from_tick: start,
                    kind: ValveFaultKind::Dead,
                }],
                ..Scenario::NOMINAL
            },
        ),
        resting_off(
            "parabola-slew-off-reference",
            "parabola",
            [0.05, 0.0, 0.0, 0.0],
        ),
        // the envelope's ends and beyond (host-sim/params/lab-crane.toml:
        // grapple 72 kg, rated 220 kg)
        loaded("parabola-empty-grapple", "parabola", 72.0),
        loaded("circle-rated-load", "circle", 220.0),
        loaded("parabola-overload", "parabola", 260.0),
        // the oil at the envelope's hot end (20 … 70 °C) and below its
        // cold end
        oil("circle-hot-oil", "circle", 70.0),
        oil("parabola-cold-oil", "parabola", 10.0),
    ]
}

/// Sensor-noise seed of the golden replays.
pub const GOLDEN_SEED: u64 = 7;

/// A recorded vector.
#[derive(Debug, Clone)]
pub struct GoldenVector {
    /// Header and input records.
    pub input: Vec<u8>,
    /// The host's output records.
    pub expected: Vec<u8>,
    /// The replay it was recorded from.
    pub log: ReplayLog,
}

/// Records `table` replayed on `plant` under `scenario`.
pub fn record(
    table_bytes: &[u8],
    plant: &Plant,
    sensors: &mut PressureSensors,
    initial_offset: [f64; 4],
    scenario: &Scenario,
) -> Result<GoldenVector, SimError> {
    let log = replay(table_bytes, plant, sensors, initial_offset, scenario)?;
    let ticks = u32::try_from(log.key_on.len() + log.ticks.len())
        .map_err(|_| SimError::Invalid("too many ticks for a vector".into()))?;
    let header = VectorHeader::new(log.name.as_str(), log.period_us, ticks);
    let mut input = header.encode().to_vec();
    let mut expected = Vec::with_capacity(ticks as usize * OUTPUT_LEN);
    // the board's key-on zeroing first: nothing pressed, nothing played
    for r in &log.key_on {
        input.extend_from_slice(&vector::encode_input(r, Default::default()));
        expected.extend_from_slice(&vector::encode_output(&crane_core::ZEROING_OUTPUT));
    }
    for t in &log.ticks {
        let readings = crane_core::SensorReadings {
            counts: t.counts,
            oil_counts: t.oil_counts,
        };
        input.extend_from_slice(&vector::encode_input(&readings, t.inputs));
        expected.extend_from_slice(&vector::encode_output(&t.output));
    }
    Ok(GoldenVector {
        input,
        expected,
        log,
    })
}

/// The final event of a motion as the firmware logs it.
fn final_event(log: &ReplayLog) -> Result<String, SimError> {
    let last = log
        .ticks
        .last()
        .ok_or_else(|| SimError::Invalid("empty replay".into()))?;
    Ok(match (last.output.status.state, last.output.status.fault) {
        (State::Finished, _) => "finished".to_string(),
        (State::Aborted, Some(f)) => format!("aborted: {f:?}"),
        (s, _) => format!("ended {s:?}"),
    })
}

/// Records [`cases`] from the tables in `folders` (the library, then the
/// reference tables) on `crane` (the lab crane the tables were recorded
/// on; a case's own tip mass on its plant rebuilt with the valves sized on
/// `nominal`) and writes them into `out`; returns the lines of `cases.tsv`.
pub fn write_cases(
    crane: &SimCrane,
    nominal: &crate::params::PlantParams,
    folders: &[&Path],
    out: &Path,
) -> Result<Vec<String>, SimError> {
    crate::error::create_dir(out)?;
    let mut lines = Vec::new();
    for case in cases() {
        let bytes = find_table(folders, case.motion)?;
        let mut sensors = crane.sensors(GOLDEN_SEED);
        let own;
        let plant = match case.conditions {
            c if c.is_empty() => &crane.plant,
            conditions => {
                own = crane.under(&conditions, nominal, "").map_err(|e| {
                    SimError::Invalid(format!(
                        "golden case {}: {}: {}",
                        case.name, e.field, e.reason
                    ))
                })?;
                &own.plant
            }
        };
        let v = record(&bytes, plant, &mut sensors, case.offset, &case.scenario)?;
        write_atomically(&out.join(format!("{}.in", case.name)), &v.input)?;
        write_atomically(&out.join(format!("{}.expected", case.name)), &v.expected)?;
        lines.push(format!(
            "{}\t{}\t{}\t{}\t{}\t{}",
            case.name,
            v.log.name,
            v.log.final_state,
            final_event(&v.log)?,
            v.log.fingerprint,
            // whether the motion ran (a refused start logs no "started")
            if v.log.ticks.iter().any(|t| t.state == State::Running) {
                "ran"
            } else {
                "refused"
            }
        ));
    }
    let mut tsv = lines.join("\n");
    tsv.push('\n');
    write_atomically(&out.join("cases.tsv"), tsv.as_bytes())?;
    Ok(lines)
}

fn describe(record: &[u8]) -> String {
    match vector::decode_output(record) {
        Ok(o) => format!("{o:?}"),
        Err(e) => format!("undecodable record ({e}): {record:02x?}"),
    }
}

/// Compares output records; `Ok(ticks)` when identical.
pub fn compare(expected: &[u8], actual: &[u8]) -> Result<usize, SimError> {
    let ticks = expected.len() / OUTPUT_LEN;
    if !expected.len().is_multiple_of(OUTPUT_LEN) {
        return Err(SimError::Invalid(format!(
            "expected outputs: {} bytes is not a whole number of {OUTPUT_LEN}-byte records",
            expected.len()
        )));
    }
    if ticks == 0 {
        // nothing compared is not a pass
        return Err(SimError::Invalid(
            "expected outputs: no output record (an empty file)".into(),
        ));
    }
    for (tick, (e, a)) in expected
        .chunks(OUTPUT_LEN)
        .zip(actual.chunks(OUTPUT_LEN))
        .enumerate()
    {
        if e != a {
            return Err(SimError::GoldenMismatch {
                tick,
                expected: describe(e),
                actual: describe(a),
            });
        }
    }
    if actual.len() != expected.len() {
        return Err(SimError::Invalid(format!(
            "actual outputs have {} bytes ({} ticks), expected {} bytes ({ticks} ticks)",
            actual.len(),
            actual.len() / OUTPUT_LEN,
            expected.len()
        )));
    }
    Ok(ticks)
}

/// A commissioning vector being written: the input records after the
/// header, and the host's output records.
struct CommissioningRecords {
    input: Vec<u8>,
    expected: Vec<u8>,
}

impl CommissioningRecords {
    /// One tick: its inputs (the kit's counts, the transducers' readings,
    /// the operator's inputs) and the output the board must give (the plan
    /// row, the phase code, the valve commands).
    fn push(
        &mut self,
        (kit, readings, inputs): (
            &[u16; 4],
            &crane_core::SensorReadings,
            crane_core::OperatorInputs,
        ),
        (row, phase, commands): (u32, u8, &[crane_core::ValveCommand; 4]),
    ) {
        self.input
            .extend_from_slice(&vector::encode_commissioning_input(kit, readings, inputs));
        self.expected
            .extend_from_slice(&vector::encode_commissioning_output(row, phase, commands));
    }
}

/// The motions recorded as commissioning vectors: an open path (the
/// parabola) and the circle. Each of their tracking sessions (every load
/// point, every repeat) gets a vector, so that QEMU records all of them
/// and each table is built with the board's tracking sessions.
pub const COMMISSIONING_MOTIONS: [&str; 2] = ["parabola", "circle"];

/// A commissioning vector: the input records and the host's output
/// records.
#[derive(Debug, Clone)]
pub struct CommissioningVector {
    /// Header + commissioning input records.
    pub input: Vec<u8>,
    /// The host's commissioning output records.
    pub expected: Vec<u8>,
    /// Rows of the plan.
    pub rows: usize,
    /// The tracking session it is.
    pub request: crate::build::sessions::TrackRequest,
    /// The session as the simulator records it (`crane-sim record`): what
    /// the board's imported stream must be.
    pub log: crate::build::sessions::TrackingLog,
}

/// The tracking session `request` of a bake of `plan` (an unsigned
/// commissioning plan of the motion `name`) on `crane` (one of
/// [`crate::build::bake::tracking_requests`]: a load point, its tip mass, the
/// repeat and its seed), run as the bake's sessions run it
/// ([`crate::sim::sim_sessions::SimSessions::tracking_session`]) and recorded
/// as the board's inputs: the key-on zeroing's vented readings
/// ([`ZERO_TICKS`] ticks), then with enable and start held the kit's and
/// the transducers' counts of the rest at the plan's start and of every
/// row, then one more tick; and the outputs the host computed: zeroing
/// (until the tick that completes it, which waits), resting, one record
/// per row tracking, one finished record; and the session as the
/// simulator records it.
pub fn record_commissioning(
    name: &str,
    plan: &[u8],
    model: &Plant,
    crane: &SimCrane,
    settings: &crate::build::bake::BakeSettings,
    request: crate::build::sessions::TrackRequest,
) -> Result<CommissioningVector, SimError> {
    let sessions = crate::sim::sim_sessions::SimSessions {
        model,
        crane,
        settings,
    };
    let crate::sim::sim_sessions::SimTracking {
        log,
        rec,
        key_on,
        mut sensors,
        plant,
    } = sessions.tracking_session(&crate::sim::sim_sessions::parse_plan(plan)?, &request)?;
    let rows = rec.commands.len();
    let period_us = (rec.period_s * 1e6).round() as u32;
    let zeroing = usize::from(ZERO_TICKS);
    let all = zeroing + rec.rest_readings.len() + rows + 1;
    let ticks =
        u32::try_from(all).map_err(|_| SimError::Invalid("too many ticks for a vector".into()))?;
    let mut v = CommissioningRecords {
        input: VectorHeader::new(name, period_us, ticks).encode().to_vec(),
        expected: Vec::with_capacity(all * vector::COMMISSIONING_OUTPUT_LEN),
    };
    let neutral = [crane_core::ValveCommand::NEUTRAL; 4];
    let first_kit = rec
        .rest_kit_counts
        .first()
        .or(rec.kit_counts.first())
        .copied()
        .unwrap_or_default();
    let idle = crane_core::OperatorInputs::default();
    for (k, readings) in key_on.readings.iter().enumerate() {
        // zeroing, then waiting on the tick that completes it
        let phase = if k + 1 == zeroing {
            phase::WAITING
        } else {
            phase::ZEROING
        };
        v.push((&first_kit, readings, idle), (0, phase, &neutral));
    }
    let held = crane_core::OperatorInputs {
        enable: true,
        start: true,
        ..Default::default()
    };
    // the rest at the plan's start, valves neutral
    for (readings, kit) in rec.rest_readings.iter().zip(&rec.rest_kit_counts) {
        v.push((kit, readings, held), (0, phase::RESTING, &neutral));
    }
    for (k, ((readings, kit), u)) in rec
        .readings
        .iter()
        .zip(&rec.kit_counts)
        .zip(&rec.commands)
        .enumerate()
    {
        let commands = u.map(crane_core::ValveCommand::from_f64);
        v.push(
            (kit, readings, held),
            (k as u32, phase::TRACKING, &commands),
        );
    }
    // the tick after the last row: the session finishes, valves neutral
    let last = rec
        .states
        .last()
        .ok_or_else(|| SimError::Invalid("an empty tracking session".into()))?;
    let kit = rec.kit_counts.last().copied().unwrap_or_default();
    let oil_c = plant.hydraulics.params.oil_temperature();
    let readings = sensors.read(last, oil_c);
    v.push(
        (&kit, &readings, held),
        (rows as u32, phase::FINISHED, &neutral),
    );
    let CommissioningRecords { input, expected } = v;
    Ok(CommissioningVector {
        input,
        expected,
        rows,
        request,
        log,
    })
}
