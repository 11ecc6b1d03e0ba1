//! Batched evaluation of candidate actions for one state: the fast path of the action
//! search (the controller's decision and `fit-hgp`'s initial control inputs).
//!
//! Layer 2 is an exact SE-ARD GP on inputs [s, a], whose kernel factorises:
//! k([s,a],[s',a']) = σ_f² exp(-½ Σ_s) · exp(-½ Σ_a). For one decision the state s is fixed,
//! so the state half against every training point, σ_f² exp(-½ |z_s - z_s,i|²), is computed
//! once ([`StateEvaluator::new`]); a batch of m candidates then needs only
//!
//! - the action half: one n×m product of the training actions with the candidates (faer),
//!   turned into kernel values in place, times the state half;
//! - the mean K*ᵀα (one product) and the latent variance σ_f² - |L⁻¹K*|² per column, with
//!   one triangular solve of all m columns against the stored factor L (never an inverse).
//!
//! What it computes is what [`HierarchicalGp::expected_costs`] computes (the reference, one
//! kernel row at a time through the generic GP prediction); only the rounding differs (the
//! tests hold them to 1e-12 on the expected cost). The per-decision cost is one pass over
//! the n×d training inputs plus, per batch, an n×m×(action dim) product and the n²m/2
//! triangular solve; no allocation per candidate.
//!
//! The controller only needs the least expected cost of a batch, so it calls
//! [`StateEvaluator::screened_costs`]: the exact variance needs the n²m/2 solve, but an
//! upper bound on it needs only a subset S of the training points (conditioning on more
//! data never raises a GP's posterior variance: var_all ≤ var_S). With the exact mean and
//! latent variance in [0, var_S], each candidate's expected cost lies in a closed-form
//! interval [lo, hi]; only the candidates with lo ≤ min hi (and below the search's incumbent,
//! the least cost found before) can be the batch's least, and only they get the full solve. The others report their lower bound, which exceeds the batch's
//! least exact cost, so a search picks the same action (ties aside) at a fraction of the
//! work. S: the [`SCREEN_POINTS`] training points with the largest state half of the kernel
//! (the nearest in state, which carry most of the candidates' covariance).
//!
//! Where only the choice matters (the search's last batch, [`LeastCost::BoundSuffices`]) and
//! the bounds alone single out the least candidate (no other lower bound reaches its upper
//! bound, nor the incumbent), it keeps its upper bound and no exact solve is done: the
//! controller's default decision mostly needs none. Any subset bounds the variance, so the
//! controller hands each decision's subsets to the next ([`Screens`]), which keeps them
//! while they still cover its state; that changes how many candidates get the exact solve,
//! never a cost or the action. On the level grid K* is kept factored
//! ([`super::level_tables`]).
//!
//! Over a horizon of H > 1 steps (`hgp.cost_horizon_steps`, the rollout of
//! [`HierarchicalGp::expected_costs`]) each candidate's state differs from the second step
//! on, so layer 2's kernel against the training points is evaluated whole at every step
//! (one product per output and step, as the generic prediction computes it), the joints
//! are advanced by layer 1's mean (no variance: no solve) and the CoP by layer 2's. The
//! first step too goes through the generic kernel, not the factored one: a GP mean is a
//! sum of large terms of both signs, so the two kernels' rounding differs by about 1e-13 m
//! in the CoP, which the rollout carries into every later input; with the reference's
//! kernel the propagated means are the reference's bit for bit (for the same batch).
//! Screening then bounds every step: the mean is exact, each step's latent variance lies
//! in [0, var_S] (S the first state's subset: any subset bounds it), so each term of the
//! mean over h lies in a closed-form interval, and the mean in the mean of them; only the
//! candidates that can win get the full solve at every step.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

use super::cost::SaturatingCost;
use super::level_tables::FactoredCross;
pub use super::level_tables::LevelTables;
use super::model::{HierarchicalGp, COP_DIMS};
use crate::gp::kernel::{exp_of_dot_products_scaled, row_sq_norms};
use crate::gp::model::Normalisation;
use crate::gp::{linalg, ExactGp, OutputGp};
use crate::task::Foot;

