//! Golden vectors: the recorded inputs alone reproduce the host's outputs
//! through a fresh `Controller` (so a target that plays them needs nothing
//! else), the aborted cases abort for the reason they were built for, and
//! the library motions with the pressure map run to the end.

use std::path::PathBuf;

use crane_core::vector::{
    decode_input, decode_output, VectorHeader, HEADER_LEN, INPUT_LEN, OUTPUT_LEN,
};
use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::ZEROING_OUTPUT;
use crane_core::{Controller, Fault, MotionTable, State, StepOutput};
use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::replays::golden::write_cases;
use crane_sim::sim::cranes;

fn library() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/library"))
}

/// The reference tables (the paper's Bezier estimator), which the QEMU
/// build embeds beside the library.
fn reference() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../motions/reference"))
}

fn table(motion: &str) -> Vec<u8> {
    crane_sim::build::signing::find_table(&[&library(), &reference()], motion).unwrap()
}

#[test]
fn recorded_inputs_reproduce_the_expected_outputs_and_reasons() {
    let out = std::env::temp_dir().join(format!("crane-golden-{}", std::process::id()));
    let lab = cranes::build("lab", &PlantParams::default_lab(), &Crane::umea_lab()).unwrap();
    let lines = write_cases(
        &lab,
        &PlantParams::default_lab(),
        &[&library(), &reference()],
        &out,
    )
    .unwrap();
    assert_eq!(lines.len(), 20);
    for line in &lines {
        let fields: Vec<&str> = line.split('\t').collect();
        let (name, motion) = (fields[0], fields[1]);
        let input = std::fs::read(out.join(format!("{name}.in"))).unwrap();
        let expected = std::fs::read(out.join(format!("{name}.expected"))).unwrap();
        let header = VectorHeader::decode(&input).unwrap();
        assert_eq!(header.name().unwrap(), motion);
        // both estimator kinds are covered
        let bytes = table(motion);
        let kind = MotionTable::parse(&bytes).unwrap().header().estimator;
        assert_eq!(
            kind == crane_core::table::EstimatorKind::PaperBezier,
            motion == "parabola-bezier",
            "{name}"
        );
        assert_eq!(input.len(), HEADER_LEN + header.ticks as usize * INPUT_LEN);

        let (last, largest_trim) = replayed(name, &bytes, &input, &expected);
        // the positioned case moves the booms before the table plays (its
        // first running tick well after the start press); the others do
        // not
        let positioned = positioning_ticks(&bytes, &input);
        assert_eq!(
            positioned > 0,
            name == "pile-to-bunk-positioned",
            "{name}: {positioned} positioning ticks with valves open"
        );
        match name {
            "parabola-trim-offset" => assert!(largest_trim > 500, "{largest_trim}"),
            "parabola-trim" => assert!(largest_trim > 0),
            _ => assert_eq!(largest_trim, 0, "{name}"),
        }
        assert_reason(name, &last);
    }
}

/// Ticks of `input` replayed on `bytes` (zeroing as the board does)
/// whose state is positioning with a valve open.
fn positioning_ticks(bytes: &[u8], input: &[u8]) -> usize {
    let header = VectorHeader::decode(input).unwrap();
    let mut c = Controller::new(MotionTable::parse(bytes).unwrap(), header.period_us).unwrap();
    let mut zero = KeyOnZero::default();
    let mut count = 0;
    for (k, rec) in input[HEADER_LEN..].chunks(INPUT_LEN).enumerate() {
        let (readings, inputs) = decode_input(rec).unwrap();
        if k < usize::from(ZERO_TICKS) {
            zero.feed(Some(&readings));
            continue;
        }
        if k == usize::from(ZERO_TICKS) {
            let _ = c.set_zero(&zero);
        }
        let o = c.step(&readings, inputs);
        if o.status.state == State::Positioning && o.valves.iter().any(|v| v.raw() != 0) {
            count += 1;
        }
    }
    count
}

