//! naohrl fit-hgp: the hierarchical GP on the collected dataset, and the action table.

/// Arguments of `naohrl fit-hgp` beyond the common ones.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {}

pub fn execute(_ctx: &super::Ctx, _args: &Args) -> anyhow::Result<()> {
    Err(super::not_yet("fit-hgp"))
}
