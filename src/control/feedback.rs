//! The classical baseline `feedback`: integral CoP feedback on the ankles, on the same
//! action space as the learners, learning nothing. It is the yardstick that tells how much
//! of the CoP error the action space can remove.
//!
//! On every physical single-support step (`task::target`) the support foot's CoP error
//! e = measured − desired (m, its ankle frame) is integrated into two offsets,
//!
//! o_pitch ← clamp(o_pitch + k_pitch·e_x),  o_roll ← clamp(o_roll + k_roll·e_y),
//!
//! applied to both ankle pitches and both ankle rolls; other steps hold the offsets (there
//! the CoP moves between the feet by design). A lean from the sensed platform pitch,
//! −k_tilt·pitch, is added to the ankle pitches at every step (`pitch_per_tilt`, default 0),
//! the sum clamped like the offsets. The offsets start at 0 in every episode and
//! are clamped to ±`feedback.max_offset_rad` (anti-windup). The action is whatever moves
//! the environment's offset to the integrated one under `task.action_mode`
//! ([`ActionMode::action_for`]): the offset itself per step, its change when accumulated,
//! so that the servo target is the same in every mode.
//!
//! Signs, measured: a negative ankle-pitch offset moves the CoP forward, so k_pitch > 0
//! pulls a CoP that lies behind the target (e_x < 0) forward. The gains per stage come from
//! `naohrl sweep-feedback` (docs/results.md, "The feedback baseline's gains").

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{ControlError, Controller};
use crate::config_error::ConfigError;
use crate::task::config::{ActionMode, TaskConfig};
use crate::task::{StepInfo, ACTION_BOUND_RAD, ACTION_DIM};

/// Ankle joints in the action vector (`task::layout::JOINT_NAMES`).
pub const ANKLE_PITCH: [usize; 2] = [3, 8];
pub const ANKLE_ROLL: [usize; 2] = [4, 9];

/// One set of integral gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedbackGains {
    /// Ankle-pitch offset added per control step per metre of CoP x error (rad/(m·step)).
    pub pitch_rad_per_m_step: f64,
    /// Ankle-roll offset added per control step per metre of CoP y error (rad/(m·step)).
    pub roll_rad_per_m_step: f64,
    /// Ankle-pitch lean per radian of the sensed platform pitch (rad/rad, default 0: the
    /// integral baseline alone): −k·pitch is added to both ankle pitches at every step,
    /// from the first one on, so that the robot leans into a slope before its integrator
    /// has wound up (it integrates in single support only, and a steep slope topples the
    /// robot during the first double support). A departure from the paper (its robot has
    /// no such baseline): it reads the inertial tilt (`task.tilt_noise_rad`).
    #[serde(default)]
    pub pitch_per_tilt: f64,
}

/// `[feedback]`: the baseline's gains by name (one per stage by default) and the sweep
/// that chooses them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FeedbackConfig {
    /// Gains by name; `feedback:NAME` runs them, and `train --method feedback` on a stage
    /// uses the stage's name (defaults: every stage 0.02 rad/(m·step) pitch, 0 roll; the
    /// shipped configs set the values `naohrl sweep-feedback` chose).
    pub gains: BTreeMap<String, FeedbackGains>,
    /// Clamp of each integrated offset (rad, default 0.1, the paper's action bound; at most
    /// `task.offset_limit_rad`, which a larger value needs raised with it: a departure).
    pub max_offset_rad: f64,
    /// `naohrl sweep-feedback`: pitch gains tried (rad/(m·step)).
    pub sweep_pitch_rad_per_m_step: Vec<f64>,
    /// `naohrl sweep-feedback`: roll gains tried (rad/(m·step)).
    pub sweep_roll_rad_per_m_step: Vec<f64>,
    /// `naohrl sweep-feedback`: greedy episodes per gain pair (the evaluation seeds of
    /// `train`, trial 0, 1, …; default 6).
    pub sweep_episodes: usize,
    /// `naohrl sweep-feedback`: tilt leans tried (`pitch_per_tilt`, rad/rad; default [0]).
    pub sweep_pitch_per_tilt: Vec<f64>,
    /// `naohrl sweep-feedback`: the platforms every gain set is tried on, as offsets
    /// (degrees) of the stage's steepness (a static slope made steeper by the offset in its
    /// own direction, or a sinusoid's amplitude; `task::env::shifted_platform`). Default
    /// [0]: the stage's platform alone. Gains that hold across the robustness grid's slopes
    /// need the slopes around the stage's: [-7, -3, 0, 3, 5, 8] on the 7° stages gives
    /// 0, 4, 7, 10, 12, 15° (downhill: the same, falling).
    pub sweep_slopes_deg: Vec<f64>,
    /// `naohrl sweep-feedback`: control steps per episode (default 0: `train`'s step cap).
    /// The heading drifts over a whole walk (30–40 s), which 10 s episodes do not see.
    pub sweep_max_steps: usize,
}

