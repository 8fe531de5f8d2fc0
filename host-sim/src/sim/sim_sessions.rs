//! The bake's sessions on the simulated crane (`crate::build::sessions`): the
//! commissioning plan tracked in closed loop by `crane_core::commissioning`
//! on a simulated commissioning kit and the crane's transducers (the
//! board's code on the counts the kit and the transducers would read), and
//! the open-loop replays through `crane-core`, each under the conditions
//! the request names.

use std::borrow::Cow;

use crane_motions::error::FieldError;
use crane_motions::trajectory::Trajectory;
use serde::Serialize;

use crate::build::bake::{bake_with, BakeSettings, Baked};
use crate::build::sessions::{
    RunConditions, RunRequest, SessionLog, SessionTick, Sessions, TrackRequest, TrackingLog,
    TrackingTick,
};
use crate::error::SimError;
use crate::replays::replay::{replay_within, ReplayLog, Scenario};
use crate::sim::conditions::Conditions;
use crate::sim::cranes::SimCrane;
use crate::sim::plant::{Plant, PlantState, REST_PRELOAD_PA};
use crate::sim::sensors::PressureSensors;
use crane_core::commissioning::{Tracker, TrackingPlan, REST_TICKS};
use crane_core::table::FINGERPRINT_LEN;
use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::{JointPos, SensorReadings, ValveCommand};

use crate::build::commissioning::{commissioning_plan, describe, kit_positions, Kit};
use crane_motions::plan::Plan;
use crane_motions::spec::MotionSpec;

/// What the closed-loop tracking recorded, one entry per controller tick
/// (the state at the start of the tick and the command applied during it).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Recording {
    /// Tick period \[s\].
    pub period_s: f64,
    /// Plant state at each tick of the rest before the motion (valves
    /// neutral; `crane_core::commissioning::REST_TICKS`, none for the
    /// studies and a motion recorded at speed).
    pub rest_states: Vec<PlantState>,
    /// What the kit read at each rest tick.
    pub rest_kit_counts: Vec<[u16; 4]>,
    /// What the transducers read at each rest tick (not serialized: the
    /// states carry the pressures).
    #[serde(skip)]
    pub rest_readings: Vec<SensorReadings>,
    /// Plant state at each tick.
    pub states: Vec<PlantState>,
    /// What the commissioning kit read at each tick.
    pub kit_counts: Vec<[u16; 4]>,
    /// What the transducers read at each tick (the tracker's damping reads
    /// them; not serialized).
    #[serde(skip)]
    pub readings: Vec<SensorReadings>,
    /// Commands (−1 … 1) applied during each tick.
    pub commands: Vec<[f64; 4]>,
}

/// Tracks `traj` on `plant` in closed loop as the bake does: the
/// commissioning plan of `traj` with `model`'s valve inverse, the
/// settings' gains and damping and a kit spanning `plant`'s joint limits,
/// played by [`play_tracking`] on noise-free transducers — for the
/// studies: the following error stops it only at the format's widest
/// limit.
pub fn track(
    model: &Plant,
    plant: &Plant,
    traj: &Trajectory,
    settings: &BakeSettings,
) -> Result<Recording, SimError> {
    let kit = Kit::spanning(&plant.chain.crane.limits);
    let gains = settings.tracking_gains();
    let bytes = commissioning_plan(traj, &model.hydraulics, &kit, &gains, [0; FINGERPRINT_LEN])?;
    let range_pa = plant.hydraulics.params.sensors.range_pa;
    let mut noise_free = PressureSensors::new(range_pa, 0.0, 0.0, 0);
    play_tracking(
        model,
        plant,
        &parse_plan(&bytes)?,
        settings,
        0,
        &mut noise_free,
    )
}

/// The commissioning plan `bytes`, parsed (a tracking session's error if
/// refused).
pub fn parse_plan(bytes: &[u8]) -> Result<TrackingPlan<'_>, SimError> {
    TrackingPlan::parse(bytes).map_err(|e| SimError::Invalid(format!("tracking session: {e}")))
}