/// Size of the screening subset S (module doc).
pub const SCREEN_POINTS: usize = 128;

/// The screening subset of one output: its rows and the factor of its K_y block.
#[derive(Debug, Clone)]
struct Screen {
    rows: Vec<usize>,
    l: Mat<f64>,
}

/// One layer-2 output with the state half of its kernel evaluated.
struct OutputPart<'m> {
    gp: &'m ExactGp,
    /// σ_f² exp(-½ |z_s - z_s,i|²) for every training row i.
    state_factor: Vec<f64>,
    /// Per action dimension: the input normalisation (mean, std) and 1/ℓ.
    shift: Vec<f64>,
    std: Vec<f64>,
    inv_lengthscale: Vec<f64>,
    target_mean: f64,
    target_std: f64,
    /// `None`: the subset block did not factor (then every candidate is exact).
    screen: Option<Screen>,
}

/// K*ᵀ (n×m) of one output for a batch: formed, or factored on the level grid.
enum Cross<'t> {
    Dense(Mat<f64>),
    Factored(FactoredCross<'t>),
}

impl Cross<'_> {
    /// The columns `which`, formed.
    fn columns(&self, which: &[usize]) -> Mat<f64> {
        match self {
            Cross::Dense(k) => Mat::from_fn(k.nrows(), which.len(), |i, r| k[(i, which[r])]),
            Cross::Factored(f) => f.dense(which),
        }
    }

    /// Every column, formed.
    fn into_dense(self) -> Mat<f64> {
        match self {
            Cross::Dense(k) => k,
            Cross::Factored(f) => f.dense(&(0..f.ncols()).collect::<Vec<_>>()),
        }
    }
}

/// Evaluates the expected cost of batches of actions at one state (module doc).
pub struct StateEvaluator<'m> {
    model: &'m HierarchicalGp,
    state: Vec<f64>,
    cost: SaturatingCost,
    /// `None`: a layer-2 output is not exact (a hand-made artifact); the reference is used.
    parts: Option<Vec<OutputPart<'m>>>,
    foot: Foot,
    tables: Option<&'m LevelTables>,
    /// The cost's horizon H and the state dimensions layer 1 propagates over it.
    horizon: usize,
    others: Vec<usize>,
    exact_solves: std::cell::Cell<usize>,
}

/// A candidate batch's rollout over the horizon (H > 1).
struct Rollout {
    /// Per step h (index h - 1): the CoP mean per coordinate and candidate (m).
    cop: Vec<[Vec<f64>; 2]>,
    /// Per step h (index h - 1): the inputs x_h = (s_h, a), m × (state + action).
    inputs: Vec<Mat<f64>>,
}

impl<'m> StateEvaluator<'m> {
    /// The state half of the kernel for `state` (raw units, the model's state width), whose
    /// predicted step has support foot `foot`.
    pub fn new(model: &'m HierarchicalGp, state: &[f64], foot: Foot) -> StateEvaluator<'m> {
        Self::with_tables(model, state, foot, None)
    }

    /// As [`Self::new`], with the action halves of candidates on the level grid looked up
    /// in `tables` (made for this `model`'s layer 2).
    pub fn with_tables(
        model: &'m HierarchicalGp,
        state: &[f64],
        foot: Foot,
        tables: Option<&'m LevelTables>,
    ) -> StateEvaluator<'m> {
        Self::reusing(model, state, foot, tables, None)
    }

