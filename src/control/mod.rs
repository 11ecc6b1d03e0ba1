//! Controllers that produce the balance task's action from its observation, and the
//! episode loop shared by `rollout`, `train` and `eval-robustness`.
//!
//! `--controller` specs: `nominal` (the gait alone: zero action), `policy:FILE` (an actor
//! file from `pretrain` or `train`), `hgp:DIR` (the model-based controller of `fit-hgp`),
//! `feedback:GAINS` (the CoP feedback baseline with the `[feedback]` gains named GAINS,
//! e.g. a stage: [`feedback`]).
//!
//! The episode loop measures the CoP error two ways: over the physical single-support
//! steps (the headline: gait clock single *and* the swing foot unloaded, `task::target`) and
//! over the gait clock's single-support steps (beside it), with the number of steps each
//! counts.

pub mod feedback;
pub mod inputs;
pub mod residual;

use std::path::PathBuf;
use std::str::FromStr;

use serde::Serialize;

use crate::env::{Env, EnvError, Step};
use crate::nn::policy::Actor;
use crate::task::{StepInfo, SupportPhase, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};
use inputs::LearnerInputs;

#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    #[error(
        "malformed controller spec {0:?}: expected nominal, policy:FILE, hgp:DIR or feedback:GAINS"
    )]
    Spec(String),
    #[error("controller {name} produced an invalid action: {message}")]
    Act { name: String, message: String },
    #[error("controller {name} failed to learn: {message}")]
    Learn { name: String, message: String },
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("episode observer: {0}")]
    Observer(String),
}

/// Which controller to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ControllerSpec {
    Nominal,
    Policy(PathBuf),
    /// The model of `fit-hgp` in `dir`; with `state`, in the state a model-based training
    /// trial left it (`model_state.json`): `hgp:DIR` or `hgp:DIR@STATE`.
    Hgp {
        dir: PathBuf,
        state: Option<PathBuf>,
    },
    /// The feedback baseline with the gains `[feedback.gains.NAME]`.
    Feedback(String),
}

impl FromStr for ControllerSpec {
    type Err = ControlError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if s == "nominal" {
            return Ok(ControllerSpec::Nominal);
        }
        match s.split_once(':') {
            Some(("policy", path)) if !path.is_empty() => Ok(ControllerSpec::Policy(path.into())),
            Some(("hgp", rest)) if !rest.is_empty() => match rest.split_once('@') {
                Some((dir, state)) if !dir.is_empty() && !state.is_empty() => {
                    Ok(ControllerSpec::Hgp {
                        dir: dir.into(),
                        state: Some(state.into()),
                    })
                }
                Some(_) => Err(ControlError::Spec(s.to_string())),
                None => Ok(ControllerSpec::Hgp {
                    dir: rest.into(),
                    state: None,
                }),
            },
            Some(("feedback", gains)) if !gains.trim().is_empty() => {
                Ok(ControllerSpec::Feedback(gains.trim().to_string()))
            }
            _ => Err(ControlError::Spec(s.to_string())),
        }
    }
}

impl std::fmt::Display for ControllerSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ControllerSpec::Nominal => write!(f, "nominal"),
            ControllerSpec::Policy(p) => write!(f, "policy:{}", p.display()),
            ControllerSpec::Hgp { dir, state: None } => write!(f, "hgp:{}", dir.display()),
            ControllerSpec::Hgp {
                dir,
                state: Some(state),
            } => write!(f, "hgp:{}@{}", dir.display(), state.display()),
            ControllerSpec::Feedback(g) => write!(f, "feedback:{g}"),
        }
    }
}

