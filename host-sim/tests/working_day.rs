//! The library across the lab crane's envelope of tip masses, against the
//! issue's targets (held-out seeds the bake never used): every parabola
//! run from the empty grapple to the rated load finishes within the
//! campaign's 0.15 m, the booms' estimate is at most half the nominal
//! positions' error in every payload decile, and the tip mass estimated at
//! rest is within 3% of the rated load (RMS). (The tables of one load
//! point the bake made before, recorded at the lab's own 112 kg, refused
//! 2 kg more with `StartOutOfTolerance`: issue 22's measurement.)

use crane_motions::crane::Crane;
use crane_sim::campaign::TOLERATED_TIP_M;
use crane_sim::cranes;
use crane_sim::params::PlantParams;
use crane_sim::working_day::{summarize, working_day, Vary};

#[test]
fn the_parabola_serves_every_tip_mass_of_the_envelope() {
    let nominal = PlantParams::default_lab();
    let lab = cranes::build("lab", &nominal, &Crane::umea_lab()).unwrap();
    let envelope = lab.params.envelope.unwrap();
    let table = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../motions/library/parabola.bin"
    ))
    .unwrap();
    let vary = Vary {
        payload: true,
        oil: false,
        zeros: false,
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
