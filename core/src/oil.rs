//! Oil points: the nominal ΔP of a table at several oil temperatures, and
//! the temperature the controller reads at rest before it starts
//! (FORMAT.md, "Oil points").
//!
//! Oil warms from a cold start to 60–70 °C over a working day. Its
//! viscosity falls tenfold, and with it the cylinders' viscous friction
//! and the valves' leakage, so the ΔP the actuators need to follow the
//! plan changes while the motion itself hardly does: a pressure map fitted
//! at one temperature reads the difference as a pose error. A table of
//! K_T ≥ 2 oil points T₀ < … < T_{K_T−1} therefore stores, for each, the
//! offset of the nominal filtered ΔP at that temperature from the rows it
//! was recorded with (zero at the recording's own temperature). While the
//! crane is armed at rest the controller averages the oil temperature
//! transmitter ([`crate::sensor::OilSensorCalibration`]); at start it
//! refuses an invalid reading (`Fault::OilSensorOutOfRange`) or a
//! temperature outside the table's accepted range
//! (`Fault::OilTemperatureOutOfRange`), and otherwise freezes the
//! temperature and adds the offset rows blended between the two oil points
//! around it ([`crate::load::Blend`]) to every nominal-ΔP row it reads.
//! Oil warms by a few kelvin an hour, so a motion of a minute runs at the
//! temperature it started at, and a transmitter that fails while running
//! cannot change the run. A table of one oil point does not read the
//! transmitter.

use crate::fixed::{Celsius, JointPos};
use crate::load::{blend_among, used, Blend};
use crate::sensor::OilSensorCalibration;

/// Most oil points a table holds.
pub const MAX_OIL_POINTS: usize = 5;

/// Joints an oil drift row holds: q2, q3 and q4 (the slew is never
/// estimated, so no drift of it is of use).
pub const OIL_DRIFT_JOINTS: usize = 3;

/// Largest drift a table stores [Q16 rad or m]: an i16's, 0.49998 rad or
/// m. The drifts measured are millimetres and milliradians (the lab
/// crane's: the telescope 8–11 mm and the booms 1–6 mrad over 20–70 °C);
/// a drift near this bound is a motion the deviation rules (limits of
/// 0.03–0.05) would stop long before.
pub const MAX_OIL_DRIFT: JointPos = JointPos(i16::MAX as i32);

/// Rest readings the oil average weighs equally before it becomes a
/// moving average (1/256 per tick: a 2.6 s time constant at 10 ms, so a
/// single wild reading moves it by 1/256 of its error).
pub const OIL_AVERAGE_MAX: u32 = 256;

/// What a table says about the oil temperatures it serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OilModel {
    /// Oil points in use (1 … `MAX_OIL_POINTS`).
    pub count: u8,
    /// Temperature of each oil point, increasing (unused entries 0).
    pub points: [Celsius; MAX_OIL_POINTS],
    /// Temperatures a start is accepted at: [low, high].
    pub range: (Celsius, Celsius),
    /// The oil temperature transmitter.
    pub sensor: OilSensorCalibration,
    /// Load anchors of the offsets (1 … the table's load points): the
    /// load points k·(K − 1)/(A − 1), k = 0 … A − 1.
    pub load_anchors: u8,
    /// Nominal rows per offset row (≥ 1).
    pub row_stride: u8,
}

impl OilModel {
    /// Whether the table reads the oil temperature (two or more points).
    pub fn reads_temperature(&self) -> bool {
        self.count >= 2
    }

    /// Whether a start at temperature `t` is accepted.
    pub fn accepts(&self, t: Celsius) -> bool {
        t >= self.range.0 && t <= self.range.1
    }

    /// The oil points around `t` and the weight of the upper one.
    pub fn blend(&self, t: Celsius) -> Blend {
        blend_among(used(&self.points, self.count).map(Celsius::raw), t.raw())
    }

    /// The load anchors around the tip mass that `load` places among the
    /// table's `load_points` load points, and the weight of the upper
    /// anchor: the position lower + weight in load points, over the
    /// anchors' spacing (K − 1)/(A − 1) load points (one 32-bit division
    /// each). One anchor: the default (anchor 0).
    pub fn anchor_blend(&self, load: Blend, load_points: u8) -> Blend {
        let anchors = u32::from(self.load_anchors);
        if anchors < 2 {
            return Blend::default();
        }
        let spacing = u32::from(load_points.saturating_sub(1))
            .checked_div(anchors.saturating_sub(1))
            .unwrap_or(1)
            .max(1);
        // lower ≤ 8, weight < 2^16: the position is below 2^20
        let weight = u32::try_from(load.weight_q16.clamp(0, 0xffff)).unwrap_or(0);
        let position = u32::from(load.lower).wrapping_shl(16).wrapping_add(weight);
        let span = spacing.wrapping_shl(16);
        let lower = position.checked_div(span).unwrap_or(0);
        let within = position.wrapping_sub(lower.wrapping_mul(span));
        Blend {
            lower: u8::try_from(lower.min(anchors.saturating_sub(1))).unwrap_or(0),
            weight_q16: i32::try_from(within.checked_div(spacing).unwrap_or(0)).unwrap_or(0),
        }
    }
}

