//! Batched evaluation of candidate actions for one state: the fast path of the action
//! search (the controller's decision and `fit-hgp`'s initial control inputs).
//!
//! Layer 2 is an exact SE-ARD GP on inputs [s, a], whose kernel factorises:
//! k([s,a],[s',a']) = σ_f² exp(-½ Σ_s) · exp(-½ Σ_a). For one decision the state s is fixed,
//! so the state half against every training point, σ_f² exp(-½ |z_s - z_s,i|²), is computed
//! once ([`StateEvaluator::new`]); a batch of m candidates then needs only
//!
//! - the action half: one n×m product of the training actions with the candidates (faer),
//!   turned into kernel values in place, times the state half;
//! - the mean K*ᵀα (one product) and the latent variance σ_f² - |L⁻¹K*|² per column, with
//!   one triangular solve of all m columns against the stored factor L (never an inverse).
//!
//! What it computes is what [`HierarchicalGp::expected_costs`] computes (the reference, one
//! kernel row at a time through the generic GP prediction); only the rounding differs (the
//! tests hold them to 1e-12 on the expected cost). The per-decision cost is one pass over
//! the n×d training inputs plus, per batch, an n×m×(action dim) product and the n²m/2
//! triangular solve; no allocation per candidate.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

use super::cost::SaturatingCost;
use super::model::{HierarchicalGp, COP_DIMS};
use crate::gp::kernel::{exp_of_dot_products_scaled, row_sq_norms};
use crate::gp::{linalg, ExactGp, OutputGp};
use crate::task::Foot;

/// One layer-2 output with the state half of its kernel evaluated.
struct OutputPart<'m> {
    gp: &'m ExactGp,
    /// σ_f² exp(-½ |z_s - z_s,i|²) for every training row i.
    state_factor: Vec<f64>,
    /// |z_a,i|² of the training rows' action part.
    train_sq: Vec<f64>,
    /// Per action dimension: the input normalisation (mean, std) and 1/ℓ.
    shift: Vec<f64>,
    std: Vec<f64>,
    inv_lengthscale: Vec<f64>,
    target_mean: f64,
    target_std: f64,
}

/// Evaluates the expected cost of batches of actions at one state (module doc).
pub struct StateEvaluator<'m> {
    model: &'m HierarchicalGp,
    state: Vec<f64>,
    cost: SaturatingCost,
    /// `None`: a layer-2 output is not exact (a hand-made artifact); the reference is used.
    parts: Option<Vec<OutputPart<'m>>>,
    foot: Foot,
}

