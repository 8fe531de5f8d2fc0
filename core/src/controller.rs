//! `Controller::step`, once per control tick: the operator state machine,
//! the feed-forward player, the pressure-based estimator and the supervisor.
//!
//! States: `Idle` → `Armed` (operator enable / dead-man held) → `Running`
//! (a rising edge of start, with the crane within the table's start
//! tolerance) → `Finished`; or `Aborted` with a [`Fault`]. Stop, or release of
//! the dead-man, neutralizes the valves on the same tick. `Finished` and
//! `Aborted` hold until the reset input. Valves are neutral in every state
//! but `Running` and `Positioning` ([`crate::positioning`]: a table that
//! positions its start goes `Armed` → `Positioning` → `Running` when the
//! booms start far enough off).
//!
//! Timing: tick k of a run is at t = k·period_us; the table sample is
//! i = ⌊t / table_period⌋ and the command is interpolated linearly between
//! samples i and i + 1 with weight (t mod table_period)/table_period, rounded
//! to nearest. The run finishes once t passes the last sample.
//!
//! Load points ([`crate::load`]): while armed, the tip mass is estimated
//! from the rest average; a start outside the table's accepted range is
//! refused (`Fault::PayloadOutOfRange`); the estimate is frozen at start,
//! and every valve command and nominal ΔP row is blended between the two
//! load points around it.
//!
//! Control mode trim ([`crate::trim`]): a running tick's command is the
//! interpolated feed-forward plus the trim's bounded correction from the
//! estimate the supervisor judged; open loop, the feed-forward alone.
//!
//! Only integer arithmetic, all of it checked or saturating: the same table
//! and inputs give the same outputs, bit for bit, on every target.

use crate::estimator::{
    band_scale_q16, estimate, estimate_map, DpFilter, Estimate, MapEstimate, LOAD_UNIT_KG,
};
use crate::fixed::{Celsius, JointPos, Kilograms, Pascal, ValveCommand};
use crate::load::{blend_rows, Blend};
use crate::oil::OilAverage;
use crate::plausibility::StuckDetector;
use crate::positioning;
use crate::reference::TelescopeReference;
use crate::residual::{self, Residual};
use crate::safety::SafetyLimits;
use crate::sensor::SensorReadings;
use crate::table::{EstimatorKind, MotionTable, PERIOD_RANGE_US};
use crate::trim::{self, TrimParams};
use crate::zeroing::{KeyOnZero, ZeroRefusal};
use crate::JOINT_COUNT;

/// Operator inputs of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OperatorInputs {
    /// Enable / dead-man switch held.
    pub enable: bool,
    /// Start button (a run starts on its rising edge while armed).
    pub start: bool,
    /// Stop button (neutralizes and aborts a run on the same tick).
    pub stop: bool,
    /// Reset button (leaves `Finished` or `Aborted` for `Idle`).
    pub reset: bool,
    /// The slew reference switch is made: a proximity switch at the
    /// motion's start angle sees its target (not an operator control; read
    /// with the panel). The start requires it; while running it must agree
    /// with the nominal slew (FORMAT.md, "The slew reference switch").
    pub slew_reference: bool,
    /// The telescope reference switch is made: a proximity switch sees its
    /// target while the telescope is within the table's window of the
    /// motion's start extension. The start requires it; its edges while
    /// running measure the telescope's offset from its plan (FORMAT.md,
    /// "The telescope reference switch").
    pub telescope_reference: bool,
}

/// Controller state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum State {
    /// Waiting for the operator's enable.
    Idle,
    /// Enable held; waiting for start.
    Armed,
    /// Start accepted; moving the booms onto the table's start, settling,
    /// checking again ([`crate::positioning`]) before the table plays.
    Positioning,
    /// Playing the table.
    Running,
    /// The table played to its end.
    Finished,
    /// Stopped by a fault or by the operator; see the status's fault.
    Aborted,
}

impl State {
    /// Whether the valves may be open in this state: running, or
    /// positioning the booms before the table plays. The firmware powers
    /// the valve drivers only then.
    pub fn opens_valves(self) -> bool {
        matches!(self, State::Running | State::Positioning)
    }

    /// The state's lowercase name, as logs and reports write it.
    pub fn name(self) -> &'static str {
        match self {
            State::Idle => "idle",
            State::Armed => "armed",
            State::Positioning => "positioning",
            State::Running => "running",
            State::Finished => "finished",
            State::Aborted => "aborted",
        }
    }
}

