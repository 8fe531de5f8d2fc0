//! The application on the host: the exact pin and PWM traffic checked with
//! `embedded-hal-mock`, and whole runs (selection, arming, running,
//! finishing, every abort path, boot refusal of a corrupted table) on
//! shared-cell fakes of the same traits.

mod common;

use std::cell::Cell;
use std::convert::Infallible;
use std::rc::Rc;

use common::{development_key, signed, Adc, Panel};
use crane_core::encode::{encode, fix_crc, EstimatorSpec, TableSpec};
use crane_core::image::ImageError;
use crane_core::signature::{SignatureError, SignedTableError, DEVELOPMENT_KEY};
use crane_core::zeroing::ZERO_TICKS;
use crane_core::ZEROING_OUTPUT;
use crane_core::{
    Fault, JointPos, MotionTable, Pascal, SafetyLimits, SensorCalibration, State, TableError,
    ValveCommand,
};
use crane_firmware::io::{
    duty_for, OperatorPanel, PanelReading, PinPanel, PwmValves, ValveError, ValveOutputs,
};
use crane_firmware::led::{lit, pattern, Pattern};
use crane_firmware::{App, Event, Library, Motion};
use embedded_hal::digital::{ErrorType as PinErrorType, InputPin, OutputPin};
use embedded_hal::pwm::{ErrorType as PwmErrorType, SetDutyCycle};
use embedded_hal_mock::eh1::digital::{Mock as PinMock, State as PinState, Transaction as PinTx};
use embedded_hal_mock::eh1::pwm::{Mock as PwmMock, Transaction as PwmTx};
use embedded_hal_mock::eh1::MockError;

// ---------------------------------------------------------------- mocks

#[test]
fn pwm_valves_start_neutral_unpowered_and_power_last() {
    let max = 1000;
    let ch = |duties: &[u16]| {
        let mut t = vec![PwmTx::max_duty_cycle(max)];
        t.extend(duties.iter().map(|d| PwmTx::set_duty_cycle(*d)));
        PwmMock::new(&t)
    };
    let full = ValveCommand::from_raw(ValveCommand::FULL_SCALE);
    let minus = ValveCommand::from_raw(-ValveCommand::FULL_SCALE);
    let half = ValveCommand::from_raw(16384);
    // new(): neutral 500 on each; then one powered write; then neutral again
    let v = [
        ch(&[500, 1000, 500]),
        ch(&[500, 0, 500]),
        ch(&[500, 750, 500]),
        ch(&[500, 500, 500]),
    ];
    let enable = PinMock::new(&[
        PinTx::set(PinState::Low),  // new(): unpower before the neutral duties
        PinTx::set(PinState::High), // powered write: after the duties
        PinTx::set(PinState::Low),  // neutral write: before the duties
    ]);
    let [v0, v1, v2, v3] = v;
    let mut valves = PwmValves::new(v0, v1, v2, v3, enable).unwrap();
    valves
        .write(&[full, minus, half, ValveCommand::NEUTRAL], true)
        .unwrap();
    valves.write(&[ValveCommand::NEUTRAL; 4], false).unwrap();
    let ((mut v0, mut v1, mut v2, mut v3), mut enable) = valves.release();
    v0.done();
    v1.done();
    v2.done();
    v3.done();
    enable.done();
}

#[test]
fn pwm_valves_report_which_output_failed() {
    let io_error = MockError::Io(std::io::ErrorKind::NotConnected);
    let mut v0 = vec![PwmTx::max_duty_cycle(100), PwmTx::set_duty_cycle(50)];
    v0.push(PwmTx::set_duty_cycle(50));
    let v1 = [
        PwmTx::max_duty_cycle(100),
        PwmTx::set_duty_cycle(50),
        PwmTx::set_duty_cycle(50).with_error(io_error),
    ];
    // the later channels are still written after valve 1 failed, and the
    // enable line is driven low, not high: a failed duty is never powered
    let later = [
        PwmTx::max_duty_cycle(100),
        PwmTx::set_duty_cycle(50),
        PwmTx::set_duty_cycle(50),
    ];
    let enable = PinMock::new(&[PinTx::set(PinState::Low), PinTx::set(PinState::Low)]);
    let mut valves = PwmValves::new(
        PwmMock::new(&v0),
        PwmMock::new(&v1),
        PwmMock::new(&later),
        PwmMock::new(&later),
        enable,
    )
    .unwrap();
    let e = valves.write(&[ValveCommand::NEUTRAL; 4], true).unwrap_err();
    assert_eq!(e, ValveError::Pwm { valve: 1 });
    let ((mut v0, mut v1, mut v2, mut v3), mut enable) = valves.release();
    v0.done();
    v1.done();
    v2.done();
    v3.done();
    enable.done();
    // the enable line failing is reported as such
    struct BrokenPin;
    impl PinErrorType for BrokenPin {
        type Error = embedded_hal::digital::ErrorKind;
    }
    impl OutputPin for BrokenPin {
        fn set_low(&mut self) -> Result<(), Self::Error> {
            Err(embedded_hal::digital::ErrorKind::Other)
        }
        fn set_high(&mut self) -> Result<(), Self::Error> {
            Err(embedded_hal::digital::ErrorKind::Other)
        }
    }
    let mk = Channel::default;
    let e = PwmValves::new(mk(), mk(), mk(), mk(), BrokenPin).err();
    assert_eq!(e, Some(ValveError::Enable));
    // ... and the duties are driven neutral all the same (fail-safe: every
    // safe action is attempted whatever failed before it)
    let channels: [Channel; 4] = Default::default();
    for c in &channels {
        c.duty.set(0);
    }
    let [a, b, c, d] = channels.clone();
    assert_eq!(
        PwmValves::new(a, b, c, d, BrokenPin).err(),
        Some(ValveError::Enable)
    );
    assert!(channels.iter().all(|c| c.duty.get() == MAX_DUTY / 2));
    // a failing PWM channel does not keep the others from going neutral
    let channels: [Channel; 4] = Default::default();
    channels[1].fail.set(true);
    let [a, b, c, d] = channels.clone();
    let wire = Wire::default();
    assert_eq!(
        PwmValves::new(a, b, c, d, wire.clone()).err(),
        Some(ValveError::Pwm { valve: 1 })
    );
    for i in [0, 2, 3] {
        assert_eq!(channels[i].duty.get(), MAX_DUTY / 2, "channel {i}");
    }
    assert!(!wire.0.get(), "unpowered");
}

