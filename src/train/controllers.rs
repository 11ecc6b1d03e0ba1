//! The controller each trial starts (or resumes) with, by method: a DDPG agent (`hrl` from
//! the pretrained actor, optionally with the dataset in its replay buffer; `ddpg` from a
//! random actor), the nominal gait, the feedback baseline or the model-based controller of
//! `fit-hgp`. Their inputs are read and checked once, before any trial runs.

use std::path::PathBuf;

use super::job::TrainJob;
use super::trial::{
    read_checkpoint, DdpgController, TrialController, TrialPlan, TrialState, STREAM_AGENT,
};
use super::{Method, TrainError};
use crate::artifact::{HGP_DIR, PRETRAINED_ACTOR_FILE};
use crate::control::inputs::LearnerInputs;
use crate::control::residual::{FeedbackResidual, ResidualSpec};
use crate::control::{ControllerSpec, LoadedController};
use crate::nn::{Actor, NnError, Normalizer};
use crate::rl::ddpg_config::DdpgConfig;
use crate::rl::Ddpg;
use crate::seeding::rng_for;
use crate::task::{BalanceEnv, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

/// Observation scaling of a DDPG agent without a pretrained actor: CoP about 0 with a 2 cm
/// scale, joints about the gait's standing posture with a 0.1 rad scale, then the extras'
/// fixed scales (`control::inputs`).
pub fn default_normalizer(
    env: &BalanceEnv,
    inputs: &LearnerInputs,
) -> Result<Normalizer<f32>, NnError> {
    let mut mean = vec![0.0; STATE_DIM];
    mean[2..].copy_from_slice(env.gait_targets());
    let mut std = vec![0.1; STATE_DIM];
    std[0] = 0.02;
    std[1] = 0.02;
    let (extra_mean, extra_std) = inputs.extra_scale();
    mean.extend(extra_mean);
    std.extend(extra_std);
    Normalizer::new(&mean, &std)
}

/// Fails with the command that makes `path` if it is missing.
pub(super) fn require(path: PathBuf, make_with: &'static str) -> Result<PathBuf, TrainError> {
    if path.exists() {
        Ok(path)
    } else {
        Err(TrainError::MissingArtifact { path, make_with })
    }
}

/// Makes every trial's controller from what the job's method needs.
pub struct TrialControllers<'a> {
    job: &'a TrainJob<'a>,
    /// The job's `[ddpg]`, with `hrl`'s own `random_steps`.
    ddpg: DdpgConfig,
    /// `hrl`'s starting actor ([`starting_actor`]).
    pretrained: Option<Actor<f32>>,
    /// An environment on the stage's platform: its gait targets scale a fresh agent's input.
    probe: BalanceEnv,
    /// The baseline the learners act on (`train.residual_on_feedback`).
    residual: Option<ResidualSpec>,
}

impl<'a> TrialControllers<'a> {
    /// Reads and checks the method's inputs (pretrained actor, dataset).
    pub fn new(job: &'a TrainJob<'a>) -> Result<Self, TrainError> {
        let probe = job.env.make(job.platform)?;
        let mut ddpg = job.ddpg.clone();
        let pretrained = match job.method {
            Method::Hrl => {
                ddpg.random_steps = job.train.hrl_random_steps;
                Some(pretrained_actor(job)?)
            }
            _ => None,
        };
        let residual = match job.train.residual_on_feedback && job.method.is_ddpg() {
            false => None,
            true => Some(residual_spec(job)?),
        };
        Ok(TrialControllers {
            job,
            ddpg,
            pretrained,
            probe,
            residual,
        })
    }

    /// The baseline the learners act on, if any (what their policy files record).
    pub fn residual(&self) -> Option<ResidualSpec> {
        self.residual
    }

    /// A fresh DDPG agent for the trial seeded `seed`.
    fn agent(&self, seed: u64) -> Result<Ddpg, TrainError> {
        let rng = rng_for(seed, &[STREAM_AGENT]);
        let agent = match &self.pretrained {
            Some(actor) => Ddpg::with_actor(self.ddpg.clone(), actor.clone(), rng),
            None => Ddpg::new(
                self.ddpg.clone(),
                default_normalizer(&self.probe, &self.job.train.learner_inputs())?,
                ACTION_DIM,
                self.ddpg.action_bound_rad,
                rng,
            ),
        };
        agent.map_err(|error| match &self.pretrained {
            Some(_) => TrainError::HrlStart {
                path: self.job.run_dir.join(PRETRAINED_ACTOR_FILE),
                error,
            },
            None => TrainError::DdpgSetup {
                method: self.job.method,
                error,
            },
        })
    }

    fn ddpg_controller(&self, agent: Ddpg) -> TrialController {
        let residual = self
            .residual
            .map(|spec| FeedbackResidual::new(spec, self.job.env.task));
        TrialController::Ddpg(Box::new(
            DdpgController::new(
                self.job.method.name(),
                agent,
                self.job.train.learner_inputs(),
            )
            .on_baseline(residual),
        ))
    }

    /// A fresh controller for the trial seeded `seed`.
    pub fn controller(&self, seed: u64) -> Result<TrialController, TrainError> {
        let job = self.job;
        Ok(match job.method {
            Method::Hrl | Method::Ddpg => self.ddpg_controller(self.agent(seed)?),
            Method::Nominal => TrialController::Other(LoadedController::Nominal.instantiate()),
            Method::Feedback => {
                let spec = ControllerSpec::Feedback(job.stage.name().to_string());
                let loaded = LoadedController::load(&spec, seed, job.feedback, job.env.task)
                    .map_err(|error| TrainError::FeedbackGains {
                        stage: job.stage,
                        error,
                    })?;
                TrialController::Other(loaded.instantiate())
            }
            Method::ModelBased => {
                let spec = ControllerSpec::Hgp {
                    dir: job.run_dir.join(HGP_DIR),
                    state: None,
                };
                let loaded = LoadedController::load(&spec, seed, job.feedback, job.env.task)
                    .map_err(TrainError::ModelBased)?;
                TrialController::Other(loaded.instantiate())
            }
        })
    }

