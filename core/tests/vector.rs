//! Golden-vector records: round trips of every field and every fault kind,
//! hand-checked byte layouts, and each decoding error with its message.

use crane_core::vector::{
    decode_commissioning_input, decode_commissioning_output, decode_input, decode_output,
    encode_commissioning_input, encode_commissioning_output, encode_input, encode_output,
    VectorError, VectorHeader, HEADER_LEN, INPUT_LEN, OUTPUT_LEN,
};
use crane_core::Estimate;
use crane_core::{
    Fault, JointPos, OperatorInputs, Pascal, SensorReadings, State, Status, StepOutput,
    ValveCommand,
};
use proptest::prelude::*;

/// The operator inputs of an operator byte, as `crane_core::vector`'s
/// input record lays the bits out (bit 0 enable … bit 4 slew reference, bit 5 telescope reference).
fn inputs_of(bits: u8) -> OperatorInputs {
    OperatorInputs {
        enable: bits & 1 != 0,
        start: bits & 2 != 0,
        stop: bits & 4 != 0,
        reset: bits & 8 != 0,
        slew_reference: bits & 16 != 0,
        telescope_reference: bits & 32 != 0,
    }
}

fn fault_strategy() -> impl Strategy<Value = Option<Fault>> {
    prop_oneof![
        Just(None),
        (any::<u8>(), any::<u16>())
            .prop_map(|(channel, counts)| Some(Fault::SensorOutOfRange { channel, counts })),
        (any::<u8>(), any::<i32>()).prop_map(|(actuator, dp)| Some(Fault::PressureOutOfRange {
            actuator,
            dp: Pascal::from_raw(dp)
        })),
        (any::<u8>(), any::<u32>())
            .prop_map(|(joint, deviation)| Some(Fault::DeviationExceeded { joint, deviation })),
        (any::<u8>(), any::<u32>())
            .prop_map(|(joint, deviation)| Some(Fault::StartOutOfTolerance { joint, deviation })),
        Just(Some(Fault::OperatorStop)),
        Just(Some(Fault::DeadManReleased)),
        Just(Some(Fault::DeadlineMissed)),
        Just(Some(Fault::OutputFailed)),
        any::<u8>().prop_map(|channel| Some(Fault::SensorStuck { channel })),
        (any::<u8>(), any::<u16>())
            .prop_map(|(channel, counts)| Some(Fault::SensorJump { channel, counts })),
        any::<u8>().prop_map(|actuator| Some(Fault::PressureOffBand { actuator })),
        Just(Some(Fault::SlewNotAtReference)),
        Just(Some(Fault::TelescopeNotAtReference)),
        (any::<u8>(), any::<u32>())
            .prop_map(|(joint, growth)| Some(Fault::DeviationGrew { joint, growth })),
        any::<u32>().prop_map(|residual| Some(Fault::PressureResidual { residual })),
        any::<bool>().prop_map(|made| Some(Fault::SlewReferenceMismatch { made })),
        any::<u8>().prop_map(|joint| Some(Fault::TrimSaturated { joint })),
        any::<i32>().prop_map(|raw| Some(Fault::PayloadOutOfRange {
            estimated: crane_core::Kilograms::from_raw(raw)
        })),
        (any::<u8>(), any::<u32>())
            .prop_map(|(joint, deviation)| Some(Fault::KitFollowingError { joint, deviation })),
        (any::<u8>(), any::<u16>())
            .prop_map(|(channel, counts)| Some(Fault::KitSensorOutOfRange { channel, counts })),
    ]
}

fn output_strategy() -> impl Strategy<Value = StepOutput> {
    let state = prop_oneof![
        Just(State::Idle),
        Just(State::Armed),
        Just(State::Running),
        Just(State::Finished),
        Just(State::Aborted)
    ];
    let estimate = proptest::option::of((any::<[i32; 4]>(), 0u8..16, 0u8..16).prop_map(
        |(j, out_of_domain, unobserved)| Estimate {
            joints: j.map(JointPos::from_raw),
            out_of_domain,
            unobserved,
        },
    ));
    (
        any::<[i16; 4]>(),
        state,
        any::<u32>(),
        estimate,
        fault_strategy(),
    )
        .prop_map(|(v, state, sample, estimate, fault)| StepOutput {
            valves: v.map(ValveCommand::from_raw),
            status: Status {
                state,
                sample,
                estimate,
                fault,
            },
        })
}

