//! `Controller::step`: every state transition, stop and dead-man release
//! mid-motion, every fault, the player's interpolation against an f64
//! reference (within 1 LSB), the estimator against an f64 reference, and
//! random inputs that never panic and never open a valve outside `Running`.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

mod common;

use crane_core::encode::{encode, TableSpec};
use crane_core::estimator::estimate;
use crane_core::{
    Celsius, ConfigError, Controller, Fault, JointPos, Kilograms, MotionTable, OperatorInputs,
    Pascal, SafetyLimits, SensorCalibration, SensorReadings, State, ValveCommand,
};
use proptest::prelude::*;

use common::{controller, readings, ENABLE, MPA, NONE, RESET, START};

/// ΔP that makes the fixture's estimator follow its nominal motion at
/// `sample` (see common::spec: s = 2k/45 in segment 0, 2k/45 − 1 in 1).
fn consistent_dp(sample: u32) -> f64 {
    let s = 2.0 * f64::from(sample) / 45.0;
    if sample < 25 {
        (2.0 + 4.0 * s.min(1.0)) * MPA
    } else {
        (1.0 + 4.0 * (s - 1.0).min(1.0)) * MPA
    }
}

/// Idle → Armed → Running (first sample played on the start tick).
fn start_run(c: &mut Controller<'_>) {
    let r = readings(consistent_dp(0));
    assert_eq!(c.step(&r, NONE).status.state, State::Idle);
    assert_eq!(c.step(&r, ENABLE).status.state, State::Armed);
    let out = c.step(&r, START);
    assert_eq!(out.status.state, State::Running, "{:?}", out.status);
}

fn neutral() -> [ValveCommand; 4] {
    [ValveCommand::NEUTRAL; 4]
}

#[test]
fn idle_arms_only_with_enable_and_disarms_on_release() {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    let r = readings(consistent_dp(0));
    for _ in 0..3 {
        let out = c.step(&r, NONE);
        assert_eq!(out.status.state, State::Idle);
        assert_eq!(out.valves, neutral());
    }
    // stop held blocks arming
    assert_eq!(
        c.step(
            &r,
            OperatorInputs {
                stop: true,
                ..ENABLE
            }
        )
        .status
        .state,
        State::Idle
    );
    assert_eq!(c.step(&r, ENABLE).status.state, State::Armed);
    assert_eq!(c.step(&r, ENABLE).valves, neutral());
    assert_eq!(c.step(&r, NONE).status.state, State::Idle);
    // the estimate at the start is shown while idle or armed
    let out = c.step(&r, NONE);
    let est = out.status.estimate.unwrap();
    assert!(est.joints[1].abs_diff(JointPos::from_f64(1.0)) <= 1);
}

#[test]
fn start_needs_a_rising_edge_after_arming() {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    let r = readings(consistent_dp(0));
    // start held from before enable: arming happens, no run
    assert_eq!(
        c.step(
            &r,
            OperatorInputs {
                enable: false,
                start: true,
                ..NONE
            }
        )
        .status
        .state,
        State::Idle
    );
    assert_eq!(c.step(&r, START).status.state, State::Armed);
    assert_eq!(c.step(&r, START).status.state, State::Armed);
    assert_eq!(c.step(&r, ENABLE).status.state, State::Armed);
    assert_eq!(c.step(&r, START).status.state, State::Running);
}

#[test]
fn full_run_plays_every_sample_then_finishes_and_holds_until_reset() {
    let spec = common::spec();
    let bytes = encode(&spec).unwrap();
    let mut c = controller(&bytes);
    let r0 = readings(consistent_dp(0));
    c.step(&r0, NONE);
    c.step(&r0, ENABLE);
    for k in 0..50u32 {
        let out = c.step(
            &readings(consistent_dp(k)),
            if k == 0 { START } else { ENABLE },
        );
        assert_eq!(
            out.status.state,
            State::Running,
            "sample {k}: {:?}",
            out.status
        );
        assert_eq!(out.status.sample, k);
        // the supervision's nominal, kept for the commissioning plays
        assert_eq!(c.judged_nominal(), c.nominal_position(k), "sample {k}");
        assert_eq!(out.valves, spec.valve_commands[k as usize], "sample {k}");
        assert!(out.status.estimate.is_some());
        assert_eq!(out.status.fault, None);
    }
    let out = c.step(&readings(consistent_dp(49)), ENABLE);
    assert_eq!(out.status.state, State::Finished);
    assert_eq!(out.valves, neutral());
    for inputs in [ENABLE, START, NONE] {
        assert_eq!(c.step(&r0, inputs).status.state, State::Finished);
    }
    assert_eq!(c.step(&r0, RESET).status.state, State::Idle);
}

fn run_then(
    inputs: OperatorInputs,
    sensors: SensorReadings,
) -> (Controller<'static>, crane_core::StepOutput) {
    let bytes: &'static [u8] = Box::leak(common::bytes().into_boxed_slice());
    let mut c = controller(bytes);
    start_run(&mut c);
    for k in 1..10 {
        let out = c.step(&readings(consistent_dp(k)), ENABLE);
        assert_eq!(out.status.state, State::Running);
        assert_ne!(out.valves, neutral());
    }
    let out = c.step(&sensors, inputs);
    (c, out)
}

