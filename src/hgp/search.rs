//! The search for the action of least expected cost over the discrete action space
//! (L levels per dimension, L^10 combinations: 11^10 by default), for one state:
//!
//! 1. the zero action, the warm start (if any) and every single-joint move;
//! 2. coordinate descent over levels from the best of those (each sweep tries every level
//!    of every dimension with the others fixed; stops when a sweep changes nothing);
//! 3. a cross-entropy refinement: per-dimension categorical distributions over levels,
//!    started peaked at the coordinate-descent optimum, updated towards the elites.
//!
//! The last iteration's elites give the Gaussian N(μ_A, σ_A) of the action table (the
//! reduced action range); the best action seen is returned too. All candidates of a step
//! are evaluated in one batch: one call of the evaluator with a matrix of actions, which
//! [`super::batch::StateEvaluator`] answers with one cross-covariance product and one
//! triangular solve.

use faer::{Mat, MatRef};
use rand::RngExt;

pub use super::batch::LeastCost;

/// Search effort.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSettings {
    /// Levels per dimension (odd).
    pub levels: usize,
    pub sweeps: usize,
    pub cem_iterations: usize,
    pub cem_population: usize,
    pub cem_elites: usize,
    /// The levels span [-range_rad, range_rad].
    pub range_rad: f64,
    /// Per action component: searched, or held at 0 (empty: every component searched).
    pub searched: Vec<bool>,
}

impl SearchSettings {
    pub fn from_config(c: &super::config::HgpConfig) -> SearchSettings {
        SearchSettings {
            range_rad: c.search_range_rad(),
            levels: c.action_levels,
            sweeps: c.search_sweeps,
            cem_iterations: c.cem_iterations,
            cem_population: c.cem_population,
            cem_elites: c.cem_elites,
            searched: c.searched_mask(crate::task::layout::ACTION_DIM),
        }
    }

    /// Whether the search moves component `d`.
    fn searches(&self, d: usize) -> bool {
        self.searched.get(d).copied().unwrap_or(true)
    }
}

/// What the search found for one state.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchResult {
    /// Least expected cost action seen (rad).
    pub best_rad: Vec<f64>,
    pub best_cost: f64,
    /// The search had one batch, whose evaluator may have answered the least with an upper
    /// bound on its cost (exact with the reference evaluators).
    pub best_cost_is_bound: bool,
    /// Mean and standard deviation of the final elites (rad).
    pub mean_rad: Vec<f64>,
    pub std_rad: Vec<f64>,
    /// Expected cost at `mean_rad`.
    pub mean_cost: f64,
    pub evaluations: usize,
    /// Candidates a screening evaluator solved exactly (set by its caller; 0 here).
    pub exact_solves: usize,
}

/// The value (rad) of level `k` of `levels` evenly spaced in [-range, range].
pub fn level_value(k: usize, levels: usize, range_rad: f64) -> f64 {
    -range_rad + 2.0 * range_rad * k as f64 / (levels - 1) as f64
}

/// The nearest level to a value (rad), clamped into range.
pub fn nearest_level(value: f64, levels: usize, range_rad: f64) -> usize {
    let t = (value + range_rad) / (2.0 * range_rad) * (levels - 1) as f64;
    if t.is_finite() {
        (t.round().max(0.0) as usize).min(levels - 1)
    } else {
        levels / 2
    }
}

fn values(levels_idx: &[usize], levels: usize, range_rad: f64) -> Vec<f64> {
    levels_idx
        .iter()
        .map(|&k| level_value(k, levels, range_rad))
        .collect()
}

/// The actions of a batch of level vectors, one row each (rad).
fn action_rows(cands: &[Vec<usize>], action_dim: usize, levels: usize, range_rad: f64) -> Mat<f64> {
    Mat::from_fn(cands.len(), action_dim, |i, j| {
        level_value(cands[i][j], levels, range_rad)
    })
}

/// `evaluate` for the reference path: a batch as one `Vec` per action.
pub fn rows_to_vecs(actions: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..actions.nrows())
        .map(|i| (0..actions.ncols()).map(|j| actions[(i, j)]).collect())
        .collect()
}

