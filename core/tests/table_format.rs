//! The table format: round trips, every parse error from a hand-made table
//! (with its message), and thousands of random and bit-flipped tables that
//! never panic and are rejected unless valid.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

mod common;

use crane_core::encode::{encode, fix_crc, EncodeError, EstimatorSpec, TableSpec, WindowSpec};
use crane_core::table::{EstimatorKind, WindowLayout, HEADER_LEN, MAX_SEGMENTS};
use crane_core::{JointPos, MotionTable, Pascal, TableError, ValveCommand};
use proptest::prelude::*;

#[test]
fn round_trip_preserves_every_field() {
    let spec = common::spec();
    let bytes = encode(&spec).unwrap();
    let t = MotionTable::parse(&bytes).unwrap();
    assert_eq!(t.name(), "fixture");
    let h = t.header();
    assert_eq!(h.table_period_us, 10_000);
    assert_eq!(h.sample_count, 50);
    assert_eq!(h.nominal_stride, 5);
    assert_eq!(h.deviation_ticks, 3);
    assert_eq!(h.initial, spec.initial);
    assert_eq!(h.start_tolerance, spec.start_tolerance);
    assert_eq!(h.max_deviation, spec.max_deviation);
    assert_eq!(h.dp_allowed, spec.dp_allowed);
    assert_eq!(h.sensor, spec.sensor);
    for (k, row) in spec.valve_commands.iter().enumerate() {
        assert_eq!(&t.valve_commands(k as u32), row);
    }
    assert_eq!(t.valve_commands(50), [ValveCommand::NEUTRAL; 4]);
    for (r, row) in spec.nominal.iter().enumerate() {
        assert_eq!(&t.nominal_row(r as u32), row);
    }
    assert_eq!(t.segments().len(), 2);
    for (seg, s) in t.segments().iter().zip(spec.segments()) {
        assert_eq!(
            (seg.start, seg.end, seg.actuator),
            (s.start, s.end, s.actuator)
        );
        assert_eq!((seg.dp_low, seg.dp_high), (s.dp_low, s.dp_high));
        assert_eq!(usize::from(seg.order) + 1, s.control_points[0].len());
        for j in 0..4 {
            for (i, p) in s.control_points[j].iter().enumerate() {
                assert_eq!(t.control_point(seg, j, i), p.raw());
            }
        }
    }
    assert_eq!(t.segment_at(24).unwrap().start, 0);
    assert_eq!(t.segment_at(25).unwrap().start, 25);
    assert!(t.segment_at(50).is_none());
    // deterministic bytes
    assert_eq!(encode(&spec).unwrap(), bytes);
}

