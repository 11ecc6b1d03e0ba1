//! Task config (`[task]`): reward, how actions combine with the gait, episode limits.

use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;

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

impl ActionMode {
    /// The offset after applying `action` (already clipped) to `offset`.
    pub fn next_offset(self, offset: f64, action: f64, limit: f64) -> f64 {
        match self {
            ActionMode::PerStep => action,
            ActionMode::Accumulated => (offset + action).clamp(-limit, limit),
        }
    }

    /// The action that moves `offset` to `desired` (a controller that plans offsets, like
    /// the feedback baseline, acts through this).
    pub fn action_for(self, offset: f64, desired: f64) -> f64 {
        match self {
            ActionMode::PerStep => desired,
            ActionMode::Accumulated => desired - offset,
        }
    }
}

/// Where a sinusoidal platform starts its cycle at `reset`.
///
/// - `zero` (default, the paper's Figure 7): angle(0) = 0, every episode sees the start of
///   the cycle. At 0.013 Hz a 10 s episode then sees the platform rise from 0° to 5° only.
/// - `random`: the cycle starts at a phase drawn uniformly from the episode's seed, so short
///   episodes together see every part of the cycle (tilted both ways, rising and falling).
///   Static platforms are unaffected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlatformPhase {
    Zero,
    Random,
}

/// The largest `task.offset_limit_rad` accepted (rad): about 46°, more than any slope of
/// the paper's grids asks the ankles to lean.
pub const MAX_OFFSET_LIMIT_RAD: f64 = 0.8;

