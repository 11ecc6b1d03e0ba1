//! The two networks DDPG needs, with their input conventions built in:
//!
//! - [`Actor`]: `μ(s) = action_bound · tanh-MLP((s − obs_mean) / obs_std)`, hidden layers
//!   ReLU. This is the policy `pretrain` writes, `train` fine-tunes and `rollout` runs.
//! - [`Critic`]: `Q(s, a) = MLP([(s − obs_mean) / obs_std, a / action_bound])`, hidden ReLU,
//!   identity output; state and scaled action enter together at the input layer (as in
//!   TD3 and Stable-Baselines3; the DDPG paper enters the action at the second layer).
//!
//! Actor file (`*.safetensors`, all tensors f32, read with
//! `safetensors.torch.load_file`): `layers.{i}.weight` (out × in), `layers.{i}.bias`,
//! `obs_mean` and `obs_std` (observation dim); metadata `format` = `naohrl-actor-v1`,
//! `sizes`, `activations`, `action_bound`, and, when known, `state_names`, `action_names`
//! (comma-separated) and `normalisation` (where the statistics came from).

use std::path::Path;

use super::activation::Activation;
use super::io::{TensorReader, TensorWriter};
use super::mlp::{Mlp, MlpSpec};
use super::real::Real;
use super::NnError;

/// The `format` metadata of an actor file.
pub const ACTOR_FORMAT: &str = "naohrl-actor-v1";
/// The DDPG paper's range for the output layer's initial weights.
pub const FINAL_LAYER_INIT: f64 = 3e-3;
/// Standard deviations below this are replaced by 1 (a constant input carries no
/// information; dividing by ~0 would blow it up).
pub const MIN_STD: f64 = 1e-6;

/// Per-component affine input normalisation `(x − mean) / std`.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer<T: Real> {
    pub mean: Vec<T>,
    pub std: Vec<T>,
}

impl<T: Real> Normalizer<T> {
    /// Mean 0, std 1.
    pub fn identity(dim: usize) -> Self {
        Normalizer {
            mean: vec![T::ZERO; dim],
            std: vec![T::ONE; dim],
        }
    }

    /// From given statistics; std below [`MIN_STD`] becomes 1.
    pub fn new(mean: &[f64], std: &[f64]) -> Result<Self, NnError> {
        if mean.len() != std.len() || mean.is_empty() {
            return Err(NnError::Dimension {
                what: "normalisation std",
                expected: mean.len(),
                got: std.len(),
            });
        }
        if let Some(i) = mean.iter().chain(std).position(|v| !v.is_finite()) {
            return Err(NnError::NonFinite {
                what: "normalisation statistics",
                index: i % mean.len(),
            });
        }
        Ok(Normalizer {
            mean: mean.iter().map(|&m| T::from_f64(m)).collect(),
            std: std
                .iter()
                .map(|&s| T::from_f64(if s.abs() < MIN_STD { 1.0 } else { s.abs() }))
                .collect(),
        })
    }

    /// Mean and (population) std of the rows of `data` (rows × dim, row-major).
    pub fn fit(data: &[f64], dim: usize) -> Result<Self, NnError> {
        if dim == 0 || data.is_empty() || data.len() % dim != 0 {
            return Err(NnError::Dimension {
                what: "normalisation data",
                expected: dim,
                got: data.len(),
            });
        }
        let n = (data.len() / dim) as f64;
        let mut mean = vec![0.0; dim];
        for row in data.chunks_exact(dim) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += x / n;
            }
        }
        let mut var = vec![0.0; dim];
        for row in data.chunks_exact(dim) {
            for ((v, &x), &m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (x - m) * (x - m) / n;
            }
        }
        let std: Vec<f64> = var.iter().map(|v| v.sqrt()).collect();
        Self::new(&mean, &std)
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Normalises `rows` (rows × dim) into `out` (rows × `out_stride`, first `dim` columns).
    fn apply_into(&self, rows: &[T], out: &mut [T], out_stride: usize) {
        let d = self.dim();
        for (row, dst) in rows.chunks_exact(d).zip(out.chunks_exact_mut(out_stride)) {
            for j in 0..d {
                dst[j] = (row[j] - self.mean[j]) / self.std[j];
            }
        }
    }

    fn write_into(&self, w: &mut TensorWriter, prefix: &str) {
        w.put(&format!("{prefix}obs_mean"), &[self.dim()], &self.mean);
        w.put(&format!("{prefix}obs_std"), &[self.dim()], &self.std);
    }

    fn read_from(r: &TensorReader, prefix: &str, dim: usize) -> Result<Self, NnError> {
        let mean = r.get(&format!("{prefix}obs_mean"), &[dim])?;
        let std: Vec<T> = r.get(&format!("{prefix}obs_std"), &[dim])?;
        if std.iter().any(|&s| s <= T::ZERO) {
            return Err(NnError::format(
                r.source(),
                "obs_std has a non-positive entry",
            ));
        }
        Ok(Normalizer { mean, std })
    }
}