/// Table size (FORMAT.md): 420-byte header, 8 bytes per sample of valve
/// commands, 16 bytes per nominal row of positions and 16 of nominal ΔP,
/// the estimator, 8 bytes per sample and 16 per row for each further load
/// point, and the CRC. One second at 100 Hz with rows every 10 samples and
/// one order-5 segment, then a pressure map of 0.5 s windows instead (rest
/// window + 2 windows), then three load points.
#[test]
fn table_size_per_second_at_100_hz() {
    let mut spec = common::spec();
    spec.valve_commands = vec![[ValveCommand::NEUTRAL; 4]; 100];
    spec.nominal_stride = 10;
    spec.nominal = vec![[JointPos::from_raw(0); 4]; 10];
    spec.nominal_dp = vec![[Pascal::from_raw(0); 4]; 10];
    spec.initial = [JointPos::from_raw(0); 4];
    common::segs(&mut spec).truncate(1);
    common::segs(&mut spec)[0].end = 100;
    common::segs(&mut spec)[0].control_points =
        std::array::from_fn(|_| vec![JointPos::from_raw(0); 6]);
    let bytes = encode(&spec).unwrap();
    assert_eq!(bytes.len(), 420 + 100 * 8 + 2 * 10 * 16 + (20 + 6 * 16) + 4);
    // every joint observed and every actuator mapped: 256-byte windows,
    // and a residual model of 4·4·(2·4 + 3) = 176 bytes per window
    spec.estimator = EstimatorSpec::PressureMap {
        window_samples: 50,
        map_actuators: 0b1111,
        windows: vec![WindowSpec::default(); 3],
    };
    let bytes = encode(&spec).unwrap();
    assert_eq!(
        bytes.len(),
        420 + 100 * 8 + 2 * 10 * 16 + 3 * 256 + 3 * 176 + 4
    );
    // the baker's layout (the booms and the telescope, their actuators):
    // 3 + 9 + 8 + 9 + 9 + 3 words, 164 bytes a window, and residual
    // models of 9 + 3 + 3 + 3 + 9 words, 108 bytes
    spec.observed_joints = 0b1110;
    spec.estimator = EstimatorSpec::PressureMap {
        window_samples: 50,
        map_actuators: 0b1110,
        windows: vec![WindowSpec::default(); 3],
    };
    let bytes = encode(&spec).unwrap();
    assert_eq!(
        bytes.len(),
        420 + 100 * 8 + 2 * 10 * 16 + 3 * 164 + 3 * 108 + 4
    );
    // two further load points: their valve commands and nominal ΔP rows
    let kg = |m: i32| crane_core::Kilograms::from_raw(m << 16);
    spec.load = crane_core::encode::LoadSpec {
        points: vec![kg(72), kg(146), kg(220)],
        further: vec![
            crane_core::encode::LoadPointRows {
                valve_commands: spec.valve_commands.clone(),
                nominal_dp: spec.nominal_dp.clone(),
            };
            2
        ],
        range: (kg(62), kg(230)),
        ..crane_core::encode::LoadSpec::default()
    };
    let bytes = encode(&spec).unwrap();
    assert_eq!(
        bytes.len(),
        420 + 100 * 8 + 2 * 10 * 16 + 3 * 164 + 2 * (100 * 8 + 10 * 16) + 3 * 108 + 4
    );
    // five oil points at three load anchors, an offset row every two
    // nominal rows: 3 × 5 × 5 offset rows of 16 bytes and 5 × 5 drift
    // rows of 6 (q2, q3, q4 as i16)
    let celsius = |t: i32| crane_core::Celsius::from_raw(t * crane_core::Celsius::SCALE);
    let oil_rows = 5;
    spec.oil = crane_core::encode::OilSpec {
        points: [20, 30, 40, 55, 70].map(celsius).to_vec(),
        load_anchors: 3,
        row_stride: 2,
        offsets: vec![vec![vec![[Pascal::from_raw(0); 4]; oil_rows]; 5]; 3],
        drift: vec![vec![[JointPos::from_raw(0); 3]; oil_rows]; 5],
        range: (celsius(19), celsius(71)),
        sensor: crane_core::OilSensorCalibration::REFERENCE,
    };
    let bytes = encode(&spec).unwrap();
    assert_eq!(
        bytes.len(),
        420 + 100 * 8
            + 2 * 10 * 16
            + 3 * 164
            + 2 * (100 * 8 + 10 * 16)
            + 3 * 5 * 5 * 16
            + 5 * 5 * 6
            + 3 * 108
            + 4
    );
    spec.oil = crane_core::encode::OilSpec::default();
    // a further point without its rows is refused
    spec.load.further.pop();
    assert_eq!(
        encode(&spec),
        Err(crane_core::encode::EncodeError::LoadPoints)
    );
}

fn edit(f: impl FnOnce(&mut Vec<u8>)) -> Result<(), TableError> {
    let mut b = common::bytes();
    f(&mut b);
    MotionTable::parse(&b).map(|_| ())
}

fn edit_fixed(f: impl FnOnce(&mut Vec<u8>)) -> Result<(), TableError> {
    edit(|b| {
        f(b);
        fix_crc(b);
    })
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}
fn put_i32(b: &mut [u8], at: usize, v: i32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}
fn put_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn out_of_range(field: &'static str) -> Result<(), TableError> {
    Err(TableError::ValueOutOfRange { field })
}

