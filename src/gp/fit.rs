//! Hyperparameter fitting: maximise the log marginal likelihood with its analytic gradient
//! by L-BFGS (argmin, More-Thuente line search). The search runs in an unconstrained
//! variable u per log hyperparameter, ln h = lo + (hi - lo)·sigmoid(u), so that the bounds
//! hold by construction and no hyperparameter can leave them or become NaN.
//!
//! Fewer evaluations at large N: a warm start on an evenly spaced subset of the rows
//! (fitted the same way, recursively), then L-BFGS on all N from there, stopping when an
//! iteration changes the LML by less than `lml_stall_per_point` nats per point. The
//! hyperparameters returned maximise the likelihood of all N points; the subset only
//! chooses where the search starts.
//!
//! The stall test ([`FitOptions::stall_window`]): with a window w > 1 a single short
//! iteration does not stop the search while the LML still climbs over the last w. Measured
//! on `bench gp`'s task at N = 2000 (one thread): w = 1 stops at LML 1418.1 in 2.7 s, w = 3
//! at 1419.45 in 6.3 s, the converged optimum (1e-9 nats per point, from the warm start,
//! without it, or from [`default_init`]) is 1419.52 — and all of them predict the held-out
//! points equally well (RMSE 0.1222·std(y)): the last nat is not worth the time, so the
//! default is 1. Nor is the optimiser what separates that figure from GPyTorch's 0.1195
//! (exact Cholesky, L-BFGS, ℓ started at 5): the converged optimum predicts at 0.1222 with
//! the targets centred too (LML 1419.55), and started where GPyTorch starts (ℓ = 5,
//! σ_f² = σ_n² = 0.693) L-BFGS ends in a worse basin (LML 368, RMSE 0.22). Eight more starts
//! (six with random ℓ_d in [1, 100], ℓ = 20, ℓ = 50) end at 1419.52 or in a worse basin
//! (LML 700, RMSE 0.182). GPyTorch 1.15 itself on this task's data (float64, exact Cholesky,
//! `torch.optim.LBFGS` with strong Wolfe, ℓ started at 5, one thread) does not reach 0.1195
//! either: 0.1220 after 100 iterations with a constant mean (LML 1427.8; 0.1224 with a zero
//! mean, LML 1430.1), 0.1226 converged (LML 1433.5), about 50× our fit's time. Its higher LML
//! lies outside the bounds below (σ_f² ≈ 4000, ℓ_d up to 3·10⁴: the linear term −0.3·x₃
//! asks for an infinitely long, infinitely tall kernel) and predicts no better.
//!
//! | option | default | meaning (normalised units: inputs and targets have unit variance) |
//! |---|---|---|
//! | `max_iters` | 100 | L-BFGS iterations (per stage) |
//! | `lengthscale_bounds` | (1e-2, 1e3) | range of each ℓ_d |
//! | `signal_var_bounds` | (1e-4, 1e2) | range of σ_f² |
//! | `noise_var_bounds` | (1e-6, 1e1) | range of σ_n² |
//! | `lml_stall_per_point` | 1e-5 | stop when an iteration gains less than this LML / N (nats) |
//! | `warm_start_points` | 500 | N ≥ 2× this: first fit on max(this, N / shrink) evenly spaced rows; 0: off |
//! | `warm_start_shrink` | 2 | N / subset size of each warm-start stage |
//! | `stall_window` | 1 | the stall test compares the LML with this many iterations back (module doc) |
//! | initial values | [`data_init`]: ℓ_d by the median heuristic, σ_f² = mean y², σ_n² = σ_f²/10 | unless `init` is given |

use std::sync::Mutex;

