//! The valve-controller application on QEMU's mps2-an386 Cortex-M4, for CI.
//!
//! Run by `firmware/scripts/qemu-tests.sh`:
//!
//! ```text
//! qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -icount shift=0 \
//!   -semihosting-config enable=on,target=native,arg=crane-firmware-qemu,arg=IN,arg=OUT \
//!   -kernel crane-firmware-qemu | defmt-print -e crane-firmware-qemu
//! ```
//!
//! It reads the golden vector IN (`crane_core::vector`: header, then one
//! input record per tick) over semihosting, sets the selection pins to the
//! vector's motion, and runs the same `crane_firmware::App` as the board,
//! tick by tick, with the ADC, panel pins, PWM channels and LED backed by the
//! vector (`vector_io`). After each tick it checks that the PWM duties and
//! the valve-power line are what the controller's output implies, and
//! writes the output record to OUT. The host compares OUT with the host's
//! outputs bit for bit.
//!
//! With `-icount shift=0` QEMU's virtual clock advances one nanosecond per
//! instruction, so SysTick counts instructions; it is calibrated here
//! against a block of 20,000 `nop`s, and the per-tick cost of `App::tick`
//! (panel, ADC, `Controller::step`, valves, LED) is logged in instructions.
//! The stack high-water mark (cortex-m-rt's `paint-stack`) is logged too.
//!
//! With the arguments `commissioning IN OUT` it runs commissioning mode's
//! tracking session on a commissioning vector instead, and with
//! `commissioning-plays IN OUT` a batch of commissioning plays (`plays`).
//! The defmt frames are buffered in RAM and written in 16 KiB blocks
//! (`logger`).
//!
//! Exit code 0 when every tick ran and matched its duties; 1 with a defmt
//! error line otherwise; 101 on a panic.
#![no_std]
#![no_main]

mod logger;
mod plays;
mod vector_io;

use core::cell::Cell;
use core::ffi::CStr;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::{entry, exception, ExceptionFrame};
// the critical section for the defmt logger
use cortex_m as _;
use semihosting::experimental::env;
use semihosting::fs::File;
use semihosting::io::{Read, Write};

use crane_core::signature::{SignatureError, SignedTableError};
use crane_core::vector::{
    self, VectorHeader, COMMISSIONING_INPUT_LEN, HEADER_LEN, INPUT_LEN, OUTPUT_LEN,
};
use crane_core::zeroing::{KeyOnZero, ZERO_TICKS};
use crane_core::ZEROING_OUTPUT;
use crane_core::{Controller, State};
use crane_firmware::app::Event;
use crane_firmware::commissioning::{Commissioning, Phase, Separate};
use crane_firmware::io::{duty_for, PinPanel, PwmValves};
use crane_firmware::library::{region, TRUSTED_KEYS};
use crane_firmware::{App, Library, Motion};
use vector_io::{
    RecordedPin, RecordedPwm, VectorAdc, VectorInputs, VectorKit, VectorPin, MAX_DUTY, SELECT_SHIFT,
};

/// Why the run failed.
#[derive(defmt::Format)]
enum Failure {
    /// Usage: crane-firmware-qemu IN OUT.
    Usage,
    /// A path argument is too long or not UTF-8.
    BadPath,
    /// Semihosting I/O failed.
    Io(IoKind),
    /// The vector is malformed.
    Vector(crane_core::vector::VectorError),
    /// The vector's motion is not in the library image.
    UnknownMotion,
    /// The application's tick period differs from the vector's.
    PeriodMismatch { app_us: u32, vector_us: u32 },
    /// A PWM duty or the valve-power line does not match the output.
    OutputMismatch { tick: u32, valve: u8 },
    /// The application's controller output differs from a bare
    /// `Controller::step` on the same inputs.
    StepMismatch { tick: u32 },
    /// The image's table failed its check (the boot check said why).
    Table(crane_core::signature::SignedTableError),
    /// The controller could not be configured.
    Config(crane_core::ConfigError),
    /// The valve outputs could not be initialized.
    Valves,
    /// The boot check accepted a table changed after signing, or left the
    /// valves powered.
    FlippedCheck,
    /// With the library image refused, a tick powered the valves or moved
    /// them off neutral, or the boot did not report the refusal.
    RefusedLibraryPlayed { tick: u32 },
    /// Commissioning mode was not entered.
    Commissioning(crane_firmware::commissioning::EntryError),
    /// The commissioning vector's period is not the plan's (or a play
    /// vector's the table's).
    CommissioningPeriod { plan_us: u32, vector_us: u32 },
    /// The play mode was not entered.
    Play(crane_firmware::play::EntryError),
}

