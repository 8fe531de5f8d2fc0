//! Open-loop replay through `crane-core`: a simulated crane (a
//! [`SimCrane`](crate::sim::cranes::SimCrane)'s plant) driven by
//! `Controller::step` at the table's period with a zero-order hold, fed with
//! the simulated sensors' raw counts — the same crate the firmware runs —
//! under a [`Scenario`] of operator actions and injected faults. Produces a
//! tick-by-tick log and the metrics of Section VII.

use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::{Controller, JointPos, OperatorInputs, SafetyLimits, State, StepOutput};
use serde::Serialize;

use crate::build::sessions::{max_play_ticks, PLAY_TAIL_TICKS};
use crate::error::SimError;
use crate::sim::plant::{Plant, PlantState, REST_PRELOAD_PA};
use crate::sim::sensors::PressureSensors;

/// One controller tick of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct Tick {
    /// Time \[s\].
    pub t: f64,
    /// Controller state after the tick.
    #[serde(serialize_with = "serialize_state")]
    pub state: State,
    /// Table sample (while running).
    pub sample: Option<u32>,
    /// True joint positions.
    pub q: [f64; 4],
    /// Nominal joint positions of the table at this sample.
    pub q_nominal: Option<[f64; 4]>,
    /// The controller's estimate.
    pub estimate: Option<[f64; 4]>,
    /// Bit j: joint j's estimate was clamped to the fitted domain.
    pub estimate_out_of_domain: u8,
    /// Bit j: joint j is not observed (its "estimate" is the nominal).
    pub estimate_unobserved: u8,
    /// The controller's low-pass-filtered ΔP per actuator \[Pa\].
    pub filtered_dp: [i32; 4],
    /// The tip mass the controller estimated at rest (frozen at start).
    #[serde(serialize_with = "serialize_kilograms")]
    pub load: crane_core::Kilograms,
    /// The pressure-residual rule's smoothed squared residual d̄² so far
    /// (`crane_core::residual`; 0 before the first running tick).
    pub residual: f64,
    /// This run's limit of it (`crane_core::residual::LimitPlane` of the
    /// conditions read at rest; 0 before the first running tick or when
    /// the rule does not judge).
    pub residual_limit: f64,
    /// The trim's correction in the valve commands (−1 … 1; 0 open loop).
    pub trim: [f64; 4],
    /// Valve commands (−1 … 1).
    pub valves: [f64; 4],
    /// True chamber pressures \[Pa\]: A0, B0, A1, B1, …
    pub pressures: [f64; 8],
    /// Raw sensor counts.
    pub counts: [u16; 8],
    /// The oil temperature transmitter's counts.
    pub oil_counts: u16,
    /// True boom-tip position \[m\].
    pub tip: [f64; 3],
    /// Nominal boom-tip position \[m\].
    pub tip_nominal: Option<[f64; 3]>,
    /// The operator inputs given to `Controller::step` (golden vectors).
    #[serde(skip)]
    pub inputs: OperatorInputs,
    /// The raw output of `Controller::step` (golden vectors).
    #[serde(skip)]
    pub output: StepOutput,
}

impl Tick {
    /// The tip's distance to the plan's tip at this tick's sample \[m\], if
    /// the tick has a plan.
    pub fn tip_off_plan(&self) -> Option<f64> {
        let n = self.tip_nominal?;
        Some(((0..3).map(|k| (self.tip[k] - n[k]).powi(2)).sum::<f64>()).sqrt())
    }
}

/// What the operator, the sensors and the valves do during a replay, tick
/// by tick (ticks counted from the first tick of the replay; the motion
/// starts at `start_at`).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Tick at which the operator presses start (enable is held from tick
    /// 0, so the crane sits armed and at rest before it).
    pub start_at: usize,
    /// Tick at which the operator lets go of the dead-man (never if `None`).
    pub release_enable_at: Option<usize>,
    /// Tick from which the operator holds stop (never if `None`).
    pub stop_at: Option<usize>,
    /// Sensor faults.
    pub sensor_faults: Vec<SensorFault>,
    /// Valve faults.
    pub valve_faults: Vec<ValveFault>,
    /// The replay ends before this tick (never if `None`): e.g. a static
    /// calibration pose that records the crane at rest and never starts.
    pub end_at: Option<usize>,
    /// The slew reference switch stuck from a tick on: `(tick, made)`, made
    /// (stuck on: it reports its target whatever the slew does) or open (a
    /// broken wire, a dead switch). `None`: it follows the slew.
    pub slew_switch_stuck: Option<(usize, bool)>,
    /// The telescope reference switch stuck from a tick on, as
    /// `slew_switch_stuck`. `None`: it follows the telescope.
    pub telescope_switch_stuck: Option<(usize, bool)>,
    /// The crane under other operating conditions from a tick on (a load
    /// dropped, the oil warmer, the pump shared), in tick order: from its
    /// tick the replay integrates that plant instead of the one it was
    /// given, from the state reached.
    pub plant_changes: Vec<PlantChange>,
    /// The lower chambers' pressure the crane rests at before the start
    /// \[Pa\] (`plant::REST_PRELOAD_RANGE_PA`: what the move before it
    /// left); `None`: `plant::REST_PRELOAD_PA`.
    pub rest_preload_pa: Option<f64>,
}

