//! Recordings of a bake's sessions (`core/RECORDING.md`): one MCAP file per
//! session, JSON messages with a JSON Schema per channel — `/session` (one
//! message: what the session is, for which plan and crane, what was asked
//! of it) and `/tick` (one message per controller tick: what a board with a
//! commissioning kit records). [`Recorder`] writes the sessions another
//! source serves (`crane-sim record`: the simulator's); [`Recorded`] serves
//! them from the files (`crane-sim build`), refusing a bad recording with
//! one line naming the session, the tick and the reason.
//!
//! A session's file name says what it is: `tracking-LL-R.mcap` for session R of load
//! point LL, `KIND-TTTTTTTTTTTT-NNNN.mcap` for play NNNN of the table whose
//! SHA-256 starts with TTTTTTTTTTTT (a trim table's calibration plays two
//! tables, the oil points' second pass another).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crane_core::{Kilograms, MotionTable, State};
use mcap::records::MessageHeader;
use mcap::{WriteOptions, Writer};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::build::commissioning::{kit_positions, Kit};
use crate::build::digest::{hex, sha256_hex};
use crate::build::sessions::{
    parse_table, CraneDescription, RunRequest, SessionKind, SessionLog, SessionTick, Sessions,
    TrackRequest, TrackingLog, TrackingTick, DEFAULT_START_TICK, SENSOR_CALIBRATION,
};
use crate::error::SimError;
use crane_core::commissioning::TrackingPlan;
use crane_core::zeroing::{check_averages, vented_pascal, ZeroRefusal};
use crane_core::JointPos;

/// The recording format's version (`/session`'s `format`).
pub const FORMAT: u32 = 2;

/// Largest miss of the planned start a play may show at its first tick
/// [rad, m]: a quarter of the calibration starts' ±0.02 spread, and three
/// times a commissioning kit's inclinometer accuracy (±0.1° ≈ 0.0017 rad).
/// The simulator's plays start exactly where asked.
pub const START_MISS: f64 = 0.005;

/// A reading held to the bit for this many ticks (1 s at 100 Hz) while the
/// plan moves that joint by more than [`STUCK_MOTION`] is a stuck sensor.
pub const STUCK_TICKS: usize = 100;

/// Planned motion over [`STUCK_TICKS`] above which a constant reading is
/// stuck [rad, m]: 0.01 rad is about 6 counts of a 12-bit inclinometer
/// over ±90°.
pub const STUCK_MOTION: f64 = 0.01;

/// A reading may move at most this factor times the joint's velocity limit
/// over one tick, plus [`JUMP_FLOOR`]: beyond it the sensor jumped (a
/// loose connector, a draw-wire that slipped).
pub const JUMP_FACTOR: f64 = 3.0;

/// Floor of the jump limit [rad, m]: a sensor's noise and quantization
/// (12 bits over ±90° is 0.0008 rad).
pub const JUMP_FLOOR: f64 = 0.002;

/// What `/session` says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionHeader {
    /// [`FORMAT`].
    pub format: u32,
    /// What the session is for.
    pub kind: SessionKind,
    /// The crane's label (`lab`, `fleet:3`, a plant file).
    pub crane: String,
    /// The bake's provenance fingerprint (hex): the plan, the crane and
    /// the settings the session belongs to.
    pub fingerprint: String,
    /// SHA-256 (hex) of the table played; `None` for a tracking session.
    pub table_sha256: Option<String>,
    /// The tracking asked for (tracking sessions).
    pub track: Option<TrackRequest>,
    /// The play asked for (every other session).
    pub play: Option<RunRequest>,
    /// A tracking session's key-on zeroing: every pressure channel's
    /// vented average in 1/256 counts (`crane_core::zeroing`).
    pub key_on_zero_q8: Option<[u32; 8]>,
    /// A tracking session's rest before the motion: its first `rest_ticks`
    /// `/tick` messages (`crane_core::commissioning::REST_TICKS`).
    pub rest_ticks: Option<usize>,
    /// Controller tick period \[µs\].
    pub period_us: u32,
    /// Ticks recorded.
    pub ticks: usize,
}

/// One `/tick` message of a tracking session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct TrackingRecord {
    tick: usize,
    t: f64,
    q: [f64; 4],
    kit_counts: [u16; 4],
    counts: [u16; 8],
    command: [f64; 4],
}

/// One `/tick` message of a play.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PlayRecord {
    tick: usize,
    t: f64,
    state: String,
    sample: Option<u32>,
    q: [f64; 4],
    kit_counts: [u16; 4],
    q_nominal: Option<[f64; 4]>,
    estimate: Option<[f64; 4]>,
    filtered_dp: [i32; 4],
    load_raw: i32,
    counts: [u16; 8],
    oil_counts: u16,
    valves: [f64; 4],
}

fn state_named(name: &str) -> Option<State> {
    [
        State::Idle,
        State::Armed,
        State::Running,
        State::Finished,
        State::Aborted,
    ]
    .into_iter()
    .find(|s| s.name() == name)
}

