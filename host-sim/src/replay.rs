//! Open-loop replay through `crane-core`: the "real crane" (the nominal
//! plant with a configurable mismatch) driven by `Controller::step` at the
//! table's period with a zero-order hold, fed with the simulated sensors'
//! raw counts — the same crate the firmware runs. Produces a tick-by-tick
//! log and the metrics of Section VII.

use crane_core::{Controller, MotionTable, OperatorInputs, State, StepOutput};
use serde::Serialize;

use crate::error::SimError;
use crate::params::PlantParams;
use crate::plant::{Plant, PlantState, DEFAULT_DT};
use crate::sensors::PressureSensors;

/// How the replayed crane differs from the nominal one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mismatch {
    /// Payload change [kg].
    pub payload_delta_kg: f64,
    /// Valve flow gain per section (orifice areas scaled).
    pub valve_gain: [f64; 4],
    /// Friction scale.
    pub friction_scale: f64,
    /// Bulk modulus scale.
    pub bulk_modulus_scale: f64,
    /// Sensor noise, one sigma [Pa].
    pub sensor_noise_pa: f64,
    /// Sensor offset on every channel [Pa].
    pub sensor_offset_pa: f64,
    /// Offset of the initial configuration from the table's [rad, m].
    pub initial_offset: [f64; 4],
    /// Noise seed.
    pub seed: u64,
}

impl Mismatch {
    /// No difference at all (the replay then reproduces the bake up to
    /// sensor quantization).
    pub const NONE: Mismatch = Mismatch {
        payload_delta_kg: 0.0,
        valve_gain: [1.0; 4],
        friction_scale: 1.0,
        bulk_modulus_scale: 1.0,
        sensor_noise_pa: 0.0,
        sensor_offset_pa: 0.0,
        initial_offset: [0.0; 4],
        seed: 1,
    };

    /// The default "real crane": 10 kg more payload, valve gains off by
    /// ±2–3%, 20% more friction, 10% softer oil, 20 kPa sensor noise.
    pub const REAL_CRANE: Mismatch = Mismatch {
        payload_delta_kg: 10.0,
        valve_gain: [1.03, 0.98, 1.02, 0.97],
        friction_scale: 1.2,
        bulk_modulus_scale: 0.9,
        sensor_noise_pa: 20e3,
        sensor_offset_pa: 0.0,
        initial_offset: [0.0; 4],
        seed: 7,
    };
}

/// The nominal plant with a mismatch applied (same valve sizing hardware).
pub fn real_plant(params: &PlantParams, nominal: &Plant, m: &Mismatch) -> Plant {
    let mut p = params.clone();
    p.payload_kg = (p.payload_kg + m.payload_delta_kg).max(0.0);
    p.fluid.bulk_modulus_pa *= m.bulk_modulus_scale;
    let mut plant = nominal.clone();
    plant.chain = p.chain(&nominal.chain.crane);
    plant.hydraulics.params = p;
    for (act, g) in plant.hydraulics.actuators.iter_mut().zip(m.valve_gain) {
        for a in act
            .valve
            .meter_in
            .iter_mut()
            .chain(act.valve.meter_out.iter_mut())
        {
            *a *= g;
        }
        act.friction_coulomb *= m.friction_scale;
        act.friction_viscous *= m.friction_scale;
    }
    plant
}

/// One controller tick of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct Tick {
    /// Time [s].
    pub t: f64,
    /// Controller state after the tick.
    pub state: &'static str,
    /// Table sample (while running).
    pub sample: Option<u32>,
    /// True joint positions.
    pub q: [f64; 4],
    /// Nominal joint positions of the table at this sample.
    pub q_nominal: Option<[f64; 4]>,
    /// The controller's estimate.
    pub estimate: Option<[f64; 4]>,
    /// Valve commands (−1 … 1).
    pub valves: [f64; 4],
    /// True chamber pressures [Pa]: A0, B0, A1, B1, …
    pub pressures: [f64; 8],
    /// Raw sensor counts.
    pub counts: [u16; 8],
    /// True boom-tip position [m].
    pub tip: [f64; 3],
    /// Nominal boom-tip position [m].
    pub tip_nominal: Option<[f64; 3]>,
    /// The operator inputs given to `Controller::step` (golden vectors).
    #[serde(skip)]
    pub inputs: OperatorInputs,
    /// The raw output of `Controller::step` (golden vectors).
    #[serde(skip)]
    pub output: StepOutput,
}

