//! Oil points (FORMAT.md, "Oil points"): a table that reads the oil
//! temperature adds its nominal-ΔP offsets blended at the temperature it
//! averaged at rest, refuses a start on a bad transmitter or outside its
//! range, and a table of one oil point ignores the transmitter; the parser
//! refuses malformed oil fields.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    clippy::cast_possible_truncation
)]

mod common;

use common::{readings, ENABLE, START};
use crane_core::encode::{encode, fix_crc, LoadPointRows, LoadSpec, OilSpec};
use crane_core::{
    Celsius, Controller, Fault, JointPos, Kilograms, MotionTable, OilSensorCalibration, Pascal,
    SensorReadings, State, TableError,
};

/// Header offsets of the oil fields, as FORMAT.md's header table states
/// them (the test checks the documented layout, not the parser's own
/// constants).
mod offset {
    pub const OIL_ROW_STRIDE: usize = 225;
    pub const OIL_POINT_COUNT: usize = 292;
    pub const OIL_LOAD_ANCHORS: usize = 293;
    pub const OIL_POINTS: usize = 294;
    pub const OIL_RANGE_LOW: usize = 304;
    pub const OIL_SENSOR_VALID_MIN: usize = 310;
    pub const OIL_SENSOR_PER_COUNT: usize = 316;
}

fn c(t: f64) -> Celsius {
    Celsius::from_f64(t)
}

/// Oil points at 20, 40 and 70 °C whose inner-boom offset is +200 kPa, 0
/// and −300 kPa at every row (one load anchor, one offset row a nominal
/// row).
fn oil(rows: usize) -> OilSpec {
    let row = |dp: i32| vec![[0, dp, 0, 0].map(Pascal::from_raw); rows];
    OilSpec {
        points: vec![c(20.0), c(40.0), c(70.0)],
        load_anchors: 1,
        row_stride: 1,
        offsets: vec![vec![row(200_000), row(0), row(-300_000)]],
        drift: vec![vec![[JointPos::from_raw(0); 3]; rows]; 3],
        range: (c(19.0), c(71.0)),
        sensor: OilSensorCalibration::REFERENCE,
    }
}

/// The fixture's readings with the oil transmitter at `t` °C.
fn at(dp_inner_pa: f64, t: f64) -> SensorReadings {
    SensorReadings {
        oil_counts: OilSensorCalibration::REFERENCE.to_counts(t),
        ..readings(dp_inner_pa)
    }
}

/// The inner boom's estimate at rest of a fresh controller playing `bytes`.
fn rest_estimate(bytes: &[u8], r: &SensorReadings) -> f64 {
    let mut ctl = Controller::new(MotionTable::parse(bytes).unwrap(), 10_000).unwrap();
    common::rest_estimate(&mut ctl, r)
}

#[test]
fn the_offset_at_the_measured_temperature_is_added_to_the_nominal_dp() {
    let mut spec = common::inner_boom_map_spec();
    spec.oil = oil(spec.nominal.len());
    let bytes = encode(&spec).unwrap();
    let q0 = spec.initial[1].to_f64();
    // at 40 °C (offset 0) the nominal ΔP reads as the start; at 70 °C the
    // nominal is 300 kPa lower, so the same 2 MPa reads +0.03 rad; at 55 °C
    // (halfway) +0.015; at 30 °C −0.01; beyond the last point the offset
    // is the last point's (the range still accepts 70.5 °C)
    for (t, shift) in [
        (40.0, 0.0),
        (70.0, 0.03),
        (55.0, 0.015),
        (30.0, -0.01),
        (70.5, 0.03),
    ] {
        let e = rest_estimate(&bytes, &at(2e6, t));
        // the transmitter's count is 0.046 °C: ±0.1 kPa of offset here;
        // the ΔP count 7.6 kPa (0.76 mrad)
        assert!(
            (e - q0 - shift).abs() < 8e-4,
            "{t} °C: {e} vs {q0} + {shift}"
        );
    }
    // the same table with the offset of 55 °C baked into its rows reads
    // the same at any temperature as the oil table at 55 °C
    let mut baked = common::inner_boom_map_spec();
    for row in baked.nominal_dp.iter_mut() {
        row[1] = Pascal::from_raw(2_000_000 - 150_000);
    }
    let baked = encode(&baked).unwrap();
    let a = rest_estimate(&bytes, &at(2.1e6, 55.0));
    let b = rest_estimate(&baked, &at(2.1e6, 10.0));
    assert!((a - b).abs() < 2e-5, "{a} vs {b}");
}