/// The JSON Schemas of `/session` and of a session kind's `/tick`.
fn schemas(tracking: bool) -> (serde_json::Value, serde_json::Value) {
    let numbers = |n: usize, d: &str| json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": d});
    let session = json!({
        "title": "session", "type": "object",
        "description": "what the session is, for which plan and crane, and what was asked of it (core/RECORDING.md)",
        "properties": {
            "format": {"type": "integer", "description": "recording format version (2)"},
            "kind": {"type": "string", "enum": ["tracking", "load-fit", "calibration", "start-check", "validation", "oil-point"]},
            "crane": {"type": "string"},
            "fingerprint": {"type": "string", "description": "the bake's provenance fingerprint, hex"},
            "table_sha256": {"type": ["string", "null"], "description": "SHA-256 of the table (a play) or the commissioning plan (tracking) played, hex"},
            "track": {"type": ["object", "null"]},
            "play": {"type": ["object", "null"]},
    "rest_ticks": {"type": ["integer", "null"], "description": "a tracking session's rest at the plan's start before the motion, valves neutral: its first rest_ticks /tick messages"},
            "key_on_zero_q8": {"type": ["array", "null"], "items": {"type": "integer", "minimum": 0}, "minItems": 8, "maxItems": 8, "description": "a tracking session's key-on zeroing: each pressure channel's vented average [1/256 counts]"},
            "period_us": {"type": "integer", "description": "tick period [µs]"},
            "ticks": {"type": "integer"}
        },
        "required": ["format", "kind", "crane", "fingerprint", "period_us", "ticks"]
    });
    let tick = if tracking {
        json!({
            "title": "tracking tick", "type": "object",
            "properties": {
                "tick": {"type": "integer"}, "t": {"type": "number", "description": "time [s]"},
                "q": numbers(4, "position sensors q1..q3 [rad], q4 [m], from kit_counts by the plan's kit channels"),
                "kit_counts": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 65520}, "minItems": 4, "maxItems": 4, "description": "the commissioning kit's counts (16 summed 12-bit conversions)"},
                "counts": {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 65535}, "minItems": 8, "maxItems": 8, "description": "raw pressure counts A0,B0,A1,B1,.."},
                "command": numbers(4, "valve commands -1..1 applied during the tick")
            },
            "required": ["tick", "t", "q", "kit_counts", "counts", "command"]
        })
    } else {
        json!({
            "title": "play tick", "type": "object",
            "properties": {
                "tick": {"type": "integer"}, "t": {"type": "number", "description": "time [s]"},
                "state": {"type": "string", "enum": ["idle", "armed", "running", "finished", "aborted"]},
                "sample": {"type": ["integer", "null"]},
                "q": numbers(4, "position sensors q1..q3 [rad], q4 [m]"),
                "q_nominal": {"type": ["array", "null"], "items": {"type": "number"}},
                "estimate": {"type": ["array", "null"], "items": {"type": "number"}},
                "filtered_dp": numbers(4, "the controller's filtered ΔP [Pa]"),
                "load_raw": {"type": "integer", "description": "the controller's tip mass estimate (crane_core::Kilograms raw)"},
                "counts": numbers(8, "raw pressure counts"),
                "oil_counts": {"type": "integer"},
                "valves": numbers(4, "valve commands -1..1")
            },
            "required": ["tick", "t", "state", "q", "filtered_dp", "load_raw", "counts", "oil_counts", "valves"]
        })
    };
    (session, tick)
}

/// Writes one session: its header, then each tick's message.
fn write_session<T: Serialize>(
    path: &Path,
    header: &SessionHeader,
    ticks: impl Iterator<Item = T>,
) -> Result<(), SimError> {
    let err = |source: mcap::McapError| {
        SimError::Invalid(format!(
            "{}: cannot write the recording: {source}",
            path.display()
        ))
    };
    let tmp = crane_motions::output::temp_beside(path)?;
    let file = tmp.as_file().try_clone().map_err(crate::error::file_error(
        path,
        "cannot create the recording",
    ))?;
    let mut w: Writer<BufWriter<std::fs::File>> = WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .create(BufWriter::new(file))
        .map_err(err)?;
    let (session_schema, tick_schema) = schemas(header.kind == SessionKind::Tracking);
    let s = w
        .add_schema(
            "session",
            "jsonschema",
            session_schema.to_string().as_bytes(),
        )
        .map_err(err)?;
    let session = w
        .add_channel(s, "/session", "json", &BTreeMap::new())
        .map_err(err)?;
    let s = w
        .add_schema("tick", "jsonschema", tick_schema.to_string().as_bytes())
        .map_err(err)?;
    let tick = w
        .add_channel(s, "/tick", "json", &BTreeMap::new())
        .map_err(err)?;
    let message = |channel_id, sequence, ns| MessageHeader {
        channel_id,
        sequence,
        log_time: ns,
        publish_time: ns,
    };
    let text = |e: serde_json::Error| {
        SimError::Invalid(format!(
            "{}: cannot encode the recording: {e}",
            path.display()
        ))
    };
    w.write_to_known_channel(
        &message(session, 0, 0),
        &serde_json::to_vec(header).map_err(text)?,
    )
    .map_err(err)?;
    let period_ns = u64::from(header.period_us) * 1000;
    for (k, t) in ticks.enumerate() {
        let seq = u32::try_from(k + 1).unwrap_or(u32::MAX);
        w.write_to_known_channel(
            &message(tick, seq, k as u64 * period_ns),
            &serde_json::to_vec(&t).map_err(text)?,
        )
        .map_err(err)?;
    }
    w.finish().map_err(err)?;
    drop(w);
    Ok(crane_motions::output::persist(tmp, path)?)
}

/// A session read back: its header and its `/tick` messages' JSON.
fn read_session(path: &Path) -> Result<(SessionHeader, Vec<Vec<u8>>), SimError> {
    let bytes = crate::error::read_file(path)?;
    let bad = |why: String| SimError::Invalid(format!("recording {}: {why}", path.display()));
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| bad(format!("not a readable MCAP file: {e}")))?;
    let mut header = None;
    let mut ticks = Vec::new();
    for m in stream {
        let m = m.map_err(|e| bad(format!("not a readable MCAP file: {e}")))?;
        match m.channel.topic.as_str() {
            "/session" => {
                header = Some(
                    serde_json::from_slice::<SessionHeader>(&m.data)
                        .map_err(|e| bad(format!("/session: {e}")))?,
                )
            }
            "/tick" => ticks.push(m.data.into_owned()),
            other => return Err(bad(format!("unknown channel {other}"))),
        }
    }
    let header = header.ok_or_else(|| bad("no /session message".into()))?;
    if header.format != FORMAT {
        return Err(bad(format!(
            "format {}, this build reads {FORMAT}",
            header.format
        )));
    }
    Ok((header, ticks))
}

