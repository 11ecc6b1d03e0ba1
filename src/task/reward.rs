//! The balance task's reward (the paper's Section IV, with two decisions of ours):
//!
//! - a fall pays `task.fall_reward`;
//! - a step the metric counts (physical single support, [`super::target`]) pays the shaped
//!   term exp(-½ Σ (e_i/ℓ)²/ψ) over the CoP error e (ℓ = `task.reward_length_m`), plus
//!   `task.stable_reward` when |e| ≤ `task.stable_radius_m`. The bonus sits *on top of* the
//!   shaped term, so for any bonus ≥ 0 the reward never pays less closer to the target (the
//!   paper's "+10 inside the stable region" read as a replacement would pay 0 there with a
//!   bonus of 0, and less than 1 just outside it);
//! - every other step (gait-clock double support, or the swing foot already loaded) pays
//!   `task.uncounted_step_reward` (default 0). There the CoP travels between the feet by
//!   design: scoring it against the support foot's target would penalise the weight shift
//!   the walk needs, and the metric does not count those steps either.

use crate::task::config::TaskConfig;
use crate::task::StepInfo;

/// The reward of a step with diagnostics `info`.
pub fn reward(task: &TaskConfig, info: &StepInfo) -> f64 {
    if info.fell {
        return task.fall_reward;
    }
    if !info.physical_single_support {
        return task.uncounted_step_reward;
    }
    shaped_reward(task, info.cop_error_m)
}

/// The reward of a counted step with CoP error `error_m` (m, ≥ 0).
pub fn shaped_reward(task: &TaskConfig, error_m: f64) -> f64 {
    let e = error_m / task.reward_length_m;
    let shaped = (-0.5 * e * e / task.reward_psi).exp();
    let bonus = if error_m <= task.stable_radius_m {
        task.stable_reward
    } else {
        0.0
    };
    shaped + bonus
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Foot, SupportPhase};

    fn info(error_m: f64) -> StepInfo {
        StepInfo {
            time_s: 1.0,
            phase: SupportPhase::Single,
            support_foot: Foot::Left,
            measured_cop_m: [0.02 + error_m, 0.0044],
            desired_cop_m: [0.02, 0.0044],
            cop_error_m: error_m,
            swing_load_fraction: 0.0,
            physical_single_support: true,
            distance_m: 0.0,
            platform_pitch_rad: 0.0,
            platform_roll_rad: 0.0,
            fell: false,
            gait_cycle_phase: 0.0,
            offset_rad: [0.0; 10],
            cop_error_sum_m: [0.0; 2],
            sensed_tilt_rad: [0.0; 2],
            heading_rad: 0.0,
        }
    }

    #[test]
    fn reward_never_pays_less_closer_to_the_target() {
        for bonus in [0.0, 10.0] {
            let task = TaskConfig {
                stable_reward: bonus,
                ..TaskConfig::default()
            };
            let grid: Vec<f64> = (0..=8000).map(|i| i as f64 * 1e-5).collect(); // 0–8 cm
            for w in grid.windows(2) {
                let (near, far) = (reward(&task, &info(w[0])), reward(&task, &info(w[1])));
                assert!(
                    near >= far,
                    "bonus {bonus}: r({}) = {near} < r({}) = {far}",
                    w[0],
                    w[1]
                );
            }
            // Continuous at the radius with no bonus: 5 mm and 5.01 mm pay about the same.
            if bonus == 0.0 {
                let r = task.stable_radius_m;
                assert!((reward(&task, &info(r)) - reward(&task, &info(r + 1e-5))).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn reward_has_the_documented_values() {
        let task = TaskConfig::default();
        // e = 0.02 m / 0.02 m = 1: exp(-0.5 · 1 / 0.5) = exp(-1).
        assert!((reward(&task, &info(0.02)) - (-1f64).exp()).abs() < 1e-12);
        // Inside the stable radius: the shaped term plus the bonus.
        let inside = (-0.5 * 0.1f64.powi(2) / 0.5).exp() + task.stable_reward;
        assert!((reward(&task, &info(0.002)) - inside).abs() < 1e-12);
        let mut fell = info(0.002);
        fell.fell = true;
        assert_eq!(reward(&task, &fell), task.fall_reward);
        // Steps the metric does not count pay the configured constant, whatever the error.
        let mut double = info(0.0);
        double.physical_single_support = false;
        assert_eq!(reward(&task, &double), task.uncounted_step_reward);
        double.cop_error_m = 0.06;
        assert_eq!(reward(&task, &double), task.uncounted_step_reward);
    }
}
