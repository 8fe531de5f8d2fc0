//! Tick deadline supervision from a free-running 32-bit cycle counter (the
//! Cortex-M DWT `CYCCNT` on the board), and the watchdog timeout.
//!
//! A tick is late when it starts more than half a period late, i.e. more
//! than 1.5 periods after the previous one started (the timer interrupt was
//! held off, e.g. by a higher-priority
//! interrupt or an overrunning tick), and it overran when it ran longer than
//! its period. Either aborts the run (`App::deadline_missed`). Counter
//! wrap-around is handled by wrapping differences (valid for periods below
//! 2³² cycles: 25 s at 168 MHz).

/// Watches the start and end times of ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeadlineMonitor {
    period_cycles: u32,
    last_start: Option<u32>,
}

impl DeadlineMonitor {
    /// A monitor for ticks every `period_cycles` counter cycles.
    pub fn new(period_cycles: u32) -> DeadlineMonitor {
        DeadlineMonitor {
            period_cycles,
            last_start: None,
        }
    }

    /// The tick period changed (another motion was selected): the next
    /// tick is not compared with the last one.
    pub fn set_period(&mut self, period_cycles: u32) {
        self.period_cycles = period_cycles;
        self.last_start = None;
    }

    /// Counter cycles per tick.
    pub fn period_cycles(&self) -> u32 {
        self.period_cycles
    }

    /// A tick starts at counter value `now`; `true` if it is late (more than
    /// 1.5 periods after the previous start).
    pub fn tick_started(&mut self, now: u32) -> bool {
        let allowed = self.period_cycles.saturating_add(self.period_cycles / 2);
        let late = self
            .last_start
            .is_some_and(|last| now.wrapping_sub(last) > allowed);
        self.last_start = Some(now);
        late
    }

    /// The tick that started at `start` ends at `now`; `true` if it ran
    /// longer than a period.
    pub fn tick_overran(&self, start: u32, now: u32) -> bool {
        now.wrapping_sub(start) > self.period_cycles
    }
}

/// Independent-watchdog timeout for a library whose longest tick period is
/// `longest_period_us`: four periods, at least 40 ms [ms].
pub fn watchdog_timeout_ms(longest_period_us: u32) -> u32 {
    longest_period_us.saturating_mul(4).div_ceil(1000).max(40)
}