/// Where the sessions of one bake live, and what they must belong to.
#[derive(Debug, Clone)]
pub struct SessionDir {
    /// The folder of the session files.
    pub dir: PathBuf,
    /// The crane's label.
    pub crane: String,
    /// The bake's provenance fingerprint.
    pub fingerprint: [u8; crane_core::table::FINGERPRINT_LEN],
}

impl SessionDir {
    /// Where the tracking session of `request` is.
    pub fn tracking_path(&self, request: &TrackRequest) -> PathBuf {
        self.dir.join(format!(
            "tracking-{:02}-{}.mcap",
            request.load_point, request.repeat
        ))
    }

    /// Where the play `request` of `table` (unsigned) is.
    pub fn play_path(&self, table: &[u8], request: &RunRequest) -> PathBuf {
        let sha = sha256_hex(table);
        self.dir.join(format!(
            "{}-{}-{:04}.mcap",
            request.kind.name(),
            &sha[..12],
            request.index
        ))
    }

    fn header(&self, kind: SessionKind, period_us: u32, ticks: usize) -> SessionHeader {
        SessionHeader {
            format: FORMAT,
            kind,
            crane: self.crane.clone(),
            fingerprint: hex(&self.fingerprint),
            table_sha256: None,
            track: None,
            play: None,
            key_on_zero_q8: None,
            rest_ticks: None,
            period_us,
            ticks,
        }
    }
}

/// Writes the tracking session `log` of the commissioning plan `plan`
/// (unsigned) under `request` into `to`, named as a build looks for it;
/// returns its path.
pub fn write_tracking(
    to: &SessionDir,
    plan: &[u8],
    request: &TrackRequest,
    log: &TrackingLog,
) -> Result<PathBuf, SimError> {
    let period_us = (log.period_s * 1e6).round() as u32;
    let header = SessionHeader {
        table_sha256: Some(sha256_hex(plan)),
        track: Some(*request),
        key_on_zero_q8: Some(log.key_on_zero_q8),
        rest_ticks: Some(log.rest.len()),
        ..to.header(
            SessionKind::Tracking,
            period_us,
            log.rest.len() + log.ticks.len(),
        )
    };
    let records = log
        .rest
        .iter()
        .chain(&log.ticks)
        .enumerate()
        .map(|(tick, t)| TrackingRecord {
            tick,
            t: tick as f64 * log.period_s,
            q: t.q,
            kit_counts: t.kit_counts,
            counts: t.counts,
            command: t.command,
        });
    let path = to.tracking_path(request);
    write_session(&path, &header, records)?;
    Ok(path)
}

/// A tracking session's key-on zeroing, refused if missing or if a channel
/// vented more than the firmware's `max_zero_offset` from 0 Pa (the board
/// would refuse every start with that zero: a transducer out of its
/// tolerance, or a crane not vented).
fn check_zero(path: &Path, zero: Option<[u32; 8]>) -> Result<[u32; 8], SimError> {
    let zero = zero.ok_or_else(|| refused(path, None, "no key-on zeroing".into()))?;
    let bound = crane_core::SafetyLimits::FIRMWARE.max_zero_offset;
    // (the bound is per channel: the area ratios do not enter it)
    let why = match check_averages(&SENSOR_CALIBRATION, &zero, &crane_core::PLAIN_DP, bound) {
        Ok(_) => return Ok(zero),
        Err(ZeroRefusal::OutOfRange { channel, .. }) => {
            let vented = zero
                .get(usize::from(channel))
                .map_or(0, |avg| vented_pascal(&SENSOR_CALIBRATION, *avg).raw());
            format!(
                "channel {channel} vented at {:.0} kPa, beyond the firmware's ±{:.0} kPa (a transducer out of tolerance, or the crane not vented)",
                f64::from(vented) * 1e-3,
                f64::from(bound.raw()) * 1e-3
            )
        }
        Err(ZeroRefusal::Incomplete) => "incomplete".into(),
    };
    Err(refused(path, None, format!("key-on zeroing: {why}")))
}

/// Serves the sessions of `inner` and writes each into the folder.
pub struct Recorder<'a> {
    /// The source that runs the sessions (the simulator).
    pub inner: &'a dyn Sessions,
    /// Where to write them.
    pub to: SessionDir,
}

impl Sessions for Recorder<'_> {
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError> {
        let log = self.inner.track(plan, request)?;
        write_tracking(&self.to, plan, request, &log)?;
        Ok(log)
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let log = self.inner.play(table, request)?;
        write_play(&self.to, table, request, &log)?;
        Ok(log)
    }
}

/// Writes the play `log` of `table` (unsigned) under `request` into `to`,
/// named as a build looks for it; returns its path.
pub fn write_play(
    to: &SessionDir,
    table: &[u8],
    request: &RunRequest,
    log: &SessionLog,
) -> Result<PathBuf, SimError> {
    let period_us = parse_table(table)?.header().table_period_us;
    let header = SessionHeader {
        table_sha256: Some(sha256_hex(table)),
        play: Some(*request),
        ..to.header(request.kind, period_us, log.ticks.len())
    };
    let records = log.ticks.iter().enumerate().map(|(tick, t)| PlayRecord {
        tick,
        t: tick as f64 * f64::from(period_us) * 1e-6,
        state: t.state.name().to_string(),
        sample: t.sample,
        q: t.q,
        kit_counts: t.kit_counts,
        q_nominal: t.q_nominal,
        estimate: t.estimate,
        filtered_dp: t.filtered_dp,
        load_raw: t.load.raw(),
        counts: t.counts,
        oil_counts: t.oil_counts,
        valves: t.valves,
    });
    let path = to.play_path(table, request);
    write_session(&path, &header, records)?;
    Ok(path)
}

