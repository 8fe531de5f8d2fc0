//! Commissioning mode: the board tracks a commissioning plan in closed loop
//! on the commissioning kit's position sensors
//! (`crane_core::commissioning::Tracker`, the same code the simulator's
//! recording runs) and reports each tick's record for the stream the host
//! turns into a tracking session's recording (`core/RECORDING.md`).
//!
//! Entry ([`enter`]) cannot happen by accident: the library region must
//! hold a signed commissioning plan instead of a library image (a
//! production board's region holds the library, which is not a plan), the
//! plan's signature must verify against the build's trusted keys, and the
//! commissioning key must be held at power-up. The firmware owns the
//! commissioning's limits ([`limits`]); a plan may only tighten them.
//!
//! Key-on zeroing first, as the library's controller does
//! (`crane_core::zeroing`): for the first `ZERO_TICKS` ticks after
//! power-up, with the crane parked and vented, the board averages every
//! pressure channel and plays nothing; a failed read or a channel beyond
//! the firmware's `max_zero_offset` (through the board's front end,
//! `SensorCalibration::REFERENCE`, which every table's header carries)
//! stops commissioning until power-up again. The averages go with each session's stream (in its first
//! tracking record), so that the builder takes the same zero off the
//! recorded pressures as the controller takes off at run time.
//!
//! A session ([`Commissioning::tick`]): the technician holds enable (the
//! dead-man) and presses start; the board holds the crane at rest for
//! `REST_TICKS` (valves neutral and unpowered, as a run is armed at rest
//! before start: the builder's rest average of the static pressures), then every tick reads the panel, the kit and
//! the pressures, steps the tracker and writes the valves (powered only
//! while tracking). It stops, valves neutral and unpowered, on any of:
//! enable released or a panel pin unreadable, stop pressed, a kit or
//! pressure read failing, a kit reading outside its plausible range, a
//! following error beyond the joint's limit (the tracker's stops), a valve
//! write failing, a late tick. After the plan's last row it finishes.
//! Enable released and reset pressed make it wait for the next session
//! (the next test weight) with the tracker at the plan's start.

use crane_core::commissioning::{
    plan_len, PlanError, Tracker, TrackingFault, TrackingPlan, REST_TICKS,
};
use crane_core::signature::{self, PublicKey, SignatureError};
use crane_core::zeroing::{KeyOnZero, ZeroRefusal};
use crane_core::{
    SafetyLimits, SensorCalibration, SensorReadings, ValveCommand, JOINT_COUNT, VALVE_COUNT,
};

use crate::io::{OperatorPanel, PanelReading, SensorAdc, ValveOutputs};

/// The firmware's bounds on a commissioning plan: a plan beyond them is
/// refused at entry.
pub mod limits {
    /// Largest following-error limit of any joint, Q15.16 [rad, m]: 0.1,
    /// twice the bake's largest tracking gate (the slew's 0.05 rad: 0.4 m
    /// at the lab crane's 4 m reach) — a session further off than that is
    /// refused by the gate anyway.
    pub const FOLLOWING_ERROR: i32 = 6554;
    /// Largest position gain, Q15.16 [1/s]: 20, four times the bake's
    /// 5 1/s (a loop gain far above the valves' 4.5–5 Hz boom mode would
    /// excite it).
    pub const POSITION_GAIN: i32 = 20 << 16;
    /// Largest integral gain, Q15.16 [1/s²]: 20, about three times the
    /// bake's 6 1/s².
    pub const INTEGRAL_GAIN: i32 = 20 << 16;
    /// Largest pressure-feedback damping gain, Q0.16 [valve full scale per
    /// MPa of high-passed ΔP]: 0.2, eight times the bake's 0.025 (at 0.1
    /// the lab crane's circle already tracks worse than undamped); at 0.2
    /// a 5 MPa pressure transient (a load's bounce) asks for the whole
    /// stroke.
    pub const DAMPING: u16 = 13_107;
}

