//! Chamber pressure sensors: the raw readings the controller takes each tick,
//! their validity check (open wire, short) and the conversion from ADC counts
//! to pascal.
//!
//! Channel layout: channel 2·i is chamber A (piston side) of actuator i,
//! channel 2·i + 1 its chamber B (rod side); actuators in joint order
//! (slew, inner boom, outer boom, telescope). The ΔP every estimate and
//! rule reads is the force-equivalent one, ΔP_i = P_{2i} − κ_i·P_{2i+1}
//! with κ_i = A_B/A_A the actuator's area ratio from the table (its
//! force over the piston area, whatever level the chambers hold it at);
//! with κ = 1, the paper's ΔP = P_A − P_B (eq. 18), which the
//! commissioning tracker damps on.
//!
//! Conversion: P \[Pa\] = (counts − zero_counts) · pa_per_count_q16 / 2¹⁶,
//! rounded to nearest. The reference sensor (see [`SensorCalibration::REFERENCE`])
//! is a 0.5–4.5 V, 0–25 MPa transducer read by a 12-bit ADC whose full scale
//! is 5 V at the transducer (the board: a gain-0.66 divider into its 3.3 V
//! ADC; ratiometric to the transducer's supply on other front ends):
//! 0.5 V = 410 counts = 0 Pa, 4.5 V = 3686 counts
//! = 25 MPa, so 7631.26 Pa per count. Readings below 0.25 V (205 counts: open
//! wire, pulled down) or above 4.75 V (3890 counts: short to supply) are
//! invalid.
//!
//! The oil temperature transmitter ([`OilSensorCalibration`]) is read on
//! the same ADC: the reference one is a 0.5–4.5 V transmitter over
//! −25 … 125 °C (the range of the hydraulic temperature transmitters
//! made for tank and return lines), so 410 counts = −25 °C and 3686 counts
//! = 125 °C, 4.58 hundredths of a degree per count, with the same
//! open-wire and short bounds.

use crate::fixed::{saturate_i32, Celsius, Pascal};
use crate::JOINT_COUNT;

/// `delta` counts with `frac_bits` fractional bits times `factor_q16`
/// (units per count × 2¹⁶), rounded to nearest and saturated to i32: every
/// count conversion of the transducers, one multiply and one shift. Every
/// caller keeps the product below 2⁶¹, so nothing wraps: the pressures'
/// |delta| < 2^(13 + frac_bits) with frac_bits 0, 8 or 15 (the
/// force-equivalent ΔP's Q15 counts: below 2²⁸) and a factor below 2³²;
/// the oil's |delta| < 2³² (Q16 counts) with a factor of at most 2²⁴.
pub(crate) fn scale_counts(delta: i64, factor_q16: u32, frac_bits: u32) -> i32 {
    let shift = frac_bits.saturating_add(16);
    let half = 1i64.wrapping_shl(shift.saturating_sub(1));
    saturate_i32(
        delta
            .wrapping_mul(i64::from(factor_q16))
            .wrapping_add(half)
            .wrapping_shr(shift),
    )
}

/// Pressure channels: two chambers per actuator.
pub const PRESSURE_CHANNELS: usize = 2 * JOINT_COUNT;

/// Fractional bits of an area ratio κ = A_B/A_A (a table's, per actuator).
pub const AREA_RATIO_BITS: u32 = 15;

/// The area ratio 1 (2¹⁵): equal areas (the slew's rotary motor), or the
/// paper's ΔP = P_A − P_B for any actuator.
pub const AREA_RATIO_ONE: u16 = 1 << AREA_RATIO_BITS;

/// κ = 1 on every actuator: the paper's ΔP = P_A − P_B (eq. 18).
pub const PLAIN_DP: [u16; JOINT_COUNT] = [AREA_RATIO_ONE; JOINT_COUNT];

/// One tick's raw ADC counts of every chamber sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensorReadings {
    /// Counts per channel (layout in the module doc).
    pub counts: [u16; PRESSURE_CHANNELS],
    /// Counts of the oil temperature transmitter (read only by a table
    /// of several oil points: FORMAT.md "Oil points").
    pub oil_counts: u16,
}

/// How the oil temperature transmitter's counts map to temperature, and
/// which counts are plausible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OilSensorCalibration {
    /// Counts at 0 °C.
    pub zero_counts: u16,
    /// Hundredths of a degree per count, ×2¹⁶.
    pub centi_per_count_q16: u32,
    /// Lowest valid reading (below: open wire).
    pub valid_min_counts: u16,
    /// Highest valid reading (above: short).
    pub valid_max_counts: u16,
}

impl OilSensorCalibration {
    /// The reference 0.5–4.5 V, −25 … 125 °C transmitter on the pressure
    /// sensors' 12-bit ADC (5 V full scale at the transmitter).
    pub const REFERENCE: OilSensorCalibration = OilSensorCalibration {
        // 410 counts at −25 °C, 15000/3276 hundredths of a degree per
        // count: 0 °C is 410 + 2500·3276/15000 = 956.0 counts
        zero_counts: 956,
        // 15000 / (3686 − 410) × 65536
        centi_per_count_q16: 300_073,
        valid_min_counts: 205,
        valid_max_counts: 3890,
    };

