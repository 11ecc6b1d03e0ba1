//! naohrl rollout: runs a controller on a platform and reports each episode; optionally
//! records it as MCAP for Foxglove.

use std::path::PathBuf;

/// Arguments of `naohrl rollout`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// nominal, policy:FILE.safetensors or hgp:DIR.
    #[arg(long, default_value = "nominal")]
    pub controller: String,
    /// Platform spec: flat, pitch:7, sine-pitch:7@0.25, ...
    #[arg(long, default_value = "flat")]
    pub platform: String,
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Record the (first) episode to this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

pub fn execute(_ctx: &super::Ctx, _args: &Args) -> anyhow::Result<()> {
    Err(super::not_yet("rollout"))
}
