//! The exact GP for one output: K_y = K_f + diag(σ_n² + v_i) + jitter, where v_i is an
//! optional per-point noise variance (layer 2 of the HGP uses layer 1's predictive
//! variance there). Fitting with fixed hyperparameters factors K_y once (faer Cholesky);
//! prediction reuses the factor, in parallel batches of test points.
//!
//! The log marginal likelihood and its gradient with respect to the log hyperparameters:
//! log p(y) = -½ yᵀα - Σ ln L_ii - n/2 ln 2π, α = K_y⁻¹ y, and
//! ∂/∂θ = ½ tr((ααᵀ - K_y⁻¹) ∂K_y/∂θ). The trace needs K_y⁻¹ itself, which is formed from
//! the Cholesky factor for the gradient only (as GPML does); every solve uses the factor.

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

use super::kernel::{row_sq_norms, SeArd};
use super::linalg::{self, column};
use super::{check_finite, GpError};

/// Test points per parallel prediction batch.
const PREDICT_BATCH: usize = 256;

/// Predictive mean and latent variance (without observation noise) at a batch of points.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
}

/// A fitted exact GP (one output).
#[derive(Debug, Clone)]
pub struct ExactGp {
    pub hyper: SeArd,
    /// Training inputs, n×d (normalised units).
    pub x: Mat<f64>,
    /// Training targets (normalised units).
    pub y: Vec<f64>,
    /// Per-point noise variance added to σ_n² (empty: none).
    pub extra_noise: Vec<f64>,
    /// Jitter the factorisation needed (0 if none).
    pub jitter: f64,
    z: Mat<f64>,
    l: Mat<f64>,
    alpha: Vec<f64>,
}

/// Checks shapes and values of a training set.
pub(crate) fn check_data(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
) -> Result<(), GpError> {
    let n = x.nrows();
    if n == 0 {
        return Err(GpError::Empty);
    }
    if y.len() != n {
        return Err(GpError::Dimension {
            what: "targets".into(),
            expected: n,
            got: y.len(),
        });
    }
    for i in 0..n {
        for j in 0..x.ncols() {
            if !x[(i, j)].is_finite() {
                return Err(GpError::NonFinite {
                    what: "inputs".into(),
                    row: i,
                });
            }
        }
    }
    check_finite("targets", y, 1)?;
    if let Some(v) = extra_noise {
        if v.len() != n {
            return Err(GpError::Dimension {
                what: "per-point noise".into(),
                expected: n,
                got: v.len(),
            });
        }
        check_finite("per-point noise", v, 1)?;
        if let Some(i) = v.iter().position(|&s| s < 0.0) {
            return Err(GpError::NonFinite {
                what: "per-point noise (negative)".into(),
                row: i,
            });
        }
    }
    Ok(())
}

fn check_hyper(hyper: &SeArd, d: usize) -> Result<(), GpError> {
    if hyper.dim() != d {
        return Err(GpError::Dimension {
            what: "length scales".into(),
            expected: d,
            got: hyper.dim(),
        });
    }
    if !hyper.is_finite() {
        return Err(GpError::Hyperparameter("non-finite value".into()));
    }
    Ok(())
}

/// The diagonal added to K_f: σ_n² plus the per-point noise.
fn noise_diagonal(hyper: &SeArd, n: usize, extra_noise: Option<&[f64]>) -> Vec<f64> {
    let sn2 = hyper.noise_var();
    (0..n)
        .map(|i| sn2 + extra_noise.map_or(0.0, |v| v[i]))
        .collect()
}

/// The lower triangle of K_f and the factor of K_y.
fn factor(
    hyper: &SeArd,
    z: MatRef<'_, f64>,
    extra_noise: Option<&[f64]>,
) -> Result<(Mat<f64>, linalg::Cholesky), GpError> {
    let kf = hyper.gram_lower_scaled(z);
    let chol =
        linalg::cholesky_shifted(kf.as_ref(), &noise_diagonal(hyper, z.nrows(), extra_noise))?;
    Ok((kf, chol))
}

