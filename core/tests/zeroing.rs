//! Key-on zeroing (FORMAT.md, "Key-on zeroing"): a transducer's zero
//! shift present at key-on is taken off every ΔP (the estimate reads as
//! with no shift), one beyond the firmware's bound or an incomplete zeroing
//! refuses every start naming the fault, and a controller never zeroed
//! reads the shift as a pose error (what the zeroing is for).
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

mod common;

use common::{readings, rest_estimate, ENABLE, RESET, START};
use crane_core::encode::encode;
use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::{Controller, Fault, MotionTable, SensorCalibration, SensorReadings, State};

/// `r` with `shift_pa` added to channel `channel`'s pressure.
fn shifted(r: &SensorReadings, channel: usize, shift_pa: f64) -> SensorReadings {
    let c = SensorCalibration::REFERENCE;
    let mut out = *r;
    let pa = f64::from(c.to_pascal(r.counts[channel]).raw());
    out.counts[channel] = c.to_counts(pa + shift_pa);
    out
}

/// A key-on zeroing of the vented crane (every chamber 0 Pa) whose
/// channel `channel` reads `shift_pa` more.
fn zeroing(channel: usize, shift_pa: f64) -> KeyOnZero {
    let c = SensorCalibration::REFERENCE;
    let vented = SensorReadings {
        counts: [c.to_counts(0.0); 8],
        oil_counts: 0,
    };
    let r = shifted(&vented, channel, shift_pa);
    let mut z = KeyOnZero::default();
    for _ in 0..ZERO_TICKS {
        z.feed(Some(&r));
    }
    z
}

#[test]
fn a_zero_shift_at_key_on_is_taken_off_every_dp() {
    let bytes = encode(&common::inner_boom_map_spec()).unwrap();
    let table = || MotionTable::parse(&bytes).unwrap();
    let good = readings(2e6);
    let mut reference = Controller::new(table(), 10_000).unwrap();
    let q_ref = rest_estimate(&mut reference, &good);
    // 50 kPa (6.6 counts) on chamber A of the inner boom, and on chamber B
    for (channel, shift) in [(2, 50e3), (2, -50e3), (3, 50e3), (3, -50e3)] {
        let r = shifted(&good, channel, shift);
        // never zeroed: the map reads 50 kPa of ΔP as 5 mrad
        let mut raw = Controller::new(table(), 10_000).unwrap();
        let off = rest_estimate(&mut raw, &r) - q_ref;
        assert!((off.abs() - 0.005).abs() < 8e-4, "{channel} {shift}: {off}");
        // zeroed with the same shift at key-on: as if there were none
        // (the readings' and the zeroing's count rounding: ±1 count of
        // ΔP, 0.76 mrad)
        let mut zeroed = Controller::new(table(), 10_000).unwrap();
        zeroed.set_zero(&zeroing(channel, shift)).unwrap();
        let q = rest_estimate(&mut zeroed, &r);
        assert!(
            (q - q_ref).abs() < 8e-4,
            "{channel} {shift}: {q} vs {q_ref}"
        );
        assert_eq!(zeroed.step(&r, START).status.state, State::Running);
    }
}

#[test]
fn a_transducer_beyond_the_zero_bound_refuses_every_start_naming_it() {
    let bytes = encode(&common::inner_boom_map_spec()).unwrap();
    let mut c = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
    // 300 kPa at key-on on channel 5: beyond the firmware's 250 kPa
    let e = c.set_zero(&zeroing(5, 300e3)).unwrap_err();
    assert!(
        matches!(e, Fault::ZeroOutOfRange { channel: 5, .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("channel 5"));
    let good = readings(2e6);
    let out = c.step(&good, ENABLE);
    assert_eq!(out.status.state, State::Aborted);
    // reset, arm and start: refused again with the same fault
    c.step(&good, RESET);
    for _ in 0..5 {
        c.step(&good, ENABLE);
    }
    let out = c.step(&good, START);
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.status.fault, Some(e));
    // 200 kPa is within the bound
    let mut c = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
    assert!(c.set_zero(&zeroing(5, 200e3)).is_ok());
}

#[test]
fn an_incomplete_zeroing_refuses_every_start() {
    let bytes = encode(&common::inner_boom_map_spec()).unwrap();
    let mut c = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
    let mut z = KeyOnZero::default();
    z.feed(Some(&readings(0.0)));
    assert_eq!(c.set_zero(&z), Err(Fault::NotZeroed));
    let mut z = KeyOnZero::default();
    z.feed(None);
    assert_eq!(c.set_zero(&z), Err(Fault::NotZeroed));
    let good = readings(2e6);
    c.step(&good, RESET);
    c.step(&good, ENABLE);
    assert_eq!(c.step(&good, START).status.fault, Some(Fault::NotZeroed));
}