impl core::fmt::Display for State {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a run was refused or aborted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Fault {
    /// A pressure reading is outside the sensor's valid range (open wire or
    /// short).
    SensorOutOfRange {
        /// Channel (2·actuator for chamber A, +1 for B).
        channel: u8,
        /// The reading \[counts\].
        counts: u16,
    },
    /// An actuator's ΔP is outside the range the table allows while running.
    PressureOutOfRange {
        /// Actuator.
        actuator: u8,
        /// Its ΔP.
        dp: Pascal,
    },
    /// The estimate left the nominal motion by more than the table allows
    /// for more than the allowed number of consecutive ticks.
    DeviationExceeded {
        /// Joint.
        joint: u8,
        /// |estimate − nominal|, raw Q16.
        deviation: u32,
    },
    /// The estimate's deviation from the nominal motion changed since the
    /// start by more than the table allows, for more than the allowed
    /// number of consecutive ticks: the joint falls behind or runs ahead
    /// of its plan along the motion (a weak or sticking valve), which a
    /// start offset does not do.
    DeviationGrew {
        /// Joint.
        joint: u8,
        /// |(estimate − nominal) − (estimate − nominal at start)|, raw Q16.
        growth: u32,
    },
    /// At start, the crane is not within the start tolerance of the table's
    /// initial configuration.
    StartOutOfTolerance {
        /// Joint.
        joint: u8,
        /// |estimate − initial|, raw Q16.
        deviation: u32,
    },
    /// The operator pressed stop during the run.
    OperatorStop,
    /// The operator released the dead-man during the run.
    DeadManReleased,
    /// The firmware missed a tick deadline (the previous tick overran the
    /// period); reported through [`Controller::abort_external`].
    DeadlineMissed,
    /// The firmware could not write the valve outputs; reported through
    /// [`Controller::abort_external`].
    OutputFailed,
    /// A pressure channel stayed frozen while the motion says its
    /// actuator's pressure must change, or longer than a live transducer's
    /// noise lets a reading hold (`plausibility`).
    SensorStuck {
        /// Channel (2·actuator for chamber A, +1 for B).
        channel: u8,
    },
    /// A pressure reading changed by more than a chamber pressure can in
    /// one tick ([`SafetyLimits::max_reading_step`]): an in-range spike.
    SensorJump {
        /// Channel (2·actuator for chamber A, +1 for B).
        channel: u8,
        /// The reading that jumped \[counts\].
        counts: u16,
    },
    /// At start, the slew reference switch is not made: the slew is not at
    /// the motion's start angle (or the switch's wire is broken), which the
    /// pressures cannot tell at rest.
    SlewNotAtReference,
    /// At start, the telescope reference switch is not made: the telescope
    /// is not at the motion's start extension (or the switch's wire is
    /// broken), which the pressures cannot tell at rest.
    TelescopeNotAtReference,
    /// While running, the slew reference switch disagreed with the nominal
    /// slew for more than the allowed number of consecutive ticks.
    SlewReferenceMismatch {
        /// `true`: still made though the slew should have left its start
        /// angle (the slew is not moving, or the switch is stuck on);
        /// `false`: lost though the slew should be at its start angle (the
        /// slew moved off its plan, or a broken wire).
        made: bool,
    },
    /// (Pressure map) an actuator's filtered ΔP left the band the
    /// calibration runs showed in the current window (the window's domain)
    /// for more than the allowed number of consecutive ticks: the crane is
    /// not loaded as a crane following the plan is (a dead or stuck valve,
    /// a drifting transducer, a payload the table was not made for).
    PressureOffBand {
        /// Actuator.
        actuator: u8,
    },
    /// (Pressure map) the map's inputs left what a healthy crane shows from
    /// this run's start: the smoothed squared residual d̄² of the window's
    /// residual model rose above the table's limit ([`crate::residual`]):
    /// a weak valve, or any fault that changes how the pressures build
    /// along the motion.
    PressureResidual {
        /// The smoothed d² when it aborted, Q16 (saturated to u32).
        residual: u32,
    },
    /// (Control mode trim) a joint's trim correction stayed at its
    /// authority for more than the table's saturation ticks: the crane is
    /// further from its plan than the trim may pull it back, or its valve
    /// does not answer ([`crate::trim`]).
    TrimSaturated {
        /// Joint.
        joint: u8,
    },
    /// At start, the tip mass the rest pressures say is outside the range
    /// the table was calibrated for ([`crate::load`]): a load heavier or
    /// lighter than any its recordings and calibration saw, which its
    /// feed-forward would not carry along the plan.
    PayloadOutOfRange {
        /// The estimated tip mass.
        estimated: Kilograms,
    },
    /// At start, a table that reads the oil temperature ("Oil points", FORMAT.md)
    /// finds its transmitter's reading outside the valid range (open wire
    /// or short), or no valid reading since key-on.
    OilSensorOutOfRange {
        /// The reading \[counts\].
        counts: u16,
    },
    /// At start, the oil temperature averaged at rest is outside the range
    /// the table's oil points serve: colder or hotter oil than any its
    /// recordings saw.
    OilTemperatureOutOfRange {
        /// The measured temperature.
        measured: Celsius,
    },
    /// The key-on zeroing did not complete (an ADC reading failed during
    /// it): every start is refused until the next key-on
    /// ([`crate::zeroing`]).
    NotZeroed,
    /// At key-on a vented channel read more than the firmware's
    /// `max_zero_offset` from 0 Pa: its transducer is out of its tolerance,
    /// or the crane was not vented. Every start is refused until the next
    /// key-on.
    ZeroOutOfRange {
        /// Channel (2·actuator for chamber A, +1 for B).
        channel: u8,
        /// Its key-on average \[counts\].
        counts: u16,
    },
    /// (Commissioning plays) a joint's commissioning-kit position left the
    /// table's nominal position by more than the commissioning plan's
    /// following-error limit while running; reported through
    /// [`Controller::abort_external`] by the firmware's play mode.
    KitFollowingError {
        /// Joint.
        joint: u8,
        /// |kit − nominal|, raw Q16.
        deviation: u32,
    },
    /// (Commissioning plays) a commissioning-kit channel read outside its
    /// plausible range, or its converter failed (read as 0 counts);
    /// reported through [`Controller::abort_external`].
    KitSensorOutOfRange {
        /// The kit channel (joint).
        channel: u8,
        /// Its counts.
        counts: u16,
    },
}

/// What a tick reports besides the valve commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// State after this tick.
    pub state: State,
    /// Table sample of this tick (0 when not running).
    pub sample: u32,
    /// Joint estimate, when the table's estimator covers the sample (with
    /// per-joint flags: out of the fitted domain, not observed).
    pub estimate: Option<Estimate>,
    /// The active fault: the abort reason, or a sensor fault that keeps the
    /// controller from arming.
    pub fault: Option<Fault>,
}

/// Output of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StepOutput {
    /// Valve commands, joint order.
    pub valves: [ValveCommand; JOINT_COUNT],
    /// Status.
    pub status: Status,
}

/// What the board outputs on every key-on tick: valves neutral, idle, no
/// estimate, no fault (no motion is selected yet).
pub const ZEROING_OUTPUT: StepOutput = StepOutput {
    valves: [ValveCommand::NEUTRAL; crate::JOINT_COUNT],
    status: Status {
        state: State::Idle,
        sample: 0,
        estimate: None,
        fault: None,
    },
};

/// A controller could not be configured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// The controller period is outside 100 µs … 1 s.
    PeriodOutOfRange {
        /// The period \[µs\].
        period_us: u32,
    },
    /// The controller period is longer than the table period: samples would
    /// be skipped.
    PeriodLongerThanTable {
        /// Controller period \[µs\].
        period_us: u32,
        /// Table period \[µs\].
        table_period_us: u32,
    },
    /// A table field would loosen one of the firmware's
    /// [`SafetyLimits`]; the field is named as in FORMAT.md.
    LoosensSafetyLimit {
        /// The field.
        field: &'static str,
    },
}

impl core::error::Error for ConfigError {}

impl Fault {
    /// The fault's variant name (`DeviationExceeded`, …), as logs and
    /// reports name it.
    pub fn name(&self) -> &'static str {
        match self {
            Fault::SensorOutOfRange { .. } => "SensorOutOfRange",
            Fault::PressureOutOfRange { .. } => "PressureOutOfRange",
            Fault::DeviationExceeded { .. } => "DeviationExceeded",
            Fault::DeviationGrew { .. } => "DeviationGrew",
            Fault::StartOutOfTolerance { .. } => "StartOutOfTolerance",
            Fault::OperatorStop => "OperatorStop",
            Fault::DeadManReleased => "DeadManReleased",
            Fault::DeadlineMissed => "DeadlineMissed",
            Fault::OutputFailed => "OutputFailed",
            Fault::SensorStuck { .. } => "SensorStuck",
            Fault::SensorJump { .. } => "SensorJump",
            Fault::SlewNotAtReference => "SlewNotAtReference",
            Fault::TelescopeNotAtReference => "TelescopeNotAtReference",
            Fault::SlewReferenceMismatch { .. } => "SlewReferenceMismatch",
            Fault::PressureOffBand { .. } => "PressureOffBand",
            Fault::PressureResidual { .. } => "PressureResidual",
            Fault::TrimSaturated { .. } => "TrimSaturated",
            Fault::PayloadOutOfRange { .. } => "PayloadOutOfRange",
            Fault::OilSensorOutOfRange { .. } => "OilSensorOutOfRange",
            Fault::OilTemperatureOutOfRange { .. } => "OilTemperatureOutOfRange",
            Fault::NotZeroed => "NotZeroed",
            Fault::ZeroOutOfRange { .. } => "ZeroOutOfRange",
            Fault::KitFollowingError { .. } => "KitFollowingError",
            Fault::KitSensorOutOfRange { .. } => "KitSensorOutOfRange",
        }
    }
}

/// A raw Q16 rad or m magnitude as a decimal, four places.
struct Q16Decimal(u32);

impl core::fmt::Display for Q16Decimal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let frac = (u64::from(self.0 & 0xffff) * 10_000) >> 16;
        write!(f, "{}.{frac:04}", self.0 >> 16)
    }
}

/// A signed raw Q16 kg as a decimal, one place.
struct Q16Kilograms(i32);

impl core::fmt::Display for Q16Kilograms {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        let tenths = ((u64::from(abs & 0xffff) * 10_000) >> 16) / 1000;
        write!(f, "{sign}{}.{tenths:01}", abs >> 16)
    }
}

/// Signed hundredths of a degree Celsius as a decimal, one place.
struct CentiCelsius(i32);

impl core::fmt::Display for CentiCelsius {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        write!(f, "{sign}{}.{}", abs / 100, (abs % 100) / 10)
    }
}

