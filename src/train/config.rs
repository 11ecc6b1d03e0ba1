//! `[train]`: the on-line stage's section.

use serde::{Deserialize, Serialize};

use super::Method;
use crate::config_error::ConfigError;
use crate::control::inputs::{LearnerInputs, ObservationExtra};
use crate::task::Stage;

/// `[train]`: the on-line stage.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Episodes per trial on the uphill stage (the paper: 500). Default 500.
    pub episodes_uphill: usize,
    /// Episodes per trial on the downhill stage (the paper: 500). Default 500.
    pub episodes_downhill: usize,
    /// Episodes per trial on the rotating platform (the paper: 1000). Default 1000.
    pub episodes_rotating: usize,
    /// Independent trials per method and stage (the paper: 50). Default 50.
    pub trials: usize,
    /// Checkpoint every this many episodes (0: only at the end). Default 25.
    pub checkpoint_interval: usize,
    /// Control steps after which an episode is cut (truncated, not terminal); 0 = no cap
    /// beyond `task.max_episode_s`. Default 0.
    pub max_steps_per_episode: usize,
    /// Methods `naohrl run` trains, in order (hrl, model-based, ddpg, feedback, nominal).
    pub methods: Vec<String>,
    /// `ddpg.random_steps` for `hrl`: uniform random actions would throw away what the
    /// pretrained actor knows, so by default it explores with its noise from the start.
    /// Default 0.
    pub hrl_random_steps: usize,
    /// CoP samples kept per foot for the first and last episode (the paper shows 100).
    /// Default 100.
    pub cop_samples_per_foot: usize,
    /// Relative band above the final evaluation's error inside which the evaluation curve
    /// counts as settled (Table 1's learning episodes and time). Default 0.1.
    pub settle_tolerance: f64,
    /// Evaluations pooled into each trial's steady state (Table 1, `paired.md`): the last
    /// this many, so that one evaluation's draw of the policy does not decide the figure.
    /// Default 1 (the final evaluation alone).
    pub steady_state_evals: usize,
    /// Greedy evaluation every this many training episodes, besides before the first and
    /// after the last (0: only those two). Default 5.
    pub eval_every: usize,
    /// Greedy evaluation episodes per evaluation, on seeds shared by every method (0: no
    /// evaluations; Table 1 then comes from the last 10% of the training episodes).
    /// Default 4.
    pub eval_episodes: usize,
    /// Inputs the DDPG learners (`hrl`, `ddpg`) see beyond the paper's 12-d state, in
    /// order: any of "gait-phase", "support-foot", "swing-load", "offset", "cop-error-sum",
    /// "platform-tilt", "support-frame" (`control::inputs`). A departure from the paper
    /// (default none). `hrl`'s pretrained actor takes them as `pretrain` fitted it
    /// (`pretrain::fits_whole_input`), or with zero weights on them, so it starts as
    /// pretrained.
    pub observation_extras: Vec<ObservationExtra>,
    /// The DDPG learners (`hrl`, `ddpg`) act as residuals on the stage's `feedback`
    /// baseline: the environment gets the baseline's action plus theirs
    /// (`control::residual`). A departure from the paper (default false: they act alone).
    pub residual_on_feedback: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            episodes_uphill: 500,
            episodes_downhill: 500,
            episodes_rotating: 1000,
            trials: 50,
            checkpoint_interval: 25,
            max_steps_per_episode: 0,
            methods: Method::ALL.iter().map(|m| m.name().to_string()).collect(),
            hrl_random_steps: 0,
            cop_samples_per_foot: 100,
            settle_tolerance: 0.1,
            steady_state_evals: 1,
            eval_every: 5,
            eval_episodes: 4,
            observation_extras: Vec::new(),
            residual_on_feedback: false,
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (key, v) in [
            ("train.episodes_uphill", self.episodes_uphill),
            ("train.episodes_downhill", self.episodes_downhill),
            ("train.episodes_rotating", self.episodes_rotating),
            ("train.trials", self.trials),
            ("train.cop_samples_per_foot", self.cop_samples_per_foot),
            ("train.steady_state_evals", self.steady_state_evals),
        ] {
            if v == 0 {
                return Err(ConfigError::invalid(key, "must be at least 1"));
            }
        }
        if self.methods.is_empty() {
            return Err(ConfigError::invalid(
                "train.methods",
                "is empty: `naohrl run` would train nothing and evaluate the policies of an \
                 earlier config; list at least one of hrl, model-based, ddpg, feedback, nominal",
            ));
        }
        for (i, m) in self.methods.iter().enumerate() {
            m.parse::<Method>()
                .map_err(|e| ConfigError::invalid("train.methods", e.to_string()))?;
            if self.methods[..i].contains(m) {
                return Err(ConfigError::invalid(
                    "train.methods",
                    format!("lists {m:?} twice (it would be trained twice): list it once"),
                ));
            }
        }
        LearnerInputs::new(&self.observation_extras)
            .map_err(|e| ConfigError::invalid("train.observation_extras", e))?;
        if !(self.settle_tolerance >= 0.0 && self.settle_tolerance.is_finite()) {
            return Err(ConfigError::invalid(
                "train.settle_tolerance",
                format!("{} must be a finite number >= 0", self.settle_tolerance),
            ));
        }
        Ok(())
    }

    /// What the DDPG learners see (checked by `validate`).
    pub fn learner_inputs(&self) -> LearnerInputs {
        LearnerInputs::new(&self.observation_extras).unwrap_or_default()
    }

    /// The step cap per episode (`max_steps_per_episode`, 0 meaning none).
    pub fn step_cap(&self) -> usize {
        match self.max_steps_per_episode {
            0 => usize::MAX,
            n => n,
        }
    }

    /// Episodes per trial on `stage`.
    pub fn episodes(&self, stage: Stage) -> usize {
        match stage {
            Stage::Uphill => self.episodes_uphill,
            Stage::Downhill => self.episodes_downhill,
            Stage::Rotating => self.episodes_rotating,
        }
    }
}