/// Maps an observation to an action; may learn from the transitions it sees.
pub trait Controller: Send {
    fn name(&self) -> String;
    /// Called by [`run_episode`] after `reset`, before the first action: controllers with
    /// per-episode state (an integrator, a held action) start afresh here.
    fn begin_episode(&mut self) {}
    /// The action for `observation`, with the environment's diagnostics of the same
    /// instant (support foot, desired CoP). Learners act with their exploration here.
    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError>;
    /// A copy in the current state that acts greedily (no exploration) and learns nothing:
    /// what an evaluation episode runs, so that it changes no learner state.
    fn frozen(&self) -> Box<dyn Controller>;
    /// Called after every step with the transition; online learners update here.
    fn observe(
        &mut self,
        _observation: &[f64],
        _action: &[f64],
        _next_observation: &[f64],
    ) -> Result<(), ControlError> {
        Ok(())
    }
    /// The on-line state a trial checkpoint must hold to resume this controller bit for bit
    /// (`None`: nothing beyond what the controller is rebuilt from, or a DDPG agent, which
    /// the checkpoint holds whole).
    fn checkpoint_state(&self) -> Option<serde_json::Value> {
        None
    }
    /// Puts a controller rebuilt from its files into a [`Controller::checkpoint_state`].
    fn restore_state(&mut self, _state: &serde_json::Value) -> Result<(), ControlError> {
        Ok(())
    }
    /// Called by [`run_episode`] after every step with the whole step (reward, terminated,
    /// truncated): learners that need the reward (DDPG) override this one. The default
    /// forwards to [`Controller::observe`].
    fn learn(
        &mut self,
        observation: &[f64],
        action: &[f64],
        step: &Step<StepInfo>,
    ) -> Result<(), ControlError> {
        self.observe(observation, action, &step.observation)
    }
}

/// The gait with no correction: the floor every method must beat.
pub struct NominalController {
    pub action_dim: usize,
}

impl Controller for NominalController {
    fn name(&self) -> String {
        "nominal".into()
    }

    fn act(&mut self, _observation: &[f64], _info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        Ok(vec![0.0; self.action_dim])
    }

    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(NominalController {
            action_dim: self.action_dim,
        })
    }
}

/// Why [`LoadedController::load`] failed; the commands add how to remake the artifact.
#[derive(Debug, thiserror::Error)]
pub enum ControllerLoadError {
    /// The artifact is not there: the policy file, or the `hgp/` directory (reported as the
    /// directory when its model file is missing).
    #[error("missing controller artifact {}", path.display())]
    Missing { path: PathBuf },
    /// The artifact is there but unreadable, corrupt or of another layout.
    #[error("controller {name}: {message}")]
    Invalid { name: String, message: String },
}

/// A controller loaded once (artifact read and checked against the balance task's
/// dimensions), from which every episode or round gets a fresh instance: the model-based
/// controller adapts within an episode, so each one starts from a clone of the loaded state.
#[derive(Clone)]
pub enum LoadedController {
    Nominal,
    Policy(Box<PolicyController>),
    Hgp(Box<HgpController>),
    Feedback(Box<feedback::FeedbackController>),
}

impl LoadedController {
    /// Loads `spec`; `seed` names the model-based controller's random stream; the feedback
    /// baseline takes its gains from `feedback` and its target and action mode from `task`.
    pub fn load(
        spec: &ControllerSpec,
        seed: u64,
        feedback: &feedback::FeedbackConfig,
        task: &crate::task::config::TaskConfig,
    ) -> Result<Self, ControllerLoadError> {
        match spec {
            ControllerSpec::Nominal => Ok(LoadedController::Nominal),
            ControllerSpec::Feedback(name) => {
                let gains = feedback
                    .gains(name)
                    .ok_or_else(|| ControllerLoadError::Invalid {
                        name: spec.to_string(),
                        message: format!(
                            "no gains named {name:?} in [feedback.gains] (have: {})",
                            feedback.gain_names().join(", ")
                        ),
                    })?;
                Ok(LoadedController::Feedback(Box::new(
                    feedback::FeedbackController::with_limit(
                        name,
                        gains,
                        feedback.max_offset_rad,
                        task,
                    ),
                )))
            }
            ControllerSpec::Policy(path) => {
                if !path.exists() {
                    return Err(ControllerLoadError::Missing { path: path.clone() });
                }
                let policy =
                    PolicyController::load(path, STATE_DIM, ACTION_DIM, ACTION_BOUND_RAD, task)?;
                Ok(LoadedController::Policy(Box::new(policy)))
            }
            ControllerSpec::Hgp { dir, state } => {
                if !dir.join(crate::hgp::artifact::MODEL_FILE).exists()
                    && !crate::hgp::gait_step_artifact::is_gait_step(dir)
                {
                    return Err(ControllerLoadError::Missing { path: dir.clone() });
                }
                let mut controller = HgpController::load(dir, seed)?;
                if let Some(path) = state {
                    controller.restore_trained(path)?;
                }
                Ok(LoadedController::Hgp(Box::new(controller)))
            }
        }
    }