impl core::fmt::Display for Fault {
    /// One sentence per fault, with its values in the units of the table
    /// (counts, Pa, Q16 rad or m shown as decimals): the sensors' faults
    /// here, the motion's and the operator's in `Fault::fmt_motion`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Fault::SensorOutOfRange { channel, counts } => write!(
                f,
                "pressure channel {channel} reads {counts} counts, outside the valid range (open wire or short)"
            ),
            Fault::SensorStuck { channel } => write!(
                f,
                "pressure channel {channel} is stuck: frozen while the motion or the transducer's noise says it must change"
            ),
            Fault::SensorJump { channel, counts } => write!(
                f,
                "pressure channel {channel} jumped to {counts} counts in one tick, further than a chamber pressure can"
            ),
            Fault::OilSensorOutOfRange { counts } => write!(
                f,
                "the oil temperature transmitter reads {counts} counts, outside the valid range (open wire or short)"
            ),
            Fault::NotZeroed => write!(
                f,
                "the transducers were not zeroed at key-on (a reading failed): vent the crane and key on again"
            ),
            Fault::ZeroOutOfRange { channel, counts } => write!(
                f,
                "pressure channel {channel} read {counts} counts at key-on, beyond the zero tolerance: replace the transducer, or vent the crane and key on again"
            ),
            Fault::KitSensorOutOfRange { channel, counts } => write!(
                f,
                "commissioning-kit channel {channel} reads {counts} counts, outside its plausible range (a broken wire, or the sensor off its travel)"
            ),
            Fault::SlewNotAtReference => write!(
                f,
                "the slew reference switch is not made: the slew is not at the motion's start angle"
            ),
            Fault::TelescopeNotAtReference => write!(
                f,
                "the telescope reference switch is not made: the telescope is not at the motion's start extension"
            ),
            Fault::SlewReferenceMismatch { made: true } => write!(
                f,
                "the slew reference switch stayed made though the slew should have left its start angle"
            ),
            Fault::SlewReferenceMismatch { made: false } => write!(
                f,
                "the slew reference switch was lost though the slew should be at its start angle"
            ),
            _ => self.fmt_motion(f),
        }
    }
}

impl Fault {
    /// The sentence of a fault of the motion (its start, its supervision)
    /// or of the operator and the board.
    fn fmt_motion(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Fault::PressureOutOfRange { actuator, dp } => write!(
                f,
                "actuator {actuator}'s ΔP is {} Pa, outside the range the table allows",
                dp.0
            ),
            Fault::DeviationExceeded { joint, deviation } => write!(
                f,
                "joint {joint}'s estimate is {} rad/m off the plan, over its limit for too long",
                Q16Decimal(deviation)
            ),
            Fault::DeviationGrew { joint, growth } => write!(
                f,
                "joint {joint}'s estimate moved {} rad/m further from the plan than at the start, over its limit for too long (a valve doing less or more than asked)",
                Q16Decimal(growth)
            ),
            Fault::StartOutOfTolerance { joint, deviation } => write!(
                f,
                "joint {joint} is {} rad/m from the motion's start, outside the start tolerance",
                Q16Decimal(deviation)
            ),
            Fault::PressureOffBand { actuator } => write!(
                f,
                "actuator {actuator}'s filtered ΔP left the band its calibration runs showed"
            ),
            Fault::PressureResidual { residual } => write!(
                f,
                "the pressures left what a healthy crane shows from this start (smoothed squared residual {})",
                Q16Decimal(residual)
            ),
            Fault::TrimSaturated { joint } => write!(
                f,
                "joint {joint}'s trim stayed at its authority for too long: the crane does not answer the correction"
            ),
            Fault::PayloadOutOfRange { estimated } => write!(
                f,
                "the tip mass is estimated at {} kg, outside the range the table was calibrated for",
                Q16Kilograms(estimated.raw())
            ),
            Fault::OilTemperatureOutOfRange { measured } => write!(
                f,
                "the oil is at {} °C, outside the range the table's oil points serve",
                CentiCelsius(measured.raw())
            ),
            Fault::KitFollowingError { joint, deviation } => write!(
                f,
                "joint {joint}'s commissioning-kit position is {} rad/m off the table's nominal, beyond the plan's following-error limit",
                Q16Decimal(deviation)
            ),
            Fault::OperatorStop => write!(f, "the operator pressed stop"),
            Fault::DeadManReleased => write!(f, "the operator released the dead-man switch"),
            Fault::DeadlineMissed => write!(f, "a tick missed its deadline"),
            Fault::OutputFailed => write!(f, "the valve outputs could not be written"),
            // (the sensors' faults are written by `fmt`; a variant neither
            // match names would show as its name)
            _ => f.write_str(self.name()),
        }
    }
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::PeriodOutOfRange { period_us } => {
                write!(f, "controller period {period_us} µs is outside 100 µs … 1 s")
            }
            ConfigError::PeriodLongerThanTable { period_us, table_period_us } => write!(
                f,
                "controller period {period_us} µs is longer than the table period {table_period_us} µs"
            ),
            ConfigError::LoosensSafetyLimit { field } => write!(
                f,
                "table field {field} loosens the firmware's safety limits (a table may only tighten them)"
            ),
        }
    }
}

/// The valve controller for one motion table.
#[derive(Debug, Clone)]
pub struct Controller<'a> {
    table: MotionTable<'a>,
    period_us: u32,
    state: State,
    fault: Option<Fault>,
    tick: u32,
    deviation_ticks: u16,
    /// Consecutive running ticks with an actuator off its expected-ΔP band.
    band_ticks: u16,
    /// Consecutive running ticks the slew reference switch disagreed with
    /// the nominal slew.
    slew_ticks: u16,
    /// The telescope reference switch's last state and the offset its
    /// edges measured.
    telescope: TelescopeReference,
    start_was_pressed: bool,
    filter: DpFilter,
    /// The estimate the start check judged, for the first running tick.
    start_estimate: Option<MapEstimate>,
    /// Estimate − initial configuration of each observed joint when the
    /// run started (Q16; 0 for an unobserved joint): the pressure map's
    /// prior term.
    start_deviation: [i32; JOINT_COUNT],
    /// The stuck-channel and rate-of-change checks of the running ticks.
    stuck: StuckDetector,
    /// The pressure-residual rule's state of this run.
    residual: Residual,
    /// The residual limit at the conditions read at rest on the last tick
    /// before the run (worked out on the ticks at rest, which keeps its
    /// multiplies off the running ticks, the heaviest).
    rest_limit_q8: u32,
    /// The table's residual limit over the conditions, its spans'
    /// reciprocals worked out at selection.
    residual_limit: residual::LimitPlane,
    /// Consecutive running ticks a trim correction was at its authority.
    trim_ticks: u16,
    /// Where the positioning before the start stands.
    positioning: positioning::Progress,
    /// The joints the table's trim has a gain on (bit j; none open loop).
    trimmed_joints: u8,
    /// The trim's correction of the last tick \[raw valve counts\].
    trim: [i32; JOINT_COUNT],
    /// The low-pass the trim's corrections pass through.
    smoother: trim::Smoother,
    /// The tip mass estimated from the rest average (updated while not
    /// running, frozen at start).
    load: Kilograms,
    /// The load points the rows are blended from.
    blend: Blend,
    /// The load anchors the oil offsets are blended from: `blend` over the
    /// anchors' spacing (`OilModel::anchor_blend`), kept with it.
    oil_anchors: Blend,
    /// The estimated tip mass above the first load point, Q16 units of
    /// [`LOAD_UNIT_KG`]: the pressure map's load input.
    load_dm: i32,
    /// The expected-ΔP band's width at the estimated tip mass, Q16 of the
    /// stored width (`estimator::band_scale_q16`; 1 if not scaled).
    band_scale_q16: i32,
    /// The oil temperature transmitter's rest average (a table of several
    /// oil points).
    oil_average: OilAverage,
    /// Its last reading \[counts\].
    oil_counts: u16,
    /// The oil temperature of the average (frozen at start).
    oil_temperature: Celsius,
    /// The oil points the nominal-ΔP offsets are blended from.
    oil_blend: Blend,
    /// Each actuator's vented ΔP at key-on, taken off every ΔP
    /// ([`crate::zeroing`]; 0 until [`Self::set_zero`]).
    dp_zero: [Pascal; JOINT_COUNT],
    /// The firmware's bound on a vented reading.
    max_zero_offset: Pascal,
    /// The firmware's bound on one positioning move, in ticks of the
    /// controller's period.
    max_positioning_move_ticks: u16,
    /// Why the key-on zeroing refused, if it did: every start is refused
    /// with it.
    zero_fault: Option<Fault>,
    /// The nominal positions of the last supervised tick
    /// ([`Self::judged_nominal`]).
    judged_nominal: [JointPos; JOINT_COUNT],
}

