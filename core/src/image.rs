//! The motion library image (`core/FORMAT.md` "Library image"): the
//! signed tables of a library in pin order, behind a signed directory, as
//! one image written to the board's library flash region on its own
//! (`probe-rs download`, `docs/firmware.md`), so that a new library needs
//! no firmware build.
//!
//! ```text
//! [0, 4)          magic `CRLI`
//! [4, 6)          format version, u16 LE (1)
//! [6, 8)          motion count n, u16 LE (1 … MAX_MOTIONS)
//! [8, 12)         image length L, u32 LE [bytes]: everything below
//! [12, 16)        reserved, zero
//! [16, d)         directory, d = 16 + 40·n: per motion in pin order its
//!                 signed table file's offset (u32 LE, from the image's
//!                 start, a multiple of 4), length (u32 LE) and SHA-256
//! [d, d + 100)    signature trailer of bytes [0, d) (`signature`'s, the
//!                 same key that signs the tables)
//! [d + 100, L)    the signed table files at their offsets, in pin order,
//!                 zero padding to each 4-byte boundary; the last table
//!                 ends at L
//! ```
//!
//! The directory's signature binds each pin to its table (a table's own
//! signature cannot: a signed circle written at the parabola's pin would
//! verify), the SHA-256 binds each table's bytes to the directory.
//! [`LibraryImage::parse_verified`] checks all of it; the tables' own
//! signatures, CRCs and values are the caller's to check as before (the
//! firmware's boot check).
//!
//! ```
//! # #[cfg(feature = "alloc")] {
//! use crane_core::image::{self, ImageError, LibraryImage};
//! use crane_core::signature::{self, DEVELOPMENT_KEY};
//!
//! let table = include_bytes!("../../motions/library/parabola.bin");
//! // the host signs the directory; this example borrows the table's trailer,
//! // which does not sign the directory
//! let trailer = |_: &[u8]| signature::split(table).map(|s| signature::trailer(&s.key, &s.signature));
//! let img = image::encode(&[table], |d| trailer(d).unwrap()).unwrap();
//! assert_eq!(
//!     LibraryImage::parse_verified(&img, &[DEVELOPMENT_KEY]).err(),
//!     Some(ImageError::Signature(signature::SignatureError::BadSignature))
//! );
//! // erased flash: no image
//! assert_eq!(
//!     LibraryImage::parse_verified(&[0xff; 256], &[DEVELOPMENT_KEY]).err(),
//!     Some(ImageError::Missing)
//! );
//! # }
//! ```

#[cfg(feature = "alloc")]
extern crate alloc;

use core::fmt;

use sha2::{Digest, Sha256};

use crate::signature::{self, PublicKey, SignatureError, TRAILER_LEN};

/// The image's first four bytes.
pub const MAGIC: [u8; 4] = *b"CRLI";
/// The format version this build reads.
pub const VERSION: u16 = 1;
/// Bytes before the directory.
pub const HEADER_LEN: usize = 16;
/// Bytes per directory entry: offset, length, SHA-256.
pub const ENTRY_LEN: usize = 40;
/// Most motions an image holds: the three selection pins address eight.
pub const MAX_MOTIONS: usize = 8;
/// Largest signed table file an image may hold \[bytes\]: 224 KiB.
/// Selecting a motion checks its whole table in one idle tick, at about
/// 12.9 instructions per byte on the Cortex-M4 (the circle's 206 KB table:
/// 2.66 M instructions, QEMU `qemu-tests.sh`: CRC, every value's range,
/// the firmware's limits with every load point's valve steps); 224 KiB is
/// 2.96 M instructions, 18 ms at 168 MHz and one instruction a cycle,
/// 35 ms at half that, inside the 40 ms watchdog that bounds the
/// selection tick.
pub const MAX_TABLE_BYTES: usize = 224 * 1024;
/// Each table starts at a multiple of this \[bytes\] (word-aligned flash
/// reads; the tables' own fields are read byte-wise).
pub const ALIGN: usize = 4;

