//! Control mode trim (`crane_core::trim`): the correction against its
//! hand-derived value, the same table open loop as the baseline, the
//! saturation abort, the table fields' ranges, the firmware's bounds on
//! the trim authority and saturation time, and random inputs that never
//! take a command beyond feed-forward ± authority or full scale.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

mod common;

use crane_core::encode::{encode, EncodeError, TableSpec};
use crane_core::{
    ConfigError, ControlMode, Controller, Fault, MotionTable, Pascal, SafetyLimits, SensorReadings,
    State, TableError, TrimParams, ValveCommand,
};
use proptest::prelude::*;

use common::{controller, readings, ENABLE, MPA, START};

/// The fixture's ΔP at `sample` on which its estimate of q2 follows the
/// nominal q2 (segment 0 of `common::spec`: q2 = 1 + 0.15·s, s = (ΔP −
/// 2 MPa)/4 MPa, nominal q2 = 1 + sample/150).
fn consistent_dp(sample: u32) -> f64 {
    (2.0 + 4.0 * (2.0 * f64::from(sample) / 45.0)) * MPA
}

/// The fixture with a trim on the inner boom only: gain `gain` raw counts
/// per rad, authority `authority` raw counts, `saturation_ticks`.
fn trim_spec(gain: i32, authority: u16, saturation_ticks: u16) -> TableSpec {
    let mut spec = common::spec();
    spec.control = ControlMode::Trim(TrimParams {
        gain: [0, gain, 0, 0],
        authority: [0, authority, 0, 0],
        saturation_ticks,
    });
    spec
}

fn start(c: &mut Controller<'_>) {
    let r = readings(consistent_dp(0));
    c.step(&r, ENABLE);
    assert_eq!(c.step(&r, START).status.state, State::Running);
}

/// The trim table's command minus the same table's open-loop command is,
/// on the inner boom and nowhere else, the correction
/// c = round(g·(q_nom − q̂)/2¹⁶) through FORMAT.md's smoother,
/// y ← y + ⌊α₁(16·c − y)/2¹⁶⌋ from y = 0 at start, rounded y/16: here
/// computed on every tick from the table's nominal rows (one per sample)
/// and the controller's own estimate. With the estimate 0.015 rad above
/// the plan the correction is negative (the boom is lowered), heading for
/// −0.015·g.
#[test]
fn the_correction_is_the_smoothed_gain_times_the_estimate_error() {
    // 2 per rad of full scale (65,534 counts per rad), authority 0.1
    let (gain, authority) = (65_534, 3_277);
    let mut trim_spec = trim_spec(gain, authority, 50);
    let mut open_spec = common::spec();
    for spec in [&mut trim_spec, &mut open_spec] {
        // a nominal row per sample, so that q_nom is a row on every tick
        let rows = spec.valve_commands.len();
        spec.nominal_stride = 1;
        spec.nominal = (0..rows)
            .map(|k| {
                // the fixture's rows (every 5th sample, s = k/45), per sample
                let s = k as f64 / 45.0;
                [0.0, 1.0 + 0.3 * s, -1.5 - 0.2 * s, 0.5 + 0.5 * s]
                    .map(crane_core::JointPos::from_f64)
            })
            .collect();
        spec.initial = spec.nominal[0];
        spec.nominal_dp = vec![[Pascal::from_raw(0); 4]; rows];
    }
    let (trim, open) = (encode(&trim_spec).unwrap(), encode(&open_spec).unwrap());
    let (mut t, mut o) = (controller(&trim), controller(&open));
    start(&mut t);
    start(&mut o);
    let table = MotionTable::parse(&trim).unwrap();
    let alpha = i64::from(table.header().filter_alpha_q16);
    let mut y = 0i64;
    // segment 0's ΔP domain ends at 6 MPa: 0.4 MPa above the consistent
    // ΔP stays inside it up to sample 20
    for k in 1..=20u32 {
        // 0.4 MPa above the consistent ΔP: q̂2 ≈ q_nom + 0.015 rad
        let r = readings(consistent_dp(k) + 0.4 * MPA);
        let (a, b) = (t.step(&r, ENABLE), o.step(&r, ENABLE));
        assert_eq!(a.status.state, State::Running, "tick {k}");
        assert_eq!(a.status.estimate, b.status.estimate);
        let diff: Vec<i32> = (0..4)
            .map(|j| i32::from(a.valves[j].raw()) - i32::from(b.valves[j].raw()))
            .collect();
        assert_eq!((diff[0], diff[2], diff[3]), (0, 0, 0), "tick {k}");
        let est = a.status.estimate.unwrap().joints[1].raw();
        let error = i64::from(table.nominal_row(k)[1].raw() - est);
        let c = ((i64::from(gain) * error + (1 << 15)) >> 16)
            .clamp(-i64::from(authority), i64::from(authority));
        y += (alpha * (16 * c - y)).div_euclid(1 << 16);
        assert_eq!(i64::from(diff[1]), (y + 8) >> 4, "tick {k}");
        assert_eq!(t.trim_correction()[1].raw(), diff[1] as i16);
    }
    // the fixture's α₁ = 4000/2¹⁶: after 20 ticks the smoother has come
    // 1 − (1 − 0.061)²⁰ = 72% of the way to −0.015 × 65,534 ≈ −983
    let last = t.trim_correction()[1].raw();
    assert!((-760..=-650).contains(&last), "{last}");
}

