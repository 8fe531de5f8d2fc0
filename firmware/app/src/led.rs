//! The status LED's patterns, one per controller state, so an operator can
//! read the controller from across the crane:
//!
//! | state | pattern |
//! | --- | --- |
//! | no valid motion selected, or aborted | fast blink, 5 Hz |
//! | idle | slow blink, 1 Hz |
//! | armed (enable held) | steady on |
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
        Some(State::Finished) => Pattern::Off,
    }
}

/// Whether the LED is lit at `time_ms` since boot.
pub fn lit(pattern: Pattern, time_ms: u64) -> bool {
    match pattern {
        Pattern::On => true,
        Pattern::Off => false,
        Pattern::Blink { half_period_ms } => time_ms
            .checked_div(u64::from(half_period_ms))
            .is_some_and(|k| k % 2 == 0),
    }
}