    /// The same controller with a policy renamed to `name` (e.g. its config name, `hrl`);
    /// the nominal and model-based controllers keep theirs (`nominal`, `hgp:DIR`).
    pub fn with_policy_name(mut self, name: &str) -> Self {
        if let LoadedController::Policy(policy) = &mut self {
            policy.name = name.to_string();
        }
        self
    }

    /// A fresh instance, in the state just after loading.
    pub fn instantiate(&self) -> Box<dyn Controller> {
        match self {
            LoadedController::Nominal => Box::new(NominalController {
                action_dim: ACTION_DIM,
            }),
            LoadedController::Policy(policy) => Box::new(PolicyController::clone(policy)),
            LoadedController::Hgp(hgp) => Box::new(HgpController::clone(hgp)),
            LoadedController::Feedback(f) => Box::new(feedback::FeedbackController::clone(f)),
        }
    }
}

/// A trained actor, run greedily on the inputs it was trained on.
#[derive(Clone)]
pub struct PolicyController {
    pub name: String,
    pub actor: Actor<f32>,
    pub inputs: LearnerInputs,
    /// The baseline the actor was trained on as a residual (`control::residual`).
    pub residual: Option<residual::FeedbackResidual>,
}

impl PolicyController {
    /// Loads an actor file, checking it against the environment's state dimension plus
    /// the extras the file names (`observation_extras` metadata; none: the state alone);
    /// an actor trained as a residual runs on the baseline its file names, with `task`'s
    /// action mode.
    pub fn load(
        path: &std::path::Path,
        state_dim: usize,
        action_dim: usize,
        action_bound: f64,
        task: &crate::task::config::TaskConfig,
    ) -> Result<Self, ControllerLoadError> {
        let name = format!("policy:{}", path.display());
        let invalid = |message: String| ControllerLoadError::Invalid {
            name: name.clone(),
            message,
        };
        let (actor, meta) =
            Actor::load_with_meta(path, &[inputs::EXTRAS_META, residual::RESIDUAL_META])
                .map_err(|e| invalid(e.to_string()))?;
        let inputs = LearnerInputs::from_meta(meta[0].as_deref())
            .map_err(|e| invalid(format!("{}: {e}", path.display())))?;
        let residual = residual::ResidualSpec::from_meta(meta[1].as_deref())
            .map_err(|e| invalid(format!("{}: {e}", path.display())))?
            .map(|spec| residual::FeedbackResidual::new(spec, task));
        actor
            .check_dims(state_dim + inputs.extra_dim(), action_dim, action_bound)
            .map_err(|e| invalid(format!("{}: {e}", path.display())))?;
        Ok(PolicyController {
            name,
            actor,
            inputs,
            residual,
        })
    }
}

impl Controller for PolicyController {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn begin_episode(&mut self) {
        if let Some(r) = &mut self.residual {
            r.begin_episode();
        }
    }

    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let input = self.inputs.input(observation, info);
        let action = self.actor.act(&input).map_err(|e| ControlError::Act {
            name: self.name.clone(),
            message: e.to_string(),
        })?;
        let action = self.inputs.to_joints(action, info);
        match &mut self.residual {
            Some(r) => r.compose(observation, info, &action),
            None => Ok(action),
        }
    }

    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

/// The model-based controller of `fit-hgp` (Algorithm 1) on either planner's model (boxed:
/// made once per trial, moved often).
#[derive(Clone)]
pub enum ModelBased {
    /// `hgp::ModelBasedController`: an action every control step.
    ControlStep(Box<crate::hgp::ModelBasedController>),
    /// `hgp::gait_step_controller::GaitStepController`: offsets held over each gait step
    GaitStep(Box<crate::hgp::gait_step_controller::GaitStepController>),
}

