//! Hyperparameter fitting: maximise the log marginal likelihood with its analytic gradient
//! by L-BFGS (argmin, More-Thuente line search). The search runs in an unconstrained
//! variable u per log hyperparameter, ln h = lo + (hi - lo)·sigmoid(u), so that the bounds
//! hold by construction and no hyperparameter can leave them or become NaN.
//!
//! | option | default | meaning (normalised units: inputs and targets have unit variance) |
//! |---|---|---|
//! | `max_iters` | 100 | L-BFGS iterations |
//! | `lengthscale_bounds` | (1e-2, 1e3) | range of each ℓ_d |
//! | `signal_var_bounds` | (1e-4, 1e2) | range of σ_f² |
//! | `noise_var_bounds` | (1e-6, 1e1) | range of σ_n² |
//! | initial values | ℓ_d = √D, σ_f² = 1, σ_n² = 0.1 | unless `init` is given |

use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::exact::{check_data, log_marginal_likelihood, ExactGp};
use super::kernel::SeArd;
use super::GpError;

/// Options of [`fit_hyperparameters`] (see the module doc for the defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    pub max_iters: u64,
    pub lengthscale_bounds: (f64, f64),
    pub signal_var_bounds: (f64, f64),
    pub noise_var_bounds: (f64, f64),
    /// Starting point (clamped into the bounds); `None`: the defaults above.
    pub init: Option<SeArd>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            max_iters: 100,
            lengthscale_bounds: (1e-2, 1e3),
            signal_var_bounds: (1e-4, 1e2),
            noise_var_bounds: (1e-6, 1e1),
            init: None,
        }
    }
}

/// What the optimiser did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Log marginal likelihood at the returned hyperparameters.
    pub lml: f64,
    pub iterations: u64,
    /// Likelihood (and gradient) evaluations.
    pub evaluations: u64,
    /// Largest diagonal jitter any factorisation needed (0: none).
    pub max_jitter: f64,
    /// Why the optimiser stopped.
    pub termination: String,
}

struct Bounds {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Bounds {
    fn new(d: usize, o: &FitOptions) -> Result<Bounds, GpError> {
        let mut lo = vec![o.lengthscale_bounds.0.ln(); d];
        let mut hi = vec![o.lengthscale_bounds.1.ln(); d];
        lo.push(o.signal_var_bounds.0.ln());
        hi.push(o.signal_var_bounds.1.ln());
        lo.push(o.noise_var_bounds.0.ln());
        hi.push(o.noise_var_bounds.1.ln());
        if lo
            .iter()
            .zip(&hi)
            .any(|(l, h)| !(l.is_finite() && h.is_finite() && l < h))
        {
            return Err(GpError::Hyperparameter(
                "bounds must be positive, finite and lo < hi".into(),
            ));
        }
        Ok(Bounds { lo, hi })
    }

    fn to_theta(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .enumerate()
            .map(|(k, &uk)| self.lo[k] + (self.hi[k] - self.lo[k]) * sigmoid(uk))
            .collect()
    }

    /// d theta / d u.
    fn jacobian(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .enumerate()
            .map(|(k, &uk)| {
                let s = sigmoid(uk);
                (self.hi[k] - self.lo[k]) * s * (1.0 - s)
            })
            .collect()
    }

    fn to_u(&self, theta: &[f64]) -> Vec<f64> {
        theta
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                let p = ((t - self.lo[k]) / (self.hi[k] - self.lo[k])).clamp(1e-6, 1.0 - 1e-6);
                (p / (1.0 - p)).ln()
            })
            .collect()
    }
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

struct Evaluated {
    u: Vec<f64>,
    cost: f64,
    grad: Vec<f64>,
}

/// The argmin problem: cost -LML/n in u, with a one-entry cache (argmin asks for the cost
/// and the gradient separately at the same point) and the best point seen.
struct Problem<'a> {
    x: MatRef<'a, f64>,
    y: &'a [f64],
    extra_noise: Option<&'a [f64]>,
    bounds: Bounds,
    state: Mutex<ProblemState>,
}

#[derive(Default)]
struct ProblemState {
    last: Option<Evaluated>,
    best: Option<(f64, Vec<f64>)>,
    evaluations: u64,
    max_jitter: f64,
    last_error: Option<GpError>,
}

impl Problem<'_> {
    fn evaluate(&self, u: &[f64]) -> Result<(f64, Vec<f64>), argmin::core::Error> {
        let mut st = self.state.lock().expect("no panics while holding the lock");
        if let Some(e) = &st.last {
            if e.u == u {
                return Ok((e.cost, e.grad.clone()));
            }
        }
        let theta = self.bounds.to_theta(u);
        let hyper = SeArd::from_vec(&theta);
        st.evaluations += 1;
        let n = self.y.len() as f64;
        match log_marginal_likelihood(self.x, self.y, self.extra_noise, &hyper, true) {
            Ok((lml, Some(g), jitter)) if lml.is_finite() && g.iter().all(|v| v.is_finite()) => {
                st.max_jitter = st.max_jitter.max(jitter);
                let jac = self.bounds.jacobian(u);
                let cost = -lml / n;
                let grad: Vec<f64> = g.iter().zip(&jac).map(|(gk, jk)| -gk * jk / n).collect();
                if st.best.as_ref().is_none_or(|(c, _)| cost < *c) {
                    st.best = Some((cost, u.to_vec()));
                }
                st.last = Some(Evaluated {
                    u: u.to_vec(),
                    cost,
                    grad: grad.clone(),
                });
                Ok((cost, grad))
            }
            Ok(_) => Err(argmin::core::Error::msg("non-finite likelihood")),
            Err(e) => {
                st.last_error = Some(e.clone());
                Err(argmin::core::Error::msg(e.to_string()))
            }
        }
    }
}