const NEUTRAL: [ValveCommand; JOINT_COUNT] = [ValveCommand::NEUTRAL; JOINT_COUNT];

/// What stops a tick that opens the valves (running or positioning), in
/// order: the operator's stop, the dead-man released, a reading out of
/// range.
#[inline(always)]
fn stopped(inputs: OperatorInputs, sensor_fault: Option<Fault>) -> Option<Fault> {
    if inputs.stop {
        Some(Fault::OperatorStop)
    } else if !inputs.enable {
        Some(Fault::DeadManReleased)
    } else {
        sensor_fault
    }
}

impl<'a> Controller<'a> {
    /// A controller playing `table` with control period `period_us`, within
    /// the firmware's [`SafetyLimits::FIRMWARE`].
    pub fn new(table: MotionTable<'a>, period_us: u32) -> Result<Controller<'a>, ConfigError> {
        Controller::with_limits(table, period_us, &SafetyLimits::FIRMWARE)
    }

    /// A controller within other safety `limits`: for the calibration
    /// plays of provisional tables (the host's replays and the firmware's
    /// commissioning plays, under [`SafetyLimits::UNBOUNDED`]), whose
    /// supervision must not stop the runs that measure it. The firmware's
    /// production application uses [`Self::new`].
    pub fn with_limits(
        table: MotionTable<'a>,
        period_us: u32,
        limits: &SafetyLimits,
    ) -> Result<Controller<'a>, ConfigError> {
        if !(PERIOD_RANGE_US.0..=PERIOD_RANGE_US.1).contains(&period_us) {
            return Err(ConfigError::PeriodOutOfRange { period_us });
        }
        let table_period_us = table.header().table_period_us;
        if period_us > table_period_us {
            return Err(ConfigError::PeriodLongerThanTable {
                period_us,
                table_period_us,
            });
        }
        if let Some(field) = limits.loosened_by(&table, period_us) {
            return Err(ConfigError::LoosensSafetyLimit { field });
        }
        Ok(Controller {
            period_us,
            state: State::Idle,
            fault: None,
            tick: 0,
            deviation_ticks: 0,
            band_ticks: 0,
            slew_ticks: 0,
            telescope: TelescopeReference::started(JointPos(0), JointPos(0)),
            start_was_pressed: true,
            filter: DpFilter::new(),
            start_estimate: None,
            start_deviation: [0; JOINT_COUNT],
            stuck: StuckDetector::with_max_step(
                &table.header().sensor,
                limits.max_reading_step,
                limits.max_frozen_ticks,
            ),
            residual: Residual::new(),
            residual_limit: residual::LimitPlane::of(table.header()),
            rest_limit_q8: residual::LimitPlane::of(table.header()).at([0; 2]),
            trim_ticks: 0,
            positioning: positioning::Progress::default(),
            trimmed_joints: table
                .header()
                .control
                .trim()
                .map_or(0, TrimParams::trimmed_joints),
            trim: [0; JOINT_COUNT],
            smoother: trim::Smoother::default(),
            load: table.header().load.points[0],
            blend: Blend::default(),
            oil_anchors: Blend::default(),
            load_dm: 0,
            band_scale_q16: 1 << 16,
            oil_average: OilAverage::default(),
            oil_counts: 0,
            oil_temperature: table.header().oil.points[0],
            oil_blend: Blend::default(),
            dp_zero: [Pascal(0); JOINT_COUNT],
            max_zero_offset: limits.max_zero_offset,
            max_positioning_move_ticks: limits.max_positioning_move_ticks(period_us),
            zero_fault: None,
            judged_nominal: [JointPos(0); JOINT_COUNT],
            table,
        })
    }

    /// The table being played.
    pub fn table(&self) -> &MotionTable<'a> {
        &self.table
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Control period \[µs\].
    pub fn period_us(&self) -> u32 {
        self.period_us
    }

    /// The trim's correction of the last tick per joint, in valve command
    /// units (what the valve commands hold beyond the feed-forward); zero
    /// in open loop and outside `Running`.
    pub fn trim_correction(&self) -> [ValveCommand; JOINT_COUNT] {
        self.trim
            .map(|c| ValveCommand::from_raw(i16::try_from(c).unwrap_or(0)))
    }

    /// The run's conditions the pressure-residual model takes: the tip
    /// mass estimated at rest above the first load point's (Q16 kg) and
    /// the oil temperature read at rest above the first oil point's
    /// (0.01 °C; 0 for a table that does not read it).
    fn residual_conditions(&self) -> [i32; 2] {
        let h = self.table.header();
        let dm = self.load.raw().saturating_sub(h.load.points[0].raw());
        let dt = if h.oil.reads_temperature() {
            self.oil_temperature
                .raw()
                .saturating_sub(h.oil.points[0].raw())
        } else {
            0
        };
        [dm, dt]
    }

    /// The pressure-residual rule's smoothed squared residual d̄² of this
    /// run so far, Q16 ([`crate::residual`]; 0 before its first running
    /// tick): what the bake measures healthy runs' limit with.
    pub fn residual_mean_q16(&self) -> i64 {
        self.residual.mean_q16()
    }

    /// This run's limit of the smoothed d², ×2⁸
    /// (`residual::LimitPlane`; 0 before a run or when not judged).
    pub fn residual_limit_q8(&self) -> u32 {
        self.residual.limit_q8()
    }

    /// The tip mass estimated at rest: while armed, from the rest average
    /// so far; while running, the one the run started with.
    pub fn estimated_load(&self) -> Kilograms {
        self.load
    }

    /// Re-estimates the tip mass from the rest average and the load points
    /// to blend (not while running: the run keeps the start's). The rest
    /// average is judged against the first load point's rest row plus the
    /// oil offset at the temperature read so far (FORMAT.md, "Load
    /// points"): without it the oil's leakage over the rest reads as up to
    /// 0.8 kg (pile-to-bunk at 65 °C), and the rest map reads a mass error
    /// as a pose error.
    fn update_load(&mut self) {
        let model = &self.table.header().load;
        // the first load point, and with it the first (lightest) anchor
        let first_point = Blend::default();
        let nominal_rest = self
            .nominal_dp_row_at(first_point, first_point, 0)
            .map(Pascal);
        self.load = model.estimate(&self.filter.output(), &nominal_rest);
        self.blend = model.blend(self.load);
        self.oil_anchors = self
            .table
            .header()
            .oil
            .anchor_blend(self.blend, model.count);
        self.band_scale_q16 =
            band_scale_q16(self.table.header().band_mass, self.load, model.heaviest());
        // both within ±2^26 (parser, estimate clamp): no wrap
        self.load_dm = self
            .load
            .raw()
            .saturating_sub(model.points[0].raw())
            .checked_div(LOAD_UNIT_KG)
            .unwrap_or(0);
    }