type MockPanel =
    PinPanel<PinMock, PinMock, PinMock, PinMock, PinMock, PinMock, PinMock, PinMock, PinMock>;

/// Checks every pin mock of the panel consumed its transactions.
fn done(p: &mut MockPanel) {
    for pin in [
        &mut p.enable,
        &mut p.start,
        &mut p.stop,
        &mut p.reset,
        &mut p.slew_reference,
        &mut p.telescope_reference,
        &mut p.select0,
        &mut p.select1,
        &mut p.select2,
    ] {
        pin.done();
    }
}

#[test]
fn pin_panel_reads_every_pin_and_uses_safe_values_on_errors() {
    let high = |n: usize| PinMock::new(&vec![PinTx::get(PinState::High); n]);
    let low = |n: usize| PinMock::new(&vec![PinTx::get(PinState::Low); n]);
    let failing = || {
        PinMock::new(&[
            PinTx::get(PinState::High).with_error(MockError::Io(std::io::ErrorKind::Other))
        ])
    };
    let mut p = PinPanel {
        enable: high(1),
        start: low(1),
        stop: low(1),
        reset: high(1),
        slew_reference: high(1),
        telescope_reference: low(1),
        select0: low(1),
        select1: high(1),
        select2: high(1),
    };
    let r = p.read();
    assert!(r.inputs.enable && !r.inputs.start && !r.inputs.stop && r.inputs.reset);
    assert!(r.inputs.slew_reference && !r.inputs.telescope_reference);
    assert_eq!((r.select, r.pin_error), (6, false));
    done(&mut p);

    // every pin failing: enable released, stop pressed, the slew and the
    // telescope not at their references, nothing else
    let mut p = PinPanel {
        enable: failing(),
        start: failing(),
        stop: failing(),
        reset: failing(),
        slew_reference: failing(),
        telescope_reference: failing(),
        select0: failing(),
        select1: failing(),
        select2: failing(),
    };
    let r = p.read();
    assert_eq!(
        (
            r.inputs.enable,
            r.inputs.start,
            r.inputs.stop,
            r.inputs.reset,
            r.inputs.slew_reference,
            r.inputs.telescope_reference
        ),
        (false, false, true, false, false, false)
    );
    assert_eq!((r.select, r.pin_error), (0, true));
    done(&mut p);
}

#[test]
fn duty_mapping_is_monotonic_bounded_and_centred() {
    for max in [1000u16, 1001, 4199, 65535] {
        assert_eq!(duty_for(ValveCommand::NEUTRAL, max), max / 2);
        let mut last = 0;
        for raw in -32767i16..=32767 {
            let d = duty_for(ValveCommand::from_raw(raw), max);
            assert!(d >= last && d <= max, "max {max} raw {raw}: {d}");
            last = d;
            // within half a count of the exact affine map
            let exact = f64::from(max / 2) * (1.0 + f64::from(raw) / 32767.0);
            assert!(
                (f64::from(d) - exact).abs() <= 0.5 + 1e-9,
                "max {max} raw {raw}"
            );
        }
    }
    assert_eq!(
        duty_for(ValveCommand::from_raw(-32767), 1000),
        0,
        "full negative"
    );
    assert_eq!(
        duty_for(ValveCommand::from_raw(32767), 1000),
        1000,
        "full positive"
    );
}

// ---------------------------------------------------------------- fakes

#[derive(Clone, Default)]
struct Wire(Rc<Cell<bool>>);
impl Wire {
    fn get(&self) -> bool {
        self.0.get()
    }
}
impl PinErrorType for Wire {
    type Error = Infallible;
}
impl InputPin for Wire {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(self.0.get())
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        Ok(!self.0.get())
    }
}
impl OutputPin for Wire {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.0.set(false);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.0.set(true);
        Ok(())
    }
}

const MAX_DUTY: u16 = 4200;

#[derive(Clone, Default)]
struct Channel {
    duty: Rc<Cell<u16>>,
    fail: Rc<Cell<bool>>,
}
impl PwmErrorType for Channel {
    type Error = embedded_hal::pwm::ErrorKind;
}
impl SetDutyCycle for Channel {
    fn max_duty_cycle(&self) -> u16 {
        MAX_DUTY
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        if self.fail.get() {
            return Err(embedded_hal::pwm::ErrorKind::Other);
        }
        self.duty.set(duty);
        Ok(())
    }
}

struct Rig {
    adc: Rc<Cell<Option<[u16; 8]>>>,
    panel: Rc<Cell<PanelReading>>,
    channels: [Channel; 4],
    enable: Wire,
    led: Wire,
}

