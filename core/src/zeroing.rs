//! Key-on zeroing of the pressure transducers (FORMAT.md, "Key-on
//! zeroing").
//!
//! A transducer's zero drifts with age and temperature (the fleet's spread
//! is ±50 kPa), and the pressure map reads a zero shift on one chamber as
//! a ΔP change, i.e. as a pose error. The three boom ΔPs at rest cannot
//! tell the two apart. So the board zeroes every channel at key-on, in a
//! documented crane state: parked on its rest with the engine off and every
//! function's pressure released to tank (the crane's lockout procedure
//! before key-off), so that every chamber is at tank pressure, 0 Pa gauge.
//! For its first [`ZERO_TICKS`] ticks after power-up the board averages
//! every channel ([`KeyOnZero`]), plays nothing and selects no motion; each
//! controller it then makes takes the averages ([`Controller::set_zero`]):
//! a channel whose vented reading is more than the firmware's
//! [`SafetyLimits::max_zero_offset`] from the table's 0 Pa counts refuses
//! every start, naming the channel (`Fault::ZeroOutOfRange`: a transducer
//! out of its tolerance, or a crane not vented), and an incomplete zeroing
//! (the ADC failed) refuses too (`Fault::NotZeroed`). Otherwise every
//! actuator's ΔP is taken less the ΔP its chambers read vented (from the
//! averages kept to 1/256 of a count, so the zeroing adds no rounding of
//! its own), before the filter, the map and every ΔP rule see it. The
//! per-chamber rules (open wire, short, stuck, reading step) judge the raw
//! counts: an offset does not change them.
//!
//! A zero that shifts after key-on is not corrected: the expected-ΔP band
//! and the deviation limit catch it when it takes the estimate off
//! (FORMAT.md, "Supervision").
//!
//! [`Controller::set_zero`]: crate::Controller::set_zero
//! [`SafetyLimits::max_zero_offset`]: crate::SafetyLimits::max_zero_offset

use crate::fixed::Pascal;
use crate::sensor::{
    scale_counts, SensorCalibration, SensorReadings, AREA_RATIO_BITS, PRESSURE_CHANNELS,
};
use crate::JOINT_COUNT;

/// Readings averaged at key-on: 300, 3 s at the 10 ms period (a forestry
/// machine's controllers take as long to boot), which brings the reference
/// front end's 20 kPa noise down to 1.2 kPa per channel. Measured with
/// 100 readings rounded to whole counts: the run-to-run zeroing error
/// (about 4 kPa of ΔP) raised pile-to-bunk's q2 deviation limit from 0.060
/// to 0.077 rad, beyond the firmware's 0.06.
pub const ZERO_TICKS: u16 = 300;

/// The key-on average of every channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct KeyOnZero {
    sum: [u32; PRESSURE_CHANNELS],
    n: u16,
    failed: bool,
}

impl KeyOnZero {
    /// Feeds one key-on reading (`None`: the ADC failed, and the zeroing
    /// with it). Readings after [`ZERO_TICKS`] are ignored.
    pub fn feed(&mut self, readings: Option<&SensorReadings>) {
        if self.is_complete() {
            return;
        }
        match readings {
            None => self.failed = true,
            Some(r) => {
                // 100 readings of at most 65535: below 2^23
                for (s, c) in self.sum.iter_mut().zip(r.counts) {
                    *s = s.saturating_add(u32::from(c));
                }
                self.n = self.n.saturating_add(1);
            }
        }
    }

    /// Whether the zeroing is over (all its readings, or failed).
    pub fn is_complete(&self) -> bool {
        self.failed || self.n >= ZERO_TICKS
    }

    /// Every channel's average, rounded to the nearest count; `None`
    /// while incomplete or after a failed reading.
    pub fn averages(&self) -> Option<[u16; PRESSURE_CHANNELS]> {
        Some(self.averages_q8()?.map(whole_counts))
    }

    /// Every channel's average in 1/256 counts (rounded); `None` while
    /// incomplete or after a failed reading.
    pub fn averages_q8(&self) -> Option<[u32; PRESSURE_CHANNELS]> {
        if self.failed || self.n < ZERO_TICKS {
            return None;
        }
        let n = u32::from(self.n);
        let mut out = [0u32; PRESSURE_CHANNELS];
        for (o, s) in out.iter_mut().zip(self.sum) {
            // sum < 300 · 2^16 < 2^25: ·2^8 below 2^33 in u64
            let scaled = u64::from(s)
                .wrapping_shl(8)
                .saturating_add(u64::from(n / 2));
            *o = u32::try_from(scaled.checked_div(u64::from(n)).unwrap_or(0)).unwrap_or(u32::MAX);
        }
        Some(out)
    }
}

/// Why a key-on zeroing is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ZeroRefusal {
    /// Fewer than [`ZERO_TICKS`] readings, or one failed.
    Incomplete,
    /// A channel vented further from 0 Pa than the bound: a transducer out
    /// of its tolerance, or a crane not vented.
    OutOfRange {
        /// The channel (0 … 7).
        channel: u8,
        /// Its average, in whole counts.
        counts: u16,
    },
}

impl KeyOnZero {
    /// Every actuator's vented ΔP ([`dp_offsets`]) if the zeroing is
    /// complete and every channel vented within `max_offset` of 0 Pa
    /// through `calibration` ([`check_averages`]).
    pub fn offsets(
        &self,
        calibration: &SensorCalibration,
        area_ratio_q15: &[u16; JOINT_COUNT],
        max_offset: Pascal,
    ) -> Result<[Pascal; JOINT_COUNT], ZeroRefusal> {
        let q8 = self.averages_q8().ok_or(ZeroRefusal::Incomplete)?;
        check_averages(calibration, &q8, area_ratio_q15, max_offset)
    }
}