/// The tip mass at rest is judged against the first load point's rest row
/// plus the oil offset (FORMAT.md, "Load points"): at 70 °C the oil moves
/// the inner boom's rest ΔP by the table's −300 kPa, and the crane at its
/// load point must still read as that load point, or the rest map would
/// read the mass error as a pose error.
#[test]
fn the_rest_mass_estimate_takes_the_oil_offset() {
    let mut spec = common::inner_boom_map_spec();
    spec.oil = oil(spec.nominal.len());
    let kg = |m: f64| Kilograms::from_raw((m * 65536.0) as i32);
    spec.load = LoadSpec {
        points: vec![kg(100.0), kg(200.0)],
        further: vec![LoadPointRows {
            valve_commands: spec.valve_commands.clone(),
            nominal_dp: spec.nominal_dp.clone(),
        }],
        range: (kg(50.0), kg(250.0)),
        rest_bias: kg(0.0),
        // 1 kg per 10 kPa of the inner boom's rest ΔP, Q32 kg/Pa
        rest_gain: [0, (1e-4 * 2f64.powi(32)).round() as i32, 0, 0],
    };
    let bytes = encode(&spec).unwrap();
    let mass = |dp: f64, t: f64| {
        let mut ctl = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
        common::rest_estimate(&mut ctl, &at(dp, t));
        ctl.estimated_load().to_f64()
    };
    // the nominal 2 MPa at 40 °C (offset 0), 2 MPa − 300 kPa at 70 °C and
    // 2 MPa + 200 kPa at 20 °C are each the first load point; 10 kPa above
    // one is 1 kg more
    // (one ΔP count is 7.6 kPa: 0.76 kg of rounding)
    for (dp, t, m) in [
        (2.0e6, 40.0, 100.0),
        (1.7e6, 70.0, 100.0),
        (1.71e6, 70.0, 101.0),
        (2.2e6, 20.0, 100.0),
    ] {
        let e = mass(dp, t);
        assert!((e - m).abs() < 0.8, "{dp} Pa at {t} °C: {e} kg, not {m}");
    }
}

#[test]
fn a_start_is_refused_on_a_bad_transmitter_or_outside_the_range() {
    let mut spec = common::inner_boom_map_spec();
    spec.oil = oil(spec.nominal.len());
    let bytes = encode(&spec).unwrap();
    let start = |r: SensorReadings| {
        let mut ctl = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
        for _ in 0..10 {
            ctl.step(&r, ENABLE);
        }
        ctl.step(&r, START)
    };
    // open wire (0 counts) and short (4095)
    for counts in [0u16, 4095] {
        let out = start(SensorReadings {
            oil_counts: counts,
            ..readings(2e6)
        });
        assert_eq!(out.status.state, State::Aborted);
        assert_eq!(
            out.status.fault,
            Some(Fault::OilSensorOutOfRange { counts })
        );
    }
    // 15 °C and 75 °C: outside 19 … 71 °C, the measured value named
    for t in [15.0, 75.0] {
        let out = start(at(2e6, t));
        assert_eq!(out.status.state, State::Aborted);
        match out.status.fault {
            Some(Fault::OilTemperatureOutOfRange { measured }) => {
                assert!((measured.to_f64() - t).abs() < 0.05, "{measured:?}");
                assert!(Fault::OilTemperatureOutOfRange { measured }
                    .to_string()
                    .contains("°C"));
            }
            f => panic!("{t} °C: {f:?}"),
        }
    }
    // inside the range: it runs
    assert_eq!(start(at(2e6, 45.0)).status.state, State::Running);
    // a table of one oil point does not read the transmitter
    let single = encode(&common::inner_boom_map_spec()).unwrap();
    let mut ctl = Controller::new(MotionTable::parse(&single).unwrap(), 10_000).unwrap();
    let r = SensorReadings {
        oil_counts: 0,
        ..readings(2e6)
    };
    for _ in 0..10 {
        ctl.step(&r, ENABLE);
    }
    assert_eq!(ctl.step(&r, START).status.state, State::Running);
}

