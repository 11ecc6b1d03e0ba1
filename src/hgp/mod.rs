//! The two-layer hierarchical GP model, the expected saturating cost, the initial control
//! inputs and the model-based controller.

pub mod action_table;
pub mod config;
pub mod cost;
pub mod search;