/// The crane's plant from a tick on ([`Scenario::plant_changes`]).
#[derive(Debug, Clone)]
pub struct PlantChange {
    /// First tick on the new plant.
    pub from_tick: usize,
    /// The plant (shared: the campaign's cases clone their scenarios).
    pub plant: std::sync::Arc<Plant>,
}

/// Two changes are equal when they switch at the same tick to the same
/// plant object (a plant has no meaningful equality of its own: it holds
/// floating-point models built from a plant file).
impl PartialEq for PlantChange {
    fn eq(&self, other: &PlantChange) -> bool {
        self.from_tick == other.from_tick && std::sync::Arc::ptr_eq(&self.plant, &other.plant)
    }
}

pub use crate::build::sessions::{interpolated, parse_table, seeded_start, DEFAULT_START_TICK};

/// What a faulty sensor channel reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFaultKind {
    /// Open wire: 0 counts.
    Open,
    /// Short to the supply rail: full-scale counts (4095).
    Short,
    /// Stuck: holds the pressure it read on the fault tick, or `value_pa`.
    Stuck {
        /// The stuck pressure \[Pa\], if given.
        value_pa: Option<f64>,
    },
    /// Drift: adds `rate_pa_per_s` × time since the fault.
    Drift {
        /// Drift rate [Pa/s].
        rate_pa_per_s: f64,
    },
    /// Spike: adds `value_pa` on the fault tick only.
    Spike {
        /// Spike height \[Pa\].
        value_pa: f64,
    },
    /// Zero shift: adds `value_pa` to every reading from the fault on (a
    /// transducer's zero moved since the table was made).
    Offset {
        /// Zero shift \[Pa\].
        value_pa: f64,
    },
    /// Gain error: the reading is `gain` × what it would be (a transducer's
    /// span changed: ageing, a supply-voltage fault in a ratiometric one).
    Gain {
        /// Factor on the reading.
        gain: f64,
    },
}

/// A sensor fault from a tick on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    /// Channel (2·actuator for chamber A, +1 for B).
    pub channel: usize,
    /// First faulty tick.
    pub from_tick: usize,
    /// What the channel reads.
    pub kind: SensorFaultKind,
}

/// What a faulty valve does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValveFaultKind {
    /// Dead (no current, broken coil): the spool stays at rest whatever the
    /// command.
    Dead,
    /// Stuck: the spool target holds `value` (−1 … 1) whatever the command.
    Stuck {
        /// The stuck command.
        value: f64,
    },
    /// Weak: the spool opens only `gain` × the command (0 … 1): a worn or
    /// sticking pilot stage, a failing amplifier, a clogged pilot filter.
    /// The valve answers, but too little.
    Weak {
        /// Share of the command the spool follows.
        gain: f64,
    },
}

/// A valve fault from a tick on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveFault {
    /// Valve (joint order).
    pub valve: usize,
    /// First faulty tick.
    pub from_tick: usize,
    /// What the valve does.
    pub kind: ValveFaultKind,
}

impl Scenario {
    /// The plain run: enable held throughout, start after
    /// [`DEFAULT_START_TICK`] ticks at rest, no faults.
    pub const NOMINAL: Scenario = Scenario {
        start_at: DEFAULT_START_TICK,
        release_enable_at: None,
        stop_at: None,
        sensor_faults: Vec::new(),
        valve_faults: Vec::new(),
        end_at: None,
        slew_switch_stuck: None,
        telescope_switch_stuck: None,
        plant_changes: Vec::new(),
        rest_preload_pa: None,
    };