/// What a recorded session is checked against besides its request: the
/// crane's joint limits, end-stop margin and velocity limits.
#[derive(Debug, Clone, Copy)]
pub struct SensorBounds {
    /// Lower joint limits [rad, m].
    pub q_min: [f64; 4],
    /// Upper joint limits [rad, m].
    pub q_max: [f64; 4],
    /// How far past a limit the end stop lets a joint go [rad, m].
    pub margin: f64,
    /// Velocity limits [rad/s, m/s].
    pub qd_max: [f64; 4],
}

impl SensorBounds {
    /// The bounds of `crane` (its joint limits and end stops).
    pub fn of(crane: &CraneDescription<'_>) -> SensorBounds {
        let limits = &crane.kinematics.limits;
        SensorBounds {
            q_min: limits.q_min,
            q_max: limits.q_max,
            margin: crane.params.end_stops.margin,
            qd_max: limits.qd_max,
        }
    }
}

/// Serves the sessions recorded in a folder, each checked: the session the
/// build asks for is there, of this plan and crane, as asked, whole, tick
/// after tick at the table's period, its position sensors neither
/// saturated, stuck nor jumping, and its start where the plan starts.
pub struct Recorded {
    /// The folder and what its sessions must belong to.
    pub from: SessionDir,
    /// The crane's sensor bounds.
    pub bounds: SensorBounds,
    /// The commissioning kit the plays were recorded with (a tracking
    /// session's kit is its commissioning plan's).
    pub kit: Kit,
}

/// Each tick's positions are what the kit's counts read: refused naming
/// the first tick where they are not.
fn check_kit_readings<'r>(
    path: &Path,
    kit: &[crane_core::commissioning::KitChannel; 4],
    readings: impl Iterator<Item = (&'r [f64; 4], &'r [u16; 4])>,
) -> Result<(), SimError> {
    for (k, (q, counts)) in readings.enumerate() {
        for (j, (c, channel)) in counts.iter().zip(kit).enumerate() {
            if !(channel.min_counts..=channel.max_counts).contains(c) {
                return Err(refused(
                    path,
                    Some(k),
                    format!(
                        "kit sensor q{} reads {c} counts, outside its plausible {} … {} (saturated or unplugged)",
                        j + 1,
                        channel.min_counts,
                        channel.max_counts
                    ),
                ));
            }
        }
        let read = kit_positions(kit, counts);
        if read != *q {
            return Err(refused(
                path,
                Some(k),
                format!("positions {q:?} are not what the kit's counts {counts:?} read ({read:?})"),
            ));
        }
    }
    Ok(())
}

/// A recording refused: one line naming the session, the tick (if one) and
/// the reason.
fn refused(path: &Path, tick: Option<usize>, why: String) -> SimError {
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    match tick {
        Some(k) => SimError::Invalid(format!("recording {name}: tick {k}: {why}")),
        None => SimError::Invalid(format!("recording {name}: {why}")),
    }
}

impl Recorded {
    /// The header checked against what the build asks for.
    fn check_header(
        &self,
        path: &Path,
        header: &SessionHeader,
        kind: SessionKind,
        period_us: u32,
        ticks: usize,
    ) -> Result<(), SimError> {
        let fingerprint = hex(&self.from.fingerprint);
        if header.crane != self.from.crane {
            return Err(refused(
                path,
                None,
                format!(
                    "recorded on crane {}, this build is for crane {}",
                    header.crane, self.from.crane
                ),
            ));
        }
        if header.fingerprint != fingerprint {
            return Err(refused(path, None, format!("a recording of another plan, crane or bake (fingerprint {}, this build's {fingerprint})", header.fingerprint)));
        }
        if header.kind != kind {
            return Err(refused(
                path,
                None,
                format!(
                    "a {} session, the build asks for {}",
                    header.kind.name(),
                    kind.name()
                ),
            ));
        }
        if header.period_us != period_us {
            return Err(refused(
                path,
                None,
                format!(
                    "recorded at a {} µs period, the table's is {period_us} µs",
                    header.period_us
                ),
            ));
        }
        if ticks != header.ticks {
            return Err(refused(
                path,
                None,
                format!(
                    "cut short: {ticks} of the {} ticks its header states",
                    header.ticks
                ),
            ));
        }
        Ok(())
    }

