//! naohrl: hybrid reinforcement learning (Xi & Chen, IEEE Access 2020) for a simulated NAO
//! biped that keeps its balance while walking on tilted and rotating platforms.
//!
//! Layout (each module owns one thing):
//! - [`sim`]: the rapier world: robot, platform, servos, sensors, CoP, falls, nominal gait.
//!   Knows nothing about learning.
//! - [`task`]: turns the simulator into an [`rl::Env`] (state, action, reward, termination).
//! - [`rl`]: the `Env` trait, replay buffer, exploration noise, DDPG.
//! - [`nn`]: our own MLPs, Adam, safetensors I/O.
//! - [`gp`]: exact and sparse GP regression on faer.
//! - [`hgp`]: the two-layer hierarchical GP, expected cost, initial control inputs,
//!   the model-based controller.
//! - [`dataset`]: the collected transitions as MCAP.
//! - [`recording`]: episode recordings as MCAP for Foxglove (frames, joints, FSRs, CoP).
//! - [`robustness`]: the slope and oscillation grids of `eval-robustness` (Figures 11, 12).
//! - [`commands`]: one file per subcommand, wiring the above together.
//! - [`config`], [`artifact`], [`seeding`]: shared plumbing.

pub mod artifact;
pub mod cli;
pub mod collect;
pub mod commands;
pub mod config;
pub mod config_error;
pub mod control;
pub mod dataset;
pub mod env;
pub mod gp;
pub mod hgp;
pub mod nn;
pub mod pipeline;
pub mod plot;
pub mod pretrain;
pub mod progress;
pub mod recording;
pub mod rl;
pub mod robustness;
pub mod seeding;
pub mod shard;
pub mod sim;
pub mod stamp;
pub mod task;
pub mod train;