#[test]
fn stop_mid_motion_neutralizes_on_the_same_tick_and_latches() {
    let (mut c, out) = run_then(
        OperatorInputs {
            stop: true,
            ..ENABLE
        },
        readings(consistent_dp(10)),
    );
    assert_eq!(out.valves, neutral());
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.status.fault, Some(Fault::OperatorStop));
    // releasing stop and pressing start does not resume
    let r = readings(consistent_dp(10));
    assert_eq!(c.step(&r, START).status.state, State::Aborted);
    assert_eq!(c.step(&r, ENABLE).valves, neutral());
    let out = c.step(&r, RESET);
    assert_eq!((out.status.state, out.status.fault), (State::Idle, None));
}

#[test]
fn dead_man_release_mid_motion_neutralizes_on_the_same_tick() {
    let (_, out) = run_then(NONE, readings(consistent_dp(10)));
    assert_eq!(out.valves, neutral());
    assert_eq!(out.status.fault, Some(Fault::DeadManReleased));
}

#[test]
fn open_wire_and_short_abort_a_run() {
    let mut r = readings(consistent_dp(10));
    r.counts[6] = 3; // open wire on actuator 3, chamber A
    let (_, out) = run_then(ENABLE, r);
    assert_eq!(out.valves, neutral());
    assert_eq!(
        out.status.fault,
        Some(Fault::SensorOutOfRange {
            channel: 6,
            counts: 3
        })
    );
    let mut r = readings(consistent_dp(10));
    r.counts[1] = 4095; // short on actuator 0, chamber B
    let (_, out) = run_then(ENABLE, r);
    assert_eq!(
        out.status.fault,
        Some(Fault::SensorOutOfRange {
            channel: 1,
            counts: 4095
        })
    );
}

/// With the firmware's limits (2.5 MPa per tick, 327 counts of the
/// reference transducer): a chamber reading that moves by 2 MPa in one tick
/// runs on, one that jumps by 3 MPa (a 5 MPa spike's half) aborts on that
/// tick with the channel and its reading, valves neutral.
#[test]
fn a_reading_that_jumps_aborts_on_the_tick() {
    let bytes = common::bytes();
    let table = MotionTable::parse(&bytes).unwrap();
    let mut c = Controller::new(table, 10_000).unwrap();
    start_run(&mut c);
    let calibration = SensorCalibration::REFERENCE;
    let mut r = readings(consistent_dp(1));
    r.counts[5] = calibration.to_counts(5.0 * MPA + 2.0 * MPA);
    let out = c.step(&r, ENABLE);
    assert_eq!(out.status.state, State::Running, "{:?}", out.status);
    let base = readings(consistent_dp(2));
    let mut spike = base;
    spike.counts[5] = r.counts[5] + calibration.to_counts(3.0 * MPA) - calibration.zero_counts;
    let out = c.step(&spike, ENABLE);
    assert_eq!(out.valves, neutral());
    assert_eq!(
        out.status.fault,
        Some(Fault::SensorJump {
            channel: 5,
            counts: spike.counts[5]
        })
    );
}

#[test]
fn sensor_fault_blocks_arming_and_aborts_when_armed() {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    let mut bad = readings(consistent_dp(0));
    bad.counts[0] = 0;
    let out = c.step(&bad, ENABLE);
    assert_eq!(out.status.state, State::Idle);
    assert_eq!(
        out.status.fault,
        Some(Fault::SensorOutOfRange {
            channel: 0,
            counts: 0
        })
    );
    // fault clears when the reading recovers, then arming works
    let good = readings(consistent_dp(0));
    assert_eq!(c.step(&good, ENABLE).status.state, State::Armed);
    let out = c.step(&bad, ENABLE);
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.valves, neutral());
}

#[test]
fn differential_pressure_outside_the_allowed_range_aborts() {
    let mut spec = common::spec();
    spec.dp_allowed[1] = (Pascal::from_raw(0), Pascal::from_raw(8_000_000));
    let bytes = encode(&spec).unwrap();
    let mut c = controller(&bytes);
    start_run(&mut c);
    let out = c.step(&readings(9.0 * MPA), ENABLE);
    assert_eq!(out.valves, neutral());
    match out.status.fault {
        Some(Fault::PressureOutOfRange { actuator: 1, dp }) => {
            assert!((dp.to_mpa() - 9.0).abs() < 0.01)
        }
        other => panic!("{other:?}"),
    }
}

/// Runs the fixture with a q2 growth limit of `growth_limit` rad (0: not
/// judged) and the inner-boom ΔP `offset_mpa(k)` above the nominal at
/// sample k (from the start check on): the final status.
fn run_with_dp_offset(growth_limit: f64, offset_mpa: impl Fn(u32) -> f64) -> crane_core::Status {
    let mut spec = common::spec();
    spec.max_deviation_growth = [0.0, growth_limit, 0.0, 0.0].map(JointPos::from_f64);
    let bytes = encode(&spec).unwrap();
    let mut c = controller(&bytes);
    let at = |k: u32| readings(consistent_dp(k.min(49)) + offset_mpa(k) * MPA);
    c.step(&at(0), NONE);
    c.step(&at(0), ENABLE);
    assert_eq!(c.step(&at(0), START).status.state, State::Running);
    let mut last = None;
    for k in 1..60u32 {
        let out = c.step(&at(k), ENABLE);
        last = Some(out.status);
        if out.status.state != State::Running {
            break;
        }
    }
    last.unwrap()
}

