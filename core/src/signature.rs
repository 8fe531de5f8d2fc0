//! Signed tables (`core/FORMAT.md` "Signature"): a table file is the table
//! (its CRC included) followed by a 100-byte trailer — the signer's Ed25519
//! public key (32 bytes), the Ed25519 signature of the table's bytes
//! (64 bytes, RFC 8032 §5.1.7, checked strictly: canonical encodings, no
//! small-order points, S below the group order) and the magic `CRSG`.
//!
//! The CRC protects a table against corruption; the signature against a
//! table the bake did not make. [`verify`] checks the signature against the
//! keys the caller trusts (the firmware's and the simulator's are built in:
//! the [`DEVELOPMENT_KEY`] unless the build was given a production key) and
//! returns the table's bytes for [`MotionTable::parse`](crate::MotionTable::parse).
//! It hashes the whole table (SHA-512), so the firmware runs it at boot and
//! at selection, never per tick.
//!
//! ```
//! use crane_core::signature::{self, DEVELOPMENT_KEY};
//! use crane_core::MotionTable;
//!
//! let file = include_bytes!("../../motions/library/parabola.bin");
//! let table = MotionTable::parse(signature::verify(file, &[DEVELOPMENT_KEY])?)?;
//! assert_eq!(table.name(), "parabola");
//! // one flipped bit in the table: the signature no longer verifies
//! let mut changed = file.to_vec();
//! changed[400] ^= 1;
//! assert_eq!(
//!     signature::verify(&changed, &[DEVELOPMENT_KEY]),
//!     Err(signature::SignatureError::BadSignature)
//! );
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```

use core::fmt;

use crate::{MotionTable, TableError};

/// The trailer's last four bytes.
pub const MAGIC: [u8; 4] = *b"CRSG";

/// An Ed25519 public key's length \[bytes\].
pub const PUBLIC_KEY_LEN: usize = 32;

/// An Ed25519 signature's length \[bytes\].
pub const SIGNATURE_LEN: usize = 64;

/// The trailer after the table: public key, signature, magic \[bytes\].
pub const TRAILER_LEN: usize = PUBLIC_KEY_LEN + SIGNATURE_LEN + MAGIC.len();

/// An Ed25519 public key a build trusts to sign tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PublicKey(pub [u8; PUBLIC_KEY_LEN]);

impl PublicKey {
    /// Whether the bytes are a usable Ed25519 public key: the canonical
    /// encoding of a curve point that is not of small order.
    pub fn is_valid(&self) -> bool {
        curve25519_dalek::edwards::CompressedEdwardsY(self.0)
            .decompress_rfc8032()
            .is_some_and(|p| !p.is_small_order())
    }

    /// The key's first four bytes, as errors and logs name it.
    pub fn prefix(&self) -> [u8; 4] {
        let [a, b, c, d, ..] = self.0;
        [a, b, c, d]
    }
}

/// Why a key's text (a key file, or a `CRANE_PRODUCTION_PUBLIC_KEY` value)
/// was refused by [`key_from_text`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyTextError {
    /// Only blank lines and `#` comments.
    NoKeyLine,
    /// More than one line that is neither blank nor a comment.
    SeveralKeyLines,
    /// The key line is not 64 hex digits (its length in characters).
    NotHex {
        /// The key line's length \[characters\].
        chars: usize,
    },
}

impl fmt::Display for KeyTextError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyTextError::NoKeyLine => write!(f, "no key line"),
            KeyTextError::SeveralKeyLines => write!(f, "more than one key line"),
            KeyTextError::NotHex { chars } => write!(
                f,
                "the key line has {chars} characters; a key is 64 hex digits"
            ),
        }
    }
}

impl core::error::Error for KeyTextError {}

