//! Our own small neural networks (no framework, by design): dense layers, activations,
//! MLPs with minibatch forward/backward as faer matrix products, Adam, Polyak averaging,
//! the actor and critic conventions DDPG uses, and safetensors I/O with checked shapes.
//!
//! Training runs in `f32`; everything is generic over [`Real`] so the gradient checks can
//! run the same code in `f64`.

pub mod activation;
pub mod adam;
pub mod dense;
pub mod fit;
pub mod io;
pub mod mlp;
pub mod policy;
pub mod real;

#[cfg(test)]
mod tests;

pub use activation::Activation;
pub use adam::{Adam, AdamConfig};
pub use mlp::{Mlp, MlpSpec};
pub use policy::{Actor, Critic, Normalizer};
pub use real::Real;

/// What can go wrong with a network, its inputs or its files.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}: entry {index} is not a finite number")]
    NonFinite { what: &'static str, index: usize },
    #[error("network layout: {0}")]
    Layout(String),
    #[error("weight file {source_name}: {message}")]
    Format {
        source_name: String,
        message: String,
    },
    #[error(transparent)]
    Io(#[from] crate::artifact::ArtifactError),
}

impl NnError {
    pub fn format(source: &str, message: impl Into<String>) -> Self {
        NnError::Format {
            source_name: source.to_string(),
            message: message.into(),
        }
    }
}
