//! The booms' positioning onto the start (`crane_core::positioning`,
//! FORMAT.md "Positioning"): the move's pulse against its hand-derived
//! integral, the tip-space trigger against hand-computed offsets, the
//! state machine (passes, the start after them, stop, dead-man and a bad
//! reading aborting with neutral valves), the table fields' ranges and the
//! firmware's bounds, and random deviations that never take a command
//! beyond the table's.
#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects
)]

mod common;

use crane_core::encode::{encode, fix_crc, EncodeError, TableSpec};
use crane_core::positioning::Pass;
use crane_core::table::offset;
use crane_core::{
    ConfigError, Controller, Fault, JointPos, MotionTable, PositioningParams, SafetyLimits, State,
    TableError, ValveCommand,
};
use proptest::prelude::*;

use common::{controller, readings, ENABLE, MPA, NONE, START};

/// 0.02 rad/s at the fixture's 10 ms period: 1 / (0.02 · 0.01) ticks per
/// rad.
const TICKS_PER_RAD: u16 = 5000;
/// The fixture's positioning settle and shortest move [ticks].
const SETTLE: u16 = 20;
const MIN_MOVE: u16 = 10;

/// A positioning of the fixture's booms (q2, q3): 2 passes, the tip 4 m
/// outward per rad of q2 and 3 m up per rad of q3, positioned beyond
/// 0.05 m; joints within 0.003 rad not moved.
fn params() -> PositioningParams {
    let q16 = |v: f64| JointPos::from_f64(v).raw();
    PositioningParams {
        passes: 2,
        settle_ticks: SETTLE,
        min_move_ticks: MIN_MOVE,
        tolerance: [0, 197, 197, 0],
        ticks_per_rad: [0, TICKS_PER_RAD, TICKS_PER_RAD, 0],
        command: [[0, 0], [8000, -8000], [6000, -7000], [0, 0]],
        edge: [[0, 0], [2000, -2000], [1500, -1500], [0, 0]],
        tip_threshold: q16(0.05) as u32,
        tip_per_rad: [[0, 0], [q16(4.0), 0], [0, q16(3.0)], [0, 0]],
    }
}

fn spec() -> TableSpec {
    let mut spec = common::spec();
    spec.positioning = params();
    spec
}

/// The fixture's inner-boom ΔP at which its rest estimate reads the
/// Bezier parameter `s` (segment 0: s = (ΔP − 2 MPa)/4 MPa; q2 = 1 +
/// 0.15·s, q3 = −1.5 − 0.1·s, q4 = 0.5 + 0.25·s against the initial 1,
/// −1.5, 0.5).
fn dp_at(s: f64) -> f64 {
    (2.0 + 4.0 * s) * MPA
}

/// Armed at ΔP `dp` for a second (the rest average), then the start: the
/// controller, the deviation it read (estimate − initial, Q16) and the
/// start tick's output.
fn started(bytes: &[u8], dp: f64) -> (Controller<'_>, [i32; 4], crane_core::StepOutput) {
    let mut c = controller(bytes);
    let mut armed = None;
    for _ in 0..100 {
        armed = Some(c.step(&readings(dp), ENABLE));
    }
    let est = armed.unwrap().status.estimate.unwrap();
    let initial = MotionTable::parse(bytes).unwrap().header().initial;
    let dev = std::array::from_fn(|j| est.joints[j].raw() - initial[j].raw());
    let out = c.step(&readings(dp), START);
    (c, dev, out)
}