/// Why an image was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ImageError {
    /// The region does not start with the magic: no image was written
    /// (erased flash reads 0xFF), or another file was written there.
    Missing,
    /// A format version this build does not read.
    Version {
        /// The version the image states.
        found: u16,
    },
    /// The motion count is 0 or above [`MAX_MOTIONS`].
    MotionCount {
        /// The count the image states.
        count: u16,
    },
    /// The stated length is shorter than the header, directory and
    /// trailer, or longer than the region holding the image.
    Length {
        /// The length the image states \[bytes\].
        stated: u32,
        /// The region's length \[bytes\].
        region: usize,
    },
    /// The reserved header word is not zero.
    Reserved,
    /// The directory's signature was refused.
    Signature(SignatureError),
    /// A directory entry's table lies outside the image, overlaps the one
    /// before, does not start on a 4-byte boundary, or the padding before
    /// it is not zero.
    Entry {
        /// The entry's pin.
        pin: u8,
    },
    /// A table is longer than [`MAX_TABLE_BYTES`]: its selection could not
    /// be checked within the watchdog.
    TableTooLarge {
        /// The entry's pin.
        pin: u8,
        /// Its length \[bytes\].
        bytes: u32,
    },
    /// A table's bytes do not have the SHA-256 the directory states: the
    /// table changed after the image was signed.
    TableDigest {
        /// The entry's pin.
        pin: u8,
    },
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ImageError::Missing => write!(
                f,
                "no library image (the region does not start with CRLI: erased, or never written)"
            ),
            ImageError::Version { found } => {
                write!(f, "library image version {found}, this firmware reads {VERSION}")
            }
            ImageError::MotionCount { count } => write!(
                f,
                "library image with {count} motions, not 1 to {MAX_MOTIONS}"
            ),
            ImageError::Length { stated, region } => write!(
                f,
                "library image length {stated} bytes does not fit its directory or the {region}-byte region"
            ),
            ImageError::Reserved => write!(f, "library image header: reserved word not zero"),
            ImageError::Signature(e) => write!(f, "library image directory: {e}"),
            ImageError::Entry { pin } => write!(
                f,
                "library image entry {pin}: table outside the image, overlapping, or misaligned"
            ),
            ImageError::TableTooLarge { pin, bytes } => write!(
                f,
                "library image entry {pin}: {bytes} bytes, more than the {MAX_TABLE_BYTES} a selection can check within the watchdog"
            ),
            ImageError::TableDigest { pin } => write!(
                f,
                "library image entry {pin}: the table's SHA-256 differs from the signed directory's"
            ),
        }
    }
}

impl core::error::Error for ImageError {}

/// Little-endian u16 at `at`, if the bytes are there.
fn u16_at(bytes: &[u8], at: usize) -> Option<u16> {
    let b = bytes.get(at..at.checked_add(2)?)?;
    Some(u16::from_le_bytes(b.try_into().ok()?))
}

/// Little-endian u32 at `at`, if the bytes are there.
fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

/// The directory's end (d) for `count` motions.
const fn directory_end(count: usize) -> usize {
    // count ≤ MAX_MOTIONS: no overflow
    #[allow(clippy::arithmetic_side_effects)]
    let d = HEADER_LEN + ENTRY_LEN * count;
    d
}

/// A verified image: its tables, in pin order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LibraryImage<'a> {
    /// The image's bytes, [0, L).
    bytes: &'a [u8],
    /// The motion count n.
    count: usize,
}

impl<'a> LibraryImage<'a> {
    /// Checks the image at the start of `region` (the whole flash region:
    /// the image may be shorter): header, the directory's signature against
    /// `trusted`, every entry's bounds and every table's SHA-256. Hashes
    /// every table: at boot, not per tick.
    pub fn parse_verified(region: &'a [u8], trusted: &[PublicKey]) -> Result<Self, ImageError> {
        if region.get(..MAGIC.len()) != Some(&MAGIC[..]) {
            return Err(ImageError::Missing);
        }
        let header = |at| u16_at(region, at).ok_or(ImageError::Missing);
        let version = header(4)?;
        if version != VERSION {
            return Err(ImageError::Version { found: version });
        }
        let count = header(6)?;
        if count == 0 || usize::from(count) > MAX_MOTIONS {
            return Err(ImageError::MotionCount { count });
        }
        let n = usize::from(count);
        let stated = u32_at(region, 8).ok_or(ImageError::Missing)?;
        let length_error = ImageError::Length {
            stated,
            region: region.len(),
        };
        let len = usize::try_from(stated).map_err(|_| length_error)?;
        let d = directory_end(n);
        let signed_end = d.checked_add(TRAILER_LEN).ok_or(length_error)?;
        if len < signed_end {
            return Err(length_error);
        }
        let bytes = region.get(..len).ok_or(length_error)?;
        if u32_at(bytes, 12) != Some(0) {
            return Err(ImageError::Reserved);
        }
        let signed = bytes.get(..signed_end).ok_or(length_error)?;
        signature::verify(signed, trusted).map_err(ImageError::Signature)?;
        let image = LibraryImage { bytes, count: n };
        let mut end = signed_end;
        for pin in 0..count {
            let pin8 = u8::try_from(pin).unwrap_or(u8::MAX);
            let entry = image
                .entry(usize::from(pin))
                .ok_or(ImageError::Entry { pin: pin8 })?;
            // the padding before a table is zero: every byte of [0, L) is
            // covered by the signature, a digest or this check
            let padding_zero = bytes
                .get(end..entry.offset)
                .is_some_and(|p| p.iter().all(|&b| b == 0));
            if !padding_zero || entry.offset % ALIGN != 0 {
                return Err(ImageError::Entry { pin: pin8 });
            }
            if entry.length > MAX_TABLE_BYTES {
                return Err(ImageError::TableTooLarge {
                    pin: pin8,
                    bytes: u32::try_from(entry.length).unwrap_or(u32::MAX),
                });
            }
            let table = entry
                .offset
                .checked_add(entry.length)
                .and_then(|stop| bytes.get(entry.offset..stop))
                .ok_or(ImageError::Entry { pin: pin8 })?;
            if Sha256::digest(table).as_slice() != entry.sha256 {
                return Err(ImageError::TableDigest { pin: pin8 });
            }
            end = entry.offset.saturating_add(entry.length);
        }
        if end != len {
            return Err(length_error);
        }
        Ok(image)
    }

