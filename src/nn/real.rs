//! The scalar types networks are built on: `f32` for training and inference, `f64` for the
//! finite-difference gradient checks. Matrix products go through faer (sequential, so a
//! result never depends on the thread count).

use faer::{Accum, MatMut, MatRef, Par};

/// A floating-point scalar the networks can be built on (`f32` or `f64`).
pub trait Real:
    Copy
    + Default
    + PartialEq
    + PartialOrd
    + std::fmt::Debug
    + std::fmt::Display
    + Send
    + Sync
    + 'static
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
{
    const ZERO: Self;
    const ONE: Self;
    /// The safetensors dtype weights of this type are stored as.
    const DTYPE: safetensors::Dtype;
    /// Bytes per value.
    const BYTES: usize;

    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn tanh(self) -> Self;
    fn is_finite(self) -> bool;
    fn write_le(self, out: &mut Vec<u8>);
    fn read_le(bytes: &[u8]) -> Self;

    /// `c = a · op(b)` or `c += a · op(b)`, all row-major: `a` is `m × k` (or `k × m` read
    /// transposed when `trans_a`), `op(b)` is `k × n` (`b` stored `n × k` when `trans_b`).
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        c: &mut [Self],
        a: &[Self],
        trans_a: bool,
        b: &[Self],
        trans_b: bool,
        m: usize,
        k: usize,
        n: usize,
        accumulate: bool,
    );
}

macro_rules! impl_real {
    ($t:ty, $dtype:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const DTYPE: safetensors::Dtype = $dtype;
            const BYTES: usize = std::mem::size_of::<$t>();

            #[inline]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            fn write_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn read_le(bytes: &[u8]) -> Self {
                let mut raw = [0u8; std::mem::size_of::<$t>()];
                raw.copy_from_slice(bytes);
                <$t>::from_le_bytes(raw)
            }

            fn gemm(
                c: &mut [Self],
                a: &[Self],
                trans_a: bool,
                b: &[Self],
                trans_b: bool,
                m: usize,
                k: usize,
                n: usize,
                accumulate: bool,
            ) {
                assert_eq!(c.len(), m * n, "gemm: output size");
                assert_eq!(a.len(), m * k, "gemm: left operand size");
                assert_eq!(b.len(), k * n, "gemm: right operand size");
                let lhs = if trans_a {
                    MatRef::from_row_major_slice(a, k, m).transpose()
                } else {
                    MatRef::from_row_major_slice(a, m, k)
                };
                let rhs = if trans_b {
                    MatRef::from_row_major_slice(b, n, k).transpose()
                } else {
                    MatRef::from_row_major_slice(b, k, n)
                };
                let dst = MatMut::from_row_major_slice_mut(c, m, n);
                let accum = if accumulate {
                    Accum::Add
                } else {
                    Accum::Replace
                };
                faer::linalg::matmul::matmul(dst, accum, lhs, rhs, 1.0, Par::Seq);
            }
        }
    };
}

impl_real!(f32, safetensors::Dtype::F32);
impl_real!(f64, safetensors::Dtype::F64);

#[cfg(test)]
mod tests {
    use super::*;

    /// Naive reference product for checking the transposition flags.
    fn naive(a: &[f64], ta: bool, b: &[f64], tb: bool, m: usize, k: usize, n: usize) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                for p in 0..k {
                    let av = if ta { a[p * m + i] } else { a[i * k + p] };
                    let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                    c[i * n + j] += av * bv;
                }
            }
        }
        c
    }

    #[test]
    fn gemm_matches_naive_product_for_every_transposition() {
        let (m, k, n) = (5, 3, 4);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.91).cos()).collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let expected = naive(&a, ta, &b, tb, m, k, n);
                let mut c = vec![1.0; m * n];
                f64::gemm(&mut c, &a, ta, &b, tb, m, k, n, false);
                for (x, y) in c.iter().zip(&expected) {
                    assert!((x - y).abs() < 1e-12);
                }
                f64::gemm(&mut c, &a, ta, &b, tb, m, k, n, true);
                for (x, y) in c.iter().zip(&expected) {
                    assert!((x - 2.0 * y).abs() < 1e-12);
                }
            }
        }
    }
}