#[test]
fn the_move_covers_the_deviation_along_the_pulse() {
    // q2 0.015 rad above its start: toward smaller q2 at the commands
    // [edge −2000, full −8000]; at v_ref = 1/(TICKS_PER_RAD · period) the
    // pulse's fraction (u − edge)/(full − edge), summed over the move's
    // ticks, is the deviation in ticks at v_ref: 0.015 · 5000 = 75
    let d = JointPos::from_f64(0.015).raw();
    let pass = params().pass(&[0, d, 0, 0], 200);
    // (15/8)·75 = 140.6 ticks at v_ref's peak: 141, v_peak/v_ref just
    // under 1
    assert_eq!(pass.ticks, [0, 141, 0, 0]);
    assert!((f64::from(pass.scale_q16[1]) / 65536.0 - 140.625 / 141.0).abs() < 1e-3);
    let mut sum = 0.0;
    for k in 0..pass.move_ticks() {
        let u = f64::from(pass.valves(k)[1].raw());
        let fraction = (u - -2000.0) / (-8000.0 - -2000.0);
        assert!((0.0..=1.0).contains(&fraction), "tick {k}: {u}");
        sum += fraction;
    }
    assert!((sum - 75.0).abs() < 0.5, "{sum}");
    // it starts and ends at the overlap's edge, peaks mid-move, and is
    // neutral after
    assert!(pass.valves(0)[1].raw() > -2010);
    assert!(pass.valves(140)[1].raw() > -2010);
    assert!(pass.valves(70)[1].raw() < -7900);
    assert_eq!(pass.valves(141), [ValveCommand::NEUTRAL; 4]);
    // a small deviation takes the shortest move, at a lower peak: with
    // a 100-tick shortest move, 0.004 rad (37.5 ticks at v_ref's peak)
    // goes at 37.5/100 of v_ref, and its sum is still 0.004 · 5000 = 20
    let slow = PositioningParams {
        min_move_ticks: 100,
        ..params()
    };
    let small = slow.pass(&[0, JointPos::from_f64(0.004).raw(), 0, 0], 200);
    assert_eq!(small.ticks[1], 100);
    let sum: f64 = (0..100)
        .map(|k| (f64::from(small.valves(k)[1].raw()) + 2000.0) / -6000.0)
        .sum();
    let expected = f64::from(JointPos::from_f64(0.004).raw()) / 65536.0 * 5000.0;
    assert!((sum - expected).abs() < 0.5, "{sum} against {expected}");
    // a joint within its tolerance (0.003 rad) is not moved
    let within = params().pass(&[0, JointPos::from_f64(0.0029).raw(), 0, 0], 200);
    assert_eq!(within, Pass::default());
    // the firmware's bound cuts a long move short, at v_ref
    let long = params().pass(&[0, JointPos::from_f64(0.04).raw(), 0, 0], 100);
    assert_eq!((long.ticks[1], long.scale_q16[1]), (100, 1 << 16));
}

#[test]
fn only_a_start_whose_booms_put_the_tip_past_the_threshold_is_positioned() {
    let q16 = |v: f64| JointPos::from_f64(v).raw();
    let p = params();
    // q2 0.015, q3 0.02: the tip 0.06 m out and 0.06 m up, 0.085 m > 0.05
    assert!(p.needs_move(&[0, q16(0.015), q16(0.02), 0]));
    // q2 0.01, q3 −0.01: 0.04 out, 0.03 down, 0.05 m: not beyond it
    assert!(!p.needs_move(&[0, q16(0.01), q16(-0.0099), 0]));
    // the slew and the telescope are not positioned: their deviations
    // do not count
    assert!(!p.needs_move(&[q16(0.04), 0, 0, q16(0.04)]));
    // a table without positioning never moves
    assert!(!PositioningParams::default().needs_move(&[0, q16(0.04), q16(0.04), 0]));
}

#[test]
fn a_positioned_start_moves_settles_checks_again_and_then_plays() {
    let bytes = encode(&spec()).unwrap();
    // s = 0.1: q2 +0.015, q3 −0.01 (the tip 0.06 out, 0.03 down: 0.067 m),
    // q4 +0.025, within the start tolerance of 0.04
    let (mut c, dev, out) = started(&bytes, dp_at(0.1));
    assert_eq!(out.status.state, State::Positioning);
    // q2 above its start moves toward smaller q2, q3 below toward larger
    let first = params().pass(&dev, 200);
    assert_eq!(out.valves, first.valves(0));
    assert!(first.ticks[1] > 0 && first.ticks[2] > 0);
    assert_eq!(
        (out.valves[0], out.valves[3]),
        (ValveCommand::NEUTRAL, ValveCommand::NEUTRAL)
    );
    // the move, then the settle with every valve neutral; the readings do
    // not change (no crane), so the check after it reads the start as far
    // off and a second pass begins, the same move
    let pass_ticks = first.move_ticks() + SETTLE;
    for k in 1..pass_ticks {
        let o = c.step(&readings(dp_at(0.1)), ENABLE);
        assert_eq!(o.status.state, State::Positioning, "tick {k}");
        assert_eq!(o.valves, first.valves(k), "tick {k}");
    }
    let second = c.step(&readings(dp_at(0.1)), ENABLE);
    assert_eq!(second.status.state, State::Positioning);
    assert_eq!(second.valves, first.valves(0));
    for _ in 1..pass_ticks {
        c.step(&readings(dp_at(0.1)), ENABLE);
    }
    // the table's two passes done: the check's tick holds the valves
    // neutral, and the table plays from the next, from where the crane is
    let check = c.step(&readings(dp_at(0.1)), ENABLE);
    assert_eq!(check.status.state, State::Positioning);
    assert_eq!(check.valves, [ValveCommand::NEUTRAL; 4]);
    let play = c.step(&readings(dp_at(0.1)), ENABLE);
    assert_eq!(play.status.state, State::Running);
    assert_eq!(play.status.sample, 0);
}