/// Every actuator's vented ΔP ([`dp_offsets`]) of the key-on averages
/// `avg_q8` (1/256 counts) if every channel vented within `max_offset` of
/// 0 Pa through `calibration`; the first channel beyond it otherwise.
pub fn check_averages(
    calibration: &SensorCalibration,
    avg_q8: &[u32; PRESSURE_CHANNELS],
    area_ratio_q15: &[u16; JOINT_COUNT],
    max_offset: Pascal,
) -> Result<[Pascal; JOINT_COUNT], ZeroRefusal> {
    for (avg, channel) in avg_q8.iter().zip(0u8..) {
        let vented = vented_pascal(calibration, *avg);
        if vented.0.unsigned_abs() > max_offset.0.unsigned_abs() {
            return Err(ZeroRefusal::OutOfRange {
                channel,
                counts: whole_counts(*avg),
            });
        }
    }
    Ok(dp_offsets(calibration, avg_q8, area_ratio_q15))
}

/// An average in 1/256 counts rounded to the nearest whole count.
fn whole_counts(avg_q8: u32) -> u16 {
    u16::try_from(avg_q8.saturating_add(128) >> 8).unwrap_or(u16::MAX)
}

/// The pressure of a key-on average `avg_q8` (1/256 counts) with the
/// calibration's zero and scale, rounded to nearest.
pub fn vented_pascal(calibration: &SensorCalibration, avg_q8: u32) -> Pascal {
    let offset = i64::from(avg_q8).wrapping_sub(i64::from(calibration.zero_counts).wrapping_shl(8));
    Pascal::from_raw(scale_counts(offset, calibration.pa_per_count_q16, 8))
}

/// Each actuator's vented ΔP (chamber A's key-on pressure less κ times
/// chamber B's, κ its area ratio `area_ratio_q15` as the controller forms
/// ΔP: `SensorCalibration::differential_pressures`) from the averages
/// `avg_q8`: what the controller takes off every ΔP. The Q8 counts times
/// κ (Q15) times the scale reach 2⁶⁸, so the product is taken in 128 bits
/// (once, at key-on); with κ = 1 it is the difference of the averages
/// scaled in one rounding.
pub fn dp_offsets(
    calibration: &SensorCalibration,
    avg_q8: &[u32; PRESSURE_CHANNELS],
    area_ratio_q15: &[u16; JOINT_COUNT],
) -> [Pascal; JOINT_COUNT] {
    let mut out = [Pascal::from_raw(0); JOINT_COUNT];
    let zero = i128::from(calibration.zero_counts).wrapping_shl(8);
    let shift = 8 + AREA_RATIO_BITS + 16;
    for ((o, pair), kappa) in out
        .iter_mut()
        .zip(avg_q8.chunks_exact(2))
        .zip(area_ratio_q15)
    {
        if let [a, b] = pair {
            let a = i128::from(*a).wrapping_sub(zero);
            let b = i128::from(*b).wrapping_sub(zero);
            let q23 = a
                .wrapping_shl(AREA_RATIO_BITS)
                .wrapping_sub(i128::from(*kappa).wrapping_mul(b));
            let scaled = q23
                .wrapping_mul(i128::from(calibration.pa_per_count_q16))
                .wrapping_add(1i128.wrapping_shl(shift - 1))
                .wrapping_shr(shift);
            let limit = i128::from(i32::MAX);
            *o = Pascal::from_raw(
                i32::try_from(scaled.clamp(limit.wrapping_neg(), limit)).unwrap_or(0),
            );
        }
    }
    out
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]
mod tests {
    use super::*;
    use crate::sensor::PLAIN_DP;

    #[test]
    fn the_average_is_rounded_and_complete_after_zero_ticks() {
        let mut z = KeyOnZero::default();
        for k in 0..ZERO_TICKS {
            assert_eq!(z.averages(), None);
            let mut r = SensorReadings {
                counts: [410; 8],
                oil_counts: 0,
            };
            // channel 3 alternates 420 / 421: mean 420.5, rounded up
            r.counts[3] = 420 + (k % 2);
            z.feed(Some(&r));
        }
        assert!(z.is_complete());
        let a = z.averages().unwrap();
        assert_eq!(a[0], 410);
        assert_eq!(a[3], 421);
        // later readings change nothing
        z.feed(Some(&SensorReadings {
            counts: [4000; 8],
            oil_counts: 0,
        }));
        assert_eq!(z.averages().unwrap(), a);
    }

    #[test]
    fn a_failed_reading_fails_the_zeroing() {
        let mut z = KeyOnZero::default();
        z.feed(Some(&SensorReadings::default()));
        z.feed(None);
        assert!(z.is_complete());
        assert_eq!(z.averages(), None);
    }

    #[test]
    fn the_vented_pressures_and_dp_offsets_keep_the_fraction() {
        let c = SensorCalibration::REFERENCE;
        // 410.5 counts on chamber A, 410 on B: 3.8 kPa of ΔP (half of one
        // 7631.26 Pa count), which whole counts would round away
        let mut avg = [410u32 << 8; 8];
        avg[2] = (410 << 8) + 128;
        assert_eq!(vented_pascal(&c, avg[2]).raw(), 3816);
        assert_eq!(vented_pascal(&c, avg[3]).raw(), 0);
        let dp = dp_offsets(&c, &avg, &PLAIN_DP);
        assert_eq!(dp[1].raw(), 3816);
        assert_eq!([dp[0], dp[2], dp[3]], [Pascal::from_raw(0); 3]);
        // B above A: negative
        avg[7] = (420 << 8) + 64;
        assert_eq!(dp_offsets(&c, &avg, &PLAIN_DP)[3].raw(), -78_220);
    }
}
