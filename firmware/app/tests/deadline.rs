//! Deadline supervision: hand-made cycle-counter timelines, including the
//! 32-bit wrap-around, and the watchdog timeout.

use crane_firmware::deadline::{watchdog_timeout_ms, DeadlineMonitor};

/// 10 ms at 168 MHz.
const PERIOD: u32 = 1_680_000;

#[test]
fn regular_ticks_are_on_time_and_the_first_is_never_late() {
    let mut m = DeadlineMonitor::new(PERIOD);
    assert!(!m.tick_started(123_456_789), "first tick");
    let mut t = 123_456_789u32;
    for _ in 0..10_000 {
        // jitter of ±1% around the period
        t = t.wrapping_add(PERIOD + PERIOD / 100);
        assert!(!m.tick_started(t));
        t = t.wrapping_add(PERIOD - PERIOD / 100);
        assert!(!m.tick_started(t));
    }
}

#[test]
fn a_tick_more_than_half_a_period_late_is_reported_once() {
    let mut m = DeadlineMonitor::new(PERIOD);
    m.tick_started(0);
    assert!(!m.tick_started(PERIOD));
    // exactly 1.5 periods is still on time; one cycle more is late
    assert!(!m.tick_started(PERIOD + PERIOD + PERIOD / 2));
    let t = 2 * PERIOD + PERIOD / 2;
    assert!(m.tick_started(t + PERIOD + PERIOD / 2 + 1));
    // the next one, a period later, is on time again
    assert!(!m.tick_started(t + 2 * PERIOD + PERIOD / 2 + 1));
}

#[test]
fn the_cycle_counter_wrapping_around_is_not_a_missed_deadline() {
    let mut m = DeadlineMonitor::new(PERIOD);
    let before = u32::MAX - PERIOD / 3;
    m.tick_started(before);
    assert!(!m.tick_started(before.wrapping_add(PERIOD)));
    assert!(m.tick_started(before.wrapping_add(PERIOD * 3)));
    assert!(
        !m.tick_overran(u32::MAX - 10, 100),
        "111 cycles across the wrap"
    );
    assert!(
        m.tick_overran(u32::MAX - 10, PERIOD),
        "11 cycles too long across the wrap"
    );
}

#[test]
fn an_overrun_is_a_tick_longer_than_its_period() {
    let m = DeadlineMonitor::new(PERIOD);
    assert!(!m.tick_overran(1000, 1000 + PERIOD));
    assert!(m.tick_overran(1000, 1001 + PERIOD));
}

#[test]
fn a_new_period_restarts_the_comparison() {
    let mut m = DeadlineMonitor::new(PERIOD);
    m.tick_started(0);
    m.set_period(PERIOD / 10);
    assert_eq!(m.period_cycles(), PERIOD / 10);
    // the first tick at the new rate is not compared with the old one
    assert!(!m.tick_started(PERIOD * 5));
    assert!(m.tick_started(PERIOD * 5 + PERIOD / 5));
}

#[test]
fn watchdog_timeout_is_four_periods_and_at_least_40_ms() {
    assert_eq!(watchdog_timeout_ms(10_000), 40);
    assert_eq!(watchdog_timeout_ms(20_000), 80);
    assert_eq!(watchdog_timeout_ms(12_345), 50, "rounded up");
    assert_eq!(watchdog_timeout_ms(1_000), 40);
    assert_eq!(watchdog_timeout_ms(1_000_000), 4000);
    assert_eq!(watchdog_timeout_ms(u32::MAX), u32::MAX / 1000 + 1);
}
