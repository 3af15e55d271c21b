//! The library's error type: what went wrong, with the file, the line or the item kept.

use stance_runtime::simulate::SimulationError;
use std::fmt;
use std::path::{Path, PathBuf};

/// Every fallible public function of the stance library returns this.
#[derive(Debug)]
pub enum Error {
    /// A model file that does not load (its error names file, line and item).
    Model(stance_model::ModelError),
    /// A file that cannot be read, written, created or moved into place.
    Io {
        path: PathBuf,
        /// What was being done, e.g. "cannot write".
        action: &'static str,
        source: std::io::Error,
    },
    /// An input or data file whose content is wrong. The message names the file and the
    /// line or item (`file:line: ...`) and says what to do.
    Input(String),
    /// A simulation that failed, with what was being simulated.
    Simulation {
        context: String,
        source: SimulationError,
    },
    /// Options that are out of range or contradict each other, or a run whose results
    /// (a checkpoint, a results folder) do not fit the options given.
    Config(String),
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, action: &'static str, source: std::io::Error) -> Error {
        Error::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Model(e) => write!(f, "{e}"),
            Error::Io {
                path,
                action,
                source,
            } => write!(f, "{}: {action}: {source}", path.display()),
            Error::Input(m) | Error::Config(m) => f.write_str(m),
            Error::Simulation { context, source } => write!(f, "{context}: {source}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Model(e) => Some(e),
            Error::Io { source, .. } => Some(source),
            Error::Simulation { source, .. } => Some(source),
            Error::Input(_) | Error::Config(_) => None,
        }
    }
}

impl From<stance_model::ModelError> for Error {
    fn from(e: stance_model::ModelError) -> Error {
        Error::Model(e)
    }
}

/// Messages built by the readers and checks (they carry file and line in the text).
impl From<String> for Error {
    fn from(message: String) -> Error {
        Error::Input(message)
    }
}

impl From<&str> for Error {
    fn from(message: &str) -> Error {
        Error::Input(message.to_string())
    }
}

/// For the code paths that still build their messages as text.
impl From<Error> for String {
    fn from(e: Error) -> String {
        e.to_string()
    }
}
