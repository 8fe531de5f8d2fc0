//! Commissioning mode on the host: entry refused without the key, with an
//! unsigned, foreign or loosened plan; the key-on zeroing (nothing starts
//! during it, its averages go with each session's first record, a channel
//! beyond the firmware's bound or a failed read refuses every session); a
//! session tracking to the end with the tracker's own commands; and every stop (dead-man, stop button, kit
//! and pressure reads, following error, implausible kit reading, a damped
//! joint's implausible pressure reading, valve
//! write, late tick) leaving the valves neutral and unpowered.

mod common;

use std::cell::Cell;
use std::rc::Rc;

use common::{channel, counts_at, development_key, signed_by, Adc, Kit, Panel, Q16, VENTED};
use crane_core::commissioning::encode::{encode, PlanSpec};
use crane_core::commissioning::{
    JointTracking, PlanRow, Tracker, TrackingFault, TrackingPlan, REST_TICKS,
};
use crane_core::signature::{SignatureError, DEVELOPMENT_KEY};
use crane_core::zeroing::{ZeroRefusal, ZERO_TICKS};
use crane_core::{JointPos, OperatorInputs, ValveCommand};
use crane_firmware::commissioning::{enter, Commissioning, EntryError, Phase, Separate, Stop};
use crane_firmware::io::{PanelReading, ValveOutputs};

/// A plan of `n` rows moving every joint at 0.2 rad/s from 0, following
/// error limit 0.05; the booms (joints 1 and 2) damped at the bake's 0.025
/// of full scale per MPa of high-passed ΔP.
fn spec(n: usize) -> PlanSpec {
    PlanSpec {
        period_us: 10_000,
        fingerprint: [3; 16],
        position_gain: (5.0 * Q16) as i32,
        integral_gain: (6.0 * Q16) as i32,
        integral_limit: (0.5 * Q16) as i32,
        damping_low_pass: 3855,
        joints: std::array::from_fn(|j| JointTracking {
            overlap: 3277,
            damping: if j == 1 || j == 2 { 1638 } else { 0 },
            per_speed: [2 << 24, 3 << 24],
            following_error: (0.05 * Q16) as i32,
        }),
        kit: [channel(); 4],
        rows: (0..n)
            .map(|k| PlanRow {
                q: [JointPos::from_f64(0.2 * 0.01 * k as f64); 4],
                v: [(0.2 * Q16) as i32; 4],
                arm: [(0.25 * 16_777_216.0) as i32; 4],
            })
            .collect(),
    }
}

/// The region as `crane-sim` would flash it: the signed plan, then erased
/// flash.
fn region(file: Vec<u8>) -> &'static [u8] {
    let mut r = file;
    r.resize(r.len() + 4096, 0xFF);
    Box::leak(r.into_boxed_slice())
}

#[test]
fn entry_needs_the_key_a_signed_plan_and_the_firmwares_limits() {
    let key = development_key();
    let good = region(signed_by(&key, encode(&spec(50)).unwrap()));
    assert_eq!(
        enter(good, &[DEVELOPMENT_KEY], false).err(),
        Some(EntryError::KeyNotHeld)
    );
    assert_eq!(enter(good, &[DEVELOPMENT_KEY], true).unwrap().rows(), 50);
    // erased flash, or a library image: not a plan
    assert_eq!(
        enter(&[0xFF; 4096], &[DEVELOPMENT_KEY], true).err(),
        Some(EntryError::NotAPlan)
    );
    let library = include_bytes!("../../../motions/library/parabola.bin");
    assert_eq!(
        enter(library, &[DEVELOPMENT_KEY], true).err(),
        Some(EntryError::NotAPlan)
    );
    // unsigned, signed by a key the build does not trust
    let unsigned = region(encode(&spec(50)).unwrap());
    assert!(matches!(
        enter(unsigned, &[DEVELOPMENT_KEY], true),
        Err(EntryError::Signature(_))
    ));
    let other = ed25519_dalek::SigningKey::from_bytes(&[5; 32]);
    let foreign = region(signed_by(&other, encode(&spec(50)).unwrap()));
    assert!(matches!(
        enter(foreign, &[DEVELOPMENT_KEY], true),
        Err(EntryError::Signature(SignatureError::UnknownKey { .. }))
    ));
    // a following-error limit or a gain above the firmware's
    let mut loose = spec(50);
    loose.joints[2].following_error = (0.2 * Q16) as i32;
    let loose = region(signed_by(&key, encode(&loose).unwrap()));
    assert_eq!(
        enter(loose, &[DEVELOPMENT_KEY], true).err(),
        Some(EntryError::FollowingErrorAboveFirmware { joint: 2 })
    );
    let mut hot = spec(50);
    hot.position_gain = 30 << 16;
    let hot = region(signed_by(&key, encode(&hot).unwrap()));
    assert_eq!(
        enter(hot, &[DEVELOPMENT_KEY], true).err(),
        Some(EntryError::GainAboveFirmware)
    );
    // a damping gain above the firmware's 0.2 of full scale per MPa
    let mut stiff = spec(50);
    stiff.joints[1].damping = 13_108;
    let stiff = region(signed_by(&key, encode(&stiff).unwrap()));
    assert_eq!(
        enter(stiff, &[DEVELOPMENT_KEY], true).err(),
        Some(EntryError::GainAboveFirmware)
    );
    let mut at_limit = spec(50);
    at_limit.joints[1].damping = 13_107;
    let at_limit = region(signed_by(&key, encode(&at_limit).unwrap()));
    assert!(enter(at_limit, &[DEVELOPMENT_KEY], true).is_ok());
}

