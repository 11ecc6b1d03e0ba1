//! Reinforcement learning that sees the world only through [`Env`] (the leaf
//! [`crate::env`]): a replay buffer, Gaussian exploration noise and the DDPG agent, plus the classic
//! pendulum as an environment no one here designed (the check that DDPG works).

pub mod ddpg;
pub mod ddpg_config;
pub mod pendulum;
pub mod replay;

#[cfg(test)]
mod tests;

pub use crate::env::{Env, EnvError, Step};
pub use ddpg::{Ddpg, RlError, UpdateStats};
