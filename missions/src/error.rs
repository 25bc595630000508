//! Errors from loading a mission file; each names the file and, where it can, the field.

use std::path::PathBuf;

/// Why a mission could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not match the schema (missing, unknown or mistyped key;
    /// the TOML message carries the key name and line).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// The TOML parser's message.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: {field}: {message}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Dotted path of the offending field, e.g. `segment[2].duration_s`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
}

impl MissionError {
    /// The dotted field path for [`MissionError::Invalid`], `None` otherwise.
    pub fn field(&self) -> Option<&str> {
        match self {
            MissionError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}