/// Plays the commissioning plan `plan` on `plant` in closed loop at its
/// period, as on the board: `rest_ticks` at rest at the plan's start with
/// the valves neutral, then each tick the kit the plan describes reads the
/// plant's joints, `sensors` read its chambers and
/// `crane_core::commissioning::Tracker` computes the commands. With
/// `settings.start_moving` the plant starts at the planned velocity with
/// `model`'s spools for it, and does not rest. A stop of the tracker
/// (following error, implausible kit or damped pressure reading) ends the
/// session with an error naming the tick.
pub fn play_tracking(
    model: &Plant,
    plant: &Plant,
    plan: &TrackingPlan<'_>,
    settings: &BakeSettings,
    rest_ticks: u16,
    sensors: &mut PressureSensors,
) -> Result<Recording, SimError> {
    let oil_c = plant.hydraulics.params.oil_temperature();
    let period = f64::from(plan.period_us()) * 1e-6;
    let kit = Kit {
        channels: *plan.kit(),
    };
    let first = plan
        .row(0)
        .ok_or_else(|| SimError::Invalid("tracking session: an empty plan".into()))?;
    let mut state = plant.at_rest(first.q.map(JointPos::to_f64), REST_PRELOAD_PA);
    if settings.start_moving {
        let v0 = first.v.map(|v| f64::from(v) / 65536.0);
        state.qd = v0;
        for j in 0..4 {
            state.spool[j] = model.hydraulics.command_for_velocity(j, state.q[j], v0[j]);
            state.valve_target[j] = state.spool[j];
        }
    }
    let n = plan.rows() as usize;
    let mut rec = Recording {
        period_s: period,
        rest_states: Vec::new(),
        rest_kit_counts: Vec::new(),
        rest_readings: Vec::new(),
        states: Vec::with_capacity(n),
        kit_counts: Vec::with_capacity(n),
        readings: Vec::with_capacity(n),
        commands: Vec::with_capacity(n),
    };
    if !settings.start_moving {
        for _ in 0..rest_ticks {
            rec.rest_states.push(state);
            rec.rest_kit_counts.push(kit.counts(&state.q));
            rec.rest_readings.push(sensors.read(&state, oil_c));
            plant.advance(&mut state, &[0.0; 4], period, settings.dt)?;
        }
    }
    let mut tracker = Tracker::new();
    for k in 0..n {
        let counts = kit.counts(&state.q);
        let readings = sensors.read(&state, oil_c);
        let u = tracker
            .step(plan, &counts, &readings)
            .map_err(|fault| {
                SimError::Invalid(format!(
                    "tracking session stopped at tick {k} of {n}: {}",
                    describe(&fault, plan)
                ))
            })?
            .map(ValveCommand::to_f64);
        rec.states.push(state);
        rec.kit_counts.push(counts);
        rec.readings.push(readings);
        rec.commands.push(u);
        plant.advance(&mut state, &u, period, settings.dt)?;
    }
    Ok(rec)
}

/// The key-on zeroing before a board's tracking sessions.
#[derive(Debug, Clone, Default)]
pub struct KeyOn {
    /// Its readings, every chamber vented to the tank ([`ZERO_TICKS`] of
    /// them).
    pub readings: Vec<SensorReadings>,
    /// Its result.
    pub zero: KeyOnZero,
}

/// The key-on zeroing on `plant` from `key_on_sensors`, every chamber
/// vented (the session's own readings are the tracking's:
/// [`Recording::rest_readings`], [`Recording::readings`]).
pub fn key_on(plant: &Plant, key_on_sensors: &mut PressureSensors) -> KeyOn {
    let params = &plant.hydraulics.params;
    let oil_c = params.oil_temperature();
    let mut zero = KeyOnZero::default();
    let readings = (0..ZERO_TICKS)
        .map(|_| {
            let r = key_on_sensors.read_vented(params.supply.tank_pa, oil_c);
            zero.feed(Some(&r));
            r
        })
        .collect();
    KeyOn { readings, zero }
}

/// What a play recorded, as a board with the commissioning `kit` would:
/// the replay's controller status and sensor readings per tick, the joint
/// positions as the kit reads them.
/// The play session a replay recorded, its positions read by `kit`.
pub fn session_log(log: &ReplayLog, kit: &Kit) -> SessionLog {
    SessionLog {
        ticks: log
            .ticks
            .iter()
            .map(|t| {
                let kit_counts = kit.counts(&t.q);
                SessionTick {
                    state: t.state,
                    sample: t.sample,
                    q: kit_positions(&kit.channels, &kit_counts),
                    kit_counts,
                    q_nominal: t.q_nominal,
                    estimate: t.estimate,
                    filtered_dp: t.filtered_dp,
                    load: t.load,
                    counts: t.counts,
                    oil_counts: t.oil_counts,
                    valves: t.valves,
                }
            })
            .collect(),
    }
}

/// The sessions on the simulated crane: `crane` with `model`'s valve
/// inverse as the tracking's feed-forward.
pub struct SimSessions<'a> {
    /// The nominal model (the tracking's feed-forward, and the sizing a
    /// tip mass or oil temperature is applied with).
    pub model: &'a Plant,
    /// The crane the sessions run on.
    pub crane: &'a SimCrane,
    /// The bake's settings (the tracking's gains, the integration step).
    pub settings: &'a BakeSettings,
}

impl SimSessions<'_> {
    /// The crane's plant under `conditions`.
    fn plant(&self, conditions: &RunConditions) -> Result<Cow<'_, Plant>, SimError> {
        let RunConditions::Under { tip_mass_kg, oil_c } = *conditions else {
            return Ok(Cow::Borrowed(&self.crane.plant));
        };
        let conditions = Conditions {
            payload_kg: Some(tip_mass_kg),
            oil_temperature_c: oil_c,
            ..Conditions::default()
        };
        self.crane
            .under(&conditions, &self.model.hydraulics.params, "")
            .map(|c| Cow::Owned(c.plant))
            .map_err(|FieldError { field, reason }| SimError::Params {
                origin: self.crane.label.clone(),
                field,
                reason,
            })
    }
}

