//! Table signatures on the host (`core/FORMAT.md` "Signature"): the bake
//! signs every table it writes, and every command that reads a table file
//! verifies it against the keys this build trusts before it parses it.
//!
//! Keys:
//! - the DEVELOPMENT key (`keys/development-signing-key.txt`, committed on
//!   purpose): the bake's default, trusted by a default build;
//! - a production key: its secret half given to the bake with
//!   `--signing-key FILE` from outside the repo, its public half to the
//!   build as `CRANE_PRODUCTION_PUBLIC_KEY` (64 hex digits). A build given
//!   one trusts only it, as the firmware built with it does
//!   (`keys/README.md`).
//!
//! A key file holds the 32-byte Ed25519 secret key (the RFC 8032 seed) as 64
//! hex digits on one line; lines starting with `#` are comments.

use std::path::Path;

use crane_core::signature::{self, PublicKey, DEVELOPMENT_KEY, SIGNATURE_LEN};
use ed25519_dalek::Signer as _;

use crate::error::{read_file, SimError};

/// The committed development key's file, built in.
const DEVELOPMENT_KEY_FILE: &str = include_str!("../../../keys/development-signing-key.txt");

/// The production public key this build was given
/// (`CRANE_PRODUCTION_PUBLIC_KEY` at build time), if any.
const PRODUCTION_PUBLIC_KEY: Option<&str> = option_env!("CRANE_PRODUCTION_PUBLIC_KEY");

/// A secret key the bake signs tables with.
pub struct SigningKey {
    key: ed25519_dalek::SigningKey,
    /// Where it came from, for messages.
    pub source: String,
}

/// Names the key by its public half and source, never its secret.
impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningKey")
            .field("public", &self.public_hex())
            .field("source", &self.source)
            .finish_non_exhaustive()
    }
}

impl SigningKey {
    /// The committed development key.
    pub fn development() -> Result<SigningKey, SimError> {
        let seed = signature::key_from_text(DEVELOPMENT_KEY_FILE).map_err(|why| {
            SimError::Invalid(format!(
                "keys/development-signing-key.txt (built in) is not a key: {why}"
            ))
        })?;
        Ok(SigningKey {
            key: ed25519_dalek::SigningKey::from_bytes(&seed),
            source: "the development key".into(),
        })
    }

    /// A key file (one line of 64 hex digits; `#` comments).
    pub fn read(path: &Path) -> Result<SigningKey, SimError> {
        let text = crane_motions::input::read_text(path)
            .map_err(crate::error::file_error(path, "cannot read"))?;
        let seed = signature::key_from_text(&text).map_err(|why| {
            SimError::Invalid(format!("{}: not a signing key: {why}", path.display()))
        })?;
        Ok(SigningKey {
            key: ed25519_dalek::SigningKey::from_bytes(&seed),
            source: path.display().to_string(),
        })
    }

    /// A new key from the operating system's random source, its secret
    /// half written to `path` (which must not exist; mode 0600 on Unix).
    pub fn generate(path: &Path) -> Result<SigningKey, SimError> {
        use rand::RngCore as _;
        use std::io::Write as _;
        let mut seed = [0u8; 32];
        rand::rngs::OsRng
            .try_fill_bytes(&mut seed)
            .map_err(|e| SimError::Invalid(format!("no random source for a new key: {e}")))?;
        let key = ed25519_dalek::SigningKey::from_bytes(&seed);
        let hex = crate::build::digest::hex(&seed);
        let text = format!(
            "# crane table-signing key (Ed25519 secret key, RFC 8032 seed, hex),\n\
             # made by `crane-sim keygen`; public key {}\n{hex}\n",
            public_hex(&PublicKey(key.verifying_key().to_bytes()))
        );
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
        let mut file = options
            .open(path)
            .map_err(crate::error::file_error(path, "cannot create"))?;
        file.write_all(text.as_bytes())
            .and_then(|()| file.sync_all())
            .map_err(crate::error::file_error(path, "cannot write"))?;
        Ok(SigningKey {
            key,
            source: path.display().to_string(),
        })
    }