/// A semihosting I/O error kind, logged as its Debug text.
struct IoKind(semihosting::io::ErrorKind);

impl defmt::Format for IoKind {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "{}", defmt::Debug2Format(&self.0));
    }
}

impl From<semihosting::io::Error> for Failure {
    fn from(e: semihosting::io::Error) -> Failure {
        Failure::Io(IoKind(e.kind()))
    }
}

impl From<crane_core::vector::VectorError> for Failure {
    fn from(e: crane_core::vector::VectorError) -> Failure {
        Failure::Vector(e)
    }
}

/// `arg` as a NUL-terminated path in `buf`.
fn c_path<'b>(arg: &str, buf: &'b mut [u8; 256]) -> Result<&'b CStr, Failure> {
    let bytes = arg.as_bytes();
    let dst = buf.get_mut(..bytes.len()).ok_or(Failure::BadPath)?;
    dst.copy_from_slice(bytes);
    *buf.get_mut(bytes.len()).ok_or(Failure::BadPath)? = 0;
    CStr::from_bytes_until_nul(buf).map_err(|_| Failure::BadPath)
}

/// SysTick wraps (each 2^24 counts) since the clock started, counted by
/// the SysTick exception so that costs above 16.7 M instructions (a
/// selection's signature check) are measured too.
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// SysTick's reload: the whole 24-bit range.
const RELOAD: u32 = 0x00FF_FFFF;

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// SysTick counts since the clock started (wraps included).
fn now() -> u64 {
    loop {
        let wraps = WRAPS.load(Ordering::Relaxed);
        let current = SYST::get_current();
        // a wrap between the two reads: read again
        if WRAPS.load(Ordering::Relaxed) == wraps {
            return u64::from(wraps) * u64::from(RELOAD + 1) + u64::from(RELOAD - current);
        }
    }
}

/// SysTick counts elapsed since `start` (a [`now`] reading).
fn elapsed(start: u64) -> u64 {
    now().saturating_sub(start)
}

/// SysTick counts of exactly 20,000 `nop`s (plus the two counter reads).
fn calibrate() -> u64 {
    let t0 = now();
    // SAFETY: `nop`s touch no register or memory.
    unsafe {
        core::arch::asm!(
            ".rept 20000",
            "nop",
            ".endr",
            options(nomem, nostack, preserves_flags)
        );
    }
    elapsed(t0)
}

/// Starts SysTick over its whole range on the core clock (its wraps
/// counted by the exception) and returns [`calibrate`]'s counts per
/// 20,000 instructions.
fn start_clock() -> u64 {
    if let Some(mut s) = cortex_m::Peripherals::take().map(|p| p.SYST) {
        s.set_clock_source(SystClkSource::Core);
        s.set_reload(RELOAD);
        s.clear_current();
        s.enable_interrupt();
        s.enable_counter();
        // the cleared counter reads 0 until its first reload
        while SYST::get_current() == 0 {}
    }
    calibrate()
}

/// Instructions of `counts` SysTick counts, given `calib` counts per
/// 20,000 instructions.
fn instructions(counts: u64, calib: u64) -> u64 {
    (counts * 20_000).checked_div(calib).unwrap_or(0)
}

/// Per-tick cost statistics [SysTick counts].
#[derive(Default)]
struct Cost {
    ticks: u32,
    total: u64,
    max: u64,
    /// The table sample of the tick that cost `max` (`add_at`'s; 0 else).
    max_at: u32,
}

impl Cost {
    fn add(&mut self, counts: u64) {
        self.add_at(counts, 0);
    }
    /// [`Cost::add`] of a tick at table sample `sample`.
    fn add_at(&mut self, counts: u64, sample: u32) {
        self.ticks += 1;
        self.total += counts;
        if counts > self.max {
            self.max = counts;
            self.max_at = sample;
        }
    }
    fn mean(&self) -> u64 {
        self.total.checked_div(u64::from(self.ticks)).unwrap_or(0)
    }
}