/// The running average of the transmitter's counts at rest, Q16 counts:
/// the n-th reading weighs 1/n up to [`OIL_AVERAGE_MAX`], then 1/256.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OilAverage {
    counts_q16: i64,
    n: u32,
}

impl OilAverage {
    /// Feeds one valid reading.
    pub fn update(&mut self, counts: u16) {
        self.n = self.n.saturating_add(1).min(OIL_AVERAGE_MAX);
        // |counts·2^16 − avg| < 2^32: the step and the sum stay below 2^33
        let x = i64::from(counts).wrapping_shl(16);
        let step = x
            .wrapping_sub(self.counts_q16)
            .checked_div(i64::from(self.n))
            .unwrap_or(0);
        self.counts_q16 = self.counts_q16.wrapping_add(step);
    }

    /// Forgets every reading (a reading was invalid: the average starts
    /// again from the next valid one).
    pub fn reset(&mut self) {
        *self = OilAverage::default();
    }

    /// Readings averaged (at most [`OIL_AVERAGE_MAX`]).
    pub fn count(&self) -> u32 {
        self.n
    }

    /// The average, Q16 counts.
    pub fn counts_q16(&self) -> i64 {
        self.counts_q16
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

    fn c(v: i32) -> Celsius {
        Celsius::from_raw(v * 100)
    }

    fn model() -> OilModel {
        OilModel {
            count: 3,
            points: [c(20), c(40), c(70), c(0), c(0)],
            range: (c(15), c(75)),
            sensor: OilSensorCalibration::REFERENCE,
            load_anchors: 3,
            row_stride: 2,
        }
    }

    #[test]
    fn the_blend_finds_the_points_around_a_temperature() {
        let m = model();
        for (t, lower, weight_q16) in [
            (10, 0, 0),
            (20, 0, 0),
            (30, 0, 32768),
            (40, 1, 0),
            (55, 1, 32768),
            (70, 2, 0),
            (90, 2, 0),
        ] {
            assert_eq!(m.blend(c(t)), Blend { lower, weight_q16 }, "{t} °C");
        }
        assert!(m.reads_temperature());
        assert!(!OilModel { count: 1, ..m }.reads_temperature());
        assert_eq!(OilModel { count: 1, ..m }.blend(c(60)), Blend::default());
    }

    #[test]
    fn the_anchor_blend_places_a_load_among_the_anchors() {
        // 9 load points, anchors at points 0, 4 and 8
        let m = model();
        let load = |lower: u8, weight_q16: i32| Blend { lower, weight_q16 };
        for (at, lower, weight_q16) in [
            (load(0, 0), 0, 0),
            // two load points up: halfway to anchor 1
            (load(2, 0), 0, 32768),
            // a quarter past point 5: (1 + 1/4) / 4 past anchor 1
            (load(5, 16384), 1, 20480),
            (load(4, 0), 1, 0),
            // the last point (blend_among's end: lower 8, weight 0)
            (load(8, 0), 2, 0),
            (load(7, 65535), 1, 65535),
        ] {
            assert_eq!(m.anchor_blend(at, 9), Blend { lower, weight_q16 }, "{at:?}");
        }
        let one = OilModel {
            load_anchors: 1,
            ..m
        };
        assert_eq!(one.anchor_blend(load(5, 100), 9), Blend::default());
    }

    #[test]
    fn the_range_is_inclusive() {
        let m = model();
        assert!(m.accepts(c(15)) && m.accepts(c(75)) && m.accepts(c(40)));
        assert!(!m.accepts(Celsius::from_raw(1499)) && !m.accepts(Celsius::from_raw(7501)));
    }

    #[test]
    fn the_average_weighs_readings_equally_then_moves() {
        let mut a = OilAverage::default();
        for k in [1000u16, 1002, 1004, 1006] {
            a.update(k);
        }
        // the mean of the four, exactly (1003 counts)
        assert_eq!(a.counts_q16(), 1003 << 16);
        for _ in 0..1000 {
            a.update(2000);
        }
        // a moving average of 1/256 converges within a count
        assert!((a.counts_q16() - (2000 << 16)).abs() < 1 << 16);
        assert_eq!(a.count(), OIL_AVERAGE_MAX);
        // one wild reading moves it by 1/256 of its error
        let before = a.counts_q16();
        a.update(3890);
        assert!((a.counts_q16() - before) >> 16 <= (3890 - 2000) / 256 + 1);
        a.reset();
        assert_eq!(a, OilAverage::default());
    }
}