use argmin::core::{
    CostFunction, Executor, Gradient, IterState, Problem as ArgminProblem, Solver, State,
    TerminationReason, TerminationStatus, KV,
};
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
    /// Starting point (clamped into the bounds); `None`: [`data_init`].
    pub init: Option<SeArd>,
    /// Stop when one L-BFGS iteration changes the LML by less than this per training
    /// point (nats; the optimiser's cost is -LML/N).
    pub lml_stall_per_point: f64,
    /// Warm start on a subset when N ≥ 2× this (see the module doc); 0: off.
    pub warm_start_points: usize,
    /// The warm-start subset has max(`warm_start_points`, N / this) rows (at least 2).
    pub warm_start_shrink: usize,
    /// The stall test looks back this many iterations: stop when the LML gained over the
    /// last `stall_window` iterations is below `stall_window · lml_stall_per_point · N`
    /// (1: a single slow iteration stops it).
    pub stall_window: usize,
    /// Also search from [`default_init`] and keep the likelier of the two fits: a fit from
    /// the data's heuristic alone can stop in the noise-only optimum (every length scale
    /// long, no skill), as layer 1 does on held residual data (docs/results.md, "What a
    /// held residual does"). Doubles the cost.
    pub generic_start: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            max_iters: 100,
            lengthscale_bounds: (1e-2, 1e3),
            signal_var_bounds: (1e-4, 1e2),
            noise_var_bounds: (1e-6, 1e1),
            init: None,
            lml_stall_per_point: 1e-5,
            generic_start: false,
            warm_start_points: 500,
            warm_start_shrink: 2,
            stall_window: 1,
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
    /// Rows of the largest warm-start subset (0: no warm start).
    #[serde(default)]
    pub warm_start_points: usize,
    /// Evaluations on the warm-start subsets (all stages, each cheaper than a full one).
    #[serde(default)]
    pub warm_start_evaluations: u64,
}

#[derive(Clone)]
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

/// L-BFGS with a patient stall test: one iteration that gains little (a short line-search
/// step) does not stop it while the LML still climbs over the last `window` iterations.
struct Patient<S> {
    inner: S,
    window: usize,
    /// Gain per iteration below which it has stalled (in the optimiser's cost, -LML/N).
    tol: f64,
    costs: Vec<f64>,
}

type Iter = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

impl<O, S> Solver<O, Iter> for Patient<S>
where
    S: Solver<O, Iter>,
{
    fn name(&self) -> &str {
        "L-BFGS (patient stall test)"
    }

    fn init(
        &mut self,
        problem: &mut ArgminProblem<O>,
        state: Iter,
    ) -> Result<(Iter, Option<KV>), argmin::core::Error> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut ArgminProblem<O>,
        state: Iter,
    ) -> Result<(Iter, Option<KV>), argmin::core::Error> {
        self.inner.next_iter(problem, state)
    }

    fn terminate(&mut self, state: &Iter) -> TerminationStatus {
        let inner = self.inner.terminate(state);
        if inner.terminated() {
            return inner;
        }
        self.costs.push(state.get_cost());
        let k = self.costs.len();
        if k > self.window {
            let gain = self.costs[k - 1 - self.window] - self.costs[k - 1];
            if gain.abs() < self.window as f64 * self.tol {
                return TerminationStatus::Terminated(TerminationReason::SolverConverged);
            }
        }
        TerminationStatus::NotTerminated
    }
}

/// Fixed starting point for `d` normalised inputs (ℓ_d = √D, σ_f² = 1, σ_n² = 0.1).
pub fn default_init(d: usize) -> SeArd {
    SeArd::new(&vec![(d as f64).sqrt(); d], 1.0, 0.1)
}

/// Rows sampled by [`data_init`] for the median pairwise distance.
const MEDIAN_ROWS: usize = 200;

