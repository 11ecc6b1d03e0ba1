//! DDPG end to end on the classic pendulum swing-up (Gymnasium's `Pendulum-v1`), on the
//! library's public API alone: an environment behind [`Env`], the agent's loop (`act`;
//! `observe`, which stores the step and runs the updates once learning starts;
//! `end_episode`), then a greedy evaluation.
//!
//! `cargo run --release --example ddpg_pendulum [STEPS]` (default 20000 steps, 100
//! episodes, about 5 s on one core): the mean return of ten episodes climbs from about
//! −1200 (random torques) to above −200 (swung up and held), as `rl::tests` checks.

use naohrl::env::Env;
use naohrl::nn::Normalizer;
use naohrl::rl::ddpg_config::DdpgConfig;
use naohrl::rl::pendulum::Pendulum;
use naohrl::rl::Ddpg;
use naohrl::seeding::{derive_seed, rng_for};

/// Root of the episodes' seeds (training episode i: `derive_seed(ENV_SEED, &[i])`).
const ENV_SEED: u64 = 1000;
/// Greedy episodes at the end, on seeds no training episode used.
const EVAL_EPISODES: u64 = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = match std::env::args().nth(1) {
        Some(arg) => arg.parse().map_err(|e| format!("STEPS {arg:?}: {e}"))?,
        None => 20_000,
    };
    // The settings of the library's swing-up check; everything else DDPG's defaults.
    let config = DdpgConfig {
        gamma: 0.98,
        tau: 0.005,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        batch_size: 128,
        replay_capacity: 20_000,
        random_steps: 1000,
        learning_starts: 1000,
        ..DdpgConfig::default()
    };
    let mut env = Pendulum::new();
    // Observations are already O(1) (cos θ, sin θ, θ̇ ≤ 8): no normalisation.
    let norm = Normalizer::identity(env.observation_dim());
    let (dim, bound) = (env.action_dim(), env.action_bound());
    let mut agent = Ddpg::new(config, norm, dim, bound, rng_for(0, &[100]))?;

    let mut returns: Vec<f64> = Vec::new();
    let mut critic_loss = f64::NAN;
    let mut obs = env.reset(derive_seed(ENV_SEED, &[0]));
    let mut episode_return = 0.0;
    for _ in 0..steps {
        // Uniform random torques for `random_steps`, then μ(s) plus Gaussian noise.
        let action = agent.act(&obs)?;
        let step = env.step(&action)?;
        // Only a terminal state stops the bootstrap; the pendulum's time limit does not.
        let (next, terminated) = (&step.observation, step.terminated);
        if let Some(u) = agent.observe(&obs, &action, step.reward, next, terminated)? {
            critic_loss = u.critic_loss;
        }
        episode_return += step.reward;
        let done = step.done();
        obs = step.observation;
        if done {
            agent.end_episode();
            returns.push(episode_return);
            if returns.len() % 10 == 0 {
                let last10 = returns[returns.len() - 10..].iter().sum::<f64>() / 10.0;
                let n = returns.len();
                println!("episodes {n:>3}: mean return {last10:8.1}, critic loss {critic_loss:.3}");
            }
            obs = env.reset(derive_seed(ENV_SEED, &[returns.len() as u64]));
            episode_return = 0.0;
        }
    }

    let mut total = 0.0;
    for episode in 0..EVAL_EPISODES {
        let mut obs = env.reset(derive_seed(ENV_SEED + 1, &[episode]));
        loop {
            let step = env.step(&agent.act_greedy(&obs)?)?;
            total += step.reward;
            if step.done() {
                break;
            }
            obs = step.observation;
        }
    }
    let mean = total / EVAL_EPISODES as f64;
    println!("greedy policy: mean return {mean:.1} over {EVAL_EPISODES} episodes");
    Ok(())
}