/// The commissioning kit's position sensors, one channel per joint,
/// sampled once per tick (16 conversions of a 12-bit ADC summed,
/// `crane_core::commissioning::KIT_FULL_SCALE`).
pub trait KitAdc {
    /// Why a conversion failed.
    type Error: core::fmt::Debug;
    /// Samples every channel.
    fn read(&mut self) -> Result<[u16; JOINT_COUNT], Self::Error>;
}

/// A kit and a pressure front end on separate converters, as one
/// commissioning input (a board that reads both on one ADC implements both
/// traits on one type instead).
#[derive(Debug)]
pub struct Separate<K, A> {
    /// The kit's converter.
    pub kit: K,
    /// The pressure transducers' converter.
    pub adc: A,
}

impl<K: KitAdc, A> KitAdc for Separate<K, A> {
    type Error = K::Error;
    fn read(&mut self) -> Result<[u16; JOINT_COUNT], K::Error> {
        self.kit.read()
    }
}

impl<K, A: SensorAdc> SensorAdc for Separate<K, A> {
    type Error = A::Error;
    fn read(&mut self) -> Result<SensorReadings, A::Error> {
        self.adc.read()
    }
}

/// Why the board did not enter commissioning mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EntryError {
    /// The commissioning key was not held at power-up.
    KeyNotHeld,
    /// The region does not start with a commissioning plan.
    NotAPlan,
    /// The plan's signature is refused.
    Signature(SignatureError),
    /// The plan itself is refused.
    Plan(PlanError),
    /// A joint's following-error limit is above the firmware's.
    FollowingErrorAboveFirmware {
        /// The joint.
        joint: u8,
    },
    /// A gain (position, integral or a joint's damping) is above the
    /// firmware's.
    GainAboveFirmware,
}

/// The commissioning plan at the start of `region`, if the commissioning
/// key was held at power-up (`key_held`), its signature verifies against
/// `trusted` and it is within the firmware's [`limits`].
pub fn enter<'a>(
    region: &'a [u8],
    trusted: &[PublicKey],
    key_held: bool,
) -> Result<TrackingPlan<'a>, EntryError> {
    if !key_held {
        return Err(EntryError::KeyNotHeld);
    }
    let len = plan_len(region)
        .and_then(|n| n.checked_add(signature::TRAILER_LEN))
        .ok_or(EntryError::NotAPlan)?;
    let file = region.get(..len).ok_or(EntryError::NotAPlan)?;
    let bytes = signature::verify(file, trusted).map_err(EntryError::Signature)?;
    let plan = TrackingPlan::parse(bytes).map_err(EntryError::Plan)?;
    for (joint, j) in (0u8..).zip(plan.joints()) {
        if j.following_error > limits::FOLLOWING_ERROR {
            return Err(EntryError::FollowingErrorAboveFirmware { joint });
        }
    }
    if plan.position_gain() > limits::POSITION_GAIN
        || plan.integral_gain() > limits::INTEGRAL_GAIN
        || plan.joints().iter().any(|j| j.damping > limits::DAMPING)
    {
        return Err(EntryError::GainAboveFirmware);
    }
    Ok(plan)
}

/// Why a session stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Stop {
    /// The key-on zeroing was refused (a pressure read failed during it, or
    /// a channel vented beyond the firmware's bound): no session until
    /// power-up again.
    Zero(ZeroRefusal),
    /// The tracker stopped: a following error, an implausible kit
    /// reading or a damped joint's pressure reading outside the
    /// transducer's valid range.
    Tracker(TrackingFault),
    /// Enable (the dead-man) released, or a panel pin unreadable.
    EnableReleased,
    /// Stop pressed.
    StopPressed,
    /// The kit's ADC failed.
    KitReadFailed,
    /// The pressure ADC failed.
    SensorReadFailed,
    /// The valve outputs could not be written.
    ValveWriteFailed,
    /// A tick started late or overran its period.
    DeadlineMissed,
}