    /// Every tick's position sensors checked; `moving` is each tick's
    /// planned position, where the plan says one.
    fn check_positions(
        &self,
        path: &Path,
        q: &[[f64; 4]],
        planned: &dyn Fn(usize) -> Option<[f64; 4]>,
        period_s: f64,
    ) -> Result<(), SimError> {
        let b = &self.bounds;
        let mut held = [0usize; 4];
        let mut held_from: [Option<[f64; 4]>; 4] = [None; 4];
        for (k, now) in q.iter().enumerate() {
            for j in 0..4 {
                let v = now[j];
                if !v.is_finite() || v < b.q_min[j] - b.margin || v > b.q_max[j] + b.margin {
                    return Err(refused(path, Some(k), format!("position sensor q{} reads {v:.4}, outside the joint's range {:.4} … {:.4} with its end stop: saturated or unplugged", j + 1, b.q_min[j] - b.margin, b.q_max[j] + b.margin)));
                }
                if let Some(before) = k.checked_sub(1).map(|p| q[p][j]) {
                    let limit = JUMP_FACTOR * b.qd_max[j] * period_s + JUMP_FLOOR;
                    if (v - before).abs() > limit {
                        return Err(refused(path, Some(k), format!("position sensor q{} jumps {:.4} in one tick, more than the {limit:.4} the joint can move", j + 1, v - before)));
                    }
                    if v.to_bits() == before.to_bits() {
                        held[j] += 1;
                    } else {
                        held[j] = 0;
                        held_from[j] = planned(k);
                    }
                } else {
                    held_from[j] = planned(k);
                }
                if held[j] >= STUCK_TICKS {
                    let moved = match (held_from[j], planned(k)) {
                        (Some(a), Some(b)) => (b[j] - a[j]).abs(),
                        _ => 0.0,
                    };
                    if moved > STUCK_MOTION {
                        return Err(refused(path, Some(k), format!("position sensor q{} stuck at {v:.4} for {} ticks while the plan moves it {moved:.4}", j + 1, held[j])));
                    }
                }
            }
        }
        Ok(())
    }

    /// The tick indices 0, 1, … in order: none dropped or repeated.
    fn check_sequence(path: &Path, ticks: impl Iterator<Item = usize>) -> Result<(), SimError> {
        for (expected, tick) in ticks.enumerate() {
            if tick != expected {
                let why = if tick < expected {
                    format!("tick {tick} repeated (expected {expected})")
                } else {
                    format!("ticks {expected} … {} dropped", tick - 1)
                };
                return Err(refused(path, Some(expected), why));
            }
        }
        Ok(())
    }
}

impl Sessions for Recorded {
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError> {
        let path = self.from.tracking_path(request);
        let (header, messages) = read_session(&path)?;
        let parsed = TrackingPlan::parse(plan)
            .map_err(|e| SimError::Invalid(format!("tracking session: {e}")))?;
        let period_us = parsed.period_us();
        self.check_header(
            &path,
            &header,
            SessionKind::Tracking,
            period_us,
            messages.len(),
        )?;
        if header.table_sha256.as_deref() != Some(sha256_hex(plan).as_str()) {
            return Err(refused(
                &path,
                None,
                "a recording of another commissioning plan".into(),
            ));
        }
        check_request(&path, header.track.as_ref(), request)?;
        let records: Vec<TrackingRecord> = tick_records(&path, &messages)?;
        Self::check_sequence(&path, records.iter().map(|r| r.tick))?;
        let rows = parsed.rows() as usize;
        let rest = header.rest_ticks.ok_or_else(|| {
            refused(
                &path,
                None,
                "no rest_ticks (the rest before the motion)".into(),
            )
        })?;
        if records.len() != rest + rows {
            return Err(refused(
                &path,
                None,
                format!(
                    "cut short: {} ticks, the plan has {rows} after {rest} at rest",
                    records.len()
                ),
            ));
        }
        check_kit_readings(
            &path,
            parsed.kit(),
            records.iter().map(|r| (&r.q, &r.kit_counts)),
        )?;
        // the rest ticks are at the plan's start
        let planned = |k: usize| {
            parsed
                .row(u32::try_from(k.saturating_sub(rest)).ok()?)
                .map(|row| row.q.map(JointPos::to_f64))
        };
        let q: Vec<[f64; 4]> = records.iter().map(|r| r.q).collect();
        let period_s = f64::from(period_us) * 1e-6;
        self.check_positions(&path, &q, &planned, period_s)?;
        if let (Some(first), Some(start)) = (q.first(), planned(0)) {
            check_start(&path, first, &start)?;
        }
        let key_on_zero_q8 = check_zero(&path, header.key_on_zero_q8)?;
        let tick = |r: &TrackingRecord| TrackingTick {
            q: r.q,
            kit_counts: r.kit_counts,
            counts: r.counts,
            command: r.command,
        };
        Ok(TrackingLog {
            period_s,
            key_on_zero_q8,
            rest: records[..rest].iter().map(tick).collect(),
            ticks: records[rest..].iter().map(tick).collect(),
        })
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let path = self.from.play_path(table, request);
        let (header, messages) = read_play_session(&path, request)?;
        let parsed: MotionTable<'_> = parse_table(table)?;
        let period_us = parsed.header().table_period_us;
        self.check_header(&path, &header, request.kind, period_us, messages.len())?;
        if header.table_sha256.as_deref() != Some(sha256_hex(table).as_str()) {
            return Err(refused(&path, None, "a recording of another table".into()));
        }
        check_request(&path, header.play.as_ref(), request)?;
        let records: Vec<PlayRecord> = tick_records(&path, &messages)?;
        Self::check_sequence(&path, records.iter().map(|r| r.tick))?;
        check_kit_readings(
            &path,
            &self.kit.channels,
            records.iter().map(|r| (&r.q, &r.kit_counts)),
        )?;
        let ticks = session_ticks(&path, &records)?;
        check_whole(&path, request, &ticks)?;
        let q: Vec<[f64; 4]> = ticks.iter().map(|t| t.q).collect();
        let period_s = f64::from(period_us) * 1e-6;
        self.check_positions(
            &path,
            &q,
            &|k| ticks.get(k).and_then(|t| t.q_nominal),
            period_s,
        )?;
        let initial = parsed.header().initial.map(|j| j.to_f64());
        let planned: [f64; 4] = std::array::from_fn(|j| initial[j] + request.start[j]);
        if let Some(first) = q.first() {
            check_start(&path, first, &planned)?;
        }
        Ok(SessionLog { ticks })
    }
}