/// A correction held at its authority for more than the table's
/// saturation ticks aborts with `TrimSaturated` on the boom, valves
/// neutral; one tick fewer does not.
#[test]
fn a_correction_held_at_its_authority_aborts_after_the_allowed_ticks() {
    // 0.015 rad × 65,534 ≈ 983 counts wanted, 300 allowed: saturated
    let bytes = encode(&trim_spec(65_534, 300, 4)).unwrap();
    let mut c = controller(&bytes);
    start(&mut c);
    for k in 1..=4u32 {
        let out = c.step(&readings(consistent_dp(k) + 0.4 * MPA), ENABLE);
        assert_eq!(out.status.state, State::Running, "tick {k}");
    }
    // a tick inside the authority resets the count
    let out = c.step(&readings(consistent_dp(5)), ENABLE);
    assert_eq!(out.status.state, State::Running);
    for k in 6..=9u32 {
        let out = c.step(&readings(consistent_dp(k) + 0.4 * MPA), ENABLE);
        assert_eq!(out.status.state, State::Running, "tick {k}");
    }
    let out = c.step(&readings(consistent_dp(10) + 0.4 * MPA), ENABLE);
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.status.fault, Some(Fault::TrimSaturated { joint: 1 }));
    assert_eq!(out.valves, [ValveCommand::NEUTRAL; 4]);
    // the same table open loop plays on
    let open = common::bytes();
    let mut o = controller(&open);
    start(&mut o);
    for k in 1..=10u32 {
        let out = o.step(&readings(consistent_dp(k) + 0.4 * MPA), ENABLE);
        assert_eq!(out.status.state, State::Running, "tick {k}");
    }
}

