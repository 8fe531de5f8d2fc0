//! Commissioning plays on the host: entry needs the commissioning plan, a
//! library image after it and a table of the plan's bake; a play zeroes
//! the transducers, then plays the table with the commands of a bare
//! controller under `SafetyLimits::UNBOUNDED` on the same inputs; the
//! commissioning rules stop it, valves neutral and unpowered: a dead valve
//! (the crane stays where the table leaves it) by the kit's following
//! error, a broken kit wire or a failed kit conversion by the kit's range.

mod common;

use std::cell::Cell;
use std::rc::Rc;

use common::{channel, counts_at, signed, Adc, Kit, Panel, Q16, VENTED};
use crane_core::commissioning::encode::{play_region, PlanSpec};
use crane_core::commissioning::{JointTracking, PlanRow};
use crane_core::encode::{encode, EstimatorSpec, TableSpec};
use crane_core::image::ImageError;
use crane_core::signature::DEVELOPMENT_KEY;
use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::{
    Controller, Fault, JointPos, OperatorInputs, Pascal, SafetyLimits, SensorCalibration,
    SensorReadings, State, ValveCommand, ZEROING_OUTPUT,
};
use crane_firmware::commissioning::{self as tracking, Separate};
use crane_firmware::io::{PanelReading, ValveOutputs};
use crane_firmware::play::{enter, EntryError, Play};

/// Samples of the test table.
const SAMPLES: usize = 40;

/// The table's nominal stride [samples].
const STRIDE: u16 = 4;

/// The plan's following-error limit [rad].
const FOLLOWING_ERROR: f64 = 0.05;

/// The bake both the plan and the table are of.
const FINGERPRINT: [u8; 16] = [3; 16];

/// The signed library image of `tables` (signed files), its directory
/// signed with the development key.
fn image(tables: &[&[u8]]) -> Vec<u8> {
    crane_core::image::encode(tables, |directory| {
        let file = signed(directory.to_vec());
        let mut trailer = [0u8; crane_core::signature::TRAILER_LEN];
        trailer.copy_from_slice(&file[directory.len()..]);
        trailer
    })
    .unwrap()
}

/// The signed plan of the bake (its rows are not played in the play mode:
/// only its kit and its following-error limits are used).
fn plan_file() -> Vec<u8> {
    let spec = PlanSpec {
        period_us: 10_000,
        fingerprint: FINGERPRINT,
        position_gain: (5.0 * Q16) as i32,
        integral_gain: (6.0 * Q16) as i32,
        integral_limit: (0.5 * Q16) as i32,
        damping_low_pass: 0,
        joints: [JointTracking {
            overlap: 3277,
            damping: 0,
            per_speed: [2 << 24, 3 << 24],
            following_error: (FOLLOWING_ERROR * Q16) as i32,
        }; 4],
        kit: [channel(); 4],
        rows: (0..SAMPLES)
            .map(|_| PlanRow {
                q: [JointPos::from_f64(0.0); 4],
                v: [0; 4],
                arm: [(0.25 * 16_777_216.0) as i32; 4],
            })
            .collect(),
    };
    signed(crane_core::commissioning::encode::encode(&spec).unwrap())
}

/// The table's nominal position at `sample` [rad]: every joint from 0 to
/// 0.2 rad over the table.
fn nominal_at(sample: usize) -> f64 {
    0.2 * sample as f64 / (SAMPLES - 1) as f64
}

/// A 40-sample table of the bake `fingerprint`, without estimator segments
/// (no start or deviation check), its nominal moving every joint 0.2 rad.
fn table_file(fingerprint: [u8; 16]) -> Vec<u8> {
    let rows = (SAMPLES - 1) / usize::from(STRIDE) + 1;
    let nominal: Vec<[JointPos; 4]> = (0..rows)
        .map(|r| [JointPos::from_f64(nominal_at(r * usize::from(STRIDE))); 4])
        .collect();
    let spec = TableSpec {
        name: "play".into(),
        table_period_us: 10_000,
        valve_commands: (0..SAMPLES)
            .map(|k| [ValveCommand::from_f64(0.3 + 0.01 * k as f64); 4])
            .collect(),
        nominal_stride: STRIDE,
        nominal: nominal.clone(),
        initial: nominal[0],
        start_tolerance: [JointPos::from_f64(0.04); 4],
        max_deviation: [JointPos::from_f64(0.05); 4],
        deviation_ticks: 3,
        dp_allowed: [(Pascal::from_raw(-20_000_000), Pascal::from_raw(20_000_000)); 4],
        sensor: SensorCalibration::REFERENCE,
        area_ratio_q15: crane_core::PLAIN_DP,
        positioning: crane_core::PositioningParams::default(),
        nominal_dp: vec![[Pascal::from_raw(0); 4]; rows],
        estimator: EstimatorSpec::PaperBezier(vec![]),
        observed_joints: 0b1110,
        filter_alpha_q16: 3991,
        filter2_alpha_q16: 1228,
        fingerprint,
        slew_reference_window: JointPos::from_f64(0.0),
        telescope_reference_window: JointPos::from_f64(0.0),
        band_mass: crane_core::Kilograms::from_raw(0),
        residual: crane_core::encode::ResidualSpec::default(),
        max_deviation_growth: [JointPos::from_raw(0); 4],
        control: crane_core::ControlMode::OpenLoop,
        load: Default::default(),
        oil: Default::default(),
    };
    signed(encode(&spec).unwrap())
}

