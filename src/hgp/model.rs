//! The fitted two-layer model (docs/design.md section 4):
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
//!
//! The expected cost of an action a over a horizon of H steps (`hgp.cost_horizon_steps`,
//! [`HierarchicalGp::expected_costs`]) is the mean over h = 1..H of E[c] of the CoP h steps
//! ahead, a held for all H steps. The state mean is propagated: from x_h = (s_h, a), the
//! CoP of s_{h+1} is s_h's CoP + layer 2's mean and the other state dimensions (the joint
//! angles) are s_h's + layer 1's mean. Layer 2 gives the CoP at every step, not only the
//! first: it is the model the controller refits on line, so that what it learns acts over
//! the whole horizon, and the h = 1 term is the one-step cost exactly; layer 1, fitted once
//! on all the data, is the only model of the joints. The variance of the CoP h steps
//! ahead is the sum of layer 2's latent variances at x_1..x_h (independent increments)
//! plus the observation noise once; this is no moment matching: the uncertainty of the
//! propagated state is not pushed through the model (no input-uncertainty terms, no
//! covariance between steps), only the mean is. The support foot, hence the desired CoP,
//! stays that of the first step over the horizon: H·20 ms (at most 1 s, usually much
//! less) is short against the 1 s gait step, and the state does not say when the gait
//! switches feet.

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

    /// The state dimensions other than the CoP (layer 1 propagates them over the horizon).
    pub fn non_cop_dims(&self) -> Vec<usize> {
        (0..self.state_dim)
            .filter(|d| !COP_DIMS.contains(d))
            .collect()
    }

    /// The cost's horizon H (steps, at least 1).
    pub fn horizon_steps(&self) -> usize {
        self.cost.horizon_steps.max(1)
    }

    /// Expected saturating cost of each action (closed form), around the desired CoP of
    /// `foot`, the support foot of the predicted steps: the mean over the horizon's H
    /// steps of E[c] of the predicted CoP, the action held (module doc). H = 1: the next
    /// CoP's E[c], [`Self::predict_next_cop`]. The reference path, through the generic GP
    /// prediction; [`super::batch::StateEvaluator`] computes the same, faster.
    pub fn expected_costs(&self, state: &[f64], foot: Foot, actions: &[Vec<f64>]) -> Vec<f64> {
        let m = actions.len();
        if m == 0 {
            return Vec::new();
        }
        let cost = self.cost.for_foot(foot);
        let horizon = self.horizon_steps();
        let others = self.non_cop_dims();
        // x_h = (s_h, a) per candidate, the state part updated in place.
        let mut x = self.inputs(state, actions);
        let mut latent = vec![[0.0; 2]; m];
        let mut total = vec![0.0; m];
        for h in 1..=horizon {
            let p = self.layer2.predict_all(x.as_ref());
            let joints = (h < horizon).then(|| self.layer1.predict_mean(x.as_ref(), &others));
            for i in 0..m {
                let mut mean = [0.0; 2];
                let mut var = [0.0; 2];
                for c in 0..2 {
                    mean[c] = x[(i, COP_DIMS[c])] + p[c].mean[i];
                    latent[i][c] += p[c].var[i];
                    var[c] = latent[i][c] + self.obs_noise_var[c];
                }
                total[i] += cost.expected_diag(mean, var);
                if let Some(dj) = &joints {
                    for c in 0..2 {
                        x[(i, COP_DIMS[c])] = mean[c];
                    }
                    for (k, &d) in others.iter().enumerate() {
                        x[(i, d)] += dj[k][i];
                    }
                }
            }
        }
        total.into_iter().map(|t| t / horizon as f64).collect()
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
