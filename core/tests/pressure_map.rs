//! The pressure-map estimator (estimator kind 2) and the ΔP low-pass filter:
//! fixed point against f64 references within the bounds derived in
//! FORMAT.md, hand-derived cases (rest window at the start, unobserved
//! joints, clamping to the fitted domain), and the controller using them.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::cast_precision_loss,
    clippy::cast_possible_truncation
)]

mod common;

use crane_core::encode::{encode, WindowSpec};
use crane_core::estimator::{estimate_map, DpFilter, FILTER_BITS, REST_AVERAGE_MAX};
use crane_core::table::WindowLayout;
use crane_core::{Controller, JointPos, MotionTable, OperatorInputs, Pascal, State};
use proptest::prelude::*;

/// Gain raw value of K [rad/Pa] (FORMAT.md: round(K·2⁴⁸)).
fn gain(k: f64) -> i32 {
    (k * 2f64.powi(48)).round() as i32
}

/// The booms and the telescope observed, their three actuators mapped (the
/// baker's layout): 12 + 36 + 32 + 36 + 36 + 12 = 164 bytes a window
/// (FORMAT.md).
fn layout() -> WindowLayout {
    WindowLayout::new(0b1110, 0b1110)
}

#[test]
fn the_baker_layout_is_164_bytes_and_the_full_one_256() {
    assert_eq!(layout().len(), 164);
    let full = WindowLayout::new(0b1111, 0b1111);
    assert_eq!(full.len(), 256);
    assert_eq!(
        (
            full.gains(),
            full.domain_low(),
            full.prior(),
            full.load_gains(),
            full.load_bias()
        ),
        (16, 80, 112, 176, 240)
    );
    // bands only: no observed joint
    assert_eq!(WindowLayout::default().len(), 32);
}

#[test]
fn hand_derived_map() {
    // joint 2: +0.01 rad per +100 kPa of actuator 1, bias −0.002 rad
    let mut w = WindowSpec {
        domain: [(Pascal::from_raw(-1_000_000), Pascal::from_raw(1_000_000)); 4],
        ..WindowSpec::default()
    };
    w.gains[2][1] = gain(0.01 / 1e5);
    w.bias[2] = JointPos::from_f64(-0.002);
    let nominal = [
        JointPos::from_f64(0.3),
        JointPos::from_f64(0.5),
        JointPos::from_f64(-1.0),
        JointPos::from_f64(0.8),
    ];
    let nominal_dp = [
        Pascal::from_raw(0),
        Pascal::from_raw(4_000_000),
        Pascal::from_raw(0),
        Pascal::from_raw(0),
    ];
    let dp = [
        Pascal::from_raw(0),
        Pascal::from_raw(4_200_000),
        Pascal::from_raw(0),
        Pascal::from_raw(0),
    ];
    let m = estimate_map(
        &w.to_bytes(&layout()),
        &layout(),
        &nominal,
        &nominal_dp,
        &dp,
        &[0; 4],
        0,
        1 << 16,
    );
    assert_eq!(m.off_band, 0);
    let e = m.estimate;
    assert!(
        (e.joints[2].to_f64() - (-1.0 - 0.002 + 0.02)).abs() < 2e-5,
        "{:?}",
        e
    );
    assert_eq!(e.joints[0], nominal[0]);
    assert_eq!(e.joints[1], nominal[1]);
    assert_eq!(e.unobserved, 0b0001);
    assert_eq!(e.out_of_domain, 0);
    assert!(e.is_measured(2) && !e.is_measured(0));
    // 3 MPa above nominal: clamped to the 1 MPa domain edge, flagged on the
    // joint that uses actuator 1 only
    let dp = [
        Pascal::from_raw(0),
        Pascal::from_raw(7_000_000),
        Pascal::from_raw(0),
        Pascal::from_raw(0),
    ];
    let m = estimate_map(
        &w.to_bytes(&layout()),
        &layout(),
        &nominal,
        &nominal_dp,
        &dp,
        &[0; 4],
        0,
        1 << 16,
    );
    let e = m.estimate;
    assert!((e.joints[2].to_f64() - (-1.0 - 0.002 + 0.1)).abs() < 2e-5);
    assert_eq!(e.out_of_domain, 0b0100);
    // the band rule sees actuator 1 off its band
    assert_eq!(m.off_band, 0b0010);
    // the prior: joint 3 gets 0.8 of the start deviation of joint 3
    // (+0.03 m at start: +0.024 m now) on top of its pressure term (none)
    let mut wp = w;
    wp.prior[3][3] = (0.8 * f64::from(1 << 24)) as i32;
    let start = [0, 0, 0, JointPos::from_f64(0.03).raw()];
    let e = estimate_map(
        &wp.to_bytes(&layout()),
        &layout(),
        &nominal,
        &nominal_dp,
        &nominal_dp,
        &start,
        0,
        1 << 16,
    )
    .estimate;
    assert!((e.joints[3].to_f64() - (0.8 + 0.024)).abs() < 2e-5, "{e:?}");
    // a window of the wrong size: nominal, every joint unobserved
    let e = estimate_map(
        &[0; 7],
        &layout(),
        &nominal,
        &nominal_dp,
        &dp,
        &[0; 4],
        0,
        1 << 16,
    )
    .estimate;
    assert_eq!((e.joints, e.unobserved), (nominal, 0b1111));
}

