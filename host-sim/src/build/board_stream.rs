//! The commissioning board's stream, decoded on the host: each tick's
//! record as the firmware logs it over defmt (`crane_firmware::log::record`:
//! `commissioning record ROW PHASE KIT×4 PRESSURE×8 OIL COMMAND×4`, and
//! before a session's first tracking record `commissioning zero Q8×8`,
//! the key-on zeroing's averages), and each play tick's
//! (`crane_firmware::log::play_record`: `commissioning play zero Q8×8` at
//! each play's power-up, then `commissioning play STATE SAMPLE KIT×4
//! PRESENT ESTIMATE×4 FILTERED_DP×4 LOAD PRESSURE×8 OIL VALVE×4 FAULT×3`),
//! read from the raw defmt frames with `defmt-decoder` against the
//! firmware's ELF, then turned into a tracking session ([`tracking_log`])
//! or play sessions ([`play_logs`]) that `recording::write_tracking` and
//! `write_play` write as the simulator's are written (`crane-sim recording
//! import` and `import-plays`).

use crane_core::commissioning::{TrackingPlan, REST_TICKS};
use crane_core::vector;
use crane_core::{JointPos, Kilograms, MotionTable, State, ValveCommand};
use defmt_decoder::{DecodeError, Table};

use crate::build::commissioning::kit_positions;
use crate::build::sessions::{
    interpolated, max_play_ticks, play_len, RunRequest, SessionLog, SessionTick, TrackingLog,
    TrackingTick, DEFAULT_START_TICK, PLAY_TAIL_TICKS,
};
use crate::error::SimError;

/// The record line's prefix.
const RECORD: &str = "commissioning record ";
/// The key-on zero line's prefix.
const ZERO: &str = "commissioning zero ";
/// A play's key-on zero line's prefix: the start of a play (one power-up).
const PLAY_ZERO: &str = "commissioning play zero ";
/// A play record line's prefix.
const PLAY: &str = "commissioning play ";

use crane_core::commissioning::phase::{FINISHED, RESTING, STOPPED, TRACKING};

/// One commissioning tick as the board streamed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamRecord {
    /// The plan row played (or the next one).
    pub row: u32,
    /// The session's phase code: 0 waiting, 1 tracking, 2 finished, 3
    /// stopped, 4 zeroing, 5 resting.
    pub phase: u8,
    /// The kit's counts.
    pub kit: [u16; 4],
    /// The pressure channels' counts.
    pub pressures: [u16; 8],
    /// The oil transmitter's counts.
    pub oil: u16,
    /// The valve commands (raw Q15).
    pub commands: [i16; 4],
}

/// One play tick as the board streamed it (`crane_firmware::log::play_record`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlayStreamRecord {
    /// The controller's state code (`crane_core::vector::state_code`).
    pub state: u8,
    /// The table sample (0 when not running).
    pub sample: u32,
    /// The kit's counts.
    pub kit: [u16; 4],
    /// The estimate's joints (raw Q16), if there was one.
    pub estimate: Option<[i32; 4]>,
    /// The filtered ΔP per actuator \[Pa\].
    pub filtered_dp: [i32; 4],
    /// The tip mass estimated at rest (raw `Kilograms`).
    pub load_raw: i32,
    /// The pressure channels' counts.
    pub pressures: [u16; 8],
    /// The oil transmitter's counts.
    pub oil: u16,
    /// The valve commands (raw Q15).
    pub valves: [i16; 4],
    /// The fault's kind, index and value (`crane_core::vector::fault_code`;
    /// kind 0: none).
    pub fault: (u8, u8, u32),
}

/// One play in a stream: the key-on zero that started it, and its records.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StreamPlay {
    /// Every channel's vented average, 1/256 counts.
    pub zero_q8: [u32; 8],
    /// Its records, in order.
    pub records: Vec<PlayStreamRecord>,
}

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// The commissioning records, in order.
    pub records: Vec<StreamRecord>,
    /// The plays, each from its key-on zero line on.
    pub plays: Vec<StreamPlay>,
    /// The key-on zero lines (every channel's vented average, 1/256
    /// counts), each with the number of records before it.
    pub zeros: Vec<(usize, [u32; 8])>,
    /// The other log lines (boot, phase changes, costs).
    pub other_lines: Vec<String>,
}