/// The model-based controller of `fit-hgp`, which adapts on-line: every transition (or
/// walked gait step) goes to its model.
#[derive(Clone)]
pub struct HgpController {
    pub name: String,
    pub inner: ModelBased,
    /// Off in a [`Controller::frozen`] copy: transitions are not added to the model.
    pub learning: bool,
    /// A refit at an episode start failed; reported by the next `act`.
    pending_error: Option<String>,
}

impl HgpController {
    /// Puts the controller in the state a model-based training trial left it in (the
    /// trial's `model_state.json`, written from [`Controller::checkpoint_state`]): what it
    /// learnt on line, without which it is the untrained model.
    pub fn restore_trained(&mut self, path: &std::path::Path) -> Result<(), ControllerLoadError> {
        if !path.exists() {
            return Err(ControllerLoadError::Missing {
                path: path.to_path_buf(),
            });
        }
        let name = format!("{}@{}", self.name, path.display());
        let invalid = |message: String| ControllerLoadError::Invalid {
            name: name.clone(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| invalid(e.to_string()))?;
        let state: serde_json::Value = serde_json::from_slice(&bytes)
            .map_err(|e| invalid(format!("not a model state (JSON: {e})")))?;
        self.restore_state(&state)
            .map_err(|e| invalid(format!("{e} (of another model? rerun the train step)")))?;
        self.name = name;
        Ok(())
    }

    /// Loads an `hgp/` artifact (either planner's); `seed` names the control-step
    /// controller's random stream.
    pub fn load(dir: &std::path::Path, seed: u64) -> Result<Self, ControllerLoadError> {
        let name = format!("hgp:{}", dir.display());
        let invalid = |message: String| ControllerLoadError::Invalid {
            name: name.clone(),
            message,
        };
        let (inner, residual) = if crate::hgp::gait_step_artifact::is_gait_step(dir) {
            let loaded =
                crate::hgp::gait_step_artifact::load(dir).map_err(|e| invalid(e.to_string()))?;
            let residual = loaded.meta.residual_actions;
            (
                ModelBased::GaitStep(Box::new(
                    crate::hgp::gait_step_controller::GaitStepController::new(loaded),
                )),
                residual,
            )
        } else {
            let loaded = crate::hgp::artifact::load(dir).map_err(|e| invalid(e.to_string()))?;
            let residual = loaded.meta.residual_actions;
            (
                ModelBased::ControlStep(Box::new(crate::hgp::ModelBasedController::new(
                    loaded, seed,
                ))),
                residual,
            )
        };
        if residual {
            return Err(invalid(
                "its model was fitted on residual actions (collect.residual_on_feedback \
                 = true), but the model-based controller acts alone on the gait: \
                 collect with collect.residual_on_feedback = false, or leave \
                 model-based out of train.methods and robustness.controllers"
                    .into(),
            ));
        }
        Ok(HgpController {
            name,
            inner,
            learning: true,
            pending_error: None,
        })
    }

    fn learn_error(&self, message: String) -> ControlError {
        ControlError::Learn {
            name: self.name.clone(),
            message,
        }
    }
}

impl Controller for HgpController {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn begin_episode(&mut self) {
        let result = match &mut self.inner {
            // Counts the episode before and refits on schedule (the new model acts from
            // this episode on); also forgets the held action.
            ModelBased::ControlStep(c) if self.learning => c.begin_episode(),
            // A held action belongs to its episode.
            ModelBased::ControlStep(c) => {
                c.end_episode();
                Ok(())
            }
            ModelBased::GaitStep(c) => c.begin_episode(self.learning),
        };
        if let Err(e) = result {
            self.pending_error = Some(e.to_string());
        }
    }

    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        if let Some(message) = self.pending_error.take() {
            return Err(self.learn_error(message));
        }
        match &mut self.inner {
            ModelBased::ControlStep(c) => Ok(c.act(observation, info.support_foot)),
            ModelBased::GaitStep(c) => {
                let learning = self.learning;
                c.act(info, learning).map_err(|e| ControlError::Learn {
                    name: self.name.clone(),
                    message: e.to_string(),
                })
            }
        }
    }

