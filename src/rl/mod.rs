//! Reinforcement learning that sees the world only through [`Env`]: the environment trait,
//! and (owned by the DDPG work) replay buffer, exploration noise and the agent.

pub mod ddpg_config;
pub mod env;

pub use env::{Env, EnvError, Step};