/// The numbers of a record line after its prefix.
fn parse_record(text: &str) -> Option<StreamRecord> {
    let words: Vec<&str> = text.split(' ').collect();
    if words.len() != 19 {
        return None;
    }
    let u = |i: usize| words.get(i)?.parse::<u16>().ok();
    let i = |k: usize| words.get(k)?.parse::<i16>().ok();
    Some(StreamRecord {
        row: words.first()?.parse().ok()?,
        phase: words.get(1)?.parse().ok()?,
        kit: [u(2)?, u(3)?, u(4)?, u(5)?],
        pressures: [u(6)?, u(7)?, u(8)?, u(9)?, u(10)?, u(11)?, u(12)?, u(13)?],
        oil: u(14)?,
        commands: [i(15)?, i(16)?, i(17)?, i(18)?],
    })
}

/// The numbers of a play record line after its prefix.
fn parse_play(text: &str) -> Option<PlayStreamRecord> {
    let w: Vec<i64> = text
        .split(' ')
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    if w.len() != 32 {
        return None;
    }
    fn at<T: TryFrom<i64>>(w: &[i64], i: usize) -> Option<T> {
        T::try_from(*w.get(i)?).ok()
    }
    fn array<T: TryFrom<i64> + Copy + Default, const N: usize>(
        w: &[i64],
        from: usize,
    ) -> Option<[T; N]> {
        let mut a = [T::default(); N];
        for (k, v) in a.iter_mut().enumerate() {
            *v = at(w, from + k)?;
        }
        Some(a)
    }
    Some(PlayStreamRecord {
        state: at(&w, 0)?,
        sample: at(&w, 1)?,
        kit: array(&w, 2)?,
        estimate: match at::<u8>(&w, 6)? {
            0 => None,
            1 => Some(array(&w, 7)?),
            _ => return None,
        },
        filtered_dp: array(&w, 11)?,
        load_raw: at(&w, 15)?,
        pressures: array(&w, 16)?,
        oil: at(&w, 24)?,
        valves: array(&w, 25)?,
        fault: (at(&w, 29)?, at(&w, 30)?, at(&w, 31)?),
    })
}

/// The numbers of a zero line after its prefix.
fn parse_zero(text: &str) -> Option<[u32; 8]> {
    let words: Vec<u32> = text
        .split(' ')
        .map(|w| w.parse().ok())
        .collect::<Option<_>>()?;
    words.try_into().ok()
}

/// Decodes the raw defmt `stream` with the defmt table of the firmware
/// `elf` that sent it.
pub fn decode(stream: &[u8], elf: &[u8]) -> Result<Decoded, SimError> {
    let table = Table::parse(elf)
        .map_err(|e| SimError::Invalid(format!("firmware ELF: {e}")))?
        .ok_or_else(|| {
            SimError::Invalid("firmware ELF: no defmt table (built without defmt?)".into())
        })?;
    let mut decoder = table.new_stream_decoder();
    let mut out = Decoded::default();
    let mut frames = 0usize;
    // fed a chunk at a time: the decoder keeps the bytes not yet decoded,
    // and the whole stream at once made each frame's decode copy the rest
    // (21 s for a 10 MB stream of 100 plays; 4 KiB chunks: linear)
    for chunk in stream.chunks(STREAM_CHUNK) {
        decoder.received(chunk);
        loop {
            match decoder.decode() {
                Ok(frame) => {
                    out.take(&frame.display_message().to_string(), frames)?;
                    frames += 1;
                }
                Err(DecodeError::UnexpectedEof) => break,
                Err(DecodeError::Malformed) => {
                    return Err(SimError::Invalid(format!(
                        "stream: a malformed defmt frame after {frames} frames (another firmware's ELF, or bytes lost)"
                    )))
                }
            }
        }
    }
    Ok(out)
}

/// Bytes handed to the defmt decoder at a time.
const STREAM_CHUNK: usize = 4096;