fn check_bound(bound: f64) -> Result<(), NnError> {
    if bound > 0.0 && bound.is_finite() {
        Ok(())
    } else {
        Err(NnError::Layout(format!(
            "action bound {bound} must be positive"
        )))
    }
}

/// The deterministic policy μ(s).
#[derive(Debug, Clone)]
pub struct Actor<T: Real> {
    pub net: Mlp<T>,
    pub norm: Normalizer<T>,
    action_bound: T,
    normalised: Vec<T>,
    action: Vec<T>,
    scratch: Vec<T>,
}

impl<T: Real> Actor<T> {
    /// A fresh actor with the DDPG paper's initialisation.
    pub fn new(
        norm: Normalizer<T>,
        hidden: &[usize],
        action_dim: usize,
        action_bound: f64,
        rng: &mut crate::seeding::Rng,
    ) -> Result<Self, NnError> {
        check_bound(action_bound)?;
        let spec = MlpSpec::new(
            norm.dim(),
            hidden,
            action_dim,
            Activation::Relu,
            Activation::Tanh,
        );
        let net = Mlp::init_ddpg(spec, FINAL_LAYER_INIT, rng)?;
        Self::from_parts(net, norm, action_bound)
    }

    /// Wraps an existing network (its output activation should be tanh).
    pub fn from_parts(
        net: Mlp<T>,
        norm: Normalizer<T>,
        action_bound: f64,
    ) -> Result<Self, NnError> {
        check_bound(action_bound)?;
        if net.input_dim() != norm.dim() {
            return Err(NnError::Dimension {
                what: "actor input (normalisation dim)",
                expected: norm.dim(),
                got: net.input_dim(),
            });
        }
        Ok(Actor {
            net,
            norm,
            action_bound: T::from_f64(action_bound),
            normalised: Vec::new(),
            action: Vec::new(),
            scratch: Vec::new(),
        })
    }

    pub fn obs_dim(&self) -> usize {
        self.norm.dim()
    }

    pub fn action_dim(&self) -> usize {
        self.net.output_dim()
    }

    pub fn action_bound(&self) -> f64 {
        self.action_bound.to_f64()
    }

    /// Actions for `batch` observations (batch × obs_dim); kept for [`Actor::backward`].
    pub fn forward(&mut self, obs: &[T], batch: usize) -> Result<&[T], NnError> {
        if batch == 0 || obs.len() != batch * self.obs_dim() {
            return Err(NnError::Dimension {
                what: "actor observations",
                expected: batch.max(1) * self.obs_dim(),
                got: obs.len(),
            });
        }
        let od = self.obs_dim();
        self.normalised.resize(obs.len(), T::ZERO);
        self.norm.apply_into(obs, &mut self.normalised, od);
        let out = self.net.forward(&self.normalised, batch)?;
        self.action.clear();
        self.action
            .extend(out.iter().map(|&y| y * self.action_bound));
        Ok(&self.action)
    }

    /// Backward from ∂L/∂action (batch × action_dim): parameter gradients in `self.net`.
    pub fn backward(&mut self, grad_action: &[T]) -> Result<(), NnError> {
        self.scratch.clear();
        self.scratch
            .extend(grad_action.iter().map(|&g| g * self.action_bound));
        self.net.backward(&self.scratch)
    }

