//! The error every config section reports (a leaf: each section's `validate` returns it,
//! and `config` composes the sections without them importing it back).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(
        "cannot read config {path}: {cause} (check the --config path; configs/ holds \
         default.toml, quick.toml and paper.toml)"
    )]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("config {origin}, {message}")]
    Parse { origin: String, message: String },
    /// A `base` that cannot be followed: missing, not a path, or part of a cycle.
    #[error("config {origin}: {message}")]
    Base { origin: String, message: String },
    #[error("--set {assignment:?}: {message} (write --set section.key=value)")]
    Set { assignment: String, message: String },
    #[error("config key {key}: {message}")]
    Invalid { key: String, message: String },
}

impl ConfigError {
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError::Invalid {
            key: key.into(),
            message: message.into(),
        }
    }
}
