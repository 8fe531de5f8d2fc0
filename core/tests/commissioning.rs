//! The commissioning plan and the tracker against hand-derived values, an
//! `f64` evaluation of the same control law, and the format's refusals.

use crane_core::commissioning::encode::{encode, PlanSpec};
use crane_core::commissioning::{
    JointTracking, KitChannel, PlanError, PlanRow, Tracker, TrackingFault, TrackingPlan,
    KIT_FULL_SCALE,
};
use crane_core::{JointPos, SensorCalibration, SensorReadings, ValveCommand, PRESSURE_CHANNELS};
use proptest::prelude::*;

const Q16: f64 = 65536.0;
const Q24: f64 = 16_777_216.0;

/// A kit channel of 1e-4 rad per count, zero at mid-scale, plausible within
/// 100 counts of either end.
fn channel() -> KitChannel {
    KitChannel {
        origin: -(f64::from(KIT_FULL_SCALE / 2) * 1e-4 * Q16).round() as i32,
        min_counts: 100,
        max_counts: KIT_FULL_SCALE - 100,
        per_count: (1e-4 * 4_294_967_296.0_f64).round() as i32,
    }
}

/// Overlap 0.2, opening 2 per m/s extending and 3 retracting, 0.1 rad
/// following-error limit.
fn joint() -> JointTracking {
    JointTracking {
        overlap: (0.2 * 32767.0_f64).round() as i16,
        damping: 0,
        per_speed: [(2.0 * Q24) as i32, (3.0 * Q24) as i32],
        following_error: (0.1 * Q16) as i32,
    }
}

fn spec(rows: Vec<PlanRow>) -> PlanSpec {
    PlanSpec {
        period_us: 10_000,
        fingerprint: [7; 16],
        position_gain: (5.0 * Q16) as i32,
        integral_gain: (6.0 * Q16) as i32,
        integral_limit: (0.5 * Q16) as i32,
        damping_low_pass: 0,
        joints: [joint(); 4],
        kit: [channel(); 4],
        rows,
    }
}

/// `n` rows at rest at 0 but for a planned velocity `v` and arm `arm` on
/// every joint.
fn rows(n: usize, v: f64, arm: f64) -> Vec<PlanRow> {
    (0..n)
        .map(|_| PlanRow {
            q: [JointPos::from_raw(0); 4],
            v: [(v * Q16).round() as i32; 4],
            arm: [(arm * Q24).round() as i32; 4],
        })
        .collect()
}

/// Pressure readings of a crane at rest: every channel 1,000 counts (4.5
/// MPa on the reference transducer), inside the valid range.
const PRESSURES_AT_REST: SensorReadings = SensorReadings {
    counts: [1000; PRESSURE_CHANNELS],
    oil_counts: 0,
};

/// The counts a channel reads at position `q` [rad].
fn counts_at(q: f64) -> u16 {
    (f64::from(KIT_FULL_SCALE / 2) + q / 1e-4).round() as u16
}

#[test]
fn a_plan_round_trips() {
    let mut r = rows(5, 0.3, 0.25);
    r[2].q[1] = JointPos::from_f64(-0.75);
    r[3].arm[3] = (1.0 * Q24) as i32;
    let mut s = spec(r.clone());
    s.damping_low_pass = 3855;
    s.joints[1].damping = 3277;
    s.joints[2].damping = u16::MAX;
    let bytes = encode(&s).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    assert_eq!(plan.rows(), 5);
    assert_eq!(plan.damping_low_pass(), 3855);
    assert_eq!(plan.period_us(), 10_000);
    assert_eq!(plan.fingerprint(), [7; 16]);
    assert_eq!(plan.kit(), &[channel(); 4]);
    assert_eq!(plan.joints(), &s.joints);
    for (k, row) in r.iter().enumerate() {
        assert_eq!(plan.row(k as u32), Some(*row));
    }
    assert_eq!(plan.row(5), None);
}