    /// Whether `counts` is a plausible reading.
    pub fn is_valid(&self, counts: u16) -> bool {
        (self.valid_min_counts..=self.valid_max_counts).contains(&counts)
    }

    /// The temperature of a reading (no validity check), rounded to
    /// nearest; `counts_q16` is counts × 2¹⁶ (an average's fraction
    /// kept).
    pub fn to_celsius_q16(&self, counts_q16: i64) -> Celsius {
        // |counts·2^16 − zero·2^16| < 2^32 and the factor ≤ 2^24 (the
        // parser's bound, 2.56 °C per count): below 2^56, no wrap
        let offset = counts_q16.wrapping_sub(i64::from(self.zero_counts).wrapping_shl(16));
        Celsius(scale_counts(offset, self.centi_per_count_q16, 16))
    }

    /// Counts of a temperature (tools and tests), rounded to nearest and
    /// saturated to u16.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_counts(&self, celsius: f64) -> u16 {
        let counts = f64::from(self.zero_counts)
            + celsius * 100.0 * 65536.0 / f64::from(self.centi_per_count_q16);
        u16::try_from(crate::fixed::round_f64(counts).clamp(0, i64::from(u16::MAX))).unwrap_or(0)
    }
}

/// How counts map to pascal, and which counts are plausible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensorCalibration {
    /// Counts at 0 Pa.
    pub zero_counts: u16,
    /// Pa per count, ×2¹⁶.
    pub pa_per_count_q16: u32,
    /// Lowest valid reading (below: open wire).
    pub valid_min_counts: u16,
    /// Highest valid reading (above: short).
    pub valid_max_counts: u16,
}

impl SensorCalibration {
    /// The reference 0.5–4.5 V, 0–25 MPa sensor on a 12-bit ADC with 5 V
    /// full scale at the transducer.
    pub const REFERENCE: SensorCalibration = SensorCalibration {
        zero_counts: 410,
        // 25e6 Pa / (3686 − 410) counts × 65536
        pa_per_count_q16: 500_122_100,
        valid_min_counts: 205,
        valid_max_counts: 3890,
    };

    /// Pascal of a reading (no validity check), rounded to nearest.
    pub fn to_pascal(&self, counts: u16) -> Pascal {
        let offset = i64::from(counts).wrapping_sub(i64::from(self.zero_counts));
        Pascal(scale_counts(offset, self.pa_per_count_q16, 0))
    }

    /// Counts of a pressure (tools and tests): the inverse of
    /// [`Self::to_pascal`], rounded to nearest and saturated to u16.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_counts(&self, pascal: f64) -> u16 {
        let counts =
            f64::from(self.zero_counts) + pascal * 65536.0 / f64::from(self.pa_per_count_q16);
        u16::try_from(crate::fixed::round_f64(counts).clamp(0, i64::from(u16::MAX))).unwrap_or(0)
    }

    /// The first channel outside the valid range, with its reading.
    pub fn first_invalid(&self, readings: &SensorReadings) -> Option<(u8, u16)> {
        readings
            .counts
            .iter()
            .zip(0u8..)
            .find(|(c, _)| **c < self.valid_min_counts || **c > self.valid_max_counts)
            .map(|(c, ch)| (ch, *c))
    }

    /// The force-equivalent ΔP = P_A − κ·P_B of every actuator, κ its area
    /// ratio `area_ratio_q15` (Q15, 1 … 2¹⁵; [`PLAIN_DP`]: the paper's
    /// P_A − P_B, eq. 18), from the counts: ((c_A − z)·2¹⁵ − κ·(c_B − z))
    /// × (Pa per count × 2¹⁶) / 2³¹ rounded to nearest, saturated to i32
    /// (|Q15 counts| < 2²⁸ and a factor below 2³²: below 2⁶⁰). With κ = 1
    /// the zero offset cancels, (c_A − c_B)·(Pa per count) in one rounding,
    /// within 1 Pa of the difference of the two rounded pressures.
    pub fn differential_pressures(
        &self,
        readings: &SensorReadings,
        area_ratio_q15: &[u16; JOINT_COUNT],
    ) -> [Pascal; JOINT_COUNT] {
        let mut dp = [Pascal(0); JOINT_COUNT];
        let zero = i64::from(self.zero_counts);
        for ((out, pair), kappa) in dp
            .iter_mut()
            .zip(readings.counts.chunks_exact(2))
            .zip(area_ratio_q15)
        {
            if let [a, b] = pair {
                let a = i64::from(*a).wrapping_sub(zero);
                let b = i64::from(*b).wrapping_sub(zero);
                let q15 = a
                    .wrapping_shl(AREA_RATIO_BITS)
                    .wrapping_sub(i64::from(*kappa).wrapping_mul(b));
                *out = Pascal(scale_counts(q15, self.pa_per_count_q16, AREA_RATIO_BITS));
            }
        }
        dp
    }
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]
mod tests {
    use super::*;

