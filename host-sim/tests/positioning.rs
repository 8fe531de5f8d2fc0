//! The booms' positioning onto the start (`crane_core::positioning`) on
//! the lab crane with the committed pile-to-bunk table, on working-day
//! draws the bake never used: the starts whose ±0.02 offsets take the tip
//! past the product's 0.15 m when the table plays them as they are are
//! moved onto the start first and finish within it; the same table with
//! its positioning fields zeroed takes them past it. A start the rest
//! estimate reads close plays without a move, and stop or the dead-man during the
//! positioning abort it with the valves neutral, the crane near its plan.

use crane_core::table::offset;
use crane_core::State;
use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::{ReplayLog, Scenario};
use crane_sim::sim::cranes::{self, SimCrane};
use crane_sim::studies::campaign::TOLERATED_TIP_M;
use crane_sim::studies::working_day::{draw, replay_drawn, Vary};

/// Working-day draws (every condition drawn) whose pile-to-bunk runs pass
/// 0.15 m unpositioned: 0.167, 0.173 and 0.164 m (their booms' start
/// offsets −0.019 / −0.018, −0.020 / −0.020, −0.019 / −0.017; measured
/// with the positioning zeroed).
const FAR_STARTS: [u64; 3] = [161, 182, 289];

struct Lab {
    nominal: PlantParams,
    crane: SimCrane,
    table: Vec<u8>,
}

fn lab() -> Lab {
    let nominal = PlantParams::default_lab();
    let crane = cranes::build("lab", &nominal, &Crane::umea_lab()).unwrap();
    let table = crane_sim::build::signing::read_table(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../motions/library/pile-to-bunk.bin"
    )))
    .unwrap();
    Lab {
        nominal,
        crane,
        table,
    }
}

/// `table` without its positioning (every positioning field 0, CRC fixed).
fn unpositioned(table: &[u8]) -> Vec<u8> {
    let mut b = table.to_vec();
    b[offset::POSITIONING_PASSES..offset::POSITIONING_TIP_PER_RAD + 32].fill(0);
    crane_core::encode::fix_crc(&mut b);
    b
}

fn play(lab: &Lab, table: &[u8], run: u64, scenario: &Scenario) -> ReplayLog {
    let envelope = lab.crane.params.envelope.unwrap();
    let d = draw(&lab.crane, &envelope, Vary::ALL, run);
    replay_drawn(table, &lab.crane, &lab.nominal, &d, scenario).unwrap()
}

/// The tip's largest distance to the plan while running [m].
fn tip_max(log: &ReplayLog) -> f64 {
    log.ticks
        .iter()
        .filter(|t| t.state == State::Running)
        .filter_map(|t| t.tip_off_plan())
        .fold(0.0, f64::max)
}

/// Whether the booms were moved before the table played.
fn positioned(log: &ReplayLog) -> bool {
    log.ticks
        .iter()
        .any(|t| t.state == State::Positioning && t.valves.iter().any(|v| *v != 0.0))
}

#[test]
fn a_start_that_would_take_the_tip_past_the_bound_is_positioned_first() {
    let lab = lab();
    let without = unpositioned(&lab.table);
    for run in FAR_STARTS {
        let log = play(&lab, &lab.table, run, &Scenario::NOMINAL);
        assert_eq!(
            log.final_state,
            State::Finished,
            "draw {run}: {:?}",
            log.fault
        );
        assert!(positioned(&log), "draw {run}");
        let tip = tip_max(&log);
        assert!(tip <= TOLERATED_TIP_M, "draw {run}: {tip} m");
        // the rule is what keeps it within: the same run unpositioned
        let plain = play(&lab, &without, run, &Scenario::NOMINAL);
        assert!(!positioned(&plain));
        let tip = tip_max(&plain);
        assert!(tip > TOLERATED_TIP_M, "draw {run} unpositioned: {tip} m");
    }
}

#[test]
fn a_start_read_close_to_the_plan_plays_without_a_move() {
    let lab = lab();
    // the nominal start: the booms read within the threshold
    let mut sensors = lab.crane.sensors(0x9051_0001);
    let log = crane_sim::replays::replay::replay(
        &lab.table,
        &lab.crane.plant,
        &mut sensors,
        [0.0; 4],
        &Scenario::NOMINAL,
    )
    .unwrap();
    assert_eq!(log.final_state, State::Finished, "{:?}", log.fault);
    assert!(!positioned(&log));
    // its first running tick follows the start press's (the check's)
    let first = log
        .ticks
        .iter()
        .position(|t| t.state == State::Running)
        .unwrap();
    assert_eq!(first, Scenario::NOMINAL.start_at + 1);
}

#[test]
fn stop_or_the_dead_man_during_the_positioning_neutralizes_at_once() {
    let lab = lab();
    let during = Scenario::NOMINAL.start_at + 60;
    for (scenario, fault) in [
        (
            Scenario {
                stop_at: Some(during),
                ..Scenario::NOMINAL
            },
            "OperatorStop",
        ),
        (
            Scenario {
                release_enable_at: Some(during),
                ..Scenario::NOMINAL
            },
            "DeadManReleased",
        ),
    ] {
        let log = play(&lab, &lab.table, FAR_STARTS[0], &scenario);
        // moving before: the positioning's valves open
        assert_eq!(log.ticks[during - 1].state, State::Positioning);
        assert!(log.ticks[during - 1].valves.iter().any(|v| *v != 0.0));
        let stopped = &log.ticks[during];
        assert_eq!(stopped.state, State::Aborted);
        assert!(stopped.valves.iter().all(|v| *v == 0.0), "{fault}");
        assert_eq!(log.fault.as_deref(), Some(fault));
        // the booms moved 0.6 s toward the table's start: no further
        // from it than when the operator pressed start
        let initial = crane_core::MotionTable::parse(&lab.table)
            .unwrap()
            .header()
            .initial
            .map(|p| p.to_f64());
        let planned = Crane::umea_lab().forward(&initial);
        let off =
            |tip: [f64; 3]| ((0..3).map(|k| (tip[k] - planned[k]).powi(2)).sum::<f64>()).sqrt();
        let (at_start, at_stop) = (
            off(log.ticks[Scenario::NOMINAL.start_at].tip),
            off(stopped.tip),
        );
        assert!(
            at_stop < at_start,
            "{fault}: {at_stop} m, {at_start} m at the start"
        );
        assert!(at_stop <= TOLERATED_TIP_M, "{fault}: {at_stop} m");
    }
}