fn leak(bytes: Vec<u8>) -> &'static [u8] {
    Box::leak(bytes.into_boxed_slice())
}

/// The region as `crane-sim golden record` writes it: the signed plan,
/// then the image of the table of `fingerprint`.
fn region_with(fingerprint: [u8; 16]) -> &'static [u8] {
    let table = table_file(fingerprint);
    leak(play_region(&plan_file(), &image(&[&table])))
}

#[test]
fn entry_needs_the_plan_an_image_after_it_and_a_table_of_the_plans_bake() {
    let trusted = [DEVELOPMENT_KEY];
    let good = region_with(FINGERPRINT);
    assert!(enter(good, &trusted, true, 0).is_ok());
    assert_eq!(
        enter(good, &trusted, false, 0).err(),
        Some(EntryError::Plan(tracking::EntryError::KeyNotHeld))
    );
    assert_eq!(
        enter(good, &trusted, true, 1).err(),
        Some(EntryError::NoSuchTable { index: 1 })
    );
    // the plan alone (erased flash after it): a tracking commissioning
    let mut alone = plan_file();
    alone.resize(alone.len() + 4096, 0xFF);
    assert_eq!(
        enter(leak(alone), &trusted, true, 0).err(),
        Some(EntryError::Image(ImageError::Missing))
    );
    assert_eq!(
        enter(region_with([4; 16]), &trusted, true, 0).err(),
        Some(EntryError::OtherBake)
    );
    // a production region (an image alone) is not a commissioning
    let production = leak(image(&[&table_file(FINGERPRINT)]));
    assert_eq!(
        enter(production, &trusted, true, 0).err(),
        Some(EntryError::Plan(tracking::EntryError::NotAPlan))
    );
}

struct Valves(Rc<Cell<([ValveCommand; 4], bool)>>);
impl ValveOutputs for Valves {
    type Error = ();
    fn write(&mut self, c: &[ValveCommand; 4], powered: bool) -> Result<(), ()> {
        self.0.set((*c, powered));
        Ok(())
    }
}

type TestPlay = Play<'static, Separate<Kit, Adc>, Panel, Valves>;

/// The play's inputs and its valves, and a bare controller of the same
/// table under `SafetyLimits::UNBOUNDED` fed the same inputs.
struct Rig {
    kit: Rc<Cell<Option<[u16; 4]>>>,
    pressures: Rc<Cell<Option<[u16; 8]>>>,
    panel: Rc<Cell<PanelReading>>,
    valves: Rc<Cell<([ValveCommand; 4], bool)>>,
    bare: Controller<'static>,
}

const RUN: PanelReading = PanelReading {
    inputs: OperatorInputs {
        enable: true,
        start: false,
        stop: false,
        reset: false,
        slew_reference: true,
        telescope_reference: true,
    },
    select: 0,
    pin_error: false,
};

/// A play of the good region through its key-on zeroing (vented), and a
/// bare controller given the same zero.
fn zeroed() -> (TestPlay, Rig) {
    let (plan, controller) = enter(region_with(FINGERPRINT), &[DEVELOPMENT_KEY], true, 0).unwrap();
    let table = controller.table().clone();
    let mut rig = Rig {
        kit: Rc::new(Cell::new(Some([counts_at(0.0); 4]))),
        pressures: Rc::new(Cell::new(Some([VENTED; 8]))),
        panel: Rc::new(Cell::new(RUN)),
        valves: Rc::new(Cell::new(([ValveCommand::from_f64(1.0); 4], true))),
        bare: Controller::with_limits(table, 10_000, &SafetyLimits::UNBOUNDED).unwrap(),
    };
    let mut play = Play::new(
        plan,
        controller,
        Separate {
            kit: Kit(rig.kit.clone()),
            adc: Adc {
                counts: rig.pressures.clone(),
                oil_counts: 7,
            },
        },
        Panel(rig.panel.clone()),
        Valves(rig.valves.clone()),
    );
    assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
    let mut zero = KeyOnZero::default();
    for k in 0..ZERO_TICKS {
        let r = play.tick();
        zero.feed(Some(&SensorReadings {
            counts: [VENTED; 8],
            oil_counts: 7,
        }));
        assert!(r.zeroing, "tick {k}");
        assert_eq!(r.output, ZEROING_OUTPUT);
        let last = k + 1 == ZERO_TICKS;
        assert_eq!(r.zero_q8, last.then_some([u32::from(VENTED) << 8; 8]));
        assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
    }
    rig.bare.set_zero(&zero).unwrap();
    rig.pressures.set(Some([1000; 8]));
    (play, rig)
}

