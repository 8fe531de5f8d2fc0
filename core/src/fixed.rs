//! The named fixed-point types of the controller, with their scales and
//! ranges. The tick path uses only their integer arithmetic; the `f64`
//! conversions (feature `f64`) exist for tools, logs and tests.

/// Rounds to the nearest integer, halves away from zero, saturating; NaN
/// gives 0. For the tool-side `f64` conversions only (not in the tick path).
#[cfg(feature = "f64")]
#[allow(clippy::float_arithmetic, clippy::cast_possible_truncation)]
pub fn round_f64(x: f64) -> i64 {
    if x.is_nan() {
        0
    } else if x >= 0.0 {
        (x + 0.5) as i64
    } else {
        (x - 0.5) as i64
    }
}

/// Normalized valve spool command, −1 … +1, as Q15 with a symmetric range:
/// `raw / 32767`, raw ∈ [−32767, 32767]. 0 is neutral (spool centred).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ValveCommand(i16);

impl ValveCommand {
    /// Raw value of a full opening, +1.0.
    pub const FULL_SCALE: i16 = 32767;
    /// Spool centred: no flow.
    pub const NEUTRAL: ValveCommand = ValveCommand(0);

    /// From a raw value, saturated to ±[`Self::FULL_SCALE`].
    pub const fn from_raw(raw: i16) -> ValveCommand {
        if raw < -Self::FULL_SCALE {
            ValveCommand(-Self::FULL_SCALE)
        } else {
            ValveCommand(raw)
        }
    }

    /// The raw Q15 value.
    pub const fn raw(self) -> i16 {
        self.0
    }

    /// As a fraction of full opening (tools and tests).
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / f64::from(Self::FULL_SCALE)
    }

    /// From a fraction of full opening, rounded to nearest and saturated.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn from_f64(value: f64) -> ValveCommand {
        let full = i64::from(Self::FULL_SCALE);
        let raw = round_f64(value * f64::from(Self::FULL_SCALE)).clamp(full.saturating_neg(), full);
        ValveCommand(i16::try_from(raw).unwrap_or(0))
    }
}

/// A joint position (rad for q1..q3, m for q4) in Q15.16: `raw / 65536`,
/// resolution 15.3 µrad or 15.3 µm. Table values are limited to
/// ±[`JointPos::TABLE_LIMIT`] (±64 rad or m) so that the estimator's
/// intermediate products cannot overflow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointPos(pub(crate) i32);

impl JointPos {
    /// Fractional bits.
    pub const FRAC_BITS: u32 = 16;
    /// Largest magnitude a table may store (raw): 64 units.
    pub const TABLE_LIMIT: i32 = 64 << Self::FRAC_BITS;

    /// As rad or m.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / f64::from(1u32 << Self::FRAC_BITS)
    }

    /// From rad or m, rounded to nearest, saturated to the i32 range.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn from_f64(value: f64) -> JointPos {
        let raw = round_f64(value * f64::from(1u32 << Self::FRAC_BITS));
        JointPos(i32::try_from(raw.clamp(i64::from(i32::MIN), i64::from(i32::MAX))).unwrap_or(0))
    }

    /// From a raw Q15.16 value.
    pub const fn from_raw(raw: i32) -> JointPos {
        JointPos(raw)
    }

    /// The raw Q15.16 value.
    pub const fn raw(self) -> i32 {
        self.0
    }

    /// |self − other|, saturating.
    pub fn abs_diff(self, other: JointPos) -> u32 {
        self.0.abs_diff(other.0)
    }
}

/// A pressure or pressure difference in pascal (i32: ±2.1 GPa).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Pascal(pub(crate) i32);

impl Pascal {
    /// From pascal.
    pub const fn from_raw(pa: i32) -> Pascal {
        Pascal(pa)
    }

    /// In pascal.
    pub const fn raw(self) -> i32 {
        self.0
    }