proptest! {
    #[test]
    fn output_records_round_trip(out in output_strategy()) {
        let bytes = encode_output(&out);
        prop_assert_eq!(decode_output(&bytes), Ok(out));
    }

    #[test]
    fn input_records_round_trip(counts in any::<[u16; 8]>(), oil_counts in any::<u16>(), bits in 0u8..32) {
        let inputs = inputs_of(bits);
        let readings = SensorReadings { counts, oil_counts };
        let bytes = encode_input(&readings, inputs);
        prop_assert_eq!(bytes[18], bits);
        prop_assert_eq!(decode_input(&bytes), Ok((readings, inputs)));
    }

    #[test]
    fn commissioning_records_round_trip(
        kit in any::<[u16; 4]>(), counts in any::<[u16; 8]>(), oil_counts in any::<u16>(),
        bits in 0u8..32, row in any::<u32>(), phase in any::<u8>(), raw in any::<[i16; 4]>(),
    ) {
        let inputs = inputs_of(bits);
        let readings = SensorReadings { counts, oil_counts };
        let bytes = encode_commissioning_input(&kit, &readings, inputs);
        // the kit's counts first, little-endian, then the input record
        prop_assert_eq!(u16::from_le_bytes([bytes[2], bytes[3]]), kit[1]);
        prop_assert_eq!(&bytes[8..], &encode_input(&readings, inputs)[..]);
        prop_assert_eq!(decode_commissioning_input(&bytes), Ok((kit, readings, inputs)));
        let commands = raw.map(ValveCommand::from_raw);
        let out = encode_commissioning_output(row, phase, &commands);
        prop_assert_eq!(u32::from_le_bytes([out[0], out[1], out[2], out[3]]), row);
        prop_assert_eq!(decode_commissioning_output(&out), Ok((row, phase, commands)));
    }

    #[test]
    fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
        let _ = decode_output(&bytes);
        let _ = decode_input(&bytes);
        let _ = VectorHeader::decode(&bytes);
        let _ = decode_commissioning_input(&bytes);
        let _ = decode_commissioning_output(&bytes);
    }
}

#[test]
fn input_record_layout_is_little_endian_counts_oil_then_bits() {
    let mut counts = [0u16; 8];
    counts[0] = 0x0102;
    counts[7] = 0x0fff;
    let inputs = OperatorInputs {
        enable: true,
        start: false,
        stop: true,
        reset: false,
        slew_reference: true,
        telescope_reference: true,
    };
    let readings = SensorReadings {
        counts,
        oil_counts: 0x0a0b,
    };
    let bytes = encode_input(&readings, inputs);
    assert_eq!(bytes.len(), INPUT_LEN);
    assert_eq!(&bytes[0..2], &[0x02, 0x01]);
    assert_eq!(&bytes[14..16], &[0xff, 0x0f]);
    assert_eq!(&bytes[16..18], &[0x0b, 0x0a]);
    assert_eq!(bytes[18], 0b11_0101);
}

#[test]
fn output_record_layout_matches_the_documented_offsets() {
    let out = StepOutput {
        valves: [1, -1, 0, 32767].map(ValveCommand::from_raw),
        status: Status {
            state: State::Aborted,
            sample: 0x0403_0201,
            estimate: None,
            fault: Some(Fault::PressureOutOfRange {
                actuator: 2,
                dp: Pascal::from_raw(-2),
            }),
        },
    };
    let b = encode_output(&out);
    assert_eq!(b.len(), OUTPUT_LEN);
    assert_eq!(&b[0..4], &[1, 0, 0xff, 0xff]);
    assert_eq!(b[8], 4, "aborted");
    assert_eq!(&b[9..13], &[1, 2, 3, 4]);
    assert!(b[13..31].iter().all(|x| *x == 0), "no estimate");
    assert_eq!(&b[31..37], &[2, 2, 0xfe, 0xff, 0xff, 0xff]);
}

