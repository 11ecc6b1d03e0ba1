//! naohrl bench: the performance figures, one subcommand per target (sim, gp, nn, hgp,
//! train) with only that target's arguments, each printed last as one line; and two
//! research probes of the HGP work (cop-skill, held-effect).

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
    /// How well the next CoP change is predicted from the state, its last change and the
    /// action (exact GPs on the run directory's `dataset.mcap`).
    CopSkill(CopSkillArgs),
    /// The paired effect of a held residual on the CoP error (`control::effect`).
    HeldEffect(HeldEffectArgs),
}

/// Arguments of `naohrl bench hgp`.
#[derive(Debug, Clone, clap::Args)]
pub struct HgpArgs {
    /// Time the run directory's model (`hgp/`, fit by `naohrl fit-hgp`), with the on-line
    /// points and states taken from its `dataset.mcap`, instead of the synthetic model.
    #[arg(long)]
    pub run_model: bool,
}

/// Arguments of `naohrl bench cop-skill`.
#[derive(Debug, Clone, clap::Args)]
pub struct CopSkillArgs {
    /// Predict the CoP's change over this many control steps with the action held
    /// throughout (1: the next step's, layer 1's target).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=250))]
    pub horizon_steps: u64,
}

/// Arguments of `naohrl bench held-effect`.
#[derive(Debug, Clone, clap::Args)]
pub struct HeldEffectArgs {
    /// The stage (default uphill).
    #[arg(long, value_enum)]
    pub stage: Option<crate::task::Stage>,
    /// The residual on each joint pair (rad).
    #[arg(long, default_value_t = 0.02)]
    pub magnitude_rad: f64,
    /// Control steps each residual is held (0: from reset to the step cap).
    #[arg(long, default_value_t = 50)]
    pub hold_steps: usize,
}

pub fn execute(ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    match &args.target {
        Target::Sim => super::bench_sim::execute(ctx),
        Target::Gp => super::bench_gp::execute(ctx),
        Target::Nn => super::bench_nn::execute(ctx),
        Target::Hgp(a) => super::bench_hgp::execute(ctx, a.run_model),
        Target::Train => super::bench_train::execute(ctx),
        Target::CopSkill(a) => cop_skill(ctx, a.horizon_steps as usize),
        Target::HeldEffect(a) => held_effect(ctx, a),
    }
}

/// `bench cop-skill`: [`crate::hgp::skill`] for every input set, 2000 training and 2000
/// held-out transitions of the run's dataset.
fn cop_skill(ctx: &super::Ctx, horizon_steps: usize) -> anyhow::Result<()> {
    use crate::hgp::skill::{cop_change_skill, SkillInputs};
    use anyhow::Context;
    let path = ctx.require(crate::artifact::DATASET_FILE, "naohrl collect")?;
    let t = crate::dataset::read_transitions(&path)
        .with_context(|| format!("reading {}", path.display()))?;
    let pool = ctx.pool()?;
    for inputs in SkillInputs::ALL {
        let skills =
            pool.install(|| cop_change_skill(&t, inputs, horizon_steps, 2000, ctx.config.seed))?;
        for s in skills {
            ctx.emit(&serde_json::json!({ "bench": "cop_skill", "skill": s }), || {
                format!(
                    "CoP {} change over {horizon_steps} step(s) from [{}]: held-out RMSE {:.3} cm (no change {:.3} cm), LML {:.1}",
                    ["x", "y"][s.coordinate],
                    s.inputs,
                    100.0 * s.rmse_m,
                    100.0 * s.rmse_no_change_m,
                    s.lml
                )
            });
        }
    }
    Ok(())
}

/// `bench held-effect`: [`crate::control::effect`] on 12 seeds; windows start at 2, 3.5,
/// 5 and 6.5 s (the walk), or one window from reset with `--hold-steps 0`.
fn held_effect(ctx: &super::Ctx, args: &HeldEffectArgs) -> anyhow::Result<()> {
    use crate::control::effect::{held_effects, EffectSettings};
    use crate::control::residual::{FeedbackResidual, ResidualSpec};
    let c = &ctx.config;
    let stage = args.stage.unwrap_or(crate::task::Stage::Uphill);
    let bound = crate::task::ACTION_BOUND_RAD;
    if !(args.magnitude_rad > 0.0 && args.magnitude_rad <= bound) {
        return Err(super::UsageError::Invalid(format!(
            "--magnitude-rad {} must lie in (0, {bound}]",
            args.magnitude_rad
        ))
        .into());
    }
    let spec = ResidualSpec::from_config(&c.feedback, stage.name())
        .map_err(|e| super::UsageError::Invalid(format!("held-effect's baseline: {e}")))?;
    let baseline = FeedbackResidual::new(spec, &c.task);
    let cap = c.train.max_steps_per_episode;
    let (starts, hold_steps) = if args.hold_steps == 0 {
        (vec![0], cap)
    } else {
        (vec![100, 175, 250, 325], args.hold_steps)
    };
    let settings = EffectSettings {
        magnitude_rad: args.magnitude_rad,
        hold_steps,
        starts,
        seeds: (0..12)
            .map(|i| {
                crate::seeding::derive_seed(c.seed, &[crate::seeding::stream::BENCH, 0x4845, i])
            })
            .collect(),
    };
    let mut env = ctx.make_env(c.stages.platform(stage))?;
    let (effects, errors) = held_effects(&mut env, &baseline, &settings)?;
    for e in &effects {
        ctx.emit(&serde_json::json!({ "bench": "held_effect", "effect": e }), || {
            format!(
                "{:<14} change of the window's CoP error {:+.3} cm (sd {:.3}) over {} windows, {} falls",
                e.name,
                100.0 * e.mean_change_m,
                100.0 * e.sd_change_m,
                e.windows,
                e.falls
            )
        });
    }
    let summary = serde_json::json!({
        "summary": true, "bench": "held_effect", "stage": stage.name(),
        "magnitude_rad": args.magnitude_rad, "hold_steps": hold_steps, "errors": errors,
    });
    ctx.emit(&summary, || {
        format!(
            "bench held-effect on {} (±{} rad held {} steps, paired with the feedback baseline alone): window error {:.3} cm, {:.3} cm with the best residual chosen per window",
            stage.name(),
            args.magnitude_rad,
            hold_steps,
            100.0 * errors.baseline_m,
            100.0 * errors.best_per_window_m
        )
    });
    Ok(())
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
