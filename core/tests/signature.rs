//! Table signatures: crane-core's Ed25519 verification against RFC 8032's
//! test vectors and against ed25519-dalek's `verify_strict` (the reference
//! implementation) on random keys, tables and mutations; every refusal
//! with its own error; the committed library verifies with the
//! development key and its mutants do not.

use crane_core::signature::{
    self, parse_verified, split, trailer, PublicKey, SignatureError, SignedTableError,
    DEVELOPMENT_KEY, TRAILER_LEN,
};
use crane_core::TableError;
use ed25519_dalek::{Signer as _, SigningKey};
use proptest::prelude::*;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn signed(key: &SigningKey, table: &[u8]) -> Vec<u8> {
    let public = PublicKey(key.verifying_key().to_bytes());
    let mut file = table.to_vec();
    file.extend_from_slice(&trailer(&public, &key.sign(table).to_bytes()));
    file
}

/// RFC 8032 §7.1, tests 1–3: secret key, public key, message, signature.
const RFC8032: [(&str, &str, &str, &str); 3] = [
    (
        "9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60",
        "d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a",
        "",
        "e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39701cf9b46bd25bf5f0595bbe24655141438e7a100b",
    ),
    (
        "4ccd089b28ff96da9db6c346ec114e0f5b8a319f35aba624da8cf6ed4fb8a6fb",
        "3d4017c3e843895a92b70aa74d1b7ebc9c982ccf2ec4968cc0cd55f12af4660c",
        "72",
        "92a009a9f0d4cab8720e820b5f642540a2b27b5416503f8fb3762223ebdb69da085ac1e43e15996e458f3613d0f11d8c387b2eaeb4302aeeb00d291612bb0c00",
    ),
    (
        "c5aa8df43f9f837bedb7442f31dcb7b166d38535076f094b85ce3a2e0b4458f7",
        "fc51cd8e6218a1a38da47ed00230f0580816ed13ba3303ac5deb911548908025",
        "af82",
        "6291d657deec24024827e69c3abe01a30ce548a284743a445e3680d7db5ac3ac18ff9b538d16f290ae67f760984dc6594a7c15e9716ed28dc027beceea1ec40a",
    ),
];

#[test]
fn rfc_8032_test_vectors_verify_and_their_mutants_do_not() {
    for (secret, public, message, sig) in RFC8032 {
        let key = SigningKey::from_bytes(&hex(secret).try_into().unwrap());
        assert_eq!(key.verifying_key().to_bytes().to_vec(), hex(public));
        assert_eq!(key.sign(&hex(message)).to_bytes().to_vec(), hex(sig));
        let public = PublicKey(hex(public).try_into().unwrap());
        let mut file = hex(message);
        file.extend_from_slice(&trailer(&public, &hex(sig).try_into().unwrap()));
        assert_eq!(signature::verify(&file, &[public]), Ok(&hex(message)[..]));
        // every bit of the signature matters
        for bit in 0..512 {
            let mut f = file.clone();
            let at = f.len() - TRAILER_LEN + 32 + bit / 8;
            f[at] ^= 1 << (bit % 8);
            assert_eq!(
                signature::verify(&f, &[public]),
                Err(SignatureError::BadSignature),
                "bit {bit}"
            );
        }
    }
}

/// S + ℓ (the same point equation, a non-canonical scalar) is refused, as
/// RFC 8032 §5.1.7 requires and `verify_strict` does.
#[test]
fn a_non_canonical_scalar_is_refused() {
    let key = SigningKey::from_bytes(&[3; 32]);
    let mut file = signed(&key, b"table");
    // ℓ = 2^252 + 27742317777372353535851937790883648493, little-endian
    let l = hex("edd3f55c1a631258d69cf7a2def9de1400000000000000000000000000000010");
    let s_at = file.len() - TRAILER_LEN + 32 + 32;
    let mut carry = 0u16;
    for i in 0..32 {
        let v = u16::from(file[s_at + i]) + u16::from(l[i]) + carry;
        file[s_at + i] = v as u8;
        carry = v >> 8;
    }
    let public = PublicKey(key.verifying_key().to_bytes());
    assert_eq!(
        signature::verify(&file, &[public]),
        Err(SignatureError::BadSignature)
    );
}

