//! Airframe parameters loaded from TOML (work in progress: minimal schema for the API).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Error loading an airframe file.
#[derive(Debug, thiserror::Error)]
pub enum AirframeError {
    /// The file could not be read.
    #[error("cannot read airframe file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file does not parse or a field is wrong.
    #[error("airframe file {path}: {message}")]
    Parse {
        /// File path.
        path: String,
        /// Parser message naming the field.
        message: String,
    },
}

/// All vehicle parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Airframe {
    /// Total mass [kg].
    pub mass_kg: f64,
}

impl Airframe {
    /// Load and validate an airframe file.
    pub fn load(path: &Path) -> Result<Self, AirframeError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| AirframeError::Io { path: path.display().to_string(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse from TOML text; `name` labels errors.
    pub fn from_toml_str(text: &str, name: &str) -> Result<Self, AirframeError> {
        toml::from_str(text)
            .map_err(|e| AirframeError::Parse { path: name.to_string(), message: e.to_string() })
    }
}

impl Default for Airframe {
    fn default() -> Self {
        const SHIPPED: &str = include_str!("../airframes/airball.toml");
        match Self::from_toml_str(SHIPPED, "airframes/airball.toml") {
            Ok(a) => a,
            Err(_) => Self { mass_kg: 4.98 },
        }
    }
}
