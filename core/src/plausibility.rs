//! Sensor plausibility beyond the range check: a stuck (frozen) pressure
//! channel.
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
//! instructions per tick for the same false-alarm odds). A
//! channel of an actuator the motion does not move (the slew in the
//! library's motions) is never judged: a frozen reading there says nothing
//! the motion contradicts. Detection takes [`WINDOW_TICKS`] (0.2 s at the
//! product's 10 ms period) once the motion has changed the actuator's
//! nominal ΔP by 20 kPa.

use crate::fixed::Pascal;
use crate::{JOINT_COUNT, PRESSURE_CHANNELS};

/// Running ticks per window: 20 (0.2 s at 10 ms).
pub const WINDOW_TICKS: u16 = 20;

/// Smallest change of the nominal ΔP of the channel's actuator over the
/// window for the motion to "say it must change" [Pa]: 20 kPa, the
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

/// The windows of every channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StuckDetector {
    windows: [Window; PRESSURE_CHANNELS],
}

impl Default for StuckDetector {
    fn default() -> Self {
        StuckDetector::new()
    }
}

impl StuckDetector {
    /// A detector with every channel's window empty.
    pub const fn new() -> StuckDetector {
        const EMPTY: Window = Window {
            held: 0,
            ticks: 0,
            start_row: 0,
        };
        StuckDetector {
            windows: [EMPTY; PRESSURE_CHANNELS],
        }
    }

    /// One running tick with the raw `counts` of every channel at nominal
    /// row `row`; bit c of the result is set when channel c has held its
    /// reading for at least [`WINDOW_TICKS`] (a candidate: [`Self::judge`]
    /// decides with the table's nominal ΔP). A channel whose reading
    /// differs from the one it held is alive: its window restarts here.
    /// Cheap on purpose (a compare and a store or an increment per channel):
    /// the nominal ΔP is only read for candidates.
    pub fn update(&mut self, counts: &[u16; PRESSURE_CHANNELS], row: u32) -> u8 {
        let mut candidates = 0u8;
        for ((w, c), bit) in self.windows.iter_mut().zip(counts).zip(0u32..) {
            if w.ticks == 0 || w.held != *c {
                *w = Window {
                    held: *c,
                    ticks: 1,
                    start_row: row,
                };
            } else {
                w.ticks = w.ticks.saturating_add(1);
                if w.ticks >= WINDOW_TICKS {
                    candidates |= 1u8.checked_shl(bit).unwrap_or(0);
                }
            }
        }
        candidates
    }

    /// The first candidate channel (a bit of `candidates`) whose actuator's
    /// nominal ΔP, `nominal_dp(row)`, changed by at least
    /// [`MIN_NOMINAL_CHANGE_PA`] between its window's start and `row`: the
    /// stuck channel.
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
            assert_eq!(d.update(&STILL, row), 0, "row {row}");
        }
        let candidates = d.update(&STILL, 19);
        assert_eq!(candidates, 0xff);
        // 19 rows of 10 kPa: 190 kPa ≥ 20 kPa
        assert_eq!(d.judge(candidates, 19, nominal), Some(2));
        // only the slew's and the outer boom's: their nominal holds
        assert_eq!(d.judge(0b0011_0011, 19, nominal), None);
    }

    /// A live channel (noise of ±2 counts) is never a candidate, however
    /// long it runs; a frozen one whose actuator's nominal changes by less
    /// than 20 kPa is not judged stuck.
    #[test]
    fn live_channels_and_still_motions_are_not_stuck() {
        let mut d = StuckDetector::new();
        for row in 0..1000u32 {
            let mut counts = STILL;
            counts[2] = if row % 2 == 0 { 998 } else { 1002 };
            counts[3] = counts[2];
            let candidates = d.update(&counts, row);
            assert_eq!(candidates & 0b1100, 0, "row {row}");
            let small = |_: u32| [Pascal(0), Pascal(0), Pascal(19_999), Pascal(0)];
            assert_eq!(d.judge(candidates & 0b0011_0000, row, small), None);
        }
    }
}
