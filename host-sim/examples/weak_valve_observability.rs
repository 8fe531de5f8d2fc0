//! How much of a weak valve's growing deviation the pressure map sees
//! (the campaign's weak valves not stopped within 0.15 m: core/FORMAT.md
//! "The deviation-growth rule"). Each library motion on the lab crane, at
//! its own tip mass and oil, from the nominal start, with the inner- or
//! outer-boom valve's spool following 70% or 85% of the command from the
//! start: at the tick the tip first passes 0.10 m from the plan (or the
//! last running tick), the faulty joint's true growth of q − q_nom since
//! the start against the estimate's growth of q̂ − q_nom, next to the
//! table's growth limit; and the outcome. A weak valve is a flow fault:
//! the chamber pressures at a pose do not depend on the spool's opening
//! (orifice flow at the load's pressure), so the pressures see it only
//! through the pose it puts the booms in, and the map, fitted on runs
//! whose deviation is the start offset carried along, reads little of a
//! deviation that grows. Run from the repository root:
//! `cargo run --release -p crane-sim --example weak_valve_observability`.

use crane_sim::replays::replay::{replay, ReplayLog, Scenario, ValveFault, ValveFaultKind};

/// The tip distance the comparison is made at \[m\]: two thirds of the
/// campaign's 0.15 m, where a stop still has room.
const TIP_AT: f64 = 0.10;

/// At the first running tick whose tip is `TIP_AT` off the plan (or the
/// last running tick): (true growth, estimated growth) of `joint` and the
/// tip distance there.
fn growth_at_tip(log: &ReplayLog, joint: usize) -> Option<(f64, f64, f64)> {
    let mut start = None;
    let mut last = None;
    for t in log
        .ticks
        .iter()
        .filter(|t| t.state == crane_core::State::Running)
    {
        let (Some(e), Some(n), Some(tn)) = (t.estimate, t.q_nominal, t.tip_nominal) else {
            continue;
        };
        let (d_true, d_est) = (t.q[joint] - n[joint], e[joint] - n[joint]);
        let (s_true, s_est) = *start.get_or_insert((d_true, d_est));
        let tip = (0..3)
            .map(|i| (t.tip[i] - tn[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        last = Some((d_true - s_true, d_est - s_est, tip));
        if tip >= TIP_AT {
            break;
        }
    }
    last
}

fn main() {
    let crane = crane_motions::crane::Crane::umea_lab();
    let nominal = crane_sim::params::PlantParams::default_lab();
    let lab = crane_sim::sim::cranes::build("lab", &nominal, &crane).expect("the lab crane");
    println!("| motion | valve | spool follows | true growth | estimated growth | growth limit | tip there [m] | outcome |");
    println!("|---|---|---|---|---|---|---|---|");
    for (motion, _, _) in crane_sim::build::library::LIBRARY {
        let path = format!("motions/library/{motion}.bin");
        let table = crane_sim::build::signing::read_table(std::path::Path::new(&path))
            .expect("the committed library (run from the repository root)");
        let limits = crane_core::MotionTable::parse(&table)
            .expect("a valid table")
            .header()
            .max_deviation_growth;
        for valve in [1usize, 2] {
            for gain in [0.7, 0.85] {
                let scenario = Scenario {
                    valve_faults: vec![ValveFault {
                        valve,
                        from_tick: Scenario::NOMINAL.start_at,
                        kind: ValveFaultKind::Weak { gain },
                    }],
                    ..Scenario::NOMINAL
                };
                let mut sensors = lab.sensors(77);
                let log = replay(&table, &lab.plant, &mut sensors, [0.0; 4], &scenario)
                    .expect("a replay");
                let Some((true_growth, estimated, tip)) = growth_at_tip(&log, valve) else {
                    continue;
                };
                println!(
                    "| {motion} | {valve} | {:.0}% | {true_growth:+.4} | {estimated:+.4} | {:.4} | {tip:.3} | {} |",
                    gain * 100.0,
                    limits[valve].to_f64(),
                    log.fault.as_deref().unwrap_or("finished"),
                );
            }
        }
    }
}