/// The vector's input file and the output file, named by the first two
/// semihosting arguments.
fn vector_files() -> Result<(File, File), Failure> {
    let args = env::args::<512>()?;
    let mut it = (&args).into_iter();
    let _program = it.next();
    let (Some(Ok(input_arg)), Some(Ok(output_arg))) = (it.next(), it.next()) else {
        return Err(Failure::Usage);
    };
    let (mut in_buf, mut out_buf) = ([0u8; 256], [0u8; 256]);
    let input = File::open(c_path(input_arg, &mut in_buf)?)?;
    let output = File::create(c_path(output_arg, &mut out_buf)?)?;
    Ok((input, output))
}

/// Times the library image's check (directory signature, every table's
/// SHA-256) again, on the clock: main's ran before it.
fn log_image_cost(library: &Library, calib: u64) {
    let t0 = now();
    let image_ok = crane_core::image::LibraryImage::parse_verified(region(), library.trusted_keys)
        .map(|i| i.byte_len());
    defmt::info!(
        "image cost: {=u64} instructions for the library image's check ({=usize} bytes, verified: {=bool})",
        instructions(elapsed(t0), calib),
        image_ok.unwrap_or(0),
        image_ok.is_ok()
    );
}

/// Times the signature check alone, of the table at `index`.
fn log_signature_cost(library: &Library, index: u8, calib: u64) {
    if let Some(m) = library.motions.get(usize::from(index)) {
        let t0 = now();
        let verified = crane_core::signature::verify(m.bytes, library.trusted_keys).is_ok();
        defmt::info!(
            "signature cost: {=u64} instructions for {=usize} bytes (verified: {=bool})",
            instructions(elapsed(t0), calib),
            m.bytes.len(),
            verified
        );
    }
}

/// The PWM duties and the power enable set on `tick` are what `commands`
/// and `powered` ask: each valve's duty, the power line.
fn check_valve_outputs(
    tick: u32,
    duties: &[Cell<u16>; 4],
    power: &Cell<bool>,
    (commands, powered): (&[crane_core::ValveCommand; 4], bool),
) -> Result<(), Failure> {
    for ((valve, duty), command) in (0u8..).zip(duties).zip(commands) {
        if duty.get() != duty_for(*command, MAX_DUTY) {
            return Err(Failure::OutputMismatch { tick, valve });
        }
    }
    if power.get() != powered {
        return Err(Failure::OutputMismatch { tick, valve: 4 });
    }
    Ok(())
}

/// The valve commands of `output` and whether they are powered (while
/// running or positioning), for [`check_valve_outputs`].
fn commanded(output: &crane_core::StepOutput) -> (&[crane_core::ValveCommand; 4], bool) {
    (&output.valves, output.status.state.opens_valves())
}

/// The cost lines the QEMU tests read: `Controller::step` alone, and
/// `App::tick` over the running ticks and over all of them.
fn log_tick_costs(step_cost: &Cost, running: &Cost, all: &Cost, calib: u64) {
    defmt::info!(
        "step cost: Controller::step {=u64} instructions mean, {=u64} max over {=u32} ticks",
        instructions(step_cost.mean(), calib),
        instructions(step_cost.max, calib),
        step_cost.ticks
    );
    defmt::info!(
        "tick cost: App::tick {=u64} instructions mean, {=u64} max over {=u32} running ticks; {=u64} mean, {=u64} max over all {=u32} ticks (SysTick calibration: {=u64} counts per 20000 nops); the running maximum at sample {=u32}",
        instructions(running.mean(), calib),
        instructions(running.max, calib),
        running.ticks,
        instructions(all.mean(), calib),
        instructions(all.max, calib),
        all.ticks,
        calib,
        running.max_at
    );
}

/// A bare controller fed the vector's inputs beside the application, its
/// `step` timed.
struct Bare<'a> {
    controller: Controller<'a>,
    zero: KeyOnZero,
    cost: Cost,
}