/// `[task]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// How actions combine with the gait (default "per-step"; see [`ActionMode`]).
    pub action_mode: ActionMode,
    /// The largest offset from the gait per joint (rad, default 0.1, the paper's action
    /// bound), in both modes: `per-step` clips each action (which is the offset) to it,
    /// `accumulated` clips each action to ±0.1 and the sum it builds to it. Above 0.1 a departure from the paper: to stand on a slope the ankles must lean
    /// about as far as the slope, and ±0.1 rad (5.7°) is what limits the slopes walked
    /// (docs/results.md, "Robustness (Figures 11–12)"). A learner's own action stays within ±0.1
    /// (`ddpg.action_bound_rad`); the `feedback` baseline's offset may reach this limit
    /// (`feedback.max_offset_rad`).
    pub offset_limit_rad: f64,
    /// Episode time limit (s, default 40): reaching it truncates the episode.
    pub max_episode_s: f64,
    /// The episode is truncated when the front toe comes this close to the platform's
    /// front edge (m, default 0.02).
    pub end_margin_m: f64,
    /// Reward on a fall (default -10).
    pub fall_reward: f64,
    /// Bonus added to the shaped term inside the stable region around the desired CoP
    /// (default +10, the paper's; ≥ 0, so that the reward never pays less closer to the
    /// target; `task::reward`). The shipped configs use 0: measured, the +10 spikes make
    /// DDPG's actor drift into falls (docs/results.md, "Findings from before the
    /// measurement change").
    pub stable_reward: f64,
    /// Radius of the stable region (m, default 0.005).
    pub stable_radius_m: f64,
    /// Length that scales the CoP error inside exp(-½ eᵀΨ⁻¹e), Ψ = `reward_psi`·I
    /// (m, default 0.02): e = error / scale. With metres the term would be flat (errors are
    /// centimetres); with 0.02 m it is 0.78, 0.37, 0.11 at 1, 2, 3 cm.
    pub reward_length_m: f64,
    /// Diagonal of Ψ (default 0.5, the paper's).
    pub reward_psi: f64,
    /// Reward of a step the metric does not count (gait-clock double support, or the swing
    /// foot loaded; default 0): there the CoP moves between the feet by design.
    pub uncounted_step_reward: f64,
    /// Offset (m, x forward, y outward on either foot) of the desired CoP from the centre
    /// of the support foot's four sensors (default [0, 0]: the centre). The reward, the
    /// metric, the model-based cost and the action table all aim at this one point.
    pub desired_cop_offset_m: [f64; 2],
    /// A gait-clock single-support step counts as physical single support (metric and
    /// reward) when the swing foot carries less than this share of the summed FSR load
    /// (default 0.02). An unloaded foot reads about 0.3% of the robot's weight in FSR
    /// noise (σ = 0.1 N per sensor, clamped at 0); 2% (about 1 N) is above that noise and
    /// below any real contact (docs/results.md, "The physical single-support threshold").
    pub single_support_max_swing_load: f64,
    /// Where a sinusoidal platform starts its cycle at reset (default "zero"; see
    /// [`PlatformPhase`]).
    pub platform_phase: PlatformPhase,
    /// Spread (degrees, default 0) of the platform around the stage's, drawn afresh at
    /// every reset from the episode's seed: a static pitch θ becomes θ + u, a sinusoid's
    /// amplitude A becomes max(0, A + u), u uniform in [−spread, +spread]. A departure from
    /// the paper (training on one slope only): a learner then sees the states of the
    /// neighbouring slopes the robustness grids try it on. It applies to every episode
    /// of the task, training and greedy evaluations alike (both draw from their own seeds,
    /// shared by every method); robustness rounds and `sweep-feedback`'s platforms are
    /// exact (they set it to 0).
    pub platform_spread_deg: f64,
    /// Standard deviation (rad, default 0.0087 ≈ 0.5°) of the noise on the sensed platform
    /// tilt (`StepInfo::sensed_tilt_rad`, the `platform-tilt` observation extra): the
    /// support foot's attitude as the robot's inertial unit and leg encoders would give
    /// it, the platform's true pitch and roll plus fresh Gaussian noise at every step.
    pub tilt_noise_rad: f64,
    /// Gain (rad of ankle pitch per rad of heading, default 0: off) of the gait's heading
    /// hold: −gain × the torso's mean heading in the platform frame over the last gait step
    /// (`StepInfo::heading_rad`, what the inertial unit's yaw gives), within ±0.1 rad, is
    /// added to the left ankle's pitch target and taken from the right's for the next step,
    /// on top of the action. Ankles pitched apart turn the walk the same way on every slope
    /// (0.02 rad: off the platform's side within 25 s, flat or 6°); a common ankle roll,
    /// which a controller's offsets hold, turns it too, with a sign that flips uphill with
    /// the ankles leaning forward, so it cannot steer. A departure from the paper's gait
    /// (no heading control), the same for every controller.
    pub heading_hold_rad_per_rad: f64,
    /// Heading the hold lets pass (rad, default 0): it acts on the mean heading's excess
    /// beyond ±this, so that a walk that wavers within it is left alone.
    pub heading_hold_deadband_rad: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            action_mode: ActionMode::PerStep,
            offset_limit_rad: crate::task::layout::ACTION_BOUND_RAD,
            max_episode_s: 40.0,
            end_margin_m: 0.02,
            fall_reward: -10.0,
            stable_reward: 10.0,
            stable_radius_m: 0.005,
            reward_length_m: 0.02,
            reward_psi: 0.5,
            uncounted_step_reward: 0.0,
            desired_cop_offset_m: [0.0, 0.0],
            single_support_max_swing_load: 0.02,
            platform_phase: PlatformPhase::Zero,
            platform_spread_deg: 0.0,
            tilt_noise_rad: 0.0087,
            heading_hold_rad_per_rad: 0.0,
            heading_hold_deadband_rad: 0.0,
        }
    }
}