    /// What the slew reference switch reports at tick `k` when the slew is
    /// (`at_reference` true) or is not within its window: that, or what a
    /// stuck switch reports.
    pub fn slew_switch(&self, k: usize, at_reference: bool) -> bool {
        Self::switch(self.slew_switch_stuck, k, at_reference)
    }

    /// What the telescope reference switch reports at tick `k`, as
    /// [`Self::slew_switch`] for the telescope.
    pub fn telescope_switch(&self, k: usize, at_reference: bool) -> bool {
        Self::switch(self.telescope_switch_stuck, k, at_reference)
    }

    fn switch(stuck: Option<(usize, bool)>, k: usize, at_reference: bool) -> bool {
        match stuck {
            Some((from, made)) if k >= from => made,
            _ => at_reference,
        }
    }

    /// The operator's inputs at tick `k`: enable held from tick 0 (until
    /// released), start pressed at `start_at`; the reference switches open
    /// (the replay sets them from the crane, [`Self::slew_switch`],
    /// [`Self::telescope_switch`]).
    pub fn inputs(&self, k: usize) -> OperatorInputs {
        OperatorInputs {
            enable: self.release_enable_at.is_none_or(|r| k < r),
            start: k == self.start_at,
            stop: self.stop_at.is_some_and(|s| k >= s),
            reset: false,
            slew_reference: false,
            telescope_reference: false,
        }
    }

    /// Applies the sensor faults active at tick `k` to `readings`;
    /// `stuck` holds each stuck channel's counts once it is stuck.
    fn corrupt(
        &self,
        k: usize,
        period_s: f64,
        readings: &mut crane_core::SensorReadings,
        stuck: &mut [Option<u16>; 8],
        calibration: &crane_core::SensorCalibration,
    ) {
        for f in self.sensor_faults.iter().filter(|f| k >= f.from_tick) {
            let Some(c) = readings.counts.get_mut(f.channel) else {
                continue;
            };
            let pa = calibration.to_pascal(*c).raw() as f64;
            *c = match f.kind {
                SensorFaultKind::Open => 0,
                SensorFaultKind::Short => 4095,
                SensorFaultKind::Stuck { value_pa } => *stuck[f.channel]
                    .get_or_insert_with(|| value_pa.map_or(*c, |v| calibration.to_counts(v))),
                SensorFaultKind::Drift { rate_pa_per_s } => {
                    let dt = (k - f.from_tick) as f64 * period_s;
                    calibration.to_counts(pa + rate_pa_per_s * dt)
                }
                SensorFaultKind::Spike { value_pa } if k == f.from_tick => {
                    calibration.to_counts(pa + value_pa)
                }
                SensorFaultKind::Spike { .. } => *c,
                SensorFaultKind::Offset { value_pa } => calibration.to_counts(pa + value_pa),
                SensorFaultKind::Gain { gain } => calibration.to_counts(pa * gain),
            };
        }
    }

    /// The plant of the last change at or before tick `k`, if any.
    fn plant_at(&self, k: usize) -> Option<&Plant> {
        self.plant_changes
            .iter()
            .rev()
            .find(|c| k >= c.from_tick)
            .map(|c| &*c.plant)
    }

    /// The commands the valves act on at tick `k`.
    fn valve_commands(&self, k: usize, commanded: [f64; 4]) -> [f64; 4] {
        let mut u = commanded;
        for f in self.valve_faults.iter().filter(|f| k >= f.from_tick) {
            if let Some(slot) = u.get_mut(f.valve) {
                *slot = match f.kind {
                    ValveFaultKind::Dead => 0.0,
                    ValveFaultKind::Stuck { value } => value,
                    ValveFaultKind::Weak { gain } => gain * *slot,
                };
            }
        }
        u
    }
}

/// A supervisor or state event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Time \[s\].
    pub t: f64,
    /// What happened.
    pub message: String,
}