impl<'a> Bare<'a> {
    /// A bare controller of the library's motion `index`, not yet zeroed
    /// (inlined: built in the caller's frame, not moved into it).
    #[inline(always)]
    fn of(library: &'a Library, index: u8) -> Result<Bare<'a>, Failure> {
        let motion = library
            .motions
            .get(usize::from(index))
            .ok_or(Failure::UnknownMotion)?;
        let table = motion.table().map_err(Failure::Table)?;
        Ok(Bare {
            controller: Controller::new(table, motion.period_us).map_err(Failure::Config)?,
            zero: KeyOnZero::default(),
            cost: Cost::default(),
        })
    }

    /// Tick `tick`: the board's key-on zeroing for the first `ZERO_TICKS`
    /// records (they feed it and play nothing), then the controller with
    /// that zero, as the application's.
    fn step(
        &mut self,
        tick: u32,
        readings: &crane_core::SensorReadings,
        op: crane_core::OperatorInputs,
    ) -> crane_core::StepOutput {
        if tick < u32::from(ZERO_TICKS) {
            self.zero.feed(Some(readings));
            return ZEROING_OUTPUT;
        }
        if tick == u32::from(ZERO_TICKS) {
            let _ = self.controller.set_zero(&self.zero);
        }
        let t0 = now();
        let out = self.controller.step(readings, op);
        self.cost.add(elapsed(t0));
        out
    }
}

/// The golden vector's header from `input`, and the library index of its
/// motion.
fn vector_motion(input: &mut File, library: &Library) -> Result<(VectorHeader, u8), Failure> {
    let mut header_bytes = [0u8; HEADER_LEN];
    input.read_exact(&mut header_bytes)?;
    let header = VectorHeader::decode(&header_bytes)?;
    let name = header.name()?;
    let index = library
        .motions
        .iter()
        .position(|m| m.name == name)
        .and_then(|i| u8::try_from(i).ok())
        .ok_or(Failure::UnknownMotion)?;
    defmt::info!(
        "golden vector: motion {=str} (library index {=u8}), {=u32} ticks",
        name,
        index,
        header.ticks
    );
    Ok((header, index))
}

#[inline(never)] // its own frame, not merged with the boot check's
fn run(library: &Library) -> Result<(), Failure> {
    let (mut input, mut output) = vector_files()?;
    let (header, index) = vector_motion(&mut input, library)?;

    let inputs = VectorInputs::default();
    let select_bits = u16::from(index) << SELECT_SHIFT;
    inputs.bits.set(select_bits);
    let duties = [Cell::new(0u16), Cell::new(0), Cell::new(0), Cell::new(0)];
    let (power, led) = (Cell::new(true), Cell::new(false));
    let panel = vector_panel(&inputs);
    let valves = recorded_valves(&duties, &power)?;
    let calib = start_clock();

    log_image_cost(library, calib);
    // the boot check: every table's signature, CRC and values
    let t0 = now();
    let mut app = App::new(
        library,
        VectorAdc(&inputs),
        panel,
        valves,
        RecordedPin(&led),
    );
    let boot = elapsed(t0);
    let library_bytes: usize = library.motions.iter().map(|m| m.bytes.len()).sum();
    defmt::info!(
        "boot cost: App::new {=u64} instructions for {=usize} tables, {=usize} bytes",
        instructions(boot, calib),
        library.motions.len(),
        library_bytes
    );
    for e in app.events() {
        crane_firmware::log::event(e);
    }
    log_signature_cost(library, index, calib);
    let (mut all, mut running) = (Cost::default(), Cost::default());

    // A bare controller on the same inputs: its `step` alone is timed, and
    // its output must equal the application's.
    let mut bare = Bare::of(library, index)?;

    let mut record = [0u8; INPUT_LEN];
    for tick in 0..header.ticks {
        input.read_exact(&mut record)?;
        let (readings, op) = vector::decode_input(&record)?;
        inputs.readings.set(readings);
        inputs
            .bits
            .set(select_bits | u16::from(vector::operator_bits(op)));

        let bare_output = bare.step(tick, &readings, op);

        let t0 = now();
        let report = app.tick();
        let cost = elapsed(t0);
        if report.output != bare_output {
            return Err(Failure::StepMismatch { tick });
        }

        all.add(cost);
        if report.output.status.state == State::Running {
            running.add_at(cost, report.output.status.sample);
        }
        for e in app.events() {
            crane_firmware::log::event(e);
        }
        if tick == 0 && app.period_us() != header.period_us {
            return Err(Failure::PeriodMismatch {
                app_us: app.period_us(),
                vector_us: header.period_us,
            });
        }
        check_valve_outputs(tick, &duties, &power, commanded(&report.output))?;
        let out: [u8; OUTPUT_LEN] = vector::encode_output(&report.output);
        output.write_all(&out)?;
    }
    defmt::info!("golden vector: {=u32} ticks written", header.ticks);
    log_tick_costs(&bare.cost, &running, &all, calib);
    Ok(())
}

/// The operator panel read from the vector's pin bits.
#[allow(clippy::type_complexity)]
fn vector_panel(
    inputs: &VectorInputs,
) -> PinPanel<
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
    VectorPin<'_>,
> {
    let pin = |bit| VectorPin { inputs, bit };
    PinPanel {
        enable: pin(0),
        start: pin(1),
        stop: pin(2),
        reset: pin(3),
        slew_reference: pin(4),
        telescope_reference: pin(5),
        select0: pin(SELECT_SHIFT),
        select1: pin(SELECT_SHIFT + 1),
        select2: pin(SELECT_SHIFT + 2),
    }
}

/// Valve outputs whose duties and power line are recorded in the cells.
#[allow(clippy::type_complexity)]
fn recorded_valves<'a>(
    duties: &'a [Cell<u16>; 4],
    power: &'a Cell<bool>,
) -> Result<
    PwmValves<RecordedPwm<'a>, RecordedPwm<'a>, RecordedPwm<'a>, RecordedPwm<'a>, RecordedPin<'a>>,
    Failure,
