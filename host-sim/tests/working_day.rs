//! The library across the lab crane's envelope of tip masses, against the
//! working day's targets (held-out seeds the bake never used): every parabola
//! run from the empty grapple to the rated load finishes within the
//! campaign's 0.15 m, the booms' estimate is at most half the nominal
//! positions' error in every payload decile, and the tip mass estimated at
//! rest is within 3% of the rated load (RMS). (A table of one load point,
//! recorded at the lab's own 112 kg, refuses 2 kg more with
//! `StartOutOfTolerance`.)

use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::sim::cranes;
use crane_sim::studies::campaign::TOLERATED_TIP_M;
use crane_sim::studies::working_day::{summarize, working_day, Vary};

#[test]
fn the_parabola_serves_every_tip_mass_of_the_envelope() {
    let nominal = PlantParams::default_lab();
    let lab = cranes::build("lab", &nominal, &Crane::umea_lab()).unwrap();
    let envelope = lab.params.envelope.unwrap();
    let table = crane_sim::build::signing::read_table(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../motions/library/parabola.bin"
    )))
    .unwrap();
    let vary = Vary {
        payload: true,
        ..Vary::NONE
    };
    let runs = working_day(&table, &lab, &nominal, 60, vary).unwrap();
    let day = summarize("parabola", &runs, &envelope);
    assert_eq!(day.finished, day.runs, "{:?}", day.faults);
    assert!(day.tip_max_m <= TOLERATED_TIP_M, "{}", day.tip_max_m);
    for (d, (e, b)) in day.deciles.iter().enumerate() {
        for j in 1..3 {
            assert!(
                e[j] <= 0.5 * b[j],
                "decile {d} joint {j}: {} vs {}",
                e[j],
                b[j]
            );
        }
    }
    assert!(
        day.load_rms_kg <= 0.03 * envelope.rated_payload_kg,
        "{} kg",
        day.load_rms_kg
    );
}

/// A tip mass beyond the rated load is refused at start by the payload
/// rule, which names the mass it read (within 3 kg of the true one on every
/// library motion). With the table's accepted range opened (CRC fixed) the
/// same run is still stopped, but by another rule that names a boom joint
/// as out of place or its ΔP as off its band (the start check, or the band
/// once moving), or by the pressure residual (the pressures off a healthy
/// crane's course): the rule is what tells the operator the cause.
#[test]
fn an_overload_is_refused_naming_the_mass() {
    use crane_core::{Fault, Kilograms};
    use crane_sim::replays::replay::{replay, Scenario};
    let nominal = PlantParams::default_lab();
    let lab = cranes::build("lab", &nominal, &Crane::umea_lab()).unwrap();
    let mut heavy = lab.params.clone();
    heavy.payload_kg = 260.0;
    let plant = crane_sim::sim::plant::Plant::build(&heavy, &Crane::umea_lab(), &nominal);
    for motion in ["circle", "parabola", "parabola-trim", "pile-to-bunk"] {
        let table = crane_sim::build::signing::read_table(std::path::Path::new(&format!(
            "{}/../motions/library/{motion}.bin",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap();
        let first = |bytes: &[u8]| {
            let log = replay(
                bytes,
                &plant,
                &mut lab.sensors(5),
                [0.0; 4],
                &Scenario::NOMINAL,
            )
            .unwrap();
            log.ticks.iter().find_map(|t| t.output.status.fault)
        };
        match first(&table) {
            Some(Fault::PayloadOutOfRange { estimated }) => {
                assert!(
                    (estimated.to_f64() - 260.0).abs() < 3.0,
                    "{motion}: {estimated:?}"
                )
            }
            f => panic!("{motion}: {f:?}"),
        }
        let mut open = table.clone();
        let at = 264; // FORMAT.md: the accepted range, two Q16 kg words
        open[at..at + 4].copy_from_slice(&0i32.to_le_bytes());
        open[at + 4..at + 8].copy_from_slice(&Kilograms::TABLE_LIMIT.to_le_bytes());
        crane_core::encode::fix_crc(&mut open);
        assert!(
            matches!(
                first(&open),
                Some(
                    Fault::StartOutOfTolerance { joint: 1 | 2, .. }
                        | Fault::PressureOffBand { actuator: 1 | 2 }
                        | Fault::DeviationExceeded { joint: 1 | 2, .. }
                        | Fault::PressureResidual { .. }
                )
            ),
            "{motion}: {:?}",
            first(&open)
        );
    }
}
