//! One fully connected layer over a whole minibatch, as matrix products on row-major
//! buffers: `Y = X Wᵀ + b` with `X` (batch × in), `W` (out × in, PyTorch's layout), `b` (out).

use super::real::Real;

/// Where one layer's parameters sit in its network's flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DenseLayout {
    pub fan_in: usize,
    pub fan_out: usize,
    /// Offset of `W` (fan_out × fan_in, row-major).
    pub weight_offset: usize,
    /// Offset of `b` (fan_out), right after `W`.
    pub bias_offset: usize,
}

impl DenseLayout {
    pub fn new(fan_in: usize, fan_out: usize, offset: usize) -> Self {
        DenseLayout {
            fan_in,
            fan_out,
            weight_offset: offset,
            bias_offset: offset + fan_in * fan_out,
        }
    }

    /// Number of parameters (weights and biases).
    pub fn len(&self) -> usize {
        self.fan_out * (self.fan_in + 1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// One past the layer's last parameter.
    pub fn end(&self) -> usize {
        self.bias_offset + self.fan_out
    }

    pub fn weight<'a, T>(&self, params: &'a [T]) -> &'a [T] {
        &params[self.weight_offset..self.bias_offset]
    }

    pub fn bias<'a, T>(&self, params: &'a [T]) -> &'a [T] {
        &params[self.bias_offset..self.end()]
    }

    /// `output = input Wᵀ + b` (pre-activation), `batch` rows.
    pub fn forward<T: Real>(&self, params: &[T], input: &[T], batch: usize, output: &mut [T]) {
        T::gemm(
            output,
            input,
            false,
            self.weight(params),
            true,
            batch,
            self.fan_in,
            self.fan_out,
            false,
        );
        let bias = self.bias(params);
        for row in output.chunks_exact_mut(self.fan_out) {
            for (y, &b) in row.iter_mut().zip(bias) {
                *y += b;
            }
        }
    }

    /// Given `grad_output` = ∂L/∂(pre-activation), writes ∂L/∂W and ∂L/∂b into this layer's
    /// slots of `grads` (overwriting) and, if asked, ∂L/∂input into `grad_input`.
    pub fn backward<T: Real>(
        &self,
        params: &[T],
        input: &[T],
        grad_output: &[T],
        batch: usize,
        grads: &mut [T],
        grad_input: Option<&mut [T]>,
    ) {
        // ∂L/∂W = (∂L/∂Y)ᵀ X : (out × batch)(batch × in)
        T::gemm(
            &mut grads[self.weight_offset..self.bias_offset],
            grad_output,
            true,
            input,
            false,
            self.fan_out,
            batch,
            self.fan_in,
            false,
        );
        let grad_bias = &mut grads[self.bias_offset..self.end()];
        grad_bias.iter_mut().for_each(|g| *g = T::ZERO);
        for row in grad_output.chunks_exact(self.fan_out) {
            for (g, &d) in grad_bias.iter_mut().zip(row) {
                *g += d;
            }
        }
        if let Some(grad_input) = grad_input {
            // ∂L/∂X = (∂L/∂Y) W : (batch × out)(out × in)
            T::gemm(
                grad_input,
                grad_output,
                false,
                self.weight(params),
                false,
                batch,
                self.fan_out,
                self.fan_in,
                false,
            );
        }
    }
}
