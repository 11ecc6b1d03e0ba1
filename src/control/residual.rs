//! A learner's action as a residual on the `feedback` baseline: the environment gets the
//! baseline's action plus the learner's, clamped to the action bound (residual policy
//! learning; `train.residual_on_feedback`, a named departure from the paper, whose learners
//! act alone). The learner starts where the baseline is and learns only what the baseline
//! leaves; its replay buffer holds its own (residual) actions, so the baseline is part of
//! its environment. The baseline's integrator starts afresh in every episode.
//!
//! An actor trained this way is saved with the baseline it was trained on (metadata
//! [`RESIDUAL_META`]), so `policy:` runs it on the same baseline in robustness rounds and
//! rollouts.

use serde::{Deserialize, Serialize};

use super::feedback::{FeedbackConfig, FeedbackController, FeedbackGains};
use super::{ControlError, Controller};
use crate::task::config::TaskConfig;
use crate::task::StepInfo;

/// The metadata key of an actor file trained as a residual (JSON of [`ResidualSpec`]).
pub const RESIDUAL_META: &str = "residual_on_feedback";

/// The baseline a residual learner adds to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualSpec {
    pub gains: FeedbackGains,
    pub max_offset_rad: f64,
}

impl ResidualSpec {
    /// The baseline of `[feedback.gains.<name>]` (a stage's name), or what is missing.
    pub fn from_config(feedback: &FeedbackConfig, name: &str) -> Result<ResidualSpec, String> {
        let gains = feedback.gains(name).ok_or_else(|| {
            format!(
                "no gains named {name:?} in [feedback.gains] (have: {})",
                feedback.gain_names().join(", ")
            )
        })?;
        Ok(ResidualSpec {
            gains,
            max_offset_rad: feedback.max_offset_rad,
        })
    }

    pub fn to_meta(&self) -> String {
        serde_json::to_string(self).expect("plain numbers serialise")
    }

    /// The spec an actor file's metadata names (`None`: not a residual policy).
    pub fn from_meta(meta: Option<&str>) -> Result<Option<ResidualSpec>, String> {
        let Some(text) = meta else { return Ok(None) };
        let spec: ResidualSpec = serde_json::from_str(text)
            .map_err(|e| format!("{RESIDUAL_META} metadata {text:?}: {e}"))?;
        let g = spec.gains;
        let finite = [
            g.pitch_rad_per_m_step,
            g.roll_rad_per_m_step,
            spec.max_offset_rad,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || spec.max_offset_rad <= 0.0 {
            return Err(format!(
                "{RESIDUAL_META} metadata {text:?}: gains must be finite, the offset limit positive"
            ));
        }
        Ok(Some(spec))
    }
}

/// The baseline under a residual learner (module doc).
#[derive(Debug, Clone)]
pub struct FeedbackResidual {
    spec: ResidualSpec,
    base: FeedbackController,
    /// `task.action_clip_rad()`: what the environment clips the sum to anyway.
    clip_rad: f64,
}

impl FeedbackResidual {
    pub fn new(spec: ResidualSpec, task: &TaskConfig) -> FeedbackResidual {
        FeedbackResidual {
            spec,
            base: FeedbackController::with_limit("residual", spec.gains, spec.max_offset_rad, task),
            clip_rad: task.action_clip_rad(),
        }
    }

    pub fn spec(&self) -> ResidualSpec {
        self.spec
    }

    /// Resets the baseline's integrator.
    pub fn begin_episode(&mut self) {
        self.base.begin_episode();
    }

    /// The baseline's action for this instant plus `residual`, clamped to the environment's
    /// action clip (`task.action_clip_rad()`: the paper's ±0.1 rad unless
    /// `task.offset_limit_rad` is raised).
    pub fn compose(
        &mut self,
        observation: &[f64],
        info: &StepInfo,
        residual: &[f64],
    ) -> Result<Vec<f64>, ControlError> {
        let base = self.base.act(observation, info)?;
        Ok(base
            .iter()
            .zip(residual)
            .map(|(b, r)| (b + r).clamp(-self.clip_rad, self.clip_rad))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::feedback::{ANKLE_PITCH, ANKLE_ROLL};
    use crate::task::ACTION_BOUND_RAD;
    use crate::task::{Foot, SupportPhase};

    fn info(error_x_m: f64) -> StepInfo {
        StepInfo {
            physical_single_support: true,
            phase: SupportPhase::Single,
            measured_cop_m: [0.02 + error_x_m, 0.0044],
            desired_cop_m: [0.02, 0.0044],
            ..StepInfo::standing(Foot::Left)
        }
    }

    #[test]
    fn the_action_is_the_integrated_baseline_plus_the_residual_within_the_bound() {
        let spec = ResidualSpec {
            gains: FeedbackGains {
                pitch_rad_per_m_step: 0.5,
                roll_rad_per_m_step: 0.0,
                pitch_per_tilt: 0.0,
            },
            max_offset_rad: 0.1,
        };
        let mut r = FeedbackResidual::new(spec, &TaskConfig::default());
        r.begin_episode();
        let residual = [0.01; crate::task::ACTION_DIM];
        // Two steps 4 cm ahead: the pitch offset integrates to 0.02, then 0.04 rad.
        let first = r.compose(&[], &info(0.04), &residual).unwrap();
        let second = r.compose(&[], &info(0.04), &residual).unwrap();
        for k in ANKLE_PITCH {
            assert!((first[k] - 0.03).abs() < 1e-12, "{first:?}");
            assert!((second[k] - 0.05).abs() < 1e-12, "{second:?}");
        }
        for k in ANKLE_ROLL {
            assert!((second[k] - 0.01).abs() < 1e-12);
        }
        assert!(
            (second[0] - 0.01).abs() < 1e-12,
            "other joints: the residual alone"
        );
        // The sum is clamped to the bound; a new episode starts the integrator at 0.
        let big = r
            .compose(&[], &info(0.04), &[0.09; crate::task::ACTION_DIM])
            .unwrap();
        assert_eq!(big[ANKLE_PITCH[0]], ACTION_BOUND_RAD);
        r.begin_episode();
        let fresh = r.compose(&[], &info(0.0), &residual).unwrap();
        assert!((fresh[ANKLE_PITCH[0]] - 0.01).abs() < 1e-12);
        // The metadata round-trips; bad metadata is refused.
        let meta = spec.to_meta();
        assert_eq!(ResidualSpec::from_meta(Some(&meta)).unwrap(), Some(spec));
        assert_eq!(ResidualSpec::from_meta(None).unwrap(), None);
        assert!(ResidualSpec::from_meta(Some("{\"gains\":1}")).is_err());
    }
}
