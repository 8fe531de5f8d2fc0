//! One control tick of the valve controller, board-agnostic:
//!
//! 1. read the operator panel;
//! 2. act on the motion selection if the controller is idle;
//! 3. sample the eight pressure channels (a failed conversion is given to
//!    the controller as 0 counts, which its supervisor treats as an open
//!    wire: a run aborts, arming is refused);
//! 4. `crane_core::Controller::step`;
//! 5. write the valves (powered only while running or positioning; a write failure aborts
//!    the run and retries neutral, unpowered);
//! 6. set the status LED;
//! 7. report what changed as [`Event`]s for the log.
//!
//! The board calls [`App::tick`] from its timer interrupt and
//! [`App::deadline_missed`] when a tick started late or overran its period.

use crane_core::image::ImageError;
use crane_core::signature::{SignatureError, SignedTableError};
use crane_core::Status;
use crane_core::{
    ConfigError, Controller, Fault, SensorReadings, State, StepOutput, ValveCommand, VALVE_COUNT,
};
use embedded_hal::digital::OutputPin;
use heapless::Vec;

use crate::io::{OperatorPanel, SensorAdc, ValveOutputs};
use crate::led;
use crate::library::{Library, Motion};
use crane_core::zeroing::KeyOnZero;
use crane_core::ZEROING_OUTPUT;

/// Tick period used while no valid motion is selected [µs] (the default
/// controller period, 100 Hz).
pub const DEFAULT_PERIOD_US: u32 = 10_000;

/// The selection pins address this many motions.
pub use crate::library::MAX_MOTIONS;

/// At most this many events come out of one tick (or the boot: one per
/// refused table of a full library, the image refused, and the valve
/// outputs failing).
pub const MAX_EVENTS: usize = MAX_MOTIONS + 2;

/// Something the log should say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// The library image was missing or refused at boot
    /// ([`Library::refused`]): no motion can be selected.
    LibraryRefused {
        /// Why.
        error: ImageError,
    },
    /// A table of the library failed its boot check (or its check on
    /// selection) and cannot be run: its signature, or the table itself.
    MotionRefused {
        /// Library index.
        index: u8,
        /// Why.
        error: SignedTableError,
    },
    /// A table of the library parses but a controller refuses it: it would
    /// loosen the firmware's safety limits (the field is named), or cannot
    /// be played at its period. `crane-sim library-image` refuses such a
    /// library; this is the board's own check, at boot and on selection.
    MotionUnplayable {
        /// Library index.
        index: u8,
        /// Why.
        error: ConfigError,
    },
    /// The selection pins name an index the library does not have.
    NoSuchMotion {
        /// The index on the pins.
        index: u8,
    },
    /// A motion was selected and its controller made.
    MotionSelected {
        /// Library index.
        index: u8,
        /// Table name.
        name: &'static str,
        /// Tick period [µs].
        period_us: u32,
        /// The table's provenance fingerprint (which bake made it).
        fingerprint: [u8; crane_core::table::FINGERPRINT_LEN],
    },
    /// The controller changed state.
    StateChanged {
        /// Motion name.
        name: &'static str,
        /// Previous state.
        from: State,
        /// New state.
        to: State,
        /// The fault, when the new state is `Aborted`.
        fault: Option<Fault>,
    },
    /// The controller refuses to arm because of this sensor fault.
    ArmingBlocked {
        /// The fault.
        fault: Fault,
    },
    /// The pressure ADC failed (reported when it starts failing).
    SensorReadFailed,
    /// An operator input pin could not be read (its safe value was used).
    PanelPinFailed,
    /// The valve outputs could not be written.
    ValveWriteFailed,
    /// A tick started late or overran its period.
    DeadlineMissed,
    /// The key-on zeroing ended ([`crane_core::zeroing`]): with every
    /// channel's vented average, or `None` if a reading failed.
    Zeroed {
        /// Each channel's key-on average \[counts\].
        averages: Option<[u16; crane_core::PRESSURE_CHANNELS]>,
    },
}

/// What one tick did (its events: [`App::events`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TickReport {
    /// The controller's output (neutral and idle when no motion is
    /// selected).
    pub output: StepOutput,
    /// Library index of the motion being run.
    pub motion: Option<u8>,
    /// This tick selected a motion and checked its whole table (CRC and
    /// every value's range): the one tick that may run past its period. It
    /// only happens with the controller idle, valves neutral and unpowered,
    /// and the watchdog still bounds it (`crane_core::image::MAX_TABLE_BYTES` caps a table's
    /// size for that).
    pub selected: bool,
}

const NEUTRAL: [ValveCommand; VALVE_COUNT] = [ValveCommand::NEUTRAL; VALVE_COUNT];

const IDLE_NEUTRAL: StepOutput = StepOutput {
    valves: NEUTRAL,
    status: Status {
        state: State::Idle,
        sample: 0,
        estimate: None,
        fault: None,
    },
};

