//! Shared test fixtures: a valid hand-made table spec and an f64 reference
//! of the controller's math.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

use crane_core::encode::{encode, EstimatorSpec, SegmentSpec, TableSpec};
use crane_core::{
    Controller, JointPos, MotionTable, OperatorInputs, Pascal, SafetyLimits, SensorCalibration,
    SensorReadings, ValveCommand,
};

/// 1 MPa [Pa].
pub const MPA: f64 = 1e6;

/// Readings with the given ΔP on actuator 1 (inner boom), 5 MPa on both
/// chambers of the others.
pub fn readings(dp_inner_pa: f64) -> SensorReadings {
    let c = SensorCalibration::REFERENCE;
    let base = 5.0 * MPA;
    let mut counts = [c.to_counts(base); 8];
    counts[2] = c.to_counts(base + dp_inner_pa);
    counts[3] = c.to_counts(base);
    SensorReadings {
        counts,
        oil_counts: 0,
    }
}

/// Enable held, both reference switches made.
pub const ENABLE: OperatorInputs = OperatorInputs {
    enable: true,
    start: false,
    stop: false,
    reset: false,
    slew_reference: true,
    telescope_reference: true,
};
/// Enable and start held.
pub const START: OperatorInputs = OperatorInputs {
    start: true,
    ..ENABLE
};
/// Nothing held (both reference switches made).
pub const NONE: OperatorInputs = OperatorInputs {
    enable: false,
    ..ENABLE
};
/// Reset held, enable released.
pub const RESET: OperatorInputs = OperatorInputs {
    reset: true,
    ..NONE
};

/// A controller of the fixture at 10 ms with the firmware's limits but no
/// reading-step rule and no frozen-reading rule: the fixture's ΔP steps by
/// up to 5 MPa where its segments meet, and its readings have no noise (it
/// is not a crane, and its transducers are not real ones); `controller.rs`
/// tests both rules with the firmware's own limits.
pub fn controller(bytes: &[u8]) -> Controller<'_> {
    let limits = SafetyLimits {
        max_reading_step: Pascal::from_raw(i32::MAX),
        max_frozen_ticks: u16::MAX,
        ..SafetyLimits::FIRMWARE
    };
    Controller::with_limits(MotionTable::parse(bytes).unwrap(), 10_000, &limits).unwrap()
}