/// A tracking session on the simulated crane: what it recorded as a board
/// records it, and what the golden vectors take beside it.
pub struct SimTracking {
    /// The session as a board records it.
    pub log: TrackingLog,
    /// The tracking's plant states, kit counts, transducer readings and
    /// commands.
    pub rec: Recording,
    /// The key-on zeroing before it.
    pub key_on: KeyOn,
    /// The session's transducers after its last reading.
    pub sensors: PressureSensors,
    /// The plant it ran on (the crane under the request's conditions).
    pub plant: Plant,
}

impl SimSessions<'_> {
    /// The tracking session `request` of the commissioning plan `plan`:
    /// the tracking, and what the crane's transducers (seeded with the
    /// request's seed) read through it.
    pub fn tracking_session(
        &self,
        plan: &TrackingPlan<'_>,
        request: &TrackRequest,
    ) -> Result<SimTracking, SimError> {
        let plant = self.plant(&request.conditions)?.into_owned();
        // one power-up for every session of a commissioning (the board
        // zeroes once and streams that zero with each session): one key-on
        // zeroing, seeded by the settings; the sessions' noise by their own
        let key_on = key_on(&plant, &mut self.crane.sensors(self.settings.key_on_seed));
        let mut sensors = self.crane.sensors(request.seed);
        let rec = play_tracking(
            self.model,
            &plant,
            plan,
            self.settings,
            REST_TICKS,
            &mut sensors,
        )?;
        let key_on_zero_q8 = key_on.zero.averages_q8().ok_or_else(|| {
            SimError::Invalid("tracking session: the key-on zeroing did not complete".into())
        })?;
        let kit = plan.kit();
        let tick = |r: &SensorReadings, counts: &[u16; 4], u: [f64; 4]| TrackingTick {
            q: kit_positions(kit, counts),
            kit_counts: *counts,
            counts: r.counts,
            command: u,
        };
        let log = TrackingLog {
            period_s: rec.period_s,
            key_on_zero_q8,
            rest: rec
                .rest_readings
                .iter()
                .zip(&rec.rest_kit_counts)
                .map(|(r, counts)| tick(r, counts, [0.0; 4]))
                .collect(),
            ticks: rec
                .readings
                .iter()
                .zip(&rec.kit_counts)
                .zip(&rec.commands)
                .map(|((r, counts), u)| tick(r, counts, *u))
                .collect(),
        };
        Ok(SimTracking {
            log,
            rec,
            key_on,
            sensors,
            plant,
        })
    }
}

impl Sessions for SimSessions<'_> {
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError> {
        Ok(self.tracking_session(&parse_plan(plan)?, request)?.log)
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let (log, kit) = self.play_replay(table, request)?;
        Ok(session_log(&log, &kit))
    }
}

impl SimSessions<'_> {
    /// The open-loop play `request` of `table` as the replay recorded it
    /// (the key-on zeroing's readings, each tick's inputs and outputs),
    /// and the simulated commissioning kit its positions are read with:
    /// what [`Sessions::play`] records, and the golden play vectors.
    pub fn play_replay(
        &self,
        table: &[u8],
        request: &RunRequest,
    ) -> Result<(ReplayLog, Kit), SimError> {
        // the crane at rest where the move before the play left its
        // chambers (`plant::REST_PRELOAD_RANGE_PA`)
        let scenario = Scenario {
            end_at: request.rest_only.then_some(Scenario::NOMINAL.start_at),
            rest_preload_pa: Some(crate::sim::plant::seeded_rest_preload(request.seed)),
            ..Scenario::NOMINAL
        };
        let plant = self.plant(&request.conditions)?;
        let mut sensors = self.crane.sensors(request.seed);
        let log = replay_within(
            table,
            &plant,
            &mut sensors,
            request.start,
            &scenario,
            &crane_core::SafetyLimits::UNBOUNDED,
        )?;
        let kit = Kit::spanning(&self.crane.description().kinematics.limits);
        Ok((log, kit))
    }
}

/// Plans `spec`, then bakes it on `crane` with the `model`'s feed-forward.
pub fn bake(
    spec: &MotionSpec,
    model: &Plant,
    crane: &SimCrane,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Baked, SimError> {
    let plan = crane_motions::plan::plan_within_limits(spec)?;
    bake_plan(plan, model, crane, settings, fingerprint)
}

/// Tracks, calibrates, gates and encodes an existing plan on the
/// simulated `crane`.
pub fn bake_plan(
    plan: Plan,
    model: &Plant,
    crane: &SimCrane,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Baked, SimError> {
    let sessions = SimSessions {
        model,
        crane,
        settings,
    };
    bake_with(
        plan,
        &sessions,
        &model.hydraulics,
        &crane.description(),
        settings,
        fingerprint,
    )
}
