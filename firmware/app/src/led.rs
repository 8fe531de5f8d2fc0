//! The status LED's patterns, one per controller state, so an operator can
//! read the controller from across the crane:
//!
//! | state | pattern |
//! | --- | --- |
//! | no valid motion selected, or aborted | fast blink, 5 Hz |
//! | idle | slow blink, 1 Hz |
//! | armed (enable held) | steady on |
//! | positioning the booms onto the start | blink, 1.7 Hz |
//! | running | blink, 2.5 Hz |
//! | finished | steady off |

use crane_core::State;

/// LED pattern of a state (`None`: no motion).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Steady on.
    On,
    /// Steady off.
    Off,
    /// Blinking with this half period [ms].
    Blink {
        /// Time on (= time off) [ms].
        half_period_ms: u32,
    },
}

/// The pattern of `state` (`None` when no valid motion is selected).
pub fn pattern(state: Option<State>) -> Pattern {
    match state {
        None | Some(State::Aborted) => Pattern::Blink {
            half_period_ms: 100,
        },
        Some(State::Idle) => Pattern::Blink {
            half_period_ms: 500,
        },
        Some(State::Armed) => Pattern::On,
        Some(State::Running) => Pattern::Blink {
            half_period_ms: 200,
        },
        Some(State::Positioning) => Pattern::Blink {
            half_period_ms: 300,
        },
        Some(State::Finished) => Pattern::Off,
    }
}

/// Whether the LED is lit at `time_ms` into `pattern`.
pub fn lit(pattern: Pattern, time_ms: u64) -> bool {
    match pattern {
        Pattern::On => true,
        Pattern::Off => false,
        Pattern::Blink { half_period_ms } => time_ms
            .checked_div(u64::from(half_period_ms))
            .is_some_and(|k| k.is_multiple_of(2)),
    }
}

/// Drives the LED tick by tick without a division per tick: a phase
/// counter within the current pattern, restarted when the pattern changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Blinker {
    pattern: Pattern,
    phase_us: u32,
}

impl Default for Blinker {
    fn default() -> Blinker {
        Blinker {
            pattern: Pattern::Off,
            phase_us: 0,
        }
    }
}

impl Blinker {
    /// Advances by one tick of `period_us` in `pattern`; whether the LED is
    /// lit. Agrees with [`lit`] at the time since the pattern started.
    pub fn advance(&mut self, pattern: Pattern, period_us: u32) -> bool {
        if pattern != self.pattern {
            self.pattern = pattern;
            self.phase_us = 0;
        } else {
            self.phase_us = self.phase_us.saturating_add(period_us);
        }
        match pattern {
            Pattern::On => true,
            Pattern::Off => false,
            Pattern::Blink { half_period_ms } => {
                let half_us = half_period_ms.saturating_mul(1000).max(1);
                let full_us = half_us.saturating_mul(2);
                // period ≤ 1 s and full ≥ 200 ms: a few subtractions at most
                while self.phase_us >= full_us {
                    self.phase_us = self.phase_us.saturating_sub(full_us);
                }
                self.phase_us < half_us
            }
        }
    }
}