#[test]
fn each_refusal_has_its_own_error() {
    let key = SigningKey::from_bytes(&[9; 32]);
    let public = PublicKey(key.verifying_key().to_bytes());
    let table = b"CRMT: the signature covers whatever bytes the table has".to_vec();
    let file = signed(&key, &table);
    assert_eq!(signature::verify(&file, &[public]), Ok(&table[..]));
    assert_eq!(split(&file).unwrap().key, public);
    // no trailer, or one cut short
    assert_eq!(
        signature::verify(&table, &[public]),
        Err(SignatureError::Unsigned)
    );
    assert_eq!(
        signature::verify(&file[..file.len() - 1], &[public]),
        Err(SignatureError::Unsigned)
    );
    assert_eq!(
        signature::verify(&[], &[public]),
        Err(SignatureError::Unsigned)
    );
    // another key's table
    assert_eq!(
        signature::verify(&file, &[DEVELOPMENT_KEY]),
        Err(SignatureError::UnknownKey {
            key: public.prefix()
        })
    );
    // nothing trusted
    assert!(signature::verify(&file, &[]).is_err());
    // the trailer names a trusted key but the signature is another key's
    let mut forged = file.clone();
    let at = forged.len() - TRAILER_LEN;
    forged[at..at + 32].copy_from_slice(&DEVELOPMENT_KEY.0);
    assert_eq!(
        signature::verify(&forged, &[DEVELOPMENT_KEY]),
        Err(SignatureError::BadSignature)
    );
    // the development key's table on a production build
    assert_eq!(
        signature::verify(&forged, &[public]),
        Err(SignatureError::DevelopmentKey)
    );
    // a signed table that does not parse
    assert!(matches!(
        parse_verified(&file, &[public]),
        Err(SignedTableError::Table(
            TableError::UnsupportedVersion { .. }
        ))
    ));
}

#[test]
fn the_committed_library_is_signed_with_the_development_key() {
    let file = include_bytes!("../../motions/library/circle.bin");
    assert!(parse_verified(file, &[DEVELOPMENT_KEY]).is_ok());
    let mut flipped = file.to_vec();
    flipped[2000] ^= 0x08;
    assert_eq!(
        parse_verified(&flipped, &[DEVELOPMENT_KEY]).err(),
        Some(SignedTableError::Signature(SignatureError::BadSignature))
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// On random keys, tables and one flipped byte anywhere (or none),
    /// crane-core accepts exactly what ed25519-dalek's verify_strict does.
    #[test]
    fn agrees_with_ed25519_dalek(
        seed in any::<[u8; 32]>(),
        table in proptest::collection::vec(any::<u8>(), 0..300),
        flip in proptest::option::of((any::<prop::sample::Index>(), 1u8..=255)),
    ) {
        let key = SigningKey::from_bytes(&seed);
        let public = PublicKey(key.verifying_key().to_bytes());
        let mut file = signed(&key, &table);
        if let Some((at, mask)) = flip {
            let i = at.index(file.len());
            file[i] ^= mask;
        }
        let ours = signature::verify(&file, &[public]);
        let reference = split(&file).map(|s| {
            ed25519_dalek::VerifyingKey::from_bytes(&s.key.0)
                .and_then(|k| k.verify_strict(s.table, &ed25519_dalek::Signature::from_bytes(&s.signature)))
                .is_ok()
                && s.key == public
        });
        match (ours, reference) {
            (Ok(t), Ok(true)) => prop_assert_eq!(t, &table[..]),
            (Err(_), Ok(false)) | (Err(SignatureError::Unsigned), Err(_)) => {}
            (o, r) => prop_assert!(false, "crane-core {:?}, ed25519-dalek {:?}", o, r),
        }
    }
}

#[test]
fn public_keys_are_checked_for_being_curve_points() {
    assert!(DEVELOPMENT_KEY.is_valid());
    let mut one = [0u8; 32];
    one[0] = 1;
    // y = 1 is the identity: small order
    assert!(!PublicKey(one).is_valid());
    // y = p (non-canonical) is refused
    let p = hex("edffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff7f");
    assert!(!PublicKey(p.try_into().unwrap()).is_valid());
}