type TestApp = App<Adc, Panel, PwmValves<Channel, Channel, Channel, Channel, Wire>, Wire>;

/// Mid-range pressures: 10 MPa in every chamber (ΔP 0), all valid.
const GOOD_COUNTS: [u16; 8] = [2000; 8];

/// Every chamber vented to the tank: 0 Pa on the reference transducer.
const VENTED_COUNTS: [u16; 8] = [410; 8];

/// A booted app past its key-on zeroing (every chamber vented), the
/// chambers then at [`GOOD_COUNTS`]; the boot events.
fn rig(motions: &'static [Motion]) -> (TestApp, Vec<Event>, Rig) {
    let (mut app, boot, r) = rig_at_key_on(motions);
    r.adc.set(Some(VENTED_COUNTS));
    for _ in 0..ZERO_TICKS {
        app.tick();
    }
    r.adc.set(Some(GOOD_COUNTS));
    (app, boot, r)
}

/// A booted app of `motions` (the development key trusted) before its
/// key-on zeroing; the boot events.
fn rig_at_key_on(motions: &'static [Motion]) -> (TestApp, Vec<Event>, Rig) {
    booted(Box::leak(Box::new(Library::of(
        motions,
        &[DEVELOPMENT_KEY],
        true,
    ))))
}

/// `library` booted on a fresh rig, before its key-on zeroing; the boot
/// events.
fn booted(library: &'static Library) -> (TestApp, Vec<Event>, Rig) {
    let r = Rig {
        adc: Rc::new(Cell::new(Some(GOOD_COUNTS))),
        panel: Rc::new(Cell::new(PanelReading::default())),
        channels: Default::default(),
        enable: Wire::default(),
        led: Wire::default(),
    };
    let [c0, c1, c2, c3] = r.channels.clone();
    let valves = PwmValves::new(c0, c1, c2, c3, r.enable.clone()).unwrap();
    let app = App::new(
        library,
        Adc {
            counts: r.adc.clone(),
            oil_counts: 0,
        },
        Panel(r.panel.clone()),
        valves,
        r.led.clone(),
    );
    let boot = app.events().to_vec();
    (app, boot, r)
}

impl Rig {
    /// The panel's buttons and selection; both reference switches made
    /// (the rig's crane stands at the motions' start slew and extension).
    fn operator(&self, enable: bool, start: bool, stop: bool, reset: bool, select: u8) {
        let mut p = self.panel.get();
        p.inputs.enable = enable;
        p.inputs.start = start;
        p.inputs.stop = stop;
        p.inputs.reset = reset;
        p.inputs.slew_reference = true;
        p.inputs.telescope_reference = true;
        p.select = select;
        self.panel.set(p);
    }
    /// The slew reference switch made or not.
    fn slew_reference(&self, made: bool) {
        let mut p = self.panel.get();
        p.inputs.slew_reference = made;
        self.panel.set(p);
    }
    fn duties(&self) -> [u16; 4] {
        std::array::from_fn(|i| self.channels[i].duty.get())
    }
    fn neutral(&self) -> bool {
        self.duties() == [MAX_DUTY / 2; 4] && !self.enable.get()
    }
}

const SAMPLES: usize = 40;

/// A 40-sample table without estimator segments (no start or deviation
/// check), with distinct commands per sample.
fn spec(name: &str) -> TableSpec {
    let valve_commands: Vec<[ValveCommand; 4]> = (0..SAMPLES)
        .map(|k| {
            let s = k as f64 / (SAMPLES - 1) as f64;
            [
                ValveCommand::from_f64(0.5 * s),
                ValveCommand::from_f64(-0.8 * s),
                ValveCommand::from_f64(0.3),
                ValveCommand::from_f64(s - 0.5),
            ]
        })
        .collect();
    let stride = 4u16;
    let rows = (SAMPLES - 1) / stride as usize + 1;
    let nominal = vec![[JointPos::from_f64(0.5); 4]; rows];
    TableSpec {
        name: name.into(),
        table_period_us: 10_000,
        valve_commands,
        nominal_stride: stride,
        nominal: nominal.clone(),
        initial: nominal[0],
        // inside the firmware's safety limits (crane_core::SafetyLimits)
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
        fingerprint: [0; 16],
        slew_reference_window: JointPos::from_f64(0.035),
        telescope_reference_window: JointPos::from_f64(0.03),
        band_mass: crane_core::Kilograms::from_raw(0),
        residual: crane_core::encode::ResidualSpec::default(),
        max_deviation_growth: [JointPos::from_raw(0); 4],
        control: crane_core::ControlMode::OpenLoop,
        load: Default::default(),
        oil: Default::default(),
    }
}

fn leak(bytes: Vec<u8>) -> &'static [u8] {
    Box::leak(bytes.into_boxed_slice())
}

/// The table inside a signed file.
fn table_of(file: &[u8]) -> MotionTable<'_> {
    crane_core::signature::parse_unverified(file).unwrap()
}

fn motion(name: &'static str, bytes: &'static [u8]) -> Motion {
    Motion {
        name,
        period_us: 10_000,
        bytes,
    }
}

fn library() -> &'static [Motion] {
    let a = leak(signed(encode(&spec("alpha")).unwrap()));
    let b = leak(signed(encode(&spec("beta")).unwrap()));
    let mut bad = signed(encode(&spec("gamma")).unwrap());
    bad[200] ^= 0x40; // a flash bit flip: the signature no longer verifies
    let bad = leak(bad);
    Box::leak(Box::new([
        motion("alpha", a),
        motion("beta", b),
        motion("gamma", bad),
    ]))
}