impl Default for FeedbackConfig {
    fn default() -> Self {
        let gains = FeedbackGains {
            pitch_rad_per_m_step: 0.02,
            roll_rad_per_m_step: 0.0,
            pitch_per_tilt: 0.0,
        };
        FeedbackConfig {
            gains: ["uphill", "downhill", "rotating"]
                .iter()
                .map(|s| (s.to_string(), gains))
                .collect(),
            max_offset_rad: ACTION_BOUND_RAD,
            sweep_pitch_rad_per_m_step: vec![0.0, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32],
            sweep_roll_rad_per_m_step: vec![-0.04, 0.0, 0.04],
            sweep_episodes: 6,
            sweep_pitch_per_tilt: vec![0.0],
            sweep_slopes_deg: vec![0.0],
            sweep_max_steps: 0,
        }
    }
}

impl FeedbackConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let finite = |v: f64| v.is_finite() && v.abs() <= 10.0;
        for (name, g) in &self.gains {
            if !(finite(g.pitch_rad_per_m_step) && finite(g.roll_rad_per_m_step)) {
                return Err(ConfigError::invalid(
                    format!("feedback.gains.{name}"),
                    "gains must be finite, within ±10 rad/(m·step)",
                ));
            }
            if !(g.pitch_per_tilt.is_finite() && (0.0..=2.0).contains(&g.pitch_per_tilt)) {
                return Err(ConfigError::invalid(
                    format!("feedback.gains.{name}.pitch_per_tilt"),
                    format!("{} must be in [0, 2] rad/rad", g.pitch_per_tilt),
                ));
            }
        }
        let most = crate::task::config::MAX_OFFSET_LIMIT_RAD;
        if !(self.max_offset_rad > 0.0 && self.max_offset_rad <= most) {
            return Err(ConfigError::invalid(
                "feedback.max_offset_rad",
                format!("{} must be in (0, {most}] rad", self.max_offset_rad),
            ));
        }
        for (key, v) in [
            (
                "feedback.sweep_pitch_rad_per_m_step",
                &self.sweep_pitch_rad_per_m_step,
            ),
            (
                "feedback.sweep_roll_rad_per_m_step",
                &self.sweep_roll_rad_per_m_step,
            ),
        ] {
            if v.is_empty() || !v.iter().all(|&g| finite(g)) {
                return Err(ConfigError::invalid(
                    key,
                    "needs at least one finite gain within ±10 rad/(m·step)",
                ));
            }
        }
        if self.sweep_pitch_per_tilt.is_empty()
            || !self
                .sweep_pitch_per_tilt
                .iter()
                .all(|&k| k.is_finite() && (0.0..=2.0).contains(&k))
        {
            return Err(ConfigError::invalid(
                "feedback.sweep_pitch_per_tilt",
                "needs at least one lean, each in [0, 2] rad/rad",
            ));
        }
        if self.sweep_slopes_deg.is_empty()
            || !self
                .sweep_slopes_deg
                .iter()
                .all(|&d| d.is_finite() && d.abs() <= 30.0)
        {
            return Err(ConfigError::invalid(
                "feedback.sweep_slopes_deg",
                "needs at least one slope offset, each within ±30°",
            ));
        }
        if self.sweep_episodes == 0 {
            return Err(ConfigError::invalid(
                "feedback.sweep_episodes",
                "must be at least 1",
            ));
        }
        Ok(())
    }

    pub fn gains(&self, name: &str) -> Option<FeedbackGains> {
        self.gains.get(name).copied()
    }

    pub fn gain_names(&self) -> Vec<String> {
        self.gains.keys().cloned().collect()
    }
}