/// A small valid table: 50 samples at 10 ms, nominal every 5 samples, two
/// estimator segments on the inner-boom ΔP.
pub fn spec() -> TableSpec {
    let samples = 50usize;
    let valve_commands = (0..samples)
        .map(|k| {
            let s = k as f64 / (samples - 1) as f64;
            [
                ValveCommand::from_f64(0.0),
                ValveCommand::from_f64(0.8 * (3.0 * s).sin()),
                ValveCommand::from_f64(-0.5 + s),
                ValveCommand::from_f64(0.9 * (5.0 * s).cos()),
            ]
        })
        .collect();
    let stride = 5u16;
    let rows = (samples - 1) / stride as usize + 1;
    let nominal: Vec<[JointPos; 4]> = (0..rows)
        .map(|r| {
            let s = r as f64 / (rows - 1) as f64;
            [
                JointPos::from_f64(0.0),
                JointPos::from_f64(1.0 + 0.3 * s),
                JointPos::from_f64(-1.5 - 0.2 * s),
                JointPos::from_f64(0.5 + 0.5 * s),
            ]
        })
        .collect();
    let line = |a: f64, b: f64, n: usize| -> Vec<JointPos> {
        (0..n)
            .map(|i| JointPos::from_f64(a + (b - a) * i as f64 / (n - 1) as f64))
            .collect()
    };
    TableSpec {
        name: "fixture".into(),
        table_period_us: 10_000,
        valve_commands,
        nominal_stride: stride,
        nominal: nominal.clone(),
        initial: nominal[0],
        // within the firmware's safety limits (0.05 start tolerance, 0.06
        // deviation limit)
        start_tolerance: [JointPos::from_f64(0.04); 4],
        max_deviation: [JointPos::from_f64(0.05); 4],
        deviation_ticks: 3,
        dp_allowed: [(Pascal::from_raw(-20_000_000), Pascal::from_raw(20_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        area_ratio_q15: crane_core::PLAIN_DP,
        positioning: crane_core::PositioningParams::default(),
        nominal_dp: vec![[Pascal::from_raw(0); 4]; rows],
        observed_joints: crane_core::table::ALL_JOINTS,
        filter_alpha_q16: 4000,
        filter2_alpha_q16: 4000,
        fingerprint: [0; 16],
        slew_reference_window: JointPos::from_f64(0.035),
        telescope_reference_window: JointPos::from_f64(0.03),
        band_mass: crane_core::Kilograms::from_raw(0),
        residual: crane_core::encode::ResidualSpec::default(),
        max_deviation_growth: [JointPos::from_raw(0); 4],
        control: crane_core::ControlMode::OpenLoop,
        load: Default::default(),
        oil: Default::default(),
        estimator: EstimatorSpec::PaperBezier(vec![
            SegmentSpec {
                start: 0,
                end: 25,
                actuator: 1,
                dp_low: Pascal::from_raw(2_000_000),
                dp_high: Pascal::from_raw(6_000_000),
                control_points: [
                    line(0.0, 0.0, 4),
                    line(1.0, 1.15, 4),
                    line(-1.5, -1.6, 4),
                    line(0.5, 0.75, 4),
                ],
            },
            SegmentSpec {
                start: 25,
                end: 50,
                actuator: 1,
                dp_low: Pascal::from_raw(1_000_000),
                dp_high: Pascal::from_raw(5_000_000),
                control_points: [
                    line(0.0, 0.0, 3),
                    line(1.15, 1.3, 3),
                    line(-1.6, -1.7, 3),
                    line(0.75, 1.0, 3),
                ],
            },
        ]),
    }
}

/// The Bezier segments of a paper-kind spec, for editing.
pub fn segs(spec: &mut TableSpec) -> &mut Vec<SegmentSpec> {
    match &mut spec.estimator {
        EstimatorSpec::PaperBezier(s) => s,
        EstimatorSpec::PressureMap { .. } => panic!("not a Bezier spec"),
    }
}

pub fn bytes() -> Vec<u8> {
    encode(&spec()).unwrap()
}

/// f64 reference of eq. (15) by the Bernstein sum.
pub fn bezier_f64(points: &[f64], s: f64) -> f64 {
    let n = points.len() - 1;
    let mut binom = 1.0;
    let mut sum = 0.0;
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            binom = binom * (n - i + 1) as f64 / i as f64;
        }
        sum += binom * (1.0 - s).powi((n - i) as i32) * s.powi(i as i32) * p;
    }
    sum
}

/// The fixture's 50 samples with a pressure map: rest window + 3 windows
/// of 20, slew unobserved; joint 1 moves 0.01 rad per 100 kPa of
/// inner-boom ΔP above its nominal 2 MPa (joints 2 and 3 as much per
/// 100 kPa of their own actuators' ΔP above their nominal 0).
pub fn inner_boom_map_spec() -> crane_core::encode::TableSpec {
    let mut spec = spec();
    spec.observed_joints = 0b1110;
    spec.nominal_dp = vec![
        [
            Pascal::from_raw(0),
            Pascal::from_raw(2_000_000),
            Pascal::from_raw(0),
            Pascal::from_raw(0)
        ];
        spec.nominal.len()
    ];
    let mut w = crane_core::encode::WindowSpec {
        domain: [(Pascal::from_raw(-3_000_000), Pascal::from_raw(3_000_000)); 4],
        ..crane_core::encode::WindowSpec::default()
    };
    w.gains[1][1] = (0.01 / 1e5 * 2f64.powi(48)).round() as i32;
    // the other observed joints see their own actuators as much (the
    // firmware refuses a window blind to an observed joint: window.gain);
    // the fixture's readings hold those actuators at their nominal ΔP
    w.gains[2][2] = w.gains[1][1];
    w.gains[3][3] = w.gains[1][1];
    spec.estimator = EstimatorSpec::PressureMap {
        window_samples: 20,
        map_actuators: 0b1110,
        windows: vec![w; 4],
    };
    spec
}

/// The inner boom's estimate at rest after 21 armed ticks of `r` on `c`.
pub fn rest_estimate(c: &mut Controller<'_>, r: &SensorReadings) -> f64 {
    let mut out = c.step(r, ENABLE);
    for _ in 0..20 {
        out = c.step(r, ENABLE);
    }
    out.status.estimate.unwrap().joints[1].to_f64()
}