// ---------------------------------------------------------------- runs

#[test]
fn boot_refuses_a_corrupted_table_and_keeps_the_valves_neutral() {
    let lib = library();
    let (mut app, boot, r) = rig(lib);
    assert!(r.neutral(), "neutral and unpowered from boot");
    assert_eq!(boot.len(), 1);
    assert!(
        matches!(
            boot[0],
            Event::MotionRefused {
                index: 2,
                error: SignedTableError::Signature(SignatureError::BadSignature)
            }
        ),
        "{boot:?}"
    );
    // select the corrupted table, hold enable and press start: nothing runs
    r.operator(true, false, false, false, 2);
    app.tick();
    assert!(matches!(
        app.events()[..],
        [Event::MotionRefused { index: 2, .. }]
    ));
    assert_eq!(app.state(), None);
    for k in 0..20 {
        r.operator(true, k % 2 == 0, false, false, 2);
        let t = app.tick();
        assert!(app.events().is_empty(), "reported once: {:?}", app.events());
        assert_eq!(t.output.valves, [ValveCommand::NEUTRAL; 4]);
        assert!(r.neutral());
    }
    assert_eq!(
        pattern(app.state()),
        Pattern::Blink {
            half_period_ms: 100
        }
    );
}

/// The boot check refuses an unsigned table, a table signed with another
/// key and (on a production firmware, trusting only its production key) a
/// development-signed one, each with its own reason; selecting any of them
/// is refused with the same reason and the valves stay neutral.
#[test]
fn boot_refuses_unsigned_foreign_and_development_tables() {
    use ed25519_dalek::Signer as _;
    let table = encode(&spec("alpha")).unwrap();
    let other = ed25519_dalek::SigningKey::from_bytes(&[5; 32]);
    let other_public = crane_core::signature::PublicKey(other.verifying_key().to_bytes());
    let mut foreign = table.clone();
    foreign.extend_from_slice(&crane_core::signature::trailer(
        &other_public,
        &other.sign(&table).to_bytes(),
    ));
    let motions: &'static [Motion] = Box::leak(Box::new([
        motion("alpha", leak(table.clone())),
        motion("alpha", leak(foreign)),
        motion("alpha", leak(signed(table))),
    ]));
    let (mut app, boot, r) = rig(motions);
    let refused = |index, e| Event::MotionRefused {
        index,
        error: SignedTableError::Signature(e),
    };
    assert_eq!(
        boot,
        [
            refused(0, SignatureError::Unsigned),
            refused(
                1,
                SignatureError::UnknownKey {
                    key: other_public.prefix()
                }
            ),
        ]
    );
    for index in [0, 1] {
        r.operator(true, false, false, false, index);
        app.tick();
        assert_eq!(app.events()[..], [boot[usize::from(index)]]);
        r.operator(true, true, false, false, index);
        app.tick();
        assert_eq!((app.state(), r.neutral()), (None, true));
    }
    r.operator(false, false, false, false, 2);
    app.tick();
    assert!(matches!(
        app.events()[..],
        [Event::MotionSelected { index: 2, .. }]
    ));

    // a production firmware: only the production key is trusted
    let production: &'static Library = Box::leak(Box::new(Library::of(
        motions,
        Box::leak(Box::new([other_public])),
        false,
    )));
    let boot = booted(production).1;
    assert_eq!(
        boot[..],
        [
            refused(0, SignatureError::Unsigned),
            refused(2, SignatureError::DevelopmentKey),
        ]
    );
}

/// The committed parabola with one supervision field loosened past the
/// firmware's bounds (`crane_core::table::offset`; a pressure-map window's gains or
/// bands), CRC fixed and signed with the development key as a buggy bake
/// would: the boot check and the selection refuse each, naming the field,
/// and the valves stay neutral.
#[test]
fn signed_tables_that_loosen_supervision_are_refused_at_boot_and_on_selection() {
    let committed = table_of(COMMITTED[2].1);
    assert_eq!(committed.name(), "parabola");
    let original = committed.bytes().to_vec();
    let windows_at =
        committed.window_bytes(0).as_ptr() as usize - committed.bytes().as_ptr() as usize;
    let window_len = committed.window_bytes(0).len();
    let windows = usize::from(committed.header().estimator_count);
    let layout = *committed.window_layout();
    let put = |b: &mut Vec<u8>, at: usize, v: &[u8]| b[at..at + v.len()].copy_from_slice(v);
    type Mutation = Box<dyn Fn(&mut Vec<u8>)>;
    use crane_core::table::offset as field;
    let mutants: Vec<(&str, Mutation)> = vec![
        (
            "max_deviation",
            Box::new(move |b| put(b, field::MAX_DEVIATION + 4, &(3i32 << 16).to_le_bytes())),
        ),
        (
            "sensor.valid_range",
            Box::new(move |b| put(b, field::SENSOR_VALID_MIN, &100u16.to_le_bytes())),
        ),
        (
            "sensor.zero_counts",
            Box::new(move |b| put(b, field::SENSOR_ZERO, &600u16.to_le_bytes())),
        ),
        (
            "filter_alpha",
            Box::new(move |b| put(b, field::FILTER_ALPHA, &1u16.to_le_bytes())),
        ),
        (
            "filter2_alpha",
            Box::new(move |b| put(b, field::FILTER2_ALPHA, &1u16.to_le_bytes())),
        ),
        (
            "sensor.pa_per_count_q16",
            Box::new(move |b| {
                put(
                    b,
                    field::SENSOR_PA_PER_COUNT,
                    &2_000_000_000u32.to_le_bytes(),
                )
            }),
        ),
        (
            "window.domain",
            Box::new(move |b| {
                for w in 0..windows {
                    let at = windows_at + w * window_len + layout.domain_high();
                    put(b, at + 4, &(1i32 << 26).to_le_bytes());
                }
            }),
        ),
        (
            "window.gain",
            Box::new(move |b| {
                for w in 0..windows {
                    let at = windows_at + w * window_len + layout.gains();
                    b[at..at + 4 * layout.rows() * layout.columns()].fill(0);
                }
            }),
        ),
    ];
    for (field, mutate) in mutants {
        let mut bytes = original.clone();
        mutate(&mut bytes);
        fix_crc(&mut bytes);
        let lib: &'static [Motion] = Box::leak(Box::new([motion("parabola", leak(signed(bytes)))]));
        let (mut app, boot, r) = rig(lib);
        let refused = Event::MotionUnplayable {
            index: 0,
            error: crane_core::ConfigError::LoosensSafetyLimit { field },
        };
        assert_eq!(boot, [refused], "{field}");
        r.operator(true, false, false, false, 0);
        app.tick();
        assert_eq!(app.events()[..], [refused], "{field}");
        r.operator(true, true, false, false, 0);
        app.tick();
        assert_eq!((app.state(), r.neutral()), (None, true), "{field}");
    }
}

