//! Golden vectors of the commissioning plays: every open-loop play of a
//! bake (the load fit's rest poses, the calibration runs and static poses,
//! the start-check placements, the validation runs, the oil points) as the
//! board's inputs in the play mode (`crane_firmware::play`), one batch per
//! stage of the commissioning: the plays of one kind of one table, as the
//! bake asks them together (`crate::build::stages`: the start check and
//! the validation play the same table, one after the other).
//!
//! Each play is one vector (`crane_core::vector`: a header, then
//! commissioning input records: the kit's counts, the transducers' and the
//! panel's) from its key-on zeroing on, with the host's output records
//! (the zeroing's, then `Controller::step`'s under
//! `SafetyLimits::UNBOUNDED`), and the play session as the simulator
//! records it (`crane-sim record`), which the board's imported stream
//! must equal byte for byte.

use std::collections::BTreeMap;
use std::sync::Mutex;

use crane_core::table::FINGERPRINT_LEN;
use crane_core::vector::{self, VectorHeader};
use crane_core::{OperatorInputs, SensorReadings, ZEROING_OUTPUT};
use crane_motions::spec::MotionSpec;

use crate::build::bake::{bake_with, BakeSettings};
use crate::build::commissioning::Kit;
use crate::build::digest::sha256_hex;
use crate::build::sessions::{
    parse_table, RunRequest, SessionKind, SessionLog, Sessions, TrackRequest, TrackingLog,
};
use crate::error::SimError;
use crate::replays::replay::ReplayLog;
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;
use crate::sim::sim_sessions::{session_log, SimSessions};

/// One play as a golden vector.
#[derive(Debug, Clone)]
pub struct PlayVector {
    /// What was asked of it.
    pub request: RunRequest,
    /// Header + commissioning input records.
    pub input: Vec<u8>,
    /// The host's output records (`vector::encode_output`), one per input.
    pub expected: Vec<u8>,
    /// The play session as the simulator records it.
    pub log: SessionLog,
}

/// The plays of one stage: one table, one kind.
#[derive(Debug, Clone)]
pub struct TablePlays {
    /// The table played (unsigned).
    pub table: Vec<u8>,
    /// Its plays in the order of their kinds, then indices.
    pub plays: Vec<PlayVector>,
}

/// The vector of the play `request` that the simulator replayed as `log`,
/// its positions read by `kit`: the key-on zeroing (the kit at its first
/// reading, nothing pressed), then every tick's kit counts, readings and
/// operator inputs.
fn play_vector(request: RunRequest, log: &ReplayLog, kit: &Kit) -> Result<PlayVector, SimError> {
    let session = session_log(log, kit);
    let ticks = u32::try_from(log.key_on.len() + log.ticks.len())
        .map_err(|_| SimError::Invalid("too many ticks for a vector".into()))?;
    let mut input = VectorHeader::new(log.name.as_str(), log.period_us, ticks)
        .encode()
        .to_vec();
    let mut expected = Vec::with_capacity(ticks as usize * vector::OUTPUT_LEN);
    let first_kit = session
        .ticks
        .first()
        .map(|t| t.kit_counts)
        .unwrap_or_default();
    for r in &log.key_on {
        input.extend_from_slice(&vector::encode_commissioning_input(
            &first_kit,
            r,
            OperatorInputs::default(),
        ));
        expected.extend_from_slice(&vector::encode_output(&ZEROING_OUTPUT));
    }
    for (t, s) in log.ticks.iter().zip(&session.ticks) {
        let readings = SensorReadings {
            counts: t.counts,
            oil_counts: t.oil_counts,
        };
        input.extend_from_slice(&vector::encode_commissioning_input(
            &s.kit_counts,
            &readings,
            t.inputs,
        ));
        expected.extend_from_slice(&vector::encode_output(&t.output));
    }
    Ok(PlayVector {
        request,
        input,
        expected,
        log: session,
    })
}

/// The simulator's sessions, every play also kept as a vector, by table.
struct Capture<'a> {
    sim: &'a SimSessions<'a>,
    /// Each stage (table, kind) with the order it was first asked in (the
    /// bake asks one stage at a time).
    tables: Mutex<BTreeMap<(String, SessionKind), (usize, TablePlays)>>,
}

impl Sessions for Capture<'_> {
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError> {
        self.sim.track(plan, request)
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let (log, kit) = self.sim.play_replay(table, request)?;
        let v = play_vector(*request, &log, &kit)?;
        let session = v.log.clone();
        let mut tables = self
            .tables
            .lock()
            .map_err(|_| SimError::Invalid("play capture: a thread panicked".into()))?;
        let stages = tables.len();
        tables
            .entry((sha256_hex(table), request.kind))
            .or_insert_with(|| {
                (
                    stages,
                    TablePlays {
                        table: table.to_vec(),
                        plays: Vec::new(),
                    },
                )
            })
            .1
            .plays
            .push(v);
        Ok(session)
    }
}

/// Bakes `spec` on `crane` as `crane-sim bake` does, and returns its plays
/// as vectors, one batch per stage (a table and a kind), the stages in the
/// order the bake played them (their kind, then their first index; a trim
/// table's calibration refits are one stage each), each stage's plays in
/// index order.
pub fn record_plays(
    spec: &MotionSpec,
    model: &Plant,
    crane: &SimCrane,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Vec<TablePlays>, SimError> {
    let sim = SimSessions {
        model,
        crane,
        settings,
    };
    let capture = Capture {
        sim: &sim,
        tables: Mutex::new(BTreeMap::new()),
    };
    let plan = crane_motions::plan::plan_within_limits(spec)?;
    bake_with(
        plan,
        &capture,
        &model.hydraulics,
        &crane.description(),
        settings,
        fingerprint,
    )?;
    let mut stages: Vec<(usize, TablePlays)> = capture
        .tables
        .into_inner()
        .map_err(|_| SimError::Invalid("play capture: a thread panicked".into()))?
        .into_values()
        .collect();
    stages.sort_by_key(|(asked, _)| *asked);
    let mut tables = Vec::with_capacity(stages.len());
    for (_, mut t) in stages {
        t.plays.sort_by_key(|p| p.request.index);
        parse_table(&t.table)?;
        tables.push(t);
    }
    Ok(tables)
}