/// Log marginal likelihood, its gradient with respect to [`SeArd::to_vec`] (if asked), and
/// the jitter the factorisation needed.
///
/// Cost: the Cholesky factor (N³/3 flops), and for the gradient the lower triangle of
/// K_y⁻¹ (2N³/3) and one product of N² (d + 1) — every N² pass reads only the lower
/// triangle, column by column.
pub fn log_marginal_likelihood(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    hyper: &SeArd,
    with_gradient: bool,
) -> Result<(f64, Option<Vec<f64>>, f64), GpError> {
    check_data(x, y, extra_noise)?;
    check_hyper(hyper, x.ncols())?;
    let n = x.nrows();
    let d = x.ncols();
    let z = hyper.scale(x);
    let (kf, chol) = factor(hyper, z.as_ref(), extra_noise)?;
    let l = chol.l.as_ref();
    let mut alpha_col = column(y);
    linalg::solve_llt(l, alpha_col.as_mut());
    let alpha = alpha_col.col_as_slice(0);
    let fit_term: f64 = y.iter().zip(alpha).map(|(yi, ai)| yi * ai).sum();
    let log_det_half: f64 = (0..n).map(|i| l[(i, i)].ln()).sum();
    let lml = -0.5 * fit_term - log_det_half - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    if !with_gradient {
        return Ok((lml, None, chol.jitter));
    }
    // Lower triangle of Q = W ⊙ K_f with W = ααᵀ - K_y⁻¹ (both symmetric), in place over
    // the lower triangle of K_y⁻¹; tr W on the way.
    let mut q = linalg::inverse_lower_from_factor(l);
    let mut trace_w = 0.0;
    for j in 0..n {
        let a_j = alpha[j];
        let q_col = &mut q.col_as_slice_mut(j)[j..];
        trace_w += a_j * a_j - q_col[0];
        for ((q_ij, &k_ij), &a_i) in q_col
            .iter_mut()
            .zip(&kf.col_as_slice(j)[j..])
            .zip(&alpha[j..])
        {
            *q_ij = (a_i * a_j - *q_ij) * k_ij;
        }
    }
    // ∂K_f/∂ln ℓ_d = K_f ⊙ (z_id - z_jd)², so ½ Σ_ij Q_ij (z_id - z_jd)²
    // = Σ_i z_id² (Q1)_i - z_dᵀ Q z_d (Q symmetric), and ∂/∂ln σ_f² gives ½ 1ᵀQ1.
    // One product P = Q [Z 1] from the lower triangle: tril(Q) [Z 1] + strict_triu(Qᵀ) [Z 1].
    let z1 = Mat::from_fn(n, d + 1, |i, k| if k < d { z[(i, k)] } else { 1.0 });
    let mut p = Mat::<f64>::zeros(n, d + 1);
    triangular::matmul(
        p.as_mut(),
        BlockStructure::Rectangular,
        Accum::Replace,
        q.as_ref(),
        BlockStructure::TriangularLower,
        z1.as_ref(),
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    triangular::matmul(
        p.as_mut(),
        BlockStructure::Rectangular,
        Accum::Add,
        q.transpose(),
        BlockStructure::StrictTriangularUpper,
        z1.as_ref(),
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    let q_row_sums = p.col_as_slice(d);
    let mut grad = vec![0.0; d + 2];
    for dd in 0..d {
        grad[dd] = z
            .col_as_slice(dd)
            .iter()
            .zip(p.col_as_slice(dd))
            .zip(q_row_sums)
            .map(|((&z_i, &p_i), &r_i)| z_i * (z_i * r_i - p_i))
            .sum();
    }
    grad[d] = 0.5 * q_row_sums.iter().sum::<f64>();
    grad[d + 1] = 0.5 * hyper.noise_var() * trace_w;
    Ok((lml, Some(grad), chol.jitter))
}

/// The gradient of [`log_marginal_likelihood`] the straightforward way (full matrices,
/// ½ tr((ααᵀ - K_y⁻¹) ∂K_y/∂θ) per parameter): the reference the fast one is tested on.
#[cfg(test)]
fn lml_gradient_reference(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    hyper: &SeArd,
) -> Vec<f64> {
    let (n, d) = (x.nrows(), x.ncols());
    let ell = hyper.lengthscales();
    let sf2 = hyper.signal_var();
    let kf = Mat::from_fn(n, n, |i, j| {
        let r2: f64 = (0..d)
            .map(|k| ((x[(i, k)] - x[(j, k)]) / ell[k]).powi(2))
            .sum();
        sf2 * (-0.5 * r2).exp()
    });
    let mut ky = kf.clone();
    let shift = noise_diagonal(hyper, n, extra_noise);
    for i in 0..n {
        ky[(i, i)] += shift[i];
    }
    let chol = linalg::cholesky(ky.as_ref()).unwrap();
    let kinv = linalg::inverse_from_factor(chol.l.as_ref());
    let mut alpha = column(y);
    linalg::solve_llt(chol.l.as_ref(), alpha.as_mut());
    let w = Mat::from_fn(n, n, |i, j| alpha[(i, 0)] * alpha[(j, 0)] - kinv[(i, j)]);
    let half_trace = |dk: &dyn Fn(usize, usize) -> f64| {
        let mut t = 0.0;
        for i in 0..n {
            for j in 0..n {
                t += w[(i, j)] * dk(i, j);
            }
        }
        0.5 * t
    };
    let mut grad: Vec<f64> = (0..d)
        .map(|k| half_trace(&|i, j| kf[(i, j)] * ((x[(i, k)] - x[(j, k)]) / ell[k]).powi(2)))
        .collect();
    grad.push(half_trace(&|i, j| kf[(i, j)]));
    let sn2 = hyper.noise_var();
    grad.push(half_trace(&|i, j| if i == j { sn2 } else { 0.0 }));
    grad
}

impl ExactGp {
    /// Factors K_y for fixed hyperparameters.
    pub fn fit(
        x: MatRef<'_, f64>,
        y: &[f64],
        extra_noise: Option<&[f64]>,
        hyper: SeArd,
    ) -> Result<ExactGp, GpError> {
        check_data(x, y, extra_noise)?;
        check_hyper(&hyper, x.ncols())?;
        let z = hyper.scale(x);
        let (_, chol) = factor(&hyper, z.as_ref(), extra_noise)?;
        let mut alpha = column(y);
        linalg::solve_llt(chol.l.as_ref(), alpha.as_mut());
        let alpha: Vec<f64> = (0..y.len()).map(|i| alpha[(i, 0)]).collect();
        Ok(ExactGp {
            hyper,
            x: x.to_owned(),
            y: y.to_vec(),
            extra_noise: extra_noise.map(|v| v.to_vec()).unwrap_or_default(),
            jitter: chol.jitter,
            z,
            l: chol.l,
            alpha,
        })
    }

    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// Training inputs divided by the length scales (normalised units), n×d.
    pub(crate) fn scaled_inputs(&self) -> &Mat<f64> {
        &self.z
    }

    /// The lower Cholesky factor L of K_y.
    pub(crate) fn factor_l(&self) -> MatRef<'_, f64> {
        self.l.as_ref()
    }

    /// α = K_y⁻¹ y.
    pub(crate) fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// The log marginal likelihood of the training data, from the stored factor.
    pub fn log_marginal_likelihood(&self) -> f64 {
        let n = self.y.len();
        let fit_term: f64 = self.y.iter().zip(&self.alpha).map(|(y, a)| y * a).sum();
        let log_det_half: f64 = (0..n).map(|i| self.l[(i, i)].ln()).sum();
        -0.5 * fit_term - log_det_half - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln()
    }

    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Predictive mean and latent variance at the rows of `xs` (batched, parallel).
    pub fn predict(&self, xs: MatRef<'_, f64>) -> Prediction {
        Posterior::predict(self, xs)
    }

    /// Predictive mean alone at the rows of `xs`: [`Self::predict`]'s mean, without the
    /// variance's triangular solve.
    pub fn predict_mean(&self, xs: MatRef<'_, f64>) -> Vec<f64> {
        Posterior::predict_mean(self, xs)
    }
}

impl Posterior for ExactGp {
    fn kernel(&self) -> &SeArd {
        &self.hyper
    }

    /// The scaled training inputs.
    fn support(&self) -> MatRef<'_, f64> {
        self.z.as_ref()
    }

    fn mean_weights(&self) -> &[f64] {
        &self.alpha
    }

    fn latent_variance(&self, mut cross: Mat<f64>) -> Vec<f64> {
        linalg::solve_lower(self.l.as_ref(), cross.as_mut());
        let sf2 = self.hyper.signal_var();
        let mut var = row_sq_norms(cross.transpose());
        for s in var.iter_mut() {
            *s = (sf2 - *s).max(0.0);
        }
        var
    }
}