    /// The number of motions.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether the image holds no motion (never, once verified).
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The signed table file at `pin`, if there is one.
    pub fn table(&self, pin: usize) -> Option<&'a [u8]> {
        let e = self.entry(pin)?;
        self.bytes.get(e.offset..e.offset.checked_add(e.length)?)
    }

    /// The signed table files, in pin order.
    pub fn tables(&self) -> impl Iterator<Item = &'a [u8]> + '_ {
        (0..self.count).filter_map(|pin| self.table(pin))
    }

    /// The image's length L \[bytes\].
    pub fn byte_len(&self) -> usize {
        self.bytes.len()
    }

    fn entry(&self, pin: usize) -> Option<Entry<'a>> {
        if pin >= self.count {
            return None;
        }
        let at = HEADER_LEN.checked_add(ENTRY_LEN.checked_mul(pin)?)?;
        let offset = usize::try_from(u32_at(self.bytes, at)?).ok()?;
        let length = usize::try_from(u32_at(self.bytes, at.checked_add(4)?)?).ok()?;
        let sha256 = self
            .bytes
            .get(at.checked_add(8)?..at.checked_add(ENTRY_LEN)?)?;
        Some(Entry {
            offset,
            length,
            sha256,
        })
    }
}

/// One directory entry.
struct Entry<'a> {
    offset: usize,
    length: usize,
    sha256: &'a [u8],
}

/// Encodes the image of `tables` (signed table files, in pin order):
/// header and directory, their trailer from `sign` (given the bytes it
/// signs: [0, d)), the tables. `MotionCount` for none or too many,
/// `Length` for an image beyond 4 GiB.
#[cfg(feature = "alloc")]
pub fn encode(
    tables: &[&[u8]],
    sign: impl FnOnce(&[u8]) -> [u8; TRAILER_LEN],
) -> Result<alloc::vec::Vec<u8>, ImageError> {
    use alloc::vec::Vec;
    let n = tables.len();
    let count = u16::try_from(n)
        .ok()
        .filter(|&c| c > 0 && usize::from(c) <= MAX_MOTIONS)
        .ok_or(ImageError::MotionCount {
            count: u16::try_from(n).unwrap_or(u16::MAX),
        })?;
    let d = directory_end(n);
    let aligned = |x: usize| x.div_ceil(ALIGN).saturating_mul(ALIGN);
    let mut offsets = Vec::with_capacity(n);
    let mut end = d.saturating_add(TRAILER_LEN);
    for t in tables {
        let at = aligned(end);
        offsets.push(at);
        end = at.saturating_add(t.len());
    }
    let too_long = ImageError::Length {
        stated: u32::MAX,
        region: end,
    };
    let word = |x: usize| u32::try_from(x).map_err(|_| too_long);
    let mut out = Vec::with_capacity(end);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&word(end)?.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    for (t, &at) in tables.iter().zip(&offsets) {
        out.extend_from_slice(&word(at)?.to_le_bytes());
        out.extend_from_slice(&word(t.len())?.to_le_bytes());
        out.extend_from_slice(&Sha256::digest(t));
    }
    let trailer = sign(&out);
    out.extend_from_slice(&trailer);
    for (t, &at) in tables.iter().zip(&offsets) {
        out.resize(at, 0);
        out.extend_from_slice(t);
    }
    Ok(out)
}
