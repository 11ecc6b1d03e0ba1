//! Task config (`[task]`): reward, how actions combine with the gait, episode limits.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// How the action Δq combines with the nominal gait's joint targets.
///
/// - `per-step` (default): target(t) = gait(t) + a_t. Each action is an offset from the
///   gait for one control step. Chosen because (1) the corrected gait never leaves a
///   ±0.1 rad band around a gait that walks, so random exploration during data collection
///   stays near walking instead of random-walking into falls; (2) the transition depends
///   on (s_t, a_t) and not on a hidden running sum, which is what the GP model of
///   s_{t+1} = f(s_t, a_t) assumes; (3) a policy can still hold a persistent correction
///   (e.g. against a slope) by outputting it at every step, since the state tells it where
///   it is. What it gives up is range: at most 0.1 rad per joint.
/// - `accumulated`: target(t) = gait(t) + Σ_{k≤t} a_k, the sum clamped to
///   ±`offset_limit_rad`. Unbounded persistence with small actions, at the cost of drift
///   under exploration and a transition that depends on the hidden sum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionMode {
    PerStep,
    Accumulated,
}

/// `[task]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// How actions combine with the gait (default "per-step"; see [`ActionMode`]).
    pub action_mode: ActionMode,
    /// Clamp of the accumulated offset per joint (rad, default 0.3; `accumulated` only).
    pub offset_limit_rad: f64,
    /// Episode time limit (s, default 40): reaching it truncates the episode.
    pub max_episode_s: f64,
    /// The episode is truncated when the front toe comes this close to the platform's
    /// front edge (m, default 0.02).
    pub end_margin_m: f64,
    /// Reward on a fall (default -10).
    pub fall_reward: f64,
    /// Reward inside the stable region around the desired CoP (default +10).
    pub stable_reward: f64,
    /// Radius of the stable region (m, default 0.005).
    pub stable_radius_m: f64,
    /// Length that scales the CoP error inside exp(-½ eᵀΨ⁻¹e), Ψ = `reward_psi`·I
    /// (m, default 0.02): e = error / scale. With metres the term would be flat (errors are
    /// centimetres); with 0.02 m it is 0.78, 0.37, 0.11 at 1, 2, 3 cm.
    pub reward_length_m: f64,
    /// Diagonal of Ψ (default 0.5, the paper's).
    pub reward_psi: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            action_mode: ActionMode::PerStep,
            offset_limit_rad: 0.3,
            max_episode_s: 40.0,
            end_margin_m: 0.02,
            fall_reward: -10.0,
            stable_reward: 10.0,
            stable_radius_m: 0.005,
            reward_length_m: 0.02,
            reward_psi: 0.5,
        }
    }
}

impl TaskConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let check = |key: &str, v: f64, positive: bool| {
            if !v.is_finite() || (positive && v <= 0.0) || v < 0.0 {
                Err(ConfigError::invalid(
                    key,
                    format!(
                        "{v} must be a finite number {}",
                        if positive { "> 0" } else { ">= 0" }
                    ),
                ))
            } else {
                Ok(())
            }
        };
        check("task.offset_limit_rad", self.offset_limit_rad, true)?;
        check("task.max_episode_s", self.max_episode_s, true)?;
        check("task.end_margin_m", self.end_margin_m, false)?;
        check("task.stable_radius_m", self.stable_radius_m, false)?;
        check("task.reward_length_m", self.reward_length_m, true)?;
        check("task.reward_psi", self.reward_psi, true)?;
        for (key, v) in [
            ("task.fall_reward", self.fall_reward),
            ("task.stable_reward", self.stable_reward),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::invalid(key, format!("{v} must be finite")));
            }
        }
        Ok(())
    }
}
