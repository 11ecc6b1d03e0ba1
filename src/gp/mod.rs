//! Gaussian-process regression on faer: SE-ARD kernel, exact and sparse GPs, the log
//! marginal likelihood and its gradient, hyperparameter fitting.
//!
//! - [`kernel`]: the squared-exponential ARD kernel and its hyperparameters.
//! - [`linalg`]: Cholesky with reported jitter escalation, triangular solves (faer).
//! - [`exact`]: the exact GP for one output: fit with fixed hyperparameters, log marginal
//!   likelihood and its analytic gradient, batched parallel prediction.
//! - [`fit`]: hyperparameter fitting by L-BFGS (argmin) on the log marginal likelihood.
//! - [`sparse`]: the sparse approximation for large N (inducing points, VFE predictive).
//! - [`model`]: one GP per output dimension with input and target normalisation.
//!
//! Determinism: every faer call runs sequentially (`Par::Seq`); parallelism is over
//! outputs and over batches of test points with rayon, so results never depend on the
//! thread count.

pub mod exact;
pub mod fit;
pub mod kernel;
pub mod linalg;
pub mod model;
pub mod sparse;

pub use exact::ExactGp;
pub use fit::{fit_hyperparameters, FitOptions, FitReport};
pub use kernel::SeArd;
pub use model::{GpModel, ModelKind, ModelSettings, OutputGp};
pub use sparse::SparseGp;

/// Errors of GP fitting and prediction (bad input gives one of these, never a NaN).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    #[error("no training data")]
    Empty,
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("{what}: non-finite value at row {row}")]
    NonFinite { what: String, row: usize },
    #[error("kernel matrix not positive definite even with jitter {jitter:e} (pivot {pivot})")]
    NotPositiveDefinite { jitter: f64, pivot: usize },
    #[error("bad hyperparameter: {0}")]
    Hyperparameter(String),
}

/// Checks that every value is finite, naming the first bad row (`width` values a row).
pub(crate) fn check_finite(what: &str, values: &[f64], width: usize) -> Result<(), GpError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(GpError::NonFinite {
            what: what.to_string(),
            row: i / width.max(1),
        }),
        None => Ok(()),
    }
}
