//! The sparse approximation for large N: M inducing inputs chosen as a random subset of the
//! training inputs (seeded), hyperparameters fitted by the exact marginal likelihood on
//! that subset (a subset-of-data fit, see [`super::model`]), then the variational (VFE,
//! Titsias 2009; same predictive as DTC) posterior that uses all N points:
//!
//! with Λ = diag(σ_n² + v_i), A = L_m⁻¹ K_mn Λ^{-1/2} (L_m L_mᵀ = K_mm), B = I + A Aᵀ = L_B L_Bᵀ,
//! mean(x) = k_mᵀ w,  w = L_m⁻ᵀ L_B⁻ᵀ L_B⁻¹ A Λ^{-1/2} y,
//! var_f(x) = σ_f² - |L_m⁻¹ k_m|² + |L_B⁻¹ L_m⁻¹ k_m|².
//!
//! Cost O(N M²) time and O(M² + M·chunk) memory: K_mn is never held whole. The sums over
//! the data run over a fixed number of groups of chunks, added in order, so the result
//! does not depend on the thread count. Accuracy against the exact GP is measured by a
//! test below and by `naohrl bench gp`.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rand::RngExt;
use rayon::prelude::*;

use super::exact::{check_data, Posterior, Prediction};
use super::kernel::{row_sq_norms, SeArd};
use super::linalg;
use super::GpError;

/// Training points per chunk of K_mn.
const CHUNK: usize = 1024;
/// Parallel groups of chunks (fixed, for determinism).
const GROUPS: usize = 8;

/// A fitted sparse GP (one output).
#[derive(Debug, Clone)]
pub struct SparseGp {
    pub hyper: SeArd,
    /// Inducing inputs, M×d (normalised units).
    pub inducing: Mat<f64>,
    /// Cholesky factor of K_mm (+ jitter).
    pub l_m: Mat<f64>,
    /// Cholesky factor of B = I + A Aᵀ.
    pub l_b: Mat<f64>,
    /// Mean weights: mean(x) = k_m(x)ᵀ w.
    pub w: Vec<f64>,
    /// Jitter K_mm needed (0 if none).
    pub jitter: f64,
    z_u: Mat<f64>,
}

/// `m` distinct indices of 0..n, drawn uniformly (partial Fisher-Yates), sorted.
pub fn random_subset(n: usize, m: usize, rng: &mut crate::seeding::Rng) -> Vec<usize> {
    let m = m.min(n);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..m {
        let j = rng.random_range(i..n);
        idx.swap(i, j);
    }
    let mut chosen = idx[..m].to_vec();
    chosen.sort_unstable();
    chosen
}

/// The rows `rows` of `x`.
pub fn select_rows(x: MatRef<'_, f64>, rows: &[usize]) -> Mat<f64> {
    Mat::from_fn(rows.len(), x.ncols(), |i, j| x[(rows[i], j)])
}