/// The case `name`'s input records replayed through a fresh controller of
/// `bytes`, each output equal to the expected one: the last output, and
/// the largest trim correction on any tick \[raw\].
fn replayed(name: &str, bytes: &[u8], input: &[u8], expected: &[u8]) -> (StepOutput, i32) {
    let header = VectorHeader::decode(input).unwrap();
    let motion = header.name().unwrap();
    let table = MotionTable::parse(bytes).unwrap();
    let mut c = Controller::new(table, header.period_us).unwrap();
    let mut last = None;
    // the trim tables' vectors exercise the trim: a correction on a
    // running tick, as large as the inner boom's 0.02 rad start offset
    // asks for in the offset case
    let trimmed = c.table().header().control.trim().is_some();
    assert_eq!(trimmed, motion == "parabola-trim", "{name}");
    let mut largest_trim = 0i32;
    // the board's key-on zeroing: the first ZERO_TICKS records feed it
    // and play nothing; the controller then takes it, as the board's
    let mut zero = KeyOnZero::default();
    for (k, rec) in input[HEADER_LEN..].chunks(INPUT_LEN).enumerate() {
        let (readings, inputs) = decode_input(rec).unwrap();
        let o = if k < usize::from(ZERO_TICKS) {
            zero.feed(Some(&readings));
            ZEROING_OUTPUT
        } else {
            if k == usize::from(ZERO_TICKS) {
                let _ = c.set_zero(&zero);
            }
            c.step(&readings, inputs)
        };
        largest_trim = largest_trim.max(
            c.trim_correction()
                .iter()
                .map(|v| i32::from(v.raw()).abs())
                .max()
                .unwrap_or(0),
        );
        let e = decode_output(&expected[k * OUTPUT_LEN..(k + 1) * OUTPUT_LEN]).unwrap();
        assert_eq!(o, e, "{name} tick {k}");
        last = Some(o);
    }
    (last.unwrap(), largest_trim)
}

/// The case `name` ended as it was built to: finished, or refused or
/// aborted with its fault.
fn assert_reason(name: &str, last: &StepOutput) {
    match name {
        "circle"
        | "parabola"
        | "parabola-trim"
        | "parabola-trim-offset"
        | "pile-to-bunk"
        | "pile-to-bunk-positioned"
        | "parabola-empty-grapple"
        | "circle-rated-load"
        | "circle-hot-oil" => {
            assert_eq!(last.status.state, State::Finished, "{name}")
        }
        // 260 kg against a table calibrated to 220 kg: refused at start,
        // with the mass it read (within 3 kg of the true one)
        "parabola-overload" => match last.status.fault {
            Some(Fault::PayloadOutOfRange { estimated }) => {
                assert!((estimated.to_f64() - 260.0).abs() < 3.0, "{estimated:?}")
            }
            f => panic!("{f:?}"),
        },
        // 10 °C against a table whose oil points span 20 … 70 °C:
        // refused at start, with the temperature it read
        "parabola-cold-oil" => match last.status.fault {
            Some(Fault::OilTemperatureOutOfRange { measured }) => {
                assert!((measured.to_f64() - 10.0).abs() < 0.1, "{measured:?}")
            }
            f => panic!("{f:?}"),
        },
        // the paper's estimator on the healthy crane: with the lab
        // crane's transducer offsets in its readings (before the key-on
        // zeroing) its telescope estimate crossed the firmware's 0.06 m
        // bound after 444 of 503 samples; zeroed, it stays within and the
        // run finishes
        "parabola-bezier" => {
            assert_eq!(last.status.state, State::Finished, "{:?}", last.status)
        }
        "parabola-open-wire" => assert_eq!(
            last.status.fault,
            Some(Fault::SensorOutOfRange {
                channel: 3,
                counts: 0
            })
        ),
        "circle-dead-man" => assert_eq!(last.status.fault, Some(Fault::DeadManReleased)),
        "parabola-stop" => assert_eq!(last.status.fault, Some(Fault::OperatorStop)),
        "parabola-stuck" => {
            assert_eq!(last.status.fault, Some(Fault::SensorStuck { channel: 2 }))
        }
        "circle-refused-start" => assert!(
            matches!(
                last.status.fault,
                Some(Fault::StartOutOfTolerance { joint: 2, .. })
            ),
            "{:?}",
            last.status
        ),
        "parabola-spike" => assert!(
            matches!(
                last.status.fault,
                Some(Fault::SensorJump { channel: 2, .. })
            ),
            "{:?}",
            last.status
        ),
        // the inner boom falls behind from the start: the pressure
        // residual stops it first (the deviation growth and the band,
        // tested alone in plan_bake_replay, would a little later)
        "circle-dead-valve" => assert!(
            matches!(last.status.fault, Some(Fault::PressureResidual { .. })),
            "{:?}",
            last.status
        ),
        "parabola-slew-off-reference" => {
            assert_eq!(last.status.fault, Some(Fault::SlewNotAtReference))
        }
        other => panic!("unexpected case {other}"),
    }
}
