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
use crate::artifact::{DATASET_FILE, HGP_DIR, PRETRAINED_ACTOR_FILE};
use crate::control::inputs::LearnerInputs;
use crate::control::residual::{FeedbackResidual, ResidualSpec};
use crate::control::{ControllerSpec, LoadedController};
use crate::dataset::Transitions;
use crate::nn::{Actor, NnError, Normalizer};
use crate::rl::ddpg_config::DdpgConfig;
use crate::rl::{Ddpg, RlError};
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

/// Stores the transitions of `t` in the agent's replay buffer episode by episode, as the
/// agent stores its own steps (`ddpg.n_step` returns within an episode, never across two),
/// in dataset order; the buffer keeps the newest when it is smaller.
pub fn prefill_replay(agent: &mut Ddpg, t: &Transitions) -> Result<(), RlError> {
    for i in 0..t.len() {
        agent.store_step(
            t.state(i),
            t.action(i),
            t.rewards[i],
            t.next_state(i),
            t.terminated[i],
        )?;
        let episode_ends = t.truncated[i] || t.episode.get(i + 1) != Some(&t.episode[i]);
        if episode_ends {
            agent.end_episode();
        }
    }
    Ok(())
}

/// `hrl`'s start from the collected data: `t` in the replay buffer ([`prefill_replay`]), then
/// `updates` updates on it before the first episode (`train.hrl_offline_updates`).
fn warm_up(agent: &mut Ddpg, t: &Transitions, updates: usize) -> Result<(), RlError> {
    prefill_replay(agent, t)?;
    for _ in 0..updates {
        agent.update()?;
    }
    Ok(())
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
    /// `hrl`'s initial replay buffer (`train.hrl_prefill_replay`).
    prefill: Option<Transitions>,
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
        let (pretrained, prefill) = match job.method {
            Method::Hrl => {
                ddpg.random_steps = job.train.hrl_random_steps;
                let actor = pretrained_actor(job)?;
                let prefill = if job.train.hrl_prefill_replay {
                    let path = require(job.run_dir.join(DATASET_FILE), "naohrl collect")?;
                    let d = crate::dataset::read_dataset(&path).map_err(|error| {
                        TrainError::Dataset {
                            path: path.clone(),
                            error,
                        }
                    })?;
                    let collected_residual = d.meta.residual_actions();
                    if collected_residual != job.train.residual_on_feedback {
                        return Err(TrainError::PrefillActions {
                            path,
                            collected_residual,
                            train_residual: job.train.residual_on_feedback,
                        });
                    }
                    Some(d.transitions)
                } else {
                    None
                };
                (Some(actor), prefill)
            }
            _ => (None, None),
        };
        let residual = match job.train.residual_on_feedback && job.method.is_ddpg() {
            false => None,
            true => Some(residual_spec(job)?),
        };
        Ok(TrialControllers {
            job,
            ddpg,
            pretrained,
            prefill,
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
        let mut agent = agent.map_err(|error| match &self.pretrained {
            Some(_) => TrainError::HrlStart {
                path: self.job.run_dir.join(PRETRAINED_ACTOR_FILE),
                error,
            },
            None => TrainError::DdpgSetup {
                method: self.job.method,
                error,
            },
        })?;
        if let Some(t) = &self.prefill {
            warm_up(&mut agent, t, self.job.train.hrl_offline_updates)
                .map_err(TrainError::Prefill)?;
        }
        Ok(agent)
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
                let spec = ControllerSpec::Hgp(job.run_dir.join(HGP_DIR));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Normalizer;
    use crate::seeding::rng_for;
    use crate::task::Foot;

    /// Two collected episodes: 4 steps cut by the step limit, then 3 steps ending in a fall.
    fn two_episodes() -> Transitions {
        let mut t = Transitions {
            state_dim: 1,
            action_dim: 1,
            ..Default::default()
        };
        let steps = [(0, 0, false), (0, 1, false), (0, 2, false), (0, 3, false)]
            .into_iter()
            .chain([(1, 0, false), (1, 1, false), (1, 2, true)]);
        for (k, (episode, step, fell)) in steps.enumerate() {
            t.states.push(k as f64);
            t.actions.push(0.01 * k as f64);
            t.next_states.push(k as f64 + 0.5);
            t.rewards.push(10.0_f64.powi(k as i32));
            t.terminated.push(fell);
            t.truncated.push(episode == 0 && step == 3);
            t.episode.push(episode);
            t.step.push(step);
            t.time_s.push(0.02 * step as f64);
            t.platform_pitch_rad.push(0.0);
            t.support_foot.push(Foot::Left);
        }
        t
    }

    #[test]
    fn a_prefilled_buffer_holds_n_step_returns_within_each_episode() {
        let config = DdpgConfig {
            actor_hidden: vec![4],
            critic_hidden: vec![4],
            n_step: 3,
            gamma: 0.5,
            ..DdpgConfig::default()
        };
        let mut agent =
            Ddpg::new(config, Normalizer::identity(1), 1, 0.1, rng_for(1, &[])).unwrap();
        prefill_replay(&mut agent, &two_episodes()).unwrap();
        let replay = agent.replay();
        assert_eq!(
            (replay.len(), agent.pending_steps(), agent.env_steps()),
            (7, 0, 0)
        );
        // Slot order is storage order; step k's reward is 10^k, γ = 0.5.
        let r = |k: i32| 10.0_f64.powi(k);
        let expected = [
            // (first step, reward, terminated, horizon, last next state)
            (0, r(0) + 0.5 * r(1) + 0.25 * r(2), false, 3, 2.5),
            (1, r(1) + 0.5 * r(2) + 0.25 * r(3), false, 3, 3.5),
            // The cut episode's last steps end at its own last state, not the next episode's.
            (2, r(2) + 0.5 * r(3), false, 2, 3.5),
            (3, r(3), false, 1, 3.5),
            // The fall's episode: every pending step is terminal.
            (4, r(4) + 0.5 * r(5) + 0.25 * r(6), true, 3, 6.5),
            (5, r(5) + 0.5 * r(6), true, 2, 6.5),
            (6, r(6), true, 1, 6.5),
        ];
        for (slot, &(first, ret, terminated, horizon, last)) in expected.iter().enumerate() {
            let (obs, next) = replay.observations(slot).unwrap();
            let (reward, term, h) = replay.outcome(slot).unwrap();
            assert_eq!(obs[0], first as f32, "slot {slot}");
            assert_eq!(next[0], last as f32, "slot {slot}");
            assert!(
                (f64::from(reward) - ret).abs() < 1e-3 * ret,
                "slot {slot}: {reward}"
            );
            assert_eq!((term, h), (terminated, horizon), "slot {slot}");
        }
        // Off-line updates run on that buffer and count no environment step.
        let config = DdpgConfig {
            actor_hidden: vec![4],
            critic_hidden: vec![4],
            batch_size: 4,
            ..DdpgConfig::default()
        };
        let mut agent =
            Ddpg::new(config, Normalizer::identity(1), 1, 0.1, rng_for(1, &[])).unwrap();
        warm_up(&mut agent, &two_episodes(), 5).unwrap();
        assert_eq!((agent.updates(), agent.env_steps()), (5, 0));
    }
}