/// What argmin owns: a reference, so that the best point survives an optimiser error.
struct ProblemRef<'p, 'a>(&'p Problem<'a>);

impl CostFunction for ProblemRef<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.0.evaluate(u)?.0)
    }
}

impl Gradient for ProblemRef<'_, '_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, u: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        Ok(self.0.evaluate(u)?.1)
    }
}

/// Default starting point for `d` normalised inputs.
pub fn default_init(d: usize) -> SeArd {
    SeArd::new(&vec![(d as f64).sqrt(); d], 1.0, 0.1)
}

/// Fits the hyperparameters of one output's GP and returns the GP factored at them.
/// If the optimiser stops on an error (e.g. a failed line search), the best point seen is
/// used and the reason is in the report.
pub fn fit_hyperparameters(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    options: &FitOptions,
) -> Result<(ExactGp, FitReport), GpError> {
    check_data(x, y, extra_noise)?;
    let d = x.ncols();
    let bounds = Bounds::new(d, options)?;
    let init = options.init.clone().unwrap_or_else(|| default_init(d));
    if init.dim() != d || !init.is_finite() {
        return Err(GpError::Hyperparameter(
            "initial values: wrong size or NaN".into(),
        ));
    }
    let u0 = bounds.to_u(&init.to_vec());
    let problem = Problem {
        x,
        y,
        extra_noise,
        bounds,
        state: Mutex::new(ProblemState::default()),
    };
    // Evaluate the start first: if even it fails, the data are the problem.
    if problem.evaluate(&u0).is_err() {
        let st = problem.state.into_inner().expect("lock");
        return Err(st
            .last_error
            .unwrap_or_else(|| GpError::Hyperparameter("non-finite likelihood at start".into())));
    }
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7)
        .with_tolerance_grad(1e-6)
        .and_then(|s| s.with_tolerance_cost(1e-10))
        .expect("valid tolerances");
    let outcome = Executor::new(ProblemRef(&problem), solver)
        .configure(|s| s.param(u0.clone()).max_iters(options.max_iters))
        .timer(false)
        .run();
    let (iterations, termination) = match &outcome {
        Ok(res) => (
            res.state().get_iter(),
            res.state().get_termination_status().to_string(),
        ),
        Err(e) => (0, format!("stopped early: {e}")),
    };
    let st = problem.state.lock().expect("lock");
    let (_, best_u) = st.best.clone().expect("the start was evaluated");
    let evaluations = st.evaluations;
    let max_jitter = st.max_jitter;
    drop(st);
    let hyper = SeArd::from_vec(&problem.bounds.to_theta(&best_u));
    let gp = ExactGp::fit(x, y, extra_noise, hyper.clone())?;
    let (lml, _, _) = log_marginal_likelihood(x, y, extra_noise, &hyper, false)?;
    let report = FitReport {
        lml,
        iterations,
        evaluations,
        max_jitter: max_jitter.max(gp.jitter),
        termination,
    };
    Ok((gp, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::rng_for;
    use faer::Mat;
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn fitting_recovers_ard_structure() {
        // y depends on inputs 0 and 2 only; 1 and 3 are irrelevant.
        let mut rng = rng_for(11, &[1]);
        let n = 150;
        let x = Mat::from_fn(n, 4, |_, _| rng.random_range(-2.0..2.0_f64));
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let e: f64 = StandardNormal.sample(&mut rng);
                (1.5 * x[(i, 0)]).sin() + 0.5 * x[(i, 2)] * x[(i, 2)] - 0.7 + 0.05 * e
            })
            .collect();
        let (gp, report) =
            fit_hyperparameters(x.as_ref(), &y, None, &FitOptions::default()).unwrap();
        let l = gp.hyper.lengthscales();
        assert!(gp.hyper.is_finite());
        let relevant = l[0].max(l[2]);
        let irrelevant = l[1].min(l[3]);
        assert!(
            irrelevant > 10.0 * relevant,
            "length scales {l:?} ({report:?})"
        );
        // The noise comes out near the truth (0.05² = 0.0025).
        let sn2 = gp.hyper.noise_var();
        assert!(sn2 > 0.0005 && sn2 < 0.01, "noise {sn2}");
        // Optimising raised the likelihood above the starting point's.
        let (lml0, _, _) =
            log_marginal_likelihood(x.as_ref(), &y, None, &default_init(4), false).unwrap();
        assert!(report.lml > lml0);
    }

    #[test]
    fn constant_targets_and_duplicates_give_finite_hyperparameters() {
        let n = 40;
        // Every row duplicated: a singular K_f.
        let x = Mat::from_fn(n, 2, |i, j| ((i / 2) as f64 * 0.1) * (j as f64 + 1.0));
        let y = vec![0.0; n];
        let (gp, report) =
            fit_hyperparameters(x.as_ref(), &y, None, &FitOptions::default()).unwrap();
        assert!(gp.hyper.is_finite(), "{:?}", gp.hyper);
        assert!(report.lml.is_finite());
        let p = gp.predict(x.as_ref());
        assert!(p.mean.iter().chain(&p.var).all(|v| v.is_finite()));
        assert!(p.mean.iter().all(|m| m.abs() < 1e-6));
    }
}
