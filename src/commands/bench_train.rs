//! naohrl bench train: environment steps per second of one DDPG learning trial on one
//! thread (the uphill stage, the config's `[ddpg]` networks and batch), with one update per
//! step (`ddpg.updates_per_step`) and without updates (acting and storing only), timed in
//! the same invocation; the ratio is what learning costs. Printed last as one line.

use std::time::Instant;

use crate::commands::Ctx;
use crate::rl::{Ddpg, Env};
use crate::seeding::{derive_seed, rng_for, stream};
use crate::task::Stage;
use crate::task::ACTION_DIM;

/// Environment steps timed per variant (after `ddpg.learning_starts` untimed ones).
const STEPS: usize = 1000;

pub fn execute(ctx: &Ctx) -> anyhow::Result<()> {
    let c = &ctx.config;
    let platform = c.stages.platform(Stage::Uphill);
    let mut results = Vec::new();
    let mut parts = Vec::new();
    for (name, updates) in [("with updates", true), ("without updates", false)] {
        let mut env = ctx.make_env(platform)?;
        let normalizer = super::train::default_normalizer(
            &env,
            &crate::control::inputs::LearnerInputs::state_only(),
        )?;
        let mut config = c.ddpg.clone();
        let warm = config.learning_starts.max(config.batch_size);
        config.random_steps = 0;
        config.learning_starts = if updates { warm } else { usize::MAX };
        let rng = rng_for(c.seed, &[stream::BENCH, 1]);
        let mut agent = Ddpg::new(
            config.clone(),
            normalizer,
            ACTION_DIM,
            config.action_bound_rad,
            rng,
        )
        .map_err(|e| anyhow::anyhow!("cannot set up DDPG: {e}"))?;
        let mut episode = 0u64;
        let mut obs = env.reset(derive_seed(c.seed, &[stream::BENCH, 100 + episode]));
        let mut run = |agent: &mut Ddpg, steps: usize| -> anyhow::Result<()> {
            for _ in 0..steps {
                let action = agent.act(&obs)?;
                let step = env.step(&action)?;
                agent.observe(
                    &obs,
                    &action,
                    step.reward,
                    &step.observation,
                    step.terminated,
                )?;
                obs = if step.done() {
                    episode += 1;
                    env.reset(derive_seed(c.seed, &[stream::BENCH, 100 + episode]))
                } else {
                    step.observation
                };
            }
            Ok(())
        };
        run(&mut agent, warm)?;
        let start = Instant::now();
        let cpu_start = super::bench_sim::thread_cpu_s();
        run(&mut agent, STEPS)?;
        let wall = start.elapsed().as_secs_f64();
        let cpu = match (cpu_start, super::bench_sim::thread_cpu_s()) {
            (Some(a), Some(b)) if b > a => Some(b - a),
            _ => None,
        };
        let per_s = STEPS as f64 / wall;
        let per_cpu_s = cpu.map(|c| STEPS as f64 / c);
        let value = serde_json::json!({
            "variant": name, "env_steps": STEPS, "updates": agent.updates(), "wall_s": wall,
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