> {
    let [d0, d1, d2, d3] = duties;
    PwmValves::new(
        RecordedPwm(d0),
        RecordedPwm(d1),
        RecordedPwm(d2),
        RecordedPwm(d3),
        RecordedPin(power),
    )
    .map_err(|_| Failure::Valves)
}

/// Room for the largest table the library's build accepts, its signature
/// trailer included [bytes].
const FLIPPED_LEN: usize = 224 * 1024 + crane_core::signature::TRAILER_LEN;

/// The copy of a table that [`flipped_table_boot_check`] corrupts.
static mut FLIPPED: [u8; FLIPPED_LEN] = [0; FLIPPED_LEN];

/// Boots a second application on a library of one table, `motion`'s with
/// one byte of its valve commands flipped after signing (a flash bit flip,
/// or a table changed after the bake), and requires the boot check to
/// refuse it for its signature, the valves neutral and unpowered; logs the
/// refusal for `qemu-tests.sh`.
#[inline(never)] // its own frame, popped before run()'s
fn flipped_table_boot_check(library: &Library, motion: &Motion) -> Result<(), Failure> {
    // SAFETY: the only reference to FLIPPED ever made: run() calls this
    // once, on the one core, and no interrupt handler touches it.
    let buf: &'static mut [u8; FLIPPED_LEN] = unsafe { &mut *core::ptr::addr_of_mut!(FLIPPED) };
    let copy = buf
        .get_mut(..motion.bytes.len())
        .ok_or(Failure::FlippedCheck)?;
    copy.copy_from_slice(motion.bytes);
    *copy.get_mut(1000).ok_or(Failure::FlippedCheck)? ^= 0x10;
    let bytes: &'static [u8] = copy;
    let library = Library::of(
        &[Motion { bytes, ..*motion }],
        library.trusted_keys,
        library.development_key,
    );
    let inputs = VectorInputs::default();
    let duties = [Cell::new(0u16), Cell::new(0), Cell::new(0), Cell::new(0)];
    let (power, led) = (Cell::new(true), Cell::new(false));
    let app = App::new(
        &library,
        VectorAdc(&inputs),
        vector_panel(&inputs),
        recorded_valves(&duties, &power)?,
        RecordedPin(&led),
    );
    let refused = Event::MotionRefused {
        index: 0,
        error: SignedTableError::Signature(SignatureError::BadSignature),
    };
    let neutral = duties.iter().all(|d| d.get() == MAX_DUTY / 2) && !power.get();
    if app.events() != [refused] || !neutral {
        return Err(Failure::FlippedCheck);
    }
    defmt::info!(
        "flipped-table boot check: {=str} with byte 1000 flipped after signing refused, valves neutral and unpowered",
        motion.name
    );
    for e in app.events() {
        crane_firmware::log::event(e);
    }
    Ok(())
}

/// Ticks [`refused_library_plays_nothing`] runs with enable and start held:
/// 3 s at the default period, past the key-on zeroing's 300 ticks.
const REFUSED_TICKS: u32 = 400;