    fn checkpoint_state(&self) -> Option<serde_json::Value> {
        match &self.inner {
            ModelBased::ControlStep(c) => serde_json::to_value(c.checkpoint()).ok(),
            ModelBased::GaitStep(c) => serde_json::to_value(c.checkpoint()).ok(),
        }
    }

    fn restore_state(&mut self, state: &serde_json::Value) -> Result<(), ControlError> {
        let fail = |message: String| ControlError::Learn {
            name: self.name.clone(),
            message: format!("cannot restore from the checkpoint: {message}"),
        };
        match &mut self.inner {
            ModelBased::ControlStep(inner) => {
                let c: crate::hgp::controller::Checkpoint =
                    serde_json::from_value(state.clone()).map_err(|e| fail(e.to_string()))?;
                inner.restore(&c).map_err(|e| fail(e.to_string()))
            }
            ModelBased::GaitStep(inner) => {
                let c: crate::hgp::gait_step_controller::GaitStepCheckpoint =
                    serde_json::from_value(state.clone()).map_err(|e| fail(e.to_string()))?;
                inner.restore(&c).map_err(|e| fail(e.to_string()))
            }
        }
    }

    fn frozen(&self) -> Box<dyn Controller> {
        let mut copy = self.clone();
        copy.learning = false;
        Box::new(copy)
    }

    fn observe(
        &mut self,
        observation: &[f64],
        action: &[f64],
        next_observation: &[f64],
    ) -> Result<(), ControlError> {
        if !self.learning {
            return Ok(());
        }
        match &mut self.inner {
            ModelBased::ControlStep(c) => {
                c.observe(observation, action, next_observation)
                    .map_err(|e| ControlError::Learn {
                        name: self.name.clone(),
                        message: e.to_string(),
                    })
            }
            // Learns from whole gait steps, closed in `act` (or here, at a fall).
            ModelBased::GaitStep(_) => Ok(()),
        }
    }

    fn learn(
        &mut self,
        observation: &[f64],
        action: &[f64],
        step: &Step<StepInfo>,
    ) -> Result<(), ControlError> {
        if let ModelBased::GaitStep(c) = &mut self.inner {
            if step.terminated {
                let learning = self.learning;
                return c.fell(learning).map_err(|e| ControlError::Learn {
                    name: self.name.clone(),
                    message: e.to_string(),
                });
            }
        }
        self.observe(observation, action, &step.observation)
    }
}

/// What one episode of the balance task measured.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EpisodeStats {
    pub steps: usize,
    pub total_reward: f64,
    /// The episode ended in a fall.
    pub fell: bool,
    /// Distance walked along the platform (m).
    pub distance_m: f64,
    /// Simulated duration (s).
    pub time_s: f64,
    /// Mean CoP error over the physical single-support control steps (m): the headline
    /// metric; `None` if there were none.
    pub mean_ss_cop_error_m: Option<f64>,
    /// Mean CoP error over the gait clock's single-support steps (m), physically single or
    /// not; `None` if there were none.
    pub mean_clock_ss_cop_error_m: Option<f64>,
    /// Control steps the headline counts (physical single support).
    pub ss_steps: usize,
    /// Control steps in the gait clock's single support.
    pub clock_ss_steps: usize,
    /// distance / time (m/s).
    pub velocity_m_s: f64,
}

/// Observer of an episode (recording, CoP samples, ...), shown the environment after the
/// reset and after every step.
pub trait StepObserver<E: ?Sized> {
    fn on_reset(&mut self, _env: &E) -> Result<(), ControlError> {
        Ok(())
    }
    fn on_step(&mut self, env: &E, info: &StepInfo) -> Result<(), ControlError>;
}

impl<E: ?Sized> StepObserver<E> for () {
    fn on_step(&mut self, _env: &E, _info: &StepInfo) -> Result<(), ControlError> {
        Ok(())
    }
}