impl SparseGp {
    /// The VFE posterior for fixed hyperparameters and inducing inputs.
    pub fn fit(
        x: MatRef<'_, f64>,
        y: &[f64],
        extra_noise: Option<&[f64]>,
        hyper: SeArd,
        inducing: MatRef<'_, f64>,
    ) -> Result<SparseGp, GpError> {
        check_data(x, y, extra_noise)?;
        if inducing.nrows() == 0 {
            return Err(GpError::Empty);
        }
        if inducing.ncols() != x.ncols() || hyper.dim() != x.ncols() {
            return Err(GpError::Dimension {
                what: "inducing inputs / length scales".into(),
                expected: x.ncols(),
                got: inducing.ncols().min(hyper.dim()),
            });
        }
        if !hyper.is_finite() {
            return Err(GpError::Hyperparameter("non-finite value".into()));
        }
        let n = x.nrows();
        let m = inducing.nrows();
        let z_u = hyper.scale(inducing);
        let chol_m = linalg::cholesky(hyper.gram_scaled(z_u.as_ref()).as_ref())?;
        let l_m = chol_m.l;
        let sn2 = hyper.noise_var();
        let n_chunks = n.div_ceil(CHUNK);
        let per_group = n_chunks.div_ceil(GROUPS);
        // Each group: Σ A_c A_cᵀ and Σ A_c Λ_c^{-1/2} y_c over its chunks, in order.
        let partial: Vec<(Mat<f64>, Mat<f64>)> = (0..GROUPS)
            .into_par_iter()
            .map(|g| {
                let mut aat = Mat::<f64>::zeros(m, m);
                let mut ay = Mat::<f64>::zeros(m, 1);
                for c in (g * per_group)..((g + 1) * per_group).min(n_chunks) {
                    let start = c * CHUNK;
                    let rows = CHUNK.min(n - start);
                    let z_c = hyper.scale(x.subrows(start, rows));
                    let mut a = hyper.cross_scaled(z_u.as_ref(), z_c.as_ref());
                    linalg::solve_lower(l_m.as_ref(), a.as_mut());
                    let mut y_c = Mat::<f64>::zeros(rows, 1);
                    for i in 0..rows {
                        let lam = sn2 + extra_noise.map_or(0.0, |v| v[start + i]);
                        let s = 1.0 / lam.sqrt();
                        for r in 0..m {
                            a[(r, i)] *= s;
                        }
                        y_c[(i, 0)] = y[start + i] * s;
                    }
                    matmul(
                        aat.as_mut(),
                        Accum::Add,
                        a.as_ref(),
                        a.transpose(),
                        1.0,
                        Par::Seq,
                    );
                    matmul(
                        ay.as_mut(),
                        Accum::Add,
                        a.as_ref(),
                        y_c.as_ref(),
                        1.0,
                        Par::Seq,
                    );
                }
                (aat, ay)
            })
            .collect();
        let mut b = Mat::<f64>::identity(m, m);
        let mut ay = Mat::<f64>::zeros(m, 1);
        for (aat, part) in &partial {
            b += aat;
            ay += part;
        }
        let l_b = linalg::cholesky(b.as_ref())?.l;
        let mut wcol = ay;
        linalg::solve_lower(l_b.as_ref(), wcol.as_mut());
        linalg::solve_lower_transpose(l_b.as_ref(), wcol.as_mut());
        linalg::solve_lower_transpose(l_m.as_ref(), wcol.as_mut());
        let w = (0..m).map(|i| wcol[(i, 0)]).collect();
        Ok(SparseGp {
            hyper,
            inducing: inducing.to_owned(),
            l_m,
            l_b,
            w,
            jitter: chol_m.jitter,
            z_u,
        })
    }

    /// Rebuilds a fitted GP from its stored parts (an artifact).
    pub fn from_parts(
        hyper: SeArd,
        inducing: Mat<f64>,
        l_m: Mat<f64>,
        l_b: Mat<f64>,
        w: Vec<f64>,
    ) -> Result<SparseGp, GpError> {
        let m = inducing.nrows();
        if hyper.dim() != inducing.ncols()
            || l_m.nrows() != m
            || l_m.ncols() != m
            || l_b.nrows() != m
            || l_b.ncols() != m
            || w.len() != m
        {
            return Err(GpError::Dimension {
                what: "sparse GP parts".into(),
                expected: m,
                got: w.len(),
            });
        }
        let z_u = hyper.scale(inducing.as_ref());
        Ok(SparseGp {
            hyper,
            inducing,
            l_m,
            l_b,
            w,
            jitter: 0.0,
            z_u,
        })
    }

    /// Predictive mean and latent variance at the rows of `xs` (batched, parallel).
    pub fn predict(&self, xs: MatRef<'_, f64>) -> Prediction {
        Posterior::predict(self, xs)
    }

    /// Predictive mean alone at the rows of `xs`: [`Self::predict`]'s mean, without the
    /// variance's two triangular solves.
    pub fn predict_mean(&self, xs: MatRef<'_, f64>) -> Vec<f64> {
        Posterior::predict_mean(self, xs)
    }
}