/// Boots the application on a library whose image was missing or refused,
/// requires the boot to report it, and ticks it with every selection and
/// enable and start held: the valves must stay neutral and unpowered.
#[inline(never)]
fn refused_library_plays_nothing(library: &Library) -> Result<(), Failure> {
    let inputs = VectorInputs::default();
    let duties = [Cell::new(0u16), Cell::new(0), Cell::new(0), Cell::new(0)];
    let (power, led) = (Cell::new(true), Cell::new(false));
    let mut app = App::new(
        library,
        VectorAdc(&inputs),
        vector_panel(&inputs),
        recorded_valves(&duties, &power)?,
        RecordedPin(&led),
    );
    for e in app.events() {
        crane_firmware::log::event(e);
    }
    let reported = app
        .events()
        .iter()
        .any(|e| matches!(e, Event::LibraryRefused { .. }));
    if !reported {
        return Err(Failure::RefusedLibraryPlayed { tick: 0 });
    }
    let held = vector::operator_bits(crane_core::OperatorInputs {
        enable: true,
        start: true,
        ..Default::default()
    });
    for tick in 0..REFUSED_TICKS {
        // every selection in turn, enable and start held
        let select = u16::try_from(tick % 8).unwrap_or(0) << SELECT_SHIFT;
        inputs.bits.set(u16::from(held) | select);
        let report = app.tick();
        let neutral = duties.iter().all(|d| d.get() == MAX_DUTY / 2);
        if !neutral || power.get() || report.output.status.state == State::Running {
            return Err(Failure::RefusedLibraryPlayed { tick });
        }
    }
    defmt::info!(
        "refused library: {=u32} ticks with every selection, enable and start held, valves neutral and unpowered",
        REFUSED_TICKS
    );
    Ok(())
}

/// Stack bytes used: the painted region's words no longer holding the paint.
fn stack_used() -> (u32, u32) {
    extern "C" {
        static _stack_end: u32;
        static _stack_start: u32;
    }
    let bottom = core::ptr::addr_of!(_stack_end) as usize;
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut p = bottom;
    while p < top {
        // SAFETY: [_stack_end, _stack_start) is RAM reserved for the stack
        // by cortex-m-rt's linker script, word-aligned; reading it is sound.
        let word = unsafe { core::ptr::read_volatile(p as *const u32) };
        if word != cortex_m_rt::STACK_PAINT_VALUE {
            break;
        }
        p += 4;
    }
    ((top - p) as u32, (top - bottom) as u32)
}

/// The commissioning session of the signed plan in the library region
/// (commissioning key held) on a commissioning vector's inputs: each tick
/// the kit's and the transducers' counts and the panel from IN, the
/// session's row, phase and commands to OUT, the PWM duties and the power
/// line checked against them, and the tick's cost.
#[inline(never)]
fn commissioning_run(input_arg: &str, output_arg: &str) -> Result<(), Failure> {
    let plan = crane_firmware::commissioning::enter(region(), TRUSTED_KEYS, true)
        .map_err(Failure::Commissioning)?;
    let (mut in_buf, mut out_buf) = ([0u8; 256], [0u8; 256]);
    let mut input = File::open(c_path(input_arg, &mut in_buf)?)?;
    let mut output = File::create(c_path(output_arg, &mut out_buf)?)?;
    let mut header_bytes = [0u8; HEADER_LEN];
    input.read_exact(&mut header_bytes)?;
    let header = VectorHeader::decode(&header_bytes)?;
    if header.period_us != plan.period_us() {
        return Err(Failure::CommissioningPeriod {
            plan_us: plan.period_us(),
            vector_us: header.period_us,
        });
    }
    defmt::info!(
        "commissioning: plan of {=u32} rows at {=u32} us, fingerprint {=[u8]:02x}; vector {=str}, {=u32} ticks",
        plan.rows(),
        plan.period_us(),
        plan.fingerprint(),
        header.name()?,
        header.ticks
    );
    let inputs = VectorInputs::default();
    let kit = Cell::new([0u16; 4]);
    let duties = [Cell::new(0u16), Cell::new(0), Cell::new(0), Cell::new(0)];
    let power = Cell::new(true);
    let mut session = Commissioning::new(
        plan,
        Separate {
            kit: VectorKit(&kit),
            adc: VectorAdc(&inputs),
        },
        vector_panel(&inputs),
        recorded_valves(&duties, &power)?,
    );
    let calib = start_clock();
    let (mut tracking, mut all) = (Cost::default(), Cost::default());
    let mut record = [0u8; COMMISSIONING_INPUT_LEN];
    let mut last = session.phase();
    for tick in 0..header.ticks {
        input.read_exact(&mut record)?;
        inputs.load_commissioning(&kit, &record)?;
        let t0 = now();
        let r = session.tick();
        let cost = elapsed(t0);
        // the stream: what the board sends the host each tick
        crane_firmware::log::record(&r);
        all.add(cost);
        if r.phase == Phase::Tracking {
            tracking.add(cost);
        }
        check_valve_outputs(
            tick,
            &duties,
            &power,
            (&r.commands, r.phase == Phase::Tracking),
        )?;
        if r.phase.code() != last.code() {
            defmt::info!(
                "commissioning: tick {=u32}, row {=u32}: {}",
                tick,
                r.row,
                r.phase
            );
            last = r.phase;
        }
        output.write_all(&vector::encode_commissioning_output(
            r.row,
            r.phase.code(),
            &r.commands,
        ))?;
    }
    defmt::info!(
        "commissioning tick cost: Commissioning::tick {=u64} instructions mean, {=u64} max over {=u32} tracking ticks; {=u64} max over all {=u32} ticks",
        instructions(tracking.mean(), calib),
        instructions(tracking.max, calib),
        tracking.ticks,
        instructions(all.max, calib),
        all.ticks
    );
    Ok(())
}

