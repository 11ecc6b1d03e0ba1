//! naohrl bench sim: control steps per second and the real-time factor of the balance
//! environment on one thread, nominal gait, on `flat` and on `sine-pitch:7@0.25`.
//! Episodes restart (new seed) whenever one ends. Printed last as one line.

use std::time::Instant;

use super::bench::Stopwatch;
use crate::commands::Ctx;
use crate::env::Env;
use crate::seeding::{derive_seed, stream};
use crate::sim::PlatformSpec;

/// Control steps timed per platform.
const STEPS: usize = 3000;

pub fn execute(ctx: &Ctx) -> anyhow::Result<()> {
    let mut parts = Vec::new();
    let mut results = Vec::new();
    for spec in ["flat", "sine-pitch:7@0.25"] {
        let platform: PlatformSpec = spec.parse()?;
        let mut env = ctx.make_env(platform)?;
        let dt = env.control_dt_s();
        let zero = [0.0; 10];
        let mut episode = 0u64;
        env.reset(derive_seed(ctx.config.seed, &[stream::BENCH, episode]));
        let watch = Stopwatch::start();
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
        let wall = watch.wall_s();
        let cpu = watch.cpu_s();
        let steps_per_s = STEPS as f64 / wall;
        let real_time = STEPS as f64 * dt / wall;
        let steps_per_cpu_s = cpu.map(|c| STEPS as f64 / c);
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
            "cpu_s": cpu,
            "control_steps_per_cpu_s": steps_per_cpu_s,
            "real_time_factor_cpu": steps_per_cpu_s.map(|r| r * dt),
        });
        ctx.emit(&value, || {
            format!(
                "{spec}: {STEPS} control steps in {wall:.2} s wall, {} s CPU ({} episodes): {steps_per_s:.0} control steps/s wall ({real_time:.1}x real time), {} per CPU second",
                cpu.map_or("?".into(), |c| format!("{c:.2}")),
                episode + 1,
                steps_per_cpu_s.map_or("?".into(), |r| format!("{r:.0}"))
            )
        });
        parts.push(format!(
            "{spec} {steps_per_s:.0} steps/s wall ({real_time:.1}x), {} steps/CPU-s ({}x)",
            steps_per_cpu_s.map_or("?".into(), |r| format!("{r:.0}")),
            steps_per_cpu_s.map_or("?".into(), |r| format!("{:.1}", r * dt))
        ));
        results.push(value);
    }
    let summary =
        serde_json::json!({"summary": true, "bench": "sim", "threads": 1, "results": results});
    ctx.emit(&summary, || {
        format!("bench sim (1 thread): {}", parts.join(", "))
    });
    Ok(())
}
