//! naohrl bench: the performance figures, one subcommand per target (sim, gp, nn, hgp,
//! train) with only that target's arguments, each printed last as one line.

/// Arguments of `naohrl bench`: one subcommand per target, each with its own arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub target: Target,
}

/// What to benchmark.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum Target {
    /// Control steps per second of the balance environment (one thread, flat and
    /// sine-pitch).
    Sim,
    /// Exact and sparse GP fits and predictions on synthetic 22-d data.
    Gp,
    /// The networks' products and a DDPG update at the config's sizes.
    Nn,
    /// The model-based controller's decision (batched against the reference path).
    Hgp(HgpArgs),
    /// One DDPG learning trial, with and without updates.
    Train,
}

/// Arguments of `naohrl bench hgp`.
#[derive(Debug, Clone, clap::Args)]
pub struct HgpArgs {
    /// Time the run directory's model (`hgp/`, fit by `naohrl fit-hgp`), with the on-line
    /// points and states taken from its `dataset.mcap`, instead of the synthetic model.
    #[arg(long)]
    pub run_model: bool,
}

pub fn execute(ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    match &args.target {
        Target::Sim => super::bench_sim::execute(ctx),
        Target::Gp => super::bench_gp::execute(ctx),
        Target::Nn => super::bench_nn::execute(ctx),
        Target::Hgp(a) => super::bench_hgp::execute(ctx, a.run_model),
        Target::Train => super::bench_train::execute(ctx),
    }
}

/// CPU time of the calling thread (ns), from `/proc/thread-self/schedstat` (Linux); `None`
/// elsewhere. On a shared machine the wall clock also counts the time other processes
/// hold the core; CPU time does not.
pub fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// [`thread_cpu_ns`] in seconds.
pub fn thread_cpu_s() -> Option<f64> {
    thread_cpu_ns().map(|ns| ns as f64 * 1e-9)
}

/// Wall and thread CPU time since it was started.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    wall: std::time::Instant,
    cpu_ns: Option<u64>,
}

impl Stopwatch {
    pub fn start() -> Self {
        Self {
            wall: std::time::Instant::now(),
            cpu_ns: thread_cpu_ns(),
        }
    }

    /// Wall time (s).
    pub fn wall_s(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// Thread CPU time (s), if the system reports it and some has passed.
    pub fn cpu_s(&self) -> Option<f64> {
        match (self.cpu_ns, thread_cpu_ns()) {
            (Some(a), Some(b)) if b > a => Some((b - a) as f64 * 1e-9),
            _ => None,
        }
    }

    /// Thread CPU time (s) where the system reports it, otherwise wall time.
    pub fn cpu_or_wall_s(&self) -> f64 {
        match (self.cpu_ns, thread_cpu_ns()) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => self.wall_s(),
        }
    }
}

/// Time (s) per call of `f` in each of `rounds` rounds, sorted, fastest first: after one
/// untimed call, each round calls `f` until at least `min_calls` calls and `round_s`
/// seconds of [`Stopwatch::cpu_or_wall_s`].
pub fn time_rounds(rounds: usize, round_s: f64, min_calls: u64, mut f: impl FnMut()) -> Vec<f64> {
    f();
    let mut per_call: Vec<f64> = (0..rounds)
        .map(|_| {
            let watch = Stopwatch::start();
            let mut calls = 0u64;
            loop {
                f();
                calls += 1;
                let used = watch.cpu_or_wall_s();
                if calls >= min_calls && used >= round_s {
                    break used / calls as f64;
                }
            }
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    per_call
}
