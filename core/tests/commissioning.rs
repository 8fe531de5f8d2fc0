//! The commissioning plan and the tracker against hand-derived values, an
//! `f64` evaluation of the same control law, and the format's refusals.

use crane_core::commissioning::encode::{encode, PlanSpec};
use crane_core::commissioning::{
    JointTracking, KitChannel, PlanError, PlanRow, Tracker, TrackingFault, TrackingPlan,
    KIT_FULL_SCALE,
};
use crane_core::{JointPos, ValveCommand};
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

/// The counts a channel reads at position `q` [rad].
fn counts_at(q: f64) -> u16 {
    (f64::from(KIT_FULL_SCALE / 2) + q / 1e-4).round() as u16
}

#[test]
fn a_plan_round_trips() {
    let mut r = rows(5, 0.3, 0.25);
    r[2].q[1] = JointPos::from_f64(-0.75);
    r[3].arm[3] = (1.0 * Q24) as i32;
    let s = spec(r.clone());
    let bytes = encode(&s).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    assert_eq!(plan.rows(), 5);
    assert_eq!(plan.period_us(), 10_000);
    assert_eq!(plan.fingerprint(), [7; 16]);
    assert_eq!(plan.kit(), &[channel(); 4]);
    assert_eq!(plan.joints(), &[joint(); 4]);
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
    let u = t.step(&plan, &[counts_at(0.0); 4]).unwrap();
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
    let u = Tracker::new().step(&plan, &[counts_at(0.0); 4]).unwrap();
    let expected = -(overlap + 0.3 * (32767.0 - overlap));
    assert!(
        u.iter()
            .all(|c| (f64::from(c.raw()) - expected).abs() <= 1.0),
        "{u:?} against {expected}"
    );
    // no velocity, no error: neutral (the inverse does not jump the overlap)
    let bytes = encode(&spec(rows(3, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let u = Tracker::new().step(&plan, &[counts_at(0.0); 4]).unwrap();
    assert_eq!(u, [ValveCommand::NEUTRAL; 4]);
}

#[test]
fn the_integral_accumulates_the_error_and_stops_at_its_limit() {
    // a steady error of 0.01 rad: after k ticks I = 0.01 × 0.01 s × k, the
    // commanded velocity 5 × 0.01 + 6 × I; the limit 0.5 rad·s binds
    // after 5,000 ticks
    let n = 6_000;
    let bytes = encode(&spec(rows(n, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    let mut t = Tracker::new();
    let counts = [counts_at(-0.01); 4];
    let mut last = [ValveCommand::NEUTRAL; 4];
    for k in 1..=n {
        last = t.step(&plan, &counts).unwrap();
        // the kit reads −0.01 rad as −655 / 65536
        let e = 655.0 / Q16;
        let integral = (e * 0.01 * k as f64).min(0.5);
        let v = 5.0 * e + 6.0 * integral;
        let opening = (0.25 * v * 2.0_f64).min(1.0);
        let overlap = (0.2 * 32767.0_f64).round();
        let expected = overlap + opening * (32767.0 - overlap);
        assert!(
            (f64::from(last[0].raw()) - expected).abs() <= 2.0,
            "tick {k}: {:?} against {expected}",
            last[0]
        );
    }
    // at the limit: v = 0.05 + 3 = 3.05 rad/s, opening saturated at 1
    assert_eq!(last[0].raw(), ValveCommand::FULL_SCALE);
    assert_eq!(t.step(&plan, &counts), Err(TrackingFault::Finished));
}

#[test]
fn a_following_error_or_an_implausible_kit_reading_stops_the_session() {
    let bytes = encode(&spec(rows(3, 0.0, 0.25))).unwrap();
    let plan = TrackingPlan::parse(&bytes).unwrap();
    // 0.1 rad is the limit: 0.0999 tracks, 0.1001 stops
    let mut counts = [counts_at(0.0); 4];
    counts[2] = counts_at(0.0999);
    assert!(Tracker::new().step(&plan, &counts).is_ok());
    counts[2] = counts_at(0.1001);
    assert!(matches!(
        Tracker::new().step(&plan, &counts),
        Err(TrackingFault::FollowingError { joint: 2, error }) if error < 0
    ));
    let mut counts = [counts_at(0.0); 4];
    counts[1] = 0;
    assert_eq!(
        Tracker::new().step(&plan, &counts),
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
    let mut b = good.clone();
    b[4] = 2;
    assert_eq!(
        TrackingPlan::parse(&b).err(),
        Some(PlanError::UnsupportedVersion { found: 2 })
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
        let u = Tracker::new().step(&plan, &[counts; 4]).unwrap();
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
