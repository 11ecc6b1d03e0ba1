//! naohrl run: every stage in sequence.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Config section (stub: the owner of this module fills it in).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {}

impl RunConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}

/// Arguments of `naohrl run` beyond the common ones.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {}

pub fn execute(_ctx: &super::Ctx, _args: &Args) -> anyhow::Result<()> {
    Err(super::not_yet("run"))
}
