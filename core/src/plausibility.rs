//! Sensor plausibility beyond the range check: a stuck (frozen) pressure
//! channel, and a reading that jumps further in one tick than a chamber
//! pressure does (the rate-of-change limit).
//!
//! An open wire or a short reads outside the valid range and is caught on
//! the tick ([`crate::Fault::SensorOutOfRange`]). A transducer or ADC
//! channel that freezes at a plausible value is not: the estimate then
//! drifts away only as fast as the motion changes the other readings
//! (1.9–3.0 s in the demo's stuck-transducer scenario). This detector
//! watches each channel while running: a channel that has read the very
//! same count for [`WINDOW_TICKS`] ticks, while the table's nominal ΔP of
//! its actuator changed by at least [`MIN_NOMINAL_CHANGE_PA`] over that
//! time, is stuck (a frozen ADC channel or transducer output). A live
//! transducer never holds one count that long: with the reference
//! transducer's 20 kPa ≈ 2.6 counts RMS of noise a reading repeats the last
//! one with odds of about 0.15, so 19 repeats in a row have odds of about
//! 2·10⁻¹⁶. A transducer that flickers by one count while stuck is not
//! caught by this rule (it needs a band, which costs twice the
//! instructions per tick for the same false-alarm odds). Detection takes
//! [`WINDOW_TICKS`] (0.2 s at the product's 10 ms period) once the motion
//! has changed the actuator's nominal ΔP by 20 kPa.
//!
//! **An actuator the motion holds still** (the slew in most of the
//! library's motions): its chamber pressures hold too, so only the
//! transducer's noise moves the reading. A channel that holds one count for
//! the firmware's
//! [`SafetyLimits::max_frozen_ticks`](crate::SafetyLimits) (40 ticks,
//! 0.4 s) is stuck whatever the nominal does: a live reference transducer
//! repeats its last count 39 times in a row with odds of about
//! 0.15³⁹ ≈ 10⁻³². This needs transducer noise of at least about one count
//! RMS: the reference transducer's 20 kPa is 2.6 counts.
//!
//! **Rate of change.** A reading that differs from the previous running
//! tick's by more than the firmware's
//! [`SafetyLimits::max_reading_step`](crate::SafetyLimits) (2.5 MPa,
//! converted once to counts with the table's sensor scale,
//! [`StuckDetector::with_max_step`]) is not a chamber
//! pressure: an in-range spike (interference, a loose connector, an ADC
//! glitch) or a transducer failing. The same loop does it: the reading a
//! window holds is always the previous one.

use crate::fixed::Pascal;
use crate::sensor::SensorCalibration;
use crate::{JOINT_COUNT, PRESSURE_CHANNELS};

/// Running ticks per window: 20 (0.2 s at 10 ms).
pub const WINDOW_TICKS: u16 = 20;

/// Smallest change of the nominal ΔP of the channel's actuator over the
/// window for the motion to "say it must change" \[Pa\]: 20 kPa, the
/// transducer's noise. The repeats do most of the work; this keeps a
/// noise-free transducer on an actuator the motion holds still from being
/// judged. 50 kPa missed the 0.5 s target on
/// the telescope late in the parabola (0.68 s: its nominal ΔP changes
/// slowly there).
pub const MIN_NOMINAL_CHANGE_PA: i32 = 20_000;

/// One channel's window: the reading it has held, for how many running
/// ticks, and the table's nominal row when it started holding it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Window {
    held: u16,
    ticks: u16,
    start_row: u32,
}

/// The windows of every channel, and the rate-of-change limit in counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StuckDetector {
    windows: [Window; PRESSURE_CHANNELS],
    max_step_counts: u16,
    /// Ticks after which a held reading is stuck whatever the nominal does.
    max_frozen_ticks: u16,
    /// The limit of this tick: none on a run's first (no previous reading).
    step_limit: u16,
}

/// What one running tick's readings show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Update {
    /// Bit c set: channel c has held its reading for at least
    /// [`WINDOW_TICKS`] ([`StuckDetector::judge`] decides).
    pub stuck_candidates: u8,
    /// Bit c set: channel c's reading moved by more than the rate limit
    /// since the previous tick.
    pub jumped: u8,
}

impl Default for StuckDetector {
    fn default() -> Self {
        StuckDetector::new()
    }
}

impl StuckDetector {
    /// A detector with every channel's window empty, no rate limit and no
    /// frozen-reading limit (a channel is judged only while its actuator's
    /// nominal ΔP changes).
    pub const fn new() -> StuckDetector {
        StuckDetector::with_limits(u16::MAX, u16::MAX)
    }