/// Where a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// The key-on zeroing (valves neutral, unpowered, every input ignored).
    Zeroing,
    /// Waiting for enable held and start pressed (valves neutral,
    /// unpowered).
    Waiting,
    /// At rest before tracking, valves neutral and unpowered: the rest
    /// tick this is (0 … `REST_TICKS` − 1).
    Resting(u16),
    /// Tracking the plan.
    Tracking,
    /// The plan's last row was played.
    Finished,
    /// Stopped before the end.
    Stopped(Stop),
}

impl Phase {
    /// The phase's code in a commissioning record
    /// (`crane_core::commissioning::phase`).
    pub fn code(self) -> u8 {
        use crane_core::commissioning::phase;
        match self {
            Phase::Waiting => phase::WAITING,
            Phase::Tracking => phase::TRACKING,
            Phase::Finished => phase::FINISHED,
            Phase::Stopped(_) => phase::STOPPED,
            Phase::Zeroing => phase::ZEROING,
            Phase::Resting(_) => phase::RESTING,
        }
    }
}

/// One tick of a session, as the stream carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Record {
    /// The plan row this tick played (while tracking), or the next one.
    pub row: u32,
    /// Where the session is after this tick.
    pub phase: Phase,
    /// The kit's counts (0 if its read failed).
    pub kit_counts: [u16; JOINT_COUNT],
    /// The pressure channels' and the oil transmitter's counts (0 if the
    /// read failed).
    pub pressures: SensorReadings,
    /// The valve commands written.
    pub commands: [ValveCommand; VALVE_COUNT],
    /// On a session's first tick (its first rest tick), the key-on zeroing's averages
    /// (every channel, 1/256 counts) for the stream; `None` on every other
    /// tick.
    pub zero_q8: Option<[u32; 8]>,
}

const NEUTRAL: [ValveCommand; VALVE_COUNT] = [ValveCommand::NEUTRAL; VALVE_COUNT];

/// Commissioning mode's application: the plan, the tracker and the
/// hardware seams (`I`: the kit's and the transducers' inputs).
pub struct Commissioning<'a, I, P, V> {
    plan: TrackingPlan<'a>,
    tracker: Tracker,
    phase: Phase,
    zero: KeyOnZero,
    inputs: I,
    panel: P,
    valves: V,
}