    /// In MPa (logs and tests).
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_mpa(self) -> f64 {
        f64::from(self.0) * 1e-6
    }
}

/// A mass in kilograms as Q16.16 (raw = kg·2¹⁶; i32: ±32,768 kg): the tip
/// mass (grapple and load) of a table's load points and of the estimate
/// at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Kilograms(pub(crate) i32);

impl Kilograms {
    /// Fractional bits.
    pub const FRAC_BITS: u32 = 16;
    /// Largest mass a table may name: 1,000 kg (the plant files' payload
    /// range, a forestry crane's largest log bundle).
    pub const TABLE_LIMIT: i32 = 1000 << Self::FRAC_BITS;

    /// From the raw Q16.16 value.
    pub const fn from_raw(raw: i32) -> Kilograms {
        Kilograms(raw)
    }

    /// The raw Q16.16 value.
    pub const fn raw(self) -> i32 {
        self.0
    }

    /// In kilograms.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / f64::from(1u32 << Self::FRAC_BITS)
    }

    /// From kilograms, rounded to nearest, saturating.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn from_f64(value: f64) -> Kilograms {
        let raw = round_f64(value * f64::from(1u32 << Self::FRAC_BITS));
        Kilograms(i32::try_from(raw.clamp(i64::from(i32::MIN), i64::from(i32::MAX))).unwrap_or(0))
    }
}

/// `v` saturated to the i32 range (a product rounded back to a 32-bit
/// fixed-point value).
pub(crate) fn saturate_i32(v: i64) -> i32 {
    i32::try_from(v).unwrap_or(if v < 0 { i32::MIN } else { i32::MAX })
}

/// An oil temperature in hundredths of a degree Celsius (raw = °C·100;
/// i32): the oil points of a table and the temperature the controller
/// reads at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Celsius(pub(crate) i32);

impl Celsius {
    /// Raw units per degree.
    pub const SCALE: i32 = 100;
    /// Temperatures a table may name: −40 … 150 °C (a mineral oil's and
    /// the transmitters' range; beyond it no crane works), raw.
    pub const TABLE_LIMITS: (i32, i32) = (-40 * Self::SCALE, 150 * Self::SCALE);

    /// From the raw value (hundredths of a degree).
    pub const fn from_raw(raw: i32) -> Celsius {
        Celsius(raw)
    }

    /// The raw value (hundredths of a degree).
    pub const fn raw(self) -> i32 {
        self.0
    }

    /// In degrees Celsius.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / f64::from(Self::SCALE)
    }

    /// From degrees Celsius, rounded to nearest, saturating.
    #[cfg(feature = "f64")]
    #[allow(clippy::float_arithmetic)]
    pub fn from_f64(value: f64) -> Celsius {
        let raw = round_f64(value * f64::from(Self::SCALE));
        Celsius(i32::try_from(raw.clamp(i64::from(i32::MIN), i64::from(i32::MAX))).unwrap_or(0))
    }
}

#[cfg(all(test, feature = "f64"))]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn valve_scale_and_saturation() {
        assert_eq!(ValveCommand::from_f64(1.0).raw(), 32767);
        assert_eq!(ValveCommand::from_f64(-1.0).raw(), -32767);
        assert_eq!(ValveCommand::from_f64(2.0).raw(), 32767);
        assert_eq!(ValveCommand::from_f64(f64::NAN).raw(), 0);
        assert_eq!(ValveCommand::from_raw(i16::MIN).raw(), -32767);
        assert_eq!(ValveCommand::from_f64(0.5).to_f64(), 16384.0 / 32767.0);
    }

    #[test]
    fn joint_scale() {
        assert_eq!(JointPos::from_f64(1.0).0, 65536);
        assert_eq!(JointPos::from_f64(-0.5).to_f64(), -0.5);
        assert_eq!(JointPos::from_f64(1e12).0, i32::MAX);
        assert_eq!(JointPos(3).abs_diff(JointPos(-4)), 7);
    }
}