/// Runs one episode from `reset(seed)` until it terminates or is truncated (or
/// `max_steps` is reached), letting the controller observe every transition.
pub fn run_episode<E, C, O>(
    env: &mut E,
    controller: &mut C,
    seed: u64,
    max_steps: usize,
    observer: &mut O,
) -> Result<EpisodeStats, ControlError>
where
    E: Env<Info = StepInfo> + ?Sized,
    C: Controller + ?Sized,
    O: StepObserver<E> + ?Sized,
{
    let mut observation = env.reset(seed);
    let mut info = env.last_info();
    controller.begin_episode();
    observer.on_reset(env)?;
    let mut stats = EpisodeStats {
        steps: 0,
        total_reward: 0.0,
        fell: false,
        distance_m: 0.0,
        time_s: 0.0,
        mean_ss_cop_error_m: None,
        mean_clock_ss_cop_error_m: None,
        ss_steps: 0,
        clock_ss_steps: 0,
        velocity_m_s: 0.0,
    };
    let (mut ss_error_sum, mut clock_error_sum) = (0.0, 0.0);
    while stats.steps < max_steps {
        let action = controller.act(&observation, &info)?;
        let step = env.step(&action)?;
        controller.learn(&observation, &action, &step)?;
        observer.on_step(env, &step.info)?;
        stats.steps += 1;
        stats.total_reward += step.reward;
        if step.info.phase == SupportPhase::Single {
            clock_error_sum += step.info.cop_error_m;
            stats.clock_ss_steps += 1;
        }
        if step.info.physical_single_support {
            ss_error_sum += step.info.cop_error_m;
            stats.ss_steps += 1;
        }
        stats.distance_m = step.info.distance_m;
        stats.time_s = step.info.time_s;
        stats.fell = step.terminated;
        let done = step.done();
        observation = step.observation;
        info = step.info;
        if done {
            break;
        }
    }
    if stats.ss_steps > 0 {
        stats.mean_ss_cop_error_m = Some(ss_error_sum / stats.ss_steps as f64);
    }
    if stats.clock_ss_steps > 0 {
        stats.mean_clock_ss_cop_error_m = Some(clock_error_sum / stats.clock_ss_steps as f64);
    }
    if stats.time_s > 0.0 {
        stats.velocity_m_s = stats.distance_m / stats.time_s;
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_specs_parse_and_print_back() {
        for s in [
            "nominal",
            "policy:runs/a.safetensors",
            "hgp:runs/x/hgp",
            "hgp:hgp@train/uphill/model-based/model_state.json",
            "feedback:uphill",
        ] {
            assert_eq!(s.parse::<ControllerSpec>().unwrap().to_string(), s);
        }
        for bad in [
            "",
            "policy:",
            "hgp",
            "hgp:@state.json",
            "hgp:hgp@",
            "random",
            "policy",
            "feedback",
            "feedback:",
        ] {
            assert!(bad.parse::<ControllerSpec>().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn loaded_controllers_report_missing_and_invalid_artifacts_and_instances_act_as_loaded() {
        let (fb, task) = (
            feedback::FeedbackConfig::default(),
            crate::task::config::TaskConfig::default(),
        );
        let info = StepInfo::standing(crate::task::Foot::Left);
        let tmp = tempfile::tempdir().unwrap();
        // Missing artifacts name their path: the policy file, the hgp directory.
        let file = tmp.path().join("none.safetensors");
        match LoadedController::load(&ControllerSpec::Policy(file.clone()), 1, &fb, &task) {
            Err(ControllerLoadError::Missing { path }) => assert_eq!(path, file),
            other => panic!("missing policy: {:?}", other.err()),
        }
        let dir = tmp.path().join("hgp");
        std::fs::create_dir(&dir).unwrap(); // a directory without its model file
        match LoadedController::load(
            &ControllerSpec::Hgp {
                dir: dir.clone(),
                state: None,
            },
            1,
            &fb,
            &task,
        ) {
            Err(ControllerLoadError::Missing { path }) => assert_eq!(path, dir),
            other => panic!("missing hgp model: {:?}", other.err()),
        }
        // Nominal: the zero action.
        let nominal = LoadedController::load(&ControllerSpec::Nominal, 1, &fb, &task).unwrap();
        let mut c = nominal.instantiate();
        assert_eq!(c.name(), "nominal");
        assert_eq!(
            c.act(&[0.1; STATE_DIM], &info).unwrap(),
            vec![0.0; ACTION_DIM]
        );
        // An actor of another state dimension is invalid, named after its file.
        let mut rng = crate::seeding::rng_for(4, &[]);
        let wrong = tmp.path().join("wrong.safetensors");
        Actor::new(
            crate::nn::Normalizer::identity(STATE_DIM + 1),
            &[8],
            ACTION_DIM,
            ACTION_BOUND_RAD,
            &mut rng,
        )
        .unwrap()
        .save(&wrong, &[])
        .unwrap();
        match LoadedController::load(&ControllerSpec::Policy(wrong.clone()), 1, &fb, &task) {
            Err(e @ ControllerLoadError::Invalid { .. }) => assert!(
                e.to_string()
                    .starts_with(&format!("controller policy:{}: ", wrong.display())),
                "{e}"
            ),
            other => panic!("wrong dimension: {:?}", other.err()),
        }
        // A valid actor: every instance acts like the saved actor, renamed on request.
        let actor = Actor::new(
            crate::nn::Normalizer::identity(STATE_DIM),
            &[8],
            ACTION_DIM,
            ACTION_BOUND_RAD,
            &mut rng,
        )
        .unwrap();
        let good = tmp.path().join("good.safetensors");
        actor.save(&good, &[]).unwrap();
        let loaded =
            LoadedController::load(&ControllerSpec::Policy(good.clone()), 1, &fb, &task).unwrap();
        let obs: Vec<f64> = (0..STATE_DIM).map(|i| 0.01 * i as f64).collect();
        let mut first = loaded.instantiate();
        assert_eq!(first.name(), format!("policy:{}", good.display()));
        let expected = actor.clone().act(&obs).unwrap();
        assert_eq!(first.act(&obs, &info).unwrap(), expected);
        let mut renamed = loaded.with_policy_name("hrl").instantiate();
        assert_eq!(renamed.name(), "hrl");
        assert_eq!(renamed.act(&obs, &info).unwrap(), expected);
        // An actor saved as a residual runs on the baseline its file names: the baseline's
        // action plus the actor's; a corrupt baseline record is refused.
        let spec = residual::ResidualSpec {
            gains: feedback::FeedbackGains {
                pitch_rad_per_m_step: 1.0,
                roll_rad_per_m_step: 0.0,
                pitch_per_tilt: 0.0,
            },
            max_offset_rad: 0.1,
        };
        let on_baseline = tmp.path().join("residual.safetensors");
        actor
            .save(&on_baseline, &[(residual::RESIDUAL_META, spec.to_meta())])
            .unwrap();
        let loaded =
            LoadedController::load(&ControllerSpec::Policy(on_baseline), 1, &fb, &task).unwrap();
        let mut c = loaded.instantiate();
        c.begin_episode();
        let counted = StepInfo {
            physical_single_support: true,
            measured_cop_m: [0.05, 0.0],
            desired_cop_m: [0.02, 0.0],
            ..info.clone()
        };
        let mut base = residual::FeedbackResidual::new(spec, &task);
        let zero = vec![0.0; ACTION_DIM];
        let base_action = base.compose(&obs, &counted, &zero).unwrap();
        assert!(base_action.iter().any(|&v| v != 0.0));
        let got = c.act(&obs, &counted).unwrap();
        for k in 0..ACTION_DIM {
            let want = (base_action[k] + expected[k]).clamp(-ACTION_BOUND_RAD, ACTION_BOUND_RAD);
            assert!((got[k] - want).abs() < 1e-12, "joint {k}");
        }
        let corrupt = tmp.path().join("corrupt.safetensors");
        actor
            .save(&corrupt, &[(residual::RESIDUAL_META, "{}".to_string())])
            .unwrap();
        assert!(matches!(
            LoadedController::load(&ControllerSpec::Policy(corrupt), 1, &fb, &task),
            Err(ControllerLoadError::Invalid { .. })
        ));
    }
}