/// A replay's log.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayLog {
    /// Motion name.
    pub name: String,
    /// Controller (and table) period \[µs\].
    pub period_us: u32,
    /// The key-on zeroing's readings, before the ticks
    /// (`crane_core::zeroing`).
    #[serde(skip)]
    pub key_on: Vec<crane_core::SensorReadings>,
    /// Ticks.
    pub ticks: Vec<Tick>,
    /// Events (state changes and faults).
    pub events: Vec<Event>,
    /// Final controller state.
    #[serde(serialize_with = "serialize_state")]
    pub final_state: State,
    /// The abort reason (`Fault` variant name), if the run aborted.
    pub fault: Option<String>,
    /// Time of the abort \[s\], if any.
    pub abort_t_s: Option<f64>,
    /// Whether any joint went past its limit into the end-stop margin.
    pub joint_limit_contact: bool,
    /// Whether that happened while the motion ran (up to and including the
    /// tick that ended it): what the supervisor answers for. After it, a
    /// spool stuck open keeps moving its actuator whatever the controller
    /// commands.
    pub joint_limit_contact_running: bool,
    /// The table's provenance fingerprint (hex).
    pub fingerprint: String,
    /// The crane's kinematics (for the logs' 3D scene).
    #[serde(skip)]
    pub crane: crane_motions::crane::Crane,
    /// Each joint's hydraulic cylinder pins, if it has a boom cylinder
    /// (the slew's rotary actuator and the telescope's in-line cylinder
    /// have none), for the logs' 3D scene.
    #[serde(skip)]
    pub cylinders: [Option<crane_motions::linkage::CylinderPins>; 4],
}

/// A state as the logs and reports write it: `idle`, `armed`, `running`,
/// `finished`, `aborted`.
pub fn serialize_state<S: serde::Serializer>(state: &State, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(state.name())
}

/// A mass as logs write it: kilograms.
pub fn serialize_kilograms<S: serde::Serializer>(
    m: &crane_core::Kilograms,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.serialize_f64(m.to_f64())
}

/// Replays `table` on `plant`, starting at rest at the table's initial
/// configuration plus `initial_offset`, under `scenario`.
pub fn replay(
    table_bytes: &[u8],
    plant: &Plant,
    sensors: &mut PressureSensors,
    initial_offset: [f64; 4],
    scenario: &Scenario,
) -> Result<ReplayLog, SimError> {
    replay_within(
        table_bytes,
        plant,
        sensors,
        initial_offset,
        scenario,
        &SafetyLimits::FIRMWARE,
    )
}

/// [`replay`] with the controller made within `safety` instead of the
/// firmware's: the bake's calibration and validation replays of
/// provisional tables use [`SafetyLimits::UNBOUNDED`].
pub fn replay_within(
    table_bytes: &[u8],
    plant: &Plant,
    sensors: &mut PressureSensors,
    initial_offset: [f64; 4],
    scenario: &Scenario,
    safety: &SafetyLimits,
) -> Result<ReplayLog, SimError> {
    let table = parse_table(table_bytes)?;
    let header = *table.header();
    let name = table.name().to_string();
    let initial: [f64; 4] = std::array::from_fn(|j| header.initial[j].to_f64() + initial_offset[j]);
    let mut controller = Controller::with_limits(table.clone(), header.table_period_us, safety)?;
    let period = f64::from(header.table_period_us) * 1e-6;
    let key_on = key_on_zeroing(&mut controller, plant, sensors, scenario, &header.sensor);
    // the simulated installation: reference switches at the motion's start
    // slew angle and telescope extension, each made within its table
    // window (none: never made), switching exactly at the window's ends
    let at_reference = |q: &[f64; 4], joint: usize, window: crane_core::JointPos| {
        (q[joint] - header.initial[joint].to_f64()).abs() < window.to_f64()
    };
    let mut state: PlantState =
        plant.at_rest(initial, scenario.rest_preload_pa.unwrap_or(REST_PRELOAD_PA));
    let mut ticks = Vec::with_capacity(header.sample_count as usize + scenario.start_at + 100);
    let mut events = EventLog::default();
    let mut contact = Contact::default();
    // the play session's length (`sessions::play_len`)
    let max_ticks = max_play_ticks(header.sample_count as usize, scenario.start_at, false)
        + positioning_ticks(&table, safety);
    let mut after_end = 0;
    let mut stuck = [None; 8];
    let max_ticks = scenario.end_at.map_or(max_ticks, |e| e.min(max_ticks));
    for k in 0..max_ticks {
        let oil_c = scenario
            .plant_at(k)
            .unwrap_or(plant)
            .hydraulics
            .params
            .oil_temperature();
        let mut readings = sensors.read(&state, oil_c);
        scenario.corrupt(k, period, &mut readings, &mut stuck, &header.sensor);
        let mut inputs = scenario.inputs(k);
        inputs.slew_reference =
            scenario.slew_switch(k, at_reference(&state.q, 0, header.slew_reference_window));
        inputs.telescope_reference = scenario.telescope_switch(
            k,
            at_reference(&state.q, 3, header.telescope_reference_window),
        );
        let out = controller.step(&readings, inputs);
        let st = out.status.state;
        events.observe(state.t, st, out.status.fault);
        contact.observe(plant, &state.q, st);
        let tick = tick_of(&table, plant, &state, &controller, out, &readings, inputs);
        let valves = tick.valves;
        ticks.push(tick);
        if matches!(st, State::Finished | State::Aborted) {
            after_end += 1;
            if after_end == PLAY_TAIL_TICKS {
                break;
            }
        }
        let applied = scenario.valve_commands(k, valves);
        let plant = scenario.plant_at(k).unwrap_or(plant);
        plant.advance(&mut state, &applied, period, plant.step_s)?;
    }
    Ok(ReplayLog {
        name,
        period_us: header.table_period_us,
        key_on,
        ticks,
        events: events.events,
        final_state: events.last_state,
        fault: events.fault,
        abort_t_s: events.abort_t_s,
        joint_limit_contact: contact.any,
        joint_limit_contact_running: contact.running,
        fingerprint: crate::build::digest::hex(&header.fingerprint),
        crane: plant.chain.crane.clone(),
        cylinders: std::array::from_fn(|j| {
            plant
                .hydraulics
                .params
                .actuators
                .get(j)
                .and_then(|a| a.pins())
        }),
    })
}

