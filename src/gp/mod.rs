//! Gaussian-process regression on faer: SE-ARD kernel, exact and sparse GPs, the log
//! marginal likelihood and its gradient, hyperparameter fitting.