    /// ∂L/∂observation of the last backward (batch × obs_dim).
    pub fn obs_grad(&self) -> Vec<T> {
        let d = self.obs_dim();
        self.net
            .input_grad()
            .chunks_exact(d)
            .flat_map(|row| row.iter().zip(&self.norm.std).map(|(&g, &s)| g / s))
            .collect()
    }

    /// Polyak averaging of the network (the normalisation is fixed).
    pub fn soft_update_from(&mut self, source: &Actor<T>, tau: T) -> Result<(), NnError> {
        self.net.soft_update_from(&source.net, tau)
    }

    /// Checks that this policy fits an environment.
    pub fn check_dims(
        &self,
        obs_dim: usize,
        action_dim: usize,
        action_bound: f64,
    ) -> Result<(), NnError> {
        if self.obs_dim() != obs_dim {
            return Err(NnError::Dimension {
                what: "policy observation",
                expected: obs_dim,
                got: self.obs_dim(),
            });
        }
        if self.action_dim() != action_dim {
            return Err(NnError::Dimension {
                what: "policy action",
                expected: action_dim,
                got: self.action_dim(),
            });
        }
        // A policy may be bounded tighter than the environment (ddpg.action_bound_rad).
        let b = self.action_bound();
        if b > action_bound * (1.0 + 1e-6) {
            return Err(NnError::Layout(format!(
                "policy action bound {b} exceeds the environment's {action_bound}"
            )));
        }
        Ok(())
    }

    pub fn write_into(&self, w: &mut TensorWriter, prefix: &str) {
        self.net.write_into(w, prefix);
        self.norm.write_into(w, prefix);
        w.put_meta(
            &format!("{prefix}action_bound"),
            self.action_bound.to_f64().to_string(),
        );
    }

    pub fn read_from(r: &TensorReader, prefix: &str) -> Result<Self, NnError> {
        let net = Mlp::read_from(r, prefix)?;
        let norm = Normalizer::read_from(r, prefix, net.input_dim())?;
        let bound: f64 = r.meta_parse(&format!("{prefix}action_bound"))?;
        Self::from_parts(net, norm, bound).map_err(|e| NnError::format(r.source(), e.to_string()))
    }
}

impl Actor<f32> {
    /// The action for one observation (f64 in and out, as environments use).
    pub fn act(&mut self, obs: &[f64]) -> Result<Vec<f64>, NnError> {
        let x: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        Ok(self.forward(&x, 1)?.iter().map(|&a| a as f64).collect())
    }

    /// The actor file (see the module doc); `extra` metadata is added as given.
    pub fn to_bytes(&self, extra: &[(&str, String)]) -> Result<Vec<u8>, NnError> {
        let mut w = TensorWriter::new();
        self.write_into(&mut w, "");
        w.put_meta("format", ACTOR_FORMAT);
        for (k, v) in extra {
            w.put_meta(k, v.clone());
        }
        w.to_bytes()
    }

    /// Writes the actor file atomically.
    pub fn save(&self, path: &Path, extra: &[(&str, String)]) -> Result<(), NnError> {
        let bytes = self.to_bytes(extra)?;
        crate::artifact::write_bytes_atomic(path, &bytes)?;
        Ok(())
    }

    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self, NnError> {
        let r = TensorReader::parse(bytes, source)?;
        match r.meta_opt("format") {
            Some(ACTOR_FORMAT) => {}
            other => {
                return Err(NnError::format(
                    source,
                    format!("format is {other:?}, expected {ACTOR_FORMAT:?} (not an actor file)"),
                ))
            }
        }
        Self::read_from(&r, "")
    }

    /// Reads an actor file once, unchecked, with the metadata value under each of `keys`
    /// (in order; `None` where absent).
    pub fn load_with_meta(
        path: &Path,
        keys: &[&str],
    ) -> Result<(Self, Vec<Option<String>>), NnError> {
        let bytes = crate::artifact::read_bytes(path)?;
        let source = path.display().to_string();
        let reader = TensorReader::parse(&bytes, &source)?;
        let meta = keys
            .iter()
            .map(|k| reader.meta_opt(k).map(str::to_string))
            .collect();
        Ok((Self::from_bytes(&bytes, &source)?, meta))
    }

