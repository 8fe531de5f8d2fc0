//! The valve-controller firmware for the STM32F4DISCOVERY board
//! (STM32F407VG, Cortex-M4F at 168 MHz), through `stm32f4xx-hal`.
//!
//! Why this board: the STM32F407 has the floating-point Cortex-M4 the
//! firmware targets, three 12-bit ADCs (the pressure front end's
//! resolution), an advanced timer with four PWM channels for the valve
//! amplifiers, an independent watchdog, and 1 MiB of flash for motion
//! libraries; the Discovery board adds an on-board ST-LINK/V2, so
//! `cargo run --release -p crane-firmware-board` flashes it and streams the
//! defmt log through probe-rs with no extra hardware.
//!
//! Wiring (all inputs 3.3 V logic; see `docs/firmware.md`):
//!
//! | signal | pin | notes |
//! | --- | --- | --- |
//! | pressure A0, B0, A1, B1, A2, B2, A3, B3 | PA1, PA2, PA3, PB0, PB1, PC1, PC2, PC4 | ADC1 IN1, 2, 3, 8, 9, 11, 12, 14 (12-bit, 3.3 V reference); the 0.5–4.5 V transducers through a gain-0.66 divider, so 0 Pa reads 410 counts and 25 MPa 3686, as `SensorCalibration::REFERENCE` assumes |
//! | oil temperature transmitter | PC5 | ADC1 IN15, the same 0.66 divider: a 0.5–4.5 V transmitter over −25 … 125 °C in the tank or return line (the cooler's own, or one beside it), as `OilSensorCalibration::REFERENCE` assumes; read only by tables with oil points |
//! | valves 0–3 (slew, inner, outer, telescope) | PE9, PE11, PE13, PE14 | TIM1 CH1–4, 20 kHz PWM, 50 % = neutral, to the amplifiers' ±10 V input filters |
//! | valve power enable | PE7 | high only while running or positioning; the relay driver's pull-down keeps the valves unpowered through reset |
//! | enable / dead-man | PD0 | active high, pull-down: a broken wire is a release |
//! | start | PD1 | active high, pull-down |
//! | stop | PD2 | normally closed to 3.3 V, pull-down: pressed or broken reads as stop |
//! | reset | PD3 | active high, pull-down |
//! | slew reference switch | PD8 | active high (a PNP inductive proximity switch at the motions' start angle, through a 24 V → 3.3 V input stage), pull-down: a broken wire reads "not at the reference", which refuses a start |
//! | telescope reference switch | PD10 | as the slew's: a PNP inductive proximity switch on the outer boom seeing a target strip on the telescope at the motions' start extension (made within the table's window, 0.03 m), pull-down: a broken wire refuses a start |
//! | motion select bit 0, bit 1, bit 2 | PD6, PD7, PD9 | pull-down; index into the library (`crane_firmware::library`) |
//! | status LED | PD12 (green LED) | patterns in `crane_firmware::led`; steady on in commissioning mode |
//! | commissioning kit: slew, inner boom, outer boom, telescope | PA5, PA6, PA7, PC0 | ADC1 IN5, 6, 7, 10 after the pressures; 4–20 mA through 150 Ω shunts, each sampled 16 times a tick and summed (`KIT_FULL_SCALE`); read only in commissioning mode; PE3 (the accelerometer's chip select) is driven high so that it releases PA5–PA7 |
//!
//! Commissioning mode: start (PD1) and reset (PD3) held together at
//! power-up, with a signed commissioning plan in the library region
//! (`crane_firmware::commissioning::enter`), run `Commissioning` instead of
//! `App`; with a library image after the plan (a commissioning-play
//! region, `crane_firmware::play::enter`), run `Play` on the image's table
//! the selection pins name at power-up. With the key but no plan (a
//! production board's library) the board says why and runs the library as
//! usual.
//!
//! Structure: an RTIC 2 application (`app` below). `init` brings the board
//! up with the valves neutral and unpowered and hands the mode (the
//! application or the commissioning session), the timer and the watchdog
//! to the `tick` hardware task as `local` resources; nothing is shared, so
//! there is no lock and no `unsafe` outside the HardFault handler.
//!
//! Timing: TIM2 interrupts at the selected motion's table period (100 Hz for
//! the default library), or the commissioning plan's. Each interrupt feeds
//! the independent watchdog and runs one `App::tick` (or
//! `Commissioning::tick`, whose record goes to the stream). A tick that starts more than half a period late,
//! or that runs longer than its period (measured with the DWT cycle
//! counter), aborts the run with `DeadlineMissed`. If the ticks stop, the
//! watchdog resets the board (4 periods). A panic prints through defmt, then
//! the HardFault handler drives the valves neutral and unpowered and waits
//! for the watchdog.
#![no_std]
#![no_main]