    /// Takes the key-on zeroing ([`crate::zeroing`]): every channel's
    /// offset from the table's 0 Pa counts, within the firmware's
    /// `max_zero_offset`. An incomplete zeroing or a channel beyond the
    /// bound is refused: the controller aborts with the fault and refuses
    /// every later start with it. Call it before the first step.
    pub fn set_zero(&mut self, zero: &KeyOnZero) -> Result<(), Fault> {
        let result = self.zero_offsets(zero);
        match result {
            Ok(offset) => self.dp_zero = offset,
            Err(f) => {
                self.zero_fault = Some(f);
                self.abort(f);
            }
        }
        result.map(|_| ())
    }

    /// The ΔP offsets of a complete zeroing whose every channel is within
    /// the bound, or the fault.
    fn zero_offsets(&self, zero: &KeyOnZero) -> Result<[Pascal; JOINT_COUNT], Fault> {
        let h = self.table.header();
        zero.offsets(&h.sensor, &h.area_ratio_q15, self.max_zero_offset)
            .map_err(|refusal| match refusal {
                ZeroRefusal::Incomplete => Fault::NotZeroed,
                ZeroRefusal::OutOfRange { channel, counts } => {
                    Fault::ZeroOutOfRange { channel, counts }
                }
            })
    }

    /// The oil temperature read at rest: while not running, the average so
    /// far; while running, the one the run started with (a table of one
    /// oil point: its point's temperature, the transmitter not read).
    pub fn oil_temperature(&self) -> Celsius {
        self.oil_temperature
    }

    /// Feeds the oil transmitter's reading to the rest average and the
    /// oil points to blend (not while running: the run keeps the
    /// start's). An invalid reading restarts the average.
    fn update_oil(&mut self, counts: u16) {
        let model = &self.table.header().oil;
        if !model.reads_temperature() {
            return;
        }
        self.oil_counts = counts;
        if model.sensor.is_valid(counts) {
            self.oil_average.update(counts);
            self.oil_temperature = model.sensor.to_celsius_q16(self.oil_average.counts_q16());
            self.oil_blend = model.blend(self.oil_temperature);
        } else {
            self.oil_average.reset();
        }
    }

    /// The oil fault that refuses a start, if any (a table that reads the
    /// temperature): an invalid reading now or no valid one averaged, or
    /// a temperature outside the accepted range.
    fn oil_check(&self) -> Option<Fault> {
        let model = &self.table.header().oil;
        if !model.reads_temperature() {
            return None;
        }
        if !model.sensor.is_valid(self.oil_counts) || self.oil_average.count() == 0 {
            return Some(Fault::OilSensorOutOfRange {
                counts: self.oil_counts,
            });
        }
        (!model.accepts(self.oil_temperature)).then_some(Fault::OilTemperatureOutOfRange {
            measured: self.oil_temperature,
        })
    }

    /// Valve commands at `sample`, blended between the load points.
    fn commands(&self, sample: u32) -> [ValveCommand; JOINT_COUNT] {
        self.table.valve_commands_blended(self.blend, sample)
    }

    /// Nominal filtered ΔP at nominal row `row`, blended between the load
    /// points, plus the oil offset blended between the oil points (held
    /// to the format's ±2²⁶ Pa, the bound every later product assumes).
    fn nominal_dp_row(&self, row: u32) -> [i32; JOINT_COUNT] {
        self.nominal_dp_row_at(self.blend, self.oil_anchors, row)
    }

    /// Nominal filtered ΔP at nominal row `row`, blended between the load
    /// points by `blend`, plus the oil offset blended between the load
    /// anchors by `anchors` (the same tip mass's) and between the oil
    /// points (as [`Self::nominal_dp_row`]).
    fn nominal_dp_row_at(&self, blend: Blend, anchors: Blend, row: u32) -> [i32; JOINT_COUNT] {
        let dp = self.table.nominal_dp_row_blended(blend, row);
        if !self.table.header().oil.reads_temperature() {
            return dp.map(|p| p.0);
        }
        let offset = self
            .table
            .oil_dp_offset_row_blended(anchors, self.oil_blend, row);
        let mut out = [0; JOINT_COUNT];
        for ((slot, p), o) in out.iter_mut().zip(dp).zip(offset) {
            *slot =
                p.0.saturating_add(o.0)
                    .clamp(-crate::table::MAX_DOMAIN_PA, crate::table::MAX_DOMAIN_PA);
        }
        out
    }

    /// The filtered ΔP per actuator after the last tick (the pressure map's
    /// input): the rest average while not running, the two-stage low-pass
    /// while running ([`DpFilter`]).
    pub fn filtered_dp(&self) -> [Pascal; JOINT_COUNT] {
        self.filter.output()
    }

    /// Sample index and interpolation weight (numerator over the table
    /// period) of run tick `tick`; `None` once past the last sample.
    fn position(&self, tick: u32) -> Option<(u32, u32)> {
        let h = self.table.header();
        let table_period = h.table_period_us.max(1);
        let last = h.sample_count.saturating_sub(1);
        if self.period_us == table_period {
            // one tick per sample: no division on the common path
            return (tick <= last).then_some((tick, 0));
        }
        let t = u64::from(tick).saturating_mul(u64::from(self.period_us));
        let sample = t.checked_div(u64::from(table_period))?;
        let rem = t.checked_rem(u64::from(table_period))?;
        let last = u64::from(last);
        if sample > last || (sample == last && rem > 0) {
            return None;
        }
        Some((u32::try_from(sample).ok()?, u32::try_from(rem).ok()?))
    }

    /// Feed-forward command at `sample` plus `rem`/table_period.
    fn feed_forward(&self, sample: u32, rem: u32) -> [ValveCommand; JOINT_COUNT] {
        let a = self.commands(sample);
        if rem == 0 {
            return a;
        }
        let b = self.commands(sample.saturating_add(1));
        let period = i64::from(self.table.header().table_period_us.max(1));
        let mut out = NEUTRAL;
        for ((slot, a), b) in out.iter_mut().zip(a).zip(b) {
            let (a, b) = (i64::from(a.raw()), i64::from(b.raw()));
            // a + (b − a)·rem/period, rounded to nearest (half away from zero);
            // |b − a| < 2^16 and rem < period ≤ 2^20: no wrap
            let num = b.wrapping_sub(a).wrapping_mul(i64::from(rem));
            let half_abs = period.checked_div(2).unwrap_or(0);
            let half = if num >= 0 {
                half_abs
            } else {
                half_abs.saturating_neg()
            };
            let step = num.saturating_add(half).checked_div(period).unwrap_or(0);
            let v = a.saturating_add(step);
            *slot = ValveCommand::from_raw(i16::try_from(v).unwrap_or(0));
        }
        out
    }

    /// Where `sample` plus `rem`/table_period falls among the rows stored
    /// every `nominal_stride` samples: (row, Q16 weight of the next row),
    /// 32-bit divisions only (one hardware `udiv` each on the Cortex-M4).
    fn row_position(&self, sample: u32, rem: u32) -> (u32, i32) {
        let h = self.table.header();
        let stride = u32::from(h.nominal_stride.max(1));
        let period = h.table_period_us.max(1);
        let index = sample.checked_div(stride).unwrap_or(0);
        let within = sample.checked_rem(stride).unwrap_or(0);
        if within == 0 && rem == 0 {
            return (index, 0);
        }
        // rem < period ≤ 2^20: rem·2^12 < 2^32; within < stride ≤ 2^16
        let fraction_q12 = rem.wrapping_shl(12).checked_div(period).unwrap_or(0);
        let position_q16 = within.wrapping_shl(16) | fraction_q12.wrapping_shl(4);
        // position_q16 < 2^16 · stride / stride: the weight is below 2^16
        (
            index,
            i32::try_from(position_q16.checked_div(stride).unwrap_or(0)).unwrap_or(0),
        )
    }

