//! The balance environment over the simulator (stub: the simulator work replaces it).

use crate::config::ConfigError;
use crate::rl::{Env, EnvError, Step};
use crate::sim::config::{GaitConfig, SimConfig};
use crate::sim::PlatformSpec;
use crate::task::config::TaskConfig;
use crate::task::StepInfo;

#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("the balance environment is not implemented yet")]
    NotImplemented,
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// NAO walking its nominal gait on the platform, corrected by the action.
pub struct BalanceEnv {
    never: std::convert::Infallible,
}

impl BalanceEnv {
    pub fn new(
        _sim: &SimConfig,
        _gait: &GaitConfig,
        _task: &TaskConfig,
        _platform: PlatformSpec,
    ) -> Result<BalanceEnv, TaskError> {
        Err(TaskError::NotImplemented)
    }
}

impl Env for BalanceEnv {
    type Info = StepInfo;

    fn observation_dim(&self) -> usize {
        match self.never {}
    }
    fn action_dim(&self) -> usize {
        match self.never {}
    }
    fn action_bound(&self) -> f64 {
        match self.never {}
    }
    fn reset(&mut self, _seed: u64) -> Vec<f64> {
        match self.never {}
    }
    fn observation(&self) -> Vec<f64> {
        match self.never {}
    }
    fn step(&mut self, _action: &[f64]) -> Result<Step<StepInfo>, EnvError> {
        match self.never {}
    }
}
