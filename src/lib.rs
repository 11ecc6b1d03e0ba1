//! naohrl: hybrid reinforcement learning (Xi & Chen, IEEE Access 2020) for a simulated NAO
//! biped that keeps its balance while walking on tilted and rotating platforms.
//!
//! The modules form layers, lowest first; a module uses only the layers below its own
//! (`ARCHITECTURE.md`, checked by `tests/architecture.rs`):
//! - leaves: [`seeding`] (the seed tree), [`config_error`], [`progress`], [`env`](mod@env) (the
//!   `Env` trait learners see: reset, step, terminated apart from truncated), [`artifact`]
//!   (atomic writes, every name in a run directory), [`stamp`] (one hashing scheme, the
//!   steps' stamps), [`shard`] (shard specs, manifests, the checks before a merge);
//! - libraries: [`gp`] (exact and sparse GPs on faer), [`nn`] (MLPs, Adam, safetensors
//!   I/O), [`plot`] (every SVG figure), [`rl`] (replay, noise, DDPG, the pendulum check);
//! - robot: [`sim`], the rapier world (robot, platform, servos, sensors, CoP, falls, the
//!   nominal gait), which knows nothing about learning;
//! - task: [`task`], the balance task on `sim` as an `Env` (state, action, reward,
//!   termination) and the paper's three stages;
//! - data: [`dataset`] (the transitions as MCAP), [`recording`] (episodes for Foxglove);
//! - model: [`hgp`], the hierarchical GP, its fit, the action search and the model-based
//!   controller;
//! - control: [`control`], every controller behind one trait and the shared episode loop;
//! - stages: [`collect`], [`pretrain`], [`train`], [`robustness`], each pipeline stage
//!   with its config section and outputs;
//! - [`config`] (the sections composed into one `Config`, `base` files, `--set`);
//!   [`pipeline`] (`run`'s steps and their hashes, `report.md`); [`commands`] and [`cli`]
//!   (arguments and a short `execute` per subcommand).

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