/// What the operator and the sensors do during a replay, tick by tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Tick at which the operator lets go of the dead-man (never if `None`).
    pub release_enable_at: Option<usize>,
    /// Tick from which the operator holds stop (never if `None`).
    pub stop_at: Option<usize>,
    /// A sensor fault injected from a tick on.
    pub sensor_fault: Option<SensorFault>,
}

/// A sensor channel stuck at a reading from `from_tick` on (an open wire
/// reads 0 counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    /// Channel (2·actuator for chamber A, +1 for B).
    pub channel: usize,
    /// First faulty tick.
    pub from_tick: usize,
    /// The stuck reading [counts].
    pub counts: u16,
}

impl Scenario {
    /// The plain run: enable held throughout, start at tick 1, no faults.
    pub const NOMINAL: Scenario = Scenario {
        release_enable_at: None,
        stop_at: None,
        sensor_fault: None,
    };

    /// The operator's inputs at tick `k`: enable held from tick 0 (until
    /// released), start pressed at tick 1.
    pub fn inputs(&self, k: usize) -> OperatorInputs {
        OperatorInputs {
            enable: self.release_enable_at.is_none_or(|r| k < r),
            start: k == 1,
            stop: self.stop_at.is_some_and(|s| k >= s),
            reset: false,
        }
    }
}

/// A supervisor or state event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Time [s].
    pub t: f64,
    /// What happened.
    pub message: String,
}

/// A replay's log.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayLog {
    /// Motion name.
    pub name: String,
    /// Controller (and table) period [µs].
    pub period_us: u32,
    /// Ticks.
    pub ticks: Vec<Tick>,
    /// Events (state changes and faults).
    pub events: Vec<Event>,
    /// Final controller state.
    pub final_state: String,
}

fn state_name(s: State) -> &'static str {
    match s {
        State::Idle => "idle",
        State::Armed => "armed",
        State::Running => "running",
        State::Finished => "finished",
        State::Aborted => "aborted",
    }
}

/// Parses a motion table given as bytes (not from a file: the error names
/// it "table").
fn parse_table(bytes: &[u8]) -> Result<MotionTable<'_>, SimError> {
    MotionTable::parse(bytes).map_err(|e| SimError::Table {
        path: "table".into(),
        message: e.to_string(),
    })
}

/// Replays `table` on `plant`, starting at rest at the table's initial
/// configuration plus `initial_offset`. The operator holds enable from tick
/// 0 and presses start at tick 1.
pub fn replay(
    table_bytes: &[u8],
    plant: &Plant,
    sensors: &mut PressureSensors,
    initial_offset: [f64; 4],
) -> Result<ReplayLog, SimError> {
    replay_scenario(
        table_bytes,
        plant,
        sensors,
        initial_offset,
        &Scenario::NOMINAL,
    )
}

