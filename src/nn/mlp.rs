//! A multilayer perceptron: dense layers with an activation each, all parameters in one
//! flat vector (so the optimiser and Polyak averaging are single loops), forward and
//! backward over whole minibatches with buffers kept between calls.

use rand::RngExt;

use super::activation::Activation;
use super::dense::DenseLayout;
use super::real::Real;
use super::NnError;

/// The shape of a network: layer widths (input first) and one activation per layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MlpSpec {
    /// `[in, hidden..., out]`; at least two entries, all positive.
    pub sizes: Vec<usize>,
    /// One per layer (`sizes.len() - 1`).
    pub activations: Vec<Activation>,
}

impl MlpSpec {
    /// `hidden` layers with `hidden_activation`, then the output layer with `output_activation`.
    pub fn new(
        input: usize,
        hidden: &[usize],
        output: usize,
        hidden_activation: Activation,
        output_activation: Activation,
    ) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(output);
        let mut activations = vec![hidden_activation; hidden.len()];
        activations.push(output_activation);
        MlpSpec { sizes, activations }
    }

    pub fn check(&self) -> Result<(), NnError> {
        if self.sizes.len() < 2 || self.sizes.contains(&0) {
            return Err(NnError::Layout(format!(
                "layer sizes {:?}: need at least input and output, all positive",
                self.sizes
            )));
        }
        if self.activations.len() != self.sizes.len() - 1 {
            return Err(NnError::Layout(format!(
                "{} activations for {} layers",
                self.activations.len(),
                self.sizes.len() - 1
            )));
        }
        Ok(())
    }

    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("checked spec")
    }
}

/// An MLP with its gradients and its minibatch buffers.
#[derive(Debug, Clone)]
pub struct Mlp<T: Real> {
    spec: MlpSpec,
    layers: Vec<DenseLayout>,
    params: Vec<T>,
    grads: Vec<T>,
    /// Rows of the last forward pass (0 before any).
    batch: usize,
    /// The last forward input (batch × in), kept for backward.
    input: Vec<T>,
    /// Each layer's activated output (batch × fan_out).
    outputs: Vec<Vec<T>>,
    /// Scratch for ∂L/∂(pre-activation) and ∂L/∂(layer input).
    delta: Vec<T>,
    delta_below: Vec<T>,
    /// ∂L/∂input of the last backward pass (batch × in).
    input_grad: Vec<T>,
}

impl<T: Real> Mlp<T> {
    /// A network with all parameters zero (to be filled by loading or initialisation).
    pub fn zeros(spec: MlpSpec) -> Result<Self, NnError> {
        spec.check()?;
        let mut layers = Vec::with_capacity(spec.sizes.len() - 1);
        let mut offset = 0;
        for w in spec.sizes.windows(2) {
            let layer = DenseLayout::new(w[0], w[1], offset);
            offset = layer.end();
            layers.push(layer);
        }
        let n_layers = layers.len();
        Ok(Mlp {
            spec,
            layers,
            params: vec![T::ZERO; offset],
            grads: vec![T::ZERO; offset],
            batch: 0,
            input: Vec::new(),
            outputs: vec![Vec::new(); n_layers],
            delta: Vec::new(),
            delta_below: Vec::new(),
            input_grad: Vec::new(),
        })
    }

    /// The DDPG paper's initialisation (Lillicrap et al. 2016, section 7): weights and
    /// biases of hidden layers uniform in ±1/√fan-in, of the output layer uniform in
    /// ±`final_range` (3·10⁻³ there), so that initial outputs are near zero.
    pub fn init_ddpg(
        spec: MlpSpec,
        final_range: f64,
        rng: &mut crate::seeding::Rng,
    ) -> Result<Self, NnError> {
        let mut net = Self::zeros(spec)?;
        let last = net.layers.len() - 1;
        for (i, layer) in net.layers.clone().iter().enumerate() {
            let range = if i == last {
                final_range
            } else {
                1.0 / (layer.fan_in as f64).sqrt()
            };
            for p in &mut net.params[layer.weight_offset..layer.end()] {
                *p = T::from_f64(rng.random_range(-range..range));
            }
        }
        Ok(net)
    }

    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    pub fn layers(&self) -> &[DenseLayout] {
        &self.layers
    }