/// The deviation-growth rule. The fixture's inner-boom ΔP moves the q2
/// estimate by about 0.0375 rad per MPa (0.4 MPa: 0.015 rad, under the
/// 0.05 rad deviation limit). A constant 0.4 MPa from the start (a start
/// offset) does not grow: with a 0.02 rad growth limit the run finishes.
/// One growing by 0.04 MPa per sample (a valve falling behind) passes the
/// growth limit at sample 14 and aborts with `DeviationGrew` once the
/// debounce (3 ticks) is over; without the growth rule the same run goes
/// on until the absolute deviation limit stops it later (the telescope's
/// estimate, which the fixture moves 1.66 times as much, reaches its
/// 0.05 m first).
#[test]
fn a_deviation_that_grows_along_the_motion_aborts_before_the_limit() {
    let offset = run_with_dp_offset(0.02, |_| 0.4);
    assert_eq!(offset.state, State::Finished, "{offset:?}");
    let growing = |k: u32| 0.04 * f64::from(k);
    let grew = run_with_dp_offset(0.02, growing);
    let unjudged = run_with_dp_offset(0.0, growing);
    match grew.fault {
        Some(Fault::DeviationGrew { joint: 1, growth }) => {
            let rad = f64::from(growth) / 65536.0;
            assert!(rad > 0.02 && rad < 0.03, "{rad}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        matches!(unjudged.fault, Some(Fault::DeviationExceeded { .. })),
        "{unjudged:?}"
    );
    assert!(
        grew.sample + 3 <= unjudged.sample,
        "{grew:?} / {unjudged:?}"
    );
}

#[test]
fn deviation_aborts_only_after_the_allowed_number_of_ticks() {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    start_run(&mut c);
    // 6 MPa at sample 1 estimates q2 = 1.15 rad against a nominal of ~1.007:
    // over the 0.05 rad limit. Three ticks are allowed (deviation_ticks = 3).
    let bad = readings(6.0 * MPA);
    for k in 1..=3 {
        let out = c.step(&bad, ENABLE);
        assert_eq!(out.status.state, State::Running, "tick {k}");
    }
    // a good tick resets the count
    assert_eq!(
        c.step(&readings(consistent_dp(4)), ENABLE).status.state,
        State::Running
    );
    for _ in 0..3 {
        assert_eq!(c.step(&bad, ENABLE).status.state, State::Running);
    }
    let out = c.step(&bad, ENABLE);
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.valves, neutral());
    match out.status.fault {
        // at sample 8 the inner boom is 0.097 rad off, the first joint over
        // its 0.05 limit (the telescope, 0.161 m off, is over it too)
        Some(Fault::DeviationExceeded {
            joint: 1,
            deviation,
        }) => {
            let m = f64::from(deviation) / 65536.0;
            assert!((m - 0.097).abs() < 1e-3, "{m}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn start_outside_the_tolerance_is_refused() {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    let r = readings(6.0 * MPA); // estimate q2 = 1.15 rad, initial 1.0, tolerance 0.05
    c.step(&r, ENABLE);
    let out = c.step(&r, START);
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.valves, neutral());
    match out.status.fault {
        Some(Fault::StartOutOfTolerance {
            joint: 1,
            deviation,
        }) => {
            assert!((f64::from(deviation) / 65536.0 - 0.15).abs() < 1e-3);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn configuration_errors() {
    let bytes = common::bytes();
    let t = MotionTable::parse(&bytes).unwrap();
    let e = Controller::new(t.clone(), 20_000).unwrap_err();
    assert_eq!(
        e,
        ConfigError::PeriodLongerThanTable {
            period_us: 20_000,
            table_period_us: 10_000
        }
    );
    assert_eq!(
        e.to_string(),
        "controller period 20000 µs is longer than the table period 10000 µs"
    );
    let e = Controller::new(t, 50).unwrap_err();
    assert_eq!(
        e.to_string(),
        "controller period 50 µs is outside 100 µs … 1 s"
    );
}

#[test]
fn same_inputs_same_outputs() {
    let bytes = common::bytes();
    let (mut a, mut b) = (controller(&bytes), controller(&bytes));
    for k in 0..80u32 {
        let r = readings(consistent_dp(k.saturating_sub(2)) + f64::from(k % 3) * 1e4);
        let inputs = if k == 2 { START } else { ENABLE };
        assert_eq!(a.step(&r, inputs), b.step(&r, inputs));
    }
}

/// f64 reference of the player: a + (b − a)·frac.
fn reference_command(spec: &TableSpec, t_us: u64, valve: usize) -> f64 {
    let p = u64::from(spec.table_period_us);
    let i = (t_us / p) as usize;
    let frac = (t_us % p) as f64 / p as f64;
    let a = f64::from(spec.valve_commands[i][valve].raw());
    let b = spec
        .valve_commands
        .get(i + 1)
        .map_or(a, |r| f64::from(r[valve].raw()));
    a + (b - a) * frac
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Interpolated playback at a controller period shorter than the table
    /// period is within 1 LSB of the f64 reference at every tick, and the
    /// run ends exactly after the last sample.
    #[test]
    fn interpolation_within_one_lsb(
        commands in proptest::collection::vec(proptest::array::uniform4(-32767i16..=32767), 2..40),
        period_us in 100u32..=10_000,
    ) {
        let mut spec = common::spec();
        let n = commands.len();
        spec.valve_commands = commands.iter().map(|r| r.map(ValveCommand::from_raw)).collect();
        spec.nominal_stride = 1;
        spec.nominal = vec![spec.initial; n];
        spec.nominal_dp = vec![[Pascal::from_raw(0); 4]; n];
        common::segs(&mut spec).clear();
        let bytes = encode(&spec).unwrap();
        // random commands step by up to full scale: the interpolation math
        // is under test here, not the firmware's valve-step limit
        let mut c = Controller::with_limits(
            MotionTable::parse(&bytes).unwrap(),
            period_us,
            &SafetyLimits::UNBOUNDED,
        )
        .unwrap();
        let r = readings(2.0 * MPA);
        c.step(&r, ENABLE);
        let mut tick = 0u64;
        loop {
            let out = c.step(&r, if tick == 0 { START } else { ENABLE });
            let t_us = tick * u64::from(period_us);
            if t_us > (n as u64 - 1) * 10_000 {
                prop_assert_eq!(out.status.state, State::Finished);
                break;
            }
            prop_assert_eq!(out.status.state, State::Running);
            for v in 0..4 {
                let reference = reference_command(&spec, t_us, v);
                let got = f64::from(out.valves[v].raw());
                prop_assert!((got - reference).abs() <= 1.0, "tick {} valve {}: {} vs {}", tick, v, got, reference);
            }
            tick += 1;
        }
    }

    /// The fixed-point estimator against eq. (15) in f64, over random
    /// segments and pressures, with control points up to the format's limit
    /// ±64: within the bound derived in FORMAT.md ("Estimator accuracy"),
    /// 2⁻¹⁷ + (spread/2)·N(N+1)·2⁻³⁰ + N·spread·2⁻³⁰ (the reference shares
    /// the Q16 rounding of the control points).
    #[test]
    fn estimator_matches_f64_reference(
        order in 0usize..=8,
        scale in prop_oneof![Just(8.0f64), Just(63.9)],
        unit_points in proptest::collection::vec(-1.0f64..1.0, 36),
        dp_low in -20e6f64..10e6,
        span in 1e4f64..20e6,
        dp in -30e6f64..30e6,
    ) {
        let mut spec = common::spec();
        let seg = &mut common::segs(&mut spec)[0];
        seg.dp_low = Pascal::from_raw(dp_low as i32);
        seg.dp_high = Pascal::from_raw((dp_low + span) as i32);
        let points: Vec<f64> = unit_points.iter().map(|u| u * scale).collect();
        seg.control_points = std::array::from_fn(|j| {
            (0..=order).map(|i| JointPos::from_f64(points[j * 9 + i])).collect()
        });
        let bytes = encode(&spec).unwrap();
        let table = MotionTable::parse(&bytes).unwrap();
        let segment = table.segments()[0];
        let mut dps = [Pascal::from_raw(0); 4];
        dps[1] = Pascal::from_raw(dp as i32);
        let est = estimate(&table, &segment, &dps, &spec.initial);
        let (lo, hi) = (f64::from(segment.dp_low.raw()), f64::from(segment.dp_high.raw()));
        let x = f64::from(dps[1].raw());
        let s = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
        prop_assert_eq!(est.out_of_domain != 0, x < lo || x > hi);
        for j in 0..4 {
            let cps: Vec<f64> = common::segs(&mut spec)[0].control_points[j].iter().map(|p| p.to_f64()).collect();
            let reference = common::bezier_f64(&cps, s);
            let err = (est.joints[j].to_f64() - reference).abs();
            let (n, spread) = (order as f64, 2.0 * scale);
            let bound = 2f64.powi(-17) + (spread / 2.0 * n * (n + 1.0) + n * spread) * 2f64.powi(-30);
            prop_assert!(err <= bound, "joint {} order {}: error {} > {}", j, order, err, bound);
        }
    }

    /// Random sensor readings and operator inputs over many ticks: no panic,
    /// valves neutral in every state but Running, and a run only from Armed.
    #[test]
    fn random_inputs_never_panic_and_keep_valves_safe(
        ticks in proptest::collection::vec((proptest::array::uniform8(0u16..4096), 0u8..32), 1..300),
    ) {
        let bytes = common::bytes();
        let mut c = controller(&bytes);
        let mut previous = State::Idle;
        for (counts, buttons) in ticks {
            let inputs = OperatorInputs {
                enable: buttons & 1 != 0,
                start: buttons & 2 != 0,
                stop: buttons & 4 != 0,
                reset: buttons & 8 != 0,
                slew_reference: buttons & 16 != 0,
                telescope_reference: buttons & 32 != 0,
            };
            let out = c.step(&SensorReadings { counts, oil_counts: 0 }, inputs);
            if out.status.state != State::Running {
                prop_assert_eq!(out.valves, neutral());
            }
            if out.status.state == State::Running && previous != State::Running {
                prop_assert_eq!(previous, State::Armed);
            }
            previous = out.status.state;
        }
    }
}

#[test]
fn external_abort_neutralizes_a_run_and_holds_until_reset() {
    let (mut c, _) = run_then(ENABLE, readings(consistent_dp(10)));
    let out = c.abort_external(Fault::DeadlineMissed);
    assert_eq!(out.valves, neutral());
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.status.fault, Some(Fault::DeadlineMissed));
    // the next tick stays aborted with the same reason
    let out = c.step(&readings(consistent_dp(11)), START);
    assert_eq!(out.valves, neutral());
    assert_eq!(out.status.fault, Some(Fault::DeadlineMissed));
    // a second external abort keeps the first reason
    let out = c.abort_external(Fault::OperatorStop);
    assert_eq!(out.status.fault, Some(Fault::DeadlineMissed));
    let out = c.step(&readings(consistent_dp(0)), RESET);
    assert_eq!((out.status.state, out.status.fault), (State::Idle, None));
}

/// Every table field that would loosen the firmware's safety limits is
/// refused by `Controller::new`, naming the field, on tables whose CRC is
/// correct (the encoder writes it). The fixture itself, inside every limit,
/// is accepted.
#[test]
fn a_table_may_only_tighten_the_firmware_limits() {
    let ok = encode(&common::spec()).unwrap();
    assert!(Controller::new(MotionTable::parse(&ok).unwrap(), 10_000).is_ok());
    type Loosen = fn(&mut TableSpec);
    let cases: [(&str, Loosen); 18] = [
        ("slew_reference_window", |s| {
            // no switch: the slew's start would go unchecked
            s.slew_reference_window = JointPos::from_raw(0)
        }),
        ("slew_reference_window", |s| {
            s.slew_reference_window = JointPos::from_f64(0.05)
        }),
        ("telescope_reference_window", |s| {
            // no switch: the telescope's start would go unchecked
            s.telescope_reference_window = JointPos::from_raw(0)
        }),
        ("telescope_reference_window", |s| {
            s.telescope_reference_window = JointPos::from_f64(0.05)
        }),
        ("max_deviation", |s| {
            s.max_deviation[2] = JointPos::from_f64(64.0)
        }),
        ("max_deviation", |s| {
            s.max_deviation[1] = JointPos::from_f64(0.061)
        }),
        ("start_tolerance", |s| {
            s.start_tolerance[3] = JointPos::from_f64(64.0)
        }),
        ("start_tolerance", |s| {
            s.start_tolerance[1] = JointPos::from_f64(0.05)
        }),
        ("deviation_ticks", |s| s.deviation_ticks = 65_535),
        ("dp_allowed", |s| {
            s.dp_allowed[1] = (Pascal::from_raw(i32::MIN + 1), Pascal::from_raw(i32::MAX))
        }),
        ("sensor.valid_range", |s| {
            s.sensor.valid_min_counts = 0;
            s.sensor.valid_max_counts = 65_535;
        }),
        ("valve_command", |s| {
            // a full-scale step between two samples
            s.valve_commands[10][2] = ValveCommand::from_f64(1.0);
            s.valve_commands[11][2] = ValveCommand::from_f64(-1.0);
        }),
        ("sensor.zero_counts", |s| s.sensor.zero_counts = 600),
        ("sensor.zero_counts", |s| s.sensor.zero_counts = 300),
        // a 100 MPa transducer: 30 kPa per count
        ("sensor.pa_per_count_q16", |s| {
            s.sensor.pa_per_count_q16 = 2_000_000_000
        }),
        // 0.05 Hz at 10 ms: below the firmware's 0.1 Hz (α ≥ 412)
        ("filter_alpha", |s| s.filter_alpha_q16 = 205),
        ("filter2_alpha", |s| s.filter2_alpha_q16 = 1),
        ("valve_command", |s| {
            // commands alternating ±1 every sample
            for (k, row) in s.valve_commands.iter_mut().enumerate() {
                row[0] = ValveCommand::from_f64(if k % 2 == 0 { 1.0 } else { -1.0 });
            }
        }),
    ];
    for (field, loosen) in cases {
        let mut spec = common::spec();
        loosen(&mut spec);
        let bytes = encode(&spec).unwrap();
        let table = MotionTable::parse(&bytes).expect("a CRC-correct, well-formed table");
        assert_eq!(
            Controller::new(table.clone(), 10_000).err(),
            Some(ConfigError::LoosensSafetyLimit { field }),
            "{field}"
        );
        // the same table is playable without the limits: the refusal is
        // the safety rule, not the format
        assert!(Controller::with_limits(table, 10_000, &SafetyLimits::UNBOUNDED).is_ok());
    }
    // the pressure map's bands: one window's inner-boom domain ±2^26 Pa
    // (134 MPa wide: the blinding table's), and a load point's valve step
    let mut spec = common::inner_boom_map_spec();
    if let crane_core::encode::EstimatorSpec::PressureMap { windows, .. } = &mut spec.estimator {
        windows[2].domain[1] = (Pascal::from_raw(-(1 << 26)), Pascal::from_raw(1 << 26));
    }
    let bytes = encode(&spec).unwrap();
    let table = MotionTable::parse(&bytes).unwrap();
    assert_eq!(
        Controller::new(table, 10_000).err(),
        Some(ConfigError::LoosensSafetyLimit {
            field: "window.domain"
        })
    );
    // the same band 50 MPa wide is the bound itself: accepted
    let mut spec = common::inner_boom_map_spec();
    if let crane_core::encode::EstimatorSpec::PressureMap { windows, .. } = &mut spec.estimator {
        windows[2].domain[1] = (Pascal::from_raw(-25_000_000), Pascal::from_raw(25_000_000));
    }
    let bytes = encode(&spec).unwrap();
    assert!(Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).is_ok());
    // a full-scale step in a further load point's commands (the firmware
    // checked load point 0 only before)
    let mut spec = common::spec();
    let mut further = spec.valve_commands.clone();
    further[20][1] = ValveCommand::from_f64(1.0);
    further[21][1] = ValveCommand::from_f64(-1.0);
    spec.load = crane_core::encode::LoadSpec {
        points: vec![
            Kilograms::from_raw(100 << 16),
            Kilograms::from_raw(200 << 16),
        ],
        further: vec![crane_core::encode::LoadPointRows {
            valve_commands: further,
            nominal_dp: spec.nominal_dp.clone(),
        }],
        range: (
            Kilograms::from_raw(100 << 16),
            Kilograms::from_raw(200 << 16),
        ),
        rest_bias: Kilograms::from_raw(0),
        rest_gain: [0; 4],
    };
    let bytes = encode(&spec).unwrap();
    assert_eq!(
        Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).err(),
        Some(ConfigError::LoosensSafetyLimit {
            field: "valve_command"
        })
    );
    // a 1 s table period (a 1 s dead-man reaction), or 1 µs past the 20 ms
    // bound, played at its period: the period is named (not the debounce
    // its ticks then exceed)
    for period in [1_000_000, 20_001] {
        let mut spec = common::spec();
        spec.table_period_us = period;
        let bytes = encode(&spec).unwrap();
        let table = MotionTable::parse(&bytes).unwrap();
        assert_eq!(
            Controller::new(table, period).err(),
            Some(ConfigError::LoosensSafetyLimit {
                field: "table_period_us"
            })
        );
    }
}

/// A start with `away` (one reference switch not made) is refused with
/// `fault`, valves neutral; after a reset the same crane, both switches
/// made, starts.
fn assert_start_refused_without_the_switch(away: OperatorInputs, fault: Fault) {
    let bytes = common::bytes();
    let mut c = controller(&bytes);
    let r = readings(consistent_dp(0));
    c.step(&r, away);
    let out = c.step(
        &r,
        OperatorInputs {
            start: true,
            ..away
        },
    );
    assert_eq!(out.status.state, State::Aborted);
    assert_eq!(out.status.fault, Some(fault));
    assert_eq!(out.valves, neutral());
    c.step(&r, RESET);
    c.step(&r, ENABLE);
    assert_eq!(c.step(&r, START).status.state, State::Running);
}

/// The slew reference switch at start: a table with a switch window refuses
/// a start without the switch made (the pressures cannot tell the slew's
/// angle at rest) with `SlewNotAtReference`, valves neutral; with it made
/// the same crane starts.
#[test]
fn a_start_without_the_slew_reference_is_refused() {
    assert_start_refused_without_the_switch(
        OperatorInputs {
            slew_reference: false,
            ..ENABLE
        },
        Fault::SlewNotAtReference,
    );
}

/// The telescope reference switch at start: as the slew's, a table with a
/// window refuses a start without the switch made (the pressures cannot
/// tell the telescope's extension from the load at rest) with
/// `TelescopeNotAtReference`, valves neutral; made, the same crane starts.
#[test]
fn a_start_without_the_telescope_reference_is_refused() {
    assert_start_refused_without_the_switch(
        OperatorInputs {
            telescope_reference: false,
            ..ENABLE
        },
        Fault::TelescopeNotAtReference,
    );
}

/// Runs the fixture with the telescope not observed by its estimator and
/// the telescope switch made until sample `opens`; each running tick's
/// sample and telescope estimate (value, observed), and the final status.
fn run_with_telescope_switch(opens: u32) -> (Vec<(u32, f64, bool)>, crane_core::Status) {
    let mut spec = common::spec();
    spec.observed_joints = 0b0110;
    run_with_telescope_switch_on(&encode(&spec).unwrap(), opens, readings)
}

/// As [`run_with_telescope_switch`] on the table `bytes`, each tick's
/// readings `at(inner-boom ΔP)`.
fn run_with_telescope_switch_on(
    bytes: &[u8],
    opens: u32,
    at: impl Fn(f64) -> SensorReadings,
) -> (Vec<(u32, f64, bool)>, crane_core::Status) {
    let mut c = controller(bytes);
    let r = at(consistent_dp(0));
    assert_eq!(c.step(&r, NONE).status.state, State::Idle);
    assert_eq!(c.step(&r, ENABLE).status.state, State::Armed);
    let out = c.step(&r, START);
    assert_eq!(out.status.state, State::Running, "{:?}", out.status);
    let mut seen = Vec::new();
    let mut last = None;
    for k in 1..60u32 {
        let out = c.step(
            &at(consistent_dp(k.min(49))),
            OperatorInputs {
                telescope_reference: k < opens,
                ..ENABLE
            },
        );
        if let Some(e) = out.status.estimate {
            seen.push((
                out.status.sample,
                e.joints[3].to_f64(),
                e.unobserved & 8 == 0,
            ));
        }
        last = Some(out.status);
        if out.status.state != State::Running {
            break;
        }
    }
    (seen, last.unwrap())
}

/// The telescope switch's edge while running. The fixture's nominal
/// extension is 0.5 + 0.5·k/45 m at sample k ≤ 45, the window 0.03 m: the
/// nominal leaves it at sample 2.7. A telescope 0.02 m behind its plan
/// opens the switch (at 0.53 m) between samples 4 and 5, where the
/// nominal's midpoint is 0.55 m: from sample 5 on its estimate is the
/// nominal − 0.02 m, observed; before, the nominal, not observed. One
/// 0.0533 m behind (the switch opens between samples 7 and 8) is over the
/// table's 0.05 m deviation limit: the deviation rule, which now judges the
/// telescope, aborts once the debounce (3 ticks) is over, at sample 11.
#[test]
fn the_telescope_switch_edge_measures_the_telescope_offset() {
    let nominal = |k: u32| 0.5 + 0.5 * f64::from(k.min(45)) / 45.0;
    let (seen, end) = run_with_telescope_switch(5);
    assert_eq!(end.state, State::Finished, "{end:?}");
    for (k, q4, observed) in seen {
        let expected = if k >= 5 {
            nominal(k) - 0.02
        } else {
            nominal(k)
        };
        assert!(
            (q4 - expected).abs() < 1e-4,
            "sample {k}: {q4} against {expected}"
        );
        assert_eq!(observed, k >= 5, "sample {k}");
    }
    let (_, late) = run_with_telescope_switch(8);
    match late.fault {
        Some(Fault::DeviationExceeded {
            joint: 3,
            deviation,
        }) => {
            let metres = f64::from(deviation) / 65536.0;
            assert!((metres - 0.0533).abs() < 1e-3, "{metres}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(late.sample, 11, "{late:?}");
}

/// The telescope's oil drift. The fixture with oil points at 40 and 70 °C
/// (no ΔP offsets) whose telescope drifts 0.02 m behind its plan at 70 °C
/// and not at 40 °C. At 70 °C, before the switch's edge, the telescope's
/// estimate is the nominal − 0.02 m, not observed; a telescope 0.0533 m
/// behind its plan (the switch opens between samples 7 and 8) is
/// 0.0333 m behind what the oil makes of it, within the 0.05 m limit, so
/// the run finishes with the estimate at the nominal − 0.0533 m; at 40 °C
/// the same telescope aborts (`DeviationExceeded` on q4), as without oil
/// points; at 55 °C the drift is halfway, −0.01 m.
#[test]
fn the_telescope_takes_the_oil_drift_of_the_measured_temperature() {
    let mut spec = common::spec();
    spec.observed_joints = 0b0110;
    let rows = spec.nominal.len();
    let t = Celsius::from_f64;
    spec.oil = crane_core::encode::OilSpec {
        points: vec![t(40.0), t(70.0)],
        load_anchors: 1,
        row_stride: 1,
        offsets: vec![vec![vec![[Pascal::from_raw(0); 4]; rows]; 2]],
        drift: vec![
            vec![[JointPos::from_raw(0); 3]; rows],
            vec![[0.0, 0.0, -0.02].map(JointPos::from_f64); rows],
        ],
        range: (t(39.0), t(71.0)),
        sensor: crane_core::OilSensorCalibration::REFERENCE,
    };
    let bytes = encode(&spec).unwrap();
    let oil_at = |c: f64| {
        move |dp: f64| SensorReadings {
            oil_counts: crane_core::OilSensorCalibration::REFERENCE.to_counts(c),
            ..readings(dp)
        }
    };
    let nominal = |k: u32| 0.5 + 0.5 * f64::from(k.min(45)) / 45.0;
    let (seen, hot) = run_with_telescope_switch_on(&bytes, 8, oil_at(70.0));
    assert_eq!(hot.state, State::Finished, "{hot:?}");
    for (k, q4, observed) in seen {
        let expected = nominal(k) - if k >= 8 { 0.0533 } else { 0.02 };
        assert!(
            (q4 - expected).abs() < 1e-3,
            "sample {k}: {q4} against {expected}"
        );
        assert_eq!(observed, k >= 8, "sample {k}");
    }
    let (_, cold) = run_with_telescope_switch_on(&bytes, 8, oil_at(40.0));
    assert!(
        matches!(cold.fault, Some(Fault::DeviationExceeded { joint: 3, .. })),
        "{cold:?}"
    );
    let (seen, _) = run_with_telescope_switch_on(&bytes, 20, oil_at(55.0));
    let (k, q4, _) = seen[1];
    assert!((q4 - (nominal(k) - 0.01)).abs() < 1e-4, "{q4}");
}

/// A fixture whose nominal slew turns from 0 to 0.3 rad over the run, the
/// slew not observed (its estimate is the nominal), switch window 0.035 rad.
fn slewing_table() -> Vec<u8> {
    let mut spec = common::spec();
    let rows = spec.nominal.len();
    for (r, row) in spec.nominal.iter_mut().enumerate() {
        row[0] = JointPos::from_f64(0.3 * r as f64 / (rows - 1) as f64);
    }
    spec.observed_joints = 0b1110;
    encode(&spec).unwrap()
}

/// Runs `table` with the switch made while `made(sample)`; the final
/// status.
fn run_with_switch(table: &[u8], made: impl Fn(u32) -> bool) -> crane_core::Status {
    let mut c = controller(table);
    start_run(&mut c);
    let mut last = None;
    for k in 1..60u32 {
        let out = c.step(
            &readings(consistent_dp(k.min(49))),
            OperatorInputs {
                slew_reference: made(k),
                telescope_reference: true,
                ..ENABLE
            },
        );
        last = Some(out.status);
        if out.status.state != State::Running {
            break;
        }
    }
    last.unwrap()
}

/// The slew reference switch while running. The nominal slew is k/150 rad
/// at sample k (0.3 rad at the last row, sample 45): it leaves the
/// 0.035 rad window's half (0.0175 rad) at sample 3 and passes twice the
/// window (0.07 rad) at sample 11.
/// A switch that opens in between lets the run finish; one that stays made
/// (the slew did not move: a dead slew valve, or a switch stuck on) aborts
/// with `made: true` once the debounce (3 ticks) is over. On a motion that
/// holds the slew still, a switch lost for the debounce or less is
/// tolerated, and one lost for longer (the slew moved off its start angle,
/// or a broken wire) aborts with `made: false`.
#[test]
fn the_slew_reference_switch_must_follow_the_nominal_slew() {
    let slewing = slewing_table();
    let healthy = run_with_switch(&slewing, |k| k < 8);
    assert_eq!(healthy.state, State::Finished, "{healthy:?}");
    let stuck_on = run_with_switch(&slewing, |_| true);
    assert_eq!(
        stuck_on.fault,
        Some(Fault::SlewReferenceMismatch { made: true })
    );
    // disagreeing from sample 11; the fourth such tick aborts
    assert_eq!(stuck_on.sample, 14, "{stuck_on:?}");
    let lost_early = run_with_switch(&slewing, |k| (3..8).contains(&k));
    assert_eq!(
        lost_early.fault, None,
        "two ticks lost at the start are within the debounce"
    );
    let still = common::bytes();
    let short_loss = run_with_switch(&still, |k| !(20..23).contains(&k));
    assert_eq!(short_loss.state, State::Finished, "{short_loss:?}");
    let drifted = run_with_switch(&still, |k| k < 20);
    assert_eq!(
        drifted.fault,
        Some(Fault::SlewReferenceMismatch { made: false })
    );
    assert_eq!(drifted.sample, 23);
}

/// Every fault says what happened in one sentence, with its values: Q16
/// deviations as decimals (0x1_8000 is 1.5 rad), ΔP in Pa, counts as read.
#[test]
fn faults_read_as_sentences() {
    let cases = [
        (
            Fault::DeviationExceeded {
                joint: 2,
                deviation: 0x1_8000,
            },
            "joint 2's estimate is 1.5000 rad/m off the plan",
        ),
        (
            Fault::StartOutOfTolerance {
                joint: 3,
                deviation: 3277,
            },
            "joint 3 is 0.0500 rad/m from the motion's start",
        ),
        (
            Fault::SensorJump {
                channel: 5,
                counts: 1517,
            },
            "channel 5 jumped to 1517 counts",
        ),
        (
            Fault::PressureOutOfRange {
                actuator: 1,
                dp: Pascal::from_raw(-2_500_000),
            },
            "ΔP is -2500000 Pa",
        ),
        (Fault::SlewReferenceMismatch { made: true }, "stayed made"),
        (Fault::SlewNotAtReference, "not at the motion's start angle"),
        (
            Fault::TelescopeNotAtReference,
            "not at the motion's start extension",
        ),
    ];
    for (fault, part) in cases {
        let text = fault.to_string();
        assert!(text.contains(part), "{text}");
    }
    // the error types are std errors, for `?` into `Box<dyn Error>`
    let e: Box<dyn std::error::Error> = Box::new(ConfigError::PeriodOutOfRange { period_us: 0 });
    assert!(e.to_string().contains("0 µs"));
}

/// A fault's name is its variant's, as its `Debug` text begins (the logs
/// and reports name faults by it).
#[test]
fn fault_names_are_the_variant_names() {
    for f in [
        Fault::SensorOutOfRange {
            channel: 3,
            counts: 100,
        },
        Fault::OperatorStop,
        Fault::DeadManReleased,
        Fault::DeadlineMissed,
        Fault::OutputFailed,
        Fault::SlewNotAtReference,
        Fault::TelescopeNotAtReference,
        Fault::DeviationGrew {
            joint: 2,
            growth: 100,
        },
        Fault::NotZeroed,
        Fault::ZeroOutOfRange {
            channel: 1,
            counts: 900,
        },
        Fault::KitFollowingError {
            joint: 2,
            deviation: 3000,
        },
        Fault::KitSensorOutOfRange {
            channel: 3,
            counts: 0,
        },
    ] {
        let debug = format!("{f:?}");
        assert!(debug.starts_with(f.name()), "{debug} / {}", f.name());
        let rest = &debug[f.name().len()..];
        assert!(rest.is_empty() || rest.starts_with(' '), "{debug}");
    }
}

/// Every fault has a sentence of its own (the Display is split in two
/// matches; a variant neither names would fall back to its bare name),
/// with its values written as the sentence says: −12.5 kg, 70.5 °C.
#[test]
fn every_fault_has_its_own_sentence() {
    let all = [
        Fault::SensorOutOfRange {
            channel: 0,
            counts: 10,
        },
        Fault::PressureOutOfRange {
            actuator: 1,
            dp: Pascal::from_raw(1),
        },
        Fault::DeviationExceeded {
            joint: 1,
            deviation: 1 << 15,
        },
        Fault::StartOutOfTolerance {
            joint: 2,
            deviation: 1 << 16,
        },
        Fault::OperatorStop,
        Fault::DeadManReleased,
        Fault::DeadlineMissed,
        Fault::OutputFailed,
        Fault::SensorStuck { channel: 2 },
        Fault::SensorJump {
            channel: 3,
            counts: 4000,
        },
        Fault::SlewNotAtReference,
        Fault::SlewReferenceMismatch { made: true },
        Fault::SlewReferenceMismatch { made: false },
        Fault::PressureOffBand { actuator: 3 },
        Fault::TrimSaturated { joint: 1 },
        Fault::PayloadOutOfRange {
            estimated: Kilograms::from_raw(-(12 << 16) - (1 << 15)),
        },
        Fault::OilSensorOutOfRange { counts: 4000 },
        Fault::OilTemperatureOutOfRange {
            measured: Celsius::from_raw(7050),
        },
        Fault::NotZeroed,
        Fault::ZeroOutOfRange {
            channel: 4,
            counts: 900,
        },
        Fault::KitFollowingError {
            joint: 3,
            deviation: 3 << 14,
        },
        Fault::KitSensorOutOfRange {
            channel: 1,
            counts: 0,
        },
        Fault::TelescopeNotAtReference,
        Fault::DeviationGrew {
            joint: 1,
            growth: 1 << 15,
        },
        Fault::PressureResidual { residual: 47 << 16 },
    ];
    for f in all {
        let text = f.to_string();
        assert!(text.contains(' ') && text != f.name(), "{f:?}: {text}");
    }
    let text = |i: usize| all[i].to_string();
    assert!(text(2).contains("0.5000 rad/m"), "{}", text(2));
    assert!(text(15).contains("-12.5 kg"), "{}", text(15));
    assert!(text(17).contains("70.5 °C"), "{}", text(17));
    assert!(text(20).contains("0.7500 rad/m"), "{}", text(20));
}