#[test]
fn structural_errors_and_their_messages() {
    let e = MotionTable::parse(&common::bytes()[..100]).unwrap_err();
    assert_eq!(
        e,
        TableError::Truncated {
            needed: crane_core::table::HEADER_LEN + 4,
            actual: 100
        }
    );
    assert_eq!(e.to_string(), "table truncated: 100 bytes, 424 needed");

    let full = common::bytes();
    let e = MotionTable::parse(&full[..full.len() - 1]).unwrap_err();
    assert_eq!(
        e,
        TableError::Truncated {
            needed: full.len(),
            actual: full.len() - 1
        }
    );

    let e = edit(|b| b[0] = b'X').unwrap_err();
    assert_eq!(e, TableError::BadMagic);
    assert_eq!(e.to_string(), "not a motion table (bad magic)");

    let e = edit(|b| put_u16(b, 4, 15)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "unsupported table format version 15 (this build reads 14)"
    );
    // a version-13 table (no positioning) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 13)).unwrap_err();
    assert!(
        e.to_string().contains("version 13 is no longer read"),
        "{e}"
    );
    // a version-12 table (the paper's ΔP) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 12)).unwrap_err();
    assert!(
        e.to_string().contains("version 12 is no longer read"),
        "{e}"
    );
    // an area ratio of 0 or above 1 (2¹⁵) is refused, naming it
    for bad in [0u16, 32_769] {
        let e = edit_fixed(|b| put_u16(b, 322, bad)).unwrap_err();
        assert_eq!(
            e,
            TableError::ValueOutOfRange {
                field: "area_ratio"
            },
            "{bad}"
        );
    }
    // a version-11 table (the telescope's oil drift alone) says to re-bake
    // it
    let e = edit(|b| put_u16(b, 4, 11)).unwrap_err();
    assert!(
        e.to_string().contains("version 11 is no longer read"),
        "{e}"
    );
    // a version-10 table (one residual limit) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 10)).unwrap_err();
    assert!(
        e.to_string().contains("version 10 is no longer read"),
        "{e}"
    );
    // a version-9 table (no pressure-residual models) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 9)).unwrap_err();
    assert!(e.to_string().contains("version 9 is no longer read"), "{e}");
    // a version-8 table (no telescope oil drift) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 8)).unwrap_err();
    assert!(e.to_string().contains("version 8 is no longer read"), "{e}");
    // a version-7 table (no telescope reference switch) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 7)).unwrap_err();
    assert!(e.to_string().contains("version 7 is no longer read"), "{e}");
    // a version-6 table (oil offsets of one load) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 6)).unwrap_err();
    assert!(e.to_string().contains("version 6 is no longer read"), "{e}");
    // a version-5 table (no oil points) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 5)).unwrap_err();
    assert_eq!(e, TableError::UnsupportedVersion { found: 5 });
    assert!(e.to_string().contains("re-bake"), "{e}");
    // a version-4 table (one load point) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 4)).unwrap_err();
    assert_eq!(e, TableError::UnsupportedVersion { found: 4 });
    assert!(e.to_string().contains("re-bake"), "{e}");
    // a version-3 table (no control mode) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 3)).unwrap_err();
    assert_eq!(e, TableError::UnsupportedVersion { found: 3 });
    assert!(e.to_string().contains("re-bake"), "{e}");
    // a version-2 table (full-size windows) says to re-bake it
    let e = edit(|b| put_u16(b, 4, 2)).unwrap_err();
    assert_eq!(e, TableError::UnsupportedVersion { found: 2 });
    assert!(e.to_string().contains("re-bake"), "{e}");
    // a version-1 table (160-byte header) is named as such, whatever its
    // length, with the way out
    let mut v1 = common::bytes()[..170].to_vec();
    put_u16(&mut v1, 4, 1);
    let e = MotionTable::parse(&v1).unwrap_err();
    assert_eq!(e, TableError::UnsupportedVersion { found: 1 });
    assert!(e.to_string().contains("re-bake"), "{e}");

    let e = edit(|b| put_u16(b, 6, 128)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "inconsistent length: header_len is 128, the format requires 420"
    );

    let e = edit(|b| b.push(0)).unwrap_err();
    assert_eq!(
        e,
        TableError::InconsistentLength {
            field: "table size",
            expected: full.len(),
            actual: full.len() + 1
        }
    );

    // more samples declared than present
    let e = edit_fixed(|b| put_u32(b, 44, 5000)).unwrap_err();
    assert!(matches!(e, TableError::Truncated { .. }), "{e:?}");

    let e = edit(|b| b[HEADER_LEN + 3] ^= 0x10).unwrap_err();
    assert!(matches!(e, TableError::CrcMismatch { .. }), "{e:?}");
    assert!(e.to_string().starts_with("CRC mismatch: stored 0x"), "{e}");
}