    /// Rows `row(index)` and `row(index + 1)` mixed with the Q16 `weight`
    /// of [`row_position`](Self::row_position), rounded to nearest.
    fn interpolate_rows(
        (index, weight): (u32, i32),
        row: impl Fn(u32) -> [i32; JOINT_COUNT],
    ) -> [i32; JOINT_COUNT] {
        let a = row(index);
        if weight == 0 {
            return a;
        }
        // |b − a| ≤ 2^27 (positions 2^23, nominal ΔP 2^27, parser) and
        // weight < 2^16: the load points' blend, one multiply per value
        blend_rows(a, row(index.saturating_add(1)), weight)
    }

    /// The table's nominal joint positions at `sample` (the rows
    /// interpolated as the supervision compares its estimate with them):
    /// what the firmware's commissioning plays compare the kit with.
    pub fn nominal_position(&self, sample: u32) -> [JointPos; JOINT_COUNT] {
        self.nominal(self.row_position(sample, 0))
    }

    /// The nominal joint positions of the last supervised tick: after a
    /// step whose state is [`State::Running`], the table's nominal at that
    /// tick's sample (and sub-sample time), as [`Self::nominal_position`]
    /// gives it at a tick on the sample (the plan, without the oil drift
    /// the deviation rules add to it); what the trim steers to and the
    /// firmware's commissioning plays compare the kit with, without
    /// working it out again. Before the first
    /// running tick: zeros; after a run: its last supervised tick's (an
    /// aborting tick's too).
    pub fn judged_nominal(&self) -> [JointPos; JOINT_COUNT] {
        self.judged_nominal
    }

    /// Nominal joint positions at a row position.
    fn nominal(&self, at: (u32, i32)) -> [JointPos; JOINT_COUNT] {
        Self::interpolate_rows(at, |r| self.table.nominal_row(r).map(|p| p.0)).map(JointPos)
    }

    /// The estimate at `sample` (row position `at`) from the raw ΔP `dp`
    /// (Bezier kind) or the filtered ΔP (pressure map), with the nominal
    /// positions there; the Bezier kind has no ΔP band (`off_band` 0).
    fn estimate_at(
        &self,
        sample: u32,
        window: u32,
        at: (u32, i32),
        dp: &[Pascal; JOINT_COUNT],
        nominal: &[JointPos; JOINT_COUNT],
    ) -> Option<MapEstimate> {
        let h = self.table.header();
        match h.estimator {
            EstimatorKind::PaperBezier => self.table.segment_at(sample).map(|s| MapEstimate {
                estimate: estimate(&self.table, s, dp, nominal),
                off_band: 0,
                inputs: [0; JOINT_COUNT],
            }),
            EstimatorKind::PressureMap => {
                let nominal_dp = Self::interpolate_rows(at, |r| self.nominal_dp_row(r)).map(Pascal);
                let window = self.table.window_bytes(window);
                Some(estimate_map(
                    window,
                    self.table.window_layout(),
                    nominal,
                    &nominal_dp,
                    &self.filter.output(),
                    &self.start_deviation,
                    self.load_dm,
                    self.band_scale_q16,
                ))
            }
        }
    }

    fn abort(&mut self, fault: Fault) {
        self.state = State::Aborted;
        self.fault = Some(fault);
    }

    /// Aborts the run from outside the tick (e.g. the firmware saw a missed
    /// deadline): the state becomes `Aborted` with `fault`, and the returned
    /// output has neutral valves. From `Idle` or `Armed` it aborts too, so the
    /// operator has to reset before the next start. An existing abort
    /// reason is kept.
    pub fn abort_external(&mut self, fault: Fault) -> StepOutput {
        if self.state != State::Aborted {
            self.abort(fault);
        }
        StepOutput {
            valves: NEUTRAL,
            status: Status {
                state: self.state,
                sample: 0,
                estimate: None,
                fault: self.fault,
            },
        }
    }

    /// Runs one control tick.
    pub fn step(&mut self, sensors: &SensorReadings, inputs: OperatorInputs) -> StepOutput {
        let (dp, sensor_fault) = self.read_pressures(sensors);
        self.trim = [0; JOINT_COUNT];
        let start_edge = inputs.start && !self.start_was_pressed;
        self.start_was_pressed = inputs.start;
        if self.state != State::Running {
            self.update_oil(sensors.oil_counts);
            if sensor_fault.is_none() {
                self.update_load();
            }
        }
        self.advance_state(inputs, start_edge, sensor_fault, &dp);
        let (valves, sample, mut shown_estimate) = match self.state {
            State::Running => self.play_tick(inputs, sensor_fault, &dp, sensors),
            State::Positioning => (self.positioning.valves(), 0, None),
            _ => (NEUTRAL, 0, None),
        };
        if matches!(self.state, State::Armed | State::Positioning) {
            self.rest_limit_q8 = self.residual_limit.at(self.residual_conditions());
        }
        if matches!(self.state, State::Idle | State::Armed | State::Positioning) {
            shown_estimate = self
                .estimate_at(0, 0, (0, 0), &dp, &self.table.header().initial)
                .map(|m| m.estimate);
        }
        StepOutput {
            valves,
            status: Status {
                state: self.state,
                sample,
                estimate: shown_estimate,
                fault: self.fault,
            },
        }
    }

    /// The readings' ΔP per actuator less the key-on zero (what every ΔP
    /// rule, the filter and the map see; |ΔP| < 2^31 − 2^26 for counts
    /// below 2^16: no saturation), fed to the filter (the rest average
    /// while not running) unless a reading is out of range, and that
    /// reading's fault.
    fn read_pressures(
        &mut self,
        sensors: &SensorReadings,
    ) -> ([Pascal; JOINT_COUNT], Option<Fault>) {
        let calibration = self.table.header().sensor;
        let sensor_fault = calibration
            .first_invalid(sensors)
            .map(|(channel, counts)| Fault::SensorOutOfRange { channel, counts });
        let mut dp =
            calibration.differential_pressures(sensors, &self.table.header().area_ratio_q15);
        for (p, z) in dp.iter_mut().zip(self.dp_zero) {
            p.0 = p.0.saturating_sub(z.0);
        }
        if sensor_fault.is_none() {
            let h = self.table.header();
            let moving = match self.state {
                State::Running => true,
                State::Positioning => self.positioning.moving(),
                _ => false,
            };
            if moving {
                self.filter
                    .update_moving(&dp, h.filter_alpha_q16, h.filter2_alpha_q16);
            } else {
                self.filter.update_rest(&dp);
            }
        }
        (dp, sensor_fault)
    }

    /// The state machine's transitions outside a running tick: reset
    /// after an end, arming, disarming, and the start (its check passed,
    /// every running counter restarted).
    fn advance_state(
        &mut self,
        inputs: OperatorInputs,
        start_edge: bool,
        sensor_fault: Option<Fault>,
        dp: &[Pascal; JOINT_COUNT],
    ) {
        match self.state {
            State::Finished | State::Aborted => {
                if inputs.reset {
                    self.state = State::Idle;
                    self.fault = None;
                }
            }
            State::Idle => {
                self.fault = sensor_fault;
                if sensor_fault.is_none() && inputs.enable && !inputs.stop {
                    self.state = State::Armed;
                }
            }
            State::Armed => {
                if !inputs.enable {
                    self.state = State::Idle;
                } else if let Some(f) = sensor_fault {
                    self.abort(f);
                } else if start_edge && !inputs.stop {
                    self.check_and_start(dp, inputs, 0);
                }
            }
            State::Positioning => self.positioning_tick(inputs, sensor_fault, dp),
            State::Running => {}
        }
    }