    /// The public half as 64 hex digits.
    pub fn public_hex(&self) -> String {
        public_hex(&self.public())
    }

    /// The key's public half.
    pub fn public(&self) -> PublicKey {
        PublicKey(self.key.verifying_key().to_bytes())
    }

    /// Whether this is the development key.
    pub fn is_development(&self) -> bool {
        self.public() == DEVELOPMENT_KEY
    }

    /// `table` followed by its signature trailer.
    pub fn sign(&self, table: &[u8]) -> Vec<u8> {
        let signature: [u8; SIGNATURE_LEN] = self.key.sign(table).to_bytes();
        let mut file = table.to_vec();
        file.extend_from_slice(&signature::trailer(&self.public(), &signature));
        file
    }
}

/// A public key as 64 hex digits.
pub fn public_hex(key: &PublicKey) -> String {
    crate::build::digest::hex(&key.0)
}

/// The keys this build trusts: the production key it was built with, or
/// else the development key.
pub fn trusted_keys() -> Result<Vec<PublicKey>, SimError> {
    trusted_keys_for(PRODUCTION_PUBLIC_KEY)
}

/// The keys a build given `production` (the CRANE_PRODUCTION_PUBLIC_KEY
/// value, if any) trusts.
fn trusted_keys_for(production: Option<&str>) -> Result<Vec<PublicKey>, SimError> {
    match production {
        None => Ok(vec![DEVELOPMENT_KEY]),
        Some(hex) => signature::key_from_text(hex)
            .map_err(|e| e.to_string())
            .and_then(|k| {
                let key = PublicKey(k);
                key.is_valid()
                    .then_some(vec![key])
                    .ok_or_else(|| "not an Ed25519 curve point".to_string())
            })
            .map_err(|why| {
                SimError::Invalid(format!(
                    "this build's CRANE_PRODUCTION_PUBLIC_KEY is not a public key: {why}"
                ))
            }),
    }
}

/// The table inside a signed table file, once its signature verifies with
/// a key this build trusts; `path` names the file in the error.
pub fn verified_table(file: &[u8], path: &Path) -> Result<Vec<u8>, SimError> {
    let trusted = trusted_keys()?;
    signature::verify(file, &trusted)
        .map(<[u8]>::to_vec)
        .map_err(|e| SimError::Table {
            path: path.display().to_string(),
            message: match e {
                signature::SignatureError::Unsigned => format!(
                    "{e}: re-bake it (crane-sim bake, crane-sim library), which signs every table"
                ),
                _ => e.to_string(),
            },
        })
}

/// Reads a signed table file and returns its table, verified.
pub fn read_table(path: &Path) -> Result<Vec<u8>, SimError> {
    verified_table(&read_file(path)?, path)
}