/// The session was recorded for the request the build asks for.
fn check_request<R: PartialEq + std::fmt::Debug>(
    path: &Path,
    recorded: Option<&R>,
    asked: &R,
) -> Result<(), SimError> {
    if recorded == Some(asked) {
        return Ok(());
    }
    Err(refused(
        path,
        None,
        format!("recorded for {recorded:?}, the build asks for {asked:?}"),
    ))
}

/// Every `/tick` message of the session at `path`, parsed, or the first
/// that does not parse.
fn tick_records<T: serde::de::DeserializeOwned>(
    path: &Path,
    messages: &[Vec<u8>],
) -> Result<Vec<T>, SimError> {
    messages
        .iter()
        .enumerate()
        .map(|(k, m)| {
            serde_json::from_slice(m).map_err(|e| refused(path, Some(k), format!("/tick: {e}")))
        })
        .collect()
}

/// A play's recording at `path`: its header and tick messages, or, where
/// there is no file, why the build needs it.
fn read_play_session(
    path: &Path,
    request: &RunRequest,
) -> Result<(SessionHeader, Vec<Vec<u8>>), SimError> {
    read_session(path).map_err(|e| match e {
        SimError::File { .. } if !path.exists() => refused(
            path,
            None,
            format!(
                "missing: the build asks for {} session {} of this table{}",
                request.kind.name(),
                request.index,
                if request.kind == SessionKind::Calibration {
                    " (too few calibration runs recorded?)"
                } else {
                    ""
                }
            ),
        ),
        e => e,
    })
}

/// A play's ticks as the builder reads them, each state named as the
/// controller names it.
fn session_ticks(path: &Path, records: &[PlayRecord]) -> Result<Vec<SessionTick>, SimError> {
    records
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Ok(SessionTick {
                state: state_named(&r.state).ok_or_else(|| {
                    refused(path, Some(k), format!("unknown state {:?}", r.state))
                })?,
                sample: r.sample,
                q: r.q,
                kit_counts: r.kit_counts,
                q_nominal: r.q_nominal,
                estimate: r.estimate,
                filtered_dp: r.filtered_dp,
                load: Kilograms::from_raw(r.load_raw),
                counts: r.counts,
                oil_counts: r.oil_counts,
                valves: r.valves,
            })
        })
        .collect()
}

/// A play is whole: a rest pose to its start tick, a run to the table's
/// end.
fn check_whole(path: &Path, request: &RunRequest, ticks: &[SessionTick]) -> Result<(), SimError> {
    let finished = ticks.last().is_some_and(|t| t.state == State::Finished);
    if request.rest_only && ticks.len() != DEFAULT_START_TICK {
        return Err(refused(
            path,
            None,
            format!(
                "cut short: {} ticks at rest, the build asks for {DEFAULT_START_TICK}",
                ticks.len()
            ),
        ));
    }
    if !request.rest_only && !finished {
        return Err(refused(
            path,
            None,
            format!(
                "cut short: {} ticks, and the table did not finish",
                ticks.len()
            ),
        ));
    }
    Ok(())
}