proptest! {
    /// The map in fixed point against the same map in f64: one rounding of
    /// an exact i64 sum, so within 2⁻¹⁷ (+ f64 error) of the reference, in
    /// the baker's layout and in any other.
    #[test]
    fn map_matches_f64_reference(
        gains in proptest::array::uniform16(-2_000_000_000i32..2_000_000_000),
        bias in proptest::array::uniform4(-(64i32 << 16)..(64 << 16)),
        lo in proptest::array::uniform4(-(1i32 << 26)..0),
        hi in proptest::array::uniform4(0i32..(1 << 26)),
        dp in proptest::array::uniform4(-30_000_000i32..30_000_000),
        ndp in proptest::array::uniform4(-20_000_000i32..20_000_000),
        nominal in proptest::array::uniform4(-(64i32 << 16)..(64 << 16)),
        prior in proptest::array::uniform16(-2_000_000_000i32..2_000_000_000),
        start in proptest::array::uniform4(-(20i32 << 16)..(20 << 16)),
        load_gains in proptest::array::uniform16(-2_000_000_000i32..2_000_000_000),
        load_bias in proptest::array::uniform4(-2_000_000_000i32..2_000_000_000),
        // past the ±16 units the load input is held to, both ways
        dm in -(20i32 << 16)..(20 << 16),
        // half the cases in the baker's layout (its own code path), half
        // in any layout
        (joints, actuators) in prop_oneof![Just((0b1110u8, 0b1110u8)), (0u8..16, 0u8..16)],
    ) {
        let layout = WindowLayout::new(joints, actuators);
        let on = |mask: u8, i: usize| mask & (1 << i) != 0;
        // what the layout stores; the rest is zero
        let gain = |j: usize, a: usize| if on(joints, j) && on(actuators, a) { gains[4 * j + a] } else { 0 };
        let weight = |j: usize, k: usize| if on(joints, j) && on(joints, k) { prior[4 * j + k] } else { 0 };
        let w = WindowSpec {
            bias: std::array::from_fn(|j| JointPos::from_raw(if on(joints, j) { bias[j] } else { 0 })),
            gains: std::array::from_fn(|j| std::array::from_fn(|a| gain(j, a))),
            domain: std::array::from_fn(|a| (Pascal::from_raw(lo[a]), Pascal::from_raw(hi[a]))),
            prior: std::array::from_fn(|j| std::array::from_fn(|k| weight(j, k))),
            load_gains: std::array::from_fn(|j| std::array::from_fn(|a| if on(joints, j) && on(actuators, a) { load_gains[4 * j + a] } else { 0 })),
            load_bias: std::array::from_fn(|j| if on(joints, j) { load_bias[j] } else { 0 }),
        };
        prop_assert!(w.fits(&layout));
        let bytes = w.to_bytes(&layout);
        prop_assert_eq!(bytes.len(), layout.len());
        let m = estimate_map(&bytes, &layout, &nominal.map(JointPos::from_raw), &ndp.map(Pascal::from_raw), &dp.map(Pascal::from_raw), &start, dm, 1 << 16);
        let e = m.estimate;
        for a in 0..4 {
            let x = i64::from(dp[a]) - i64::from(ndp[a]);
            let band = x < i64::from(lo[a]) || x > i64::from(hi[a]);
            prop_assert_eq!(m.off_band & (1 << a) != 0, band, "actuator {}", a);
        }
        for j in 0..4 {
            if !on(joints, j) {
                prop_assert_eq!(e.joints[j], JointPos::from_raw(nominal[j]));
                prop_assert!(e.unobserved & (1 << j) != 0);
                continue;
            }
            let dmc = dm.clamp(-(16 << 16), 16 << 16);
            let mut dev = f64::from(bias[j]) / 65536.0;
            let mut clamped = false;
            for a in 0..4 {
                let x = f64::from(dp[a]) - f64::from(ndp[a]);
                let xc = x.clamp(f64::from(lo[a]), f64::from(hi[a]));
                clamped |= x != xc && gain(j, a) != 0;
                dev += f64::from(gain(j, a)) * xc / 2f64.powi(48);
                // the load input z = ⌊x·δm / 2¹⁶⌋ (an integer, exact)
                let l = w.load_gains[j][a];
                let z = ((xc as i64) * i64::from(dmc)) >> 16;
                dev += f64::from(l) * z as f64 / 2f64.powi(48);
            }
            dev += f64::from(w.load_bias[j]) * f64::from(dmc) / 2f64.powi(40);
            for (k, s) in start.iter().enumerate() {
                let d = f64::from((*s).clamp(-(16 << 16), 16 << 16)) / 65536.0;
                dev += f64::from(weight(j, k)) * d / 2f64.powi(24);
            }
            let reference = f64::from(nominal[j]) / 65536.0 + dev;
            let err = (e.joints[j].to_f64() - reference).abs();
            prop_assert!(err <= 2f64.powi(-17) + 1e-12 * reference.abs().max(1.0), "joint {}: {}", j, err);
            prop_assert_eq!(e.out_of_domain & (1 << j) != 0, clamped);
        }
    }

    /// The fixed-point filter against its recursions in f64 (FORMAT.md):
    /// at rest y ← y + w_n(x − y) with w_n = ⌊2¹⁶/n⌋/2¹⁶, each update
    /// within 2⁻⁴ Pa (floor); moving, two stages, each within 2⁻⁴/α Pa of
    /// its exact recursion; the output adds half a pascal of rounding.
    #[test]
    fn filter_matches_f64_reference(
        alpha1 in 1u16..=65535,
        alpha2 in 1u16..=65535,
        rest in proptest::collection::vec(proptest::array::uniform4(-25_000_000i32..25_000_000), 1..300),
        moving in proptest::collection::vec(proptest::array::uniform4(-25_000_000i32..25_000_000), 0..300),
    ) {
        let mut f = DpFilter::new();
        let mut y = [0f64; 4];
        let mut bound = 0.0f64;
        for (k, x) in rest.iter().enumerate() {
            f.update_rest(&x.map(Pascal::from_raw));
            let n = (k as u32 + 1).min(REST_AVERAGE_MAX);
            let w = f64::from((1u32 << 16) / n) / 65536.0;
            for i in 0..4 {
                y[i] += w * (f64::from(x[i]) - y[i]);
            }
            // the previous error contracts by (1 − w), the floor adds 2⁻⁴
            bound = (1.0 - w) * bound + 2f64.powi(-(FILTER_BITS as i32));
            let out = f.output();
            for i in 0..4 {
                prop_assert!((f64::from(out[i].raw()) - y[i]).abs() <= bound + 0.5 + 1e-9 * y[i].abs(), "rest {} ch {}", k, i);
            }
        }
        prop_assert_eq!(f.rest_count(), (rest.len() as u32).min(REST_AVERAGE_MAX));
        let (a1, a2) = (f64::from(alpha1) / 65536.0, f64::from(alpha2) / 65536.0);
        let mut y1 = y;
        let mut y2 = y;
        let start = bound;
        for (k, x) in moving.iter().enumerate() {
            f.update_moving(&x.map(Pascal::from_raw), alpha1, alpha2);
            for i in 0..4 {
                y1[i] += a1 * (f64::from(x[i]) - y1[i]);
                y2[i] += a2 * (y1[i] - y2[i]);
            }
            let out = f.output();
            let e = 2f64.powi(-(FILTER_BITS as i32));
            for i in 0..4 {
                let b = start + e / a1 + e / a2 + 0.5 + 1e-9 * y2[i].abs();
                prop_assert!((f64::from(out[i].raw()) - y2[i]).abs() <= b, "moving {} ch {}: {} vs {}", k, i, out[i].raw(), y2[i]);
            }
        }
        if !moving.is_empty() {
            prop_assert_eq!(f.rest_count(), 0);
        }
    }
}

