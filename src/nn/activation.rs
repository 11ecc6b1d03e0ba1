//! Element-wise activations, applied in place; their derivatives are taken from the
//! activated output (all three allow it), so backward needs no pre-activation copy.

use serde::{Deserialize, Serialize};

use super::real::Real;

/// The activation after a dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Identity,
    Relu,
    Tanh,
}

impl Activation {
    /// The name written into weight files (`identity`, `relu`, `tanh`).
    pub fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
        }
    }

    pub fn from_name(name: &str) -> Option<Activation> {
        match name {
            "identity" => Some(Activation::Identity),
            "relu" => Some(Activation::Relu),
            "tanh" => Some(Activation::Tanh),
            _ => None,
        }
    }

    /// Replaces pre-activations `z` by `f(z)`.
    pub fn apply<T: Real>(self, values: &mut [T]) {
        match self {
            Activation::Identity => {}
            // Written as a select (no branch, no conditional store) so it vectorises.
            Activation::Relu => values.iter_mut().for_each(|v| {
                *v = if *v < T::ZERO { T::ZERO } else { *v };
            }),
            Activation::Tanh => values.iter_mut().for_each(|v| *v = v.tanh()),
        }
    }

    /// Multiplies `grad` (∂L/∂y) by f'(z), with f'(z) written in terms of `y = f(z)`.
    pub fn backprop<T: Real>(self, outputs: &[T], grad: &mut [T]) {
        debug_assert_eq!(outputs.len(), grad.len());
        match self {
            Activation::Identity => {}
            Activation::Relu => {
                for (g, &y) in grad.iter_mut().zip(outputs) {
                    *g = if y > T::ZERO { *g } else { T::ZERO };
                }
            }
            Activation::Tanh => {
                for (g, &y) in grad.iter_mut().zip(outputs) {
                    *g *= T::ONE - y * y
                }
            }
        }
    }
}

impl std::fmt::Display for Activation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