#[test]
fn a_selection_the_library_lacks_is_refused() {
    let (mut app, _, r) = rig(library());
    r.operator(false, false, false, false, 3);
    app.tick();
    assert_eq!(app.events()[..], [Event::NoSuchMotion { index: 3 }]);
    assert_eq!((app.selected(), app.period_us()), (None, 10_000));
    assert!(r.neutral());
}

/// Only the tick that selects a motion (and checks its whole table) says
/// so: the board exempts that one idle tick from the period, no other. A
/// running motion is never reselected, whatever the pins do.
#[test]
fn only_the_selecting_tick_is_reported_as_a_selection() {
    let (mut app, _, r) = rig(library());
    r.operator(false, false, false, false, 1);
    assert!(app.tick().selected);
    assert!(!app.tick().selected);
    r.operator(true, false, false, false, 1);
    assert!(!app.tick().selected);
    r.operator(true, true, false, false, 1);
    let t = app.tick();
    assert_eq!(t.output.status.state, State::Running);
    // the pins change while running: no selection
    r.operator(true, false, false, false, 0);
    let t = app.tick();
    assert!(!t.selected && t.output.status.state == State::Running);
}

/// A table with a correct CRC that would loosen the firmware's safety
/// limits (a 64 rad deviation limit, the "supervision off" table) is
/// refused on selection with the field named, and the valves stay neutral
/// and unpowered whatever the operator does.
#[test]
fn a_table_that_loosens_the_firmware_limits_is_refused_on_selection() {
    let mut loose = spec("loose");
    loose.max_deviation = [JointPos::from_f64(64.0); 4];
    let bytes = leak(signed(encode(&loose).unwrap()));
    let lib: &'static [Motion] = Box::leak(Box::new([motion("loose", bytes)]));
    let (mut app, _, r) = rig(lib);
    r.operator(false, false, false, false, 0);
    app.tick();
    assert_eq!(
        app.events()[..],
        [Event::MotionUnplayable {
            index: 0,
            error: crane_core::ConfigError::LoosensSafetyLimit {
                field: "max_deviation"
            }
        }]
    );
    assert_eq!(app.selected(), None);
    for (enable, start) in [(true, false), (true, true), (true, false)] {
        r.operator(enable, start, false, false, 0);
        let t = app.tick();
        assert_eq!(t.output.valves, [ValveCommand::NEUTRAL; 4]);
        assert!(r.neutral());
        assert!(!r.enable.get(), "valve power stays off");
    }
}

/// Selects `index`, arms, starts; returns the tick reports up to the start.
fn start(app: &mut TestApp, r: &Rig, index: u8) {
    r.operator(false, false, false, false, index);
    app.tick();
    assert!(
        matches!(app.events()[..], [Event::MotionSelected { index: i, period_us: 10_000, .. }] if i == index),
        "{:?}",
        app.events()
    );
    r.operator(true, false, false, false, index);
    let t = app.tick();
    assert_eq!(t.output.status.state, State::Armed);
    assert!(r.neutral());
    r.operator(true, true, false, false, index);
    let t = app.tick();
    assert_eq!(t.output.status.state, State::Running);
    assert!(matches!(
        app.events()[..],
        [Event::StateChanged {
            to: State::Running,
            from: State::Armed,
            ..
        }]
    ));
}

#[test]
fn a_run_powers_the_valves_only_while_running_and_plays_the_table_to_its_end() {
    let lib = library();
    let (mut app, _, r) = rig(lib);
    start(&mut app, &r, 1);
    let table = table_of(lib[1].bytes);
    // the start tick played sample 0
    let expect = |k: u32| table.valve_commands(k).map(|c| duty_for(c, MAX_DUTY));
    assert_eq!(r.duties(), expect(0));
    assert!(r.enable.get());
    for k in 1..SAMPLES as u32 {
        // live transducers: their noise moves every reading by a count or
        // so each tick (a reading frozen for 40 ticks is a stuck channel)
        r.adc
            .set(Some(GOOD_COUNTS.map(|c| c + u16::from(k % 2 == 1))));
        let t = app.tick();
        assert_eq!(t.output.status.state, State::Running);
        assert_eq!(t.output.status.sample, k);
        assert_eq!(r.duties(), expect(k), "sample {k}");
        assert!(r.enable.get());
    }
    let t = app.tick();
    assert_eq!(t.output.status.state, State::Finished);
    assert!(matches!(
        app.events()[..],
        [Event::StateChanged {
            name: "beta",
            to: State::Finished,
            ..
        }]
    ));
    assert!(r.neutral());

    // selection is ignored until the controller is idle again
    r.operator(true, false, false, false, 0);
    assert!({
        app.tick();
        app.events()
    }
    .is_empty());
    assert_eq!(app.selected(), Some(1));
    r.operator(false, false, false, true, 0);
    let t = app.tick(); // reset → idle
    assert_eq!(t.output.status.state, State::Idle);
    app.tick(); // idle: the new selection is taken
    assert!(matches!(
        app.events()[..],
        [Event::MotionSelected {
            index: 0,
            name: "alpha",
            ..
        }]
    ));
}