#[derive(Clone, Default)]
struct Rig {
    kit: Rc<Cell<Option<[u16; 4]>>>,
    pressures: Rc<Cell<Option<[u16; 8]>>>,
    panel: Rc<Cell<PanelReading>>,
    valves: Rc<Cell<([ValveCommand; 4], bool)>>,
    valves_fail: Rc<Cell<bool>>,
}

struct Valves(Rc<Cell<([ValveCommand; 4], bool)>>, Rc<Cell<bool>>);
impl ValveOutputs for Valves {
    type Error = ();
    fn write(&mut self, c: &[ValveCommand; 4], powered: bool) -> Result<(), ()> {
        if self.1.get() {
            self.0.set(([ValveCommand::NEUTRAL; 4], false));
            return Err(());
        }
        self.0.set((*c, powered));
        Ok(())
    }
}

impl Rig {
    fn new() -> Rig {
        let rig = Rig::default();
        rig.kit.set(Some([counts_at(0.0); 4]));
        rig.pressures.set(Some([1000; 8]));
        rig
    }
    fn press(&self, enable: bool, start: bool, stop: bool, reset: bool) {
        self.panel.set(PanelReading {
            inputs: OperatorInputs {
                enable,
                start,
                stop,
                reset,
                slew_reference: false,
                telescope_reference: false,
            },
            select: 0,
            pin_error: false,
        });
    }
    fn app(
        &self,
        plan: TrackingPlan<'static>,
    ) -> Commissioning<'static, Separate<Kit, Adc>, Panel, Valves> {
        Commissioning::new(
            plan,
            Separate {
                kit: Kit(self.kit.clone()),
                adc: Adc {
                    counts: self.pressures.clone(),
                    oil_counts: 7,
                },
            },
            Panel(self.panel.clone()),
            Valves(self.valves.clone(), self.valves_fail.clone()),
        )
    }
    /// The app of `plan` after its key-on zeroing on vented transducers
    /// (the reference front end's 0 Pa, 410 counts), with enable and start
    /// held throughout: nothing starts before the zeroing is over.
    fn zeroed(
        &self,
        plan: TrackingPlan<'static>,
    ) -> Commissioning<'static, Separate<Kit, Adc>, Panel, Valves> {
        let mut app = self.app(plan);
        self.pressures.set(Some([VENTED; 8]));
        self.press(true, true, false, false);
        for k in 1..=ZERO_TICKS {
            let r = app.tick();
            let expected = if k == ZERO_TICKS {
                Phase::Waiting
            } else {
                Phase::Zeroing
            };
            assert_eq!(r.phase, expected, "zeroing tick {k}");
            assert!(self.unpowered_neutral());
            assert_eq!(r.zero_q8, None);
        }
        self.pressures.set(Some([1000; 8]));
        self.press(false, false, false, false);
        app
    }
    fn unpowered_neutral(&self) -> bool {
        self.valves.get() == ([ValveCommand::NEUTRAL; 4], false)
    }
}

fn plan(n: usize) -> TrackingPlan<'static> {
    let bytes: &'static [u8] = Box::leak(encode(&spec(n)).unwrap().into_boxed_slice());
    TrackingPlan::parse(bytes).unwrap()
}

