//! The defmt lines of each [`Event`] (feature `defmt`). The QEMU test reads
//! these lines back: keep `motion NAME started`, `motion NAME finished` and
//! `motion NAME aborted: FAULT` stable.

use crane_core::State;

use crate::app::Event;

/// Logs one event.
pub fn event(e: &Event) {
    match *e {
        Event::LibraryRefused { error } => {
            defmt::error!("motion library refused, nothing can be played: {}", error)
        }
        Event::MotionRefused { index, error } => {
            defmt::error!(
                "motion {=u8} refused, valves stay neutral: {}",
                index,
                error
            )
        }
        Event::MotionUnplayable { index, error } => {
            defmt::error!(
                "motion {=u8} refused, valves stay neutral: {}",
                index,
                error
            )
        }
        Event::NoSuchMotion { index } => {
            defmt::error!("no motion {=u8} in the library, valves stay neutral", index)
        }
        Event::MotionSelected {
            index,
            name,
            period_us,
            fingerprint,
        } => defmt::info!(
            "motion {=u8} selected: {=str}, period {=u32} us, fingerprint {=[u8]:02x}",
            index,
            name,
            period_us,
            fingerprint
        ),
        Event::StateChanged {
            name,
            to: State::Running,
            ..
        } => defmt::info!("motion {=str} started", name),
        Event::StateChanged {
            name,
            to: State::Finished,
            ..
        } => defmt::info!("motion {=str} finished", name),
        Event::StateChanged {
            name,
            to: State::Aborted,
            fault: Some(fault),
            ..
        } => defmt::warn!("motion {=str} aborted: {}", name, fault),
        Event::StateChanged { name, from, to, .. } => {
            defmt::info!("motion {=str}: {} -> {}", name, from, to)
        }
        Event::ArmingBlocked { fault } => defmt::warn!("arming blocked: {}", fault),
        Event::SensorReadFailed => defmt::error!("pressure ADC read failed"),
        Event::PanelPinFailed => defmt::error!("operator panel pin read failed"),
        Event::ValveWriteFailed => defmt::error!("valve output write failed"),
        Event::DeadlineMissed => defmt::error!("tick deadline missed"),
        Event::Zeroed { averages: Some(a) } => {
            defmt::info!("transducers zeroed at key-on: vented averages {} counts", a)
        }
        Event::Zeroed { averages: None } => {
            defmt::error!("key-on zeroing failed: every start is refused until the next key-on")
        }
    }
}