#[test]
fn scale_errors() {
    let e = edit_fixed(|b| put_u16(b, 52, 32768u16)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "unsupported fixed-point scale: valve_full_scale"
    );
    assert_eq!(
        edit_fixed(|b| b[54] = 15),
        Err(TableError::UnsupportedScale {
            field: "joint_frac_bits"
        })
    );
    assert_eq!(
        edit_fixed(|b| put_u32(b, 56, 1000)),
        Err(TableError::UnsupportedScale {
            field: "pressure_lsb_pa"
        })
    );
}

#[test]
fn value_range_errors() {
    let valve0 = HEADER_LEN;
    let nominal0 = HEADER_LEN + 50 * 8;
    let nominal_dp0 = nominal0 + 10 * 16;
    let segment0 = nominal_dp0 + 10 * 16;
    let e = edit_fixed(|b| b[8..40].fill(0)).unwrap_err();
    assert_eq!(e.to_string(), "value out of range: name");
    assert_eq!(edit_fixed(|b| b[8] = 0xff), out_of_range("name"));
    assert_eq!(edit_fixed(|b| b[30] = b'x'), out_of_range("name"));
    assert_eq!(
        edit_fixed(|b| put_u32(b, 40, 50)),
        out_of_range("table_period_us")
    );
    assert_eq!(
        edit_fixed(|b| put_u32(b, 44, 1)),
        out_of_range("sample_count")
    );
    assert_eq!(edit_fixed(|b| b[48] = 5), out_of_range("joint_count"));
    assert_eq!(edit_fixed(|b| b[49] = 3), out_of_range("valve_count"));
    assert_eq!(
        edit_fixed(|b| b[50] = 4),
        out_of_range("pressure_channel_count")
    );
    assert_eq!(
        edit_fixed(|b| put_u16(b, 156, (MAX_SEGMENTS + 1) as u16)),
        out_of_range("estimator_count")
    );
    assert_eq!(edit_fixed(|b| b[51] = 3), out_of_range("estimator_kind"));
    assert_eq!(
        edit_fixed(|b| put_u16(b, 158, 5)),
        out_of_range("window_samples")
    );
    assert_eq!(
        edit_fixed(|b| b[55] = 0x10),
        out_of_range("observed_joints")
    );
    assert_eq!(
        edit_fixed(|b| put_u16(b, 150, 0)),
        out_of_range("filter_alpha")
    );
    // the residual limit's slopes (314, 315): any i8 (the run's limit is
    // at least 1 whatever they are: `residual::run_limit_q8`)
    assert_eq!(edit_fixed(|b| b[314] = 0x80), Ok(()));
    assert_eq!(edit_fixed(|b| b[315] = 0x7F), Ok(()));
    // the band's scale mass (offset 188): 0 … 1000 kg
    assert_eq!(edit_fixed(|b| b[191] = 0x80), out_of_range("band_mass"));
    assert_eq!(
        edit_fixed(|b| put_i32(b, 188, 1001 << 16)),
        out_of_range("band_mass")
    );
    assert_eq!(edit_fixed(|b| put_i32(b, 188, 1000 << 16)), Ok(()));
    assert_eq!(
        edit_fixed(|b| put_i32(b, nominal_dp0 + 8, 1 << 27)),
        out_of_range("nominal_dp")
    );
    assert_eq!(
        edit_fixed(|b| put_u16(b, 60, 0)),
        out_of_range("nominal_stride")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, 64, 65 << 16)),
        out_of_range("initial")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, 80, -1)),
        out_of_range("start_tolerance")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, 96, 0)),
        out_of_range("max_deviation")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, 112, 30_000_000)),
        out_of_range("dp_allowed")
    );
    assert_eq!(
        edit_fixed(|b| put_u16(b, 146, 4000)),
        out_of_range("sensor.valid_range")
    );
    assert_eq!(
        edit_fixed(|b| put_u32(b, 152, 0)),
        out_of_range("sensor.pa_per_count_q16")
    );
    assert_eq!(
        edit_fixed(|b| put_u16(b, valve0 + 2, 0x8000)),
        out_of_range("valve_command")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, nominal0 + 4, i32::MIN)),
        out_of_range("nominal")
    );
    assert_eq!(
        edit_fixed(|b| put_u32(b, segment0 + 4, 0)),
        out_of_range("segment.window")
    );
    assert_eq!(
        edit_fixed(|b| put_u32(b, segment0 + 4, 51)),
        out_of_range("segment.window")
    );
    // second segment starts inside the first
    let segment1 = segment0 + 20 + 4 * 16;
    assert_eq!(
        edit_fixed(|b| put_u32(b, segment1, 20)),
        out_of_range("segment.window")
    );
    assert_eq!(
        edit_fixed(|b| b[segment0 + 8] = 4),
        out_of_range("segment.actuator")
    );
    assert_eq!(
        edit_fixed(|b| b[segment0 + 9] = 9),
        out_of_range("segment.order")
    );
    assert_eq!(
        edit_fixed(|b| b[segment0 + 10] = 1),
        out_of_range("segment.reserved")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, segment0 + 12, 7_000_000)),
        out_of_range("segment.dp_domain")
    );
    assert_eq!(
        edit_fixed(|b| put_i32(b, segment0 + 20, 1 << 30)),
        out_of_range("segment.coefficient")
    );
}

