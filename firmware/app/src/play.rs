//! Commissioning plays: the board plays a provisional table open loop, as
//! the simulator's calibration, start-check, validation, load-fit and
//! oil-point sessions do, while the commissioning kit's position sensors
//! are read and streamed with each tick, so that the table builder gets
//! the crane's truth beside what the controller estimated
//! (`core/RECORDING.md`, the play sessions).
//!
//! Entry ([`enter`]) needs everything commissioning's tracking needs (the
//! commissioning key held at power-up, a signed commissioning plan at the
//! region's start, within the firmware's [`limits`](crate::commissioning::limits))
//! and a signed library image after it
//! (`crane_core::commissioning::play_image_offset`): a region with the
//! plan alone is a tracking commissioning, a production region (a library
//! image alone) is neither. The selection pins, read at power-up, pick the
//! image's table; it must be of the plan's bake (the same fingerprint).
//!
//! The controller plays the table under `SafetyLimits::UNBOUNDED`: its
//! supervision (start tolerance, ΔP band, deviation) is what the plays
//! measure, so it must not stop them. The commissioning rules stand in
//! for it, each stopping the play through
//! [`Controller::abort_external`] (valves neutral and unpowered, the
//! operator's reset needed):
//! - a kit channel outside its plausible range, or its converter failing
//!   (`Fault::KitSensorOutOfRange`; a failed conversion is channel 0 at 0
//!   counts), on every tick after the zeroing;
//! - while running, a joint's kit position further from the table's
//!   nominal position than the plan's following-error limit
//!   (`Fault::KitFollowingError`);
//! - the controller's own operator rules (dead-man, stop), a failed valve
//!   write (`Fault::OutputFailed`), a late tick (`Fault::DeadlineMissed`).
//!
//! Key-on zeroing first, as the production application does: for the
//! first `ZERO_TICKS` ticks after power-up the board averages every
//! pressure channel and plays nothing, then hands the zero to the
//! controller (a refused zero leaves it refusing every start). A play is
//! one power-up: the simulator's plays zero before each play.

use crane_core::commissioning::{play_image_offset, Tracker, TrackingFault, TrackingPlan};
use crane_core::image::{ImageError, LibraryImage};
use crane_core::signature::{self, PublicKey, SignedTableError};
use crane_core::zeroing::KeyOnZero;
use crane_core::{
    ConfigError, Controller, Fault, Kilograms, Pascal, SafetyLimits, SensorReadings, State,
    StepOutput, ValveCommand, JOINT_COUNT, VALVE_COUNT, ZEROING_OUTPUT,
};

use crate::commissioning::{self as tracking, KitAdc};
use crate::io::{OperatorPanel, SensorAdc, ValveOutputs};

/// Why the board did not enter the play mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EntryError {
    /// The commissioning plan was not entered (the key, the plan, its
    /// signature or its limits).
    Plan(tracking::EntryError),
    /// No library image follows the plan, or it is refused.
    Image(ImageError),
    /// The selection pins name a table the image does not have.
    NoSuchTable {
        /// The index on the pins.
        index: u8,
    },
    /// The selected table is refused (its signature, CRC or structure).
    Table(SignedTableError),
    /// The selected table is of another bake than the plan (its
    /// fingerprint differs): its plays would be recorded against the wrong
    /// commissioning.
    OtherBake,
    /// The controller cannot play the table.
    Unplayable(ConfigError),
}

/// The plan, and the table of the image after it that the selection pins
/// (`select`, read at power-up) name, if the commissioning key was held
/// (`key_held`), both verify against `trusted`, the plan is within the
/// firmware's limits and the table is of the plan's bake.
pub fn enter<'a>(
    region: &'a [u8],
    trusted: &[PublicKey],
    key_held: bool,
    select: u8,
) -> Result<(TrackingPlan<'a>, Controller<'a>), EntryError> {
    let plan = tracking::enter(region, trusted, key_held).map_err(EntryError::Plan)?;
    let image = play_image_offset(region)
        .and_then(|at| region.get(at..))
        .ok_or(EntryError::Image(ImageError::Missing))?;
    let image = LibraryImage::parse_verified(image, trusted).map_err(EntryError::Image)?;
    let bytes = image
        .table(usize::from(select))
        .ok_or(EntryError::NoSuchTable { index: select })?;
    let table = signature::parse_verified(bytes, trusted).map_err(EntryError::Table)?;
    if table.header().fingerprint != plan.fingerprint() {
        return Err(EntryError::OtherBake);
    }
    let period_us = table.header().table_period_us;
    let controller = Controller::with_limits(table, period_us, &SafetyLimits::UNBOUNDED)
        .map_err(EntryError::Unplayable)?;
    Ok((plan, controller))
}

/// One tick of a play, as the stream carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlayRecord {
    /// Whether the tick was a key-on zeroing tick (nothing played).
    pub zeroing: bool,
    /// On the tick that completes the zeroing, every channel's average
    /// (1/256 counts); `None` on every other tick or if it failed.
    pub zero_q8: Option<[u32; 8]>,
    /// The kit's counts (0 if its read failed).
    pub kit_counts: [u16; JOINT_COUNT],
    /// The pressure channels' and the oil transmitter's counts (0 if the
    /// read failed).
    pub readings: SensorReadings,
    /// The controller's output (after a commissioning stop: the abort's).
    pub output: StepOutput,
    /// The controller's filtered ΔP per actuator.
    pub filtered_dp: [Pascal; JOINT_COUNT],
    /// The tip mass the controller estimated at rest.
    pub load: Kilograms,
}