impl<'m> StateEvaluator<'m> {
    /// The state half of the kernel for `state` (raw units, the model's state width), whose
    /// predicted step has support foot `foot`.
    pub fn new(model: &'m HierarchicalGp, state: &[f64], foot: Foot) -> StateEvaluator<'m> {
        let sd = model.state_dim;
        let ad = model.action_dim;
        let norm = &model.layer2.input;
        let parts: Option<Vec<OutputPart<'m>>> = COP_DIMS
            .iter()
            .enumerate()
            .map(|(c, _)| {
                let gp = match model.layer2.outputs.get(c)? {
                    OutputGp::Exact(gp) => gp,
                    OutputGp::Sparse(_) => return None,
                };
                let inv: Vec<f64> = gp.hyper.log_lengthscales.iter().map(|l| (-l).exp()).collect();
                // The test point's scaled state, computed as the reference scales it.
                let zs: Vec<f64> = (0..sd)
                    .map(|j| (state[j] - norm.mean[j]) / norm.std[j] * inv[j])
                    .collect();
                let z = gp.scaled_inputs();
                let sf2 = gp.hyper.signal_var();
                let mut r2 = vec![0.0; z.nrows()];
                for (j, &zj) in zs.iter().enumerate() {
                    for (r, &zi) in r2.iter_mut().zip(z.col_as_slice(j)) {
                        *r += (zi - zj) * (zi - zj);
                    }
                }
                let state_factor = r2
                    .iter()
                    .map(|&r| sf2 * crate::gp::kernel::exp_nonpositive(-0.5 * r))
                    .collect();
                Some(OutputPart {
                    gp,
                    state_factor,
                    train_sq: row_sq_norms(z.as_ref().subcols(sd, ad)),
                    shift: norm.mean[sd..sd + ad].to_vec(),
                    std: norm.std[sd..sd + ad].to_vec(),
                    inv_lengthscale: inv[sd..sd + ad].to_vec(),
                    target_mean: model.layer2.target.mean[c],
                    target_std: model.layer2.target.std[c],
                })
            })
            .collect();
        StateEvaluator {
            model,
            state: state.to_vec(),
            cost: model.cost.for_foot(foot),
            parts,
            foot,
        }
    }

    /// Expected costs of the actions in the rows of `actions` (m × action dim, rad).
    pub fn expected_costs(&self, actions: MatRef<'_, f64>) -> Vec<f64> {
        let m = actions.nrows();
        if m == 0 {
            return Vec::new();
        }
        let Some(parts) = &self.parts else {
            let rows: Vec<Vec<f64>> = (0..m)
                .map(|i| (0..actions.ncols()).map(|j| actions[(i, j)]).collect())
                .collect();
            return self.model.expected_costs(&self.state, self.foot, &rows);
        };
        let mut mean = [vec![0.0; m], vec![0.0; m]];
        let mut var = [vec![0.0; m], vec![0.0; m]];
        for (c, part) in parts.iter().enumerate() {
            part.predict(actions, self.model.state_dim, &mut mean[c], &mut var[c]);
        }
        (0..m)
            .map(|i| {
                let mut mu = [0.0; 2];
                let mut v = [0.0; 2];
                for c in 0..2 {
                    mu[c] = self.state[COP_DIMS[c]] + mean[c][i];
                    v[c] = var[c][i] + self.model.obs_noise_var[c];
                }
                self.cost.expected_diag(mu, v)
            })
            .collect()
    }
}

impl OutputPart<'_> {
    /// Raw-unit predictive mean and latent variance of the CoP change for every candidate.
    fn predict(&self, actions: MatRef<'_, f64>, sd: usize, mean: &mut [f64], var: &mut [f64]) {
        let (m, ad) = (actions.nrows(), actions.ncols());
        let z = self.gp.scaled_inputs();
        let n = z.nrows();
        let zc = Mat::from_fn(m, ad, |i, j| {
            (actions[(i, j)] - self.shift[j]) / self.std[j] * self.inv_lengthscale[j]
        });
        let cand_sq = row_sq_norms(zc.as_ref());
        // K*ᵀ (n×m): action dot products, then kernel values times the state half.
        let mut k = Mat::<f64>::zeros(n, m);
        matmul(
            k.as_mut(),
            Accum::Replace,
            z.as_ref().subcols(sd, ad),
            zc.transpose(),
            1.0,
            Par::Seq,
        );
        for j in 0..m {
            exp_of_dot_products_scaled(
                k.col_as_slice_mut(j),
                &self.train_sq,
                cand_sq[j],
                &self.state_factor,
            );
        }
        let mut mean_col = Mat::<f64>::zeros(m, 1);
        matmul(
            mean_col.as_mut(),
            Accum::Replace,
            k.transpose(),
            linalg::column(self.gp.alpha()).as_ref(),
            1.0,
            Par::Seq,
        );
        // One solve of all m columns: v = L⁻¹K*, var = σ_f² - |v|².
        linalg::solve_lower(self.gp.factor_l(), k.as_mut());
        let sf2 = self.gp.hyper.signal_var();
        let s2 = self.target_std * self.target_std;
        for j in 0..m {
            let q: f64 = k.col_as_slice(j).iter().map(|v| v * v).sum();
            var[j] = (sf2 - q).max(0.0) * s2;
            mean[j] = mean_col[(j, 0)] * self.target_std + self.target_mean;
        }
    }
}