#[test]
fn encoder_rejects_inconsistent_specs() {
    let mut s = common::spec();
    s.name = String::new();
    assert_eq!(encode(&s), Err(EncodeError::BadName));
    let mut s = common::spec();
    s.nominal.pop();
    assert_eq!(
        encode(&s),
        Err(EncodeError::NominalRows {
            expected: 10,
            actual: 9
        })
    );
    let mut s = common::spec();
    common::segs(&mut s)[0].control_points[2].pop();
    assert_eq!(encode(&s), Err(EncodeError::ControlPoints { segment: 0 }));
    let mut s = common::spec();
    common::segs(&mut s)[0].dp_high = Pascal::from_raw(0);
    assert_eq!(
        encode(&s),
        Err(EncodeError::Invalid(TableError::ValueOutOfRange {
            field: "segment.dp_domain"
        }))
    );
    assert_eq!(
        EncodeError::NominalRows {
            expected: 10,
            actual: 9
        }
        .to_string(),
        "9 nominal rows given, 10 needed"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    /// Arbitrary bytes never panic the parser.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = MotionTable::parse(&bytes);
    }

    /// Random bytes behind a valid magic and version get further into the
    /// parser; still no panic and (practically always) a rejection.
    #[test]
    fn random_bodies_are_rejected(mut bytes in proptest::collection::vec(any::<u8>(), 164..2000)) {
        bytes[..4].copy_from_slice(b"CRMT");
        bytes[4..6].copy_from_slice(&1u16.to_le_bytes());
        bytes[6..8].copy_from_slice(&160u16.to_le_bytes());
        prop_assert!(MotionTable::parse(&bytes).is_err());
    }

    /// Every single-bit flip of a valid table is rejected (CRC-32 detects
    /// every single-bit error), wherever it lands.
    #[test]
    fn bit_flips_are_rejected(bit in 0usize..(common::bytes().len() * 8)) {
        let mut b = common::bytes();
        b[bit / 8] ^= 1 << (bit % 8);
        prop_assert!(MotionTable::parse(&b).is_err());
    }

    /// Multi-byte corruption with the CRC recomputed: never a panic; when
    /// accepted, the table re-encodes consistently (all accessors in range).
    #[test]
    fn corrupted_tables_with_fixed_crc_never_panic(
        edits in proptest::collection::vec((0usize..1000, any::<u8>()), 1..8)
    ) {
        let mut b = common::bytes();
        let n = b.len() - 4;
        for (at, v) in edits {
            b[at % n] = v;
        }
        fix_crc(&mut b);
        if let Ok(t) = MotionTable::parse(&b) {
            for k in 0..t.header().sample_count + 2 {
                for v in t.valve_commands(k) {
                    prop_assert!(v.raw() >= -32767);
                }
            }
        }
    }

    /// Random valid specs round-trip exactly.
    #[test]
    fn random_specs_round_trip(
        samples in 2usize..300,
        stride in 1u16..20,
        period in 1000u32..100_000,
        seed in any::<i16>(),
    ) {
        let mut s = common::spec();
        s.table_period_us = period;
        s.valve_commands = (0..samples)
            .map(|k| std::array::from_fn(|v| ValveCommand::from_raw(seed.wrapping_add((k * 31 + v * 7) as i16).max(-32767))))
            .collect();
        s.nominal_stride = stride;
        let rows = (samples - 1) / stride as usize + 1;
        s.nominal = (0..rows).map(|r| [JointPos::from_raw(r as i32); 4]).collect();
        s.nominal_dp = (0..rows).map(|r| [Pascal::from_raw(1000 * r as i32 - 7); 4]).collect();
        common::segs(&mut s).truncate(1);
        common::segs(&mut s)[0].end = samples as u32;
        let bytes = encode(&s).unwrap();
        let t = MotionTable::parse(&bytes).unwrap();
        prop_assert_eq!(t.header().sample_count as usize, samples);
        for (k, row) in s.valve_commands.iter().enumerate() {
            prop_assert_eq!(&t.valve_commands(k as u32), row);
        }
        for (r, row) in s.nominal.iter().enumerate() {
            prop_assert_eq!(&t.nominal_row(r as u32), row);
        }
        for (r, row) in s.nominal_dp.iter().enumerate() {
            prop_assert_eq!(&t.nominal_dp_row(r as u32), row);
        }
    }
}