    /// The trial's state and controller: from its checkpoint when the job resumes and
    /// there is one, otherwise fresh.
    pub fn resume_or_start(
        &self,
        plan: &TrialPlan,
    ) -> Result<(TrialState, TrialController), TrainError> {
        let path = &plan.checkpoint_path;
        if !(self.job.resume && path.exists()) {
            return Ok((TrialState::default(), self.controller(plan.seed)?));
        }
        let resumed = read_checkpoint(path, plan).map_err(|e| TrainError::Resume(Box::new(e)))?;
        match resumed {
            (state, Some(agent)) if self.job.method.is_ddpg() => {
                Ok((state, self.ddpg_controller(agent)))
            }
            (state, None) if !self.job.method.is_ddpg() => Ok((state, self.controller(plan.seed)?)),
            _ => Err(TrainError::AgentMissing { path: path.clone() }),
        }
    }
}

/// The stage's `feedback` gains as the learners' baseline.
fn residual_spec(job: &TrainJob) -> Result<ResidualSpec, TrainError> {
    ResidualSpec::from_config(job.feedback, job.stage.name()).map_err(|message| {
        TrainError::FeedbackGains {
            stage: job.stage,
            error: crate::control::ControllerLoadError::Invalid {
                name: "train.residual_on_feedback".into(),
                message,
            },
        }
    })
}

/// `hrl`'s actor from `pretrain`, checked against the task and `[ddpg]`: as fitted where
/// it takes the learner's whole input (its file names the same extras), else with zero
/// weights on the configured extras.
fn pretrained_actor(job: &TrainJob) -> Result<Actor<f32>, TrainError> {
    let path = require(job.run_dir.join(PRETRAINED_ACTOR_FILE), "naohrl pretrain")?;
    let inputs = job.train.learner_inputs();
    let shape_error = |error| TrainError::PretrainedActorShape { error };
    let (actor, meta) = Actor::<f32>::load_with_meta(&path, &[crate::control::inputs::EXTRAS_META])
        .map_err(shape_error)?;
    let (got, want) = (actor.action_bound(), job.ddpg.action_bound_rad);
    if ((got - want) / want).abs() > 1e-6 {
        return Err(TrainError::PretrainedActorBound { path, got, want });
    }
    starting_actor(actor, meta[0].as_deref(), &inputs).map_err(|e| match e {
        NnError::Dimension { .. } | NnError::Layout(_) => {
            shape_error(NnError::format(&path.display().to_string(), e.to_string()))
        }
        e => TrainError::ActorExtras(e),
    })
}

/// The learner's first actor from a pretrained one whose file names `extras_meta`: as it
/// is where it takes the learner's whole input, else (fitted on the state) with zero
/// weights on the learner's extras.
fn starting_actor(
    actor: Actor<f32>,
    extras_meta: Option<&str>,
    inputs: &LearnerInputs,
) -> Result<Actor<f32>, NnError> {
    let whole = !inputs.is_state_only()
        && actor.obs_dim() == inputs.dim()
        && extras_meta == Some(inputs.to_meta().as_str());
    let obs_dim = if whole { inputs.dim() } else { STATE_DIM };
    actor.check_dims(obs_dim, ACTION_DIM, ACTION_BOUND_RAD)?;
    let (mean, std) = inputs.extra_scale();
    if whole || mean.is_empty() {
        return Ok(actor);
    }
    actor.with_extra_inputs(&mean, &std)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::inputs::ObservationExtra;

    fn actor(dim: usize) -> Actor<f32> {
        let norm = Normalizer::new(&vec![0.0; dim], &vec![1.0; dim]).unwrap();
        let mut rng = rng_for(7, &[1]);
        Actor::new(norm, &[8], ACTION_DIM, 0.02, &mut rng).unwrap()
    }

    #[test]
    fn a_prior_fitted_on_the_whole_input_starts_as_fitted_and_one_on_the_state_gets_zero_weights() {
        let tilt = LearnerInputs::new(&[
            ObservationExtra::SupportFrame,
            ObservationExtra::PlatformTilt,
        ])
        .unwrap();
        let input: Vec<f64> = (0..STATE_DIM + 2).map(|i| 0.1 * i as f64 - 0.3).collect();

        let mut whole = actor(STATE_DIM + 2);
        let want = whole.act(&input).unwrap();
        let mut got = starting_actor(whole, Some("support-frame,platform-tilt"), &tilt).unwrap();
        assert_eq!(got.act(&input).unwrap(), want);

        // Fitted on the state: the tilt does not move its output.
        let mut state = actor(STATE_DIM);
        let want = state.act(&input[..STATE_DIM]).unwrap();
        let mut got = starting_actor(state, None, &tilt).unwrap();
        assert_eq!(got.obs_dim(), STATE_DIM + 2);
        assert_eq!(got.act(&input).unwrap(), want);

        // A whole-input actor whose file names other extras is refused.
        let err = starting_actor(
            actor(STATE_DIM + 2),
            Some("platform-tilt,support-frame"),
            &tilt,
        )
        .unwrap_err();
        assert!(matches!(err, NnError::Dimension { .. }), "{err}");
    }
}