    /// A detector whose rate limit is `max_step` in the counts of `sensor`
    /// (rounded down, at least one count), and that judges a channel stuck
    /// once it has held one count for `max_frozen_ticks` running ticks
    /// whatever the nominal does.
    pub fn with_max_step(
        sensor: &SensorCalibration,
        max_step: Pascal,
        max_frozen_ticks: u16,
    ) -> StuckDetector {
        // counts = Pa·2^16 / (Pa per count·2^16); a scale of 0 is refused by
        // the parser, and a scale so fine that the limit exceeds u16 counts
        // leaves no limit
        let counts = (i64::from(max_step.0.max(0)) << 16)
            .checked_div(i64::from(sensor.pa_per_count_q16))
            .unwrap_or(i64::MAX);
        StuckDetector::with_limits(
            u16::try_from(counts.max(1)).unwrap_or(u16::MAX),
            max_frozen_ticks,
        )
    }

    const fn with_limits(max_step_counts: u16, max_frozen_ticks: u16) -> StuckDetector {
        const EMPTY: Window = Window {
            held: 0,
            ticks: 0,
            start_row: 0,
        };
        StuckDetector {
            windows: [EMPTY; PRESSURE_CHANNELS],
            max_step_counts,
            max_frozen_ticks,
            step_limit: u16::MAX,
        }
    }

    /// The same detector with every window emptied (a new run).
    pub fn restarted(&self) -> StuckDetector {
        StuckDetector::with_limits(self.max_step_counts, self.max_frozen_ticks)
    }

    /// One running tick with the raw `counts` of every channel at nominal
    /// row `row`: the stuck candidates (a channel that has held its reading
    /// for at least [`WINDOW_TICKS`]; [`Self::judge`] decides with the
    /// table's nominal ΔP) and the channels that jumped by more than the
    /// rate limit. A channel whose reading differs from the one it held
    /// is alive: its window restarts here. Cheap on purpose (a compare and a
    /// store or an increment per channel, the rate check only for a changed
    /// reading): the nominal ΔP is only read for candidates.
    pub fn update(&mut self, counts: &[u16; PRESSURE_CHANNELS], row: u32) -> Update {
        let (mut candidates, mut jumped) = (0u8, 0u8);
        let limit = self.step_limit;
        for ((w, c), channel) in self.windows.iter_mut().zip(counts).zip(0u8..) {
            if w.ticks == 0 || w.held != *c {
                if w.held.abs_diff(*c) > limit {
                    jumped |= 1u8.checked_shl(u32::from(channel)).unwrap_or(0);
                }
                *w = Window {
                    held: *c,
                    ticks: 1,
                    start_row: row,
                };
            } else {
                w.ticks = w.ticks.saturating_add(1);
                if w.ticks >= WINDOW_TICKS {
                    candidates |= 1u8.checked_shl(u32::from(channel)).unwrap_or(0);
                }
            }
        }
        self.step_limit = self.max_step_counts;
        Update {
            stuck_candidates: candidates,
            jumped,
        }
    }

    /// The first candidate channel (a bit of `candidates`) that has held
    /// its reading for the detector's `max_frozen_ticks`, or whose actuator's nominal
    /// ΔP, `nominal_dp(row)`, changed by at least [`MIN_NOMINAL_CHANGE_PA`]
    /// between its window's start and `row`: the stuck channel.
    pub fn judge(
        &self,
        candidates: u8,
        row: u32,
        nominal_dp: impl Fn(u32) -> [Pascal; JOINT_COUNT],
    ) -> Option<u8> {
        let now = nominal_dp(row);
        self.windows
            .iter()
            .zip(0u8..)
            .filter(|(_, channel)| {
                candidates & 1u8.checked_shl(u32::from(*channel)).unwrap_or(0) != 0
            })
            .find_map(|(w, channel)| {
                if w.ticks >= self.max_frozen_ticks {
                    return Some(channel);
                }
                let actuator = usize::from(channel >> 1);
                let then = nominal_dp(w.start_row);
                let change = now
                    .get(actuator)
                    .zip(then.get(actuator))
                    .map_or(0, |(a, b)| a.0.abs_diff(b.0));
                (change >= MIN_NOMINAL_CHANGE_PA.unsigned_abs()).then_some(channel)
            })
    }
}

#[cfg(test)]
#[allow(clippy::arithmetic_side_effects)]
mod tests {
    use super::*;

    const STILL: [u16; PRESSURE_CHANNELS] = [1000; PRESSURE_CHANNELS];

    /// The inner boom's nominal ΔP ramps by 10 kPa per row; the others hold.
    fn nominal(row: u32) -> [Pascal; JOINT_COUNT] {
        [
            Pascal(0),
            Pascal(10_000 * row.cast_signed()),
            Pascal(0),
            Pascal(0),
        ]
    }