/// A pressure-map spec: the fixture's 50 samples in a rest window and
/// windows of 20 samples (1 + ⌈49/20⌉ = 4 windows), slew unobserved.
fn map_spec() -> TableSpec {
    let mut s = common::spec();
    s.observed_joints = 0b1110;
    s.estimator = EstimatorSpec::PressureMap {
        window_samples: 20,
        map_actuators: 0b1110,
        windows: (0..4)
            .map(|w| WindowSpec {
                bias: [
                    JointPos::from_raw(0),
                    JointPos::from_raw(w),
                    JointPos::from_raw(-w),
                    JointPos::from_raw(3),
                ],
                gains: [[0; 4], [0, 2, 3, 4], [0, 6, -7, 8], [0, 0, 9, 0]],
                domain: [(Pascal::from_raw(-1000 * w), Pascal::from_raw(2000)); 4],
                prior: if w == 0 {
                    [[0; 4]; 4]
                } else {
                    [[0; 4], [0, w, 0, 0], [0, 0, -w, 0], [0, 0, 0, 1 << 24]]
                },
                load_gains: [[0; 4], [0, 5 * w, 0, 0], [0; 4], [0, 0, 0, -w]],
                load_bias: [0, w, 0, -3],
            })
            .collect(),
    };
    s
}