impl Posterior for SparseGp {
    fn kernel(&self) -> &SeArd {
        &self.hyper
    }

    /// The scaled inducing points.
    fn support(&self) -> MatRef<'_, f64> {
        self.z_u.as_ref()
    }

    fn mean_weights(&self) -> &[f64] {
        &self.w
    }

    fn latent_variance(&self, cross: Mat<f64>) -> Vec<f64> {
        let rows = cross.ncols();
        let mut t = cross;
        linalg::solve_lower(self.l_m.as_ref(), t.as_mut());
        let t_sq = row_sq_norms(t.transpose());
        let mut u = t;
        linalg::solve_lower(self.l_b.as_ref(), u.as_mut());
        let u_sq = row_sq_norms(u.transpose());
        let sf2 = self.hyper.signal_var();
        (0..rows)
            .map(|i| (sf2 - t_sq[i] + u_sq[i]).max(0.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::fit::{fit_hyperparameters, FitOptions};
    use crate::seeding::rng_for;
    use rand_distr::{Distribution, StandardNormal};

    /// Tolerances of the sparse approximation against the exact GP with the same
    /// hyperparameters, on a smooth 3-d function with N = 1200 and M = 200 inducing
    /// points: RMS mean difference below 0.1% of the target standard deviation, RMS
    /// difference of the predictive standard deviations below 0.1% of it as well
    /// (measured: about 2e-7 and 1e-8 of it).
    #[test]
    fn sparse_matches_exact_gp_within_tolerance() {
        let mut rng = rng_for(5, &[2]);
        let n = 1200;
        let d = 3;
        let f = |a: f64, b: f64, c: f64| (1.3 * a).sin() + 0.4 * b * b - 0.3 * c;
        let x = Mat::from_fn(n, d, |_, _| rng.random_range(-2.0..2.0_f64));
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let e: f64 = StandardNormal.sample(&mut rng);
                f(x[(i, 0)], x[(i, 1)], x[(i, 2)]) + 0.1 * e
            })
            .collect();
        let subset = random_subset(n, 200, &mut rng);
        let xs_sub = select_rows(x.as_ref(), &subset);
        let ys_sub: Vec<f64> = subset.iter().map(|&i| y[i]).collect();
        let (sub_gp, _) =
            fit_hyperparameters(xs_sub.as_ref(), &ys_sub, None, &FitOptions::default()).unwrap();
        let hyper = sub_gp.hyper.clone();
        let exact = crate::gp::ExactGp::fit(x.as_ref(), &y, None, hyper.clone()).unwrap();
        let sparse = SparseGp::fit(x.as_ref(), &y, None, hyper.clone(), xs_sub.as_ref()).unwrap();
        let test = Mat::from_fn(300, d, |_, _| rng.random_range(-1.9..1.9_f64));
        let pe = exact.predict(test.as_ref());
        let ps = sparse.predict(test.as_ref());
        let mean_y = y.iter().sum::<f64>() / n as f64;
        let std_y = (y.iter().map(|v| (v - mean_y).powi(2)).sum::<f64>() / n as f64).sqrt();
        let rms = |a: &[f64], b: &[f64]| {
            (a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
        };
        let mean_diff = rms(&pe.mean, &ps.mean);
        let sd = |v: &[f64]| {
            v.iter()
                .map(|s| (s + hyper.noise_var()).sqrt())
                .collect::<Vec<_>>()
        };
        let sd_diff = rms(&sd(&pe.var), &sd(&ps.var));
        assert!(
            mean_diff < 1e-3 * std_y,
            "mean rms diff {mean_diff} (std y {std_y})"
        );
        assert!(sd_diff < 1e-3 * std_y, "sd rms diff {sd_diff}");
        // And it is a real approximation: worse than nothing would be the all-zero mean.
        let zero = vec![0.0; 300];
        assert!(rms(&ps.mean, &zero) > 10.0 * mean_diff);
    }
}