#[test]
fn header_round_trips_and_trims_the_name() {
    let h = VectorHeader::new("circle", 10_000, 1380);
    let bytes = h.encode();
    assert_eq!(bytes.len(), HEADER_LEN);
    assert_eq!(&bytes[0..4], b"CGV2");
    let back = VectorHeader::decode(&bytes).unwrap();
    assert_eq!(back, h);
    assert_eq!(back.name(), Ok("circle"));
    assert_eq!((back.period_us, back.ticks), (10_000, 1380));
}

#[test]
fn decoding_errors_name_the_problem() {
    let mut bytes = VectorHeader::new("circle", 10_000, 3).encode();
    assert_eq!(
        VectorHeader::decode(&bytes[..40]),
        Err(VectorError::Truncated)
    );
    bytes[0] = b'X';
    let e = VectorHeader::decode(&bytes).unwrap_err();
    assert_eq!(e, VectorError::BadMagic);
    assert_eq!(e.to_string(), "not a golden-vector input file (bad magic)");

    let mut bytes = VectorHeader::new("circle", 10_000, 3).encode();
    bytes[4 + 8] = b'x'; // text after the NUL padding
    let e = VectorHeader::decode(&bytes).unwrap_err();
    assert_eq!(e.to_string(), "motion name is not NUL-padded UTF-8");
    let mut bytes = VectorHeader::new("circle", 10_000, 3).encode();
    bytes[4] = 0xff; // not UTF-8
    assert_eq!(VectorHeader::decode(&bytes), Err(VectorError::BadName));

    let mut rec = encode_input(
        &SensorReadings {
            counts: [0; 8],
            oil_counts: 0,
        },
        OperatorInputs::default(),
    );
    rec[18] = 0x40;
    let e = decode_input(&rec).unwrap_err();
    assert_eq!(e.to_string(), "operator byte 0x40 has bits set above bit 5");
    assert_eq!(decode_input(&rec[..18]), Err(VectorError::Truncated));
    assert_eq!(
        VectorError::Truncated.to_string(),
        "record shorter than its fixed length"
    );

    let out = StepOutput {
        valves: [ValveCommand::NEUTRAL; 4],
        status: Status {
            state: State::Idle,
            sample: 0,
            estimate: None,
            fault: None,
        },
    };
    let mut b = encode_output(&out);
    b[8] = 9;
    let e = decode_output(&b).unwrap_err();
    assert_eq!(e.to_string(), "unknown state or fault code 9");
    let mut b = encode_output(&out);
    b[31] = 25; // fault codes end at 24 (PressureResidual)
    assert_eq!(decode_output(&b), Err(VectorError::BadCode { code: 25 }));
    let mut b = encode_output(&out);
    b[13] = 2;
    assert_eq!(decode_output(&b), Err(VectorError::BadCode { code: 2 }));
    let b = encode_output(&out);
    assert_eq!(decode_output(&b[..36]), Err(VectorError::Truncated));
}

/// A name whose 32nd byte falls inside a character is cut before that
/// character, so the header's name decodes (before: the raw bytes were cut
/// and the name did not decode).
#[test]
fn a_long_name_is_cut_at_a_character_boundary() {
    let name = format!("{}é-more", "a".repeat(31));
    let h = VectorHeader::new(&name, 10_000, 5);
    assert_eq!(h.name().unwrap(), "a".repeat(31));
    let decoded = VectorHeader::decode(&h.encode()).unwrap();
    assert_eq!(decoded.name().unwrap(), "a".repeat(31));
    assert_eq!(
        VectorHeader::new("circle", 10_000, 5).name().unwrap(),
        "circle"
    );
}