    /// The same policy taking `extra_mean.len()` more inputs after its own, normalised
    /// with `extra_mean` and `extra_std`: the first layer's weights for them are zero, so
    /// its actions are unchanged until training gives them weight.
    pub fn with_extra_inputs(
        &self,
        extra_mean: &[f64],
        extra_std: &[f64],
    ) -> Result<Self, NnError> {
        if extra_mean.len() != extra_std.len() {
            return Err(NnError::Dimension {
                what: "extra input std",
                expected: extra_mean.len(),
                got: extra_std.len(),
            });
        }
        let old_in = self.obs_dim();
        let extra = extra_mean.len();
        let mut spec = self.net.spec().clone();
        spec.sizes[0] = old_in + extra;
        let mut net = Mlp::zeros(spec)?;
        let mut params = net.params().to_vec();
        let (old_layers, new_layers) = (self.net.layers(), net.layers());
        let old_params = self.net.params();
        for (k, (o, n)) in old_layers.iter().zip(new_layers).enumerate() {
            if k == 0 {
                for r in 0..o.fan_out {
                    let src = &old_params[o.weight_offset + r * o.fan_in..][..o.fan_in];
                    params[n.weight_offset + r * n.fan_in..][..o.fan_in].copy_from_slice(src);
                }
                params[n.bias_offset..n.end()].copy_from_slice(&old_params[o.bias_offset..o.end()]);
            } else {
                params[n.weight_offset..n.end()]
                    .copy_from_slice(&old_params[o.weight_offset..o.end()]);
            }
        }
        net.set_params(&params)?;
        let extra_norm = Normalizer::<f32>::new(extra_mean, extra_std)?;
        let mut norm = self.norm.clone();
        norm.mean.extend(extra_norm.mean);
        norm.std.extend(extra_norm.std);
        Self::from_parts(net, norm, self.action_bound())
    }

    /// The same actor with its output layer replaced so that it outputs `action` in every
    /// state (the layer's weights 0, its biases atanh(a / bound)); the hidden layers stay,
    /// so that learning from it starts where the fitted features are. Every |a| must lie
    /// below the bound (tanh never reaches it).
    pub fn with_constant_output(&self, action: &[f64]) -> Result<Self, NnError> {
        let layers = self.net.layers();
        let last = layers.last().expect("an MLP has an output layer");
        if action.len() != last.fan_out {
            return Err(NnError::Dimension {
                what: "constant action",
                expected: last.fan_out,
                got: action.len(),
            });
        }
        let bound = self.action_bound();
        // The bound is stored as f32: compare below it with room for its rounding.
        if let Some(index) = action
            .iter()
            .position(|a| !(a.is_finite() && a.abs() < bound * (1.0 - 1e-6)))
        {
            return Err(NnError::Layout(format!(
                "constant action entry {index} is {}: it must lie strictly inside ±{bound}",
                action[index]
            )));
        }
        let mut net = self.net.clone();
        let (weights, biases) = (
            last.weight_offset..last.bias_offset,
            last.bias_offset..last.end(),
        );
        let params = net.params_mut();
        params[weights].iter_mut().for_each(|w| *w = 0.0);
        for (b, a) in params[biases].iter_mut().zip(action) {
            *b = (a / bound).atanh() as f32;
        }
        Self::from_parts(net, self.norm.clone(), bound)
    }

    /// Loads an actor file and checks it against the environment's dimensions and bound.
    pub fn load(
        path: &Path,
        obs_dim: usize,
        action_dim: usize,
        action_bound: f64,
    ) -> Result<Self, NnError> {
        let bytes = crate::artifact::read_bytes(path)?;
        let actor = Self::from_bytes(&bytes, &path.display().to_string())?;
        actor
            .check_dims(obs_dim, action_dim, action_bound)
            .map_err(|e| NnError::format(&path.display().to_string(), e.to_string()))?;
        Ok(actor)
    }
}

/// The action-value function Q(s, a).
#[derive(Debug, Clone)]
pub struct Critic<T: Real> {
    pub net: Mlp<T>,
    pub norm: Normalizer<T>,
    action_dim: usize,
    action_bound: T,
    input: Vec<T>,
    action_grad: Vec<T>,
}

