//! The bake's sessions on the simulated crane (`crate::sessions`): the
//! closed-loop tracking of the plan with simulated encoders, and the
//! open-loop replays through `crane-core`, each under the conditions the
//! request names.

use std::borrow::Cow;

use crane_motions::error::FieldError;
use crane_motions::trajectory::Trajectory;
use serde::Serialize;

use crate::bake::{bake_with, BakeSettings, Baked};
use crate::conditions::Conditions;
use crate::cranes::SimCrane;
use crate::error::SimError;
use crate::plant::{Plant, PlantState, REST_PRELOAD_PA};
use crate::replay::{replay_within, ReplayLog, Scenario};
use crate::sessions::{
    RunConditions, RunRequest, SessionLog, SessionTick, Sessions, TrackRequest, TrackingLog,
    TrackingTick,
};
use crane_core::table::FINGERPRINT_LEN;
use crane_core::ValveCommand;
use crane_motions::plan::Plan;
use crane_motions::spec::MotionSpec;

/// What the closed-loop tracking recorded, one entry per controller tick
/// (the state at the start of the tick and the command applied during it).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Recording {
    /// Tick period \[s\].
    pub period_s: f64,
    /// Plant state at each tick.
    pub states: Vec<PlantState>,
    /// Commands (−1 … 1) applied during each tick.
    pub commands: Vec<[f64; 4]>,
}

/// Planned velocity at time `t` by linear interpolation of the samples.
fn velocity_at(traj: &Trajectory, t: f64) -> [f64; 4] {
    let x = (t / traj.dt).max(0.0);
    let i = (x.floor() as usize).min(traj.qd.len() - 1);
    let j = (i + 1).min(traj.qd.len() - 1);
    let w = (x - i as f64).clamp(0.0, 1.0);
    std::array::from_fn(|k| (1.0 - w) * traj.qd[i][k] + w * traj.qd[j][k])
}

/// Tracks `traj` on `plant` in closed loop at the trajectory's sample
/// period: the command is the `model`'s valve inverse of the planned
/// velocity (led by the spool lag) plus the position error the encoders
/// measure on `plant` times the position gain.
pub fn track(
    model: &Plant,
    plant: &Plant,
    traj: &Trajectory,
    settings: &BakeSettings,
) -> Result<Recording, SimError> {
    let period = traj.dt;
    let mut state = plant.at_rest(traj.q[0], REST_PRELOAD_PA);
    let lead = 1.0 / (2.0 * std::f64::consts::PI * model.hydraulics.params.valves.bandwidth_hz);
    if settings.start_moving {
        state.qd = traj.qd[0];
        for j in 0..4 {
            state.spool[j] = model
                .hydraulics
                .command_for_velocity(j, traj.q[0][j], traj.qd[0][j]);
            state.valve_target[j] = state.spool[j];
        }
    }
    let mut rec = Recording {
        period_s: period,
        states: Vec::with_capacity(traj.t.len()),
        commands: Vec::with_capacity(traj.t.len()),
    };
    let mut integral = [0.0f64; 4];
    for k in 0..traj.t.len() {
        let v_ref = velocity_at(traj, traj.t[k] + lead);
        let u: [f64; 4] = std::array::from_fn(|j| {
            let e = traj.q[k][j] - state.q[j];
            integral[j] += e * period;
            let v = v_ref[j] + settings.position_gain * e + settings.integral_gain * integral[j];
            model.hydraulics.command_for_velocity(j, state.q[j], v)
        });
        // the table stores the command as the controller will play it
        let u = u.map(|c| ValveCommand::from_f64(c).to_f64());
        rec.states.push(state);
        rec.commands.push(u);
        plant.advance(&mut state, &u, period, settings.dt)?;
    }
    Ok(rec)
}

/// What a play recorded, as a board would: the replay's controller status
/// and sensor readings per tick.
impl From<&ReplayLog> for SessionLog {
    fn from(log: &ReplayLog) -> SessionLog {
        SessionLog {
            ticks: log
                .ticks
                .iter()
                .map(|t| SessionTick {
                    state: t.state,
                    sample: t.sample,
                    q: t.q,
                    q_nominal: t.q_nominal,
                    estimate: t.estimate,
                    filtered_dp: t.filtered_dp,
                    load: t.load,
                    counts: t.counts,
                    oil_counts: t.oil_counts,
                    valves: t.valves,
                })
                .collect(),
        }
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

impl Sessions for SimSessions<'_> {
    fn track(&self, traj: &Trajectory, request: &TrackRequest) -> Result<TrackingLog, SimError> {
        let plant = self.plant(&request.conditions)?;
        let rec = track(self.model, &plant, traj, self.settings)?;
        Ok(TrackingLog {
            period_s: rec.period_s,
            ticks: rec
                .states
                .iter()
                .zip(&rec.commands)
                .map(|(s, u)| TrackingTick {
                    q: s.q,
                    pressures: std::array::from_fn(|c| {
                        if c % 2 == 0 {
                            s.pa[c / 2]
                        } else {
                            s.pb[c / 2]
                        }
                    }),
                    command: *u,
                })
                .collect(),
        })
    }

    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError> {
        let scenario = if request.rest_only {
            Scenario {
                end_at: Some(Scenario::NOMINAL.start_at),
                ..Scenario::NOMINAL
            }
        } else {
            Scenario::NOMINAL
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
        Ok(SessionLog::from(&log))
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