/// The longest the positioning before a start of `table` can take under
/// `safety` \[ticks\]: every pass's longest move and settle, and the
/// check's tick before the table plays.
fn positioning_ticks(table: &crane_core::MotionTable<'_>, safety: &SafetyLimits) -> usize {
    let p = table.positioning();
    let move_ticks = usize::from(safety.max_positioning_move_ticks(table.header().table_period_us));
    usize::from(p.passes) * (move_ticks + usize::from(p.settle_ticks)) + usize::from(p.passes > 0)
}

/// A replay's events as they happen: each state change (an abort with
/// its fault) and each change of why the controller refuses to arm.
struct EventLog {
    events: Vec<Event>,
    last_state: State,
    refusing: Option<crane_core::Fault>,
    fault: Option<String>,
    abort_t_s: Option<f64>,
}

impl Default for EventLog {
    /// No event yet, the controller idle.
    fn default() -> EventLog {
        EventLog {
            events: Vec::new(),
            last_state: State::Idle,
            refusing: None,
            fault: None,
            abort_t_s: None,
        }
    }
}

impl EventLog {
    /// The controller's state `st` and fault after the tick at time `t`.
    fn observe(&mut self, t: f64, st: State, fault: Option<crane_core::Fault>) {
        if st != self.last_state {
            let message = match fault {
                Some(f) if st == State::Aborted => {
                    self.fault = Some(f.name().to_string());
                    self.abort_t_s = Some(t);
                    format!("{} → aborted: {f:?}", self.last_state.name())
                }
                _ => format!("{} → {}", self.last_state.name(), st.name()),
            };
            self.events.push(Event { t, message });
            self.last_state = st;
        }
        let refusal = fault.filter(|_| st == State::Idle);
        if refusal != self.refusing {
            if let Some(f) = refusal {
                self.events.push(Event {
                    t,
                    message: format!("arming refused: {f:?}"),
                });
            }
            self.refusing = refusal;
        }
    }
}

/// Whether a joint went beyond its limit by more than the end stops'
/// margin: ever, and while the run had not ended (the tick that ends it
/// included).
#[derive(Default)]
struct Contact {
    any: bool,
    running: bool,
    was_running: bool,
    ended: bool,
}

impl Contact {
    /// The crane at `q` after a tick that left the controller in `st`.
    fn observe(&mut self, plant: &Plant, q: &[f64; 4], st: State) {
        let limits = &plant.chain.crane.limits;
        let margin = plant.hydraulics.params.end_stops.margin;
        let beyond =
            (0..4).any(|j| q[j] < limits.q_min[j] - margin || q[j] > limits.q_max[j] + margin);
        self.any |= beyond;
        self.running |= beyond && !self.ended;
        self.ended |= self.was_running && st != State::Running;
        self.was_running |= st == State::Running;
    }
}

