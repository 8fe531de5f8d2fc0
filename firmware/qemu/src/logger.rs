//! The QEMU binary's defmt global logger: defmt-semihosting's, with the
//! encoded frames gathered in a RAM buffer and written to the host's stdout
//! with one semihosting call per [`BUFFER_LEN`] bytes. defmt-semihosting
//! makes one semihosting call per encoded argument: a commissioning play's
//! record (32 arguments) took 40 calls a tick, and the circle's 100
//! calibration plays (179,360 ticks) 27 s of QEMU's time, most of it in
//! those calls. The frames are the same bytes (`defmt::Encoder`), so
//! defmt-print and `crane-sim recording import` decode them as before.
//!
//! [`flush`] writes what is buffered; every exit path of the binary calls
//! it first (`main::exit`).

use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicBool, Ordering};

use semihosting::io::{Stdout, Write as _};

/// Bytes gathered before one semihosting write: 16 KiB, about 400 play
/// records (QEMU's RAM is 4 MiB).
const BUFFER_LEN: usize = 16 * 1024;

#[defmt::global_logger]
struct Logger;

/// The encoder, the buffer and the stdout handle, behind a boolean lock
/// taken inside a critical section (as defmt-semihosting's).
struct Buffered {
    taken: AtomicBool,
    cs_restore: UnsafeCell<critical_section::RestoreState>,
    encoder: UnsafeCell<defmt::Encoder>,
    out: UnsafeCell<Output>,
}

/// The buffer and the host's stdout.
struct Output {
    bytes: [u8; BUFFER_LEN],
    len: usize,
    handle: Option<Stdout>,
}

impl Output {
    /// Writes what is buffered to the host.
    fn flush(&mut self) {
        if self.handle.is_none() {
            self.handle = semihosting::io::stdout().ok();
        }
        if let (Some(h), Some(bytes)) = (&mut self.handle, self.bytes.get(..self.len)) {
            let _ = h.write_all(bytes);
        }
        self.len = 0;
    }

    /// Appends `b`, writing the buffer out whenever it fills.
    fn push(&mut self, mut b: &[u8]) {
        while !b.is_empty() {
            if self.len == BUFFER_LEN {
                self.flush();
            }
            let room = BUFFER_LEN - self.len;
            let n = room.min(b.len());
            if let (Some(dst), Some(src)) = (self.bytes.get_mut(self.len..self.len + n), b.get(..n))
            {
                dst.copy_from_slice(src);
            }
            self.len += n;
            b = b.get(n..).unwrap_or(&[]);
        }
    }
}

// SAFETY: every access to the cells happens with `taken` set inside a
// critical section (acquire … release), or in `flush` inside one.
unsafe impl Sync for Buffered {}

static LOGGER: Buffered = Buffered {
    taken: AtomicBool::new(false),
    cs_restore: UnsafeCell::new(critical_section::RestoreState::invalid()),
    encoder: UnsafeCell::new(defmt::Encoder::new()),
    out: UnsafeCell::new(Output {
        bytes: [0; BUFFER_LEN],
        len: 0,
        handle: None,
    }),
};

/// Writes every buffered frame to the host (before the binary exits).
pub fn flush() {
    critical_section::with(|_| {
        if !LOGGER.taken.load(Ordering::Relaxed) {
            // SAFETY: in a critical section, the logger not taken: the only
            // reference to the output.
            unsafe { (*LOGGER.out.get()).flush() }
        }
    });
}

// SAFETY: acquire and release pair as defmt requires; the cells are only
// touched between them.
unsafe impl defmt::Logger for Logger {
    fn acquire() {
        // SAFETY: paired with the critical_section::release in release()
        let restore = unsafe { critical_section::acquire() };
        if LOGGER.taken.load(Ordering::Relaxed) {
            panic!("defmt logger taken reentrantly")
        }
        LOGGER.taken.store(true, Ordering::Relaxed);
        // SAFETY: in the critical section with the lock taken
        unsafe {
            LOGGER.cs_restore.get().write(restore);
            let out = &mut *LOGGER.out.get();
            (*LOGGER.encoder.get()).start_frame(|b| out.push(b));
        }
    }

    unsafe fn flush() {
        // frames are written out by `flush()` and when the buffer fills
    }

    unsafe fn release() {
        // SAFETY: acquire() took the lock and the critical section
        unsafe {
            let out = &mut *LOGGER.out.get();
            (*LOGGER.encoder.get()).end_frame(|b| out.push(b));
            let restore = LOGGER.cs_restore.get().read();
            LOGGER.taken.store(false, Ordering::Relaxed);
            critical_section::release(restore);
        }
    }

    unsafe fn write(bytes: &[u8]) {
        // SAFETY: between acquire() and release()
        unsafe {
            let out = &mut *LOGGER.out.get();
            (*LOGGER.encoder.get()).write(bytes, |b| out.push(b));
        }
    }
}