#[test]
fn releasing_the_dead_man_neutralizes_on_the_same_tick() {
    let (mut app, _, r) = rig(library());
    start(&mut app, &r, 0);
    app.tick();
    assert!(r.enable.get());
    r.operator(false, false, false, false, 0);
    let t = app.tick();
    assert_eq!(t.output.status.fault, Some(Fault::DeadManReleased));
    assert!(r.neutral());
    assert!(matches!(
        app.events()[..],
        [Event::StateChanged {
            to: State::Aborted,
            fault: Some(Fault::DeadManReleased),
            ..
        }]
    ));
}

/// A start with the slew reference switch open (the slew elsewhere, or the
/// switch's wire broken: PD8's pull-down reads "not at the reference") is
/// refused: the valves stay neutral and unpowered and the abort is logged
/// with its reason.
#[test]
fn a_start_without_the_slew_reference_is_refused() {
    let (mut app, _, r) = rig(library());
    r.operator(false, false, false, false, 0);
    app.tick();
    r.operator(true, false, false, false, 0);
    r.slew_reference(false);
    app.tick();
    r.operator(true, true, false, false, 0);
    r.slew_reference(false);
    let t = app.tick();
    assert_eq!(t.output.status.fault, Some(Fault::SlewNotAtReference));
    assert!(r.neutral());
    assert!(matches!(
        app.events()[..],
        [Event::StateChanged {
            to: State::Aborted,
            fault: Some(Fault::SlewNotAtReference),
            ..
        }]
    ));
}

/// An ADC that returns the very same counts on every channel while running
/// (a frozen converter): the firmware's frozen-reading limit
/// (`SafetyLimits::FIRMWARE.max_frozen_ticks`, 40 ticks) aborts the run on
/// the tick the readings have held for 40 running ticks, valves neutral,
/// though the table's nominal says nothing must change.
#[test]
fn a_frozen_adc_aborts_the_run_as_a_stuck_channel() {
    let lib = library();
    let (mut app, _, r) = rig(lib);
    start(&mut app, &r, 1);
    let frozen = SafetyLimits::FIRMWARE.max_frozen_ticks;
    for k in 1..u32::from(frozen) - 1 {
        assert_eq!(app.tick().output.status.state, State::Running, "tick {k}");
    }
    let t = app.tick();
    assert_eq!(t.output.status.state, State::Aborted);
    assert_eq!(
        t.output.status.fault,
        Some(Fault::SensorStuck { channel: 0 })
    );
    assert!(r.neutral());
}

#[test]
fn a_failing_adc_aborts_the_run_as_an_open_wire() {
    let (mut app, _, r) = rig(library());
    start(&mut app, &r, 0);
    r.adc.set(None);
    let t = app.tick();
    assert_eq!(app.events()[0], Event::SensorReadFailed);
    assert_eq!(
        t.output.status.fault,
        Some(Fault::SensorOutOfRange {
            channel: 0,
            counts: 0
        })
    );
    assert!(r.neutral());
    // reported once while it keeps failing
    assert!({
        app.tick();
        app.events()
    }
    .is_empty());
}

#[test]
fn a_sensor_fault_blocks_arming_and_is_reported_once() {
    let (mut app, _, r) = rig(library());
    let mut counts = GOOD_COUNTS;
    counts[5] = 4095; // shorted to supply
    r.adc.set(Some(counts));
    r.operator(true, false, false, false, 0);
    app.tick();
    assert!(matches!(
        app.events()[..],
        [
            Event::MotionSelected { .. },
            Event::ArmingBlocked {
                fault: Fault::SensorOutOfRange {
                    channel: 5,
                    counts: 4095
                }
            }
        ]
    ));
    assert_eq!(app.state(), Some(State::Idle));
    assert!({
        app.tick();
        app.events()
    }
    .is_empty());
}

#[test]
fn a_missed_deadline_aborts_until_reset() {
    let (mut app, _, r) = rig(library());
    start(&mut app, &r, 0);
    let t = app.deadline_missed();
    assert_eq!(app.events()[0], Event::DeadlineMissed);
    assert_eq!(t.output.status.fault, Some(Fault::DeadlineMissed));
    assert!(r.neutral());
    r.operator(true, true, false, false, 0);
    assert_eq!(app.tick().output.status.state, State::Aborted);
    assert!(r.neutral());
}

#[test]
fn a_valve_write_failure_aborts_the_run() {
    let (mut app, _, r) = rig(library());
    start(&mut app, &r, 0);
    r.channels[2].fail.set(true);
    let t = app.tick();
    assert_eq!(app.events()[0], Event::ValveWriteFailed);
    assert_eq!(t.output.status.fault, Some(Fault::OutputFailed));
    assert!(!r.enable.get(), "valve power dropped");
}