/// Searches for the least-cost action. `evaluate` maps a batch of actions (rad, one per
/// row), the least cost found so far (the incumbent; infinite while there is none or
/// when every cost matters, as in the cross-entropy step) and what the batch's least must
/// report to their expected costs. It may answer a candidate that cannot beat the
/// incumbent, or the batch's least, with a lower bound above them instead
/// ([`super::batch::StateEvaluator::screened_costs`]): the search only compares costs with
/// strict `<`, so it chooses the same action. Where the batch is the search's only one (no
/// sweep, no cross-entropy step), it is told [`LeastCost::BoundSuffices`]: the least may
/// then report an upper bound on its cost below every other answer, and `best_cost` is
/// that bound (`best_cost_is_bound`).
pub fn search_action<F>(
    mut evaluate: F,
    action_dim: usize,
    settings: &SearchSettings,
    warm_start_rad: Option<&[f64]>,
    rng: &mut crate::seeding::Rng,
) -> SearchResult
where
    F: FnMut(MatRef<'_, f64>, f64, LeastCost) -> Vec<f64>,
{
    let (levels, range) = (settings.levels, settings.range_rad);
    let mid = levels / 2;
    let mut evaluations = 0;
    let only_batch = settings.sweeps == 0 && settings.cem_iterations == 0;
    let mut eval = |cands: &[Vec<usize>], incumbent: f64, least: LeastCost| -> Vec<f64> {
        evaluations += cands.len();
        evaluate(
            action_rows(cands, action_dim, levels, range).as_ref(),
            incumbent,
            least,
        )
        .into_iter()
        .map(|c| if c.is_finite() { c } else { f64::INFINITY })
        .collect()
    };
    let mut best: (f64, Vec<usize>) = (f64::INFINITY, vec![mid; action_dim]);
    let consider = |best: &mut (f64, Vec<usize>), cands: &[Vec<usize>], costs: &[f64]| {
        for (c, &cost) in cands.iter().zip(costs) {
            if cost < best.0 {
                *best = (cost, c.clone());
            }
        }
    };

    // 1. Zero action, warm start, single-joint moves.
    let mut cands = vec![vec![mid; action_dim]];
    if let Some(w) = warm_start_rad {
        cands.push(w.iter().map(|&v| nearest_level(v, levels, range)).collect());
    }
    for d in (0..action_dim).filter(|&d| settings.searches(d)) {
        for k in (0..levels).filter(|&k| k != mid) {
            let mut c = vec![mid; action_dim];
            c[d] = k;
            cands.push(c);
        }
    }
    let first_least = if only_batch {
        LeastCost::BoundSuffices
    } else {
        LeastCost::Exact
    };
    let costs = eval(&cands, f64::INFINITY, first_least);
    consider(&mut best, &cands, &costs);

    // 2. Coordinate descent (the current best itself is not re-evaluated: it cannot
    // strictly beat itself).
    for _ in 0..settings.sweeps {
        let before = best.1.clone();
        for d in (0..action_dim).filter(|&d| settings.searches(d)) {
            let cands: Vec<Vec<usize>> = (0..levels)
                .filter(|&k| k != best.1[d])
                .map(|k| {
                    let mut c = best.1.clone();
                    c[d] = k;
                    c
                })
                .collect();
            let costs = eval(&cands, best.0, LeastCost::Exact);
            consider(&mut best, &cands, &costs);
        }
        if best.1 == before {
            break;
        }
    }

    // 3. Cross-entropy refinement (its elites define N(μ_A, σ_A)).
    // An unsearched component keeps all its mass on 0 (its draws still consume the
    // stream, so a search of every component is unchanged).
    let mut probs: Vec<Vec<f64>> = (0..action_dim)
        .map(|d| {
            if !settings.searches(d) {
                let mut p = vec![0.0; levels];
                p[mid] = 1.0;
                return p;
            }
            let mut p = vec![0.4 / (levels - 1) as f64; levels];
            p[best.1[d]] = 0.6;
            p
        })
        .collect();
    let mut elites: Vec<Vec<usize>> = vec![best.1.clone()];
    for _ in 0..settings.cem_iterations {
        let mut pop: Vec<Vec<usize>> = vec![best.1.clone()];
        while pop.len() < settings.cem_population {
            pop.push(probs.iter().map(|p| sample_categorical(p, rng)).collect());
        }
        let costs = eval(&pop, f64::INFINITY, LeastCost::Exact);
        consider(&mut best, &pop, &costs);
        let mut order: Vec<usize> = (0..pop.len()).collect();
        order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]).then(a.cmp(&b)));
        elites = order
            .iter()
            .take(settings.cem_elites)
            .map(|&i| pop[i].clone())
            .collect();
        for d in (0..action_dim).filter(|&d| settings.searches(d)) {
            let mut freq = vec![0.0; levels];
            for e in &elites {
                freq[e[d]] += 1.0 / elites.len() as f64;
            }
            for k in 0..levels {
                probs[d][k] = 0.3 * probs[d][k] + 0.7 * freq[k] + 1e-3;
            }
            let total: f64 = probs[d].iter().sum();
            probs[d].iter_mut().for_each(|p| *p /= total);
        }
    }
    let elite_vals: Vec<Vec<f64>> = elites.iter().map(|e| values(e, levels, range)).collect();
    let n_el = elite_vals.len() as f64;
    let mean_rad: Vec<f64> = (0..action_dim)
        .map(|d| elite_vals.iter().map(|e| e[d]).sum::<f64>() / n_el)
        .collect();
    let std_rad: Vec<f64> = (0..action_dim)
        .map(|d| {
            (elite_vals
                .iter()
                .map(|e| (e[d] - mean_rad[d]).powi(2))
                .sum::<f64>()
                / n_el)
                .sqrt()
        })
        .collect();
    let best_rad = values(&best.1, levels, range);
    // A single elite (no cross-entropy step) is the best action: its cost is known.
    let (mean_cost, extra) = if mean_rad == best_rad {
        (best.0, 0)
    } else {
        let row = Mat::from_fn(1, action_dim, |_, j| mean_rad[j]);
        (
            evaluate(row.as_ref(), f64::INFINITY, LeastCost::Exact)[0],
            1,
        )
    };
    SearchResult {
        best_rad,
        best_cost: best.0,
        best_cost_is_bound: only_batch,
        mean_rad,
        std_rad,
        mean_cost,
        evaluations: evaluations + extra,
        exact_solves: 0,
    }
}