impl<T: Real> Critic<T> {
    pub fn new(
        norm: Normalizer<T>,
        hidden: &[usize],
        action_dim: usize,
        action_bound: f64,
        rng: &mut crate::seeding::Rng,
    ) -> Result<Self, NnError> {
        check_bound(action_bound)?;
        let spec = MlpSpec::new(
            norm.dim() + action_dim,
            hidden,
            1,
            Activation::Relu,
            Activation::Identity,
        );
        let net = Mlp::init_ddpg(spec, FINAL_LAYER_INIT, rng)?;
        Self::from_parts(net, norm, action_dim, action_bound)
    }

    pub fn from_parts(
        net: Mlp<T>,
        norm: Normalizer<T>,
        action_dim: usize,
        action_bound: f64,
    ) -> Result<Self, NnError> {
        check_bound(action_bound)?;
        if net.input_dim() != norm.dim() + action_dim || net.output_dim() != 1 {
            return Err(NnError::Layout(format!(
                "critic network {:?} does not take {} observations + {action_dim} actions to 1 value",
                net.spec().sizes,
                norm.dim()
            )));
        }
        Ok(Critic {
            net,
            norm,
            action_dim,
            action_bound: T::from_f64(action_bound),
            input: Vec::new(),
            action_grad: Vec::new(),
        })
    }

    pub fn obs_dim(&self) -> usize {
        self.norm.dim()
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Q for `batch` (observation, action) pairs; returns batch values.
    pub fn forward(&mut self, obs: &[T], action: &[T], batch: usize) -> Result<&[T], NnError> {
        let (od, ad) = (self.obs_dim(), self.action_dim);
        if batch == 0 || obs.len() != batch * od {
            return Err(NnError::Dimension {
                what: "critic observations",
                expected: batch.max(1) * od,
                got: obs.len(),
            });
        }
        if action.len() != batch * ad {
            return Err(NnError::Dimension {
                what: "critic actions",
                expected: batch * ad,
                got: action.len(),
            });
        }
        let width = od + ad;
        self.input.resize(batch * width, T::ZERO);
        self.norm.apply_into(obs, &mut self.input, width);
        for (a, dst) in action
            .chunks_exact(ad)
            .zip(self.input.chunks_exact_mut(width))
        {
            for j in 0..ad {
                dst[od + j] = a[j] / self.action_bound;
            }
        }
        self.net.forward(&self.input, batch)
    }

    /// Backward from ∂L/∂Q (batch); afterwards [`Critic::action_grad`] holds ∂L/∂a.
    pub fn backward(&mut self, grad_q: &[T]) -> Result<(), NnError> {
        self.net.backward(grad_q)?;
        let (od, ad) = (self.obs_dim(), self.action_dim);
        self.action_grad.clear();
        for row in self.net.input_grad().chunks_exact(od + ad) {
            self.action_grad
                .extend(row[od..].iter().map(|&g| g / self.action_bound));
        }
        Ok(())
    }

    /// ∂L/∂action of the last backward (batch × action_dim).
    pub fn action_grad(&self) -> &[T] {
        &self.action_grad
    }

    pub fn soft_update_from(&mut self, source: &Critic<T>, tau: T) -> Result<(), NnError> {
        self.net.soft_update_from(&source.net, tau)
    }

    pub fn write_into(&self, w: &mut TensorWriter, prefix: &str) {
        self.net.write_into(w, prefix);
        self.norm.write_into(w, prefix);
        w.put_meta(
            &format!("{prefix}action_bound"),
            self.action_bound.to_f64().to_string(),
        );
    }

    pub fn read_from(r: &TensorReader, prefix: &str, obs_dim: usize) -> Result<Self, NnError> {
        let net = Mlp::read_from(r, prefix)?;
        let norm = Normalizer::read_from(r, prefix, obs_dim)?;
        let bound: f64 = r.meta_parse(&format!("{prefix}action_bound"))?;
        let action_dim = net.input_dim().saturating_sub(obs_dim);
        Self::from_parts(net, norm, action_dim, bound)
            .map_err(|e| NnError::format(r.source(), e.to_string()))
    }
}
