//! Dense linear algebra for the GPs, all through faer and all sequential (`Par::Seq`, see
//! the module doc of [`super`]): Cholesky with jitter escalation on a non-positive pivot,
//! triangular solves, and the inverse from a Cholesky factor (used only for the trace term
//! of the log-marginal-likelihood gradient, never to solve a system).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::linalg::triangular_solve;
use faer::{Mat, MatMut, MatRef, Par};

use super::GpError;

/// Jitter added to the diagonal on a failed factorisation, relative to the mean diagonal:
/// first 1e-10, then ×10 up to this bound.
pub const MAX_RELATIVE_JITTER: f64 = 1e-3;

/// A lower Cholesky factor and the jitter (absolute, added to the diagonal) it needed.
#[derive(Debug, Clone)]
pub struct Cholesky {
    pub l: Mat<f64>,
    pub jitter: f64,
}

/// Factors the symmetric matrix `a` (its lower triangle is read). On a non-positive pivot
/// the factorisation is retried with a growing diagonal jitter; the jitter used is returned
/// so that callers can report it.
pub fn cholesky(a: MatRef<'_, f64>) -> Result<Cholesky, GpError> {
    cholesky_shifted(a, &vec![0.0; a.nrows()])
}

/// Factors `a + diag(shift)` (the lower triangle of `a` is read), with the jitter
/// escalation of [`cholesky`]. One copy of `a` per attempt, no other N² work.
pub fn cholesky_shifted(a: MatRef<'_, f64>, shift: &[f64]) -> Result<Cholesky, GpError> {
    let n = a.nrows();
    assert_eq!(shift.len(), n, "one diagonal shift per row");
    let mean_diag = (0..n).map(|i| (a[(i, i)] + shift[i]).abs()).sum::<f64>() / n.max(1) as f64;
    let scale = if mean_diag > 0.0 && mean_diag.is_finite() {
        mean_diag
    } else {
        1.0
    };
    let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let mut jitter = 0.0;
    let mut relative = 1e-10;
    let mut l = a.to_owned();
    loop {
        for i in 0..n {
            l[(i, i)] = a[(i, i)] + shift[i] + jitter;
        }
        let result = llt::factor::cholesky_in_place(
            l.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        );
        match result {
            Ok(_) => {
                for j in 1..n {
                    l.col_as_slice_mut(j)[..j].fill(0.0);
                }
                return Ok(Cholesky { l, jitter });
            }
            Err(llt::factor::LltError::NonPositivePivot { index }) => {
                if relative > MAX_RELATIVE_JITTER * 1.0001 {
                    return Err(GpError::NotPositiveDefinite {
                        jitter,
                        pivot: index,
                    });
                }
                jitter = relative * scale;
                relative *= 10.0;
                l.as_mut().copy_from(a);
            }
        }
    }
}

/// Solves L x = b in place.
pub fn solve_lower(l: MatRef<'_, f64>, rhs: MatMut<'_, f64>) {
    triangular_solve::solve_lower_triangular_in_place(l, rhs, Par::Seq);
}

/// Solves Lᵀ x = b in place.
pub fn solve_lower_transpose(l: MatRef<'_, f64>, rhs: MatMut<'_, f64>) {
    triangular_solve::solve_upper_triangular_in_place(l.transpose(), rhs, Par::Seq);
}

/// Solves (L Lᵀ) x = b in place.
pub fn solve_llt(l: MatRef<'_, f64>, mut rhs: MatMut<'_, f64>) {
    solve_lower(l, rhs.as_mut());
    solve_lower_transpose(l, rhs);
}

/// (L Lᵀ)⁻¹ as a full symmetric matrix.
pub fn inverse_from_factor(l: MatRef<'_, f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = inverse_lower_from_factor(l);
    for j in 0..n {
        for i in (j + 1)..n {
            out[(j, i)] = out[(i, j)];
        }
    }
    out
}

/// The lower triangle (with the diagonal) of (L Lᵀ)⁻¹; the strict upper triangle is zero.
/// N³ flops after the factorisation: L⁻¹, then the triangular product L⁻ᵀL⁻¹.
pub fn inverse_lower_from_factor(l: MatRef<'_, f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::<f64>::zeros(n, n);
    let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, Par::Seq));
    llt::inverse::inverse(out.as_mut(), l, Par::Seq, MemStack::new(&mut mem));
    out
}

/// A column vector as an n×1 matrix.
pub fn column(values: &[f64]) -> Mat<f64> {
    Mat::from_fn(values.len(), 1, |i, _| values[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::matmul::matmul;
    use faer::Accum;

    #[test]
    fn singular_matrix_is_factored_with_reported_jitter() {
        // Rank one: a non-positive pivot without jitter.
        let a = Mat::from_fn(3, 3, |_, _| 2.0);
        let c = cholesky(a.as_ref()).unwrap();
        assert!(c.jitter > 0.0 && c.jitter <= 2.0 * MAX_RELATIVE_JITTER);
        let mut back = Mat::<f64>::zeros(3, 3);
        matmul(
            back.as_mut(),
            Accum::Replace,
            c.l.as_ref(),
            c.l.transpose(),
            1.0,
            Par::Seq,
        );
        for i in 0..3 {
            for j in 0..3 {
                let want = 2.0 + if i == j { c.jitter } else { 0.0 };
                assert!((back[(i, j)] - want).abs() < 1e-9);
            }
        }
        let not_psd = Mat::from_fn(2, 2, |i, j| if i == j { -1.0 } else { 0.0 });
        assert!(cholesky(not_psd.as_ref()).is_err());
    }

    #[test]
    fn solves_have_small_residuals() {
        let n = 30;
        let b = Mat::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.5);
        let mut a = Mat::<f64>::zeros(n, n);
        matmul(
            a.as_mut(),
            Accum::Replace,
            b.as_ref(),
            b.transpose(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            a[(i, i)] += 1.0;
        }
        let c = cholesky(a.as_ref()).unwrap();
        assert_eq!(c.jitter, 0.0);
        let rhs = Mat::from_fn(n, 2, |i, j| (i + j) as f64);
        let mut x = rhs.clone();
        solve_llt(c.l.as_ref(), x.as_mut());
        let mut ax = Mat::<f64>::zeros(n, 2);
        matmul(
            ax.as_mut(),
            Accum::Replace,
            a.as_ref(),
            x.as_ref(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            for j in 0..2 {
                assert!((ax[(i, j)] - rhs[(i, j)]).abs() < 1e-9 * n as f64);
            }
        }
        let inv = inverse_from_factor(c.l.as_ref());
        let mut id = Mat::<f64>::zeros(n, n);
        matmul(
            id.as_mut(),
            Accum::Replace,
            a.as_ref(),
            inv.as_ref(),
            1.0,
            Par::Seq,
        );
        for i in 0..n {
            for j in 0..n {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((id[(i, j)] - want).abs() < 1e-9);
            }
        }
    }
}