#[test]
fn a_crane_the_move_brought_within_the_threshold_starts_after_one_pass() {
    let bytes = encode(&spec()).unwrap();
    let (mut c, dev, _) = started(&bytes, dp_at(0.1));
    let ticks = params().pass(&dev, 200).move_ticks() + SETTLE;
    // the crane at its start once the move is over: the settle's second
    // half reads it there
    for k in 1..=ticks {
        let dp = if k < ticks / 2 {
            dp_at(0.1)
        } else {
            dp_at(0.0)
        };
        let o = c.step(&readings(dp), ENABLE);
        assert_eq!(o.status.state, State::Positioning, "tick {k}");
    }
    // the check found the booms at the start: no second pass, the table
    // plays from the next tick
    let play = c.step(&readings(dp_at(0.0)), ENABLE);
    assert_eq!(play.status.state, State::Running);
}

#[test]
fn a_start_within_the_threshold_plays_from_the_next_tick() {
    let bytes = encode(&spec()).unwrap();
    // s = 0.05: q2 +0.0075, q3 −0.005: 0.034 m. The start press's tick is
    // the check's, its valves neutral; the table plays from the next
    let (mut c, _, out) = started(&bytes, dp_at(0.05));
    assert_eq!(out.status.state, State::Positioning);
    assert_eq!(out.valves, [ValveCommand::NEUTRAL; 4]);
    let play = c.step(&readings(dp_at(0.05)), ENABLE);
    assert_eq!((play.status.state, play.status.sample), (State::Running, 0));
    // a table without positioning plays on the start press's tick
    let plain = common::bytes();
    let (_, _, out) = started(&plain, dp_at(0.05));
    assert_eq!(out.status.state, State::Running);
    // a start the check refuses is refused before any move (s = 0.2: q4
    // 0.05 beyond its 0.04)
    let (_, _, out) = started(&bytes, dp_at(0.2));
    assert_eq!(out.status.state, State::Aborted);
    assert!(matches!(
        out.status.fault,
        Some(Fault::StartOutOfTolerance { joint: 3, .. })
    ));
    assert_eq!(out.valves, [ValveCommand::NEUTRAL; 4]);
}

#[test]
fn stop_dead_man_and_a_bad_reading_abort_the_positioning_with_neutral_valves() {
    let bytes = encode(&spec()).unwrap();
    let stop = crane_core::OperatorInputs {
        stop: true,
        ..ENABLE
    };
    let mut open_wire = readings(dp_at(0.1));
    open_wire.counts[5] = 0;
    for (inputs, sensors, fault) in [
        (stop, readings(dp_at(0.1)), Fault::OperatorStop),
        (NONE, readings(dp_at(0.1)), Fault::DeadManReleased),
        (
            ENABLE,
            open_wire,
            Fault::SensorOutOfRange {
                channel: 5,
                counts: 0,
            },
        ),
    ] {
        let (mut c, _, _) = started(&bytes, dp_at(0.1));
        // mid-move: the valves are open
        for _ in 0..30 {
            let o = c.step(&readings(dp_at(0.1)), ENABLE);
            assert_ne!(o.valves, [ValveCommand::NEUTRAL; 4]);
        }
        let o = c.step(&sensors, inputs);
        assert_eq!(o.status.state, State::Aborted, "{fault:?}");
        assert_eq!(o.status.fault, Some(fault));
        assert_eq!(o.valves, [ValveCommand::NEUTRAL; 4], "{fault:?}");
    }
    // a fault from outside the tick (a missed deadline) too
    let (mut c, _, _) = started(&bytes, dp_at(0.1));
    let o = c.abort_external(Fault::DeadlineMissed);
    assert_eq!(o.status.state, State::Aborted);
    assert_eq!(o.valves, [ValveCommand::NEUTRAL; 4]);
}