#[test]
fn rest_average_is_the_mean_of_the_readings() {
    let mut f = DpFilter::new();
    for k in 0..100 {
        let v = if k % 2 == 0 { 1_000_000 } else { 1_020_000 };
        f.update_rest(&[Pascal::from_raw(v); 4]);
    }
    // the mean of 50 + 50 readings 20 kPa apart
    assert!(
        (f.output()[0].raw() - 1_010_000).abs() <= 2,
        "{:?}",
        f.output()
    );
    // constant readings are reproduced exactly
    let mut f = DpFilter::new();
    for _ in 0..300 {
        f.update_rest(&[Pascal::from_raw(-1_234_567); 4]);
    }
    assert_eq!(f.output(), [Pascal::from_raw(-1_234_567); 4]);
}

/// ΔP of actuator 1 (inner boom) in readings, others 0.
use common::{readings, ENABLE};

#[test]
fn controller_estimates_at_rest_from_the_filtered_pressure_and_refuses_a_far_start() {
    let mut spec = common::inner_boom_map_spec();
    spec.start_tolerance = [JointPos::from_f64(0.04); 4];
    let bytes = encode(&spec).unwrap();
    let table = MotionTable::parse(&bytes).unwrap();
    let q0 = spec.initial;

    // at the nominal ΔP the estimate is the initial configuration
    let mut c = Controller::new(table.clone(), 10_000).unwrap();
    let out = c.step(&readings(2e6), ENABLE);
    let e = out.status.estimate.unwrap();
    assert!(e.joints[1].abs_diff(q0[1]) < 700, "{e:?}"); // one ADC count ≈ 7.6 kPa ≈ 0.76 mrad
    assert_eq!(e.unobserved, 0b0001);

    // the crane sits 0.06 rad off (ΔP 600 kPa higher): the filter, started
    // on the first reading, shows it at once, and the start is refused
    let mut c = Controller::new(table.clone(), 10_000).unwrap();
    let mut out = c.step(&readings(2.6e6), ENABLE);
    let e = out.status.estimate.unwrap();
    assert!(
        (e.joints[1].to_f64() - q0[1].to_f64() - 0.06).abs() < 1e-3,
        "{e:?}"
    );
    for _ in 0..5 {
        out = c.step(&readings(2.6e6), ENABLE);
    }
    assert_eq!(out.status.state, State::Armed);
    let out = c.step(
        &readings(2.6e6),
        OperatorInputs {
            start: true,
            ..ENABLE
        },
    );
    assert_eq!(out.status.state, State::Aborted);
    assert!(
        matches!(
            out.status.fault,
            Some(crane_core::Fault::StartOutOfTolerance { joint: 1, .. })
        ),
        "{:?}",
        out.status.fault
    );

    // at rest the filter averages: one reading 1 MPa higher after one at
    // the nominal moves the average by half of it
    let mut c = Controller::new(table, 10_000).unwrap();
    c.step(&readings(2e6), ENABLE);
    let before = c.filtered_dp()[1].raw();
    c.step(&readings(3e6), ENABLE);
    let moved = f64::from(c.filtered_dp()[1].raw() - before);
    let alpha = 0.5;
    assert!((moved - alpha * 1e6).abs() < 8e3, "{moved}");
}

#[test]
fn the_start_tick_estimate_is_the_one_the_start_check_judged() {
    // constant readings: the rest average does not move, so the estimate
    // on the start tick (the start check's, reused by the first running
    // tick) equals the one shown while armed
    let spec = common::inner_boom_map_spec();
    let bytes = encode(&spec).unwrap();
    let mut c = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
    let r = readings(2.2e6);
    let mut armed = None;
    for _ in 0..5 {
        armed = c.step(&r, ENABLE).status.estimate;
    }
    let start = c.step(
        &r,
        OperatorInputs {
            start: true,
            ..ENABLE
        },
    );
    assert_eq!(start.status.state, State::Running);
    assert_eq!(start.status.sample, 0);
    assert_eq!(start.status.estimate, armed);
    // 0.02 rad above the initial configuration on joint 1
    let e = start.status.estimate.unwrap();
    assert!(
        (e.joints[1].to_f64() - spec.initial[1].to_f64() - 0.02).abs() < 1e-3,
        "{e:?}"
    );
}