    #[test]
    fn reference_sensor_end_points() {
        let c = SensorCalibration::REFERENCE;
        assert_eq!(c.to_pascal(410), Pascal(0));
        // 4.5 V: 25 MPa within one count's rounding of the Q16 factor
        assert!(
            (c.to_pascal(3686).0 - 25_000_000).abs() <= 1,
            "{:?}",
            c.to_pascal(3686)
        );
        assert!(c.to_pascal(300).0 < 0);
    }

    #[cfg(feature = "f64")]
    #[test]
    fn reference_sensor_counts_of_pressure() {
        let c = SensorCalibration::REFERENCE;
        assert_eq!(c.to_counts(0.0), 410);
        assert_eq!(c.to_counts(25e6), 3686);
    }

    #[test]
    fn reference_oil_transmitter_end_points() {
        let c = OilSensorCalibration::REFERENCE;
        let at = |counts: i64| c.to_celsius_q16(counts << 16).raw();
        // 0.5 V is −25 °C and 4.5 V 125 °C, within a hundredth
        assert!((at(410) + 2500).abs() <= 1, "{}", at(410));
        assert!((at(3686) - 12500).abs() <= 1, "{}", at(3686));
        assert_eq!(at(956), 0);
        assert!(c.is_valid(410) && !c.is_valid(204) && !c.is_valid(3891));
    }

    #[cfg(feature = "f64")]
    #[test]
    fn reference_oil_transmitter_counts_of_temperature() {
        let c = OilSensorCalibration::REFERENCE;
        assert_eq!(c.to_counts(-25.0), 410);
        assert_eq!(c.to_counts(125.0), 3686);
    }

    #[test]
    fn open_wire_and_short_are_detected() {
        let c = SensorCalibration::REFERENCE;
        let mut r = SensorReadings {
            counts: [1000; 8],
            oil_counts: 0,
        };
        assert_eq!(c.first_invalid(&r), None);
        r.counts[5] = 12;
        assert_eq!(c.first_invalid(&r), Some((5, 12)));
        r.counts[5] = 1000;
        r.counts[7] = 4095;
        assert_eq!(c.first_invalid(&r), Some((7, 4095)));
    }

    #[test]
    fn differential_pressure_is_a_minus_b() {
        let c = SensorCalibration::REFERENCE;
        let mut r = SensorReadings {
            counts: [410; 8],
            oil_counts: 0,
        };
        r.counts[2] = 1720; // actuator 1, chamber A
        r.counts[3] = 1065; // actuator 1, chamber B
        let dp = c.differential_pressures(&r, &PLAIN_DP);
        // 655 counts × 7631.2576 Pa = 4 998 473.7 Pa, and within 1 Pa of the
        // difference of the two pressures
        assert_eq!(dp[1].0, 4_998_474);
        assert!((dp[1].0 - (c.to_pascal(1720).0 - c.to_pascal(1065).0)).abs() <= 1);
        assert_eq!(dp[0], Pascal(0));
        // B above A: negative, rounded to nearest
        r.counts[6] = 500;
        r.counts[7] = 501;
        assert_eq!(c.differential_pressures(&r, &PLAIN_DP)[3], Pascal(-7631));
    }

    /// The force-equivalent ΔP at κ = 0.6 (19 661 / 2¹⁵): actuator 1 at
    /// 10 MPa in A and 5 MPa in B reads 10 − 0.6·5 = 7 MPa, as the same
    /// force held at A 8 MPa, B 1.667 MPa does (to within a count's
    /// rounding, 7.6 kPa, of each pressure), where the paper's ΔP reads
    /// 5 and 6.33 MPa.
    #[test]
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    fn the_force_equivalent_dp_does_not_see_the_chambers_level() {
        let c = SensorCalibration::REFERENCE;
        let counts = |p: f64| (410.0 + p / 7631.2576).round() as u16;
        let kappa = [AREA_RATIO_ONE, 19_661, AREA_RATIO_ONE, AREA_RATIO_ONE];
        let read = |pa: f64, pb: f64| {
            let mut r = SensorReadings {
                counts: [410; 8],
                oil_counts: 0,
            };
            r.counts[2] = counts(pa);
            r.counts[3] = counts(pb);
            (
                c.differential_pressures(&r, &kappa)[1].0,
                c.differential_pressures(&r, &PLAIN_DP)[1].0,
            )
        };
        let (high, plain_high) = read(10e6, 5e6);
        let (low, plain_low) = read(8e6, 5e6 / 3.0);
        assert!((high - 7_000_000).abs() < 8_000, "{high}");
        assert!((low - 7_000_000).abs() < 8_000, "{low}");
        assert!((plain_high - 5_000_000).abs() < 8_000, "{plain_high}");
        assert!((plain_low - 6_333_333).abs() < 8_000, "{plain_low}");
        // the vented sensors read 0 at any κ
        let mut vented = SensorReadings {
            counts: [410; 8],
            oil_counts: 0,
        };
        vented.counts[3] = 410;
        assert_eq!(c.differential_pressures(&vented, &kappa)[1], Pascal(0));
    }
}
