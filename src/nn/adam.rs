//! Adam (Kingma & Ba 2015) with bias correction, in PyTorch's form
//! `θ ← θ − (lr / (1 − β₁ᵗ)) · m / (√v / √(1 − β₂ᵗ) + ε)`.

use serde::{Deserialize, Serialize};

use super::io::{TensorReader, TensorWriter};
use super::real::Real;
use super::NnError;

/// Adam's hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Step size (learning rate).
    pub lr: f64,
    /// Decay of the first-moment average.
    pub beta1: f64,
    /// Decay of the second-moment average.
    pub beta2: f64,
    /// Added to the denominator for stability.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

impl AdamConfig {
    pub fn with_lr(lr: f64) -> Self {
        AdamConfig {
            lr,
            ..Default::default()
        }
    }

    pub fn check(&self) -> Result<(), NnError> {
        let ok = self.lr > 0.0
            && self.lr.is_finite()
            && (0.0..1.0).contains(&self.beta1)
            && (0.0..1.0).contains(&self.beta2)
            && self.eps > 0.0
            && self.eps.is_finite();
        if ok {
            Ok(())
        } else {
            Err(NnError::Layout(format!(
                "Adam config {self:?}: need lr > 0, 0 <= beta < 1, eps > 0"
            )))
        }
    }
}

/// Adam's state for one parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<T: Real> {
    config: AdamConfig,
    m: Vec<T>,
    v: Vec<T>,
    /// Steps taken so far (t in the bias correction).
    step: u64,
}

impl<T: Real> Adam<T> {
    pub fn new(config: AdamConfig, num_params: usize) -> Result<Self, NnError> {
        config.check()?;
        Ok(Adam {
            config,
            m: vec![T::ZERO; num_params],
            v: vec![T::ZERO; num_params],
            step: 0,
        })
    }

    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One update of `params` with `grads`. Returns the gradient's global L2 norm.
    /// Non-finite gradients are rejected and nothing changes.
    pub fn step(&mut self, params: &mut [T], grads: &[T]) -> Result<f64, NnError> {
        if params.len() != self.m.len() || grads.len() != self.m.len() {
            return Err(NnError::Dimension {
                what: "Adam parameters",
                expected: self.m.len(),
                got: params.len().min(grads.len()),
            });
        }
        // Eight independent partial sums (a fixed order, so still deterministic) let the
        // compiler vectorise the reduction.
        let mut partial = [0.0f64; 8];
        let chunks = grads.chunks_exact(8);
        let tail: f64 = chunks
            .remainder()
            .iter()
            .map(|g| g.to_f64() * g.to_f64())
            .sum();
        for chunk in chunks {
            for (p, g) in partial.iter_mut().zip(chunk) {
                *p += g.to_f64() * g.to_f64();
            }
        }
        let norm = (partial.iter().sum::<f64>() + tail).sqrt();
        if !norm.is_finite() {
            let index = grads.iter().position(|g| !g.is_finite()).unwrap_or(0);
            return Err(NnError::NonFinite {
                what: "gradient",
                index,
            });
        }
        self.step += 1;
        let t = self.step as i32;
        let c = &self.config;
        let (b1, b2) = (T::from_f64(c.beta1), T::from_f64(c.beta2));
        let (one_b1, one_b2) = (T::from_f64(1.0 - c.beta1), T::from_f64(1.0 - c.beta2));
        let step_size = T::from_f64(c.lr / (1.0 - c.beta1.powi(t)));
        let sqrt_bc2 = T::from_f64((1.0 - c.beta2.powi(t)).sqrt());
        let eps = T::from_f64(c.eps);
        for i in 0..params.len() {
            let g = grads[i];
            self.m[i] = b1 * self.m[i] + one_b1 * g;
            self.v[i] = b2 * self.v[i] + one_b2 * g * g;
            params[i] -= step_size * self.m[i] / (self.v[i].sqrt() / sqrt_bc2 + eps);
        }
        Ok(norm)
    }

    /// Writes `{prefix}m`, `{prefix}v` (flat, one entry per parameter) and the step count
    /// and config as metadata `{prefix}step`, `{prefix}config` (JSON).
    pub fn write_into(&self, w: &mut TensorWriter, prefix: &str) {
        w.put(&format!("{prefix}m"), &[self.m.len()], &self.m);
        w.put(&format!("{prefix}v"), &[self.v.len()], &self.v);
        w.put_meta(&format!("{prefix}step"), self.step.to_string());
        w.put_meta(
            &format!("{prefix}config"),
            serde_json::to_string(&self.config).expect("config serialises"),
        );
    }

    /// Reads what [`Adam::write_into`] wrote, for `num_params` parameters.
    pub fn read_from(r: &TensorReader, prefix: &str, num_params: usize) -> Result<Self, NnError> {
        let config: AdamConfig = r.meta_json(&format!("{prefix}config"))?;
        let mut adam = Adam::new(config, num_params)?;
        adam.m = r.get(&format!("{prefix}m"), &[num_params])?;
        adam.v = r.get(&format!("{prefix}v"), &[num_params])?;
        adam.step = r.meta_parse(&format!("{prefix}step"))?;
        Ok(adam)
    }
}
