//! naohrl train: DDPG fine-tuning and the baselines.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Config section (stub: the owner of this module fills it in).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {}

impl TrainConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        Ok(())
    }
}

/// Arguments of `naohrl train`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Stage to train on.
    #[arg(long, value_enum)]
    pub stage: Option<crate::config::Stage>,
    /// Method: hrl, model-based, ddpg or nominal.
    #[arg(long)]
    pub method: Option<String>,
    /// Episodes per trial (overrides train.episodes).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Independent trials (overrides train.trials).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Continue from the last checkpoint.
    #[arg(long)]
    pub resume: bool,
}

pub fn execute(_ctx: &super::Ctx, _args: &Args) -> anyhow::Result<()> {
    Err(super::not_yet("train"))
}
