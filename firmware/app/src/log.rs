//! The defmt lines of each [`Event`] (feature `defmt`), and of each
//! commissioning tick's [`Record`] and each play tick's [`PlayRecord`]
//! (the streams `crane-sim recording import` and `import-plays` decode). The QEMU test reads these lines back: keep `motion
//! NAME started`, `motion NAME finished`, `motion NAME aborted: FAULT` and
//! the record line's format stable.

use crane_core::State;

use crate::app::Event;
use crate::commissioning::Record;
use crate::play::PlayRecord;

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

/// Streams one commissioning tick: row, phase code, the kit's four counts,
/// the eight pressure counts, the oil transmitter's counts and the four
/// valve commands (raw), each argument on its own (36–39 bytes a tick on
/// the wire over a session, measured on QEMU); on a session's first tick,
/// the key-on zero's eight averages before it (`crane-sim recording
/// import` parses both lines; keep their format).
pub fn record(r: &Record) {
    if let Some([z0, z1, z2, z3, z4, z5, z6, z7]) = r.zero_q8 {
        // a session's first tracking tick: the key-on zero it is read with
        defmt::info!(
            "commissioning zero {=u32} {=u32} {=u32} {=u32} {=u32} {=u32} {=u32} {=u32}",
            z0,
            z1,
            z2,
            z3,
            z4,
            z5,
            z6,
            z7
        );
    }
    let [k0, k1, k2, k3] = r.kit_counts;
    let [p0, p1, p2, p3, p4, p5, p6, p7] = r.pressures.counts;
    let [u0, u1, u2, u3] = r.commands.map(|c| c.raw());
    defmt::info!(
        "commissioning record {=u32} {=u8} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=i16} {=i16} {=i16} {=i16}",
        r.row,
        r.phase.code(),
        k0,
        k1,
        k2,
        k3,
        p0,
        p1,
        p2,
        p3,
        p4,
        p5,
        p6,
        p7,
        r.pressures.oil_counts,
        u0,
        u1,
        u2,
        u3
    );
}

/// Streams one play tick after the key-on zeroing (a zeroing tick streams
/// nothing; the tick that completes it streams `commissioning play zero
/// Q8×8`, the start of a play in the stream): the controller's state code
/// (`crane_core::vector::state_code`), the table sample, the kit's four
/// counts, 1 and the estimate's four joints (raw Q16) or 0 and four 0s,
/// the filtered ΔP's four actuators \[Pa\], the tip mass at rest (raw),
/// the eight pressure counts, the oil transmitter's counts, the four valve
/// commands (raw Q15) and the fault (`crane_core::vector::fault_code`: kind,
/// index, value; 0 0 0 without one). `crane-sim recording import-plays`
/// parses both lines; keep their format.
pub fn play_record(r: &PlayRecord) {
    use crane_core::vector::{fault_code, state_code};
    if let Some([z0, z1, z2, z3, z4, z5, z6, z7]) = r.zero_q8 {
        defmt::info!(
            "commissioning play zero {=u32} {=u32} {=u32} {=u32} {=u32} {=u32} {=u32} {=u32}",
            z0,
            z1,
            z2,
            z3,
            z4,
            z5,
            z6,
            z7
        );
    }
    if r.zeroing {
        return;
    }
    let status = r.output.status;
    let [k0, k1, k2, k3] = r.kit_counts;
    let (present, [e0, e1, e2, e3]) = status
        .estimate
        .map_or((0u8, [0; 4]), |e| (1, e.joints.map(|j| j.raw())));
    let [f0, f1, f2, f3] = r.filtered_dp.map(|p| p.raw());
    let [p0, p1, p2, p3, p4, p5, p6, p7] = r.readings.counts;
    let [u0, u1, u2, u3] = r.output.valves.map(|c| c.raw());
    let (kind, index, value) = status.fault.map_or((0, 0, 0), fault_code);
    defmt::info!(
        "commissioning play {=u8} {=u32} {=u16} {=u16} {=u16} {=u16} {=u8} {=i32} {=i32} {=i32} {=i32} {=i32} {=i32} {=i32} {=i32} {=i32} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=u16} {=i16} {=i16} {=i16} {=i16} {=u8} {=u8} {=u32}",
        state_code(status.state),
        status.sample,
        k0,
        k1,
        k2,
        k3,
        present,
        e0,
        e1,
        e2,
        e3,
        f0,
        f1,
        f2,
        f3,
        r.load.raw(),
        p0,
        p1,
        p2,
        p3,
        p4,
        p5,
        p6,
        p7,
        r.readings.oil_counts,
        u0,
        u1,
        u2,
        u3,
        kind,
        index,
        value
    );
}