/// What both GPs predict from: a kernel, scaled support points (the training inputs, or
/// the inducing points), the mean's weights and the variance's solves. Both predictions
/// run here, batched over the test rows.
pub(crate) trait Posterior: Sync {
    fn kernel(&self) -> &SeArd;
    /// The support points, already scaled by the kernel's length scales (one per row).
    fn support(&self) -> MatRef<'_, f64>;
    /// w of mean(x) = k(x)ᵀ w.
    fn mean_weights(&self) -> &[f64];
    /// The latent variance of each test point from its cross-covariance column.
    fn latent_variance(&self, cross: Mat<f64>) -> Vec<f64>;

    /// k(Z, x) (support × test): one column per test point.
    fn cross_batch(&self, xs: MatRef<'_, f64>) -> Mat<f64> {
        let zs = self.kernel().scale(xs);
        self.kernel().cross_scaled(self.support(), zs.as_ref())
    }

    fn check_width(&self, xs: MatRef<'_, f64>) {
        assert_eq!(
            xs.ncols(),
            self.support().ncols(),
            "test inputs have the wrong width"
        );
    }

    fn predict(&self, xs: MatRef<'_, f64>) -> Prediction {
        self.check_width(xs);
        in_batches(xs, |rows| {
            let cross = self.cross_batch(rows);
            let mean = weighted_columns(&cross, self.mean_weights());
            (mean, self.latent_variance(cross))
        })
    }

