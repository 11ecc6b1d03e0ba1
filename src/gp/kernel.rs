//! The squared-exponential ARD kernel k(x, x') = σ_f² exp(-½ Σ_d (x_d - x'_d)² / ℓ_d²) and
//! its hyperparameters, held as logarithms (length scales ℓ_d, signal variance σ_f², noise
//! variance σ_n²). Kernel matrices are built from scaled inputs z = x / ℓ with one matrix
//! product: |z_i - z_j|² = |z_i|² + |z_j|² - 2 z_iᵀ z_j.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use serde::{Deserialize, Serialize};

/// Hyperparameters of one output's GP (natural logarithms; inputs and targets are in the
/// normalised units of [`super::model::GpModel`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeArd {
    /// ln ℓ_d, one per input dimension.
    pub log_lengthscales: Vec<f64>,
    /// ln σ_f².
    pub log_signal_var: f64,
    /// ln σ_n² (homoscedastic part of the noise).
    pub log_noise_var: f64,
}

impl SeArd {
    pub fn new(lengthscales: &[f64], signal_var: f64, noise_var: f64) -> SeArd {
        SeArd {
            log_lengthscales: lengthscales.iter().map(|l| l.ln()).collect(),
            log_signal_var: signal_var.ln(),
            log_noise_var: noise_var.ln(),
        }
    }

    pub fn dim(&self) -> usize {
        self.log_lengthscales.len()
    }

    pub fn lengthscales(&self) -> Vec<f64> {
        self.log_lengthscales.iter().map(|l| l.exp()).collect()
    }

    pub fn signal_var(&self) -> f64 {
        self.log_signal_var.exp()
    }

    pub fn noise_var(&self) -> f64 {
        self.log_noise_var.exp()
    }

    /// Parameter vector [ln ℓ_1..ln ℓ_D, ln σ_f², ln σ_n²] (the order of the gradient).
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.log_lengthscales.clone();
        v.push(self.log_signal_var);
        v.push(self.log_noise_var);
        v
    }

    pub fn from_vec(v: &[f64]) -> SeArd {
        let d = v.len() - 2;
        SeArd {
            log_lengthscales: v[..d].to_vec(),
            log_signal_var: v[d],
            log_noise_var: v[d + 1],
        }
    }

    pub fn is_finite(&self) -> bool {
        self.to_vec().iter().all(|v| v.is_finite())
    }

    /// Inputs divided by the length scales, column by column.
    pub fn scale(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let inv: Vec<f64> = self.log_lengthscales.iter().map(|l| (-l).exp()).collect();
        Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] * inv[j])
    }

    /// Noise-free kernel matrix K_f between the rows of `z_a` and `z_b` (scaled inputs).
    pub fn cross_scaled(&self, z_a: MatRef<'_, f64>, z_b: MatRef<'_, f64>) -> Mat<f64> {
        let mut k = Mat::<f64>::zeros(z_a.nrows(), z_b.nrows());
        matmul(
            k.as_mut(),
            Accum::Replace,
            z_a,
            z_b.transpose(),
            1.0,
            Par::Seq,
        );
        let sq_a = row_sq_norms(z_a);
        let sq_b = row_sq_norms(z_b);
        let sf2 = self.signal_var();
        for j in 0..k.ncols() {
            for i in 0..k.nrows() {
                let r2 = (sq_a[i] + sq_b[j] - 2.0 * k[(i, j)]).max(0.0);
                // libm, not std: on this machine glibc's exp runs ~30x slower right after
                // faer's AVX-512 kernels (measured: 1.4 s against 0.08 s per 1e6 calls).
                k[(i, j)] = sf2 * libm::exp(-0.5 * r2);
            }
        }
        k
    }

    /// Noise-free Gram matrix of the scaled inputs (diagonal exactly σ_f²).
    pub fn gram_scaled(&self, z: MatRef<'_, f64>) -> Mat<f64> {
        let mut k = self.cross_scaled(z, z);
        let sf2 = self.signal_var();
        for i in 0..k.nrows() {
            k[(i, i)] = sf2;
        }
        // The product is symmetric up to rounding: make it exactly so.
        for j in 0..k.ncols() {
            for i in (j + 1)..k.nrows() {
                k[(j, i)] = k[(i, j)];
            }
        }
        k
    }
}

/// |z_i|² for every row.
pub(crate) fn row_sq_norms(z: MatRef<'_, f64>) -> Vec<f64> {
    let mut sq = vec![0.0; z.nrows()];
    for j in 0..z.ncols() {
        for i in 0..z.nrows() {
            sq[i] += z[(i, j)] * z[(i, j)];
        }
    }
    sq
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_matrix_matches_the_formula() {
        let h = SeArd::new(&[0.5, 2.0], 1.7, 0.1);
        let x = Mat::from_fn(4, 2, |i, j| (i as f64) * 0.3 - (j as f64) * 0.7 + 0.1);
        let y = Mat::from_fn(3, 2, |i, j| (i as f64) * -0.2 + (j as f64) * 0.4);
        let k = h.cross_scaled(h.scale(x.as_ref()).as_ref(), h.scale(y.as_ref()).as_ref());
        for i in 0..4 {
            for j in 0..3 {
                let r2 = ((x[(i, 0)] - y[(j, 0)]) / 0.5).powi(2)
                    + ((x[(i, 1)] - y[(j, 1)]) / 2.0).powi(2);
                let want = 1.7 * (-0.5 * r2).exp();
                assert!((k[(i, j)] - want).abs() < 1e-13, "{} vs {want}", k[(i, j)]);
            }
        }
    }
}
