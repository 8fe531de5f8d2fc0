//! The application's hardware seams backed by a golden vector instead of
//! pins and converters: each tick, `main` stores the vector's raw counts and
//! operator bits in [`VectorInputs`]; the ADC and the panel's `InputPin`s
//! read them; the PWM channels and output pins record what the application
//! wrote, for `main` to check against the controller's output.

use core::cell::Cell;
use core::convert::Infallible;

use crane_core::vector::{self, VectorError};
use crane_core::SensorReadings;
use crane_firmware::commissioning::KitAdc;
use crane_firmware::io::SensorAdc;
use embedded_hal::digital::{ErrorType as PinErrorType, InputPin, OutputPin};
use embedded_hal::pwm::{ErrorType as PwmErrorType, SetDutyCycle};

/// Maximum duty of the recorded PWM channels (the board's TIM1 at 20 kHz
/// from 168 MHz counts to 8400; any value works, this one is the board's).
pub const MAX_DUTY: u16 = 8400;

/// Bit of the operator panel inputs in [`VectorInputs::bits`]: the vector's
/// operator byte (enable, start, stop, reset, slew and telescope reference
/// in bits 0–5) plus the three selection pins in bits 6–8.
pub const SELECT_SHIFT: u8 = 6;

/// This tick's inputs.
#[derive(Default)]
pub struct VectorInputs {
    /// Raw pressure and oil temperature counts.
    pub readings: Cell<SensorReadings>,
    /// Pin levels (see [`SELECT_SHIFT`]).
    pub bits: Cell<u16>,
}

impl VectorInputs {
    /// Sets this tick's inputs from a commissioning input `record`
    /// (`crane_core::vector`): the kit's counts into `kit`, the readings and
    /// the operator bits here.
    pub fn load_commissioning(
        &self,
        kit: &Cell<[u16; 4]>,
        record: &[u8],
    ) -> Result<(), VectorError> {
        let (counts, readings, op) = vector::decode_commissioning_input(record)?;
        kit.set(counts);
        self.readings.set(readings);
        self.bits.set(u16::from(vector::operator_bits(op)));
        Ok(())
    }
}

/// The pressure ADC, reading the vector.
pub struct VectorAdc<'a>(pub &'a VectorInputs);

impl SensorAdc for VectorAdc<'_> {
    type Error = Infallible;
    fn read(&mut self) -> Result<SensorReadings, Infallible> {
        Ok(self.0.readings.get())
    }
}

/// The commissioning kit's ADC, reading the vector's kit counts.
pub struct VectorKit<'a>(pub &'a Cell<[u16; 4]>);

impl KitAdc for VectorKit<'_> {
    type Error = Infallible;
    fn read(&mut self) -> Result<[u16; 4], Infallible> {
        Ok(self.0.get())
    }
}

/// One operator input pin, reading bit `bit` of the vector's inputs.
pub struct VectorPin<'a> {
    /// The inputs.
    pub inputs: &'a VectorInputs,
    /// Bit number.
    pub bit: u8,
}

impl PinErrorType for VectorPin<'_> {
    type Error = Infallible;
}

impl InputPin for VectorPin<'_> {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(self.inputs.bits.get() & 1u16.wrapping_shl(u32::from(self.bit)) != 0)
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        self.is_high().map(|h| !h)
    }
}

/// A PWM channel that records its duty.
pub struct RecordedPwm<'a>(pub &'a Cell<u16>);

impl PwmErrorType for RecordedPwm<'_> {
    type Error = Infallible;
}

impl SetDutyCycle for RecordedPwm<'_> {
    fn max_duty_cycle(&self) -> u16 {
        MAX_DUTY
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.0.set(duty);
        Ok(())
    }
}

/// An output pin that records its level.
pub struct RecordedPin<'a>(pub &'a Cell<bool>);

impl PinErrorType for RecordedPin<'_> {
    type Error = Infallible;
}

impl OutputPin for RecordedPin<'_> {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.0.set(false);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.0.set(true);
        Ok(())
    }
}
