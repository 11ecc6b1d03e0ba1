//! The squared-exponential ARD kernel k(x, x') = σ_f² exp(-½ Σ_d (x_d - x'_d)² / ℓ_d²) and
//! its hyperparameters, held as logarithms (length scales ℓ_d, signal variance σ_f², noise
//! variance σ_n²). Kernel matrices are built from scaled inputs z = x / ℓ with one matrix
//! product: |z_i - z_j|² = |z_i|² + |z_j|² - 2 z_iᵀ z_j.

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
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
            exp_of_dot_products(k.col_as_slice_mut(j), &sq_a, sq_b[j], sf2);
        }
        k
    }

    /// Lower triangle of the noise-free Gram matrix of the scaled inputs (diagonal exactly
    /// σ_f²); the strict upper triangle is zero. Half the work of [`Self::gram_scaled`]:
    /// the likelihood and its gradient read only this triangle.
    pub fn gram_lower_scaled(&self, z: MatRef<'_, f64>) -> Mat<f64> {
        let n = z.nrows();
        let mut k = Mat::<f64>::zeros(n, n);
        triangular::matmul(
            k.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            z,
            BlockStructure::Rectangular,
            z.transpose(),
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        let sq = row_sq_norms(z);
        let sf2 = self.signal_var();
        for j in 0..n {
            let col = &mut k.col_as_slice_mut(j)[j..];
            exp_of_dot_products(col, &sq[j..], sq[j], sf2);
            col[0] = sf2;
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

/// Turns dot products z_iᵀz_j (one column of a product, rows i) into kernel values
/// σ_f² exp(-½ |z_i - z_j|²), in place, from |z_i|² (`sq_rows`) and |z_j|². Runs in
/// pulp's AVX2 dispatch (when the CPU has it), where the loop with [`exp_nonpositive`]
/// vectorises: ~3 ns a value against ~14 ns with `libm::exp` (and glibc's exp was measured
/// ~30x slower still right after faer's AVX-512 kernels).
fn exp_of_dot_products(col: &mut [f64], sq_rows: &[f64], sq_col: f64, sf2: f64) {
    struct Op<'a> {
        col: &'a mut [f64],
        sq_rows: &'a [f64],
        sq_col: f64,
        sf2: f64,
    }
    impl pulp::WithSimd for Op<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            for (k, &sq_i) in self.col.iter_mut().zip(self.sq_rows) {
                let r2 = (sq_i + self.sq_col - 2.0 * *k).max(0.0);
                *k = self.sf2 * exp_nonpositive(-0.5 * r2);
            }
        }
    }
    pulp::Arch::new().dispatch(Op {
        col,
        sq_rows,
        sq_col,
        sf2,
    });
}

/// As [`exp_of_dot_products`] with a factor per row instead of σ_f²: the action half of a
/// factorised SE-ARD cross-covariance, `col[i] = row_factor[i] · exp(-½ |z_i - z_j|²)`,
/// where `row_factor` holds σ_f² times the state half (see `hgp::batch`).
pub(crate) fn exp_of_dot_products_scaled(
    col: &mut [f64],
    sq_rows: &[f64],
    sq_col: f64,
    row_factor: &[f64],
) {
    struct Op<'a> {
        col: &'a mut [f64],
        sq_rows: &'a [f64],
        sq_col: f64,
        row_factor: &'a [f64],
    }
    impl pulp::WithSimd for Op<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) {
            for ((k, &sq_i), &f_i) in self.col.iter_mut().zip(self.sq_rows).zip(self.row_factor) {
                let r2 = (sq_i + self.sq_col - 2.0 * *k).max(0.0);
                *k = f_i * exp_nonpositive(-0.5 * r2);
            }
        }
    }
    pulp::Arch::new().dispatch(Op {
        col,
        sq_rows,
        sq_col,
        row_factor,
    });
}

/// exp(x) for x ≤ 0, branch-free so that loops over it vectorise: x = k ln 2 + r with
/// |r| ≤ ½ ln 2, exp(r) by its Taylor series to degree 13 (truncation < 1e-17), times 2^k
/// built in the exponent bits. Relative error within a few ulp; exactly 1 at 0; 0 below
/// -708 (where 2^k would leave the normal range).
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f64) -> f64 {
    // 1.5·2^52: adding it rounds to an integer, which then sits in the low mantissa bits.
    const SHIFTER: f64 = 6755399441055744.0;
    // ln 2 split so that k·LN2_HI is exact for |k| < 2^20 (fdlibm's constants).
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const INV_FACT: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362880.0,
        1.0 / 3628800.0,
        1.0 / 39916800.0,
        1.0 / 479001600.0,
        1.0 / 6227020800.0,
    ];
    let underflow = x < -708.0;
    let x = if underflow { -708.0 } else { x };
    let t = x * std::f64::consts::LOG2_E + SHIFTER;
    let k = t - SHIFTER;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = INV_FACT[13];
    for c in INV_FACT[..13].iter().rev() {
        p = p * r + c;
    }
    // t's bits minus the shifter's are k (two's complement); 2^k has exponent k + 1023.
    let k_bits = t.to_bits().wrapping_sub(SHIFTER.to_bits());
    let two_k = f64::from_bits(k_bits.wrapping_add(1023) << 52);
    if underflow {
        0.0
    } else {
        p * two_k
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
    fn branch_free_exp_matches_std() {
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let x = -708.0 * (i as f64 / 200_000.0).powi(2);
            let want = x.exp();
            worst = worst.max((exp_nonpositive(x) - want).abs() / want);
        }
        assert!(worst < 4.0 * f64::EPSILON, "relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-0.0), 1.0);
        assert_eq!(exp_nonpositive(-709.0), 0.0);
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    }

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
        // The lower-triangle Gram matrix equals the full one there, zero above.
        let z = h.scale(x.as_ref());
        let full = h.gram_scaled(z.as_ref());
        let lower = h.gram_lower_scaled(z.as_ref());
        for i in 0..4 {
            for j in 0..4 {
                let want = if i >= j { full[(i, j)] } else { 0.0 };
                assert!((lower[(i, j)] - want).abs() < 1e-14);
            }
        }
    }
}