#[test]
fn the_status_led_follows_the_state() {
    let (mut app, _, r) = rig(library());
    r.operator(true, false, false, false, 0);
    app.tick();
    app.tick();
    assert_eq!(app.state(), Some(State::Armed));
    assert!(r.led.get(), "armed: steady on");
    assert!(lit(
        Pattern::Blink {
            half_period_ms: 500
        },
        499
    ));
    assert!(!lit(
        Pattern::Blink {
            half_period_ms: 500
        },
        500
    ));
    assert!(!lit(pattern(Some(State::Finished)), 123));
}

/// The committed library in its manifest's pin order (name, signed file).
const COMMITTED: [(&str, &[u8]); 4] = [
    (
        "circle",
        include_bytes!("../../../motions/library/circle.bin"),
    ),
    (
        "parabola-trim",
        include_bytes!("../../../motions/library/parabola-trim.bin"),
    ),
    (
        "parabola",
        include_bytes!("../../../motions/library/parabola.bin"),
    ),
    (
        "pile-to-bunk",
        include_bytes!("../../../motions/library/pile-to-bunk.bin"),
    ),
];

/// The committed library's image, its directory signed with `key`, in a
/// flash region of the board's size (erased after the image).
fn committed_image(key: &ed25519_dalek::SigningKey) -> &'static [u8] {
    use ed25519_dalek::Signer as _;
    let public = crane_core::signature::PublicKey(key.verifying_key().to_bytes());
    let files: Vec<&[u8]> = COMMITTED.iter().map(|(_, b)| *b).collect();
    let mut region = crane_core::image::encode(&files, |d| {
        crane_core::signature::trailer(&public, &key.sign(d).to_bytes())
    })
    .unwrap();
    region.resize(896 * 1024, 0xff);
    leak(region)
}

#[test]
fn the_committed_library_image_boots_in_pin_order_and_passes_its_boot_check() {
    let library = Library::from_image_trusting(
        committed_image(&development_key()),
        &[DEVELOPMENT_KEY],
        true,
    );
    assert_eq!(library.refused, None);
    let names: Vec<&str> = library.motions.iter().map(|m| m.name).collect();
    assert_eq!(names, COMMITTED.map(|(n, _)| n));
    for (m, (_, file)) in library.motions.iter().zip(COMMITTED) {
        assert_eq!(m.bytes, file);
        let t = m.verified_table(library.trusted_keys).unwrap();
        assert_eq!(t.header().table_period_us, m.period_us);
    }
    assert_eq!(library.longest_period_us(), 10_000);
    let (mut app, boot, r) = booted(Box::leak(Box::new(library)));
    assert_eq!(boot, []);
    r.adc.set(Some(VENTED_COUNTS));
    for _ in 0..ZERO_TICKS {
        app.tick();
    }
    r.adc.set(Some(GOOD_COUNTS));
    r.operator(false, false, false, false, 2);
    app.tick();
    assert!(
        matches!(
            app.events()[..],
            [Event::MotionSelected {
                index: 2,
                name: "parabola",
                ..
            }]
        ),
        "{:?}",
        app.events()
    );
    // a corrupted copy fails the CRC; with the CRC made right again (a
    // table the bake did not make) it fails the signature
    let mut copy = table_of(COMMITTED[0].1).bytes().to_vec();
    copy[1000] ^= 1;
    assert!(matches!(
        MotionTable::parse(&copy),
        Err(TableError::CrcMismatch { .. })
    ));
    fix_crc(&mut copy);
    assert!(MotionTable::parse(&copy).is_ok());
    copy.extend_from_slice(
        &COMMITTED[0].1[COMMITTED[0].1.len() - crane_core::signature::TRAILER_LEN..],
    );
    assert_eq!(
        crane_core::signature::parse_verified(&copy, &[DEVELOPMENT_KEY]).err(),
        Some(SignedTableError::Signature(SignatureError::BadSignature))
    );
}

/// A library image missing (erased flash), signed with the development key
/// on a production firmware, or with a table changed after signing: the
/// boot reports why, and with every selection, enable and start held the
/// valves stay neutral and unpowered.
#[test]
fn a_missing_or_refused_image_is_reported_at_boot_and_plays_nothing() {
    let production = ed25519_dalek::SigningKey::from_bytes(&[9; 32]);
    let production_public = crane_core::signature::PublicKey(production.verifying_key().to_bytes());
    let erased: &'static [u8] = leak(vec![0xff; 896 * 1024]);
    let mut tampered = committed_image(&development_key()).to_vec();
    let first = u32::from_le_bytes(tampered[16..20].try_into().unwrap()) as usize;
    tampered[first + 1000] ^= 0x10;
    let cases: [(
        &'static [u8],
        &'static [crane_core::signature::PublicKey],
        ImageError,
    ); 3] = [
        (erased, &[DEVELOPMENT_KEY], ImageError::Missing),
        (
            committed_image(&development_key()),
            Box::leak(Box::new([production_public])),
            ImageError::Signature(SignatureError::DevelopmentKey),
        ),
        (
            leak(tampered),
            &[DEVELOPMENT_KEY],
            ImageError::TableDigest { pin: 0 },
        ),
    ];
    for (region, trusted, error) in cases {
        let library = Library::from_image_trusting(region, trusted, false);
        assert_eq!(library.refused, Some(error));
        assert!(library.motions.is_empty());
        let (mut app, boot, r) = booted(Box::leak(Box::new(library)));
        assert_eq!(boot, [Event::LibraryRefused { error }]);
        for k in 0..(u32::from(ZERO_TICKS) + 40) {
            r.operator(true, true, false, false, (k % 8) as u8);
            let t = app.tick();
            assert_eq!(t.output.valves, [ValveCommand::NEUTRAL; 4]);
            assert!(r.neutral(), "{error:?} tick {k}");
            assert_eq!(app.state(), None);
        }
    }
    // the same image signed with the production key boots on it
    let library = Library::from_image_trusting(
        committed_image(&production),
        Box::leak(Box::new([production_public])),
        false,
    );
    assert_eq!(library.refused, None);
}