/// The table `NAME.bin` from the first of `folders` that has it (the
/// library, then the reference tables), its signature verified
/// ([`read_table`]); when none has it, the error names the
/// file in the first folder.
pub fn find_table(folders: &[&std::path::Path], name: &str) -> Result<Vec<u8>, SimError> {
    let file = format!("{name}.bin");
    let path = folders
        .iter()
        .map(|f| f.join(&file))
        .find(|p| p.is_file())
        .or_else(|| folders.first().map(|f| f.join(&file)))
        .unwrap_or_else(|| file.clone().into());
    read_table(&path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crane_core::signature::SignatureError;

    /// The committed development key file holds the secret half of the
    /// public key crane-core builds in.
    #[test]
    fn the_development_key_file_matches_the_built_in_public_key() {
        assert!(SigningKey::development().unwrap().is_development());
    }

    /// RFC 8032 §7.1, test 1: the empty message's signature under its
    /// secret key (an independent check of the signing this module does).
    #[test]
    fn signs_as_rfc_8032_test_1() {
        let key = ed25519_dalek::SigningKey::from_bytes(
            &signature::key_from_text(
                "9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60",
            )
            .unwrap(),
        );
        let sig = key.sign(b"").to_bytes();
        let hex = crate::build::digest::hex(&sig);
        assert_eq!(
            hex,
            "e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39701cf9b46bd25bf5f0595bbe24655141438e7a100b"
        );
    }

    /// Signed, then verified; unsigned, changed and another key's tables
    /// are refused each with its own reason.
    #[test]
    fn a_signed_table_verifies_and_its_mutants_do_not() {
        let table = b"CRMT any bytes: the signature covers whatever the table is".to_vec();
        let dev = SigningKey::development().unwrap();
        let file = dev.sign(&table);
        let path = Path::new("t.bin");
        assert_eq!(verified_table(&file, path).unwrap(), table);
        let refused = |f: &[u8]| signature::verify(f, &[DEVELOPMENT_KEY]).unwrap_err();
        assert_eq!(refused(&table), SignatureError::Unsigned);
        let mut flipped = file.clone();
        flipped[3] ^= 0x10;
        assert_eq!(refused(&flipped), SignatureError::BadSignature);
        let other = SigningKey {
            key: ed25519_dalek::SigningKey::from_bytes(&[7; 32]),
            source: "test".into(),
        };
        let foreign = other.sign(&table);
        assert_eq!(
            refused(&foreign),
            SignatureError::UnknownKey {
                key: other.public().prefix()
            }
        );
        // a production build (trusting another key) names the development key
        assert_eq!(
            signature::verify(&file, &[other.public()]).unwrap_err(),
            SignatureError::DevelopmentKey
        );
    }

    /// A generated key reads back as the same key, its file is not
    /// readable by others, and an existing file is never overwritten.
    #[test]
    fn a_generated_key_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("production.key");
        let key = SigningKey::generate(&path).unwrap();
        let read = SigningKey::read(&path).unwrap();
        assert_eq!(read.public(), key.public());
        assert!(!key.is_development() && key.public().is_valid());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{mode:o}");
        }
        let e = SigningKey::generate(&path).unwrap_err().to_string();
        assert!(e.contains("cannot create"), "{e}");
        assert_eq!(SigningKey::read(&path).unwrap().public(), key.public());
    }

    /// A production build trusts its key only: the development key's
    /// tables are refused, named as such; a production value that is not
    /// a curve point is an error.
    #[test]
    fn a_production_build_trusts_its_key_only() {
        let production = SigningKey {
            key: ed25519_dalek::SigningKey::from_bytes(&[11; 32]),
            source: "test".into(),
        };
        let keys = trusted_keys_for(Some(&production.public_hex())).unwrap();
        assert_eq!(keys, [production.public()]);
        let table = b"CRMT table".to_vec();
        let dev = SigningKey::development().unwrap().sign(&table);
        assert_eq!(
            signature::verify(&dev, &keys).unwrap_err(),
            SignatureError::DevelopmentKey
        );
        assert!(signature::verify(&production.sign(&table), &keys).is_ok());
        let identity = format!("01{}", "0".repeat(62));
        let e = trusted_keys_for(Some(&identity)).unwrap_err().to_string();
        assert!(e.contains("not an Ed25519 curve point"), "{e}");
        assert_eq!(trusted_keys_for(None).unwrap(), [DEVELOPMENT_KEY]);
    }

    #[test]
    fn key_files_are_checked() {
        assert!(signature::key_from_text("# only a comment\n").is_err());
        assert!(signature::key_from_text("abcd").is_err());
        assert!(signature::key_from_text(&format!("{0}\n{0}", "a".repeat(64))).is_err());
        assert!(signature::key_from_text(&"g".repeat(64)).is_err());
        assert_eq!(
            signature::key_from_text(&"0f".repeat(32)).unwrap(),
            [0x0f; 32]
        );
    }
}
