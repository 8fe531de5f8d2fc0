//! The motion library's manifest (`motions/library/manifest.tsv`): which
//! table each selection pin plays, with the SHA-256 of its file. One line
//! format, checked here for the simulator (`crane_sim::build::library`) and the
//! firmware's build (`firmware/library/build.rs`) alike; each of them
//! hashes the files itself.
//!
//! Lines starting with `#` and blank lines are comments; every other line
//! is `PIN<TAB>FILE<TAB>SHA256`: the pin index (0, 1, … in order), the
//! table's file name in the library folder (`NAME.bin`, a plain file
//! name), and the lowercase hex SHA-256 of its bytes.

use core::fmt;

/// One table line of the manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry<'a> {
    /// Selection pin index.
    pub pin: u8,
    /// Table file name in the library folder.
    pub file: &'a str,
    /// Lowercase hex SHA-256 of the file (64 digits).
    pub sha256: &'a str,
}

/// A manifest line that is not a table line of the format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ManifestError {
    /// Not three fields separated by tabs.
    Fields,
    /// The pin is not the next one (0, 1, … in order), or not a number.
    PinOutOfOrder {
        /// The pin the line should have.
        expected: usize,
    },
    /// The file is not a plain `NAME.bin` file name.
    FileName,
    /// The digest is not 64 lowercase hex digits.
    Sha256,
}

impl fmt::Display for ManifestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ManifestError::Fields => write!(f, "expected PIN, FILE and SHA256 separated by tabs"),
            ManifestError::PinOutOfOrder { expected } => {
                write!(f, "the pin is not {expected}, the next in order")
            }
            ManifestError::FileName => write!(f, "the file is not a table file name (NAME.bin)"),
            ManifestError::Sha256 => write!(f, "the SHA-256 is not 64 lowercase hex digits"),
        }
    }
}

impl core::error::Error for ManifestError {}

/// The table line `line` of a manifest whose previous table lines number
/// `expected_pin`; `None` for a comment or a blank line.
pub fn parse_line(line: &str, expected_pin: usize) -> Result<Option<Entry<'_>>, ManifestError> {
    if line.starts_with('#') || line.trim().is_empty() {
        return Ok(None);
    }
    let mut fields = line.split('\t');
    let (Some(pin), Some(file), Some(sha256), None) =
        (fields.next(), fields.next(), fields.next(), fields.next())
    else {
        return Err(ManifestError::Fields);
    };
    let pin = pin
        .parse::<u8>()
        .ok()
        .filter(|p| usize::from(*p) == expected_pin)
        .ok_or(ManifestError::PinOutOfOrder {
            expected: expected_pin,
        })?;
    let stem = file.strip_suffix(".bin").unwrap_or("");
    if stem.is_empty() || file.starts_with('.') || file.contains(['/', '\\', '\0']) {
        return Err(ManifestError::FileName);
    }
    if sha256.len() != 64
        || !sha256
            .bytes()
            .all(|c| matches!(c, b'0'..=b'9' | b'a'..=b'f'))
    {
        return Err(ManifestError::Sha256);
    }
    Ok(Some(Entry { pin, file, sha256 }))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    extern crate std;
    use super::*;
    use std::borrow::ToOwned;
    use std::format;

    const SHA: &str = "04160602a69c1b14e46db9b26510b4f450355463f67419e62a8b1d8c4ba61a3e";

    #[test]
    fn table_lines_comments_and_every_malformed_field() {
        assert_eq!(parse_line("# a comment", 0), Ok(None));
        assert_eq!(parse_line("  ", 3), Ok(None));
        let line = "1\tparabola.bin\t".to_owned() + SHA;
        assert_eq!(
            parse_line(&line, 1),
            Ok(Some(Entry {
                pin: 1,
                file: "parabola.bin",
                sha256: SHA
            }))
        );
        assert_eq!(
            parse_line(&line, 0),
            Err(ManifestError::PinOutOfOrder { expected: 0 })
        );
        assert_eq!(parse_line("0\tparabola.bin", 0), Err(ManifestError::Fields));
        assert_eq!(
            parse_line(&(line.clone() + "\textra"), 1),
            Err(ManifestError::Fields)
        );
        for file in ["../x.bin", ".bin", ".hidden.bin", "x.txt", "a\\b.bin"] {
            let l = format!("0\t{file}\t{SHA}");
            assert_eq!(parse_line(&l, 0), Err(ManifestError::FileName), "{file}");
        }
        let upper = format!("0\tx.bin\t{}", SHA.to_uppercase());
        assert_eq!(parse_line(&upper, 0), Err(ManifestError::Sha256));
        assert_eq!(
            parse_line("0\tx.bin\tnothex", 0),
            Err(ManifestError::Sha256)
        );
    }
}
