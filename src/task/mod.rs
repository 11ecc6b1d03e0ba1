//! The balance task: turns the simulator into an [`crate::env::Env`] (12-d state, 10-d
//! action, reward, fall and limits).

pub mod config;
pub mod env;
pub mod layout;
pub mod reward;
pub mod stage;
pub mod target;

pub use env::{BalanceEnv, EnvSpec, EpisodeEnd, TaskError};
pub use layout::{
    gait_step_half, Foot, StepInfo, SupportPhase, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM,
};
pub use stage::{Stage, StagesConfig};