impl Decoded {
    /// Takes the decoded line `text` of frame `frame_no`: a play's zero or
    /// record, a tracking record or zero, or another line.
    fn take(&mut self, text: &str, frame_no: usize) -> Result<(), SimError> {
        let unparsed = |what: &str| {
            SimError::Invalid(format!(
                "stream frame {frame_no}: a {what} line that does not parse: {text:?}"
            ))
        };
        if let Some(rest) = text.strip_prefix(PLAY_ZERO) {
            let zero = parse_zero(rest).ok_or_else(|| unparsed("play zero"))?;
            self.plays.push(StreamPlay {
                zero_q8: zero,
                records: Vec::new(),
            });
        } else if let Some(rest) = text.strip_prefix(PLAY) {
            let record = parse_play(rest).ok_or_else(|| unparsed("play record"))?;
            self.plays
                .last_mut()
                .ok_or_else(|| {
                    SimError::Invalid(format!(
                        "stream frame {frame_no}: a play record before any play's key-on zero line (capture from power-up)"
                    ))
                })?
                .records
                .push(record);
        } else if let Some(rest) = text.strip_prefix(RECORD) {
            self.records
                .push(parse_record(rest).ok_or_else(|| unparsed("record"))?);
        } else if let Some(rest) = text.strip_prefix(ZERO) {
            let zero = parse_zero(rest).ok_or_else(|| unparsed("zero"))?;
            self.zeros.push((self.records.len(), zero));
        } else {
            self.other_lines.push(text.to_string());
        }
        Ok(())
    }
}

/// The tracking session the `stream` is, for `plan`: the key-on zero sent
/// with the session's first record, its rest ticks (phase 5,
/// `REST_TICKS` of them), its tracking ticks' kit counts and the positions
/// they read, the pressure counts and the commands; refused with one line
/// if the session did not rest, track every row in order and finish, or
/// its zero is not there.
pub fn tracking_log(stream: &Decoded, plan: &TrackingPlan<'_>) -> Result<TrackingLog, SimError> {
    let records = &stream.records;
    let invalid = |why: String| Err(SimError::Invalid(format!("stream: {why}")));
    let Some(first) = records
        .iter()
        .position(|r| r.phase == RESTING || r.phase == TRACKING)
    else {
        return invalid(format!(
            "cut short after 0 of {} rows (no session started: {} records)",
            plan.rows(),
            records.len()
        ));
    };
    let Some(&(_, key_on_zero_q8)) = stream.zeros.iter().find(|(at, _)| *at == first) else {
        return invalid(format!(
            "no key-on zero line with the session's first record (record {first}): capture from before start"
        ));
    };
    let rest: Vec<&StreamRecord> = records.iter().filter(|r| r.phase == RESTING).collect();
    let tracked: Vec<&StreamRecord> = records.iter().filter(|r| r.phase == TRACKING).collect();
    for (k, r) in tracked.iter().enumerate() {
        if r.row as usize != k {
            return invalid(format!(
                "tracking record {k} is of row {} (rows dropped or repeated)",
                r.row
            ));
        }
    }
    match records
        .iter()
        .find(|r| r.phase == FINISHED || r.phase == STOPPED)
    {
        Some(r) if r.phase == FINISHED => {}
        Some(r) => {
            return invalid(format!(
                "the session stopped at row {} of {}",
                r.row,
                plan.rows()
            ))
        }
        None => {
            return invalid(format!(
                "cut short after {} of {} rows (no finished record)",
                tracked.len(),
                plan.rows()
            ))
        }
    }
    if rest.len() != usize::from(REST_TICKS) {
        return invalid(format!(
            "{} rest records, a session rests {REST_TICKS} ticks before it tracks",
            rest.len()
        ));
    }
    if tracked.len() != plan.rows() as usize {
        return invalid(format!(
            "{} rows tracked, the plan has {}",
            tracked.len(),
            plan.rows()
        ));
    }
    let tick = |r: &&StreamRecord| TrackingTick {
        q: kit_positions(plan.kit(), &r.kit),
        kit_counts: r.kit,
        counts: r.pressures,
        command: r.commands.map(|c| ValveCommand::from_raw(c).to_f64()),
    };
    Ok(TrackingLog {
        period_s: f64::from(plan.period_us()) * 1e-6,
        key_on_zero_q8,
        rest: rest.iter().map(tick).collect(),
        ticks: tracked.iter().map(tick).collect(),
    })
}