/// The semihosting arguments `commissioning IN OUT` (a tracking session)
/// or `commissioning-plays IN OUT` (a batch of plays), if given: whether
/// they are plays, and the two paths.
fn commissioning_args(args: &env::Args<512>) -> Option<(bool, &str, &str)> {
    let mut it = args.into_iter();
    let _program = it.next();
    match (it.next(), it.next(), it.next()) {
        (Some(Ok("commissioning")), Some(Ok(input)), Some(Ok(output))) => {
            Some((false, input, output))
        }
        (Some(Ok("commissioning-plays")), Some(Ok(input)), Some(Ok(output))) => {
            Some((true, input, output))
        }
        _ => None,
    }
}

/// Runs commissioning mode if the arguments ask for it (`commissioning
/// IN OUT` or `commissioning-plays IN OUT`), returning the exit code; its
/// own frame, popped before the production path runs, so that the
/// arguments' buffer is not counted on that path's stack.
#[inline(never)]
fn commissioning_main() -> Option<i32> {
    let args = env::args::<512>();
    let (plays, input, output) = args.as_ref().ok().and_then(commissioning_args)?;
    let run = if plays {
        plays::plays_run(input, output)
    } else {
        commissioning_run(input, output)
    };
    Some(match run {
        Ok(()) => 0,
        Err(f) => {
            defmt::error!("qemu commissioning run failed: {}", f);
            1
        }
    })
}

#[entry]
fn main() -> ! {
    if let Some(code) = commissioning_main() {
        let (used, size) = stack_used();
        defmt::info!(
            "stack: {=u32} bytes used (high-water mark) of {=u32}",
            used,
            size
        );
        exit(code)
    }
    // before the vector's run, so that its stack is not counted on top of
    // the run's (the board boots one application, not two)
    let library = Library::from_image(region());
    let checked = match (&library.refused, library.motions.first()) {
        // no image, or a refused one: the boot must say so and play nothing
        (Some(_), _) | (None, None) => refused_library_plays_nothing(&library),
        (None, Some(first)) => {
            flipped_table_boot_check(&library, first).and_then(|()| run(&library))
        }
    };
    let code = match checked {
        Ok(()) => 0,
        Err(f) => {
            defmt::error!("qemu run failed: {}", f);
            1
        }
    };
    let (used, size) = stack_used();
    defmt::info!(
        "stack: {=u32} bytes used (high-water mark) of {=u32}",
        used,
        size
    );
    exit(code)
}

/// Writes the buffered log out, then ends the QEMU run with `code`.
fn exit(code: i32) -> ! {
    logger::flush();
    semihosting::process::exit(code)
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    defmt::error!("hard fault at pc {=u32:#x}", frame.pc());
    exit(102)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    exit(101)
}