    /// A positioning tick's transitions: the operator's stop and dead-man
    /// and a bad reading abort; the tick after the last check starts the
    /// table; a pass's last settle tick checks again. Kept out of line: the
    /// start press's tick, which checks and plays, is the costliest of a
    /// run.
    #[inline(never)]
    fn positioning_tick(
        &mut self,
        inputs: OperatorInputs,
        sensor_fault: Option<Fault>,
        dp: &[Pascal; JOINT_COUNT],
    ) {
        if let Some(f) = stopped(inputs, sensor_fault) {
            self.abort(f);
        } else if self.positioning.starting {
            self.start_running();
        } else {
            self.positioning.tick = self.positioning.tick.saturating_add(1);
            if self.positioning.settled() {
                self.check_and_start(dp, inputs, self.positioning.pass);
            }
        }
    }

    /// The start check after `passes` positioning passes: its fault
    /// aborts. A table without positioning starts playing on this tick. A
    /// positioning table's start whose booms put the tip beyond its
    /// threshold (passes left) begins a pass; otherwise it plays from the
    /// next tick (`Positioning` with no move for this one: the check and
    /// the first running tick would not fit one tick's budget together).
    #[inline(always)]
    fn check_and_start(&mut self, dp: &[Pascal; JOINT_COUNT], inputs: OperatorInputs, passes: u8) {
        if let Some(f) = self.start_check(dp, inputs) {
            self.abort(f);
            return;
        }
        if self.table.positioning_passes() == 0 {
            self.start_running();
            return;
        }
        let p = self.table.positioning();
        let moves = (passes < p.passes && p.needs_move(&self.start_deviation))
            .then(|| p.pass(&self.start_deviation, self.max_positioning_move_ticks));
        self.state = State::Positioning;
        self.positioning = positioning::Progress {
            pass: passes.saturating_add(u8::from(moves.is_some())),
            moves: moves.unwrap_or_default(),
            tick: 0,
            settle_ticks: p.settle_ticks,
            starting: moves.is_none(),
        };
        // the first running tick estimates on its own readings
        if moves.is_none() {
            self.start_estimate = None;
        }
    }

    /// Every running counter restarted: the table plays from sample 0 on
    /// this tick.
    #[inline(always)]
    fn start_running(&mut self) {
        self.state = State::Running;
        self.tick = 0;
        self.deviation_ticks = 0;
        self.band_ticks = 0;
        self.slew_ticks = 0;
        let h = self.table.header();
        self.telescope = TelescopeReference::started(h.telescope_reference_window, h.initial[3]);
        self.trim_ticks = 0;
        self.smoother = trim::Smoother::default();
        self.stuck = self.stuck.restarted();
        self.residual = Residual::starting(self.residual_conditions());
        self.residual.set_limit(self.rest_limit_q8);
    }

    /// One running tick: the operator's stop and dead-man, a bad reading,
    /// the end of the table, or the supervised and trimmed commands of the
    /// tick's sample; the valves, the sample and the estimate shown.
    fn play_tick(
        &mut self,
        inputs: OperatorInputs,
        sensor_fault: Option<Fault>,
        dp: &[Pascal; JOINT_COUNT],
        sensors: &SensorReadings,
    ) -> ([ValveCommand; JOINT_COUNT], u32, Option<Estimate>) {
        let (mut valves, mut sample, mut shown_estimate) = (NEUTRAL, 0, None);
        if let Some(f) = stopped(inputs, sensor_fault) {
            self.abort(f);
        } else {
            match self.position(self.tick) {
                None => self.state = State::Finished,
                Some((i, rem)) => {
                    sample = i;
                    let commands = self
                        .supervise(i, rem, dp, sensors, inputs)
                        .and_then(|judged| {
                            shown_estimate = judged;
                            self.trimmed(self.feed_forward(i, rem), judged)
                        });
                    match commands {
                        Err(f) => self.abort(f),
                        Ok(v) => {
                            valves = v;
                            self.tick = self.tick.saturating_add(1);
                        }
                    }
                }
            }
        }
        (valves, sample, shown_estimate)
    }

    /// The fault that refuses a start, if any: the slew or the telescope
    /// reference switch not made (a table that uses it), or the estimate
    /// at sample 0 of an observed joint out of the start tolerance (no
    /// check when the estimator does not cover sample 0).
    fn start_check(&mut self, dp: &[Pascal; JOINT_COUNT], inputs: OperatorInputs) -> Option<Fault> {
        if let Some(f) = self.zero_fault {
            self.start_estimate = None;
            return Some(f);
        }
        let h = self.table.header();
        if h.slew_reference_window.0 > 0 && !inputs.slew_reference {
            self.start_estimate = None;
            return Some(Fault::SlewNotAtReference);
        }
        if h.telescope_reference_window.0 > 0 && !inputs.telescope_reference {
            self.start_estimate = None;
            return Some(Fault::TelescopeNotAtReference);
        }
        if !h.load.accepts(self.load) {
            self.start_estimate = None;
            return Some(Fault::PayloadOutOfRange {
                estimated: self.load,
            });
        }
        if let Some(f) = self.oil_check() {
            self.start_estimate = None;
            return Some(f);
        }
        // the first running tick (same sample, same readings, same filter
        // state) reuses it instead of computing it again; None clears what
        // an earlier start left
        self.start_estimate = self.estimate_at(0, 0, (0, 0), dp, &h.initial);
        self.start_deviation = [0; JOINT_COUNT];
        let est = self.start_estimate?.estimate;
        let h = self.table.header();
        // each observed joint's deviation, and the first beyond its
        // tolerance (both within ±2^22, parser: no wrap)
        let mut refused = None;
        for (joint, ((d, e), (q0, tol))) in (0u8..).zip(
            self.start_deviation
                .iter_mut()
                .zip(est.joints)
                .zip(h.initial.iter().zip(&h.start_tolerance)),
        ) {
            if est.unobserved & (1 << joint) != 0 {
                continue;
            }
            *d = e.0.wrapping_sub(q0.0);
            let deviation = d.unsigned_abs();
            if refused.is_none() && deviation > tol.0.unsigned_abs() {
                refused = Some(Fault::StartOutOfTolerance { joint, deviation });
            }
        }
        refused
    }

    /// Whether the slew reference switch (`made`) contradicts the nominal
    /// slew: it must be made while the nominal slew is within half the
    /// window w of its start angle, and open once it is more than 2·w away
    /// (between the two, where a healthy crane's lag or lead can put the
    /// switch either way, it is not judged). A table without a window is
    /// never judged.
    fn slew_reference_disagrees(&self, nominal: &[JointPos; JOINT_COUNT], made: bool) -> bool {
        let h = self.table.header();
        let window = h.slew_reference_window.0.unsigned_abs();
        if window == 0 {
            return false;
        }
        let away = nominal[0].abs_diff(h.initial[0]);
        if away <= window / 2 {
            !made
        } else {
            made && away >= window.saturating_mul(2)
        }
    }

