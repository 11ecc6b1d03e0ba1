//! naohrl bench train: environment steps per second of one DDPG learning trial on the
//! uphill stage, on one thread, with updates and without them (the learning cost's ratio),
//! at the config's network and batch sizes. Printed last as one line.

use std::time::Instant;

use crate::commands::Ctx;
use crate::control::inputs::LearnerInputs;
use crate::control::run_episode;
use crate::rl::Ddpg;
use crate::seeding::{derive_seed, rng_for, stream};
use crate::sim::PlatformSpec;
use crate::task::{BalanceEnv, Stage, ACTION_DIM};
use crate::train::controllers::default_normalizer;
use crate::train::trial::DdpgController;

/// Environment steps timed per variant (after `ddpg.learning_starts` untimed ones).
const STEPS: usize = 1000;

pub fn execute(ctx: &Ctx) -> anyhow::Result<()> {
    let c = &ctx.config;
    let platform = c.stages.platform(Stage::Uphill);
    let mut results = Vec::new();
    let mut parts = Vec::new();
    for (name, updates) in [("with updates", true), ("without updates", false)] {
        let (value, per_s, per_cpu_s) = bench_variant(ctx, platform, name, updates)?;
        parts.push((name, per_s, per_cpu_s));
        results.push(value);
    }
    let ratio = match (parts[0].2, parts[1].2) {
        (Some(a), Some(b)) => Some(b / a),
        _ => None,
    };
    let summary = serde_json::json!({
        "summary": true, "bench": "train", "threads": 1, "results": results,
        "learning_cost_ratio_cpu": ratio,
    });
    ctx.emit(&summary, || {
        format!(
            "bench train (1 thread, actor {:?}, critic {:?}, batch {}): {:.0} env steps/CPU-s with updates, {:.0} without ({}x)",
            c.ddpg.actor_hidden,
            c.ddpg.critic_hidden,
            c.ddpg.batch_size,
            parts[0].2.unwrap_or(parts[0].1),
            parts[1].2.unwrap_or(parts[1].1),
            ratio.map_or("?".into(), |r| format!("{r:.1}"))
        )
    });
    Ok(())
}

/// One variant's figures (as JSON, steps per wall and per CPU second): DDPG learning
/// episodes as `train` runs them, `ddpg.learning_starts` steps untimed, then [`STEPS`] timed.
fn bench_variant(
    ctx: &Ctx,
    platform: PlatformSpec,
    name: &str,
    updates: bool,
) -> anyhow::Result<(serde_json::Value, f64, Option<f64>)> {
    let c = &ctx.config;
    let mut env = ctx.make_env(platform)?;
    let inputs = LearnerInputs::state_only();
    let normalizer = default_normalizer(&env, &inputs)?;
    let mut config = c.ddpg.clone();
    let warm = config.learning_starts.max(config.batch_size);
    config.random_steps = 0;
    config.learning_starts = if updates { warm } else { usize::MAX };
    let rng = rng_for(c.seed, &[stream::BENCH, 1]);
    let agent = Ddpg::new(
        config.clone(),
        normalizer,
        ACTION_DIM,
        config.action_bound_rad,
        rng,
    )
    .map_err(|e| anyhow::anyhow!("cannot set up DDPG: {e}"))?;
    let mut learner = DdpgController::new("bench", agent, inputs);
    let mut episodes = 0u64;
    let mut next_seed = || {
        let seed = derive_seed(c.seed, &[stream::BENCH, 100 + episodes]);
        episodes += 1;
        seed
    };
    run_steps(&mut env, &mut learner, warm, &mut next_seed)?;
    let start = Instant::now();
    let cpu_start = super::bench::thread_cpu_s();
    run_steps(&mut env, &mut learner, STEPS, &mut next_seed)?;
    let wall = start.elapsed().as_secs_f64();
    let cpu = match (cpu_start, super::bench::thread_cpu_s()) {
        (Some(a), Some(b)) if b > a => Some(b - a),
        _ => None,
    };
    let per_s = STEPS as f64 / wall;
    let per_cpu_s = cpu.map(|c| STEPS as f64 / c);
    let value = serde_json::json!({
        "variant": name, "env_steps": STEPS, "updates": learner.agent.updates(), "wall_s": wall,
        "cpu_s": cpu, "env_steps_per_s": per_s, "env_steps_per_cpu_s": per_cpu_s,
        "actor_hidden": config.actor_hidden, "critic_hidden": config.critic_hidden,
        "batch_size": config.batch_size, "updates_per_step": config.updates_per_step,
    });
    ctx.emit(&value, || {
            format!(
                "{name}: {STEPS} env steps in {wall:.2} s wall, {} s CPU: {per_s:.0} steps/s wall, {} per CPU second",
                cpu.map_or("?".into(), |c| format!("{c:.2}")),
                per_cpu_s.map_or("?".into(), |r| format!("{r:.0}"))
            )
        });
    Ok((value, per_s, per_cpu_s))
}

/// Learning episodes (episode e from `next_seed`'s e-th seed) until `steps` control steps
/// are done, the last episode cut there.
fn run_steps(
    env: &mut BalanceEnv,
    learner: &mut DdpgController,
    steps: usize,
    next_seed: &mut dyn FnMut() -> u64,
) -> anyhow::Result<()> {
    let mut left = steps;
    while left > 0 {
        left -= run_episode(env, learner, next_seed(), left, &mut ())?.steps;
    }
    Ok(())
}