    /// As [`Self::with_tables`], keeping the screening subsets of an evaluator before it
    /// (for this `model`'s layer 2) where they still cover this state ([`Screens`]).
    pub fn reusing(
        model: &'m HierarchicalGp,
        state: &[f64],
        foot: Foot,
        tables: Option<&'m LevelTables>,
        screens: Option<Screens>,
    ) -> StateEvaluator<'m> {
        let mut previous = screens.map(|s| s.0).unwrap_or_default();
        let sd = model.state_dim;
        let ad = model.action_dim;
        let norm = &model.layer2.input;
        let parts: Option<Vec<OutputPart<'m>>> = COP_DIMS
            .iter()
            .enumerate()
            .map(|(c, _)| {
                let gp = match model.layer2.outputs.get(c)? {
                    OutputGp::Exact(gp) => gp,
                    OutputGp::Sparse(_) => return None,
                };
                let inv: Vec<f64> = gp
                    .hyper
                    .log_lengthscales
                    .iter()
                    .map(|l| (-l).exp())
                    .collect();
                // The test point's scaled state, computed as the reference scales it.
                let zs: Vec<f64> = (0..sd)
                    .map(|j| (state[j] - norm.mean[j]) / norm.std[j] * inv[j])
                    .collect();
                let z = gp.scaled_inputs();
                let sf2 = gp.hyper.signal_var();
                let mut r2 = vec![0.0; z.nrows()];
                for (j, &zj) in zs.iter().enumerate() {
                    for (r, &zi) in r2.iter_mut().zip(z.col_as_slice(j)) {
                        *r += (zi - zj) * (zi - zj);
                    }
                }
                let state_factor: Vec<f64> = r2
                    .iter()
                    .map(|&r| sf2 * crate::gp::kernel::exp_nonpositive(-0.5 * r))
                    .collect();
                let kept = previous.get_mut(c).and_then(Option::take);
                let screen = match kept {
                    Some(s) if covers(&s, &state_factor) => Some(s),
                    _ => screen_subset(gp, &state_factor),
                };
                Some(OutputPart {
                    screen,
                    gp,
                    state_factor,
                    shift: norm.mean[sd..sd + ad].to_vec(),
                    std: norm.std[sd..sd + ad].to_vec(),
                    inv_lengthscale: inv[sd..sd + ad].to_vec(),
                    target_mean: model.layer2.target.mean[c],
                    target_std: model.layer2.target.std[c],
                })
            })
            .collect();
        StateEvaluator {
            model,
            state: state.to_vec(),
            cost: model.cost.for_foot(foot),
            parts,
            foot,
            tables,
            horizon: model.horizon_steps(),
            others: model.non_cop_dims(),
            exact_solves: std::cell::Cell::new(0),
        }
    }

    fn norm(&self) -> &Normalisation {
        &self.model.layer2.input
    }

    /// The candidates' CoP means over the horizon, every step through the generic kernel
    /// (the first too: each step's inputs are then bit for bit the reference path's, whose
    /// rounding a rollout would otherwise carry on); `each_step(h, c, part, k)` gets K*ᵀ of
    /// output c at step h (n×m, whole), to use up (a variance or its bound).
    fn roll_out(
        &self,
        parts: &[OutputPart<'_>],
        actions: MatRef<'_, f64>,
        mut each_step: impl FnMut(usize, usize, &OutputPart<'_>, &mut Mat<f64>),
    ) -> Rollout {
        let m = actions.nrows();
        let (sd, ad) = (self.model.state_dim, self.model.action_dim);
        let mut x = Mat::from_fn(m, sd + ad, |i, j| {
            if j < sd {
                self.state[j]
            } else {
                actions[(i, j - sd)]
            }
        });
        let mut out = Rollout {
            cop: Vec::with_capacity(self.horizon),
            inputs: Vec::with_capacity(self.horizon),
        };
        for h in 1..=self.horizon {
            if h > 1 {
                // x_h from x_{h-1}: the joints by layer 1's mean, the CoP by layer 2's.
                let joints = self.model.layer1.predict_mean(x.as_ref(), &self.others);
                let prev: &[Vec<f64>; 2] = out.cop.last().expect("the step before");
                for i in 0..m {
                    for c in 0..2 {
                        x[(i, COP_DIMS[c])] = prev[c][i];
                    }
                    for (k, &d) in self.others.iter().enumerate() {
                        x[(i, d)] += joints[k][i];
                    }
                }
            }
            let mut cop = [vec![0.0; m], vec![0.0; m]];
            for (c, part) in parts.iter().enumerate() {
                let mut k = part.cross_at(x.as_ref(), self.norm());
                part.mean_into(&k, &mut cop[c]);
                for (i, v) in cop[c].iter_mut().enumerate() {
                    *v += x[(i, COP_DIMS[c])];
                }
                each_step(h, c, part, &mut k);
            }
            out.cop.push(cop);
            out.inputs.push(x.clone());
        }
        out
    }

    /// K*ᵀ of output `c` for the candidates: from the level tables when every candidate
    /// lies on their grid, else by one product.
    fn cross<'p>(
        &'p self,
        c: usize,
        part: &'p OutputPart<'_>,
        actions: MatRef<'_, f64>,
    ) -> Cross<'p> {
        if let Some(t) = self.tables {
            if let Some(idx) = t.indices(actions) {
                return Cross::Factored(t.factored(c, &part.state_factor, &idx, actions.ncols()));
            }
        }
        Cross::Dense(part.cross(actions, self.model.state_dim))
    }

    /// Expected costs of the actions in the rows of `actions` (m × action dim, rad): over
    /// the model's horizon (module doc); H = 1 is the one-step cost below.
    pub fn expected_costs(&self, actions: MatRef<'_, f64>) -> Vec<f64> {
        let m = actions.nrows();
        if m == 0 {
            return Vec::new();
        }
        let Some(parts) = &self.parts else {
            let rows: Vec<Vec<f64>> = (0..m)
                .map(|i| (0..actions.ncols()).map(|j| actions[(i, j)]).collect())
                .collect();
            return self.model.expected_costs(&self.state, self.foot, &rows);
        };
        if self.horizon > 1 {
            let mut var = vec![[vec![0.0; m], vec![0.0; m]]; self.horizon];
            let rollout = self.roll_out(parts, actions, |h, c, part, k| {
                part.exact_var_into(k.as_mut(), &mut var[h - 1][c]);
            });
            return (0..m)
                .map(|i| self.horizon_cost(&rollout, i, |h, c| var[h - 1][c][i]))
                .collect();
        }
        let mut mean = [vec![0.0; m], vec![0.0; m]];
        let mut var = [vec![0.0; m], vec![0.0; m]];
        for (c, part) in parts.iter().enumerate() {
            let k = self.cross(c, part, actions);
            part.means_of(&k, &mut mean[c]);
            part.exact_var_into(k.into_dense().as_mut(), &mut var[c]);
        }
        (0..m)
            .map(|i| {
                let mut mu = [0.0; 2];
                let mut v = [0.0; 2];
                for c in 0..2 {
                    mu[c] = self.state[COP_DIMS[c]] + mean[c][i];
                    v[c] = var[c][i] + self.model.obs_noise_var[c];
                }
                self.cost.expected_diag(mu, v)
            })
            .collect()
    }

    /// The mean over the horizon of E[c] for candidate `i`, its latent variance at step h
    /// (1-based) and coordinate c given by `latent(h, c)`.
    fn horizon_cost(
        &self,
        rollout: &Rollout,
        i: usize,
        mut latent: impl FnMut(usize, usize) -> f64,
    ) -> f64 {
        let mut cum = [0.0; 2];
        let mut total = 0.0;
        for (h, cop) in rollout.cop.iter().enumerate() {
            let mut mu = [0.0; 2];
            let mut v = [0.0; 2];
            for c in 0..2 {
                mu[c] = cop[c][i];
                cum[c] += latent(h + 1, c);
                v[c] = cum[c] + self.model.obs_noise_var[c];
            }
            total += self.cost.expected_diag(mu, v);
        }
        total / self.horizon as f64
    }
}