#[test]
fn one_wild_reading_does_not_move_the_temperature_and_running_freezes_it() {
    let mut spec = common::inner_boom_map_spec();
    spec.oil = oil(spec.nominal.len());
    let bytes = encode(&spec).unwrap();
    let mut ctl = Controller::new(MotionTable::parse(&bytes).unwrap(), 10_000).unwrap();
    for _ in 0..100 {
        ctl.step(&at(2e6, 40.0), ENABLE);
    }
    // a reading of 120 °C among them moves the average by under 1 K
    ctl.step(&at(2e6, 120.0), ENABLE);
    assert!((ctl.oil_temperature().to_f64() - 40.0).abs() < 1.0);
    ctl.step(&at(2e6, 40.0), START);
    assert_eq!(ctl.state(), State::Running);
    let frozen = ctl.oil_temperature();
    // while running the transmitter is not read: an open wire changes
    // nothing
    for _ in 0..5 {
        let out = ctl.step(
            &SensorReadings {
                oil_counts: 0,
                ..readings(2e6)
            },
            START,
        );
        assert_eq!(out.status.state, State::Running);
    }
    assert_eq!(ctl.oil_temperature(), frozen);
}

#[test]
fn malformed_oil_fields_are_refused() {
    let mut spec = common::inner_boom_map_spec();
    spec.oil = oil(spec.nominal.len());
    let good = encode(&spec).unwrap();
    let edit = |f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = good.clone();
        f(&mut b);
        fix_crc(&mut b);
        MotionTable::parse(&b).map(|_| ())
    };
    let put_i16 =
        |b: &mut Vec<u8>, at: usize, v: i16| b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let field = |e: TableError| match e {
        TableError::ValueOutOfRange { field } => field,
        e => panic!("{e:?}"),
    };
    // points not increasing, beyond 150 °C, range reversed, count 6,
    // valid range empty, scale 0 or above 2.56 °C per count
    assert_eq!(
        field(edit(&|b| put_i16(b, offset::OIL_POINTS + 2, 1000)).unwrap_err()),
        "oil_points"
    );
    assert_eq!(
        field(edit(&|b| put_i16(b, offset::OIL_POINTS + 4, 15_100)).unwrap_err()),
        "oil_points"
    );
    assert_eq!(
        field(edit(&|b| put_i16(b, offset::OIL_RANGE_LOW, 7200)).unwrap_err()),
        "oil_range"
    );
    assert_eq!(
        field(edit(&|b| b[offset::OIL_POINT_COUNT] = 6).unwrap_err()),
        "oil_point_count"
    );
    // no anchor, more anchors than load points (the fixture has one), a
    // row stride of 0
    for anchors in [0u8, 2] {
        assert_eq!(
            field(edit(&|b| b[offset::OIL_LOAD_ANCHORS] = anchors).unwrap_err()),
            "oil_load_anchors"
        );
    }
    assert_eq!(
        field(edit(&|b| b[offset::OIL_ROW_STRIDE] = 0).unwrap_err()),
        "oil_row_stride"
    );
    assert_eq!(
        field(
            edit(
                &|b| b[offset::OIL_SENSOR_VALID_MIN..offset::OIL_SENSOR_VALID_MIN + 2]
                    .copy_from_slice(&4000u16.to_le_bytes())
            )
            .unwrap_err()
        ),
        "oil_sensor.valid_range"
    );
    for scale in [0u32, (1 << 24) + 1] {
        assert_eq!(
            field(
                edit(
                    &|b| b[offset::OIL_SENSOR_PER_COUNT..offset::OIL_SENSOR_PER_COUNT + 4]
                        .copy_from_slice(&scale.to_le_bytes())
                )
                .unwrap_err()
            ),
            "oil_sensor.centi_per_count_q16"
        );
    }
    // the windows' residual models sit between the drift rows and the CRC
    let parsed = MotionTable::parse(&good).unwrap();
    let residual = parsed.residual_bytes(0).len() * usize::from(parsed.header().estimator_count);
    // an offset row beyond the format's ±2^26 Pa
    // (before the 3 points' drift rows, 3 × i16 each, and the residual
    // models)
    let last_row = good.len() - 4 - residual - 3 * 6 * spec.nominal.len() - 16;
    assert_eq!(
        field(
            edit(&|b| b[last_row + 4..last_row + 8].copy_from_slice(&(1i32 << 27).to_le_bytes()))
                .unwrap_err()
        ),
        "oil_dp_offset"
    );
    // the encoder refuses offsets for one point or rows of another length
    let mut one = common::inner_boom_map_spec();
    one.oil.offsets = vec![vec![vec![[Pascal::from_raw(0); 4]; one.nominal.len()]]];
    assert!(encode(&one).is_err());
    let mut short = common::inner_boom_map_spec();
    short.oil = oil(short.nominal.len() - 1);
    assert!(encode(&short).is_err());
    // and a drift beyond an i16's ±0.49998 rad or m, which the format
    // cannot hold (every i16 it can is within the positions' range)
    let mut far = common::inner_boom_map_spec();
    far.oil = oil(far.nominal.len());
    far.oil.drift[2][0][1] = JointPos::from_raw(crane_core::MAX_OIL_DRIFT.raw() + 1);
    assert_eq!(
        encode(&far).unwrap_err(),
        crane_core::encode::EncodeError::OilPoints
    );
    far.oil.drift[2][0][1] = JointPos::from_raw(-crane_core::MAX_OIL_DRIFT.raw());
    assert!(encode(&far).is_ok());
}

