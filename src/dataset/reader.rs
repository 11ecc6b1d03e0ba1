//! Reads `dataset.mcap` into [`Transitions`], checking its layout (stub: the collect work
//! replaces it).

use std::path::Path;

use super::Transitions;

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset reader not implemented yet ({0})")]
    NotImplemented(String),
}

/// Loads every transition of the dataset at `path`.
pub fn read_transitions(path: &Path) -> Result<Transitions, DatasetError> {
    Err(DatasetError::NotImplemented(path.display().to_string()))
}
