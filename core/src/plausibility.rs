//! Sensor plausibility beyond the range check: a stuck (frozen) pressure
//! channel.
//!
//! An open wire or a short reads outside the valid range and is caught on
//! the tick ([`crate::Fault::SensorOutOfRange`]). A transducer or ADC
//! channel that freezes at a plausible value is not: the estimate then
//! drifts away only as fast as the motion changes the other readings
//! (1.9–3.0 s in the demo's stuck-transducer scenario). This detector
//! watches each channel while running: a channel whose readings have
//! spanned at most [`BAND_COUNTS`] for at least [`WINDOW_TICKS`] ticks,
//! while the table's nominal ΔP of its actuator changed by at least
//! [`MIN_NOMINAL_CHANGE_PA`] over that time, is stuck. A live transducer is
//! never that still: its noise alone (the reference transducer's 20 kPa ≈
//! 2.6 counts RMS) spans about 4σ ≈ 10 counts over 20 readings, and a
//! channel that moves more than the band restarts its window at once. A
//! channel of an actuator the motion does not move (the slew in the
//! library's motions) is never judged: a frozen reading there says nothing
//! the motion contradicts. Detection takes [`WINDOW_TICKS`] (0.2 s at the
//! product's 10 ms period) once the motion has changed the actuator's
//! nominal ΔP by 20 kPa.

use crate::fixed::Pascal;
use crate::{JOINT_COUNT, PRESSURE_CHANNELS};

/// Running ticks per window: 20 (0.2 s at 10 ms).
pub const WINDOW_TICKS: u16 = 20;

/// Largest span of readings over a window for a stuck channel [counts]: 1
/// (7.6 kPa on the reference transducer: an ADC's last-bit flicker).
pub const BAND_COUNTS: u16 = 1;

/// Smallest change of the nominal ΔP of the channel's actuator over the
/// window for the motion to "say it must change" [Pa]: 20 kPa, the
/// transducer's noise. The band does most of the work (a live channel
/// stays within one count for 20 readings with odds of about (1/3)²⁰ at 2.6
/// counts RMS); this keeps a noise-free transducer on an actuator the
/// motion holds still from being judged. 50 kPa missed the 0.5 s target on
/// the telescope late in the parabola (0.68 s: its nominal ΔP changes
/// slowly there).
pub const MIN_NOMINAL_CHANGE_PA: i32 = 20_000;

/// One channel's window: the span of its readings since it last moved,
/// how many running ticks that is, and its actuator's nominal ΔP then.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Window {
    low: u16,
    high: u16,
    ticks: u16,
    nominal_at_start: i32,
}

/// The windows of every channel, two per actuator (chambers A, B).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StuckDetector {
    windows: [[Window; 2]; JOINT_COUNT],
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
            low: 0,
            high: 0,
            ticks: 0,
            nominal_at_start: 0,
        };
        StuckDetector {
            windows: [[EMPTY; 2]; JOINT_COUNT],
        }
    }

    /// One running tick with the raw `counts` of every channel and the
    /// table's nominal ΔP of every actuator at this tick; the first channel
    /// judged stuck. A channel whose readings span more than
    /// [`BAND_COUNTS`] is alive: its window restarts on this reading. One
    /// still for at least [`WINDOW_TICKS`] while its actuator's nominal ΔP
    /// changed by at least [`MIN_NOMINAL_CHANGE_PA`] since its window began
    /// is stuck.
    pub fn update(
        &mut self,
        counts: &[u16; PRESSURE_CHANNELS],
        nominal_dp: &[Pascal; JOINT_COUNT],
    ) -> Option<u8> {
        let mut stuck = None;
        let actuators = self
            .windows
            .iter_mut()
            .zip(counts.chunks_exact(2))
            .zip(nominal_dp)
            .zip(0u8..);
        for (((windows, pair), nominal), actuator) in actuators {
            for ((w, c), side) in windows.iter_mut().zip(pair).zip(0u8..) {
                let (lo, hi) = (w.low.min(*c), w.high.max(*c));
                if w.ticks == 0 || hi.saturating_sub(lo) > BAND_COUNTS {
                    // first reading, or the channel moved: a new window here
                    *w = Window {
                        low: *c,
                        high: *c,
                        ticks: 1,
                        nominal_at_start: nominal.0,
                    };
                    continue;
                }
                w.low = lo;
                w.high = hi;
                w.ticks = w.ticks.saturating_add(1);
                if w.ticks >= WINDOW_TICKS
                    && stuck.is_none()
                    && nominal.0.abs_diff(w.nominal_at_start)
                        >= MIN_NOMINAL_CHANGE_PA.unsigned_abs()
                {
                    // channel 2a + side; a < 4 and side < 2: no overflow
                    stuck = Some(actuator.wrapping_mul(2).wrapping_add(side));
                }
            }
        }
        stuck
    }
}

#[cfg(test)]
#[allow(clippy::arithmetic_side_effects)]
mod tests {
    use super::*;

    const STILL: [u16; PRESSURE_CHANNELS] = [1000; PRESSURE_CHANNELS];

    fn nominal(inner_boom_pa: i32) -> [Pascal; JOINT_COUNT] {
        [Pascal(0), Pascal(inner_boom_pa), Pascal(0), Pascal(0)]
    }

    /// Every channel frozen while the inner boom's nominal ΔP ramps by
    /// 10 kPa per tick: channel 2 (its chamber A, the first of its two) is
    /// judged on the tick its window reaches WINDOW_TICKS, not before; the
    /// other actuators' channels never (their nominal does not move).
    #[test]
    fn a_frozen_channel_of_a_moving_actuator_is_stuck_after_one_window() {
        let mut d = StuckDetector::new();
        for k in 0..WINDOW_TICKS - 1 {
            assert_eq!(
                d.update(&STILL, &nominal(10_000 * i32::from(k))),
                None,
                "tick {k}"
            );
        }
        // 19 ticks of 10 kPa: 190 kPa ≥ 20 kPa, the 20th reading closes the window
        assert_eq!(d.update(&STILL, &nominal(10_000 * 19)), Some(2));
    }

    /// A live channel (noise of ±2 counts) is never stuck, however much the
    /// motion moves; a frozen one is not either while the motion does not
    /// say it must change (nominal ΔP change below 20 kPa).
    #[test]
    fn live_channels_and_still_motions_are_not_stuck() {
        let mut live = StuckDetector::new();
        let mut still_motion = StuckDetector::new();
        for k in 0..1000i32 {
            let mut counts = STILL;
            counts[2] = if k % 2 == 0 { 998 } else { 1002 };
            counts[3] = counts[2];
            assert_eq!(live.update(&counts, &nominal(10_000 * k)), None, "tick {k}");
            assert_eq!(
                still_motion.update(&STILL, &nominal(19_999 * (k % 2))),
                None,
                "tick {k}"
            );
        }
    }
}