impl Rig {
    /// One tick of the bare controller on the rig's inputs (`start`
    /// pressed or not).
    fn bare_step(&mut self) -> crane_core::StepOutput {
        let readings = SensorReadings {
            counts: self.pressures.get().unwrap_or_default(),
            oil_counts: 7,
        };
        self.bare.step(&readings, self.panel.get().inputs)
    }
    fn press_start(&self, start: bool) {
        let mut p = RUN;
        p.inputs.start = start;
        self.panel.set(p);
    }
}

/// Arms and starts the play (and the bare controller) at rest.
fn start(play: &mut TestPlay, rig: &mut Rig) {
    for start in [false, true] {
        rig.press_start(start);
        let r = play.tick();
        assert_eq!(r.output, rig.bare_step());
    }
    rig.press_start(false);
}

#[test]
fn a_play_zeroes_then_plays_the_table_with_the_controllers_commands_to_its_end() {
    let (mut play, mut rig) = zeroed();
    start(&mut play, &mut rig);
    let mut finished = false;
    for _ in 0..SAMPLES + 5 {
        // the crane follows its plan: the kit reads the nominal
        let r = play.tick();
        let bare = rig.bare_step();
        assert_eq!(r.output, bare, "the play's output is the controller's");
        assert!(!r.zeroing && r.zero_q8.is_none());
        assert_eq!(r.readings.counts, [1000; 8]);
        assert_eq!(r.filtered_dp, rig.bare.filtered_dp());
        assert_eq!(r.load, rig.bare.estimated_load());
        assert_eq!(
            rig.valves.get(),
            (r.output.valves, r.output.status.state == State::Running)
        );
        if r.output.status.state == State::Running {
            let next = r.output.status.sample as usize + 1;
            rig.kit.set(Some([counts_at(nominal_at(next)); 4]));
        }
        finished |= r.output.status.state == State::Finished;
    }
    assert!(finished, "the play reaches the table's end");
    assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
}

#[test]
fn a_dead_valve_is_stopped_by_the_kits_following_error() {
    let (mut play, mut rig) = zeroed();
    start(&mut play, &mut rig);
    // every valve dead: the crane stays at the table's start while the
    // table moves on 0.0051 rad a sample
    let limit = (FOLLOWING_ERROR * Q16) as u32;
    for _ in 0..SAMPLES {
        let r = play.tick();
        let bare = rig.bare_step();
        let sample = bare.status.sample as usize;
        let deviation = JointPos::from_f64(0.0)
            .raw()
            .abs_diff(rig.bare.nominal_position(bare.status.sample)[0].raw());
        if deviation <= limit {
            assert_eq!(r.output, bare, "sample {sample}: within the limit");
            continue;
        }
        // the bare controller (supervision unbounded) plays on; the play
        // stops on the tick the kit left the limit
        assert_eq!(bare.status.state, State::Running);
        assert_eq!(r.output.status.state, State::Aborted);
        assert_eq!(
            r.output.status.fault,
            Some(Fault::KitFollowingError {
                joint: 0,
                deviation
            })
        );
        assert!(nominal_at(sample) > FOLLOWING_ERROR);
        assert!(nominal_at(sample - 1) <= FOLLOWING_ERROR + 0.006);
        assert_eq!(r.output.valves, [ValveCommand::NEUTRAL; 4]);
        assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
        // and stays stopped
        let r = play.tick();
        assert_eq!(r.output.status.state, State::Aborted);
        assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
        return;
    }
    panic!("the dead valve was never stopped");
}

#[test]
fn a_broken_kit_wire_or_a_failed_kit_conversion_stops_the_play() {
    for (reading, fault) in [
        (
            Some([counts_at(0.0), counts_at(0.0), 50, counts_at(0.0)]),
            Fault::KitSensorOutOfRange {
                channel: 2,
                counts: 50,
            },
        ),
        (
            None,
            Fault::KitSensorOutOfRange {
                channel: 0,
                counts: 0,
            },
        ),
    ] {
        let (mut play, mut rig) = zeroed();
        start(&mut play, &mut rig);
        let r = play.tick();
        assert_eq!(r.output.status.state, State::Running);
        rig.kit.set(reading);
        let r = play.tick();
        assert_eq!(r.output.status.state, State::Aborted, "{fault:?}");
        assert_eq!(r.output.status.fault, Some(fault));
        assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
        // at rest too: a broken wire refuses the start
        let (mut play, rig) = zeroed();
        rig.kit.set(reading);
        let r = play.tick();
        assert_eq!(r.output.status.fault, Some(fault), "at rest");
        rig.press_start(true);
        let r = play.tick();
        assert_eq!(r.output.status.state, State::Aborted);
        assert_eq!(rig.valves.get(), ([ValveCommand::NEUTRAL; 4], false));
    }
}
