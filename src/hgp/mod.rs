//! The two-layer hierarchical GP model, the expected saturating cost, the initial control
//! inputs and the model-based controller.
//!
//! - [`model`]: the fitted layers and the transition model they give.
//! - [`fit`]: the `fit-hgp` pipeline on [`crate::dataset::Transitions`].
//! - [`cost`]: the saturating cost and its closed-form expectation.
//! - [`search`]: the discrete action search.
//! - [`online`]: the controller's capped, diversity-preserving on-line data.
//! - [`batch`]: the fast evaluation of a batch of candidate actions at one state.
//! - [`action_table`]: the action table CSV (read by `pretrain`).

pub mod action_table;
pub mod artifact;
pub mod batch;
pub mod config;
pub mod controller;
pub mod cost;
pub mod fit;
pub mod gait_step;
pub mod gait_step_artifact;
pub mod gait_step_controller;
pub mod level_tables;
pub mod model;
pub mod online;
mod sampling;
pub mod search;
pub mod window;

pub use batch::StateEvaluator;
pub use controller::{EvalPath, ModelBasedController};
pub use fit::{fit_hgp, HgpFit, OutputAccuracy};
pub use model::HierarchicalGp;

/// Errors of the hierarchical GP.
#[derive(Debug, thiserror::Error)]
pub enum HgpError {
    #[error("bad dataset: {0}")]
    Data(String),
    #[error(transparent)]
    Gp(#[from] crate::gp::GpError),
    #[error("hgp artifact {path}: {message}")]
    Artifact { path: String, message: String },
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
    #[error(transparent)]
    Table(#[from] action_table::ActionTableError),
}