use core::convert::Infallible;

use cortex_m::peripheral::DWT;
use cortex_m_rt::{exception, ExceptionFrame};
use defmt_rtt as _;
use panic_probe as _;
use stm32f4xx_hal::adc::config::{AdcConfig, Clock, Resolution, SampleTime};
use stm32f4xx_hal::adc::Adc;
use stm32f4xx_hal::gpio::{Analog, Input, Output, Pin, PushPull};
use stm32f4xx_hal::pac::{self, ADC1, TIM1, TIM2};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;
use stm32f4xx_hal::timer::{CounterUs, Event, Flag as TimerFlag, PwmChannel};
use stm32f4xx_hal::watchdog::IndependentWatchdog;

use crane_core::commissioning::TrackingPlan;
use crane_core::{Controller, SensorReadings, State, ValveCommand, JOINT_COUNT};
use crane_firmware::commissioning::{self, Commissioning, KitAdc, Phase};
use crane_firmware::deadline::{watchdog_timeout_ms, DeadlineMonitor};
use crane_firmware::io::OperatorPanel;
use crane_firmware::io::{duty_for, Inverted, PinPanel, PwmValves, SensorAdc};
use crane_firmware::library::{region, Library, TRUSTED_KEYS};
use crane_firmware::play::{self, Play};
use crane_firmware::App;

/// System clock [Hz].
const SYSCLK_HZ: u32 = 168_000_000;

/// The pressure input pins, in channel order (A0, B0, A1, B1, …).
type PressurePins = (
    Pin<'A', 1, Analog>,
    Pin<'A', 2, Analog>,
    Pin<'A', 3, Analog>,
    Pin<'B', 0, Analog>,
    Pin<'B', 1, Analog>,
    Pin<'C', 1, Analog>,
    Pin<'C', 2, Analog>,
    Pin<'C', 4, Analog>,
);

/// The eight pressure inputs and the oil temperature transmitter on ADC1,
/// and in commissioning mode the kit's four inputs.
struct BoardAdc {
    adc: Adc<ADC1>,
    pins: PressurePins,
    oil: Pin<'C', 5, Analog>,
    kit: Option<KitPins>,
}

/// 84 + 12 ADC cycles at 21 MHz: 4.6 µs per channel, 41 µs for the nine.
const SAMPLE_TIME: SampleTime = SampleTime::Cycles_84;

impl SensorAdc for BoardAdc {
    type Error = Infallible;
    fn read(&mut self) -> Result<SensorReadings, Infallible> {
        let (a0, b0, a1, b1, a2, b2, a3, b3) = &self.pins;
        let adc = &mut self.adc;
        Ok(SensorReadings {
            counts: [
                adc.convert(a0, SAMPLE_TIME),
                adc.convert(b0, SAMPLE_TIME),
                adc.convert(a1, SAMPLE_TIME),
                adc.convert(b1, SAMPLE_TIME),
                adc.convert(a2, SAMPLE_TIME),
                adc.convert(b2, SAMPLE_TIME),
                adc.convert(a3, SAMPLE_TIME),
                adc.convert(b3, SAMPLE_TIME),
            ],
            oil_counts: adc.convert(&self.oil, SAMPLE_TIME),
        })
    }
}