/// The log's tick: the crane at `state`, what `controller` made of
/// `readings` and `inputs` (its output `out`).
fn tick_of(
    table: &crane_core::MotionTable<'_>,
    plant: &Plant,
    state: &PlantState,
    controller: &Controller<'_>,
    out: StepOutput,
    readings: &crane_core::SensorReadings,
    inputs: OperatorInputs,
) -> Tick {
    let st = out.status.state;
    let sample = (st == State::Running).then_some(out.status.sample);
    let q_nominal =
        sample.map(|i| interpolated(table, i, |r| table.nominal_row(r).map(JointPos::to_f64)));
    let tip = plant.chain.tip(&state.q);
    let estimate = out.status.estimate;
    Tick {
        t: state.t,
        state: st,
        sample,
        q: state.q,
        q_nominal,
        estimate: estimate.map(|e| e.joints.map(|j| j.to_f64())),
        estimate_out_of_domain: estimate.map_or(0, |e| e.out_of_domain),
        estimate_unobserved: estimate.map_or(0, |e| e.unobserved),
        filtered_dp: controller.filtered_dp().map(|p| p.raw()),
        load: controller.estimated_load(),
        residual: controller.residual_mean_q16() as f64 / 65536.0,
        residual_limit: f64::from(controller.residual_limit_q8()) / 256.0,
        trim: controller.trim_correction().map(|v| v.to_f64()),
        valves: out.valves.map(|v| v.to_f64()),
        pressures: std::array::from_fn(|ch| PressureSensors::true_pressure(state, ch)),
        counts: readings.counts,
        oil_counts: readings.oil_counts,
        tip: [tip.x, tip.y, tip.z],
        tip_nominal: q_nominal.map(|q| {
            let p = plant.chain.tip(&q);
            [p.x, p.y, p.z]
        }),
        inputs,
        output: out,
    }
}

/// The board's key-on zeroing ([`crane_core::zeroing`]) on the simulated
/// crane: [`ZERO_TICKS`] readings with every chamber vented to the tank,
/// through the scenario's sensor faults that act from key-on (tick 0),
/// handed to `controller` (which refuses every start if they are beyond
/// the firmware's bound). Returns the readings, for the golden vectors.
fn key_on_zeroing(
    controller: &mut Controller<'_>,
    plant: &Plant,
    sensors: &mut PressureSensors,
    scenario: &Scenario,
    calibration: &crane_core::SensorCalibration,
) -> Vec<crane_core::SensorReadings> {
    let params = &plant.hydraulics.params;
    let mut stuck = [None; 8];
    let mut zero = KeyOnZero::default();
    let readings: Vec<_> = (0..ZERO_TICKS)
        .map(|_| {
            let mut r = sensors.read_vented(params.supply.tank_pa, params.oil_temperature());
            scenario.corrupt(0, 0.0, &mut r, &mut stuck, calibration);
            zero.feed(Some(&r));
            r
        })
        .collect();
    // a refusal is the controller's state from here on (it aborts with the
    // fault and refuses every start): the replay records it
    let _ = controller.set_zero(&zero);
    readings
}

/// Summary figures of a replay.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Metrics {
    /// Largest boom-tip distance from the nominal tip at the same sample \[m\].
    pub tip_max_m: f64,
    /// RMS of it \[m\].
    pub tip_rms_m: f64,
    /// Largest |q − q_nominal| per joint.
    pub joint_max: [f64; 4],
    /// RMS |q − q_nominal| per joint.
    pub joint_rms: [f64; 4],
    /// Largest |estimate − q| per joint.
    pub estimate_max: [f64; 4],
    /// RMS |estimate − q| per joint.
    pub estimate_rms: [f64; 4],
    /// Fraction of the running ticks with an estimate clamped to the fitted
    /// domain, per joint.
    pub estimate_out_of_domain: [f64; 4],
    /// Tip deviation at the end of the motion \[m\].
    pub tip_final_m: f64,
    /// Tip deviation on the first running sample \[m\]: the start offset
    /// alone.
    pub tip_start_m: f64,
    /// Running samples.
    pub samples: usize,
}

/// Metrics over the running ticks of a log.
pub fn metrics(log: &ReplayLog) -> Metrics {
    let mut m = Metrics::default();
    let (mut tip_sq, mut j_sq, mut e_sq, mut e_n) = (0.0, [0.0; 4], [0.0; 4], 0usize);
    for t in log.ticks.iter().filter(|t| t.sample.is_some()) {
        let (Some(qn), Some(d)) = (t.q_nominal, t.tip_off_plan()) else {
            continue;
        };
        if m.samples == 0 {
            m.tip_start_m = d;
        }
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
                if t.estimate_out_of_domain & (1 << j) != 0 {
                    m.estimate_out_of_domain[j] += 1.0;
                }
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
        m.estimate_out_of_domain = m.estimate_out_of_domain.map(|v| v / e_n as f64);
    }
    m
}
