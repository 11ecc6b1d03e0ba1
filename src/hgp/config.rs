//! Hierarchical GP config: layer sizes, sparse approximation, action search.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Config section (stub: the owner of this module fills it in).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HgpConfig {}

impl HgpConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}