#[test]
fn a_session_waits_for_the_dead_man_tracks_with_the_trackers_commands_and_finishes() {
    let rig = Rig::new();
    let plan = plan(20);
    let mut app = rig.zeroed(plan);
    rig.press(false, true, false, false);
    assert_eq!(app.tick().phase, Phase::Waiting, "start without enable");
    assert!(rig.unpowered_neutral());
    rig.press(true, true, false, false);
    rest(&mut app, &rig);
    // a reference tracker on the same counts and pressures gives the same
    // commands; the booms' chamber A pressures swing (a bouncing load), so
    // their damping is in the commands
    let mut reference = Tracker::new();
    let mut damped = [false; 4];
    let undamped_reference = &mut Tracker::new();
    for k in 0..20u32 {
        let q = 0.2 * 0.01 * f64::from(k) - 0.001;
        let mut pressures = [1000u16; 8];
        let swing = if k % 4 < 2 { 1100 } else { 900 };
        pressures[2] = swing;
        pressures[4] = swing;
        rig.kit.set(Some([counts_at(q); 4]));
        rig.pressures.set(Some(pressures));
        let r = app.tick();
        assert_eq!(r.phase, Phase::Tracking);
        assert_eq!(r.row, k);
        assert_eq!(r.zero_q8, None, "row {k}");
        assert_eq!(r.kit_counts, [counts_at(q); 4]);
        assert_eq!(r.pressures.counts, pressures);
        assert_eq!(r.pressures.oil_counts, 7);
        let readings = crane_core::SensorReadings {
            counts: pressures,
            oil_counts: 7,
        };
        let expected = reference
            .step(&plan, &[counts_at(q); 4], &readings)
            .unwrap();
        let steady = crane_core::SensorReadings {
            counts: [1000; 8],
            oil_counts: 7,
        };
        let undamped = undamped_reference
            .step(&plan, &[counts_at(q); 4], &steady)
            .unwrap();
        for (d, (u, v)) in damped.iter_mut().zip(expected.iter().zip(&undamped)) {
            *d |= u != v;
        }
        assert_eq!(r.commands, expected);
        assert_eq!(rig.valves.get(), (expected, true));
        assert!(expected.iter().all(|c| c.raw() > 0), "moving: {expected:?}");
    }
    assert_eq!(damped, [false, true, true, false], "only the booms damped");
    rig.pressures.set(Some([1000; 8]));
    let r = app.tick();
    assert_eq!(r.phase, Phase::Finished);
    assert!(rig.unpowered_neutral());
    // enable released and reset: the next session from the plan's start
    rig.press(false, false, false, true);
    assert_eq!(app.tick().phase, Phase::Waiting);
    rig.press(true, true, false, false);
    rig.kit.set(Some([counts_at(0.0); 4]));
    rest(&mut app, &rig);
    let r = app.tick();
    assert_eq!((r.phase, r.row), (Phase::Tracking, 0));
}

/// The session's rest: `REST_TICKS` ticks, valves neutral and unpowered,
/// the first record carrying the key-on zero.
fn rest(app: &mut Commissioning<'static, Separate<Kit, Adc>, Panel, Valves>, rig: &Rig) {
    for k in 0..REST_TICKS {
        let r = app.tick();
        assert_eq!((r.phase, r.row), (Phase::Resting(k), 0));
        assert!(rig.unpowered_neutral(), "rest tick {k}");
        let zero = (k == 0).then_some([u32::from(VENTED) << 8; 8]);
        assert_eq!(
            r.zero_q8, zero,
            "rest tick {k}: every session's stream has the zero"
        );
    }
}

#[test]
fn a_zero_beyond_the_firmwares_bound_or_a_failed_read_refuses_every_session() {
    // 250 kPa is 32.8 counts of the reference front end: 40 counts is 305 kPa
    let rig = Rig::new();
    let mut app = rig.app(plan(20));
    let mut vented = [VENTED; 8];
    vented[5] = VENTED + 40;
    rig.pressures.set(Some(vented));
    for _ in 0..ZERO_TICKS {
        app.tick();
    }
    let refused = Phase::Stopped(Stop::Zero(ZeroRefusal::OutOfRange {
        channel: 5,
        counts: VENTED + 40,
    }));
    assert_eq!(app.phase(), refused);
    // neither a reset nor enable and start make a session
    rig.pressures.set(Some([1000; 8]));
    rig.press(false, false, false, true);
    assert_eq!(app.tick().phase, refused);
    rig.press(true, true, false, false);
    assert_eq!(app.tick().phase, refused);
    assert!(rig.unpowered_neutral());

    // a failed pressure read during the zeroing
    let rig = Rig::new();
    let mut app = rig.app(plan(20));
    rig.pressures.set(Some([VENTED; 8]));
    app.tick();
    rig.pressures.set(None);
    let r = app.tick();
    assert_eq!(r.phase, Phase::Stopped(Stop::Zero(ZeroRefusal::Incomplete)));
    rig.pressures.set(Some([VENTED; 8]));
    rig.press(true, true, false, false);
    assert_eq!(app.tick().phase, r.phase);
    assert!(rig.unpowered_neutral());
}

