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
    /// `hrl`'s starting actor (with zero weights on the configured extras).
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

/// `hrl`'s actor from `pretrain`, checked against the task and `[ddpg]`, with zero weights
/// on the configured extras.
fn pretrained_actor(job: &TrainJob) -> Result<Actor<f32>, TrainError> {
    let path = require(job.run_dir.join(PRETRAINED_ACTOR_FILE), "naohrl pretrain")?;
    let actor = Actor::load(&path, STATE_DIM, ACTION_DIM, ACTION_BOUND_RAD)
        .map_err(|error| TrainError::PretrainedActorShape { error })?;
    let (got, want) = (actor.action_bound(), job.ddpg.action_bound_rad);
    if ((got - want) / want).abs() > 1e-6 {
        return Err(TrainError::PretrainedActorBound { path, got, want });
    }
    let (mean, std) = job.train.learner_inputs().extra_scale();
    if mean.is_empty() {
        return Ok(actor);
    }
    actor
        .with_extra_inputs(&mean, &std)
        .map_err(TrainError::ActorExtras)
}