impl TaskConfig {
    /// The bound each action component is clipped to (rad): the offset limit in `per-step`
    /// (the action is the offset), the paper's ±0.1 otherwise (the action is a change).
    pub fn action_clip_rad(&self) -> f64 {
        match self.action_mode {
            ActionMode::PerStep => self.offset_limit_rad,
            ActionMode::Accumulated => crate::task::layout::ACTION_BOUND_RAD,
        }
    }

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
        if self.offset_limit_rad > MAX_OFFSET_LIMIT_RAD {
            return Err(ConfigError::invalid(
                "task.offset_limit_rad",
                format!(
                    "{} rad is beyond {MAX_OFFSET_LIMIT_RAD} rad (the paper's bound is 0.1)",
                    self.offset_limit_rad
                ),
            ));
        }
        check("task.platform_spread_deg", self.platform_spread_deg, false)?;
        if self.platform_spread_deg > 30.0 {
            return Err(ConfigError::invalid(
                "task.platform_spread_deg",
                format!("{}° must be at most 30°", self.platform_spread_deg),
            ));
        }
        check("task.tilt_noise_rad", self.tilt_noise_rad, false)?;
        check(
            "task.heading_hold_rad_per_rad",
            self.heading_hold_rad_per_rad,
            false,
        )?;
        check(
            "task.heading_hold_deadband_rad",
            self.heading_hold_deadband_rad,
            false,
        )?;
        if self.heading_hold_rad_per_rad > 10.0 {
            return Err(ConfigError::invalid(
                "task.heading_hold_rad_per_rad",
                format!(
                    "{} must be at most 10 rad/rad",
                    self.heading_hold_rad_per_rad
                ),
            ));
        }
        check("task.max_episode_s", self.max_episode_s, true)?;
        check("task.end_margin_m", self.end_margin_m, false)?;
        check("task.stable_radius_m", self.stable_radius_m, false)?;
        check("task.reward_length_m", self.reward_length_m, true)?;
        check("task.reward_psi", self.reward_psi, true)?;
        check("task.stable_reward", self.stable_reward, false).map_err(|_| {
            ConfigError::invalid(
                "task.stable_reward",
                format!(
                    "{} must be a finite number >= 0 (a negative bonus would pay less closer \
                     to the target)",
                    self.stable_reward
                ),
            )
        })?;
        let share = self.single_support_max_swing_load;
        if !(share > 0.0 && share <= 0.5) {
            return Err(ConfigError::invalid(
                "task.single_support_max_swing_load",
                format!("{share} must be a share of the load in (0, 0.5]"),
            ));
        }
        if !self
            .desired_cop_offset_m
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 0.1)
        {
            return Err(ConfigError::invalid(
                "task.desired_cop_offset_m",
                "must be finite and within 0.1 m of the sensor centre",
            ));
        }
        for (key, v) in [
            ("task.fall_reward", self.fall_reward),
            ("task.uncounted_step_reward", self.uncounted_step_reward),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::invalid(key, format!("{v} must be finite")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_for_inverts_next_offset_in_every_mode() {
        for mode in [ActionMode::PerStep, ActionMode::Accumulated] {
            for (offset, desired) in [(0.04, 0.05), (-0.02, 0.1), (0.29, -0.3)] {
                let a = mode.action_for(offset, desired);
                assert!(
                    (mode.next_offset(offset, a, 0.3) - desired).abs() < 1e-15,
                    "{mode:?}"
                );
            }
        }
        // Accumulated offsets stop at the limit.
        assert_eq!(ActionMode::Accumulated.next_offset(0.29, 0.1, 0.3), 0.3);
    }

    #[test]
    fn a_negative_or_non_finite_heading_gain_is_refused_by_name() {
        for gain in [-0.1, f64::NAN, f64::INFINITY, 11.0] {
            let err = TaskConfig {
                heading_hold_rad_per_rad: gain,
                ..TaskConfig::default()
            }
            .validate()
            .unwrap_err();
            assert!(
                err.to_string().contains("task.heading_hold_rad_per_rad"),
                "{err}"
            );
        }
        let held = TaskConfig {
            heading_hold_rad_per_rad: 0.5,
            ..TaskConfig::default()
        };
        assert!(held.validate().is_ok());
    }
}