/// The 32 bytes of a key's text: one line of 64 hex digits (an Ed25519
/// secret seed or public key), blank lines and lines starting with `#`
/// skipped, the line trimmed. The format of `keys/*.txt` and of
/// `CRANE_PRODUCTION_PUBLIC_KEY`.
pub fn key_from_text(text: &str) -> Result<[u8; 32], KeyTextError> {
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    let line = lines.next().ok_or(KeyTextError::NoKeyLine)?;
    if lines.next().is_some() {
        return Err(KeyTextError::SeveralKeyLines);
    }
    let not_hex = KeyTextError::NotHex {
        chars: line.chars().count(),
    };
    // every byte a hex digit first: `from_str_radix` alone would take "+f"
    if line.len() != 64 || !line.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(not_hex);
    }
    let mut key = [0u8; 32];
    for (byte, pair) in key.iter_mut().zip(line.as_bytes().chunks(2)) {
        let digits = core::str::from_utf8(pair).map_err(|_| not_hex)?;
        *byte = u8::from_str_radix(digits, 16).map_err(|_| not_hex)?;
    }
    Ok(key)
}

/// The DEVELOPMENT key's public half: the key CI, the tests and the
/// simulator sign with. Its secret half is committed on purpose
/// (`keys/development-signing-key.txt`), so anyone can sign with it: a
/// production firmware (built with `CRANE_PRODUCTION_PUBLIC_KEY`) does not
/// trust it and refuses its tables with
/// [`SignatureError::DevelopmentKey`].
pub const DEVELOPMENT_KEY: PublicKey = PublicKey([
    0x8f, 0x56, 0x87, 0x0e, 0x4a, 0xcf, 0x6b, 0xbd, 0xcc, 0x8f, 0x45, 0xf2, 0xdf, 0x8a, 0xb2, 0x32,
    0x92, 0x8b, 0xbd, 0x9d, 0xbe, 0xc8, 0x60, 0x56, 0xd5, 0xb4, 0xc9, 0xb1, 0x29, 0x5f, 0x71, 0xa3,
]);

/// Why a table file's signature was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SignatureError {
    /// The file does not end in a signature trailer: a table encoded but
    /// never signed, or a file cut short.
    Unsigned,
    /// Signed with the development key, which this build does not trust (a
    /// production firmware or simulator).
    DevelopmentKey,
    /// Signed with a key this build does not trust (its first four bytes).
    UnknownKey {
        /// The signer's key, first four bytes.
        key: [u8; 4],
    },
    /// The signature does not verify with the key it names: a byte of the
    /// table or the trailer changed after signing, or a forged signature.
    BadSignature,
}

impl fmt::Display for SignatureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SignatureError::Unsigned => {
                write!(f, "the table is not signed (no signature trailer)")
            }
            SignatureError::DevelopmentKey => write!(
                f,
                "the table is signed with the development key, which this production build does not trust"
            ),
            SignatureError::UnknownKey { key: [a, b, c, d] } => write!(
                f,
                "the table is signed with key {a:02x}{b:02x}{c:02x}{d:02x}…, which this build does not trust"
            ),
            SignatureError::BadSignature => write!(
                f,
                "the table's signature does not verify (changed after signing, or forged)"
            ),
        }
    }
}

impl core::error::Error for SignatureError {}

/// A table file taken apart (nothing verified yet).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignedTable<'a> {
    /// The table's bytes, CRC included.
    pub table: &'a [u8],
    /// The signer's public key, as the trailer states it.
    pub key: PublicKey,
    /// The signature.
    pub signature: [u8; SIGNATURE_LEN],
}

/// Takes a table file apart: [`SignatureError::Unsigned`] if it does not
/// end in a trailer. Checks nothing else.
pub fn split(file: &[u8]) -> Result<SignedTable<'_>, SignatureError> {
    let cut = file
        .len()
        .checked_sub(TRAILER_LEN)
        .ok_or(SignatureError::Unsigned)?;
    let (table, trailer) = file.split_at_checked(cut).ok_or(SignatureError::Unsigned)?;
    let (key, rest) = trailer
        .split_first_chunk::<PUBLIC_KEY_LEN>()
        .ok_or(SignatureError::Unsigned)?;
    let (signature, magic) = rest
        .split_first_chunk::<SIGNATURE_LEN>()
        .ok_or(SignatureError::Unsigned)?;
    if magic != MAGIC {
        return Err(SignatureError::Unsigned);
    }
    Ok(SignedTable {
        table,
        key: PublicKey(*key),
        signature: *signature,
    })
}