/// [`replay`] with the operator and sensor events of `scenario`.
pub fn replay_scenario(
    table_bytes: &[u8],
    plant: &Plant,
    sensors: &mut PressureSensors,
    initial_offset: [f64; 4],
    scenario: &Scenario,
) -> Result<ReplayLog, SimError> {
    let table = parse_table(table_bytes)?;
    let header = *table.header();
    let name = table.name().to_string();
    let initial: [f64; 4] = std::array::from_fn(|j| header.initial[j].to_f64() + initial_offset[j]);
    let mut controller = Controller::new(table.clone(), header.table_period_us)
        .map_err(|e| SimError::Invalid(format!("controller: {e}")))?;
    let period = f64::from(header.table_period_us) * 1e-6;
    let crane = &plant.chain.crane;
    let mut state: PlantState = plant.at_rest(initial, 2e6);
    let mut ticks = Vec::with_capacity(header.sample_count as usize + 100);
    let mut events = Vec::new();
    let mut last_state = State::Idle;
    let max_ticks = header.sample_count as usize + 200;
    let mut after_end = 0;
    for k in 0..max_ticks {
        let mut readings = sensors.read(&state);
        if let Some(f) = scenario.sensor_fault.filter(|f| k >= f.from_tick) {
            if let Some(c) = readings.counts.get_mut(f.channel) {
                *c = f.counts;
            }
        }
        let inputs = scenario.inputs(k);
        let out = controller.step(&readings, inputs);
        let st = out.status.state;
        if st != last_state {
            let message = match out.status.fault {
                Some(f) if st == State::Aborted => {
                    format!("{} → aborted: {f:?}", state_name(last_state))
                }
                _ => format!("{} → {}", state_name(last_state), state_name(st)),
            };
            events.push(Event {
                t: state.t,
                message,
            });
            last_state = st;
        }
        let running = st == State::Running;
        let sample = running.then_some(out.status.sample);
        let q_nominal = sample.map(|i| {
            let stride = u32::from(header.nominal_stride);
            let (row, within) = (i / stride, i % stride);
            let a = table.nominal_row(row);
            let b = table.nominal_row(row + 1);
            let w = f64::from(within) / f64::from(stride);
            std::array::from_fn(|j| (1.0 - w) * a[j].to_f64() + w * b[j].to_f64())
        });
        let tip = crane.forward(&state.q);
        let valves = out.valves.map(|v| v.to_f64());
        ticks.push(Tick {
            t: state.t,
            state: state_name(st),
            sample,
            q: state.q,
            q_nominal,
            estimate: out.status.estimate.map(|e| e.joints.map(|j| j.to_f64())),
            valves,
            pressures: std::array::from_fn(|ch| PressureSensors::true_pressure(&state, ch)),
            counts: readings.counts,
            tip: [tip.x, tip.y, tip.z],
            tip_nominal: q_nominal.map(|q| {
                let p = crane.forward(&q);
                [p.x, p.y, p.z]
            }),
            inputs,
            output: out,
        });
        if matches!(st, State::Finished | State::Aborted) {
            after_end += 1;
            if after_end > 50 {
                break;
            }
        }
        plant.advance(&mut state, &valves, period, DEFAULT_DT)?;
    }
    Ok(ReplayLog {
        name,
        period_us: header.table_period_us,
        ticks,
        events,
        final_state: state_name(last_state).to_string(),
    })
}

/// Summary figures of a replay.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Metrics {
    /// Largest boom-tip distance from the nominal tip at the same sample [m].
    pub tip_max_m: f64,
    /// RMS of it [m].
    pub tip_rms_m: f64,
    /// Largest |q − q_nominal| per joint.
    pub joint_max: [f64; 4],
    /// RMS |q − q_nominal| per joint.
    pub joint_rms: [f64; 4],
    /// Largest |estimate − q| per joint.
    pub estimate_max: [f64; 4],
    /// RMS |estimate − q| per joint.
    pub estimate_rms: [f64; 4],
    /// Tip deviation at the end of the motion [m].
    pub tip_final_m: f64,
    /// Running samples.
    pub samples: usize,
}

/// Metrics over the running ticks of a log.
pub fn metrics(log: &ReplayLog) -> Metrics {
    let mut m = Metrics::default();
    let (mut tip_sq, mut j_sq, mut e_sq, mut e_n) = (0.0, [0.0; 4], [0.0; 4], 0usize);
    for t in log.ticks.iter().filter(|t| t.sample.is_some()) {
        let (Some(qn), Some(tn)) = (t.q_nominal, t.tip_nominal) else {
            continue;
        };
        let d = ((0..3).map(|k| (t.tip[k] - tn[k]).powi(2)).sum::<f64>()).sqrt();
        m.tip_max_m = m.tip_max_m.max(d);
        m.tip_final_m = d;
        tip_sq += d * d;
        for j in 0..4 {
            let e = (t.q[j] - qn[j]).abs();
            m.joint_max[j] = m.joint_max[j].max(e);
            j_sq[j] += e * e;
        }
        if let Some(est) = t.estimate {
            e_n += 1;
            for j in 0..4 {
                let e = (est[j] - t.q[j]).abs();
                m.estimate_max[j] = m.estimate_max[j].max(e);
                e_sq[j] += e * e;
            }
        }
        m.samples += 1;
    }
    if m.samples > 0 {
        let n = m.samples as f64;
        m.tip_rms_m = (tip_sq / n).sqrt();
        m.joint_rms = j_sq.map(|v| (v / n).sqrt());
    }
    if e_n > 0 {
        m.estimate_rms = e_sq.map(|v| (v / e_n as f64).sqrt());
    }
    m
}