/// The map spec's layout: three rows (q2, q3, q4), three gain columns
/// (actuators 1–3); words: biases 0–2, gains 3–11, band lows 12–15, band
/// highs 16–19, prior weights 20–28.
fn map_layout() -> WindowLayout {
    WindowLayout::new(0b1110, 0b1110)
}

#[test]
fn pressure_map_round_trips_and_is_validated() {
    let spec = map_spec();
    let bytes = encode(&spec).unwrap();
    let t = MotionTable::parse(&bytes).unwrap();
    assert_eq!(t.header().estimator, EstimatorKind::PressureMap);
    assert_eq!(t.header().estimator_count, 4);
    assert_eq!(t.header().window_samples, 20);
    assert_eq!(t.header().observed_joints, 0b1110);
    assert!(t.segments().is_empty());
    // window of each sample: rest window for 0, then 20 samples each
    for (sample, w) in [(0, 0), (1, 1), (20, 1), (21, 2), (41, 3), (49, 3), (500, 3)] {
        assert_eq!(t.window_index(sample), w, "sample {sample}");
    }
    assert_eq!(*t.window_layout(), map_layout());
    assert_eq!(t.window_bytes(3).len(), 164);
    assert!(t.window_bytes(4).is_empty());
    let w2 = t.window_bytes(2);
    let word = |k: usize| i32::from_le_bytes(w2[4 * k..4 * k + 4].try_into().unwrap());
    // q2's bias, q2's gain on actuator 1, q3's on actuator 3, actuator 0's
    // band low, q3's prior weight on its own start deviation, q2's load
    // gain on actuator 1, q4's load bias
    assert_eq!(
        (
            word(0),
            word(3),
            word(3 + 5),
            word(12),
            word(20 + 4),
            word(29),
            word(40)
        ),
        (2, 2, 8, -2000, -2, 10, -3)
    );
    // a coefficient the layout does not store is refused, not dropped
    for outside in [
        |w: &mut WindowSpec| w.gains[0][1] = 1, // the unobserved slew's row
        |w: &mut WindowSpec| w.gains[2][0] = 1, // actuator 0 is not mapped
        |w: &mut WindowSpec| w.prior[1][0] = 1, // the slew's start deviation
        |w: &mut WindowSpec| w.bias[0] = JointPos::from_raw(1),
        |w: &mut WindowSpec| w.load_gains[1][0] = 1, // actuator 0 is not mapped
        |w: &mut WindowSpec| w.load_bias[0] = 1,     // the slew's row
    ] {
        let mut s = map_spec();
        if let EstimatorSpec::PressureMap { windows, .. } = &mut s.estimator {
            outside(&mut windows[2]);
        }
        assert_eq!(
            encode(&s),
            Err(EncodeError::WindowOutsideLayout { window: 2 })
        );
    }

    let mut s = map_spec();
    if let EstimatorSpec::PressureMap { windows, .. } = &mut s.estimator {
        windows.pop();
    }
    assert_eq!(
        encode(&s),
        Err(EncodeError::Windows {
            expected: 4,
            actual: 3
        })
    );
    // a domain upside down or too wide, a bias out of range
    let windows_at = HEADER_LEN + 50 * 8 + 2 * 10 * 16;
    let at = |w: usize, word: usize| windows_at + w * map_layout().len() + 4 * word;
    let edited = |f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = bytes.clone();
        f(&mut b);
        fix_crc(&mut b);
        MotionTable::parse(&b).map(|_| ())
    };
    assert_eq!(
        edited(&|b| put_i32(b, at(2, 12), 3000)),
        out_of_range("window.domain")
    );
    assert_eq!(
        edited(&|b| put_i32(b, at(2, 16), (1 << 26) + 1)),
        out_of_range("window.domain")
    );
    assert_eq!(
        edited(&|b| put_i32(b, at(0, 1), 65 << 16)),
        out_of_range("window.bias")
    );
    // a prior in the rest window
    assert_eq!(
        edited(&|b| put_i32(b, at(0, 20 + 4), 1)),
        out_of_range("window.prior")
    );
    // a map-actuator bit beyond the four actuators, or on a Bezier table
    assert_eq!(
        edited(&|b| b[178] = 0b1_0000),
        out_of_range("map_actuators")
    );
    let mut bezier = common::bytes();
    bezier[178] = 0b0010;
    fix_crc(&mut bezier);
    assert_eq!(
        MotionTable::parse(&bezier).map(|_| ()),
        out_of_range("map_actuators")
    );
    // a window count that does not match the samples
    assert_eq!(
        edited(&|b| put_u16(b, 158, 10)),
        out_of_range("estimator_count")
    );
}

