//! The narrow interface between learners and any environment: reset, step, observation.
//! A fall (`terminated`) and a time or distance limit (`truncated`) are kept apart, because
//! only a true terminal state stops bootstrapping.

/// What one `step` returns.
#[derive(Debug, Clone)]
pub struct Step<I> {
    /// Observation after the step.
    pub observation: Vec<f64>,
    pub reward: f64,
    /// The episode ended in a terminal state (e.g. a fall): do not bootstrap.
    pub terminated: bool,
    /// The episode was cut (time limit, end of platform): bootstrap as usual.
    pub truncated: bool,
    /// Environment-specific diagnostics.
    pub info: I,
}

impl<I> Step<I> {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("action has {got} components, the environment expects {expected}")]
    ActionDimension { expected: usize, got: usize },
    #[error("action component {index} is {value}: actions must be finite numbers")]
    NonFiniteAction { index: usize, value: f64 },
    #[error("step called after the episode ended: call reset first")]
    EpisodeOver,
    #[error("the simulation became invalid: {0}")]
    Simulation(String),
}

/// An episodic environment with continuous observations and actions.
pub trait Env {
    /// Per-step diagnostics (support foot, CoP error, ...).
    type Info;

    fn observation_dim(&self) -> usize;
    fn action_dim(&self) -> usize;
    /// Symmetric bound: each action component lies in `[-action_bound, action_bound]`.
    fn action_bound(&self) -> f64;

    /// Starts a new episode; every random draw of the episode comes from `seed`.
    fn reset(&mut self, seed: u64) -> Vec<f64>;
    /// The current observation.
    fn observation(&self) -> Vec<f64>;
    /// The diagnostics of the last `step` (after `reset`: of the reset), so that a
    /// controller can see them before its first action.
    fn last_info(&self) -> Self::Info;
    /// Applies `action` (clipped to the bound) for one control step.
    fn step(&mut self, action: &[f64]) -> Result<Step<Self::Info>, EnvError>;
}

/// Checks an action's length and finiteness; environments call this first in `step`.
pub fn check_action(action: &[f64], expected: usize) -> Result<(), EnvError> {
    if action.len() != expected {
        return Err(EnvError::ActionDimension {
            expected,
            got: action.len(),
        });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteAction { index, value });
    }
    Ok(())
}
