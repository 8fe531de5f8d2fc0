//! Simulated chamber pressure transducers: range, per-sensor offset,
//! Gaussian noise and the ADC quantization of `crane-core`'s reference
//! calibration, producing the raw counts `Controller::step` consumes; and
//! the oil temperature transmitter (`crane-core`'s reference one, read
//! without noise: a thermistor transmitter's noise is below its 0.05 °C
//! count).

use crane_core::{OilSensorCalibration, SensorCalibration, SensorReadings, PRESSURE_CHANNELS};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::sim::plant::PlantState;

/// Eight transducers (chamber A and B of every actuator).
#[derive(Debug, Clone)]
pub struct PressureSensors {
    /// ADC conversion the controller assumes.
    pub calibration: SensorCalibration,
    /// Full-scale range \[Pa\].
    pub range_pa: f64,
    /// Noise, one sigma \[Pa\].
    pub noise_pa: f64,
    /// Offset of each channel \[Pa\].
    pub offsets_pa: [f64; PRESSURE_CHANNELS],
    rng: ChaCha8Rng,
}

impl PressureSensors {
    /// Sensors with the given range, noise and a common offset, seeded.
    pub fn new(range_pa: f64, noise_pa: f64, offset_pa: f64, seed: u64) -> PressureSensors {
        PressureSensors {
            calibration: SensorCalibration::REFERENCE,
            range_pa,
            noise_pa,
            offsets_pa: [offset_pa; PRESSURE_CHANNELS],
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// True chamber pressure of channel `ch` \[Pa\].
    pub fn true_pressure(state: &PlantState, ch: usize) -> f64 {
        if ch.is_multiple_of(2) {
            state.pa[ch / 2]
        } else {
            state.pb[ch / 2]
        }
    }

    /// One sample of all channels: pressure clipped to the range, plus
    /// the transducer's offset and noise, converted to counts (rounded, i.e. quantized),
    /// and the oil transmitter at `oil_temperature_c` [°C].
    pub fn read(&mut self, state: &PlantState, oil_temperature_c: f64) -> SensorReadings {
        self.read_pressures(|ch| Self::true_pressure(state, ch), oil_temperature_c)
    }

    /// One sample at key-on with every chamber vented to the tank at
    /// `tank_pa` \[Pa\] (the zeroing's crane state: `crane_core::zeroing`).
    pub fn read_vented(&mut self, tank_pa: f64, oil_temperature_c: f64) -> SensorReadings {
        self.read_pressures(|_| tank_pa, oil_temperature_c)
    }

    /// One sample of the chamber pressures `pressure(ch)` [Pa].
    fn read_pressures(
        &mut self,
        pressure: impl Fn(usize) -> f64,
        oil_temperature_c: f64,
    ) -> SensorReadings {
        let normal = Normal::new(0.0, self.noise_pa.max(0.0)).ok();
        let mut counts = [0u16; PRESSURE_CHANNELS];
        for (ch, c) in counts.iter_mut().enumerate() {
            let noise = normal.map_or(0.0, |n| n.sample(&mut self.rng));
            // the transducer senses 0 … range; its zero error and noise are
            // on its output, so a vented chamber reads its offset, below
            // 0 Pa when that is negative (the ADC's own limits clip later)
            let p = pressure(ch).clamp(0.0, self.range_pa) + self.offsets_pa[ch] + noise;
            *c = self.calibration.to_counts(p);
        }
        SensorReadings {
            counts,
            oil_counts: OilSensorCalibration::REFERENCE.to_counts(oil_temperature_c),
        }
    }
}