/// The pressure-residual models (FORMAT.md "Supervision: the pressure
/// residual"): the limit at offset 226 and each window's G, c, h, k and U
/// over the map actuators, in that order, round trip; none is a window
/// of zeros; a count other than the windows', a coefficient of an actuator
/// outside the map, or models for a Bezier table are refused.
#[test]
fn pressure_residual_models_round_trip_and_are_validated() {
    use crane_core::encode::{ResidualSpec, ResidualWindow};
    let mut spec = map_spec();
    let window = |w: i32| {
        let mut r = ResidualWindow::default();
        for a in 1..4 {
            for b in 1..4 {
                r.carry[a][b] = 100 * w + 10 * a as i32 + b as i32;
                r.whiten[a][b] = -(100 * w + 10 * a as i32 + b as i32);
            }
            r.offset[a] = Pascal::from_raw(1000 * w + a as i32);
            r.load[a] = 2000 * w + a as i32;
            r.oil[a] = 3000 * w + a as i32;
        }
        r
    };
    spec.residual = ResidualSpec {
        limit_q8: 0x1234,
        limit_slopes: [-5, 77],
        windows: (0..4).map(window).collect(),
    };
    let bytes = encode(&spec).unwrap();
    let t = MotionTable::parse(&bytes).unwrap();
    assert_eq!(t.header().residual_limit_q8, 0x1234);
    assert_eq!(u16::from_le_bytes([bytes[226], bytes[227]]), 0x1234);
    assert_eq!(t.header().residual_limit_slopes, [-5, 77]);
    assert_eq!([bytes[314], bytes[315]], [(-5i8).to_le_bytes()[0], 77]);
    let m = t.residual_bytes(2);
    assert_eq!(m.len(), 108);
    let word = |k: usize| i32::from_le_bytes(m[4 * k..4 * k + 4].try_into().unwrap());
    // G row-major over actuators 1–3: G_12 (row 1, column 2) is word 1
    assert_eq!(word(1), 212);
    assert_eq!(word(9), 2001); // c_1
    assert_eq!(word(12), 4001); // h_1
    assert_eq!(word(17), 6003); // k_3
    assert_eq!(word(26), -233); // U_33
    assert!(t.residual_bytes(4).is_empty());
    // none given: every window's words 0, the same length
    spec.residual = ResidualSpec::default();
    let plain = encode(&spec).unwrap();
    assert_eq!(plain.len(), bytes.len());
    let t = MotionTable::parse(&plain).unwrap();
    assert!(t.residual_bytes(0).iter().all(|b| *b == 0));
    assert_eq!(t.header().residual_limit_q8, 0);
    // refused: three windows for four, the slew's column, a Bezier table's
    spec.residual.windows = (0..3).map(window).collect();
    assert_eq!(encode(&spec), Err(EncodeError::Residual));
    let mut slew = window(1);
    slew.carry[0][1] = 1;
    spec.residual.windows = vec![window(0), slew, window(2), window(3)];
    assert_eq!(encode(&spec), Err(EncodeError::Residual));
    let mut bezier = common::spec();
    bezier.residual.limit_q8 = 1;
    assert_eq!(encode(&bezier), Err(EncodeError::Residual));
    let mut bezier = common::spec();
    bezier.residual.limit_slopes = [0, 1];
    assert_eq!(encode(&bezier), Err(EncodeError::Residual));
}
