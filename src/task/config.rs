//! Task config: reward, how actions combine with the gait, episode limits.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Config section (stub: the owner of this module fills it in).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {}

impl TaskConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}
