//! The fitted two-layer model (DESIGN.md section 4):
//!
//! - **Layer 1** (data layer): one GP per state dimension on the raw transitions,
//!   inputs (s_t, a_t), targets the change s_{t+1} - s_t; sparse when the data are large.
//! - **Layer 2** (design layer): exact GPs for the CoP change only (the cost depends on
//!   nothing else), on D2 = {(s_i, a_ij) → layer 1's predicted mean}, with layer 1's latent
//!   predictive variance at each (s_i, a_ij) as that point's noise, plus a fitted
//!   homoscedastic noise. Layer 2 is the transition model the action search and the
//!   model-based controller query; the controller adds real transitions to D2 (noise: the
//!   observation noise below) and refits it with fixed hyperparameters.
//!
//! Predicted next CoP: s_cop + layer 2 mean, variance = layer 2 latent variance + the
//! observation noise of layer 1 for that coordinate (what a real next state scatters by).

use faer::Mat;

use super::cost::CopCost;
use crate::gp::{GpError, GpModel};
use crate::task::Foot;

/// CoP coordinates in the state vector (task::layout: CoP x, y first).
pub const COP_DIMS: [usize; 2] = [0, 1];

/// The hierarchical GP and its design data.
#[derive(Debug, Clone)]
pub struct HierarchicalGp {
    pub state_dim: usize,
    pub action_dim: usize,
    pub layer1: GpModel,
    pub layer2: GpModel,
    /// D2 inputs (s, a) (n2×(state+action), raw units).
    pub layer2_x: Mat<f64>,
    /// D2 targets: CoP change (n2×2, m).
    pub layer2_y: Mat<f64>,
    /// D2 per-point noise variances (n2×2, m²).
    pub layer2_noise: Mat<f64>,
    /// Observation noise variance of the next CoP (m²), from layer 1.
    pub obs_noise_var: [f64; 2],
    /// The representative states s_i (raw units).
    pub representative_states: Vec<Vec<f64>>,
    pub cost: CopCost,
}

impl HierarchicalGp {
    /// Inputs [s, a] for one state and a batch of actions.
    pub fn inputs(&self, state: &[f64], actions: &[Vec<f64>]) -> Mat<f64> {
        let sd = self.state_dim;
        Mat::from_fn(actions.len(), sd + self.action_dim, |i, j| {
            if j < sd {
                state[j]
            } else {
                actions[i][j - sd]
            }
        })
    }

    /// Predicted next CoP (mean, variance per coordinate) under layer 2.
    pub fn predict_next_cop(
        &self,
        state: &[f64],
        actions: &[Vec<f64>],
    ) -> Vec<([f64; 2], [f64; 2])> {
        if actions.is_empty() {
            return Vec::new();
        }
        let p = self
            .layer2
            .predict_all(self.inputs(state, actions).as_ref());
        (0..actions.len())
            .map(|i| {
                let mut mean = [0.0; 2];
                let mut var = [0.0; 2];
                for c in 0..2 {
                    mean[c] = state[COP_DIMS[c]] + p[c].mean[i];
                    var[c] = p[c].var[i] + self.obs_noise_var[c];
                }
                (mean, var)
            })
            .collect()
    }

    /// Expected saturating cost of the next CoP for each action (closed form), around the
    /// desired CoP of `foot`, the support foot of the predicted step.
    pub fn expected_costs(&self, state: &[f64], foot: Foot, actions: &[Vec<f64>]) -> Vec<f64> {
        let cost = self.cost.for_foot(foot);
        self.predict_next_cop(state, actions)
            .into_iter()
            .map(|(m, v)| cost.expected_diag(m, v))
            .collect()
    }

    /// Refits layer 2 (fixed hyperparameters) on D2 plus extra points.
    pub fn refit_layer2(
        &mut self,
        x: Mat<f64>,
        y: Mat<f64>,
        noise: Mat<f64>,
    ) -> Result<(), GpError> {
        self.layer2 = self
            .layer2
            .refit_exact(x.as_ref(), y.as_ref(), Some(noise.as_ref()))?;
        self.layer2_x = x;
        self.layer2_y = y;
        self.layer2_noise = noise;
        Ok(())
    }
}