/// Verifies a table file's signature against the keys the caller trusts
/// and returns the table's bytes (for [`MotionTable::parse`](crate::MotionTable::parse)).
/// The signer's key must be one of `trusted`; the development key when it
/// is not is named as such.
pub fn verify<'a>(file: &'a [u8], trusted: &[PublicKey]) -> Result<&'a [u8], SignatureError> {
    let signed = split(file)?;
    if !trusted.contains(&signed.key) {
        return Err(if signed.key == DEVELOPMENT_KEY {
            SignatureError::DevelopmentKey
        } else {
            SignatureError::UnknownKey {
                key: signed.key.prefix(),
            }
        });
    }
    if !equation_holds(&signed) {
        return Err(SignatureError::BadSignature);
    }
    Ok(signed.table)
}

/// RFC 8032 §5.1.7 verification, strict: A and R decode and are not of
/// small order, S is canonical, and [S]B − [k]A encodes to R's bytes, with
/// k = SHA-512(R ‖ A ‖ M) mod ℓ.
#[inline(never)]
fn equation_holds(signed: &SignedTable<'_>) -> bool {
    use curve25519_dalek::edwards::{CompressedEdwardsY, EdwardsPoint};
    use curve25519_dalek::scalar::Scalar;
    use sha2::{Digest, Sha512};
    let Some(a) = CompressedEdwardsY(signed.key.0).decompress_rfc8032() else {
        return false;
    };
    let (r_bytes, s_bytes) = signed.signature.split_at(32);
    let (Ok(r_bytes), Ok(s_bytes)) = (<[u8; 32]>::try_from(r_bytes), <[u8; 32]>::try_from(s_bytes))
    else {
        return false;
    };
    let Some(r) = CompressedEdwardsY(r_bytes).decompress_rfc8032() else {
        return false;
    };
    if a.is_small_order() || r.is_small_order() {
        return false;
    }
    let Some(s) = Option::<Scalar>::from(Scalar::from_canonical_bytes(s_bytes)) else {
        return false;
    };
    let mut h = Sha512::new();
    h.update(r_bytes);
    h.update(signed.key.0);
    h.update(signed.table);
    let k = Scalar::from_bytes_mod_order_wide(&h.finalize().into());
    // point operations in the curve group (field arithmetic mod 2^255 − 19
    // inside), not integer arithmetic that could overflow
    #[allow(clippy::arithmetic_side_effects)]
    let expected = EdwardsPoint::mul_base(&s) - a * k;
    expected.compress().0 == r_bytes
}

/// The trailer that signs `table` with `key` and `signature` (the signing
/// itself is the host's: `crane-sim`'s bake holds the secret key).
pub fn trailer(key: &PublicKey, signature: &[u8; SIGNATURE_LEN]) -> [u8; TRAILER_LEN] {
    let mut out = [0u8; TRAILER_LEN];
    let (k, rest) = out.split_at_mut(PUBLIC_KEY_LEN);
    k.copy_from_slice(&key.0);
    let (s, m) = rest.split_at_mut(SIGNATURE_LEN);
    s.copy_from_slice(signature);
    m.copy_from_slice(&MAGIC);
    out
}

/// Why a table file was refused: its signature, or the table it signs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SignedTableError {
    /// The signature was refused.
    Signature(SignatureError),
    /// The signature verifies but the table does not parse (a buggy bake,
    /// or a flash bit flip after the boot check).
    Table(TableError),
}

impl fmt::Display for SignedTableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SignedTableError::Signature(e) => e.fmt(f),
            SignedTableError::Table(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for SignedTableError {}

/// [`verify`], then [`MotionTable::parse`] of the table it signs.
pub fn parse_verified<'a>(
    file: &'a [u8],
    trusted: &[PublicKey],
) -> Result<MotionTable<'a>, SignedTableError> {
    let table = verify(file, trusted).map_err(SignedTableError::Signature)?;
    MotionTable::parse(table).map_err(SignedTableError::Table)
}

/// [`MotionTable::parse`] of the table a file signs, the signature not
/// verified: for a file whose signature was verified before (the board's
/// boot check), the CRC and every value checked again.
pub fn parse_unverified(file: &[u8]) -> Result<MotionTable<'_>, SignedTableError> {
    let signed = split(file).map_err(SignedTableError::Signature)?;
    MotionTable::parse(signed.table).map_err(SignedTableError::Table)
}