/// A spec of load points at 100, 150 and 200 kg (the fixture's rows at
/// each) whose oil offsets are measured at load anchors 100 and 200 kg:
/// at 70 °C the inner boom's offset is −300 kPa at the light anchor and
/// −100 kPa at the heavy one (0 at the 40 °C reference), held over
/// `stride` nominal rows each.
fn anchored(stride: u8) -> crane_core::encode::TableSpec {
    let mut spec = common::inner_boom_map_spec();
    let rows = crane_core::table::oil_row_count(spec.nominal.len(), usize::from(stride));
    let row = |dp: i32| vec![[0, dp, 0, 0].map(Pascal::from_raw); rows];
    let kg = |m: f64| Kilograms::from_raw((m * 65536.0) as i32);
    let further = LoadPointRows {
        valve_commands: spec.valve_commands.clone(),
        nominal_dp: spec.nominal_dp.clone(),
    };
    spec.load = LoadSpec {
        points: vec![kg(100.0), kg(150.0), kg(200.0)],
        further: vec![further.clone(), further],
        range: (kg(50.0), kg(250.0)),
        rest_bias: kg(0.0),
        // 1 kg per 10 kPa of the inner boom's rest ΔP, Q32 kg/Pa
        rest_gain: [0, (1e-4 * 2f64.powi(32)).round() as i32, 0, 0],
    };
    spec.oil = OilSpec {
        points: vec![c(40.0), c(70.0)],
        load_anchors: 2,
        row_stride: stride,
        offsets: vec![vec![row(0), row(-300_000)], vec![row(0), row(-100_000)]],
        drift: vec![vec![[JointPos::from_raw(0); 3]; rows]; 2],
        range: (c(39.0), c(71.0)),
        sensor: OilSensorCalibration::REFERENCE,
    };
    spec
}

