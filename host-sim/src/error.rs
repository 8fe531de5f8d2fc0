//! Errors of the simulator. Each names the file, field or step and the
//! reason, so the CLI prints one clear line.

use thiserror::Error;

/// Why a simulation command failed.
#[derive(Debug, Error)]
pub enum SimError {
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// The reason.
        message: String,
    },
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
        /// Simulated time [s].
        t: f64,
        /// Step [s].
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

impl From<crane_motions::error::SpecError> for SimError {
    fn from(e: crane_motions::error::SpecError) -> SimError {
        SimError::Motions(e.into())
    }
}

impl From<crane_motions::output::OutputError> for SimError {
    fn from(e: crane_motions::output::OutputError) -> SimError {
        SimError::Io {
            path: e.path,
            message: e.message,
        }
    }
}

/// Creates a folder and its parents, naming it in the error.
pub fn create_dir(path: &std::path::Path) -> Result<(), SimError> {
    std::fs::create_dir_all(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        message: format!("cannot create: {e}"),
    })
}

/// Reads a whole file, naming it in the error.
pub fn read_file(path: &std::path::Path) -> Result<Vec<u8>, SimError> {
    std::fs::read(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        message: format!("cannot read: {e}"),
    })
}

/// The table `NAME.bin` from the first of `folders` that has it (the
/// library, then the reference tables); when none has it, the error names
/// the file in the first folder.
pub fn find_table(folders: &[&std::path::Path], name: &str) -> Result<Vec<u8>, SimError> {
    let file = format!("{name}.bin");
    let path = folders
        .iter()
        .map(|f| f.join(&file))
        .find(|p| p.is_file())
        .or_else(|| folders.first().map(|f| f.join(&file)))
        .unwrap_or_else(|| file.clone().into());
    read_file(&path)
}
