//! naohrl bench sim: control steps per second and the real-time factor of the balance
//! environment on one thread, nominal gait, on `flat` and on `sine-pitch:7@0.25`.
//! Episodes restart (new seed) whenever one ends. Printed last as one line.

use std::time::Instant;

use crate::commands::rollout::make_env;
use crate::commands::Ctx;
use crate::rl::Env;
use crate::seeding::{derive_seed, stream};
use crate::sim::PlatformSpec;

/// Control steps timed per platform.
const STEPS: usize = 3000;

pub fn execute(ctx: &Ctx) -> anyhow::Result<()> {
    let mut parts = Vec::new();
    let mut results = Vec::new();
    for spec in ["flat", "sine-pitch:7@0.25"] {
        let platform: PlatformSpec = spec.parse()?;
        let mut env = make_env(ctx, platform)?;
        let dt = env.control_dt_s();
        let zero = [0.0; 10];
        let mut episode = 0u64;
        env.reset(derive_seed(ctx.config.seed, &[stream::BENCH, episode]));
        let start = Instant::now();
        let mut resets = 0.0;
        for _ in 0..STEPS {
            let step = env.step(&zero)?;
            if step.done() {
                episode += 1;
                let t = Instant::now();
                env.reset(derive_seed(ctx.config.seed, &[stream::BENCH, episode]));
                resets += t.elapsed().as_secs_f64();
            }
        }
        let wall = start.elapsed().as_secs_f64();
        let steps_per_s = STEPS as f64 / wall;
        let real_time = STEPS as f64 * dt / wall;
        let value = serde_json::json!({
            "platform": spec,
            "control_steps": STEPS,
            "control_hz": 1.0 / dt,
            "physics_hz": ctx.config.sim.physics_hz,
            "wall_s": wall,
            "reset_wall_s": resets,
            "episodes": episode + 1,
            "control_steps_per_s": steps_per_s,
            "real_time_factor": real_time,
        });
        ctx.emit(&value, || {
            format!(
                "{spec}: {STEPS} control steps in {wall:.2} s ({} episodes): {steps_per_s:.0} control steps/s, {real_time:.1}x real time",
                episode + 1
            )
        });
        parts.push(format!("{spec} {steps_per_s:.0} steps/s ({real_time:.1}x)"));
        results.push(value);
    }
    let summary =
        serde_json::json!({"summary": true, "bench": "sim", "threads": 1, "results": results});
    ctx.emit(&summary, || {
        format!("bench sim (1 thread): {}", parts.join(", "))
    });
    Ok(())
}