/// The baseline controller (module doc).
#[derive(Debug, Clone)]
pub struct FeedbackController {
    name: String,
    gains: FeedbackGains,
    max_offset_rad: f64,
    mode: ActionMode,
    /// Integrated (pitch, roll) offsets (rad) and what the environment holds now.
    offset: [f64; 2],
    applied: [f64; 2],
}

impl FeedbackController {
    /// The baseline with the paper's ±0.1 rad clamp (at most `task.offset_limit_rad`).
    pub fn new(name: &str, gains: FeedbackGains, task: &TaskConfig) -> FeedbackController {
        Self::with_limit(name, gains, ACTION_BOUND_RAD, task)
    }

    /// The baseline with its integrated offsets clamped to ±`max_offset_rad`, never beyond
    /// what the environment holds (`task.offset_limit_rad`).
    pub fn with_limit(
        name: &str,
        gains: FeedbackGains,
        max_offset_rad: f64,
        task: &TaskConfig,
    ) -> FeedbackController {
        FeedbackController {
            name: format!("feedback:{name}"),
            gains,
            max_offset_rad: max_offset_rad.min(task.offset_limit_rad),
            mode: task.action_mode,
            offset: [0.0; 2],
            applied: [0.0; 2],
        }
    }

    /// The integrated (pitch, roll) offsets (rad).
    pub fn offsets_rad(&self) -> [f64; 2] {
        self.offset
    }
}

impl Controller for FeedbackController {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn begin_episode(&mut self) {
        self.offset = [0.0; 2];
        self.applied = [0.0; 2];
    }