#[test]
fn positioning_fields_round_trip_and_are_validated() {
    let bytes = encode(&spec()).unwrap();
    assert_eq!(MotionTable::parse(&bytes).unwrap().positioning(), params());
    // the encoder checks what it writes with the parser
    let refused = |edit: &dyn Fn(&mut PositioningParams), field: &'static str| {
        let mut s = spec();
        edit(&mut s.positioning);
        assert_eq!(
            encode(&s).map(|_| ()),
            Err(EncodeError::Invalid(TableError::ValueOutOfRange { field })),
            "{field}"
        );
    };
    refused(&|p| p.passes = 0, "positioning");
    refused(&|p| p.command[1] = [8000, 2000], "positioning");
    refused(&|p| p.edge[1] = [9000, -2000], "positioning");
    refused(&|p| p.edge[1] = [-100, -2000], "positioning");
    // a tolerance beyond the joint's start tolerance (0.04)
    refused(&|p| p.tolerance[1] = 2700, "positioning");
    refused(&|p| p.ticks_per_rad[2] = 0, "positioning");
    refused(&|p| p.settle_ticks = 1, "positioning_ticks");
    refused(&|p| p.min_move_ticks = 1, "positioning_ticks");
    refused(&|p| p.tip_threshold = 0, "positioning_tip_threshold");
    // the reserved bytes must be zero
    let mut b = bytes.clone();
    b[offset::POSITIONING_PASSES + 1] = 1;
    fix_crc(&mut b);
    assert_eq!(
        MotionTable::parse(&b).map(|_| ()),
        Err(TableError::ValueOutOfRange {
            field: "positioning_reserved"
        })
    );
    // a joint the pressures do not observe is not positioned
    let mut s = spec();
    s.observed_joints = 0b0010;
    assert_eq!(
        encode(&s).map(|_| ()),
        Err(EncodeError::Invalid(TableError::ValueOutOfRange {
            field: "positioning"
        }))
    );
}

#[test]
fn the_firmware_bounds_the_positioning() {
    let limited = |edit: &dyn Fn(&mut PositioningParams)| {
        let mut s = spec();
        edit(&mut s.positioning);
        let b = encode(&s).unwrap();
        Controller::new(MotionTable::parse(&b).unwrap(), 10_000)
            .map(|_| ())
            .map_err(|e| match e {
                ConfigError::LoosensSafetyLimit { field } => field,
                other => panic!("{other:?}"),
            })
    };
    assert_eq!(limited(&|_| {}), Ok(()));
    // 30% of full scale: 9830 raw
    assert_eq!(limited(&|p| p.command[1][0] = 9830), Ok(()));
    assert_eq!(
        limited(&|p| p.command[1][0] = 9831),
        Err("positioning_command")
    );
    assert_eq!(limited(&|p| p.passes = 3), Ok(()));
    assert_eq!(limited(&|p| p.passes = 4), Err("positioning_passes"));
    // 5 s at 10 ms
    assert_eq!(limited(&|p| p.settle_ticks = 500), Ok(()));
    assert_eq!(
        limited(&|p| p.settle_ticks = 501),
        Err("positioning_settle_ticks")
    );
    // the move's bound: 2 s, 200 ticks at 10 ms, whatever the deviation
    let limits = SafetyLimits::FIRMWARE;
    assert_eq!(limits.max_positioning_move_us, 2_000_000);
    assert_eq!(limits.max_positioning_move_ticks(10_000), 200);
}

proptest! {
    #[test]
    fn a_pass_never_commands_beyond_the_tables_commands(
        d2 in -3276i32..3276, d3 in -3276i32..3276, max in 1u16..400, k in 0u16..500,
    ) {
        let p = params();
        let pass = p.pass(&[0, d2, d3, 0], max);
        prop_assert!(pass.move_ticks() <= max);
        let v = pass.valves(k);
        prop_assert_eq!(v[0], ValveCommand::NEUTRAL);
        prop_assert_eq!(v[3], ValveCommand::NEUTRAL);
        for (j, d) in [(1usize, d2), (2, d3)] {
            let u = i32::from(v[j].raw());
            if u == 0 {
                continue;
            }
            // toward the start, within the overlap's edge and the command
            let [up, down] = p.command[j];
            let [eu, ed] = p.edge[j];
            if d > 0 {
                prop_assert!(u <= i32::from(ed) && u >= i32::from(down), "{j}: {u}");
            } else {
                prop_assert!(u >= i32::from(eu) && u <= i32::from(up), "{j}: {u}");
            }
        }
    }
}