const NEUTRAL: [ValveCommand; VALVE_COUNT] = [ValveCommand::NEUTRAL; VALVE_COUNT];

/// The stop of a failed kit conversion: channel 0 at 0 counts (the
/// converter reads every channel at once).
const KIT_READ_FAILED: Fault = Fault::KitSensorOutOfRange {
    channel: 0,
    counts: 0,
};

/// The play mode's application: the plan (the kit's channels and the
/// following-error limits), the table's controller and the hardware seams.
pub struct Play<'a, I, P, V> {
    plan: TrackingPlan<'a>,
    controller: Controller<'a>,
    zero: KeyOnZero,
    inputs: I,
    panel: P,
    valves: V,
}

impl<'a, I, P, V> Play<'a, I, P, V>
where
    I: KitAdc + SensorAdc,
    P: OperatorPanel,
    V: ValveOutputs,
{
    /// Zeroes the transducers, then plays the table of `controller`
    /// (from [`enter`]); valves driven neutral and unpowered.
    pub fn new(
        plan: TrackingPlan<'a>,
        controller: Controller<'a>,
        inputs: I,
        panel: P,
        mut valves: V,
    ) -> Self {
        let _ = valves.write(&NEUTRAL, false);
        Play {
            plan,
            controller,
            zero: KeyOnZero::default(),
            inputs,
            panel,
            valves,
        }
    }

    /// The table's tick period [µs]: the board's timer runs at it.
    pub fn period_us(&self) -> u32 {
        self.controller.period_us()
    }

    /// The controller's state.
    pub fn state(&self) -> State {
        self.controller.state()
    }

    /// One tick.
    pub fn tick(&mut self) -> PlayRecord {
        let panel = self.panel.read();
        let kit = KitAdc::read(&mut self.inputs);
        let pressures = SensorAdc::read(&mut self.inputs);
        let kit_counts = kit.as_ref().map_or([0; JOINT_COUNT], |c| *c);
        let readings = pressures.as_ref().map_or(SensorReadings::default(), |r| *r);
        let zeroing = !self.zero.is_complete();
        let mut zero_q8 = None;
        let mut output = if zeroing {
            self.zero.feed(pressures.as_ref().ok());
            if self.zero.is_complete() {
                // a refused zero leaves the controller refusing every start
                let _ = self.controller.set_zero(&self.zero);
                zero_q8 = self.zero.averages_q8();
            }
            ZEROING_OUTPUT
        } else {
            // a failed conversion reads as an open wire, as in production
            let out = self.controller.step(&readings, panel.inputs);
            let stop = match kit {
                Ok(counts) => self.kit_stop(&counts, &out),
                Err(_) => Some(KIT_READ_FAILED),
            };
            match stop {
                Some(fault) => self.controller.abort_external(fault),
                None => out,
            }
        };
        let powered = output.status.state.opens_valves();
        if self.valves.write(&output.valves, powered).is_err() {
            output = self.controller.abort_external(Fault::OutputFailed);
            // best effort: the enable line is dropped first
            let _ = self.valves.write(&NEUTRAL, false);
        }
        PlayRecord {
            zeroing,
            zero_q8,
            kit_counts,
            readings,
            output,
            filtered_dp: self.controller.filtered_dp(),
            load: self.controller.estimated_load(),
        }
    }

    /// The commissioning rule this tick breaks, if any: a kit channel out
    /// of its plausible range, or while running a joint's kit position beyond
    /// its following-error limit from the table's nominal at the sample.
    fn kit_stop(&self, counts: &[u16; JOINT_COUNT], out: &StepOutput) -> Option<Fault> {
        let q = match Tracker::kit_positions(&self.plan, counts) {
            Ok(q) => q,
            Err(TrackingFault::KitSensorOutOfRange { channel, counts }) => {
                return Some(Fault::KitSensorOutOfRange { channel, counts })
            }
            Err(_) => return None,
        };
        if out.status.state != State::Running {
            return None;
        }
        // the nominal the tick's supervision judged against (a running
        // tick's), not worked out again
        let nominal = self.controller.judged_nominal();
        for (joint, ((kit, nominal), limits)) in
            (0u8..).zip(q.iter().zip(nominal.iter()).zip(self.plan.joints().iter()))
        {
            let deviation = kit.raw().abs_diff(nominal.raw());
            if deviation > limits.following_error.unsigned_abs() {
                return Some(Fault::KitFollowingError { joint, deviation });
            }
        }
        None
    }

    /// A tick started late or overran its period: the play stops (valves
    /// neutral, unpowered) until the operator resets.
    pub fn deadline_missed(&mut self) -> StepOutput {
        let out = self.controller.abort_external(Fault::DeadlineMissed);
        let _ = self.valves.write(&NEUTRAL, false);
        out
    }

    /// The peripherals, for a board that needs them back.
    pub fn release(self) -> (I, P, V) {
        (self.inputs, self.panel, self.valves)
    }
}
