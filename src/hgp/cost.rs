//! The saturating cost of the CoP error and its expectation under a Gaussian prediction
//! (docs/design.md section 2; PILCO's closed form, the paper's equation (7) with the "1 -"):
//!
//! c(x) = 1 - exp(-|x - x₀|² / (2σ_e²)),
//! E[c] = 1 - |I + ΣΛ⁻¹|^{-1/2} exp(-½ (μ - x₀)ᵀ S (μ - x₀)),  Λ = σ_e² I,
//! S = Λ⁻¹ (I + ΣΛ⁻¹)⁻¹ = (Λ + Σ)⁻¹.
//!
//! x is the CoP (m) in the support-foot frame, x₀ the desired CoP of that foot: the one
//! the reward and the metric use (`task::target`), so [`CopCost`] holds only the offset
//! from the sensor centre and builds the target per foot.
//!
//! The cost of an action is the mean of E[c] over the CoPs of the next
//! [`CopCost::horizon_steps`] steps with the action held (`hgp.cost_horizon_steps`, default
//! 1: the next CoP only); the rollout is [`super::model::HierarchicalGp::expected_costs`].

use serde::{Deserialize, Serialize};

use crate::task::target::desired_cop_m;
use crate::task::Foot;

/// The model-based cost of the balance task: a [`SaturatingCost`] around the support
/// foot's desired CoP.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CopCost {
    /// `task.desired_cop_offset_m` when the model was fitted (m).
    pub desired_offset_m: [f64; 2],
    /// Width σ_e (m).
    pub sigma_m: f64,
    /// Steps H whose predicted CoPs the cost averages (`hgp.cost_horizon_steps`); an
    /// artifact written before the key existed has 1, the one-step cost it was fitted with.
    #[serde(default = "one_step")]
    pub horizon_steps: usize,
}

fn one_step() -> usize {
    1
}

impl CopCost {
    /// The cost of a step whose support foot is `foot`.
    pub fn for_foot(&self, foot: Foot) -> SaturatingCost {
        SaturatingCost {
            target_m: desired_cop_m(foot, self.desired_offset_m),
            sigma_m: self.sigma_m,
        }
    }
}

/// The cost of a CoP error (2-d).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SaturatingCost {
    /// Desired CoP x₀ (m).
    pub target_m: [f64; 2],
    /// Width σ_e (m).
    pub sigma_m: f64,
}

impl SaturatingCost {
    /// The cost at a CoP `x` (m).
    pub fn cost(&self, x: [f64; 2]) -> f64 {
        let d2 = (x[0] - self.target_m[0]).powi(2) + (x[1] - self.target_m[1]).powi(2);
        1.0 - libm::exp(-0.5 * d2 / (self.sigma_m * self.sigma_m))
    }

    /// E[c] for a CoP ~ N(mean, cov), cov symmetric positive semi-definite (m²).
    pub fn expected(&self, mean: [f64; 2], cov: [[f64; 2]; 2]) -> f64 {
        let s2 = self.sigma_m * self.sigma_m;
        // Λ + Σ and its inverse (2×2).
        let a = s2 + cov[0][0];
        let b = 0.5 * (cov[0][1] + cov[1][0]);
        let c = s2 + cov[1][1];
        let det_sum = a * c - b * b;
        let dx = mean[0] - self.target_m[0];
        let dy = mean[1] - self.target_m[1];
        let quad = (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det_sum;
        // |I + ΣΛ⁻¹| = |Λ + Σ| / |Λ|.
        let det_ratio = det_sum / (s2 * s2);
        1.0 - libm::exp(-0.5 * quad) / det_ratio.sqrt()
    }

    /// E[c] for independent coordinates (the diagonal covariance of equation (6)).
    pub fn expected_diag(&self, mean: [f64; 2], var: [f64; 2]) -> f64 {
        self.expected(mean, [[var[0], 0.0], [0.0, var[1]]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::rng_for;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn expected_cost_matches_monte_carlo_within_one_percent() {
        let cost = SaturatingCost {
            target_m: [0.004, -0.002],
            sigma_m: 0.01,
        };
        let cases = [
            ([0.01, 0.005], [[1.0e-4_f64, 0.3e-4], [0.3e-4, 0.5e-4]]),
            ([0.0, 0.0], [[0.2e-4, -0.1e-4], [-0.1e-4, 0.4e-4]]),
            ([0.02, -0.01], [[0.05e-4, 0.0], [0.0, 0.05e-4]]),
        ];
        let mut rng = rng_for(9, &[3]);
        for (mean, cov) in cases {
            // Sample through the Cholesky factor of the 2×2 covariance.
            let l00 = cov[0][0].sqrt();
            let l10 = cov[1][0] / l00;
            let l11 = (cov[1][1] - l10 * l10).sqrt();
            let n = 400_000;
            let mut sum = 0.0;
            for _ in 0..n {
                let e0: f64 = StandardNormal.sample(&mut rng);
                let e1: f64 = StandardNormal.sample(&mut rng);
                sum += cost.cost([mean[0] + l00 * e0, mean[1] + l10 * e0 + l11 * e1]);
            }
            let mc = sum / n as f64;
            let closed = cost.expected(mean, cov);
            assert!(
                (closed - mc).abs() < 0.01 * mc,
                "closed form {closed} vs Monte Carlo {mc}"
            );
        }
        // No uncertainty: the expectation is the cost itself.
        let x = [0.012, 0.003];
        assert!((cost.expected_diag(x, [0.0, 0.0]) - cost.cost(x)).abs() < 1e-15);
        assert_eq!(cost.cost(cost.target_m), 0.0);
    }
}