    fn act(&mut self, _observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        if info.physical_single_support && !info.fell {
            let e = [
                info.measured_cop_m[0] - info.desired_cop_m[0],
                info.measured_cop_m[1] - info.desired_cop_m[1],
            ];
            let lim = self.max_offset_rad;
            self.offset[0] =
                (self.offset[0] + self.gains.pitch_rad_per_m_step * e[0]).clamp(-lim, lim);
            self.offset[1] =
                (self.offset[1] + self.gains.roll_rad_per_m_step * e[1]).clamp(-lim, lim);
        }
        let lim = self.max_offset_rad;
        let lean = -self.gains.pitch_per_tilt * info.sensed_tilt_rad[0];
        let held = [(self.offset[0] + lean).clamp(-lim, lim), self.offset[1]];
        let out = [
            self.mode.action_for(self.applied[0], held[0]),
            self.mode.action_for(self.applied[1], held[1]),
        ];
        self.applied = held;
        let mut action = vec![0.0; ACTION_DIM];
        for k in ANKLE_PITCH {
            action[k] = out[0];
        }
        for k in ANKLE_ROLL {
            action[k] = out[1];
        }
        Ok(action)
    }

    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Foot, SupportPhase};

    fn info(error: [f64; 2], counted: bool) -> StepInfo {
        StepInfo {
            physical_single_support: counted,
            phase: SupportPhase::Single,
            measured_cop_m: [0.02 + error[0], 0.0044 + error[1]],
            desired_cop_m: [0.02, 0.0044],
            cop_error_m: error[0].hypot(error[1]),
            ..StepInfo::standing(Foot::Left)
        }
    }

    #[test]
    fn offsets_integrate_the_counted_errors_clamp_and_restart_each_episode() {
        let gains = FeedbackGains {
            pitch_rad_per_m_step: 0.5,
            roll_rad_per_m_step: -1.0,
            pitch_per_tilt: 0.0,
        };
        let mut c = FeedbackController::new("test", gains, &TaskConfig::default());
        let a = c.act(&[0.0; 12], &info([-0.02, 0.01], true)).unwrap();
        assert!((a[3] + 0.01).abs() < 1e-15 && a[3] == a[8]);
        assert!((a[4] + 0.01).abs() < 1e-15 && a[4] == a[9]);
        assert!(a
            .iter()
            .enumerate()
            .all(|(k, v)| [3, 4, 8, 9].contains(&k) || *v == 0.0));
        // An uncounted step holds the offsets.
        let b = c.act(&[0.0; 12], &info([0.5, 0.5], false)).unwrap();
        assert_eq!(a, b);
        for _ in 0..100 {
            c.act(&[0.0; 12], &info([-0.02, 0.0], true)).unwrap();
        }
        assert_eq!(c.offsets_rad()[0], -ACTION_BOUND_RAD);
        c.begin_episode();
        assert_eq!(c.offsets_rad(), [0.0; 2]);
    }

    #[test]
    fn the_tilt_lean_is_added_from_the_first_step_and_clamped_with_the_integral() {
        let gains = FeedbackGains {
            pitch_rad_per_m_step: 0.5,
            roll_rad_per_m_step: 0.0,
            pitch_per_tilt: 0.8,
        };
        let mut c = FeedbackController::new("test", gains, &TaskConfig::default());
        // Standing (not counted): no integration, the lean alone; uphill leans forward.
        let standing = StepInfo {
            sensed_tilt_rad: [0.1, 0.0],
            ..info([0.0, 0.0], false)
        };
        let a = c.act(&[0.0; 12], &standing).unwrap();
        assert!((a[3] + 0.08).abs() < 1e-15 && a[3] == a[8], "{a:?}");
        // Counted: the integral (0.5 × −0.02 = −0.01) plus the lean; the integrator holds
        // the integral alone.
        let counted = StepInfo {
            sensed_tilt_rad: [0.1, 0.0],
            ..info([-0.02, 0.0], true)
        };
        let b = c.act(&[0.0; 12], &counted).unwrap();
        assert!((b[3] + 0.09).abs() < 1e-15, "{b:?}");
        assert!((c.offsets_rad()[0] + 0.01).abs() < 1e-15);
        // A steep slope: the sum is clamped to the offset limit.
        let steep = StepInfo {
            sensed_tilt_rad: [0.5, 0.0],
            ..info([0.0, 0.0], false)
        };
        assert_eq!(c.act(&[0.0; 12], &steep).unwrap()[3], -ACTION_BOUND_RAD);
        // Without the gain the baseline ignores the tilt.
        let plain = FeedbackGains {
            pitch_per_tilt: 0.0,
            ..gains
        };
        let mut d = FeedbackController::new("plain", plain, &TaskConfig::default());
        assert_eq!(d.act(&[0.0; 12], &steep).unwrap()[3], 0.0);
    }

    #[test]
    fn accumulated_the_environment_holds_the_same_offset_as_per_step() {
        let gains = FeedbackGains {
            pitch_rad_per_m_step: 0.3,
            roll_rad_per_m_step: 0.2,
            pitch_per_tilt: 0.0,
        };
        let mode = ActionMode::Accumulated;
        let task = TaskConfig {
            action_mode: mode,
            ..TaskConfig::default()
        };
        let mut per_step = FeedbackController::new("a", gains, &TaskConfig::default());
        let mut accumulated = FeedbackController::new("b", gains, &task);
        // The environment's offsets of ankle pitch and roll when accumulated.
        let mut held = [0.0; 2];
        for k in 0..20 {
            let i = info([0.001 * k as f64 - 0.01, 0.003], k % 3 != 0);
            let a = per_step.act(&[0.0; 12], &i).unwrap();
            let d = accumulated.act(&[0.0; 12], &i).unwrap();
            for (h, idx) in held.iter_mut().zip([3, 4]) {
                *h = mode.next_offset(*h, d[idx], 0.3);
            }
            assert!((held[0] - a[3]).abs() < 1e-15 && (held[1] - a[4]).abs() < 1e-15);
        }
    }
}