    /// The feed-forward `ff` with the trim's smoothed correction (control
    /// mode trim), or `ff` itself; counts the ticks a correction is at its
    /// authority and aborts past the table's bound. A tick without an
    /// estimate asks for no correction (the smoothed one decays).
    fn trimmed(
        &mut self,
        ff: [ValveCommand; JOINT_COUNT],
        judged: Option<Estimate>,
    ) -> Result<[ValveCommand; JOINT_COUNT], Fault> {
        let h = self.table.header();
        let Some(params) = h.control.trim() else {
            return Ok(ff);
        };
        let c = judged
            .map(|est| trim::correction(params, &est, &self.judged_nominal))
            .unwrap_or_default();
        if c.saturated == 0 {
            self.trim_ticks = 0;
        } else {
            self.trim_ticks = self.trim_ticks.saturating_add(1);
            if self.trim_ticks > params.saturation_ticks {
                let joint = u8::try_from(c.saturated.trailing_zeros()).unwrap_or(0);
                return Err(Fault::TrimSaturated { joint });
            }
        }
        // a joint without gain is never corrected: its smoother stays at 0
        self.trim = self
            .smoother
            .update(&c.valves, h.filter2_alpha_q16, self.trimmed_joints);
        Ok(trim::apply(ff, &self.trim))
    }

    /// Supervisor of one running tick, each rule in turn: ΔP range, a jump
    /// (rate of change) or a stuck channel, the slew reference switch
    /// against the nominal slew, then (pressure map) an actuator off its
    /// expected-ΔP band and the deviation of the estimate (the telescope's
    /// from its reference switch) from the nominal motion; the last three
    /// debounced over `deviation_ticks`. Returns the estimate it judged;
    /// the nominal positions it judged it against are kept as
    /// `judged_nominal` (the trim's and the commissioning plays').
    fn supervise(
        &mut self,
        sample: u32,
        rem: u32,
        dp: &[Pascal; JOINT_COUNT],
        sensors: &SensorReadings,
        inputs: OperatorInputs,
    ) -> Result<Option<Estimate>, Fault> {
        let slew_reference = inputs.slew_reference;
        let h = self.table.header();
        for ((d, (lo, hi)), actuator) in dp.iter().zip(h.dp_allowed.iter()).zip(0u8..) {
            if d < lo || d > hi {
                return Err(Fault::PressureOutOfRange { actuator, dp: *d });
            }
        }
        let at = self.row_position(sample, rem);
        // rows, not interpolated: the stuck check compares the nominal ΔP
        // over 0.2 s, far longer than a row
        let update = self.stuck.update(&sensors.counts, at.0);
        if update.jumped != 0 {
            let channel = u8::try_from(update.jumped.trailing_zeros()).unwrap_or(0);
            let counts = sensors
                .counts
                .get(usize::from(channel))
                .copied()
                .unwrap_or(0);
            return Err(Fault::SensorJump { channel, counts });
        }
        if update.stuck_candidates != 0 {
            let rows = |row: u32| self.nominal_dp_row(row).map(Pascal);
            if let Some(channel) = self.stuck.judge(update.stuck_candidates, at.0, rows) {
                return Err(Fault::SensorStuck { channel });
            }
        }
        let nominal = self.nominal(at);
        self.judged_nominal = nominal;
        if self.slew_reference_disagrees(&nominal, slew_reference) {
            self.slew_ticks = self.slew_ticks.saturating_add(1);
            if self.slew_ticks > h.deviation_ticks {
                return Err(Fault::SlewReferenceMismatch {
                    made: slew_reference,
                });
            }
        } else {
            self.slew_ticks = 0;
        }
        let expected = self.expected_at_oil(nominal, at.0);
        self.telescope
            .update(expected[3], inputs.telescope_reference);
        let window = self.table.window_index(sample);
        let reused = self
            .start_estimate
            .take()
            .filter(|_| sample == 0 && rem == 0 && nominal == h.initial);
        let Some(MapEstimate {
            estimate: est,
            off_band,
            inputs,
        }) = reused.or_else(|| self.estimate_at(sample, window, at, dp, &expected))
        else {
            self.deviation_ticks = 0;
            self.band_ticks = 0;
            return Ok(None);
        };
        // outside its band the map measures nothing and the crane is loaded
        // as no calibration run was: that counts against it, whichever
        // joint uses the actuator (the slew's, which no joint uses, too)
        if off_band == 0 {
            self.band_ticks = 0;
        } else {
            self.band_ticks = self.band_ticks.saturating_add(1);
            if self.band_ticks > h.deviation_ticks {
                let actuator = u8::try_from(off_band.trailing_zeros()).unwrap_or(0);
                return Err(Fault::PressureOffBand { actuator });
            }
        }
        let mean = if let Some(model) = self.table.baker_residual_model(window) {
            self.residual.update_baker(model, window, &inputs)
        } else {
            self.residual.update(
                self.table.residual_bytes(window),
                window,
                self.table.window_layout().column_actuators(),
                &inputs,
            )
        };
        if self.residual.exceeds_limit(mean, &self.residual_limit) {
            return Err(Fault::PressureResidual {
                residual: u32::try_from(mean.clamp(0, i64::from(u32::MAX))).unwrap_or(u32::MAX),
            });
        }
        let est = self.telescope.apply(est, &expected);
        self.judge_deviation(&est, &expected)?;
        Ok(Some(est))
    }

    /// The positions expected at the oil temperature read at rest: the
    /// nominal plus the table's oil drift at nominal row `row` blended
    /// between the oil points (FORMAT.md "Oil points"; the nominal itself
    /// for a table of one oil point). The booms' drift is their departure
    /// from the reference temperature's motion, which the oil offsets take
    /// out of the ΔP the map reads, and the telescope's its departure from
    /// the plan, which the pressures cannot tell: the map's estimate is
    /// made about these positions, and the telescope's reference switch
    /// and the deviation rules judge against them. The trim steers to the
    /// nominal itself.
    fn expected_at_oil(
        &self,
        nominal: [JointPos; JOINT_COUNT],
        row: u32,
    ) -> [JointPos; JOINT_COUNT] {
        // zeros for a table of one oil point
        let drift = self.table.oil_drift_blended(self.oil_blend, row);
        let mut expected = nominal;
        for (q, d) in expected.iter_mut().zip(drift) {
            *q = JointPos(q.0.saturating_add(d.0));
        }
        expected
    }

    /// The deviation rules: the first observed joint whose estimate is
    /// farther from the nominal than the table's limit, or (a joint the
    /// table's estimator observes, with a growth limit) whose deviation
    /// changed since the start by more than its growth limit, for more
    /// than `deviation_ticks` consecutive ticks, aborts.
    fn judge_deviation(
        &mut self,
        est: &Estimate,
        nominal: &[JointPos; JOINT_COUNT],
    ) -> Result<(), Fault> {
        let h = self.table.header();
        let over = (0u8..)
            .zip(est.joints.iter().zip(nominal))
            .zip(h.max_deviation.iter().zip(&h.max_deviation_growth))
            .zip(&self.start_deviation)
            .filter(|(((joint, _), _), _)| est.unobserved & (1 << joint) == 0)
            .find_map(|(((joint, (e, n)), (limit, growth_limit)), start)| {
                let deviation = e.abs_diff(*n);
                if deviation > limit.0.unsigned_abs() {
                    return Some(Fault::DeviationExceeded { joint, deviation });
                }
                // positions and start deviations within ±2^23 (parser,
                // estimator): no overflow
                let growth = e.0.wrapping_sub(n.0).wrapping_sub(*start).unsigned_abs();
                let judged = growth_limit.0 > 0 && h.observed_joints & (1 << joint) != 0;
                (judged && growth > growth_limit.0.unsigned_abs())
                    .then_some(Fault::DeviationGrew { joint, growth })
            });
        match over {
            None => self.deviation_ticks = 0,
            Some(fault) => {
                self.deviation_ticks = self.deviation_ticks.saturating_add(1);
                if self.deviation_ticks > h.deviation_ticks {
                    return Err(fault);
                }
            }
        }
        Ok(())
    }
}
