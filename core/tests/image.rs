//! The library image (FORMAT.md "Library image"): the header fields where
//! the format puts them, a round trip of the committed library, every
//! refusal with its own error, and a property: every byte of [0, L)
//! changed is refused, bytes of the region after the image are not read.

use crane_core::image::{
    self, ImageError, LibraryImage, ENTRY_LEN, HEADER_LEN, MAX_MOTIONS, MAX_TABLE_BYTES,
};
use crane_core::signature::{trailer, PublicKey, SignatureError, DEVELOPMENT_KEY, TRAILER_LEN};
use ed25519_dalek::{Signer as _, SigningKey};
use proptest::prelude::*;

const TABLES: [&[u8]; 4] = [
    include_bytes!("../../motions/library/circle.bin"),
    include_bytes!("../../motions/library/parabola-trim.bin"),
    include_bytes!("../../motions/library/parabola.bin"),
    include_bytes!("../../motions/library/pile-to-bunk.bin"),
];

fn key(seed: u8) -> SigningKey {
    SigningKey::from_bytes(&[seed; 32])
}

fn public(key: &SigningKey) -> PublicKey {
    PublicKey(key.verifying_key().to_bytes())
}

fn signer(key: &SigningKey) -> impl FnOnce(&[u8]) -> [u8; TRAILER_LEN] + '_ {
    move |d: &[u8]| trailer(&public(key), &key.sign(d).to_bytes())
}

fn encoded(tables: &[&[u8]], key: &SigningKey) -> Vec<u8> {
    image::encode(tables, signer(key)).unwrap()
}

/// The directory's end and the first table's offset for `n` motions.
fn layout(n: usize) -> (usize, usize) {
    let d = HEADER_LEN + ENTRY_LEN * n;
    (d, (d + TRAILER_LEN).div_ceil(4) * 4)
}

fn u32_at(b: &[u8], at: usize) -> usize {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize
}

/// Re-signs the directory of `img` with `key` after `edit` changed it.
fn resigned(mut img: Vec<u8>, key: &SigningKey, edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    edit(&mut img);
    let n = u16::from_le_bytes([img[6], img[7]]) as usize;
    let (d, _) = layout(n);
    let t = trailer(&public(key), &key.sign(&img[..d]).to_bytes());
    img[d..d + TRAILER_LEN].copy_from_slice(&t);
    img
}

#[test]
fn the_header_and_directory_are_where_the_format_puts_them() {
    let k = key(7);
    let img = encoded(&TABLES, &k);
    assert_eq!(&img[0..4], b"CRLI");
    assert_eq!(u16::from_le_bytes([img[4], img[5]]), 1);
    assert_eq!(u16::from_le_bytes([img[6], img[7]]), 4);
    assert_eq!(u32_at(&img, 8), img.len());
    assert_eq!(u32_at(&img, 12), 0);
    let (d, first) = layout(4);
    assert_eq!(&img[d + 96..d + 100], b"CRSG");
    let mut end = d + TRAILER_LEN;
    for (pin, t) in TABLES.iter().enumerate() {
        let at = HEADER_LEN + ENTRY_LEN * pin;
        let (offset, length) = (u32_at(&img, at), u32_at(&img, at + 4));
        assert_eq!(offset % 4, 0);
        assert!(
            offset >= end && offset < end + 4,
            "tables back to back, padded to 4"
        );
        if pin == 0 {
            assert_eq!(offset, first);
        }
        assert_eq!(length, t.len());
        assert_eq!(&img[offset..offset + length], *t);
        end = offset + length;
    }
    assert_eq!(end, img.len());
}

#[test]
fn the_committed_library_round_trips_in_pin_order() {
    let k = key(7);
    let img = encoded(&TABLES, &k);
    // the flash region is longer than the image, and erased after it
    let mut region = img.clone();
    region.resize(896 * 1024, 0xff);
    let lib = LibraryImage::parse_verified(&region, &[DEVELOPMENT_KEY, public(&k)]).unwrap();
    assert_eq!(lib.len(), 4);
    assert_eq!(lib.byte_len(), img.len());
    assert_eq!(lib.tables().collect::<Vec<_>>(), TABLES.to_vec());
    assert_eq!(lib.table(4), None);
}

