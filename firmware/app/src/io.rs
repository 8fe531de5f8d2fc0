//! The hardware seams of the application.
//!
//! - [`SensorAdc`]: eight pressure channels as raw ADC counts, in
//!   `crane-core`'s channel order (2i = chamber A of actuator i, 2i + 1 =
//!   chamber B), and the oil temperature transmitter's counts. The counts
//!   go to `Controller::step` unconverted: the table's sensor calibrations
//!   turn them into pascals and degrees (`core/FORMAT.md`).
//! - [`OperatorPanel`], implemented by [`PinPanel`] on `InputPin`s: enable
//!   (dead-man), start, stop, reset, the slew reference switch (a
//!   proximity switch at the motions' start angle, read with the panel) and
//!   three motion-selection pins. A pin that cannot be read counts as the
//!   safe value: enable released, start and reset not pressed, stop
//!   pressed, the slew not at its reference; and the application does not
//!   act on a selection read in the same tick.
//! - [`ValveOutputs`], implemented by [`PwmValves`] on four `SetDutyCycle`
//!   channels and a valve-power enable `OutputPin`: command −1 … +1 maps
//!   linearly to duty 0 … max, neutral is half duty, and the enable line is
//!   high only while a motion runs (the valve amplifiers' power relay; its
//!   pull-down keeps the valves unpowered through reset).

use crane_core::{OperatorInputs, SensorReadings, ValveCommand, VALVE_COUNT};
use embedded_hal::digital::{InputPin, OutputPin};
use embedded_hal::pwm::SetDutyCycle;

/// Eight pressure channels and the oil temperature transmitter sampled
/// once per tick.
pub trait SensorAdc {
    /// Why a conversion failed.
    type Error: core::fmt::Debug;
    /// Samples every channel; raw counts (12-bit on the reference sensor
    /// front end).
    fn read(&mut self) -> Result<SensorReadings, Self::Error>;
}

/// What the operator panel says this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PanelReading {
    /// Enable, start, stop, reset.
    pub inputs: OperatorInputs,
    /// Motion index on the selection pins (bit k = select k).
    pub select: u8,
    /// At least one pin could not be read (its safe value was used).
    pub pin_error: bool,
}

/// The operator panel.
pub trait OperatorPanel {
    /// Reads every input.
    fn read(&mut self) -> PanelReading;
}

/// An operator panel wired to nine active-high `InputPin`s.
#[derive(Debug)]
pub struct PinPanel<EN, ST, SP, RS, SR, TR, S0, S1, S2> {
    /// Enable / dead-man.
    pub enable: EN,
    /// Start.
    pub start: ST,
    /// Stop.
    pub stop: SP,
    /// Reset.
    pub reset: RS,
    /// The slew reference switch (high: made, the slew at the motion's
    /// start angle).
    pub slew_reference: SR,
    /// The telescope reference switch (high: made, the telescope at the
    /// motion's start extension).
    pub telescope_reference: TR,
    /// Motion selection, bit 0.
    pub select0: S0,
    /// Motion selection, bit 1.
    pub select1: S1,
    /// Motion selection, bit 2.
    pub select2: S2,
}

fn level<P: InputPin>(pin: &mut P, safe: bool, error: &mut bool) -> bool {
    match pin.is_high() {
        Ok(high) => high,
        Err(_) => {
            *error = true;
            safe
        }
    }
}

impl<EN, ST, SP, RS, SR, TR, S0, S1, S2> OperatorPanel
    for PinPanel<EN, ST, SP, RS, SR, TR, S0, S1, S2>
where
    EN: InputPin,
    ST: InputPin,
    SP: InputPin,
    RS: InputPin,
    SR: InputPin,
    TR: InputPin,
    S0: InputPin,
    S1: InputPin,
    S2: InputPin,
{
    fn read(&mut self) -> PanelReading {
        let mut e = false;
        let inputs = OperatorInputs {
            enable: level(&mut self.enable, false, &mut e),
            start: level(&mut self.start, false, &mut e),
            stop: level(&mut self.stop, true, &mut e),
            reset: level(&mut self.reset, false, &mut e),
            slew_reference: level(&mut self.slew_reference, false, &mut e),
            telescope_reference: level(&mut self.telescope_reference, false, &mut e),
        };
        let select = u8::from(level(&mut self.select0, false, &mut e))
            | u8::from(level(&mut self.select1, false, &mut e)) << 1
            | u8::from(level(&mut self.select2, false, &mut e)) << 2;
        PanelReading {
            inputs,
            select,
            pin_error: e,
        }
    }
}

/// An input wired active-low (a normally-closed contact, such as the stop
/// button: pressed or a broken wire reads low), presented active-high.
#[derive(Debug)]
pub struct Inverted<P>(pub P);

impl<P: InputPin> embedded_hal::digital::ErrorType for Inverted<P> {
    type Error = P::Error;
}

impl<P: InputPin> InputPin for Inverted<P> {
    fn is_high(&mut self) -> Result<bool, P::Error> {
        self.0.is_low()
    }
    fn is_low(&mut self) -> Result<bool, P::Error> {
        self.0.is_high()
    }
}

