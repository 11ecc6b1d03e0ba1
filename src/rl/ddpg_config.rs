//! DDPG hyperparameters (`[ddpg]` in the config). Defaults are those of the DDPG paper
//! (Lillicrap et al. 2016, section 7) where it gives them; Xi & Chen give none.
//!
//! | key | meaning | default | range |
//! |---|---|---|---|
//! | `gamma` | discount factor γ | 0.99 | [0, 1) |
//! | `tau` | Polyak rate of the target networks, θ' ← τθ + (1−τ)θ' | 0.001 | (0, 1] |
//! | `actor_lr` | Adam step size of the actor | 1e-4 | (0, 1) |
//! | `critic_lr` | Adam step size of the critic | 1e-3 | (0, 1) |
//! | `actor_hidden` | hidden widths of μ(s) (ReLU), output tanh × bound | [400, 300] | ≥ 1 layer, each ≥ 1 |
//! | `critic_hidden` | hidden widths of Q(s, a) (ReLU), output linear | [400, 300] | ≥ 1 layer, each ≥ 1 |
//! | `batch_size` | minibatch size N | 64 | ≥ 1 |
//! | `replay_capacity` | transitions kept (oldest overwritten), preallocated | 200000 | ≥ batch_size |
//! | `random_steps` | first steps with uniform random actions instead of μ(s) + noise | 1000 | ≥ 0 |
//! | `learning_starts` | stored transitions before the first update | 1000 | ≥ batch_size |
//! | `updates_per_step` | gradient updates per environment step | 1 | ≥ 1 |
//! | `noise_std` | Gaussian exploration noise σ, as a fraction of the action bound | 0.1 | ≥ 0 |
//! | `actor_delay_updates` | critic-only updates before the actor learns | 0 | ≥ 0 |
//! | `n_step` | steps per stored transition: r = Σ_{k<n} γ^k r_k, bootstrap γ^n Q' | 1 | [1, 100] |
//! | `prior_l2` | weight λ₀ of λ₀·mean ((a − μ₀(s))/bound)² in the actor's loss, μ₀ the starting actor | 0 | ≥ 0 |
//! | `action_bound_rad` | output bound of the robot's actor (rad per joint) | 0.1 | (0, 0.1] |
//! | `twin_critics` | TD3's clipped double Q: two critics, the smaller target value | false | |
//! | `target_noise_std` | TD3's target policy smoothing σ, fraction of the bound | 0 | [0, 10] |
//! | `target_noise_clip` | clip of that noise, fraction of the bound | 0.5 | [0, 10] |
//! | `actor_update_every` | TD3's delayed policy: actor and targets every k-th update | 1 | ≥ 1 |
//!
//! The paper's L2 weight decay on the critic (1e-2) and Ornstein-Uhlenbeck noise are left
//! out, as in the Stable-Baselines3 and cleanrl implementations.

use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;

/// DDPG hyperparameters; see the module doc for the table of meanings and ranges.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Discount factor γ (default 0.99).
    pub gamma: f64,
    /// Polyak rate τ of the target networks (default 0.001).
    pub tau: f64,
    /// Adam step size of the actor (default 1e-4).
    pub actor_lr: f64,
    /// Adam step size of the critic (default 1e-3).
    pub critic_lr: f64,
    /// Hidden layer widths of the actor (default [400, 300]).
    pub actor_hidden: Vec<usize>,
    /// Hidden layer widths of the critic (default [400, 300]).
    pub critic_hidden: Vec<usize>,
    /// Minibatch size (default 64).
    pub batch_size: usize,
    /// Replay buffer capacity in transitions (default 200000).
    pub replay_capacity: usize,
    /// Environment steps with uniform random actions at the start (default 1000).
    pub random_steps: usize,
    /// Stored transitions before updates start (default 1000).
    pub learning_starts: usize,
    /// Gradient updates per environment step (default 1).
    pub updates_per_step: usize,
    /// Exploration noise σ as a fraction of the action bound (default 0.1).
    pub noise_std: f64,
    /// Critic-only updates before the actor's first step (default 0). A fresh critic's
    /// ∂Q/∂a is noise, and Adam turns even tiny gradients into full-size steps, so an
    /// actor updated from the start can saturate before the critic knows anything.
    pub actor_delay_updates: u64,
    /// Weight λ₀ of λ₀·mean_d ((a_d − μ₀(s)_d) / bound)² added to the actor's loss, μ₀ the
    /// actor the agent started from (for `hrl` the pretrained one; default 0: the paper's
    /// DDPG). The actor then moves from its start only where the critic's gain outweighs
    /// the distance, so fine-tuning cannot wander far from a good prior on a critic that
    /// is still wrong. A departure from the paper.
    pub prior_l2: f64,
    /// Steps per stored transition (n-step returns, Sutton & Barto ch. 7; Rainbow, D4PG):
    /// r = Σ_{k<n} γ^k r_{t+k}, bootstrapped with γ^n Q'(s_{t+n}, μ'(s_{t+n})); an episode's
    /// last steps are stored with the steps left (default 1: the paper's one-step DDPG).
    /// The CoP answers an ankle's move over a few control steps, and the first step's
    /// answer has the other sign, so a one-step target carries the move's effect back
    /// only through a still-wrong critic.
    pub n_step: usize,
    /// Bound of the robot's learned actor, tanh × this (rad per joint, default 0.1, at
    /// most the environment's 0.1). Used by `pretrain` and `train`; a tighter bound keeps
    /// a policy whose critic is still wrong from tipping the robot over.
    pub action_bound_rad: f64,
    /// TD3's clipped double Q (Fujimoto et al. 2018): two critics, the target takes the
    /// smaller of their target values, the actor follows the first. Counters the
    /// over-estimated ∂Q/∂a that drives a DDPG actor to its bounds (default false: the
    /// paper's DDPG).
    pub twin_critics: bool,
    /// TD3's target policy smoothing: N(0, σ²) noise, σ = this × the action bound, clipped
    /// to ±`target_noise_clip` × the bound, on the target action (default 0: none).
    pub target_noise_std: f64,
    /// Clip of the target-action noise, fraction of the action bound (default 0.5).
    pub target_noise_clip: f64,
    /// Actor and target updates every this many critic updates (TD3's delayed policy
    /// update: 2; default 1).
    pub actor_update_every: usize,
}