impl<'a, I, P, V> Commissioning<'a, I, P, V>
where
    I: KitAdc + SensorAdc,
    P: OperatorPanel,
    V: ValveOutputs,
{
    /// Zeroes the transducers, then waits for a session of `plan`; valves
    /// driven neutral and unpowered.
    pub fn new(plan: TrackingPlan<'a>, inputs: I, panel: P, mut valves: V) -> Self {
        let _ = valves.write(&NEUTRAL, false);
        Commissioning {
            plan,
            tracker: Tracker::new(),
            phase: Phase::Zeroing,
            zero: KeyOnZero::default(),
            inputs,
            panel,
            valves,
        }
    }

    /// Where the session is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The plan's tick period [µs]: the board's timer runs at it.
    pub fn period_us(&self) -> u32 {
        self.plan.period_us()
    }

    /// One tick.
    pub fn tick(&mut self) -> Record {
        let panel = self.panel.read();
        let kit = KitAdc::read(&mut self.inputs);
        let pressures = SensorAdc::read(&mut self.inputs);
        let kit_counts = kit.as_ref().map_or([0; JOINT_COUNT], |c| *c);
        let readings = pressures.as_ref().map_or(SensorReadings::default(), |r| *r);
        let inputs = panel.inputs;
        let row = self.tracker.tick();
        let zero_q8 = self.advance_phase(pressures.as_ref().ok(), &panel);
        let mut commands = NEUTRAL;
        if matches!(self.phase, Phase::Resting(_) | Phase::Tracking) {
            let stop = if panel.pin_error || !inputs.enable {
                Some(Stop::EnableReleased)
            } else if inputs.stop {
                Some(Stop::StopPressed)
            } else if kit.is_err() {
                Some(Stop::KitReadFailed)
            } else if pressures.is_err() {
                Some(Stop::SensorReadFailed)
            } else {
                self.track(&kit_counts, &readings, &mut commands)
            };
            if let Some(stop) = stop {
                self.phase = Phase::Stopped(stop);
            }
        }
        let powered = self.phase == Phase::Tracking;
        if !powered {
            commands = NEUTRAL;
        }
        if self.valves.write(&commands, powered).is_err() {
            self.phase = Phase::Stopped(Stop::ValveWriteFailed);
            commands = NEUTRAL;
            // best effort: the enable line is dropped first
            let _ = self.valves.write(&NEUTRAL, false);
        }
        Record {
            row,
            phase: self.phase,
            kit_counts,
            pressures: readings,
            commands,
            zero_q8,
        }
    }

    /// The session's phase before this tick's commands: the key-on
    /// zeroing fed `pressures` (refused beyond the firmware's bound), the
    /// start into the rest, the rest's count into tracking, and a reset
    /// after the end (never after a refused zero). Returns the zero's
    /// averages on the tick a session starts (its first record carries
    /// them).
    fn advance_phase(
        &mut self,
        pressures: Option<&SensorReadings>,
        panel: &PanelReading,
    ) -> Option<[u32; crane_core::PRESSURE_CHANNELS]> {
        let inputs = panel.inputs;
        let mut zero_q8 = None;
        if self.phase == Phase::Zeroing {
            self.zero.feed(pressures);
            if self.zero.is_complete() {
                // the tick that completes the zeroing starts nothing
                self.phase = match self.zero.offsets(
                    &SensorCalibration::REFERENCE,
                    &crane_core::PLAIN_DP,
                    SafetyLimits::FIRMWARE.max_zero_offset,
                ) {
                    Ok(_) => Phase::Waiting,
                    Err(refusal) => Phase::Stopped(Stop::Zero(refusal)),
                };
            }
        } else if self.phase == Phase::Waiting
            && inputs.enable
            && inputs.start
            && !inputs.stop
            && !panel.pin_error
        {
            // the session starts at rest; its first record carries the zero
            self.phase = Phase::Resting(0);
            zero_q8 = self.zero.averages_q8();
        } else if let Phase::Resting(k) = self.phase {
            self.phase = match k.checked_add(1) {
                Some(next) if next < REST_TICKS => Phase::Resting(next),
                _ => Phase::Tracking,
            };
        }
        if matches!(self.phase, Phase::Finished | Phase::Stopped(_))
            && !matches!(self.phase, Phase::Stopped(Stop::Zero(_)))
            && !inputs.enable
            && inputs.reset
            && !panel.pin_error
        {
            self.tracker = Tracker::new();
            self.phase = Phase::Waiting;
        }
        zero_q8
    }

    /// While tracking, the tracker's commands for the kit's `counts` and
    /// the chamber `pressures` into `commands`, the session finished after
    /// the last row, or the tracker's stop (nothing while resting).
    fn track(
        &mut self,
        counts: &[u16; JOINT_COUNT],
        pressures: &SensorReadings,
        commands: &mut [ValveCommand; JOINT_COUNT],
    ) -> Option<Stop> {
        if self.phase != Phase::Tracking {
            return None;
        }
        match self.tracker.step(&self.plan, counts, pressures) {
            Ok(u) => {
                *commands = u;
                None
            }
            Err(TrackingFault::Finished) => {
                self.phase = Phase::Finished;
                None
            }
            Err(fault) => Some(Stop::Tracker(fault)),
        }
    }

    /// A tick started late or overran its period: a session stops (valves
    /// neutral, unpowered). A late tick during the zeroing only delays it.
    pub fn deadline_missed(&mut self) -> Phase {
        if matches!(self.phase, Phase::Resting(_) | Phase::Tracking) {
            self.phase = Phase::Stopped(Stop::DeadlineMissed);
        }
        let _ = self.valves.write(&NEUTRAL, false);
        self.phase
    }

    /// The peripherals, for a board that needs them back.
    pub fn release(self) -> (I, P, V) {
        (self.inputs, self.panel, self.valves)
    }
}