fn sample_categorical(p: &[f64], rng: &mut crate::seeding::Rng) -> usize {
    let u: f64 = rng.random_range(0.0..1.0);
    let mut acc = 0.0;
    for (k, &pk) in p.iter().enumerate() {
        acc += pk;
        if u < acc {
            return k;
        }
    }
    p.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::rng_for;

    #[test]
    fn finds_the_minimum_of_a_separable_quadratic_on_the_grid() {
        let target = [0.06, -0.02, 0.0, 0.1, -0.1, 0.04, -0.08, 0.02, 0.0, -0.04];
        let f = |acts: MatRef<'_, f64>, _incumbent: f64, _least: LeastCost| -> Vec<f64> {
            rows_to_vecs(acts)
                .iter()
                .map(|a| a.iter().zip(&target).map(|(x, t)| (x - t).powi(2)).sum())
                .collect()
        };
        let settings = SearchSettings {
            levels: 11,
            sweeps: 3,
            cem_iterations: 4,
            cem_population: 32,
            cem_elites: 4,
            range_rad: 0.1,
            searched: Vec::new(),
        };
        let r = search_action(f, 10, &settings, None, &mut rng_for(1, &[0]));
        for d in 0..10 {
            assert!(
                (r.best_rad[d] - target[d]).abs() < 1e-12,
                "dim {d}: {:?}",
                r.best_rad
            );
            assert!((r.mean_rad[d] - target[d]).abs() <= 0.02 + 1e-12);
        }
        assert!(r.best_cost < 1e-20);
        assert_eq!(nearest_level(0.0, 11, 0.1), 5);
        assert_eq!(nearest_level(0.5, 11, 0.1), 10);
        assert_eq!(nearest_level(f64::NAN, 11, 0.1), 5);
        assert_eq!(nearest_level(0.012, 7, 0.03), 4);
        assert!((level_value(6, 7, 0.03) - 0.03).abs() < 1e-15);
    }

    #[test]
    fn an_unsearched_joint_stays_at_zero_while_the_others_are_found() {
        // The cost would pull every joint away from 0; joints 1 and 3 are not searched.
        let target = [0.06, -0.08, 0.0, 0.1, -0.1];
        let f = |acts: MatRef<'_, f64>, _incumbent: f64, _least: LeastCost| -> Vec<f64> {
            rows_to_vecs(acts)
                .iter()
                .map(|a| a.iter().zip(&target).map(|(x, t)| (x - t).powi(2)).sum())
                .collect()
        };
        let settings = SearchSettings {
            levels: 11,
            sweeps: 3,
            cem_iterations: 4,
            cem_population: 32,
            cem_elites: 4,
            range_rad: 0.1,
            searched: vec![true, false, true, false, true],
        };
        let r = search_action(f, 5, &settings, None, &mut rng_for(1, &[0]));
        for d in 0..5 {
            let want = if settings.searched[d] { target[d] } else { 0.0 };
            assert!((r.best_rad[d] - want).abs() < 1e-12, "{:?}", r.best_rad);
            assert!((r.mean_rad[d] - want).abs() <= 0.02 + 1e-12);
        }
        assert_eq!((r.mean_rad[1], r.std_rad[1], r.std_rad[3]), (0.0, 0.0, 0.0));
    }
}