    /// Every channel frozen, one nominal row per tick: every channel is a
    /// candidate from the tick its window reaches WINDOW_TICKS, not before;
    /// channel 2 (the inner boom's chamber A, the first of its two) is the
    /// stuck one, the other actuators' channels are not (their nominal does
    /// not move).
    #[test]
    fn a_frozen_channel_of_a_moving_actuator_is_stuck_after_one_window() {
        let mut d = StuckDetector::new();
        for row in 0..u32::from(WINDOW_TICKS) - 1 {
            assert_eq!(d.update(&STILL, row).stuck_candidates, 0, "row {row}");
        }
        let candidates = d.update(&STILL, 19).stuck_candidates;
        assert_eq!(candidates, 0xff);
        // 19 rows of 10 kPa: 190 kPa ≥ 20 kPa
        assert_eq!(d.judge(candidates, 19, nominal), Some(2));
        // only the slew's and the outer boom's: their nominal holds
        assert_eq!(d.judge(0b0011_0011, 19, nominal), None);
    }

    /// A channel of an actuator the motion holds still is stuck once it
    /// has held one count for the frozen-reading limit (40 ticks here, and
    /// not a tick before), whatever its nominal does; a live one (±2
    /// counts) never is.
    #[test]
    fn a_frozen_channel_of_a_still_actuator_is_stuck_after_the_long_window() {
        let mut d =
            StuckDetector::with_max_step(&SensorCalibration::REFERENCE, Pascal(i32::MAX), 40);
        let still_nominal = |_: u32| [Pascal(0); JOINT_COUNT];
        for row in 0..39 {
            let mut counts = STILL;
            counts[1] = if row % 2 == 0 { 998 } else { 1002 };
            let candidates = d.update(&counts, row).stuck_candidates;
            assert_eq!(d.judge(candidates, row, still_nominal), None, "row {row}");
        }
        let mut counts = STILL;
        counts[1] = 1002;
        let candidates = d.update(&counts, 39).stuck_candidates;
        assert_eq!(candidates & 0b10, 0, "the live channel");
        assert_eq!(d.judge(candidates, 39, still_nominal), Some(0));
    }

    /// A live channel (noise of ±2 counts) is never a candidate, however
    /// long it runs; a frozen one whose actuator's nominal changes by less
    /// than 20 kPa is not judged stuck (no frozen-reading limit).
    #[test]
    fn live_channels_and_still_motions_are_not_stuck() {
        let mut d = StuckDetector::new();
        for row in 0..1000u32 {
            let mut counts = STILL;
            counts[2] = if row % 2 == 0 { 998 } else { 1002 };
            counts[3] = counts[2];
            let candidates = d.update(&counts, row).stuck_candidates;
            assert_eq!(candidates & 0b1100, 0, "row {row}");
            let small = |_: u32| [Pascal(0), Pascal(0), Pascal(19_999), Pascal(0)];
            assert_eq!(d.judge(candidates & 0b0011_0000, row, small), None);
        }
    }

    /// The reference transducer (7631.26 Pa per count): 2.5 MPa is 327.6
    /// counts, so a step of 327 counts passes and 328 is a jump, up or
    /// down, on the channel that made it; the first tick of a run has no
    /// previous reading to compare with.
    #[test]
    fn a_reading_that_jumps_further_than_a_chamber_pressure_is_caught() {
        let mut d = StuckDetector::with_max_step(
            &SensorCalibration::REFERENCE,
            Pascal(2_500_000),
            u16::MAX,
        );
        let mut counts = STILL;
        counts[5] = 3000;
        assert_eq!(d.update(&counts, 0).jumped, 0, "first tick");
        assert_eq!(d.update(&STILL, 1).jumped, 1 << 5);
        let mut up = STILL;
        up[3] = 1000 + 327;
        assert_eq!(d.update(&up, 2).jumped, 0);
        assert_eq!(d.update(&STILL, 3).jumped, 0);
        let mut down = STILL;
        down[6] = 1000 - 328;
        down[1] = 4000;
        assert_eq!(d.update(&down, 4).jumped, 1 << 6 | 1 << 1);
        // the restarted detector keeps its limit and forgets the readings
        let mut r = d.restarted();
        assert_eq!(r.update(&counts, 0).jumped, 0);
        assert_eq!(r.update(&STILL, 1).jumped, 1 << 5);
        // no limit: nothing is a jump
        let mut n = StuckDetector::new();
        n.update(&counts, 0);
        assert_eq!(n.update(&STILL, 1).jumped, 0);
    }
}