/// The commissioning kit's inputs: slew PA5 (ADC12_IN5), inner boom PA6
/// (IN6), outer boom PA7 (IN7), telescope PC0 (ADC123_IN10), read on ADC1
/// after the pressures (stm32f4xx-hal 0.23 cannot make an ADC2 driver:
/// its `Adc::new` needs a calibration only ADC1 implements, fixed upstream
/// after 0.23 in stm32-rs/stm32f4xx-hal#859).
type KitPins = (
    Pin<'A', 5, Analog>,
    Pin<'A', 6, Analog>,
    Pin<'A', 7, Analog>,
    Pin<'C', 0, Analog>,
);

/// Conversions summed per kit channel and tick: 16 × 4095 is
/// `crane_core::commissioning::KIT_FULL_SCALE`, and 16 samples bring a
/// 4–20 mA loop's noise down 4× (two more bits).
const KIT_OVERSAMPLING: u16 = 16;

/// 28 + 12 ADC cycles at 21 MHz: 1.9 µs a conversion (a 150 Ω shunt is a
/// stiff source; the STM32F407 datasheet allows 6.8 kΩ at 28 cycles),
/// 122 µs for the kit's 64 conversions a tick.
const KIT_SAMPLE_TIME: SampleTime = SampleTime::Cycles_28;

/// The kit is read only in commissioning mode (its pins are not
/// configured otherwise).
#[derive(Debug)]
struct NoKit;

impl KitAdc for BoardAdc {
    type Error = NoKit;
    fn read(&mut self) -> Result<[u16; JOINT_COUNT], NoKit> {
        let (slew, inner, outer, telescope) = self.kit.as_ref().ok_or(NoKit)?;
        let adc = &mut self.adc;
        let mut sum = [0u16; JOINT_COUNT];
        for _ in 0..KIT_OVERSAMPLING {
            // 16 × 4095 = 65,520: the sums cannot overflow a u16
            sum[0] = sum[0].saturating_add(adc.convert(slew, KIT_SAMPLE_TIME));
            sum[1] = sum[1].saturating_add(adc.convert(inner, KIT_SAMPLE_TIME));
            sum[2] = sum[2].saturating_add(adc.convert(outer, KIT_SAMPLE_TIME));
            sum[3] = sum[3].saturating_add(adc.convert(telescope, KIT_SAMPLE_TIME));
        }
        Ok(sum)
    }
}

type Panel = PinPanel<
    Pin<'D', 0, Input>,
    Pin<'D', 1, Input>,
    Inverted<Pin<'D', 2, Input>>,
    Pin<'D', 3, Input>,
    Pin<'D', 8, Input>,
    Pin<'D', 10, Input>,
    Pin<'D', 6, Input>,
    Pin<'D', 7, Input>,
    Pin<'D', 9, Input>,
>;

type Valves = PwmValves<
    PwmChannel<TIM1, 0>,
    PwmChannel<TIM1, 1>,
    PwmChannel<TIM1, 2>,
    PwmChannel<TIM1, 3>,
    Pin<'E', 7, Output<PushPull>>,
>;

type Led = Pin<'D', 12, Output<PushPull>>;

