//! naohrl bench: the performance figures (sim, gp, nn, hgp, train), printed last as one
//! line each.

/// What to benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchTarget {
    Sim,
    Gp,
    Nn,
    /// The model-based controller's decision (batched against the reference path).
    Hgp,
    /// One DDPG learning trial, with and without updates.
    Train,
}

/// Arguments of `naohrl bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[arg(value_enum)]
    pub target: BenchTarget,
}

pub fn execute(ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    match args.target {
        BenchTarget::Sim => super::bench_sim::execute(ctx),
        BenchTarget::Gp => super::bench_gp::execute(ctx),
        BenchTarget::Hgp => super::bench_hgp::execute(ctx),
        BenchTarget::Nn => super::bench_nn::execute(ctx),
        BenchTarget::Train => super::bench_train::execute(ctx),
    }
}