    pub fn input_dim(&self) -> usize {
        self.spec.input_dim()
    }

    pub fn output_dim(&self) -> usize {
        self.spec.output_dim()
    }

    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    pub fn params(&self) -> &[T] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [T] {
        &mut self.params
    }

    pub fn grads(&self) -> &[T] {
        &self.grads
    }

    /// Parameters and gradients at once (for an optimiser step).
    pub fn params_and_grads_mut(&mut self) -> (&mut [T], &[T]) {
        (&mut self.params, &self.grads)
    }

    /// Forward pass over `batch` rows of `input` (batch × in, row-major); returns the output
    /// (batch × out) and keeps what backward needs. Rejects wrong sizes and non-finite input.
    pub fn forward(&mut self, input: &[T], batch: usize) -> Result<&[T], NnError> {
        let in_dim = self.input_dim();
        if batch == 0 || input.len() != batch * in_dim {
            return Err(NnError::Dimension {
                what: "network input",
                expected: batch.max(1) * in_dim,
                got: input.len(),
            });
        }
        if let Some(i) = input.iter().position(|v| !v.is_finite()) {
            return Err(NnError::NonFinite {
                what: "network input",
                index: i,
            });
        }
        self.batch = batch;
        self.input.clear();
        self.input.extend_from_slice(input);
        for l in 0..self.layers.len() {
            let layer = self.layers[l];
            let mut out = std::mem::take(&mut self.outputs[l]);
            out.resize(batch * layer.fan_out, T::ZERO);
            {
                let x = if l == 0 {
                    &self.input
                } else {
                    &self.outputs[l - 1]
                };
                layer.forward(&self.params, x, batch, &mut out);
            }
            self.spec.activations[l].apply(&mut out);
            self.outputs[l] = out;
        }
        Ok(self.outputs.last().expect("at least one layer"))
    }

    /// The output of the last forward pass.
    pub fn output(&self) -> &[T] {
        self.outputs.last().expect("at least one layer")
    }

    /// Backward pass for the last forward: `grad_output` is ∂L/∂output (batch × out). Writes
    /// the parameter gradients (overwriting) and ∂L/∂input (see [`Mlp::input_grad`]).
    pub fn backward(&mut self, grad_output: &[T]) -> Result<(), NnError> {
        if self.batch == 0 {
            return Err(NnError::Layout("backward called before forward".into()));
        }
        let batch = self.batch;
        if grad_output.len() != batch * self.output_dim() {
            return Err(NnError::Dimension {
                what: "output gradient",
                expected: batch * self.output_dim(),
                got: grad_output.len(),
            });
        }
        let mut delta = std::mem::take(&mut self.delta);
        let mut below = std::mem::take(&mut self.delta_below);
        delta.clear();
        delta.extend_from_slice(grad_output);
        for l in (0..self.layers.len()).rev() {
            let layer = self.layers[l];
            self.spec.activations[l].backprop(&self.outputs[l], &mut delta);
            let x = if l == 0 {
                &self.input
            } else {
                &self.outputs[l - 1]
            };
            below.resize(batch * layer.fan_in, T::ZERO);
            layer.backward(
                &self.params,
                x,
                &delta,
                batch,
                &mut self.grads,
                Some(&mut below),
            );
            std::mem::swap(&mut delta, &mut below);
        }
        // After the loop `delta` holds ∂L/∂input.
        self.input_grad.clear();
        self.input_grad.extend_from_slice(&delta);
        self.delta = delta;
        self.delta_below = below;
        Ok(())
    }

    /// ∂L/∂input of the last backward pass (batch × in).
    pub fn input_grad(&self) -> &[T] {
        &self.input_grad
    }

    /// Polyak averaging: θ ← τ θ_source + (1 − τ) θ.
    pub fn soft_update_from(&mut self, source: &Mlp<T>, tau: T) -> Result<(), NnError> {
        self.check_same_spec(source)?;
        let keep = T::ONE - tau;
        for (p, &s) in self.params.iter_mut().zip(&source.params) {
            *p = tau * s + keep * *p;
        }
        Ok(())
    }