/// Data-driven starting point: every ℓ_d = s_d · median_ij |(x_i - x_j)/s| (the median
/// heuristic on inputs scaled by their column standard deviations s_d, over up to
/// [`MEDIAN_ROWS`] evenly spaced rows), σ_f² = mean of y² (the prior mean is zero),
/// σ_n² = σ_f² / 10. Degenerate data (constant inputs or targets) fall back to
/// [`default_init`]'s values.
pub fn data_init(x: MatRef<'_, f64>, y: &[f64]) -> SeArd {
    let (n, d) = (x.nrows(), x.ncols());
    let fallback = default_init(d);
    let std: Vec<f64> = (0..d)
        .map(|k| {
            let m = (0..n).map(|i| x[(i, k)]).sum::<f64>() / n.max(1) as f64;
            let v = (0..n).map(|i| (x[(i, k)] - m).powi(2)).sum::<f64>() / n.max(1) as f64;
            if v.sqrt() > 1e-12 * (1.0 + m.abs()) {
                v.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let rows = evenly_spaced(n, MEDIAN_ROWS);
    let mut dists = Vec::with_capacity(rows.len() * rows.len() / 2);
    for (a, &ra) in rows.iter().enumerate() {
        for &rb in &rows[a + 1..] {
            let r2: f64 = (0..d)
                .map(|k| ((x[(ra, k)] - x[(rb, k)]) / std[k]).powi(2))
                .sum();
            dists.push(r2.sqrt());
        }
    }
    dists.sort_unstable_by(f64::total_cmp);
    let median = dists.get(dists.len() / 2).copied().unwrap_or(0.0);
    let lengthscales: Vec<f64> = if median > 1e-12 && median.is_finite() {
        std.iter().map(|s| s * median).collect()
    } else {
        fallback.lengthscales()
    };
    let mean_sq = y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64;
    let signal_var = if mean_sq > 1e-12 && mean_sq.is_finite() {
        mean_sq
    } else {
        1.0
    };
    SeArd::new(&lengthscales, signal_var, 0.1 * signal_var)
}

/// `m` (at most n) indices spread evenly over 0..n, in order.
fn evenly_spaced(n: usize, m: usize) -> Vec<usize> {
    let m = m.min(n);
    (0..m).map(|i| i * n / m).collect()
}

/// The rows `rows` of `v`.
fn select(v: &[f64], rows: &[usize]) -> Vec<f64> {
    rows.iter().map(|&i| v[i]).collect()
}

/// The result of one optimisation (with its warm starts): the best point and the counts.
struct Search {
    theta: Vec<f64>,
    iterations: u64,
    evaluations: u64,
    max_jitter: f64,
    termination: String,
    warm_start_points: usize,
    warm_start_evaluations: u64,
}

/// Warm start (if N is large enough), then L-BFGS from there on all rows.
fn search(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    options: &FitOptions,
    bounds: &Bounds,
    init: Vec<f64>,
) -> Result<Search, GpError> {
    let n = x.nrows();
    let warm = options.warm_start_points;
    let (start, warm_points, warm_evaluations, warm_jitter) = if warm > 0 && n >= 2 * warm {
        let rows = evenly_spaced(n, warm.max(n / options.warm_start_shrink.max(2)));
        let x_sub = super::sparse::select_rows(x, &rows);
        let y_sub = select(y, &rows);
        let v_sub = extra_noise.map(|v| select(v, &rows));
        let sub = search(
            x_sub.as_ref(),
            &y_sub,
            v_sub.as_deref(),
            options,
            bounds,
            init,
        )?;
        let points = rows.len().max(sub.warm_start_points);
        let evaluations = sub.evaluations + sub.warm_start_evaluations;
        (sub.theta, points, evaluations, sub.max_jitter)
    } else {
        (init, 0, 0, 0.0)
    };
    let mut found = optimise(x, y, extra_noise, options, bounds, &start)?;
    found.warm_start_points = warm_points;
    found.warm_start_evaluations = warm_evaluations;
    found.max_jitter = found.max_jitter.max(warm_jitter);
    Ok(found)
}

/// L-BFGS on the rows given, from `theta0`.
fn optimise(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    options: &FitOptions,
    bounds: &Bounds,
    theta0: &[f64],
) -> Result<Search, GpError> {
    let u0 = bounds.to_u(theta0);
    let problem = Problem {
        x,
        y,
        extra_noise,
        bounds: bounds.clone(),
        state: Mutex::new(ProblemState::default()),
    };
    // Evaluate the start first: if even it fails, the data are the problem.
    if problem.evaluate(&u0).is_err() {
        let st = problem.state.into_inner().expect("lock");
        return Err(st
            .last_error
            .unwrap_or_else(|| GpError::Hyperparameter("non-finite likelihood at start".into())));
    }
    // The stall test is [`Patient`]'s; L-BFGS keeps only its gradient test.
    let lbfgs = LBFGS::new(MoreThuenteLineSearch::new(), 7)
        .with_tolerance_grad(1e-6)
        .and_then(|s| s.with_tolerance_cost(0.0))
        .expect("valid tolerances");
    let solver = Patient {
        inner: lbfgs,
        window: options.stall_window.max(1),
        tol: options.lml_stall_per_point,
        costs: Vec::new(),
    };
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
    Ok(Search {
        theta: problem.bounds.to_theta(&best_u),
        iterations,
        evaluations: st.evaluations,
        max_jitter: st.max_jitter,
        termination,
        warm_start_points: 0,
        warm_start_evaluations: 0,
    })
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
    if !(options.lml_stall_per_point >= 0.0 && options.lml_stall_per_point.is_finite()) {
        return Err(GpError::Hyperparameter(
            "lml_stall_per_point must be finite and non-negative".into(),
        ));
    }
    let init = options.init.clone().unwrap_or_else(|| data_init(x, y));
    if init.dim() != d || !init.is_finite() {
        return Err(GpError::Hyperparameter(
            "initial values: wrong size or NaN".into(),
        ));
    }
    let first = fit_from(x, y, extra_noise, options, &bounds, init)?;
    if !options.generic_start {
        return Ok(first);
    }
    let second = fit_from(x, y, extra_noise, options, &bounds, default_init(d))?;
    // Ties keep the first start, so a fit with one start is reproduced when both agree.
    let (mut best, other) = if second.1.lml > first.1.lml {
        (second, first)
    } else {
        (first, second)
    };
    best.1.iterations += other.1.iterations;
    best.1.evaluations += other.1.evaluations;
    best.1.warm_start_evaluations += other.1.warm_start_evaluations;
    best.1.max_jitter = best.1.max_jitter.max(other.1.max_jitter);
    Ok(best)
}

/// One L-BFGS search from `init`, and the GP factored at its best point.
fn fit_from(
    x: MatRef<'_, f64>,
    y: &[f64],
    extra_noise: Option<&[f64]>,
    options: &FitOptions,
    bounds: &Bounds,
    init: SeArd,
) -> Result<(ExactGp, FitReport), GpError> {
    let found = search(x, y, extra_noise, options, bounds, init.to_vec())?;
    let hyper = SeArd::from_vec(&found.theta);
    let gp = ExactGp::fit(x, y, extra_noise, hyper)?;
    let report = FitReport {
        lml: gp.log_marginal_likelihood(),
        iterations: found.iterations,
        evaluations: found.evaluations,
        max_jitter: found.max_jitter.max(gp.jitter),
        termination: found.termination,
        warm_start_points: found.warm_start_points,
        warm_start_evaluations: found.warm_start_evaluations,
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
    fn a_generic_second_start_keeps_the_likelier_fit() {
        let mut rng = rng_for(11, &[3]);
        let n = 120;
        let x = Mat::from_fn(n, 3, |_, _| rng.random_range(-2.0..2.0_f64));
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let e: f64 = StandardNormal.sample(&mut rng);
                (2.0 * x[(i, 0)]).sin() * x[(i, 1)] + 0.3 * e
            })
            .collect();
        let options = FitOptions {
            max_iters: 40,
            ..Default::default()
        };
        let fit = |o: &FitOptions| fit_hyperparameters(x.as_ref(), &y, None, o).unwrap();
        let heuristic = fit(&options);
        let generic = fit(&FitOptions {
            init: Some(default_init(3)),
            ..options.clone()
        });
        let both = fit(&FitOptions {
            generic_start: true,
            ..options.clone()
        });
        let best = heuristic.1.lml.max(generic.1.lml);
        assert_eq!(both.1.lml, best);
        let kept = if generic.1.lml > heuristic.1.lml {
            &generic
        } else {
            &heuristic
        };
        assert_eq!(both.0.hyper.to_vec(), kept.0.hyper.to_vec());
        // Both searches are counted.
        assert_eq!(
            both.1.evaluations,
            heuristic.1.evaluations + generic.1.evaluations
        );
    }

    #[test]
    fn warm_start_reaches_the_full_data_optimum() {
        let mut rng = rng_for(11, &[2]);
        let n = 160;
        let x = Mat::from_fn(n, 3, |_, _| rng.random_range(-2.0..2.0_f64));
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let e: f64 = StandardNormal.sample(&mut rng);
                (1.2 * x[(i, 0)]).sin() + 0.3 * x[(i, 1)] + 0.1 * e
            })
            .collect();
        let tight = FitOptions {
            lml_stall_per_point: 1e-10,
            max_iters: 200,
            ..Default::default()
        };
        let cold_options = FitOptions {
            warm_start_points: 0,
            ..tight.clone()
        };
        let warm_options = FitOptions {
            warm_start_points: 30,
            ..tight
        };
        let (_, cold) = fit_hyperparameters(x.as_ref(), &y, None, &cold_options).unwrap();
        let (_, warm) = fit_hyperparameters(x.as_ref(), &y, None, &warm_options).unwrap();
        assert_eq!(cold.warm_start_points, 0);
        // 160 rows: a subset of 80 (= N/2), which warm-starts from 40 (too small for more).
        assert_eq!(warm.warm_start_points, 80);
        assert!(warm.warm_start_evaluations > 0);
        // The subset only chooses the start: both end at the same optimum of all N.
        assert!(
            (warm.lml - cold.lml).abs() < 1e-3 * n as f64,
            "warm {warm:?} cold {cold:?}"
        );
        // And the subset's own optimum is not it: its hyperparameters score lower on all N.
        let rows = evenly_spaced(n, 40);
        let x_sub = crate::gp::sparse::select_rows(x.as_ref(), &rows);
        let (sub_gp, _) =
            fit_hyperparameters(x_sub.as_ref(), &select(&y, &rows), None, &cold_options).unwrap();
        let (lml_sub, _, _) =
            log_marginal_likelihood(x.as_ref(), &y, None, &sub_gp.hyper, false).unwrap();
        assert!(lml_sub < warm.lml, "{lml_sub} vs {}", warm.lml);
    }

    #[test]
    fn data_init_uses_the_median_distance_and_target_scale() {
        // Column 1 is 10x column 0: its length scale comes out 10x as long.
        let x = Mat::from_fn(50, 2, |i, j| {
            ((i * 7 % 13) as f64 - 6.0) * if j == 0 { 1.0 } else { 10.0 }
        });
        let y: Vec<f64> = (0..50).map(|i| 3.0 * ((i % 5) as f64 - 2.0)).collect();
        let h = data_init(x.as_ref(), &y);
        let l = h.lengthscales();
        assert!((l[1] / l[0] - 10.0).abs() < 1e-9, "{l:?}");
        let mean_sq = y.iter().map(|v| v * v).sum::<f64>() / 50.0;
        assert!((h.signal_var() - mean_sq).abs() < 1e-9 * mean_sq);
        assert!((h.noise_var() - 0.1 * mean_sq).abs() < 1e-9 * mean_sq);
        // Constant inputs and targets: the fixed defaults, finite.
        let h = data_init(Mat::<f64>::zeros(5, 3).as_ref(), &[0.0; 5]);
        assert_eq!(h, default_init(3));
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