#[test]
fn the_blinker_agrees_with_the_pattern_timing() {
    use crane_firmware::led::Blinker;
    for pattern in [
        Pattern::On,
        Pattern::Off,
        Pattern::Blink {
            half_period_ms: 100,
        },
        Pattern::Blink {
            half_period_ms: 500,
        },
    ] {
        for period_us in [1_000u32, 10_000, 30_000] {
            let mut b = Blinker::default();
            b.advance(Pattern::Blink { half_period_ms: 7 }, period_us); // another pattern first
            for k in 0..1000u64 {
                let expected = lit(pattern, k * u64::from(period_us) / 1000);
                assert_eq!(
                    b.advance(pattern, period_us),
                    expected,
                    "{pattern:?} {period_us} {k}"
                );
            }
        }
    }
}

#[test]
fn an_inverted_pin_reads_a_normally_closed_contact() {
    use crane_firmware::io::Inverted;
    let mut stop = Inverted(PinMock::new(&[
        PinTx::get(PinState::High), // contact closed: not pressed
        PinTx::get(PinState::Low),  // pressed, or the wire is broken
    ]));
    assert!(!stop.is_high().unwrap());
    assert!(stop.is_high().unwrap());
    stop.0.done();
}

#[test]
fn a_selection_read_with_a_failed_pin_keeps_the_motion() {
    let (mut app, _, r) = rig(library());
    r.operator(false, false, false, false, 0);
    app.tick();
    assert_eq!(app.selected(), Some(0));
    let mut p = r.panel.get();
    p.select = 1;
    p.pin_error = true;
    r.panel.set(p);
    app.tick();
    assert_eq!(app.events(), [Event::PanelPinFailed]);
    assert_eq!(
        app.selected(),
        Some(0),
        "not switched on an unreliable read"
    );
    p.pin_error = false;
    r.panel.set(p);
    app.tick();
    assert!(matches!(
        app.events(),
        [Event::MotionSelected { index: 1, .. }]
    ));
}

#[test]
fn the_key_on_zeroing_plays_nothing_then_corrects_every_channel() {
    let (mut app, _, r) = rig_at_key_on(library());
    // vented, but channel 2 reads 100 kPa (13 counts) above its zero: within
    // the firmware's 250 kPa
    let mut vented = VENTED_COUNTS;
    vented[2] += 13;
    r.adc.set(Some(vented));
    r.operator(true, true, false, false, 0);
    for k in 0..ZERO_TICKS {
        let report = app.tick();
        // nothing selected or played while zeroing, whatever is pressed
        assert_eq!(report.output, ZEROING_OUTPUT, "tick {k}");
        assert_eq!(report.motion, None);
        assert!(r.neutral());
    }
    assert!(app.events().iter().any(|e| matches!(
        e,
        Event::Zeroed { averages: Some(a) } if a[2] == 423 && a[0] == 410
    )));
    // then the motion is selected and plays from a clean start
    r.adc.set(Some(GOOD_COUNTS));
    r.operator(false, false, false, false, 0);
    app.tick();
    assert_eq!(app.selected(), Some(0));
    assert_eq!(app.state(), Some(State::Idle));
}

#[test]
fn a_transducer_beyond_its_zero_tolerance_refuses_every_start_naming_it() {
    let (mut app, _, r) = rig_at_key_on(library());
    // channel 5 reads 300 kPa at key-on (40 counts): beyond 250 kPa
    let mut vented = VENTED_COUNTS;
    vented[5] += 40;
    r.adc.set(Some(vented));
    for _ in 0..ZERO_TICKS {
        app.tick();
    }
    r.adc.set(Some(GOOD_COUNTS));
    let report = app.tick();
    assert_eq!(report.output.status.state, State::Aborted);
    assert_eq!(
        report.output.status.fault,
        Some(Fault::ZeroOutOfRange {
            channel: 5,
            counts: 450
        })
    );
    // a reset and a start: refused again, with the same fault
    r.operator(true, false, false, true, 0);
    app.tick();
    r.operator(true, false, false, false, 0);
    app.tick();
    r.operator(true, true, false, false, 0);
    let report = app.tick();
    assert_eq!(report.output.status.state, State::Aborted);
    assert!(matches!(
        report.output.status.fault,
        Some(Fault::ZeroOutOfRange { channel: 5, .. })
    ));
    assert!(r.neutral());
}

#[test]
fn an_adc_failure_at_key_on_refuses_every_start() {
    let (mut app, _, r) = rig_at_key_on(library());
    r.adc.set(Some(VENTED_COUNTS));
    app.tick();
    r.adc.set(None);
    app.tick();
    assert!(app
        .events()
        .iter()
        .any(|e| matches!(e, Event::Zeroed { averages: None })));
    r.adc.set(Some(GOOD_COUNTS));
    let report = app.tick();
    assert_eq!(report.output.status.fault, Some(Fault::NotZeroed));
    assert_eq!(report.output.status.state, State::Aborted);
}
