//! One balance environment as a learner in Python sees it: the `BalanceEnv`, the feedback
//! baseline its actions are residuals on (if any, composed as `train.residual_on_feedback`
//! composes it: `control::residual`), and the learner's inputs (the state, then the
//! configured extras: `control::inputs`). Runs without the GIL.

use naohrl::control::inputs::LearnerInputs;
use naohrl::control::residual::FeedbackResidual;
use naohrl::env::{check_action, Env, EnvError};
use naohrl::task::{BalanceEnv, StepInfo, ACTION_DIM};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::{PyErr, PyResult};

use crate::setup::Setup;

/// What one reset or step gives Python.
pub struct Outcome {
    /// The learner's input after the step (state, then extras).
    pub observation: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub info: StepInfo,
    /// How the episode ended, if it did.
    pub end: Option<naohrl::task::EpisodeEnd>,
}

pub struct EnvCore {
    env: BalanceEnv,
    residual: Option<FeedbackResidual>,
    inputs: LearnerInputs,
    /// The environment's 12-d state now (the baseline composes on it).
    state: Vec<f64>,
    info: StepInfo,
    /// `reset` has been called: before it, `step` is refused as Gymnasium asks.
    started: bool,
}

/// A Python exception for an environment error: a bad action is the caller's (`ValueError`).
pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::ActionDimension { .. } | EnvError::NonFiniteAction { .. } => {
            PyValueError::new_err(e.to_string())
        }
        EnvError::EpisodeOver | EnvError::Simulation(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

impl EnvCore {
    pub fn new(setup: &Setup) -> PyResult<EnvCore> {
        let env = setup.make_env()?;
        let residual = setup
            .residual
            .map(|spec| FeedbackResidual::new(spec, &setup.config.task));
        let (state, info) = (env.observation(), env.last_info());
        Ok(EnvCore {
            env,
            residual,
            inputs: setup.inputs.clone(),
            state,
            info,
            started: false,
        })
    }

    pub fn observation_dim(&self) -> usize {
        self.inputs.dim()
    }

    /// A new episode, every random draw of it from `seed` (`Env::reset`).
    pub fn reset(&mut self, seed: u64) -> Outcome {
        self.state = self.env.reset(seed);
        self.info = self.env.last_info();
        if let Some(r) = &mut self.residual {
            r.begin_episode();
        }
        self.started = true;
        Outcome {
            observation: self.inputs.input(&self.state, &self.info),
            reward: 0.0,
            terminated: false,
            truncated: false,
            info: self.info.clone(),
            end: None,
        }
    }

    /// Checks an action before anything changes, so that a refused one leaves the episode
    /// as it was.
    pub fn check(&self, action: &[f64]) -> PyResult<()> {
        if !self.started {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        }
        check_action(action, ACTION_DIM).map_err(env_error)
    }

    /// One control step with `action` (the residual, when on a baseline).
    pub fn step(&mut self, action: &[f64]) -> PyResult<Outcome> {
        self.check(action)?;
        if self.env.end().is_some() {
            return Err(env_error(EnvError::EpisodeOver));
        }
        let applied = match &mut self.residual {
            Some(r) => r
                .compose(&self.state, &self.info, action)
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
            None => action.to_vec(),
        };
        let step = self.env.step(&applied).map_err(env_error)?;
        self.state = step.observation;
        self.info = step.info;
        Ok(Outcome {
            observation: self.inputs.input(&self.state, &self.info),
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
            info: self.info.clone(),
            end: self.env.end(),
        })
    }
}