/// The screening subsets of an evaluator's outputs, handed on to the next decision's
/// ([`StateEvaluator::into_screens`], [`StateEvaluator::reusing`]). Any subset bounds the
/// variance, so which one is used changes only how many candidates need the exact solve,
/// never a cost or the chosen action; a subset is kept while its rows carry at least
/// [`REUSE_COVERAGE`] of what the best subset for the new state would (the sum of the
/// state half over its rows), which saves the subset's kernel block and factor.
#[derive(Debug, Clone)]
pub struct Screens(Vec<Option<Screen>>);

/// See [`Screens`].
pub const REUSE_COVERAGE: f64 = 0.9;

/// Whether `screen`'s rows carry at least [`REUSE_COVERAGE`] of the largest state factors'
/// sum over as many rows.
fn covers(screen: &Screen, state_factor: &[f64]) -> bool {
    let kept: f64 = screen.rows.iter().map(|&i| state_factor[i]).sum();
    let mut sorted = state_factor.to_vec();
    let k = screen.rows.len().min(sorted.len());
    if k == 0 {
        return false;
    }
    sorted.select_nth_unstable_by(k - 1, |a, b| b.total_cmp(a));
    let best: f64 = sorted[..k].iter().sum();
    kept >= REUSE_COVERAGE * best
}