/// The valve-controller application.
pub struct App<A, P, V, L> {
    motions: Vec<Motion, MAX_MOTIONS>,
    /// Each table's signature as the boot check found it (index order; a
    /// table past [`MAX_MOTIONS`] is never verified, so never played).
    signatures: [Result<(), SignatureError>; MAX_MOTIONS],
    controller: Option<(u8, Controller<'static>)>,
    /// Last selection acted on.
    requested: Option<u8>,
    adc: A,
    panel: P,
    valves: V,
    led: L,
    blinker: led::Blinker,
    last_state: Option<State>,
    reported_fault: Option<Fault>,
    adc_failing: bool,
    panel_failing: bool,
    valves_failing: bool,
    /// Events of the last tick (or of the boot, before the first tick).
    events: Vec<Event, MAX_EVENTS>,
    /// The transducers' key-on zeroing: the first ticks after boot.
    zero: KeyOnZero,
}

impl<A, P, V, L> App<A, P, V, L>
where
    A: SensorAdc,
    P: OperatorPanel,
    V: ValveOutputs,
    L: OutputPin,
{
    /// Boots the application: drives the valves neutral and unpowered and
    /// checks every table of the library (its signature against the
    /// library's trusted keys, then CRC, structure and the firmware's
    /// safety limits); [`App::events`]
    /// then holds the boot events (one per refused table) until the first
    /// tick. No motion is selected until the first tick reads the selection
    /// pins.
    pub fn new(library: &Library, adc: A, panel: P, mut valves: V, led: L) -> Self {
        let neutral_ok = valves.write(&NEUTRAL, false).is_ok();
        let mut app = App {
            motions: library.motions.clone(),
            signatures: [Err(SignatureError::Unsigned); MAX_MOTIONS],
            controller: None,
            requested: None,
            adc,
            panel,
            valves,
            led,
            blinker: led::Blinker::default(),
            last_state: None,
            reported_fault: None,
            adc_failing: false,
            panel_failing: false,
            valves_failing: !neutral_ok,
            events: Vec::new(),
            zero: KeyOnZero::default(),
        };
        if !neutral_ok {
            app.push_event(Event::ValveWriteFailed);
        }
        if let Some(error) = library.refused {
            app.push_event(Event::LibraryRefused { error });
        }
        for (index, m) in (0u8..).zip(library.motions.iter()) {
            let checked = m.verified_table(library.trusted_keys);
            if let Some(s) = app.signatures.get_mut(usize::from(index)) {
                *s = match checked {
                    Err(SignedTableError::Signature(e)) => Err(e),
                    _ => Ok(()),
                };
            }
            match checked {
                Err(error) => app.push_event(Event::MotionRefused { index, error }),
                // what the selection's controller would refuse, said at boot
                Ok(table) => {
                    if let Err(error) = Controller::new(table, m.period_us) {
                        app.push_event(Event::MotionUnplayable { index, error });
                    }
                }
            }
        }
        app
    }

    /// The events of the last tick (or of the boot before the first tick),
    /// in order, for the log.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    fn push_event(&mut self, e: Event) {
        // MAX_EVENTS exceeds what one tick can produce; a full list drops the
        // extra event rather than fail the tick.
        let _ = self.events.push(e);
    }

    /// Tick period of the selected motion [µs]: the board's timer runs at
    /// this period ([`DEFAULT_PERIOD_US`] with no motion selected).
    pub fn period_us(&self) -> u32 {
        self.controller
            .as_ref()
            .map_or(DEFAULT_PERIOD_US, |(_, c)| c.period_us())
    }

    /// Library index of the selected motion.
    pub fn selected(&self) -> Option<u8> {
        self.controller.as_ref().map(|(i, _)| *i)
    }

    /// Controller state (`None` with no motion selected).
    pub fn state(&self) -> Option<State> {
        self.controller.as_ref().map(|(_, c)| c.state())
    }

    /// The peripherals, for a board that needs them back.
    pub fn release(self) -> (A, P, V, L) {
        (self.adc, self.panel, self.valves, self.led)
    }

    fn select(&mut self, index: u8) {
        self.requested = Some(index);
        self.controller = None;
        let Some(motion) = self.motions.get(usize::from(index)) else {
            self.push_event(Event::NoSuchMotion { index });
            return;
        };
        // the signature as the boot check found it (verifying it again
        // costs 72 instructions a byte, 18 M for the circle: past the
        // watchdog), then the CRC and every value checked again (a flash
        // bit flip since boot); a table refused at boot is refused here
        // again, with its reason
        let signature = self
            .signatures
            .get(usize::from(index))
            .copied()
            .unwrap_or(Err(SignatureError::Unsigned));
        let table = signature
            .map_err(SignedTableError::Signature)
            .and_then(|()| motion.table());
        match table {
            Err(error) => self.push_event(Event::MotionRefused { index, error }),
            Ok(table) => match Controller::new(table, motion.period_us) {
                Ok(mut c) => {
                    // a refused zeroing leaves the controller aborted with
                    // its fault, refusing every start (logged as its state
                    // change)
                    let _ = c.set_zero(&self.zero);
                    let fingerprint = c.table().header().fingerprint;
                    self.controller = Some((index, c));
                    self.push_event(Event::MotionSelected {
                        index,
                        name: motion.name,
                        period_us: motion.period_us,
                        fingerprint,
                    });
                }
                Err(error) => self.push_event(Event::MotionUnplayable { index, error }),
            },
        }
    }