/// The play sessions `stream` holds, one per request of `requests` in
/// order, of `table` (unsigned) with the kit of `plan`: each play's records
/// from its key-on zero line, cut where every play session ends
/// (`sessions::play_len`, as the simulator's), its positions read from the
/// kit's counts through the plan's kit channels and its nominal positions
/// from the table. Refused with one line naming the play if the stream
/// holds another number of plays than were asked, a play is cut short, or
/// a play was stopped (a commissioning rule, the operator, a failed output
/// or a late tick: its recording would not be the play asked for).
pub fn play_logs(
    stream: &Decoded,
    plan: &TrackingPlan<'_>,
    table: &MotionTable<'_>,
    requests: &[RunRequest],
) -> Result<Vec<SessionLog>, SimError> {
    if stream.plays.len() != requests.len() {
        return Err(SimError::Invalid(format!(
            "stream: {} plays (key-on zero lines), {} asked",
            stream.plays.len(),
            requests.len()
        )));
    }
    let samples = table.header().sample_count as usize;
    let is_ended = |r: &PlayStreamRecord| {
        matches!(
            vector::state_from_code(r.state),
            Ok(State::Finished | State::Aborted)
        )
    };
    let mut logs = Vec::with_capacity(requests.len());
    for (i, (play, request)) in stream.plays.iter().zip(requests).enumerate() {
        let invalid = |why: String| {
            SimError::Invalid(format!(
                "stream: play {i} ({} {}): {why}",
                request.kind.name(),
                request.index
            ))
        };
        let most = max_play_ticks(samples, DEFAULT_START_TICK, request.rest_only);
        let len = play_len(most, |k| play.records.get(k).is_some_and(is_ended));
        let records = play.records.get(..len).ok_or_else(|| {
            invalid(format!(
                "cut short after {} ticks, before the session's end ({PLAY_TAIL_TICKS} ticks finished or aborted, or {most} ticks)",
                play.records.len()
            ))
        })?;
        let mut ticks = Vec::with_capacity(len);
        for (k, r) in records.iter().enumerate() {
            let state =
                vector::state_from_code(r.state).map_err(|e| invalid(format!("tick {k}: {e}")))?;
            let (kind, index, value) = r.fault;
            if state == State::Aborted {
                let fault = vector::fault_from_code(kind, index, value)
                    .ok()
                    .flatten()
                    .map_or_else(|| format!("fault code {kind}"), |f| f.to_string());
                return Err(invalid(format!(
                    "stopped at tick {k} (sample {}): {fault}",
                    r.sample
                )));
            }
            ticks.push(session_tick(r, state, plan, table));
        }
        logs.push(SessionLog { ticks });
    }
    Ok(logs)
}