/// Starts a session of `plan(50)`, runs 5 ticks, applies `fault` and
/// returns the phase after the next tick, with the valves then.
fn stopped_by(fault: &dyn Fn(&Rig)) -> (Phase, bool) {
    let rig = Rig::new();
    let mut app = rig.zeroed(plan(50));
    rig.press(true, true, false, false);
    rest(&mut app, &rig);
    for k in 0..5 {
        rig.kit.set(Some([counts_at(0.002 * f64::from(k)); 4]));
        assert_eq!(app.tick().phase, Phase::Tracking);
    }
    fault(&rig);
    let phase = app.tick().phase;
    (phase, rig.unpowered_neutral())
}

#[test]
fn every_stop_leaves_the_valves_neutral_and_unpowered() {
    type Fault = Box<dyn Fn(&Rig)>;
    let cases: Vec<(&str, Fault, Phase)> = vec![
        (
            "dead-man released",
            Box::new(|r| r.press(false, false, false, false)),
            Phase::Stopped(Stop::EnableReleased),
        ),
        (
            "a panel pin unreadable",
            Box::new(|r| {
                let mut p = r.panel.get();
                p.pin_error = true;
                r.panel.set(p);
            }),
            Phase::Stopped(Stop::EnableReleased),
        ),
        (
            "stop pressed",
            Box::new(|r| r.press(true, false, true, false)),
            Phase::Stopped(Stop::StopPressed),
        ),
        (
            "the kit's ADC failing",
            Box::new(|r| r.kit.set(None)),
            Phase::Stopped(Stop::KitReadFailed),
        ),
        (
            "the pressure ADC failing",
            Box::new(|r| r.pressures.set(None)),
            Phase::Stopped(Stop::SensorReadFailed),
        ),
        (
            "a following error of 0.06 on the outer boom (limit 0.05)",
            Box::new(|r| {
                r.kit.set(Some([
                    counts_at(0.01),
                    counts_at(0.01),
                    counts_at(0.07),
                    counts_at(0.01),
                ]))
            }),
            Phase::Stopped(Stop::Tracker(TrackingFault::FollowingError {
                joint: 2,
                error: -(0.06 * Q16).round() as i32,
            })),
        ),
        (
            "a broken kit wire",
            Box::new(|r| {
                r.kit
                    .set(Some([counts_at(0.01), 0, counts_at(0.01), counts_at(0.01)]))
            }),
            Phase::Stopped(Stop::Tracker(TrackingFault::KitSensorOutOfRange {
                channel: 1,
                counts: 0,
            })),
        ),
        (
            "an open wire on the inner boom's chamber B (a damped joint)",
            Box::new(|r| {
                let mut p = [1000; 8];
                p[3] = 0;
                r.pressures.set(Some(p))
            }),
            Phase::Stopped(Stop::Tracker(TrackingFault::PressureSensorOutOfRange {
                channel: 3,
                counts: 0,
            })),
        ),
        (
            "the valve outputs failing",
            Box::new(|r| r.valves_fail.set(true)),
            Phase::Stopped(Stop::ValveWriteFailed),
        ),
    ];
    for (what, fault, expected) in cases {
        let (phase, neutral) = stopped_by(&*fault);
        match (phase, expected) {
            // the error's exact rounding is the tracker's: match the joint
            (
                Phase::Stopped(Stop::Tracker(TrackingFault::FollowingError { joint, error })),
                Phase::Stopped(Stop::Tracker(TrackingFault::FollowingError { joint: j, error: e })),
            ) => assert!(joint == j && (error - e).abs() <= 2, "{what}: {phase:?}"),
            _ => assert_eq!(phase, expected, "{what}"),
        }
        assert!(neutral, "{what}: valves not neutral and unpowered");
    }
}

#[test]
fn the_dead_man_released_at_rest_stops_the_session_before_it_moves() {
    let rig = Rig::new();
    let mut app = rig.zeroed(plan(50));
    rig.press(true, true, false, false);
    for _ in 0..10 {
        assert!(matches!(app.tick().phase, Phase::Resting(_)));
    }
    rig.press(false, false, false, false);
    assert_eq!(app.tick().phase, Phase::Stopped(Stop::EnableReleased));
    rig.press(true, true, false, false);
    assert_eq!(app.tick().phase, Phase::Stopped(Stop::EnableReleased));
    assert!(rig.unpowered_neutral());
}

#[test]
fn a_late_tick_stops_the_session() {
    let rig = Rig::new();
    let mut app = rig.zeroed(plan(50));
    rig.press(true, true, false, false);
    rest(&mut app, &rig);
    assert_eq!(app.tick().phase, Phase::Tracking);
    assert_eq!(app.deadline_missed(), Phase::Stopped(Stop::DeadlineMissed));
    assert!(rig.unpowered_neutral());
    // and it stays stopped while enable is held
    assert_eq!(app.tick().phase, Phase::Stopped(Stop::DeadlineMissed));
    assert!(rig.unpowered_neutral());
}