/// The default actor bound: the balance task's (`task::ACTION_BOUND_RAD`, which a config
/// test holds it to).
pub const DEFAULT_ACTION_BOUND_RAD: f64 = 0.1;

impl Default for DdpgConfig {
    fn default() -> Self {
        DdpgConfig {
            gamma: 0.99,
            tau: 0.001,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            actor_hidden: vec![400, 300],
            critic_hidden: vec![400, 300],
            batch_size: 64,
            replay_capacity: 200_000,
            random_steps: 1000,
            learning_starts: 1000,
            updates_per_step: 1,
            noise_std: 0.1,
            actor_delay_updates: 0,
            prior_l2: 0.0,
            n_step: 1,
            action_bound_rad: DEFAULT_ACTION_BOUND_RAD,
            twin_critics: false,
            target_noise_std: 0.0,
            target_noise_clip: 0.5,
            actor_update_every: 1,
        }
    }
}

impl DdpgConfig {
    /// Checks that the actor's bound fits the environment it will drive (`env_bound`, the
    /// environment's own action bound).
    pub fn validate_action_bound(&self, env_bound: f64) -> Result<(), ConfigError> {
        if self.action_bound_rad > 0.0 && self.action_bound_rad <= env_bound {
            return Ok(());
        }
        Err(ConfigError::invalid(
            "ddpg.action_bound_rad",
            format!(
                "{} must lie in (0, {env_bound}] (the environment's action bound)",
                self.action_bound_rad
            ),
        ))
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let key = |k: &str| format!("ddpg.{k}");
        let check = |ok: bool, k: &str, msg: &str| {
            if ok {
                Ok(())
            } else {
                Err(ConfigError::invalid(key(k), msg.to_string()))
            }
        };
        check(
            (0.0..1.0).contains(&self.gamma),
            "gamma",
            &format!("{} must lie in [0, 1)", self.gamma),
        )?;
        check(
            self.tau > 0.0 && self.tau <= 1.0,
            "tau",
            &format!("{} must lie in (0, 1]", self.tau),
        )?;
        for (k, lr) in [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr)] {
            check(lr > 0.0 && lr < 1.0, k, &format!("{lr} must lie in (0, 1)"))?;
        }
        for (k, hidden) in [
            ("actor_hidden", &self.actor_hidden),
            ("critic_hidden", &self.critic_hidden),
        ] {
            check(
                !hidden.is_empty() && !hidden.contains(&0) && hidden.iter().all(|&h| h <= 65536),
                k,
                &format!("{hidden:?}: need at least one hidden layer, widths 1..=65536"),
            )?;
        }
        check(self.batch_size >= 1, "batch_size", "must be at least 1")?;
        check(
            self.replay_capacity >= self.batch_size,
            "replay_capacity",
            &format!(
                "{} must be at least batch_size ({})",
                self.replay_capacity, self.batch_size
            ),
        )?;
        check(
            self.learning_starts >= self.batch_size,
            "learning_starts",
            &format!(
                "{} must be at least batch_size ({})",
                self.learning_starts, self.batch_size
            ),
        )?;
        check(
            self.updates_per_step >= 1,
            "updates_per_step",
            "must be at least 1",
        )?;
        check(
            self.actor_update_every >= 1,
            "actor_update_every",
            "must be at least 1",
        )?;
        for (k, v) in [
            ("target_noise_std", self.target_noise_std),
            ("target_noise_clip", self.target_noise_clip),
        ] {
            check(
                v.is_finite() && (0.0..=10.0).contains(&v),
                k,
                &format!("{v} must be a fraction of the action bound in [0, 10]"),
            )?;
        }
        check(
            self.action_bound_rad > 0.0 && self.action_bound_rad.is_finite(),
            "action_bound_rad",
            &format!("{} must be a bound > 0", self.action_bound_rad),
        )?;
        check(
            (1..=100).contains(&self.n_step),
            "n_step",
            &format!("{} must lie in [1, 100]", self.n_step),
        )?;
        for (k, s) in [("noise_std", self.noise_std), ("prior_l2", self.prior_l2)] {
            check(
                s >= 0.0 && s.is_finite(),
                k,
                &format!("{s} must be a finite number >= 0"),
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_name_their_key() {
        DdpgConfig::default().validate().unwrap();
        let bad = DdpgConfig {
            gamma: 1.0,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("ddpg.gamma"));
        let bad = DdpgConfig {
            actor_hidden: vec![],
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("actor_hidden"));
        let bad = DdpgConfig {
            learning_starts: 10,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }
}