    /// Runs one tick: the first [`ZERO_TICKS`](crane_core::zeroing::ZERO_TICKS) after boot zero the
    /// transducers ([`crane_core::zeroing`]: nothing is selected or
    /// played, valves neutral and unpowered), the others play.
    pub fn tick(&mut self) -> TickReport {
        self.events.clear();
        if !self.zero.is_complete() {
            return self.zeroing_tick();
        }

        let panel = self.panel.read();
        if panel.pin_error && !self.panel_failing {
            self.push_event(Event::PanelPinFailed);
        }
        self.panel_failing = panel.pin_error;

        // a selection read with a failed pin is not trusted: keep the motion
        let idle = self.state().is_none_or(|s| s == State::Idle);
        let selected = idle && !panel.pin_error && self.requested != Some(panel.select);
        if selected {
            self.select(panel.select);
        }

        let readings = match self.adc.read() {
            Ok(c) => {
                self.adc_failing = false;
                c
            }
            Err(_) => {
                if !self.adc_failing {
                    self.push_event(Event::SensorReadFailed);
                }
                self.adc_failing = true;
                // every channel reads as an open wire: no start, and a
                // running motion aborts
                SensorReadings::default()
            }
        };

        let mut output = match &mut self.controller {
            Some((_, c)) => c.step(&readings, panel.inputs),
            None => IDLE_NEUTRAL,
        };
        let powered = output.status.state.opens_valves();
        if self.valves.write(&output.valves, powered).is_err() {
            if !self.valves_failing {
                self.push_event(Event::ValveWriteFailed);
            }
            self.valves_failing = true;
            if let Some((_, c)) = &mut self.controller {
                output = c.abort_external(Fault::OutputFailed);
            }
            // best effort: the enable line is dropped first
            let _ = self.valves.write(&NEUTRAL, false);
        } else {
            self.valves_failing = false;
        }
        self.report(&output);
        TickReport {
            output,
            motion: self.selected(),
            selected,
        }
    }

    /// One key-on zeroing tick.
    fn zeroing_tick(&mut self) -> TickReport {
        let readings = self.adc.read().ok();
        if readings.is_none() {
            self.push_event(Event::SensorReadFailed);
        }
        self.zero.feed(readings.as_ref());
        if self.zero.is_complete() {
            self.push_event(Event::Zeroed {
                averages: self.zero.averages(),
            });
        }
        if self.valves.write(&NEUTRAL, false).is_err() {
            self.push_event(Event::ValveWriteFailed);
        }
        let output = ZEROING_OUTPUT;
        self.report(&output);
        TickReport {
            output,
            motion: None,
            selected: false,
        }
    }

    /// A tick started late or overran its period: aborts the run (valves
    /// neutral, unpowered) until the operator resets.
    pub fn deadline_missed(&mut self) -> TickReport {
        self.events.clear();
        self.push_event(Event::DeadlineMissed);
        let output = match &mut self.controller {
            Some((_, c)) => c.abort_external(Fault::DeadlineMissed),
            None => IDLE_NEUTRAL,
        };
        if self.valves.write(&NEUTRAL, false).is_err() {
            self.push_event(Event::ValveWriteFailed);
        }
        self.report(&output);
        TickReport {
            output,
            motion: self.selected(),
            selected: false,
        }
    }

    /// State-change and arming events, and the status LED.
    fn report(&mut self, output: &StepOutput) {
        let state = self.controller.as_ref().map(|_| output.status.state);
        if let (Some(to), Some(index)) = (state, self.selected()) {
            let from = self.last_state.unwrap_or(State::Idle);
            if to != from {
                let name = self.motions.get(usize::from(index)).map_or("?", |m| m.name);
                self.push_event(Event::StateChanged {
                    name,
                    from,
                    to,
                    fault: output.status.fault.filter(|_| to == State::Aborted),
                });
            }
        }
        self.last_state = state;
        let idle_fault = output
            .status
            .fault
            .filter(|_| output.status.state == State::Idle);
        if idle_fault != self.reported_fault {
            if let Some(fault) = idle_fault {
                self.push_event(Event::ArmingBlocked { fault });
            }
            self.reported_fault = idle_fault;
        }
        let on = self.blinker.advance(led::pattern(state), self.period_us());
        // The LED is information only: a failed write is not worth a fault.
        let _ = self.led.set_state(on.into());
    }
}