/// The [`SCREEN_POINTS`] rows with the largest state factor and the Cholesky factor of
/// their K_y block (same kernel, noise and jitter as the full factor).
fn screen_subset(gp: &ExactGp, state_factor: &[f64]) -> Option<Screen> {
    let n = state_factor.len();
    if n <= SCREEN_POINTS {
        return None;
    }
    let mut order: Vec<usize> = (0..n).collect();
    // The largest first, the lower index first on a tie: a total order, so the subset is
    // the one a full sort would give.
    order.select_nth_unstable_by(SCREEN_POINTS - 1, |&a, &b| {
        state_factor[b].total_cmp(&state_factor[a]).then(a.cmp(&b))
    });
    let mut rows = order[..SCREEN_POINTS].to_vec();
    rows.sort_unstable();
    let zs = crate::gp::sparse::select_rows(gp.scaled_inputs().as_ref(), &rows);
    let kf = gp.hyper.gram_lower_scaled(zs.as_ref());
    let sn2 = gp.hyper.noise_var();
    let shift: Vec<f64> = rows
        .iter()
        .map(|&i| sn2 + gp.extra_noise.get(i).copied().unwrap_or(0.0) + gp.jitter)
        .collect();
    let chol = linalg::cholesky_shifted(kf.as_ref(), &shift).ok()?;
    // A subset that needed jitter of its own is no longer a marginal of the full model.
    (chol.jitter == 0.0).then_some(Screen { rows, l: chol.l })
}

/// max and min over t in [t_lo, t_hi] of g(t) = √(σ²/t) exp(-d²/(2t)), one CoP
/// coordinate's factor of 1 - E[c] (t = σ_e² + predictive variance; g rises up to t = d²
/// and falls after it).
fn factor_range(s2: f64, d2: f64, t_lo: f64, t_hi: f64) -> (f64, f64) {
    let g = |t: f64| (s2 / t).sqrt() * libm::exp(-0.5 * d2 / t);
    let peak = g(d2.clamp(t_lo, t_hi));
    (peak, g(t_lo).min(g(t_hi)))
}

/// What a screened batch must report of its least candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeastCost {
    /// Its exact expected cost (a later comparison uses it).
    Exact,
    /// An upper bound suffices when the bounds alone show it is the least and beats the
    /// incumbent: only the choice matters (the search's last batch).
    BoundSuffices,
}