    fn predict_mean(&self, xs: MatRef<'_, f64>) -> Vec<f64> {
        self.check_width(xs);
        in_batches(xs, |rows| {
            let mean = weighted_columns(&self.cross_batch(rows), self.mean_weights());
            (mean, Vec::new())
        })
        .mean
    }
}

/// `predict_batch` over the rows of `xs` in blocks of [`PREDICT_BATCH`], in parallel, the
/// blocks' (means, variances) joined in row order: the batched prediction of both GPs.
pub(crate) fn in_batches<F>(xs: MatRef<'_, f64>, predict_batch: F) -> Prediction
where
    F: Fn(MatRef<'_, f64>) -> (Vec<f64>, Vec<f64>) + Sync,
{
    let m = xs.nrows();
    let batches: Vec<(Vec<f64>, Vec<f64>)> = (0..m.div_ceil(PREDICT_BATCH))
        .into_par_iter()
        .map(|b| {
            let start = b * PREDICT_BATCH;
            predict_batch(xs.subrows(start, PREDICT_BATCH.min(m - start)))
        })
        .collect();
    let mut out = Prediction {
        mean: Vec::with_capacity(m),
        var: Vec::with_capacity(m),
    };
    for (mean, var) in batches {
        out.mean.extend(mean);
        out.var.extend(var);
    }
    out
}

/// kᵀw for every column k of `kt` (n×m): the predictive means of m test points.
pub(crate) fn weighted_columns(kt: &Mat<f64>, w: &[f64]) -> Vec<f64> {
    let m = kt.ncols();
    let mut out = Mat::<f64>::zeros(m, 1);
    matmul(
        out.as_mut(),
        Accum::Replace,
        kt.transpose(),
        column(w).as_ref(),
        1.0,
        Par::Seq,
    );
    (0..m).map(|i| out[(i, 0)]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy(n: usize, d: usize) -> (Mat<f64>, Vec<f64>) {
        let x = Mat::from_fn(n, d, |i, j| ((i * 13 + j * 7) % 17) as f64 / 8.0 - 1.0);
        let y = (0..n)
            .map(|i| (2.0 * x[(i, 0)]).sin() + 0.3 * x[(i, d - 1)] + 0.05 * ((i % 5) as f64))
            .collect();
        (x, y)
    }

    #[test]
    fn lml_gradient_matches_central_differences() {
        let (x, y) = toy(25, 3);
        let noise: Vec<f64> = (0..25).map(|i| 0.01 * (i % 3) as f64).collect();
        for extra in [None, Some(noise.as_slice())] {
            let hyper = SeArd::new(&[0.7, 1.3, 2.1], 1.4, 0.05);
            let (_, grad, _) =
                log_marginal_likelihood(x.as_ref(), &y, extra, &hyper, true).unwrap();
            let grad = grad.unwrap();
            let theta = hyper.to_vec();
            for k in 0..theta.len() {
                let h = 1e-5;
                let mut plus = theta.clone();
                plus[k] += h;
                let mut minus = theta.clone();
                minus[k] -= h;
                let f = |t: &[f64]| {
                    log_marginal_likelihood(x.as_ref(), &y, extra, &SeArd::from_vec(t), false)
                        .unwrap()
                        .0
                };
                let fd = (f(&plus) - f(&minus)) / (2.0 * h);
                let rel = (fd - grad[k]).abs() / grad[k].abs().max(1e-3);
                assert!(rel < 1e-5, "param {k}: analytic {} vs fd {fd}", grad[k]);
            }
        }
    }

    #[test]
    fn fast_gradient_equals_the_straightforward_one() {
        let (x, y) = toy(40, 4);
        let noise: Vec<f64> = (0..40).map(|i| 0.02 * (i % 4) as f64).collect();
        for extra in [None, Some(noise.as_slice())] {
            let hyper = SeArd::new(&[0.6, 1.1, 2.5, 0.9], 0.8, 0.03);
            let (_, grad, _) =
                log_marginal_likelihood(x.as_ref(), &y, extra, &hyper, true).unwrap();
            let grad = grad.unwrap();
            let want = lml_gradient_reference(x.as_ref(), &y, extra, &hyper);
            for k in 0..want.len() {
                let rel = (grad[k] - want[k]).abs() / want[k].abs().max(1e-3);
                assert!(
                    rel < 1e-9,
                    "param {k}: fast {} vs reference {}",
                    grad[k],
                    want[k]
                );
            }
        }
    }

    #[test]
    fn posterior_on_two_points_equals_closed_form() {
        // 1-D, two training points: invert the 2×2 K_y by hand.
        let (l, sf2, sn2) = (0.8_f64, 1.5_f64, 0.1_f64);
        let xs_train = [-0.4, 0.9];
        let ys = [0.7, -0.2];
        let x = Mat::from_fn(2, 1, |i, _| xs_train[i]);
        let gp = ExactGp::fit(x.as_ref(), &ys, None, SeArd::new(&[l], sf2, sn2)).unwrap();
        let k = |a: f64, b: f64| sf2 * (-0.5 * (a - b) * (a - b) / (l * l)).exp();
        let (a, b, c) = (k(-0.4, -0.4) + sn2, k(-0.4, 0.9), k(0.9, 0.9) + sn2);
        let det = a * c - b * b;
        let inv = [[c / det, -b / det], [-b / det, a / det]];
        let test = [-1.0, 0.0, 0.25, 2.0];
        let pred = gp.predict(Mat::from_fn(4, 1, |i, _| test[i]).as_ref());
        for (t, &xt) in test.iter().enumerate() {
            let ks = [k(xt, -0.4), k(xt, 0.9)];
            let mut mean = 0.0;
            let mut quad = 0.0;
            for i in 0..2 {
                for j in 0..2 {
                    mean += ks[i] * inv[i][j] * ys[j];
                    quad += ks[i] * inv[i][j] * ks[j];
                }
            }
            assert!((pred.mean[t] - mean).abs() < 1e-12, "mean at {xt}");
            assert!((pred.var[t] - (sf2 - quad)).abs() < 1e-12, "var at {xt}");
        }
        // The log marginal likelihood in closed form too.
        let quad_y: f64 = (0..2)
            .flat_map(|i| (0..2).map(move |j| (i, j)))
            .map(|(i, j)| ys[i] * inv[i][j] * ys[j])
            .sum();
        let want = -0.5 * quad_y - 0.5 * det.ln() - (2.0 * std::f64::consts::PI).ln();
        let (lml, _, _) = log_marginal_likelihood(x.as_ref(), &ys, None, &gp.hyper, false).unwrap();
        assert!((lml - want).abs() < 1e-12);
        assert!((gp.log_marginal_likelihood() - want).abs() < 1e-12);
    }

    #[test]
    fn bad_data_gives_errors_and_duplicates_are_factored() {
        let (mut x, y) = toy(10, 2);
        let h = SeArd::new(&[1.0, 1.0], 1.0, 1e-20);
        assert!(matches!(
            ExactGp::fit(x.subrows(0, 0), &[], None, h.clone()),
            Err(GpError::Empty)
        ));
        assert!(ExactGp::fit(x.as_ref(), &y[..9], None, h.clone()).is_err());
        let mut y_nan = y.clone();
        y_nan[3] = f64::NAN;
        assert!(matches!(
            ExactGp::fit(x.as_ref(), &y_nan, None, h.clone()),
            Err(GpError::NonFinite { row: 3, .. })
        ));
        // Every input the same: K_f has rank one, the tiny noise needs jitter.
        for i in 0..10 {
            x[(i, 0)] = 0.5;
            x[(i, 1)] = -0.5;
        }
        let gp = ExactGp::fit(x.as_ref(), &y, None, h).unwrap();
        assert!(gp.jitter > 0.0);
        let p = gp.predict(x.subrows(0, 1));
        assert!(p.mean[0].is_finite() && p.var[0].is_finite());
    }
}