/// The valve outputs.
pub trait ValveOutputs {
    /// Why an output could not be written.
    type Error: core::fmt::Debug;
    /// Sets the four valve commands and the valve-power enable line.
    fn write(
        &mut self,
        commands: &[ValveCommand; VALVE_COUNT],
        powered: bool,
    ) -> Result<(), Self::Error>;
}

/// The duty cycle of `command` on a channel with maximum duty `max`:
/// max/2 + command·(max/2), rounded to nearest; neutral is exactly max/2
/// (rounded down for odd `max`), −1 is 0 and +1 is `max` for even `max`.
pub fn duty_for(command: ValveCommand, max: u16) -> u16 {
    let half = i32::from(max / 2);
    let raw = i32::from(command.raw());
    let full = i32::from(ValveCommand::FULL_SCALE);
    // |raw| ≤ 32767 and half ≤ 32767: the product fits an i32.
    let num = raw.saturating_mul(half);
    let rounded = if num >= 0 {
        num.saturating_add(full / 2)
    } else {
        num.saturating_sub(full / 2)
    };
    let delta = rounded.checked_div(full).unwrap_or(0);
    let duty = half.saturating_add(delta).clamp(0, i32::from(max));
    u16::try_from(duty).unwrap_or(max / 2)
}

/// An output of [`PwmValves`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ValveError {
    /// Setting the duty of this valve's channel failed.
    Pwm {
        /// Valve (joint order).
        valve: u8,
    },
    /// Driving the valve-power enable line failed.
    Enable,
}

/// Four PWM valve channels plus the valve-power enable line.
#[derive(Debug)]
pub struct PwmValves<V0, V1, V2, V3, EN> {
    channels: (V0, V1, V2, V3),
    max: [u16; VALVE_COUNT],
    enable: EN,
}

impl<V0, V1, V2, V3, EN> PwmValves<V0, V1, V2, V3, EN>
where
    V0: SetDutyCycle,
    V1: SetDutyCycle,
    V2: SetDutyCycle,
    V3: SetDutyCycle,
    EN: OutputPin,
{
    /// Takes the channels (their maximum duty is read once here) and
    /// drives them neutral with the valves unpowered.
    pub fn new(v0: V0, v1: V1, v2: V2, v3: V3, enable: EN) -> Result<Self, ValveError> {
        let max = [
            v0.max_duty_cycle(),
            v1.max_duty_cycle(),
            v2.max_duty_cycle(),
            v3.max_duty_cycle(),
        ];
        let mut valves = PwmValves {
            channels: (v0, v1, v2, v3),
            max,
            enable,
        };
        valves.write(&[ValveCommand::NEUTRAL; VALVE_COUNT], false)?;
        Ok(valves)
    }

    /// Releases the channels and the enable pin.
    pub fn release(self) -> ((V0, V1, V2, V3), EN) {
        (self.channels, self.enable)
    }
}

impl<V0, V1, V2, V3, EN> ValveOutputs for PwmValves<V0, V1, V2, V3, EN>
where
    V0: SetDutyCycle,
    V1: SetDutyCycle,
    V2: SetDutyCycle,
    V3: SetDutyCycle,
    EN: OutputPin,
{
    type Error = ValveError;

    /// Unpowers first when going neutral, powers last when commanding, so
    /// the valves never see a command without the controller meaning it.
    /// Fail-safe: every output is attempted whatever failed before it (an
    /// enable line that cannot be driven low still gets the four duties
    /// written), the first failure is reported, and the valves are powered
    /// only when every duty was written.
    fn write(
        &mut self,
        commands: &[ValveCommand; VALVE_COUNT],
        powered: bool,
    ) -> Result<(), ValveError> {
        let mut first: Option<ValveError> = None;
        let mut note = |failed: bool, error: ValveError| {
            if failed && first.is_none() {
                first = Some(error);
            }
        };
        if !powered {
            note(self.enable.set_low().is_err(), ValveError::Enable);
        }
        let [c0, c1, c2, c3] = *commands;
        let [m0, m1, m2, m3] = self.max;
        let (v0, v1, v2, v3) = &mut self.channels;
        let duties = [
            v0.set_duty_cycle(duty_for(c0, m0)).is_err(),
            v1.set_duty_cycle(duty_for(c1, m1)).is_err(),
            v2.set_duty_cycle(duty_for(c2, m2)).is_err(),
            v3.set_duty_cycle(duty_for(c3, m3)).is_err(),
        ];
        for (failed, valve) in duties.into_iter().zip(0u8..) {
            note(failed, ValveError::Pwm { valve });
        }
        if powered {
            if duties.contains(&true) {
                // a duty that could not be written must not be powered
                note(self.enable.set_low().is_err(), ValveError::Enable);
            } else {
                note(self.enable.set_high().is_err(), ValveError::Enable);
            }
        }
        first.map_or(Ok(()), Err)
    }
}