/// One play tick as the simulator's play session records it.
fn session_tick(
    r: &PlayStreamRecord,
    state: State,
    plan: &TrackingPlan<'_>,
    table: &MotionTable<'_>,
) -> SessionTick {
    let sample = (state == State::Running).then_some(r.sample);
    SessionTick {
        state,
        sample,
        q: kit_positions(plan.kit(), &r.kit),
        kit_counts: r.kit,
        q_nominal: sample
            .map(|i| interpolated(table, i, |row| table.nominal_row(row).map(JointPos::to_f64))),
        estimate: r
            .estimate
            .map(|e| e.map(|q| JointPos::from_raw(q).to_f64())),
        filtered_dp: r.filtered_dp,
        load: Kilograms::from_raw(r.load_raw),
        counts: r.pressures,
        oil_counts: r.oil,
        valves: r.valves.map(|c| ValveCommand::from_raw(c).to_f64()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_line_parses_and_a_short_one_does_not() {
        let r = parse_record("7 1 1 2 3 4 10 11 12 13 14 15 16 17 900 -5 6 -32767 32767").unwrap();
        assert_eq!(r.row, 7);
        assert_eq!(r.kit, [1, 2, 3, 4]);
        assert_eq!(r.pressures, [10, 11, 12, 13, 14, 15, 16, 17]);
        assert_eq!((r.oil, r.commands), (900, [-5, 6, -32767, 32767]));
        assert_eq!(parse_record("7 1 1 2 3"), None);
        assert_eq!(
            parse_record("7 1 1 2 3 4 10 11 12 13 14 15 16 17 900 -5 6 -32767 x"),
            None
        );
        assert_eq!(
            parse_zero("104960 1 2 3 4 5 6 4294967295"),
            Some([104960, 1, 2, 3, 4, 5, 6, u32::MAX])
        );
        assert_eq!(parse_zero("1 2 3 4 5 6 7"), None);
        assert_eq!(parse_zero("1 2 3 4 5 6 7 -8"), None);
    }

    /// The stream records a board would send for the simulator's play of
    /// the parabola (the replay's outputs and inputs, the kit's counts),
    /// with a plan whose kit is the simulator's, and the session the
    /// simulator recorded.
    fn simulated_play(request: &RunRequest) -> (StreamPlay, Vec<u8>, Vec<u8>, SessionLog) {
        use crate::build::commissioning::Kit;
        use crane_core::commissioning::encode::{encode, PlanSpec};
        use crane_core::commissioning::{JointTracking, PlanRow};
        let crane = crane_motions::crane::Crane::umea_lab();
        let nominal = crate::params::PlantParams::default_lab();
        let model = crate::sim::plant::Plant::new(&nominal, &crane);
        let lab = crate::sim::cranes::build("lab", &nominal, &crane).unwrap();
        let settings = crate::build::bake::BakeSettings::default();
        let library = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library");
        let table = crate::build::signing::read_table(&library.join("parabola.bin")).unwrap();
        let sim = crate::sim::sim_sessions::SimSessions {
            model: &model,
            crane: &lab,
            settings: &settings,
        };
        let (log, kit): (_, Kit) = sim.play_replay(&table, request).unwrap();
        let session = crate::sim::sim_sessions::session_log(&log, &kit);
        let records = log
            .ticks
            .iter()
            .zip(&session.ticks)
            .map(|(t, s)| PlayStreamRecord {
                state: vector::state_code(t.output.status.state),
                sample: t.output.status.sample,
                kit: s.kit_counts,
                estimate: t.output.status.estimate.map(|e| e.joints.map(|j| j.raw())),
                filtered_dp: t.filtered_dp,
                load_raw: t.load.raw(),
                pressures: t.counts,
                oil: t.oil_counts,
                valves: t.output.valves.map(|v| v.raw()),
                fault: t.output.status.fault.map_or((0, 0, 0), vector::fault_code),
            })
            .collect();
        let plan = encode(&PlanSpec {
            period_us: 10_000,
            fingerprint: [0; 16],
            position_gain: 0,
            integral_gain: 0,
            integral_limit: 0,
            damping_low_pass: 0,
            joints: [JointTracking {
                overlap: 0,
                damping: 0,
                per_speed: [1 << 24; 2],
                following_error: 1 << 15,
            }; 4],
            kit: kit.channels,
            rows: vec![
                PlanRow {
                    q: [JointPos::from_raw(0); 4],
                    v: [0; 4],
                    arm: [1 << 24; 4],
                };
                2
            ],
        })
        .unwrap();
        let play = StreamPlay {
            zero_q8: [0; 8],
            records,
        };
        (play, plan, table, session)
    }

    fn request(rest_only: bool) -> RunRequest {
        RunRequest {
            kind: crate::build::sessions::SessionKind::Calibration,
            index: 3,
            seed: 17,
            start: [0.0, 0.01, -0.01, 0.005],
            rest_only,
            conditions: crate::build::sessions::RunConditions::AsIs,
        }
    }

    /// A board's play records (the simulator's play, streamed as a board
    /// streams it, with 30 ticks more after the end as a board streams on)
    /// become exactly the simulator's session, cut where the simulator's
    /// ends; another count of plays, a play cut short and a stopped play
    /// are refused naming the play.
    #[test]
    fn streamed_plays_are_the_simulators_sessions_and_bad_ones_are_refused() {
        for rest_only in [false, true] {
            let request = request(rest_only);
            let (mut play, plan, table, session) = simulated_play(&request);
            let plan = TrackingPlan::parse(&plan).unwrap();
            let table = MotionTable::parse(&table).unwrap();
            let last = *play.records.last().unwrap();
            play.records.extend(std::iter::repeat_n(last, 30));
            let stream = Decoded {
                plays: vec![play.clone()],
                ..Decoded::default()
            };
            let logs = play_logs(&stream, &plan, &table, &[request]).unwrap();
            assert_eq!(logs, vec![session.clone()], "rest only: {rest_only}");
            let e = play_logs(&stream, &plan, &table, &[request, request]).unwrap_err();
            assert_eq!(
                e.to_string(),
                "stream: 1 plays (key-on zero lines), 2 asked"
            );
            let mut short = stream.clone();
            short.plays[0].records.truncate(session.ticks.len() - 1);
            let e = play_logs(&short, &plan, &table, &[request]).unwrap_err();
            assert_eq!(
                e.to_string(),
                format!(
                    "stream: play 0 (calibration 3): cut short after {} ticks, before the session's end (51 ticks finished or aborted, or {} ticks)",
                    session.ticks.len() - 1,
                    if rest_only { 200 } else { table.header().sample_count + 400 }
                )
            );
        }
        let request = request(false);
        let (mut play, plan, table, _) = simulated_play(&request);
        let plan = TrackingPlan::parse(&plan).unwrap();
        let table = MotionTable::parse(&table).unwrap();
        // the kit's following-error rule stopped the play at tick 400
        let (kind, index, value) = vector::fault_code(crane_core::Fault::KitFollowingError {
            joint: 2,
            deviation: 3277,
        });
        for r in &mut play.records[400..] {
            r.state = vector::state_code(State::Aborted);
            r.fault = (kind, index, value);
        }
        let stream = Decoded {
            plays: vec![play],
            ..Decoded::default()
        };
        let e = play_logs(&stream, &plan, &table, &[request]).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "stream: play 0 (calibration 3): stopped at tick 400 (sample {}): joint 2's commissioning-kit position is 0.0500 rad/m off the table's nominal, beyond the plan's following-error limit",
                stream.plays[0].records[400].sample
            )
        );
    }

    #[test]
    fn a_play_record_line_parses_and_a_bad_one_does_not() {
        let line = "2 17 1 2 3 4 1 -5 6 7 8 100 -200 300 -400 65536 10 11 12 13 14 15 16 17 900 -5 6 -32767 32767 0 0 0";
        let r = parse_play(line).unwrap();
        assert_eq!((r.state, r.sample, r.kit), (2, 17, [1, 2, 3, 4]));
        assert_eq!(r.estimate, Some([-5, 6, 7, 8]));
        assert_eq!(r.filtered_dp, [100, -200, 300, -400]);
        assert_eq!(r.load_raw, 65536);
        assert_eq!(r.pressures, [10, 11, 12, 13, 14, 15, 16, 17]);
        assert_eq!(
            (r.oil, r.valves, r.fault),
            (900, [-5, 6, -32767, 32767], (0, 0, 0))
        );
        let absent = line.replacen(" 1 -5 6 7 8 ", " 0 0 0 0 0 ", 1);
        assert_eq!(parse_play(&absent).unwrap().estimate, None);
        // a presence flag of 2, a pressure beyond u16, a word short
        assert_eq!(parse_play(&line.replacen(" 1 -5 ", " 2 -5 ", 1)), None);
        assert_eq!(
            parse_play(&line.replacen(" 17 900 ", " 70000 900 ", 1)),
            None
        );
        assert_eq!(parse_play(line.rsplit_once(' ').unwrap().0), None);
    }
}