impl StateEvaluator<'_> {
    /// The screening subsets, for the next decision's evaluator on the same layer 2.
    pub fn into_screens(self) -> Screens {
        let parts = self.parts.unwrap_or_default();
        Screens(parts.into_iter().map(|p| p.screen).collect())
    }

    /// Candidates solved exactly so far (each for both CoP outputs): what the screening
    /// left to do.
    pub fn exact_solves(&self) -> usize {
        self.exact_solves.get()
    }

    /// The candidates that get the exact solve, given the bounds [lo, hi] of every one:
    /// those whose lower bound does not exceed the least upper bound nor the incumbent.
    /// `None` when none is left, or when one is left that the bounds alone show to be the
    /// least and below the incumbent and `least` lets it keep its upper bound (written into
    /// `lo`; every other lower bound exceeds it by more than 1e-12).
    fn to_solve(
        &self,
        lo: &mut [f64],
        hi: &[f64],
        incumbent: f64,
        least: LeastCost,
    ) -> Option<Vec<usize>> {
        let min_hi = hi.iter().copied().fold(f64::INFINITY, f64::min);
        let threshold = min_hi.min(incumbent);
        let keep: Vec<usize> = (0..lo.len())
            .filter(|&j| lo[j] <= threshold + 1e-12)
            .collect();
        match keep.as_slice() {
            [] => None,
            [j] if least == LeastCost::BoundSuffices && hi[*j] < incumbent => {
                lo[*j] = hi[*j];
                None
            }
            _ => {
                self.exact_solves.set(self.exact_solves.get() + keep.len());
                Some(keep)
            }
        }
    }

    /// As [`Self::expected_costs`] for the candidates that can be the batch's least and
    /// beat `incumbent` (the least cost found before; infinite: none) (module doc); every
    /// other candidate gets a lower bound on its cost that exceeds the batch's least exact
    /// cost or the incumbent. Where the batch beats the incumbent, its least entry is exact
    /// and at the same index as in [`Self::expected_costs`] (ties within 1e-12 aside).
    pub fn screened_costs(
        &self,
        actions: MatRef<'_, f64>,
        incumbent: f64,
        least: LeastCost,
    ) -> Vec<f64> {
        let m = actions.nrows();
        let Some(parts) = &self.parts else {
            return self.expected_costs(actions);
        };
        if m == 0 {
            return Vec::new();
        }
        if self.horizon > 1 {
            return self.screened_over_horizon(parts, actions, incumbent, least);
        }
        let s2 = self.cost.sigma_m * self.cost.sigma_m;
        let mut ks = Vec::with_capacity(2);
        let mut mean = [vec![0.0; m], vec![0.0; m]];
        let mut upper = [vec![0.0; m], vec![0.0; m]];
        for (c, part) in parts.iter().enumerate() {
            let k = self.cross(c, part, actions);
            part.means_of(&k, &mut mean[c]);
            part.var_upper_into(&k, &mut upper[c]);
            ks.push(k);
        }
        let mut lo = vec![0.0; m];
        let mut hi = vec![0.0; m];
        for j in 0..m {
            let (mut max_prod, mut min_prod) = (1.0, 1.0);
            for c in 0..2 {
                let d = self.state[COP_DIMS[c]] + mean[c][j] - self.cost.target_m[c];
                let t_lo = s2 + self.model.obs_noise_var[c];
                let t_hi = t_lo + upper[c][j];
                let (g_max, g_min) = factor_range(s2, d * d, t_lo, t_hi);
                max_prod *= g_max;
                min_prod *= g_min;
            }
            lo[j] = 1.0 - max_prod;
            hi[j] = 1.0 - min_prod;
        }
        let Some(keep) = self.to_solve(&mut lo, &hi, incumbent, least) else {
            return lo;
        };
        let mut var = [vec![0.0; keep.len()], vec![0.0; keep.len()]];
        for (c, part) in parts.iter().enumerate() {
            if keep.is_empty() {
                break;
            }
            let mut kk = ks[c].columns(&keep);
            part.exact_var_into(kk.as_mut(), &mut var[c]);
        }
        let mut out = lo;
        for (r, &j) in keep.iter().enumerate() {
            let mut mu = [0.0; 2];
            let mut v = [0.0; 2];
            for c in 0..2 {
                mu[c] = self.state[COP_DIMS[c]] + mean[c][j];
                v[c] = var[c][r] + self.model.obs_noise_var[c];
            }
            out[j] = self.cost.expected_diag(mu, v);
        }
        out
    }

    /// [`Self::screened_costs`] for H > 1: every step's term bounded (module doc), the
    /// candidates that can win solved exactly at every step.
    fn screened_over_horizon(
        &self,
        parts: &[OutputPart<'_>],
        actions: MatRef<'_, f64>,
        incumbent: f64,
        least: LeastCost,
    ) -> Vec<f64> {
        let m = actions.nrows();
        let s2 = self.cost.sigma_m * self.cost.sigma_m;
        // Per step (index h - 1), upper bounds on the latent variances.
        let mut upper = vec![[vec![0.0; m], vec![0.0; m]]; self.horizon];
        let rollout = self.roll_out(parts, actions, |h, c, part, k| {
            part.var_upper_rows(k, &mut upper[h - 1][c]);
        });
        let mut lo = vec![0.0; m];
        let mut hi = vec![0.0; m];
        for j in 0..m {
            // Each step's term lies in [1 - Π max g, 1 - Π min g], its variance in
            // [noise, noise + the bounds summed so far]; the mean of the terms in the mean.
            let (mut lo_sum, mut hi_sum) = (0.0, 0.0);
            let mut cum = [0.0; 2];
            for (h, cop) in rollout.cop.iter().enumerate() {
                let (mut max_prod, mut min_prod) = (1.0, 1.0);
                for c in 0..2 {
                    let d = cop[c][j] - self.cost.target_m[c];
                    cum[c] += upper[h][c][j];
                    let t_lo = s2 + self.model.obs_noise_var[c];
                    let (g_max, g_min) = factor_range(s2, d * d, t_lo, t_lo + cum[c]);
                    max_prod *= g_max;
                    min_prod *= g_min;
                }
                lo_sum += 1.0 - max_prod;
                hi_sum += 1.0 - min_prod;
            }
            lo[j] = lo_sum / self.horizon as f64;
            hi[j] = hi_sum / self.horizon as f64;
        }
        let Some(keep) = self.to_solve(&mut lo, &hi, incumbent, least) else {
            return lo;
        };
        let mut out = lo;
        // The kept candidates' exact latent variances, per step (index h - 1).
        let var: Vec<[Vec<f64>; 2]> = rollout
            .inputs
            .iter()
            .map(|x| {
                let xk = Mat::from_fn(keep.len(), x.ncols(), |r, j| x[(keep[r], j)]);
                let mut step = [vec![0.0; keep.len()], vec![0.0; keep.len()]];
                for (c, part) in parts.iter().enumerate() {
                    let mut k = part.cross_at(xk.as_ref(), self.norm());
                    part.exact_var_into(k.as_mut(), &mut step[c]);
                }
                step
            })
            .collect();
        for (r, &j) in keep.iter().enumerate() {
            out[j] = self.horizon_cost(&rollout, j, |h, c| var[h - 1][c][r]);
        }
        out
    }
}

