//! naohrl bench: the performance figures (sim, gp, nn), printed last as one line each.

/// What to benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchTarget {
    Sim,
    Gp,
    Nn,
}

/// Arguments of `naohrl bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[arg(value_enum)]
    pub target: BenchTarget,
}

pub fn execute(_ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    match args.target {
        BenchTarget::Sim => Err(super::not_yet("bench sim")),
        BenchTarget::Gp => Err(super::not_yet("bench gp")),
        BenchTarget::Nn => Err(super::not_yet("bench nn")),
    }
}