#[test]
fn kit_counts_read_as_positions_and_implausible_counts_are_refused() {
    let c = channel();
    // 100 counts of 1e-4 rad above zero: 0.01 rad = 655.36 in Q16
    assert_eq!(c.position(KIT_FULL_SCALE / 2 + 100).unwrap().raw(), 655);
    assert_eq!(c.position(KIT_FULL_SCALE / 2 - 100).unwrap().raw(), -655);
    // a broken wire reads 0, a short full scale
    assert_eq!(c.position(0), None);
    assert_eq!(c.position(KIT_FULL_SCALE), None);
    assert!(c.position(100).is_some() && c.position(99).is_none());
}

#[test]
fn the_feed_forward_is_the_valve_inverse_by_hand() {
    // on the plan (e = 0): w = arm·v = 0.25 m/rad × 0.4 rad/s = 0.1 m/s;
    // opening 2 per m/s × 0.1 = 0.2; u = 0.2 + 0.2 × (1 − 0.2) = 0.36
    let bytes = encode(&spec(rows(3, 0.4, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let mut t = Tracker::new();
    let u = t
        .step(&plan, &[counts_at(0.0); 4], &PRESSURES_AT_REST)
        .unwrap();
    let overlap = (0.2 * 32767.0_f64).round();
    let expected = overlap + 0.2 * (32767.0 - overlap);
    for c in u {
        assert!(
            (f64::from(c.raw()) - expected).abs() <= 1.0,
            "{c:?} against {expected}"
        );
    }
    // retracting: 3 per m/s × 0.1 = 0.3 opening, negative command
    let bytes = encode(&spec(rows(3, -0.4, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let u = Tracker::new()
        .step(&plan, &[counts_at(0.0); 4], &PRESSURES_AT_REST)
        .unwrap();
    let expected = -(overlap + 0.3 * (32767.0 - overlap));
    assert!(
        u.iter()
            .all(|c| (f64::from(c.raw()) - expected).abs() <= 1.0),
        "{u:?} against {expected}"
    );
    // no velocity, no error: neutral (the inverse does not jump the overlap)
    let bytes = encode(&spec(rows(3, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let u = Tracker::new()
        .step(&plan, &[counts_at(0.0); 4], &PRESSURES_AT_REST)
        .unwrap();
    assert_eq!(u, [ValveCommand::NEUTRAL; 4]);
}

#[test]
fn the_integral_accumulates_the_error_and_stops_at_its_limit() {
    // a steady error of 0.01 rad: after k ticks I = 0.01 × 0.01 s × k, the
    // commanded velocity 5 × 0.01 + 6 × I; the limit 0.5 rad·s binds
    // after 5,000 ticks (an arm of 0.1 keeps the valve below full opening,
    // where the anti-windup would hold the integral)
    let n = 6_000;
    let bytes = encode(&spec(rows(n, 0.0, 0.1))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let mut t = Tracker::new();
    let counts = [counts_at(-0.01); 4];
    let mut last = [ValveCommand::NEUTRAL; 4];
    for k in 1..=n {
        last = t.step(&plan, &counts, &PRESSURES_AT_REST).unwrap();
        // the kit reads −0.01 rad as −655 / 65536
        let e = 655.0 / Q16;
        let integral = (e * 0.01 * k as f64).min(0.5);
        let v = 5.0 * e + 6.0 * integral;
        let opening = 0.1 * v * 2.0_f64;
        let overlap = (0.2 * 32767.0_f64).round();
        let expected = overlap + opening * (32767.0 - overlap);
        assert!(
            (f64::from(last[0].raw()) - expected).abs() <= 2.0,
            "tick {k}: {:?} against {expected}",
            last[0]
        );
    }
    // at the limit: v = 0.05 + 3 = 3.05 rad/s, opening 0.61
    let overlap = (0.2 * 32767.0_f64).round();
    let at_limit = overlap + 0.61 * (32767.0 - overlap);
    assert!((f64::from(last[0].raw()) - at_limit).abs() <= 2.0);
    assert_eq!(
        t.step(&plan, &counts, &PRESSURES_AT_REST),
        Err(TrackingFault::Finished)
    );
}

#[test]
fn the_integral_is_held_while_the_valve_is_at_full_scale() {
    // arm 0.25: the command reaches full opening when 0.25 × 2 × (5e +
    // 6I) = 1 with I = e × 0.01 s × k, e = 655 / 2¹⁶ rad (the kit's
    // −0.01): k ≥ (2 − 5e) / (0.06e) = 3,251.8, tick 3,252, I = 0.32502
    // rad·s; from then the integral is held. Back on the plan after 4,000
    // ticks, v = 6 × 0.32502 = 1.950 rad/s: opening 0.975, below full
    // scale (integrated on, I would be 0.39978: v = 2.399, the valve still
    // wide open)
    let bytes = encode(&spec(rows(4_001, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let mut t = Tracker::new();
    let mut first_full = None;
    for k in 1..=4_000u32 {
        let u = t
            .step(&plan, &[counts_at(-0.01); 4], &PRESSURES_AT_REST)
            .unwrap();
        if u[0].raw() == ValveCommand::FULL_SCALE && first_full.is_none() {
            first_full = Some(k);
        }
    }
    assert_eq!(first_full, Some(3_252));
    let u = t
        .step(&plan, &[counts_at(0.0); 4], &PRESSURES_AT_REST)
        .unwrap();
    let overlap = (0.2 * 32767.0_f64).round();
    let held = 655.0 / Q16 * 0.01 * 3_252.0;
    let expected = overlap + 0.25 * 2.0 * 6.0 * held * (32767.0 - overlap);
    assert!(
        (f64::from(u[0].raw()) - expected).abs() <= 2.0,
        "{:?} against {expected}",
        u[0]
    );
}

#[test]
fn a_following_error_or_an_implausible_kit_reading_stops_the_session() {
    let bytes = encode(&spec(rows(3, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    // 0.1 rad is the limit: 0.0999 tracks, 0.1001 stops
    let mut counts = [counts_at(0.0); 4];
    counts[2] = counts_at(0.0999);
    assert!(Tracker::new()
        .step(&plan, &counts, &PRESSURES_AT_REST)
        .is_ok());
    counts[2] = counts_at(0.1001);
    assert!(matches!(
        Tracker::new().step(&plan, &counts, &PRESSURES_AT_REST),
        Err(TrackingFault::FollowingError { joint: 2, error }) if error < 0
    ));
    let mut counts = [counts_at(0.0); 4];
    counts[1] = 0;
    assert_eq!(
        Tracker::new().step(&plan, &counts, &PRESSURES_AT_REST),
        Err(TrackingFault::KitSensorOutOfRange {
            channel: 1,
            counts: 0
        })
    );
}

#[test]
fn a_bad_plan_is_refused_naming_what_is_wrong() {
    let good = encode(&spec(rows(3, 0.1, 0.25))).unwrap();
    assert_eq!(
        TrackingPlan::parse(&good[..100])
            .err()
            .map(|e| matches!(e, PlanError::Length { .. })),
        Some(true)
    );
    let mut b = good.clone();
    b[0] = b'X';
    assert_eq!(TrackingPlan::parse(&b).err(), Some(PlanError::BadMagic));
    // version 1 (before the damping) is refused, not read as undamped
    let mut b = good.clone();
    b[4] = 1;
    assert_eq!(
        TrackingPlan::parse(&b).err(),
        Some(PlanError::UnsupportedVersion { found: 1 })
    );
    let mut b = good.clone();
    b.push(0);
    assert!(matches!(
        TrackingPlan::parse(&b),
        Err(PlanError::Length { .. })
    ));
    let mut too_fast = spec(rows(3, 0.1, 0.25));
    too_fast.rows[1].v[3] = 5 << 16;
    assert_eq!(
        encode(&too_fast).err(),
        Some(PlanError::OutOfBounds {
            field: "planned velocity",
            joint: 3
        })
    );
    let mut no_limit = spec(rows(3, 0.1, 0.25));
    no_limit.joints[0].following_error = 0;
    assert_eq!(
        encode(&no_limit).err(),
        Some(PlanError::OutOfBounds {
            field: "following-error limit",
            joint: 0
        })
    );
    let mut one_row = spec(rows(1, 0.1, 0.25));
    one_row.rows.truncate(1);
    assert_eq!(
        encode(&one_row).err(),
        Some(PlanError::RowCount { found: 1 })
    );
}

/// Readings with actuator `j`'s chambers `a` and `b` counts apart around
/// 1,000 counts, every other channel at rest.
fn pressures_with(j: usize, a: u16, b: u16) -> SensorReadings {
    let mut r = PRESSURES_AT_REST;
    r.counts[2 * j] = a;
    r.counts[2 * j + 1] = b;
    r
}

/// A plan at rest (no velocity, no error: the feed-forward and PI give
/// neutral) with joint 1 damped at 0.05 of full scale per MPa and the
/// low-pass coefficient 3855 / 2¹⁶ (about 1 Hz at 100 Hz: 1 − e^(−2π·0.01)
/// = 0.0609 would be exact; any value does for these checks).
fn damped_spec(n: usize) -> PlanSpec {
    let mut s = spec(rows(n, 0.0, 0.25));
    s.damping_low_pass = 3855;
    s.joints[1].damping = 3277;
    s
}

#[test]
fn a_steady_pressure_is_not_fed_back_whatever_its_level() {
    // the load's static ΔP (here 0 and 10.7 MPa across the chambers) is
    // what the low-pass keeps: the damping term is zero on every tick
    let bytes = encode(&damped_spec(50)).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    for (a, b) in [(1000, 1000), (2000, 600)] {
        let mut t = Tracker::new();
        for _ in 0..50 {
            let u = t
                .step(&plan, &[counts_at(0.0); 4], &pressures_with(1, a, b))
                .unwrap();
            assert_eq!(u, [ValveCommand::NEUTRAL; 4]);
        }
    }
}

#[test]
fn a_pressure_step_is_damped_by_hand_and_decays_with_the_low_pass() {
    // ΔP steps by 131 counts (999.7 kPa on the reference transducer) after
    // the first tick. With L the low-pass and α = 3855 / 2¹⁶, tick k ≥ 1
    // after the step has ΔP − L = S·(1 − α)^k, and the command is
    // −D·(ΔP − L) = −(3277 / 2¹⁶ full scale per MPa) × that × 32767
    let bytes = encode(&damped_spec(40)).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let dp = |a: u16, b: u16| {
        f64::from(
            SensorCalibration::REFERENCE
                .differential_pressures(&pressures_with(1, a, b), &crane_core::PLAIN_DP)[1]
                .raw(),
        )
    };
    let step = dp(1131, 1000) - dp(1000, 1000);
    assert!((step - 999_700.0).abs() < 200.0, "{step}");
    let mut t = Tracker::new();
    let u0 = t
        .step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 1000, 1000))
        .unwrap();
    assert_eq!(u0, [ValveCommand::NEUTRAL; 4]);
    let alpha = 3855.0 / Q16;
    let gain = 3277.0 / Q16 / 1e6 * 32767.0;
    let mut previous = f64::NEG_INFINITY;
    for k in 1..40 {
        let u = t
            .step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 1131, 1000))
            .unwrap();
        let expected = -gain * step * (1.0 - alpha).powi(k);
        // the low-pass is rounded to Q16 Pa each tick, the term to 1 LSB
        assert!(
            (f64::from(u[1].raw()) - expected).abs() <= 1.0,
            "tick {k}: {:?} against {expected}",
            u[1]
        );
        // a rising ΔP closes the valve a little (u < 0), less each tick
        assert!(u[1].raw() < 0 && f64::from(u[1].raw()) >= previous);
        previous = f64::from(u[1].raw());
        // the undamped joints stay neutral
        assert_eq!([u[0], u[2], u[3]], [ValveCommand::NEUTRAL; 3]);
    }
}

#[test]
fn the_damping_adds_to_the_feed_forward_and_clamps_at_full_scale() {
    // planned 0.4 rad/s: the feed-forward alone is 0.36 of full scale
    // (`the_feed_forward_is_the_valve_inverse_by_hand`); a ΔP falling by
    // 10 MPa at the largest gain (≈ 1 full scale per MPa) asks for far
    // more than the rest of the stroke: the command clamps at +full scale
    let mut s = spec(rows(3, 0.4, 0.25));
    s.damping_low_pass = 3855;
    s.joints[1].damping = u16::MAX;
    let bytes = encode(&s).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let mut t = Tracker::new();
    let first = t
        .step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 2000, 600))
        .unwrap();
    let overlap = (0.2 * 32767.0_f64).round();
    let feed_forward = overlap + 0.2 * (32767.0 - overlap);
    assert!((f64::from(first[1].raw()) - feed_forward).abs() <= 1.0);
    let u = t
        .step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 700, 600))
        .unwrap();
    assert_eq!(u[1].raw(), ValveCommand::FULL_SCALE);
    assert!((f64::from(u[0].raw()) - feed_forward).abs() <= 1.0);
}

#[test]
fn a_damped_joint_stops_on_a_broken_pressure_wire_an_undamped_one_ignores_it() {
    let bytes = encode(&damped_spec(3)).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    // joint 1's chamber B (channel 3) open: below 205 counts
    assert_eq!(
        Tracker::new().step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 1000, 0)),
        Err(TrackingFault::PressureSensorOutOfRange {
            channel: 3,
            counts: 0
        })
    );
    // chamber A shorted: above 3890
    assert_eq!(
        Tracker::new().step(&plan, &[counts_at(0.0); 4], &pressures_with(1, 4000, 1000)),
        Err(TrackingFault::PressureSensorOutOfRange {
            channel: 2,
            counts: 4000
        })
    );
    // joint 3 is not damped: its channels are not read
    assert!(Tracker::new()
        .step(&plan, &[counts_at(0.0); 4], &pressures_with(3, 0, 4095))
        .is_ok());
}

proptest! {
    #[test]
    fn any_changed_byte_is_refused(at in 0usize..(176 + 3 * 48 + 4), bit in 0u8..8) {
        let mut b = encode(&spec(rows(3, 0.1, 0.25))).unwrap();
        b[at] ^= 1 << bit;
        prop_assert!(TrackingPlan::parse(&b).is_err());
    }

    /// The command is the f64 control law evaluated on the same fixed-point
    /// inputs, within the rounding the integer law makes: the kit position
    /// (½ LSB of Q16), the P term (K_p·½ + ½ LSB of Q16 velocity), the I
    /// term (K_i·dt·½ + ½), the arm product and the opening (½ LSB of Q24
    /// each), all carried through the valve inverse's slope |arm|·k·(full
    /// − overlap), and the command's own ½ LSB.
    #[test]
    fn the_tracker_is_the_control_law(
        v in -2.0f64..2.0, arm in -0.5f64..0.5, q in -0.05f64..0.05,
    ) {
        let bytes = encode(&spec(rows(2, v, arm))).unwrap();
        let plan = TrackingPlan::parse(&bytes).unwrap();
        let counts = counts_at(q);
        let u = Tracker::new().step(&plan, &[counts; 4], &PRESSURES_AT_REST).unwrap();
        let row = plan.row(0).unwrap();
        let q_kit = (f64::from(counts) - f64::from(KIT_FULL_SCALE / 2)) * 1e-4;
        let e = -q_kit;
        let v_cmd = f64::from(row.v[0]) / Q16 + 5.0 * e + 6.0 * e * 0.01;
        let w = f64::from(row.arm[0]) / Q24 * v_cmd;
        let overlap = (0.2 * 32767.0_f64).round();
        let expected = if w.abs() < 2.0 / Q16 {
            None
        } else {
            let opening = (w.abs() * if w > 0.0 { 2.0 } else { 3.0 }).min(1.0);
            Some(w.signum() * (overlap + opening * (32767.0 - overlap)))
        };
        let velocity_lsb = 0.5 * 5.0 + 0.5 + 0.5 * 6.0 * 0.01 + 0.5;
        let k = if w > 0.0 { 2.0 } else { 3.0 };
        let bound = 0.5
            + (32767.0 - overlap) * (k * (arm.abs() * velocity_lsb / Q16 + 0.5 / Q24) + 0.5 / Q24);
        match expected {
            Some(x) => prop_assert!((f64::from(u[0].raw()) - x).abs() <= bound, "{:?} against {} (bound {})", u[0], x, bound),
            // |w| below 2 LSB of Q16 m/s, where the rounding may flip its
            // sign: a command just beyond the overlap, either way
            None => prop_assert!(
                f64::from(u[0].raw().unsigned_abs())
                    <= overlap + (32767.0 - overlap) * 3.0 * 2.0 / Q16 + bound
            ),
        }
    }
}