/// The offsets are blended by the tip mass between the load anchors, as
/// the rows are between the load points: read through the table, at
/// 70 °C a mass at the light anchor takes −300 kPa, at the heavy one
/// −100 kPa, halfway between −200 kPa; a stride of 3 holds each offset
/// row over three nominal rows and stores a third of the rows.
#[test]
fn the_offsets_are_blended_by_load_between_the_anchors() {
    use crane_core::load::Blend;
    for stride in [1u8, 3] {
        let spec = anchored(stride);
        let bytes = encode(&spec).unwrap();
        let table = MotionTable::parse(&bytes).unwrap();
        let h = table.header();
        let hot = h.oil.blend(c(70.0));
        for (kg, dp) in [
            (100.0, -300_000),
            (150.0, -200_000),
            (200.0, -100_000),
            (125.0, -250_000),
        ] {
            let load = h.load.blend(Kilograms::from_f64(kg));
            let anchors = h.oil.anchor_blend(load, h.load.count);
            let last = spec.nominal.len() as u32 - 1;
            for row in [0, 1, last] {
                let got = table.oil_dp_offset_row_blended(anchors, hot, row)[1].raw();
                assert!(
                    (got - dp).abs() <= 1,
                    "{kg} kg, row {row}, stride {stride}: {got}"
                );
            }
        }
        // the reference temperature's offset is 0 at every load
        let reference = h.oil.blend(c(40.0));
        assert_eq!(
            table.oil_dp_offset_row_blended(
                Blend {
                    lower: 0,
                    weight_q16: 30_000
                },
                reference,
                2
            )[1]
            .raw(),
            0
        );
    }
    // the stored offsets: 2 anchors × 2 points × ⌈rows / stride⌉ rows of
    // 16 B, and the drift, 2 points × ⌈rows / stride⌉ of 3 × 2 B
    let rows = common::inner_boom_map_spec().nominal.len();
    let size = |stride: u8| encode(&anchored(stride)).unwrap().len();
    assert_eq!(
        size(1) - size(3),
        (4 * 16 + 2 * 6) * (rows - rows.div_ceil(3))
    );
    // the encoder refuses offset sets for another number of anchors, and
    // more anchors than load points
    for anchors in [3u8, 4] {
        let mut bad = anchored(1);
        bad.oil.load_anchors = anchors;
        assert!(encode(&bad).is_err(), "{anchors} anchors");
    }
}

/// The booms' oil drift (FORMAT.md "Oil points"): the fixture with oil
/// points at 40 and 70 °C (no ΔP offsets) whose inner boom drifts
/// +0.02 rad from its reference motion at 70 °C. With the inner boom's ΔP
/// 350 kPa above its nominal from rest on (the map reads +0.035 rad,
/// inside the 0.04 start tolerance) the running estimate is the nominal +
/// 0.035 at 40 °C, + 0.055 at 70 °C and + 0.045 at 55 °C (the drift
/// blended halfway); the deviation rule judges the map's 0.035 against the
/// 0.05 limit at every temperature (the run finishes, though 0.055 from
/// the plan at 70 °C), and the nominal the trim steers to is the plan's
/// (`judged_nominal`).
#[test]
fn the_booms_estimate_takes_the_oil_drift_of_the_measured_temperature() {
    let mut spec = common::inner_boom_map_spec();
    let rows = spec.nominal.len();
    spec.oil = OilSpec {
        points: vec![c(40.0), c(70.0)],
        load_anchors: 1,
        row_stride: 1,
        offsets: vec![vec![vec![[Pascal::from_raw(0); 4]; rows]; 2]],
        drift: vec![
            vec![[JointPos::from_raw(0); 3]; rows],
            vec![[0.02, 0.0, 0.0].map(JointPos::from_f64); rows],
        ],
        range: (c(39.0), c(71.0)),
        sensor: OilSensorCalibration::REFERENCE,
    };
    let bytes = encode(&spec).unwrap();
    for (t, drift) in [(40.0, 0.0), (70.0, 0.02), (55.0, 0.01)] {
        // (the stuck-channel check off: the fixture's readings are
        // noiseless)
        let mut ctl = common::controller(&bytes);
        let r = at(2.35e6, t);
        for _ in 0..200 {
            ctl.step(&r, ENABLE);
        }
        assert_eq!(ctl.step(&r, START).status.state, State::Running);
        let mut last = None;
        for _ in 1..60u32 {
            let out = ctl.step(&r, ENABLE);
            if out.status.state != State::Running {
                last = Some(out.status);
                break;
            }
            let sample = out.status.sample;
            let plan = ctl.judged_nominal()[1].to_f64();
            assert_eq!(
                ctl.judged_nominal(),
                ctl.nominal_position(sample),
                "{t} °C, sample {sample}"
            );
            let e = out.status.estimate.unwrap().joints[1].to_f64();
            // (one ΔP count is 7.6 kPa: 0.76 mrad of rounding)
            assert!(
                (e - plan - 0.035 - drift).abs() < 8e-4,
                "{t} °C, sample {sample}: {e} against the plan {plan} + 0.035 + {drift}"
            );
        }
        let last = last.unwrap();
        assert_eq!(last.state, State::Finished, "{t} °C: {last:?}");
    }
}
