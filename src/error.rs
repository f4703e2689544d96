//! One error type for the whole core. Every variant names what is wrong
//! (file, marker, frame) so that the Python and Blender layers can show it
//! as it is.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Caller passed data of the wrong shape or content.
    #[error("{0}")]
    InvalidInput(String),
    /// A capture file could not be read: which file and what is wrong.
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The problem is well formed but cannot be solved (degenerate motion,
    /// too few visible markers, ...).
    #[error("{0}")]
    Unsolvable(String),
    /// The caller asked to stop (progress callback returned false).
    #[error("cancelled")]
    Cancelled,
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::InvalidInput(msg.into())
    }
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: msg.into(),
        }
    }
}
