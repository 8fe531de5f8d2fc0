//! Link-time proof that no panic is reachable from `crane-core`'s public
//! entry points (`signature::verify`, `image::LibraryImage::parse_verified`,
//! `MotionTable::parse`, `Controller::new`, `Controller::step`,
//! `Controller::abort_external`, the golden-vector codec) nor from the
//! firmware's `Library::from_image_trusting`, `App::new` / `App::tick` /
//! `App::deadline_missed`, and commissioning mode's `enter`,
//! `Commissioning::tick` / `deadline_missed` (with
//! `crane_core::commissioning`'s plan parser and tracker), and the
//! commissioning plays' `play::enter`, `Play::tick` / `deadline_missed`
//! (with `Controller::judged_nominal`), on any input.
//!
//! The panic handler calls a function that exists nowhere. The release
//! build (fat LTO, the firmware's profile) removes every panic path that the
//! optimizer can prove unreachable; if any path to a panic remains — an
//! unchecked index, an `unwrap`, an overflow check, a slice out of range —
//! the handler is kept and the link fails with an undefined symbol
//! `crane_core_can_panic`. All inputs come through `black_box`, so nothing
//! is constant-folded away: the table bytes, sensor counts, operator inputs
//! and vector records are all opaque to the optimizer.
//!
//! Built (never run) by `.ci/run`: `cargo build --release -p crane-no-panic`.
#![no_std]
#![no_main]

use core::convert::Infallible;
use core::hint::black_box;

use cortex_m as _;
use cortex_m_rt::entry;
use crane_core::signature::{self, PublicKey};
use crane_core::vector::{decode_input, decode_output, encode_output, VectorHeader};
use crane_core::{Controller, Fault, MotionTable, OperatorInputs, SensorReadings};
use crane_firmware::commissioning::{enter, Commissioning, KitAdc, Separate};
use crane_firmware::io::{OperatorPanel, PanelReading, SensorAdc, ValveOutputs};
use crane_firmware::{App, Library};
use defmt as _;
use embedded_hal::digital::{ErrorType, OutputPin};

struct Adc;
impl SensorAdc for Adc {
    type Error = ();
    fn read(&mut self) -> Result<SensorReadings, ()> {
        let readings = SensorReadings {
            counts: black_box([0; 8]),
            oil_counts: black_box(0),
        };
        if black_box(false) {
            Err(())
        } else {
            Ok(readings)
        }
    }
}

struct Panel;
impl OperatorPanel for Panel {
    fn read(&mut self) -> PanelReading {
        black_box(PanelReading::default())
    }
}

struct Valves;
impl ValveOutputs for Valves {
    type Error = ();
    fn write(&mut self, c: &[crane_core::ValveCommand; 4], powered: bool) -> Result<(), ()> {
        black_box((c, powered));
        if black_box(false) {
            Err(())
        } else {
            Ok(())
        }
    }
}

struct Kit;
impl KitAdc for Kit {
    type Error = ();
    fn read(&mut self) -> Result<[u16; 4], ()> {
        if black_box(false) {
            Err(())
        } else {
            Ok(black_box([0; 4]))
        }
    }
}

struct Led;
impl ErrorType for Led {
    type Error = Infallible;
}
impl OutputPin for Led {
    fn set_low(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

/// Opaque table bytes: the optimizer cannot see their content or length.
static TABLE: [u8; 4096] = [0; 4096];

/// Opaque key bytes: signature verification sees an unknown key.
static KEY: [PublicKey; 1] = [PublicKey([0; 32])];

/// A library from opaque image bytes: the image check
/// (`LibraryImage::parse_verified`) and whatever tables it yields.
fn opaque_library() -> Library {
    Library::from_image_trusting(black_box(&TABLE[..]), &KEY, black_box(false))
}

#[entry]
fn main() -> ! {
    let bytes: &'static [u8] = black_box(&TABLE[..]);
    let _ = black_box(signature::verify(bytes, black_box(&KEY[..])));
    if let Ok(table) = MotionTable::parse(bytes) {
        if let Ok(mut c) = Controller::new(table, black_box(10_000)) {
            for _ in 0..black_box(3) {
                let readings = SensorReadings {
                    counts: black_box([0; 8]),
                    oil_counts: black_box(0),
                };
                let inputs: OperatorInputs = black_box(OperatorInputs::default());
                black_box(encode_output(&c.step(&readings, inputs)));
            }
            black_box(c.abort_external(black_box(Fault::DeadlineMissed)));
        }
    }
    let _ = black_box(VectorHeader::decode(bytes).map(|h| h.name().map(|n| n.len())));
    let _ = black_box(decode_input(bytes));
    let _ = black_box(decode_output(bytes));

    if let Ok(plan) = enter(bytes, black_box(&KEY[..]), black_box(true)) {
        let mut session = Commissioning::new(plan, Separate { kit: Kit, adc: Adc }, Panel, Valves);
        for _ in 0..black_box(3) {
            black_box(session.tick());
        }
        black_box(session.deadline_missed());
    }

    if let Ok((plan, controller)) =
        crane_firmware::play::enter(bytes, black_box(&KEY[..]), black_box(true), black_box(0))
    {
        let mut plays = crane_firmware::play::Play::new(
            plan,
            controller,
            Separate { kit: Kit, adc: Adc },
            Panel,
            Valves,
        );
        for _ in 0..black_box(3) {
            black_box(plays.tick());
        }
        black_box(plays.deadline_missed());
    }

    let mut app = App::new(&opaque_library(), Adc, Panel, Valves, Led);
    black_box(app.events());
    loop {
        black_box(app.tick());
        black_box(app.events());
        if black_box(false) {
            black_box(app.deadline_missed());
        }
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    extern "Rust" {
        // Defined nowhere: linking fails if any panic path survived.
        fn crane_core_can_panic() -> !;
    }
    // SAFETY: never executed — the point is the link error if reachable.
    unsafe { crane_core_can_panic() }
}