/// What the board runs: the motion library, or a commissioning session
/// or commissioning plays (entered at power-up only).
#[allow(clippy::large_enum_variant)] // one instance, owned by the tick task
enum Mode {
    /// The motion library's controller.
    Play(App<BoardAdc, Panel, Valves, Led>),
    /// Commissioning mode's tracking session, its LED steady on.
    Commission(Commissioning<'static, BoardAdc, Panel, Valves>),
    /// Commissioning plays of a provisional table, its LED steady on, and
    /// the last state logged.
    CommissionPlays(Play<'static, BoardAdc, Panel, Valves>, State),
}

impl Mode {
    /// The tick period the timer must run at [µs].
    fn period_us(&self) -> u32 {
        match self {
            Mode::Play(app) => app.period_us(),
            Mode::Commission(session) => session.period_us(),
            Mode::CommissionPlays(plays, _) => plays.period_us(),
        }
    }
}

/// What the region and the commissioning key say the board runs.
#[allow(clippy::large_enum_variant)] // one instance, moved into the mode
enum Entry {
    /// The motion library.
    Library,
    /// A tracking session of the plan (the region holds the plan alone).
    Track(TrackingPlan<'static>),
    /// Plays of the table the selection pins name, of the image after the
    /// plan.
    Plays(TrackingPlan<'static>, Controller<'static>),
}

/// The mode the region asks for, if the commissioning key was held at
/// power-up (`key_held`) with the selection pins at `select`: plays with
/// a library image after the plan, a tracking session with the plan alone,
/// and otherwise (no plan, or one refused) the library, saying why.
fn entry(key_held: bool, select: u8) -> Entry {
    use crane_core::image::ImageError;
    if !key_held {
        return Entry::Library;
    }
    let refused = match play::enter(region(), TRUSTED_KEYS, true, select) {
        Ok((plan, controller)) => return Entry::Plays(plan, controller),
        Err(play::EntryError::Image(ImageError::Missing)) => {
            match commissioning::enter(region(), TRUSTED_KEYS, true) {
                Ok(plan) => return Entry::Track(plan),
                Err(e) => play::EntryError::Plan(e),
            }
        }
        Err(e) => e,
    };
    defmt::warn!(
        "commissioning key held at power-up, but no commissioning: {}; running the library",
        refused
    );
    Entry::Library
}

/// ADC1's configuration: PCLK2 84 MHz / 4 = 21 MHz (the STM32F407's ADC
/// maximum is 36 MHz; the HAL default, /2, would exceed it); 12-bit as the
/// sensor calibrations and `KIT_FULL_SCALE` expect.
fn adc_config() -> AdcConfig {
    AdcConfig::default()
        .clock(Clock::Pclk2_div_4)
        .resolution(Resolution::Twelve)
}

/// The library image in its own flash region, checked (its directory's
/// signature and every table's SHA-256: an erased or refused image leaves
/// no motion, and the app reports why), and what it holds, logged.
fn play_library() -> Library {
    let library = Library::from_image(region());
    defmt::info!(
        "crane valve controller: {=usize} motions in the library image",
        library.motions.len()
    );
    for (i, m) in library.motions.iter().enumerate() {
        defmt::info!(
            "  motion {=usize}: {=str}, period {=u32} us, {=usize} bytes",
            i,
            m.name,
            m.period_us,
            m.bytes.len()
        );
    }
    if library.development_key {
        defmt::warn!(
            "this firmware trusts the DEVELOPMENT signing key (anyone can sign with it): not for a production crane; build with CRANE_PRODUCTION_PUBLIC_KEY (keys/README.md)"
        );
    } else {
        defmt::info!("tables must be signed with the production key");
    }
    library
}

/// The operator panel and the status LED on port D, and whether the
/// commissioning key (start and reset held together) was held at power-up.
fn operator_panel(gpiod: stm32f4xx_hal::gpio::gpiod::Parts) -> (Panel, Led, bool) {
    let start = gpiod.pd1.into_pull_down_input();
    let reset = gpiod.pd3.into_pull_down_input();
    // the commissioning key, read once at power-up; 1 ms lets the
    // internal pull-downs (40 kΩ typical) settle a cable's capacitance
    cortex_m::asm::delay(SYSCLK_HZ / 1000);
    let key_held = start.is_high() && reset.is_high();
    let panel = PinPanel {
        enable: gpiod.pd0.into_pull_down_input(),
        start,
        stop: Inverted(gpiod.pd2.into_pull_down_input()),
        reset,
        slew_reference: gpiod.pd8.into_pull_down_input(),
        telescope_reference: gpiod.pd10.into_pull_down_input(),
        select0: gpiod.pd6.into_pull_down_input(),
        select1: gpiod.pd7.into_pull_down_input(),
        select2: gpiod.pd9.into_pull_down_input(),
    };
    (panel, gpiod.pd12.into_push_pull_output(), key_held)
}

/// The mode `entered` asks for, on the board's peripherals, and the longest
/// tick period it may run at [µs] (the watchdog's): a tracking session, the
/// plays of the table the selection pins named (`select`), or the library
/// after its boot check.
fn start_mode(
    entered: Entry,
    select: u8,
    (adc, panel, valves, led): (BoardAdc, Panel, Valves, Led),
) -> (Mode, u32) {
    match entered {
        Entry::Track(plan) => {
            defmt::info!(
                "commissioning mode: plan of {=u32} rows at {=u32} us, fingerprint {=[u8]:02x}",
                plan.rows(),
                plan.period_us(),
                plan.fingerprint()
            );
            let session = Commissioning::new(plan, adc, panel, valves);
            let period_us = session.period_us();
            (Mode::Commission(session), period_us)
        }
        Entry::Plays(plan, controller) => {
            defmt::info!(
                "commissioning plays: table {=u8} ({=str}) at {=u32} us, fingerprint {=[u8]:02x}",
                select,
                controller.table().name(),
                controller.period_us(),
                plan.fingerprint()
            );
            let plays = Play::new(plan, controller, adc, panel, valves);
            let period_us = plays.period_us();
            (Mode::CommissionPlays(plays, State::Idle), period_us)
        }
        Entry::Library => {
            let library = play_library();
            // the boot check: every table's signature, CRC and limits
            // (about 0.35 s at 168 MHz for the library, before the
            // watchdog starts)
            let app = App::new(&library, adc, panel, valves, led);
            for e in app.events() {
                crane_firmware::log::event(e);
            }
            (Mode::Play(app), library.longest_period_us())
        }
    }
}

/// Debug builds: keep the debug port clocked while `idle` sleeps in `wfi`,
/// or probe-rs loses the target (RM0090 §38.16.1, DBGMCU_CR); release
/// builds leave it alone.
fn debug_port_in_sleep(dbgmcu: &pac::DBGMCU) {
    #[cfg(debug_assertions)]
    dbgmcu.cr().modify(|_, w| {
        w.dbg_sleep().set_bit();
        w.dbg_stop().set_bit();
        w.dbg_standby().set_bit()
    });
    #[cfg(not(debug_assertions))]
    let _ = dbgmcu;
}

/// TIM2 counting at `period_us`, its update interrupt (the tick) enabled.
fn tick_timer(tim2: TIM2, rcc: &mut stm32f4xx_hal::rcc::Rcc, period_us: u32) -> CounterUs<TIM2> {
    let mut timer = tim2.counter_us(rcc);
    if timer.start(period_us.micros()).is_err() {
        defmt::panic!("cannot run the tick timer at {=u32} us", period_us);
    }
    timer.listen(Event::Update);
    timer
}

/// CPU cycles of `us` microseconds.
fn cycles(us: u32) -> u32 {
    us.saturating_mul(SYSCLK_HZ / 1_000_000)
}

/// The RTIC application: `init` brings the board up with the valves neutral
/// and unpowered, the `tick` hardware task (TIM2) runs the controller, and
/// `idle` sleeps between ticks. RTIC unmasks TIM2 after `init` returns.
#[rtic::app(device = stm32f4xx_hal::pac, peripherals = true)]
mod app {
    use super::*;

    /// No resource is shared between tasks: the tick owns everything.
    #[shared]
    struct Shared {}

    /// Everything the tick task owns.
    #[local]
    struct Local {
        mode: Mode,
        last_phase: Phase,
        timer: CounterUs<TIM2>,
        watchdog: IndependentWatchdog,
        period_us: u32,
        deadline: DeadlineMonitor,
    }

    #[init]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        debug_port_in_sleep(&dp.DBGMCU);
        let mut cp = cx.core;
        // 8 MHz crystal; 168 MHz core, APB1 42 MHz, APB2 84 MHz (timer clocks 84 and
        // 168 MHz): TIM1 at 20 kHz counts to 8400
        let mut rcc = dp.RCC.freeze(
            Config::hse(8.MHz())
                .sysclk(SYSCLK_HZ.Hz())
                .pclk1(42.MHz())
                .pclk2(84.MHz()),
        );
        cp.DCB.enable_trace();
        cp.DWT.enable_cycle_counter();

        let gpioa = dp.GPIOA.split(&mut rcc);
        let gpiob = dp.GPIOB.split(&mut rcc);
        let gpioc = dp.GPIOC.split(&mut rcc);
        let gpiod = dp.GPIOD.split(&mut rcc);
        let gpioe = dp.GPIOE.split(&mut rcc);

        // valves first: neutral duty, power off
        let power = gpioe
            .pe7
            .into_push_pull_output_in_state(stm32f4xx_hal::gpio::PinState::Low);
        let (_pwm, (c0, c1, c2, c3)) = dp.TIM1.pwm_hz(20.kHz(), &mut rcc);
        let mut c0 = c0.with(gpioe.pe9);
        let mut c1 = c1.with(gpioe.pe11);
        let mut c2 = c2.with(gpioe.pe13);
        let mut c3 = c3.with(gpioe.pe14);
        // the outputs start at 0 % duty for the few instructions until new()
        // writes neutral, with the valve power still off
        c0.enable();
        c1.enable();
        c2.enable();
        c3.enable();
        let Ok(valves) = PwmValves::new(c0, c1, c2, c3, power) else {
            defmt::panic!("valve outputs");
        };

        let mut adc = BoardAdc {
            adc: Adc::new(dp.ADC1, true, adc_config(), &mut rcc),
            pins: (
                gpioa.pa1.into_analog(),
                gpioa.pa2.into_analog(),
                gpioa.pa3.into_analog(),
                gpiob.pb0.into_analog(),
                gpiob.pb1.into_analog(),
                gpioc.pc1.into_analog(),
                gpioc.pc2.into_analog(),
                gpioc.pc4.into_analog(),
            ),
            oil: gpioc.pc5.into_analog(),
            kit: None,
        };
        let (mut panel, mut led, key_held) = operator_panel(gpiod);

        // the selection pins, read once at power-up: the table a
        // commissioning play plays
        let select = panel.read().select;
        let entered = entry(key_held, select);
        if !matches!(entered, Entry::Library) {
            // the accelerometer's chip select high: it releases PA5–PA7
            let _accelerometer_cs = gpioe
                .pe3
                .into_push_pull_output_in_state(stm32f4xx_hal::gpio::PinState::High);
            adc.kit = Some((
                gpioa.pa5.into_analog(),
                gpioa.pa6.into_analog(),
                gpioa.pa7.into_analog(),
                gpioc.pc0.into_analog(),
            ));
            led.set_high();
        }
        let (mode, longest_period_us) = start_mode(entered, select, (adc, panel, valves, led));

        // the watchdog: 4 of the longest tick periods (at least 40 ms)
        let mut watchdog = IndependentWatchdog::new(dp.IWDG);
        let timeout_ms = watchdog_timeout_ms(longest_period_us);
        watchdog.start(timeout_ms.millis());

        let period_us = mode.period_us();
        let timer = tick_timer(dp.TIM2, &mut rcc, period_us);
        (
            Shared {},
            Local {
                mode,
                last_phase: Phase::Zeroing,
                timer,
                watchdog,
                period_us,
                deadline: DeadlineMonitor::new(cycles(period_us)),
            },
        )
    }

    /// Sleep until the next interrupt.
    #[idle]
    fn idle(_: idle::Context) -> ! {
        loop {
            cortex_m::asm::wfi();
        }
    }

    /// One tick per TIM2 update: the mode's tick, then the watchdog.
    #[task(binds = TIM2, local = [mode, last_phase, timer, watchdog, period_us, deadline])]
    fn tick(cx: tick::Context) {
        let tick::LocalResources {
            mode,
            last_phase,
            timer,
            watchdog,
            period_us,
            deadline,
            ..
        } = cx.local;
        // clear the update flag (the interrupt fired, so it was set)
        timer.clear_flags(TimerFlag::Update);
        match mode {
            Mode::Play(app) => play_tick(app, timer, period_us, deadline),
            Mode::Commission(session) => commission_tick(session, last_phase, deadline),
            Mode::CommissionPlays(plays, last_state) => plays_tick(plays, last_state, deadline),
        }
        watchdog.feed();
    }
}

/// One controller tick: deadline check, `App::tick`, the events to the
/// log, and the period of a newly selected motion.
fn play_tick(
    app: &mut App<BoardAdc, Panel, Valves, Led>,
    timer: &mut CounterUs<TIM2>,
    period_us: &mut u32,
    deadline: &mut DeadlineMonitor,
) {
    let start = DWT::cycle_count();
    let selected = if deadline.tick_started(start) {
        app.deadline_missed();
        false
    } else {
        app.tick().selected
    };
    for e in app.events() {
        crane_firmware::log::event(e);
    }
    if selected {
        // a selection checks a whole table, idle with valves neutral:
        // not judged against the period (the watchdog bounds it), and
        // the next tick is not late for it
        deadline.set_period(deadline.period_cycles());
    } else if deadline.tick_overran(start, DWT::cycle_count()) {
        // this tick overran its period: abort now, not one tick later
        app.deadline_missed();
        for e in app.events() {
            crane_firmware::log::event(e);
        }
    }
    let wanted = app.period_us();
    if wanted != *period_us {
        // a motion with another table period was selected
        if timer.start(wanted.micros()).is_ok() {
            *period_us = wanted;
            deadline.set_period(cycles(wanted));
        } else {
            defmt::error!("cannot run the tick timer at {=u32} us", wanted);
        }
    }
}

/// One commissioning tick: deadline check, `Commissioning::tick`, its
/// record to the stream (`crane_firmware::log::record`: the host's
/// `crane-sim recording import` reads it) and a phase change to the log.
/// The stream is written inside the tick: a probe that blocks the RTT
/// channel when its buffer is full makes the tick overrun, which stops the
/// session rather than dropping records.
fn commission_tick(
    session: &mut Commissioning<'static, BoardAdc, Panel, Valves>,
    last_phase: &mut Phase,
    deadline: &mut DeadlineMonitor,
) {
    let start = DWT::cycle_count();
    let (row, mut phase) = if deadline.tick_started(start) {
        (None, session.deadline_missed())
    } else {
        let record = session.tick();
        crane_firmware::log::record(&record);
        (Some(record.row), record.phase)
    };
    if deadline.tick_overran(start, DWT::cycle_count()) {
        phase = session.deadline_missed();
    }
    if phase.code() != last_phase.code() {
        match row {
            Some(row) => defmt::info!("commissioning: row {=u32}: {}", row, phase),
            None => defmt::info!("commissioning: {}", phase),
        }
        *last_phase = phase;
    }
}

/// One commissioning play tick: deadline check, `Play::tick`, its record to
/// the stream (`crane_firmware::log::play_record`: the host's `crane-sim
/// recording import-plays` reads it) and a state change to the log; the
/// stream is written inside the tick, as a tracking session's is.
fn plays_tick(
    plays: &mut Play<'static, BoardAdc, Panel, Valves>,
    last_state: &mut State,
    deadline: &mut DeadlineMonitor,
) {
    let start = DWT::cycle_count();
    let mut output = if deadline.tick_started(start) {
        plays.deadline_missed()
    } else {
        let record = plays.tick();
        crane_firmware::log::play_record(&record);
        record.output
    };
    if deadline.tick_overran(start, DWT::cycle_count()) {
        output = plays.deadline_missed();
    }
    let state = output.status.state;
    if state != *last_state {
        match output.status.fault {
            Some(fault) => defmt::warn!("commissioning play: {} ({})", state, fault),
            None => defmt::info!("commissioning play: {}", state),
        }
        *last_state = state;
    }
}

/// After a panic (panic-probe prints it, then `udf`) or a fault: valves
/// neutral and unpowered by direct register writes (the HAL objects may be
/// borrowed by the interrupted code), then wait for the watchdog reset.
#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    // SAFETY: single core, interrupts are not re-enabled; these writes only
    // touch the valve-power pin (PE7 reset via BSRR) and the TIM1 compare
    // registers, which nothing else writes once we are here.
    unsafe {
        let gpioe = &*pac::GPIOE::ptr();
        gpioe.bsrr().write(|w| w.br7().set_bit());
        let tim1 = &*pac::TIM1::ptr();
        // the max duty is ARR + 1; neutral as the application computes it
        let max = u16::try_from(tim1.arr().read().bits().saturating_add(1)).unwrap_or(u16::MAX);
        let neutral = u32::from(duty_for(ValveCommand::NEUTRAL, max));
        for ch in 0..4 {
            tim1.ccr(ch).write(|w| w.bits(neutral));
        }
    }
    loop {
        cortex_m::asm::nop();
    }
}