/// The session's first tick within [`START_MISS`] of the planned start.
fn check_start(path: &Path, first: &[f64; 4], planned: &[f64; 4]) -> Result<(), SimError> {
    for j in 0..4 {
        let miss = first[j] - planned[j];
        if miss.abs() > START_MISS {
            return Err(refused(
                path,
                Some(0),
                format!(
                    "starts {miss:+.4} off the planned start on q{} (more than {START_MISS})",
                    j + 1
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::bake::BakeSettings;
    use crate::build::sessions::RunConditions;
    use crate::params::PlantParams;
    use crate::sim::cranes::{self, SimCrane};
    use crate::sim::plant::Plant;
    use crate::sim::sim_sessions::SimSessions;
    use crane_core::commissioning::KIT_FULL_SCALE;
    use crane_motions::crane::Crane;

    struct Rig {
        model: Plant,
        lab: SimCrane,
        settings: BakeSettings,
        table: Vec<u8>,
        dir: PathBuf,
    }

    impl Rig {
        fn new(name: &str) -> Rig {
            let crane = Crane::umea_lab();
            let nominal = PlantParams::default_lab();
            let dir =
                std::env::temp_dir().join(format!("crane-recording-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            let library = Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library");
            Rig {
                model: Plant::new(&nominal, &crane),
                lab: cranes::build("lab", &nominal, &crane).unwrap(),
                settings: BakeSettings::default(),
                table: crate::build::signing::read_table(&library.join("parabola.bin")).unwrap(),
                dir,
            }
        }

        fn folder(&self) -> SessionDir {
            SessionDir {
                dir: self.dir.clone(),
                crane: "lab".into(),
                fingerprint: [7; 16],
            }
        }

        fn recorded(&self) -> Recorded {
            Recorded {
                from: self.folder(),
                bounds: SensorBounds::of(&self.lab.description()),
                kit: Kit::spanning(&self.lab.description().kinematics.limits),
            }
        }

        /// Records `request`'s play of the parabola and returns what the
        /// simulator served.
        fn record(&self, request: &RunRequest) -> SessionLog {
            let sim = SimSessions {
                model: &self.model,
                crane: &self.lab,
                settings: &self.settings,
            };
            let recorder = Recorder {
                inner: &sim,
                to: self.folder(),
            };
            recorder.play(&self.table, request).unwrap()
        }

        /// The recorded play rewritten: its header and records edited.
        fn edit(
            &self,
            request: &RunRequest,
            header: impl FnOnce(&mut SessionHeader),
            records: impl FnOnce(&mut Vec<PlayRecord>),
        ) {
            let path = self.folder().play_path(&self.table, request);
            let (mut h, messages) = read_session(&path).unwrap();
            let mut r: Vec<PlayRecord> = messages
                .iter()
                .map(|m| serde_json::from_slice(m).unwrap())
                .collect();
            records(&mut r);
            h.ticks = r.len();
            header(&mut h);
            write_session(&path, &h, r.into_iter()).unwrap();
        }

        /// The error a build from the recordings gives for `request`.
        fn refusal(&self, request: &RunRequest) -> String {
            self.recorded()
                .play(&self.table, request)
                .unwrap_err()
                .to_string()
        }
    }

    impl Drop for Rig {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    fn moving(index: usize) -> RunRequest {
        RunRequest {
            kind: SessionKind::Validation,
            index,
            seed: 11 + index as u64,
            start: [0.0, 0.01, -0.01, 0.005],
            rest_only: false,
            conditions: RunConditions::Under {
                tip_mass_kg: 146.0,
                oil_c: None,
            },
        }
    }

    /// A recording reads back as exactly what the simulator served.
    #[test]
    fn a_recorded_play_reads_back_bit_for_bit() {
        let rig = Rig::new("round-trip");
        let rest = RunRequest {
            kind: SessionKind::StartCheck,
            rest_only: true,
            ..moving(0)
        };
        for request in [moving(0), rest] {
            let served = rig.record(&request);
            assert_eq!(rig.recorded().play(&rig.table, &request).unwrap(), served);
        }
    }

    /// Each bad recording is refused with one line naming the session, the
    /// tick where there is one, and the reason.
    #[test]
    fn bad_recordings_are_refused_naming_the_session_the_tick_and_the_reason() {
        let rig = Rig::new("bad");
        let session = |r: &RunRequest| {
            rig.folder()
                .play_path(&rig.table, r)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        };
        let running_at = |r: &[PlayRecord]| r.iter().position(|t| t.state == "running").unwrap();
        // a position sensor edited as the board would stream it: its kit
        // counts, and the positions they read
        let kit = rig.recorded().kit;
        let reads = move |t: &mut PlayRecord, j: usize, q: f64| {
            let mut at = t.q;
            at[j] = q;
            t.kit_counts = kit.counts(&at);
            t.q = kit_positions(&kit.channels, &t.kit_counts);
        };
        type Edit = Box<dyn Fn(&mut SessionHeader, &mut Vec<PlayRecord>)>;
        let cases: Vec<(&str, Edit, String)> = vec![
            (
                "dropped ticks",
                Box::new(|_, r| {
                    r.drain(300..303);
                }),
                "tick 300: ticks 300 … 302 dropped".into(),
            ),
            (
                "a repeated tick",
                Box::new(|_, r| {
                    let t = r[250].clone();
                    r.insert(251, t);
                }),
                "tick 251: tick 250 repeated (expected 251)".into(),
            ),
            (
                "another period",
                Box::new(|h, _| h.period_us = 20_000),
                "recorded at a 20000 µs period, the table's is 10000 µs".into(),
            ),
            (
                "a saturated position sensor",
                Box::new(move |_, r| {
                    let k = running_at(r) + 40;
                    for t in &mut r[k..] {
                        reads(t, 1, 4.0);
                    }
                }),
                // the kit's full scale
                format!(
                    "kit sensor q2 reads {KIT_FULL_SCALE} counts, outside its plausible {} … {} (saturated or unplugged)",
                    kit.channels[1].min_counts, kit.channels[1].max_counts
                ),
            ),
            (
                "a jumping position sensor",
                Box::new(move |_, r| {
                    let k = running_at(r) + 40;
                    let q = r[k].q[2] + 0.05;
                    reads(&mut r[k], 2, q);
                }),
                "position sensor q3 jumps".into(),
            ),
            (
                "a stuck position sensor",
                Box::new(move |_, r| {
                    let k = running_at(r) + 20;
                    let held = r[k].q[1];
                    for t in &mut r[k..k + 150] {
                        reads(t, 1, held);
                    }
                }),
                "position sensor q2 stuck at".into(),
            ),
            (
                "another plan or bake",
                Box::new(|h, _| h.fingerprint = "00".repeat(16)),
                "a recording of another plan, crane or bake".into(),
            ),
            (
                "another crane",
                Box::new(|h, _| h.crane = "fleet:3".into()),
                "recorded on crane fleet:3, this build is for crane lab".into(),
            ),
            (
                "a start off the planned start",
                Box::new(move |_, r| {
                    for t in r.iter_mut() {
                        let q = t.q[3] + 0.01;
                        reads(t, 3, q);
                    }
                }),
                "tick 0: starts +0.0100 off the planned start on q4".into(),
            ),
            (
                "a session cut short",
                Box::new(|_, r| r.truncate(r.len() - 100)),
                "and the table did not finish".into(),
            ),
            (
                "a header stating more ticks than recorded",
                Box::new(|h, r| h.ticks = r.len() + 5),
                "cut short:".into(),
            ),
            (
                "another request",
                Box::new(|h, _| {
                    if let Some(p) = h.play.as_mut() {
                        p.start[1] = 0.02;
                    }
                }),
                "the build asks for".into(),
            ),
        ];
        for (index, (what, edit, expected)) in cases.iter().enumerate() {
            let request = moving(index);
            rig.record(&request);
            rig.edit(&request, |_| {}, |_| {});
            assert!(
                rig.recorded().play(&rig.table, &request).is_ok(),
                "{what}: unedited"
            );
            let path = rig.folder().play_path(&rig.table, &request);
            let (mut h, messages) = read_session(&path).unwrap();
            let mut r: Vec<PlayRecord> = messages
                .iter()
                .map(|m| serde_json::from_slice(m).unwrap())
                .collect();
            let recorded = r.len();
            h.ticks = recorded;
            edit(&mut h, &mut r);
            // the header follows the records, unless the edit is the header's
            if h.ticks == recorded {
                h.ticks = r.len();
            }
            write_session(&path, &h, r.into_iter()).unwrap();
            let e = match rig.recorded().play(&rig.table, &request) {
                Ok(_) => panic!("{what}: accepted"),
                Err(e) => e.to_string(),
            };
            assert!(
                e.starts_with(&format!("recording {}: ", session(&request)))
                    && e.contains(expected.as_str()),
                "{what}: {e}"
            );
            assert!(!e.contains('\n'), "{what}: one line: {e}");
        }
        // too few calibration runs: the run the build asks for is not there
        let missing = RunRequest {
            kind: SessionKind::Calibration,
            index: 79,
            ..moving(0)
        };
        let e = rig.refusal(&missing);
        assert!(
            e.contains("missing: the build asks for calibration session 79")
                && e.contains("too few calibration runs"),
            "{e}"
        );
        // another table played
        let request = moving(40);
        rig.record(&request);
        let other = crate::build::signing::read_table(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library/circle.bin"),
        )
        .unwrap();
        let path = rig.folder().play_path(&rig.table, &request);
        std::fs::copy(&path, rig.folder().play_path(&other, &request)).unwrap();
        let e = rig
            .recorded()
            .play(&other, &request)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a recording of another table"), "{e}");
    }

    /// A tracking session reads back bit for bit, and one cut short, with a
    /// dropped tick, recorded for another load point, without its key-on
    /// zero or with a zero beyond the firmware's bound is refused.
    #[test]
    fn a_tracking_session_reads_back_and_a_bad_one_is_refused() {
        let rig = Rig::new("tracking");
        let spec = crane_motions::spec::MotionSpec::from_file(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/specs/parabola.toml"),
        )
        .unwrap();
        let spec_plan = crane_motions::plan::plan_within_limits(&spec).unwrap();
        let traj = &spec_plan.trajectory;
        let sim = SimSessions {
            model: &rig.model,
            crane: &rig.lab,
            settings: &rig.settings,
        };
        let request = TrackRequest {
            load_point: 3,
            repeat: 1,
            seed: 11,
            conditions: RunConditions::Under {
                tip_mass_kg: 127.5,
                oil_c: None,
            },
        };
        let recorder = Recorder {
            inner: &sim,
            to: rig.folder(),
        };
        let kit = crate::build::commissioning::Kit::spanning(&Crane::umea_lab().limits);
        let gains = crate::build::commissioning::TrackingGains::of(5.0, 6.0);
        let plan = crate::build::commissioning::commissioning_plan(
            traj,
            &rig.model.hydraulics,
            &kit,
            &gains,
            [7; 16],
        )
        .unwrap();
        let traj = &plan[..];
        let served = recorder.track(traj, &request).unwrap();
        assert_eq!(rig.recorded().track(traj, &request).unwrap(), served);
        let path = rig.folder().tracking_path(&request);
        let rewrite = |edit: &dyn Fn(&mut SessionHeader, &mut Vec<TrackingRecord>)| {
            let (mut h, messages) = read_session(&path).unwrap();
            let mut r: Vec<TrackingRecord> = messages
                .iter()
                .map(|m| serde_json::from_slice(m).unwrap())
                .collect();
            edit(&mut h, &mut r);
            h.ticks = r.len();
            write_session(&path.with_extension("edited"), &h, r.into_iter()).unwrap();
            std::fs::rename(path.with_extension("edited"), &path).unwrap();
        };
        // each edit of a freshly recorded session, and the build's refusal
        let refused_after = |edit: &dyn Fn(&mut SessionHeader, &mut Vec<TrackingRecord>)| {
            recorder.track(traj, &request).unwrap();
            rewrite(edit);
            rig.recorded()
                .track(traj, &request)
                .unwrap_err()
                .to_string()
        };
        let e = refused_after(&|_, r| r.truncate(r.len() - 1));
        assert!(
            e.contains("tracking-03-1.mcap: cut short:") && e.contains("the plan has"),
            "{e}"
        );
        let e = refused_after(&|_, r| {
            r.remove(10);
        });
        assert!(e.contains("tick 10: ticks 10 … 10 dropped"), "{e}");
        let e = refused_after(&|h, _| {
            if let Some(t) = h.track.as_mut() {
                t.load_point = 4;
            }
        });
        assert!(e.contains("the build asks for"), "{e}");
        let e = refused_after(&|_, r| r[20].q[1] += 1e-3);
        assert!(
            e.contains("tick 20: positions") && e.contains("are not what the kit's counts"),
            "{e}"
        );
        let e = refused_after(&|h, _| h.key_on_zero_q8 = None);
        assert!(e.contains("tracking-03-1.mcap: no key-on zeroing"), "{e}");
        // channel 6 vented 40 counts above 0 Pa: 305 kPa, beyond 250
        let e = refused_after(&|h, _| {
            if let Some(z) = h.key_on_zero_q8.as_mut() {
                z[6] = (410 + 40) << 8;
            }
        });
        assert!(
            e.contains(
                "key-on zeroing: channel 6 vented at 305 kPa, beyond the firmware's ±250 kPa"
            ),
            "{e}"
        );
        // another commissioning plan: the same motion with other gains
        let other = crate::build::commissioning::commissioning_plan(
            &spec_plan.trajectory,
            &rig.model.hydraulics,
            &kit,
            &crate::build::commissioning::TrackingGains {
                position_gain: 4.0,
                ..gains
            },
            [7; 16],
        )
        .unwrap();
        recorder.track(traj, &request).unwrap();
        let e = rig
            .recorded()
            .track(&other, &request)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a recording of another commissioning plan"),
            "{e}"
        );
    }
}