/// The trim's table fields: round trip through the encoder, and every
/// out-of-range value refused by the parser with the field's name.
#[test]
fn trim_fields_round_trip_and_are_range_checked() {
    let spec = trim_spec(1234, 567, 89);
    let bytes = encode(&spec).unwrap();
    let h = *MotionTable::parse(&bytes).unwrap().header();
    assert_eq!(h.control, spec.control);
    assert_eq!(
        MotionTable::parse(&common::bytes())
            .unwrap()
            .header()
            .control,
        ControlMode::OpenLoop
    );
    let cases: [(&str, TrimParams); 4] = [
        (
            "trim_gain",
            TrimParams {
                gain: [0, -1, 0, 0],
                ..TrimParams::default()
            },
        ),
        (
            "trim_authority",
            TrimParams {
                authority: [0, 32_768, 0, 0],
                saturation_ticks: 1,
                ..TrimParams::default()
            },
        ),
        (
            "trim_saturation_ticks",
            TrimParams {
                gain: [0, 1, 0, 0],
                ..TrimParams::default()
            },
        ),
        (
            // the slew is not observed in this variant of the fixture
            "trim_gain",
            TrimParams {
                gain: [1, 0, 0, 0],
                saturation_ticks: 1,
                ..TrimParams::default()
            },
        ),
    ];
    for (field, params) in cases {
        let mut spec = common::spec();
        spec.observed_joints = 0b1110;
        spec.control = ControlMode::Trim(params);
        assert_eq!(
            encode(&spec).err(),
            Some(EncodeError::Invalid(TableError::ValueOutOfRange { field })),
            "{field}"
        );
    }
    // an open-loop table with trim fields, and an unknown mode code:
    // patched bytes, CRC fixed
    let mut bytes = encode(&trim_spec(10, 10, 10)).unwrap();
    for (mode, field) in [(0u8, "trim"), (2u8, "control_mode")] {
        bytes[179] = mode;
        crane_core::encode::fix_crc(&mut bytes);
        assert_eq!(
            MotionTable::parse(&bytes).err(),
            Some(TableError::ValueOutOfRange { field })
        );
    }
}

/// The firmware bounds the trim: a table may not give it more authority
/// than 15% of full scale, nor let it saturate for more than 1 s.
#[test]
fn the_firmware_bounds_the_trim_authority_and_its_saturation_time() {
    let bound = SafetyLimits::FIRMWARE.max_trim_authority;
    assert_eq!(bound, 4915, "15% of full scale");
    for (spec, field) in [
        (trim_spec(1, bound + 1, 1), "trim_authority"),
        (trim_spec(1, bound, 101), "trim_saturation_ticks"),
    ] {
        let bytes = encode(&spec).unwrap();
        let table = MotionTable::parse(&bytes).unwrap();
        assert_eq!(
            Controller::new(table.clone(), 10_000).err(),
            Some(ConfigError::LoosensSafetyLimit { field }),
            "{field}"
        );
        assert!(Controller::with_limits(table, 10_000, &SafetyLimits::UNBOUNDED).is_ok());
    }
    let at_bounds = encode(&trim_spec(1, bound, 100)).unwrap();
    assert!(Controller::new(MotionTable::parse(&at_bounds).unwrap(), 10_000).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Whatever the readings and the gain, a trimmed command stays within
    /// the authority of the open-loop command and within full scale.
    #[test]
    fn a_trimmed_command_stays_within_its_authority(
        gain in 0i32..=i32::MAX,
        authority in 0u16..=4915,
        counts in proptest::collection::vec(prop::array::uniform8(205u16..=3890), 60),
    ) {
        let trim = encode(&trim_spec(gain, authority, 100)).unwrap();
        let open = common::bytes();
        let limits = SafetyLimits::UNBOUNDED;
        let mut t = Controller::with_limits(MotionTable::parse(&trim).unwrap(), 10_000, &limits).unwrap();
        let mut o = Controller::with_limits(MotionTable::parse(&open).unwrap(), 10_000, &limits).unwrap();
        for (k, c) in counts.iter().enumerate() {
            let r = SensorReadings { counts: *c, oil_counts: 0 };
            let inputs = if k == 1 { START } else { ENABLE };
            let (a, b) = (t.step(&r, inputs), o.step(&r, inputs));
            if a.status.state != State::Running || b.status.state != State::Running {
                continue;
            }
            for j in 0..4 {
                let d = (i32::from(a.valves[j].raw()) - i32::from(b.valves[j].raw())).abs();
                prop_assert!(d <= i32::from(authority), "joint {j}: {d} > {authority}");
                prop_assert!(a.valves[j].raw() >= -ValveCommand::FULL_SCALE);
            }
        }
    }
}
