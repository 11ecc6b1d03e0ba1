//! Simulator config: rates, servos, sensor noise, platform size, fall thresholds.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Config section (stub: the owner of this module fills it in).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {}

impl SimConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}

/// Nominal gait config (stub).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {}

impl GaitConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}