    /// Copies `source`'s parameters (hard update).
    pub fn copy_params_from(&mut self, source: &Mlp<T>) -> Result<(), NnError> {
        self.check_same_spec(source)?;
        self.params.copy_from_slice(&source.params);
        Ok(())
    }

    fn check_same_spec(&self, other: &Mlp<T>) -> Result<(), NnError> {
        if self.spec != other.spec {
            return Err(NnError::Layout(format!(
                "networks differ: sizes {:?} vs {:?}",
                self.spec.sizes, other.spec.sizes
            )));
        }
        Ok(())
    }

    /// Replaces all parameters (e.g. from a file); the length must match.
    pub fn set_params(&mut self, params: &[T]) -> Result<(), NnError> {
        if params.len() != self.params.len() {
            return Err(NnError::Dimension {
                what: "parameter vector",
                expected: self.params.len(),
                got: params.len(),
            });
        }
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            return Err(NnError::NonFinite {
                what: "parameters",
                index: i,
            });
        }
        self.params.copy_from_slice(params);
        Ok(())
    }

    /// The same network in another precision (f32 ↔ f64; used by the gradient checks).
    pub fn cast<U: Real>(&self) -> Mlp<U> {
        let mut out = Mlp::<U>::zeros(self.spec.clone()).expect("valid spec");
        for (o, &p) in out.params.iter_mut().zip(&self.params) {
            *o = U::from_f64(p.to_f64());
        }
        out
    }
}

impl<T: Real> Mlp<T> {
    /// Writes the network under `prefix`: tensors `{prefix}layers.{i}.weight` (out × in,
    /// so `y = x Wᵀ + b` as in PyTorch's `nn.Linear`) and `{prefix}layers.{i}.bias` (out);
    /// metadata `{prefix}sizes` (comma-separated widths, input first) and
    /// `{prefix}activations` (comma-separated: identity, relu, tanh).
    pub fn write_into(&self, w: &mut super::io::TensorWriter, prefix: &str) {
        for (i, layer) in self.layers.iter().enumerate() {
            w.put(
                &format!("{prefix}layers.{i}.weight"),
                &[layer.fan_out, layer.fan_in],
                layer.weight(&self.params),
            );
            w.put(
                &format!("{prefix}layers.{i}.bias"),
                &[layer.fan_out],
                layer.bias(&self.params),
            );
        }
        let sizes: Vec<String> = self.spec.sizes.iter().map(|s| s.to_string()).collect();
        let acts: Vec<&str> = self.spec.activations.iter().map(|a| a.name()).collect();
        w.put_meta(&format!("{prefix}sizes"), sizes.join(","));
        w.put_meta(&format!("{prefix}activations"), acts.join(","));
    }

    /// Reads a network written by [`Mlp::write_into`], checking every shape.
    pub fn read_from(r: &super::io::TensorReader, prefix: &str) -> Result<Self, NnError> {
        let bad = |what: &str| NnError::format(r.source(), format!("metadata {prefix}{what}"));
        let sizes: Vec<usize> = r
            .meta(&format!("{prefix}sizes"))?
            .split(',')
            .map(|s| s.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("sizes is malformed"))?;
        let activations: Vec<Activation> = r
            .meta(&format!("{prefix}activations"))?
            .split(',')
            .map(|s| Activation::from_name(s.trim()))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("activations names an unknown activation"))?;
        let spec = MlpSpec { sizes, activations };
        spec.check()
            .map_err(|e| NnError::format(r.source(), e.to_string()))?;
        let mut net = Mlp::zeros(spec)?;
        for (i, layer) in net.layers.clone().iter().enumerate() {
            let w: Vec<T> = r.get(
                &format!("{prefix}layers.{i}.weight"),
                &[layer.fan_out, layer.fan_in],
            )?;
            let b: Vec<T> = r.get(&format!("{prefix}layers.{i}.bias"), &[layer.fan_out])?;
            net.params[layer.weight_offset..layer.bias_offset].copy_from_slice(&w);
            net.params[layer.bias_offset..layer.end()].copy_from_slice(&b);
        }
        Ok(net)
    }
}