impl OutputPart<'_> {
    /// K*ᵀ (n×m) for whole inputs (s, a) in the rows of `inputs` (raw units, normalised
    /// by `norm`), as the generic prediction computes it.
    fn cross_at(&self, inputs: MatRef<'_, f64>, norm: &Normalisation) -> Mat<f64> {
        let zs = self.gp.hyper.scale(norm.apply(inputs).as_ref());
        self.gp
            .hyper
            .cross_scaled(self.gp.scaled_inputs().as_ref(), zs.as_ref())
    }

    /// K*ᵀ (n×m) for the candidates in the rows of `actions`.
    fn cross(&self, actions: MatRef<'_, f64>, sd: usize) -> Mat<f64> {
        let (m, ad) = (actions.nrows(), actions.ncols());
        let z = self.gp.scaled_inputs();
        let n = z.nrows();
        let train_sq = row_sq_norms(z.as_ref().subcols(sd, ad));
        let zc = Mat::from_fn(m, ad, |i, j| {
            (actions[(i, j)] - self.shift[j]) / self.std[j] * self.inv_lengthscale[j]
        });
        let cand_sq = row_sq_norms(zc.as_ref());
        // K*ᵀ (n×m): action dot products, then kernel values times the state half.
        let mut k = Mat::<f64>::zeros(n, m);
        matmul(
            k.as_mut(),
            Accum::Replace,
            z.as_ref().subcols(sd, ad),
            zc.transpose(),
            1.0,
            Par::Seq,
        );
        for j in 0..m {
            exp_of_dot_products_scaled(
                k.col_as_slice_mut(j),
                &train_sq,
                cand_sq[j],
                &self.state_factor,
            );
        }
        k
    }

    /// Raw-unit means K*ᵀα.
    fn mean_into(&self, k: &Mat<f64>, mean: &mut [f64]) {
        let m = k.ncols();
        let mut mean_col = Mat::<f64>::zeros(m, 1);
        matmul(
            mean_col.as_mut(),
            Accum::Replace,
            k.transpose(),
            linalg::column(self.gp.alpha()).as_ref(),
            1.0,
            Par::Seq,
        );
        for (j, mu) in mean.iter_mut().enumerate() {
            *mu = mean_col[(j, 0)] * self.target_std + self.target_mean;
        }
    }

    /// Raw-unit latent variances from K*ᵀ (overwritten): one solve of all its columns,
    /// v = L⁻¹K*, var = σ_f² - |v|².
    fn exact_var_into(&self, mut k: faer::MatMut<'_, f64>, var: &mut [f64]) {
        linalg::solve_lower(self.gp.factor_l(), k.as_mut());
        let sf2 = self.gp.hyper.signal_var();
        let s2 = self.target_std * self.target_std;
        for (j, v) in var.iter_mut().enumerate() {
            let q: f64 = (0..k.nrows()).map(|i| k[(i, j)] * k[(i, j)]).sum();
            *v = (sf2 - q).max(0.0) * s2;
        }
    }

    /// Raw-unit means K*ᵀα of a batch's cross-covariance.
    fn means_of(&self, k: &Cross<'_>, mean: &mut [f64]) {
        match k {
            Cross::Dense(k) => self.mean_into(k, mean),
            Cross::Factored(f) => {
                for (mu, v) in mean.iter_mut().zip(f.means(self.gp.alpha())) {
                    *mu = v * self.target_std + self.target_mean;
                }
            }
        }
    }

    /// [`Self::var_upper_rows`] of a batch's cross-covariance.
    fn var_upper_into(&self, k: &Cross<'_>, var: &mut [f64]) {
        match k {
            Cross::Dense(k) => self.var_upper_rows(k, var),
            Cross::Factored(f) => {
                let rows = self.screen.as_ref().map(|s| f.rows(&s.rows));
                self.var_upper_from(rows, var)
            }
        }
    }

    /// Raw-unit upper bounds on the latent variances from the subset S (module doc);
    /// the prior variance σ_f² without a subset.
    fn var_upper_rows(&self, k: &Mat<f64>, var: &mut [f64]) {
        let rows = self
            .screen
            .as_ref()
            .map(|s| Mat::from_fn(s.rows.len(), k.ncols(), |r, j| k[(s.rows[r], j)]));
        self.var_upper_from(rows, var)
    }

    /// The bounds from K*ᵀ's rows of S (`None`: no subset).
    fn var_upper_from(&self, rows: Option<Mat<f64>>, var: &mut [f64]) {
        let sf2 = self.gp.hyper.signal_var();
        let s2 = self.target_std * self.target_std;
        let (Some(screen), Some(mut ks)) = (&self.screen, rows) else {
            var.fill(sf2 * s2);
            return;
        };
        linalg::solve_lower(screen.l.as_ref(), ks.as_mut());
        for (j, v) in var.iter_mut().enumerate() {
            let q: f64 = ks.col_as_slice(j).iter().map(|v| v * v).sum();
            // Slack for rounding: a bound a little loose is still a bound.
            *v = ((sf2 - q).max(0.0) + 1e-9 * sf2) * s2;
        }
    }
}