#[test]
fn each_refusal_has_its_own_error() {
    let k = key(7);
    let trusted = [public(&k)];
    let img = encoded(&TABLES[..2], &k);
    let (d, first) = layout(2);
    let refused = |bytes: &[u8]| LibraryImage::parse_verified(bytes, &trusted).err();
    assert_eq!(refused(&[0xff; 4096]), Some(ImageError::Missing));
    assert_eq!(refused(&[0; 4096]), Some(ImageError::Missing));
    assert_eq!(refused(b"CRL"), Some(ImageError::Missing));
    let mut v = img.clone();
    v[4] = 2;
    assert_eq!(refused(&v), Some(ImageError::Version { found: 2 }));
    for count in [0u16, MAX_MOTIONS as u16 + 1] {
        let mut v = img.clone();
        v[6..8].copy_from_slice(&count.to_le_bytes());
        assert_eq!(refused(&v), Some(ImageError::MotionCount { count }));
    }
    // cut short: the stated length is beyond the region
    let cut = &img[..img.len() - 1];
    assert_eq!(
        refused(cut),
        Some(ImageError::Length {
            stated: img.len() as u32,
            region: img.len() - 1
        })
    );
    let mut v = img.clone();
    v[12] = 1;
    assert_eq!(refused(&v), Some(ImageError::Reserved));
    // the directory changed after signing (two pins swapped, not re-signed)
    let mut v = img.clone();
    let (a, b) = (HEADER_LEN, HEADER_LEN + ENTRY_LEN);
    let first_entry: Vec<u8> = v[a..b].to_vec();
    v.copy_within(b..b + ENTRY_LEN, a);
    v[b..b + ENTRY_LEN].copy_from_slice(&first_entry);
    assert_eq!(
        refused(&v),
        Some(ImageError::Signature(SignatureError::BadSignature))
    );
    // signed by a key the build does not trust, or the development key
    assert_eq!(
        LibraryImage::parse_verified(&img, &[DEVELOPMENT_KEY]).err(),
        Some(ImageError::Signature(SignatureError::UnknownKey {
            key: public(&k).prefix()
        }))
    );
    // a table byte changed after the image was signed
    let mut v = img.clone();
    v[first + 1000] ^= 1;
    assert_eq!(refused(&v), Some(ImageError::TableDigest { pin: 0 }));
    // entries the signer got wrong: misaligned, overlapping, outside
    let entry1 = HEADER_LEN + ENTRY_LEN;
    let misaligned = resigned(img.clone(), &k, |v| {
        let o = u32_at(v, entry1) as u32 + 1;
        v[entry1..entry1 + 4].copy_from_slice(&o.to_le_bytes());
    });
    assert_eq!(refused(&misaligned), Some(ImageError::Entry { pin: 1 }));
    let overlapping = resigned(img.clone(), &k, |v| {
        v[entry1..entry1 + 4].copy_from_slice(&(first as u32).to_le_bytes());
    });
    assert_eq!(refused(&overlapping), Some(ImageError::Entry { pin: 1 }));
    let outside = resigned(img.clone(), &k, |v| {
        let l = u32_at(v, entry1 + 4) as u32 + 4;
        v[entry1 + 4..entry1 + 8].copy_from_slice(&l.to_le_bytes());
    });
    assert_eq!(refused(&outside), Some(ImageError::Entry { pin: 1 }));
    // a stated length past the last table
    let longer = resigned(img.clone(), &k, |v| {
        let l = v.len() as u32 + 4;
        v[8..12].copy_from_slice(&l.to_le_bytes());
        v.extend_from_slice(&[0; 4]);
    });
    assert!(matches!(refused(&longer), Some(ImageError::Length { .. })));
    // padding that is not zero
    let pad = d + TRAILER_LEN;
    if pad < first {
        let mut v = img.clone();
        v[pad] = 1;
        assert_eq!(refused(&v), Some(ImageError::Entry { pin: 0 }));
    }
    assert_eq!(refused(&img), None);
}

/// A table the selection could not check within the watchdog is refused
/// by the board, whoever made the image; one at the bound is not.
#[test]
fn a_table_over_the_selection_bound_is_refused() {
    let k = key(7);
    let at_bound = vec![0x5a; MAX_TABLE_BYTES];
    let over = vec![0x5a; MAX_TABLE_BYTES + 1];
    let ok = encoded(&[TABLES[2], &at_bound], &k);
    assert!(LibraryImage::parse_verified(&ok, &[public(&k)]).is_ok());
    let img = encoded(&[TABLES[2], &over], &k);
    assert_eq!(
        LibraryImage::parse_verified(&img, &[public(&k)]).err(),
        Some(ImageError::TableTooLarge {
            pin: 1,
            bytes: MAX_TABLE_BYTES as u32 + 1
        })
    );
}

#[test]
fn encode_refuses_no_table_and_too_many() {
    let k = key(7);
    assert_eq!(
        image::encode(&[], signer(&k)).err(),
        Some(ImageError::MotionCount { count: 0 })
    );
    let nine = [TABLES[2]; MAX_MOTIONS + 1];
    assert_eq!(
        image::encode(&nine, signer(&k)).err(),
        Some(ImageError::MotionCount { count: 9 })
    );
    assert!(image::encode(&nine[..MAX_MOTIONS], signer(&k)).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn any_byte_of_the_image_changed_is_refused(at in 0usize..67_000, bit in 0u8..8, tail in 0usize..64) {
        let k = key(3);
        let trusted = [public(&k)];
        // the parabola alone: 67 kB, so every byte offset is reachable
        let img = encoded(&TABLES[2..3], &k);
        let at = at % img.len();
        let mut region = img.clone();
        region.resize(img.len() + 64, 0xff);
        region[at] ^= 1 << bit;
        prop_assert!(LibraryImage::parse_verified(&region, &trusted).is_err(), "byte {} bit {}", at, bit);
        // after the image: not read
        region[at] ^= 1 << bit;
        region[img.len() + tail] ^= 1 << bit;
        prop_assert!(LibraryImage::parse_verified(&region, &trusted).is_ok());
    }
}
