//! Errors of the simulator. Each names the file, field or step and the
//! reason, so the CLI prints one clear line.

use thiserror::Error;

/// Why a simulation command failed.
#[derive(Debug, Error)]
pub enum SimError {
    /// A file or folder could not be read, created or renamed.
    #[error("{path}: {action}: {source}")]
    File {
        /// The file or folder.
        path: String,
        /// What was tried: "cannot read", "cannot create", …
        action: &'static str,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// An MCAP log could not be written or read back.
    #[error("{path}: {action}: {source}")]
    Mcap {
        /// The log file.
        path: String,
        /// What was tried.
        action: &'static str,
        /// The MCAP library's reason.
        source: mcap::McapError,
    },
    /// A message of an MCAP log read back is not the JSON its channel says.
    #[error("{path}: message on {topic} is not JSON: {source}")]
    LogMessage {
        /// The log file.
        path: String,
        /// The message's channel.
        topic: String,
        /// The JSON reader's reason.
        source: serde_json::Error,
    },
    /// An output file could not be written (atomically, through a
    /// temporary sibling).
    #[error(transparent)]
    Output(#[from] crane_motions::output::OutputError),
    /// A parameter file is malformed or has a value out of range.
    #[error("{origin}: {field}: {reason}")]
    Params {
        /// The file.
        origin: String,
        /// The field.
        field: String,
        /// Why.
        reason: String,
    },
    /// The integrator produced a non-finite state: the step is too long for
    /// the stiff pressure dynamics.
    #[error(
        "the integrator became unstable at t = {t:.4} s with step {dt:e} s (use a shorter --dt)"
    )]
    Unstable {
        /// Simulated time \[s\].
        t: f64,
        /// Step \[s\].
        dt: f64,
    },
    /// A motion spec is invalid, or planning it failed (the planner's error
    /// kept as the source).
    #[error(transparent)]
    Motions(#[from] crane_motions::error::MotionsError),
    /// Drawing a plot failed.
    #[error(transparent)]
    Plot(#[from] crane_motions::plot::PlotError),
    /// A motion table is invalid or is for another crane.
    #[error("{path}: {message}")]
    Table {
        /// The table file.
        path: String,
        /// Why it is refused.
        message: String,
    },
    /// A golden-vector output differs from the expected one.
    #[error("golden vector differs at tick {tick}: expected {expected}; actual {actual}")]
    GoldenMismatch {
        /// First differing tick.
        tick: usize,
        /// The expected record, decoded.
        expected: String,
        /// The actual record, decoded.
        actual: String,
    },
    /// A table the bake built does not encode (a value out of the format's
    /// range).
    #[error("encoding the table: {0}")]
    Encode(#[from] crane_core::encode::EncodeError),
    /// A table the bake built for its own replays does not parse back.
    #[error("provisional table: {0}")]
    ProvisionalTable(#[source] crane_core::TableError),
    /// A controller could not be made for a table (its period or limits).
    #[error("controller: {0}")]
    Controller(#[from] crane_core::ConfigError),
    /// A JSON document could not be written.
    #[error("cannot serialize JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Anything else the user asked that cannot be done, with the reason.
    #[error("{0}")]
    Invalid(String),
}

impl From<crane_motions::error::FileError> for SimError {
    fn from(e: crane_motions::error::FileError) -> SimError {
        SimError::Motions(e.into())
    }
}

/// The error of `action` on the file at `path`, for `map_err`.
pub fn file_error<'a>(
    path: &'a std::path::Path,
    action: &'static str,
) -> impl Fn(std::io::Error) -> SimError + 'a {
    move |source| SimError::File {
        path: path.display().to_string(),
        action,
        source,
    }
}

/// Creates a folder and its parents, naming it in the error.
pub fn create_dir(path: &std::path::Path) -> Result<(), SimError> {
    std::fs::create_dir_all(path).map_err(file_error(path, "cannot create"))
}

/// Reads a whole binary input (a table, a golden vector): a regular file
/// of at most [`crane_motions::input::BINARY_CAP_BYTES`], naming it in the
/// error.
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>, SimError> {
    crane_motions::input::read_capped(path, crane_motions::input::BINARY_CAP_BYTES)
        .map_err(file_error(path, "cannot read"))
}

/// The results of a parallel map, in order, or its first error in order.
/// Collect a rayon map into a `Vec` first and pass it here: rayon's own
/// `collect::<Result<_, _>>()` returns whichever error a thread met first,
/// so the message a failing command prints would change from run to run
/// (it did in `docs/results.md`, which CI compares).
pub fn in_order<T>(results: Vec<Result<T, SimError>>) -> Result<Vec<T>, SimError> {
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    /// A failed read names the file and the action, and keeps the
    /// operating system's error as its source.
    #[test]
    fn file_errors_keep_the_io_error_as_their_source() {
        let missing = std::path::Path::new("/nonexistent/crane-sim/table.bin");
        let e = read_file(missing).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/crane-sim/table.bin: cannot read: "),
            "{e}"
        );
        let io = e
            .source()
            .and_then(|s| s.downcast_ref::<std::io::Error>())
            .expect("the io::Error is the source");
        assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
    }

    #[test]
    fn in_order_names_the_first_failure_in_order() {
        let results: Vec<Result<u8, SimError>> = vec![
            Ok(1),
            Err(SimError::Invalid("second".into())),
            Err(SimError::Invalid("third".into())),
        ];
        assert_eq!(in_order(results).unwrap_err().to_string(), "second");
        assert_eq!(in_order(vec![Ok(1), Ok(2)]).unwrap(), vec![1, 2]);
    }
}
