//! The fitting pipeline of `naohrl fit-hgp` as a library function on [`Transitions`]:
//! hold-out split, layer 1, hold-out accuracy, representative states (k-means), layer 2,
//! and the initial control inputs (the action table).

use faer::Mat;
use rand::RngExt;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::action_table::{ActionTable, ActionTableRow};
use super::batch::{LevelTables, StateEvaluator};
use super::config::HgpConfig;
use super::cost::CopCost;
use super::model::{HierarchicalGp, COP_DIMS};
use super::sampling::kmeans_nearest;
use super::search::{level_value, search_action, SearchResult, SearchSettings};
use super::HgpError;
use crate::dataset::Transitions;
use crate::gp::model::Normalisation;
use crate::gp::sparse::random_subset;
use crate::gp::{FitReport, GpModel};
use crate::seeding::{rng_for, stream};
use crate::task::Foot;

/// Hold-out accuracy of layer 1 for one state dimension, beside the "no change" predictor
/// (s_{t+1} = s_t). MSLL: mean standardised log loss (Rasmussen & Williams 2.5), the mean
/// negative log predictive density minus that of a Gaussian with the training targets'
/// mean and variance; for "no change" the predictive is N(s_t, mean squared training
/// change). Lower is better; 0 is the trivial Gaussian.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputAccuracy {
    pub name: String,
    pub rmse: f64,
    pub rmse_no_change: f64,
    pub msll: f64,
    pub msll_no_change: f64,
}

/// Everything `fit_hgp` produced.
#[derive(Debug, Clone)]
pub struct HgpFit {
    pub model: HierarchicalGp,
    pub table: ActionTable,
    /// Per state dimension (empty if nothing was held out).
    pub holdout: Vec<OutputAccuracy>,
    pub layer1_reports: Vec<FitReport>,
    pub layer2_reports: Vec<FitReport>,
    pub train_points: usize,
    pub holdout_points: usize,
    /// Action-search evaluations over all representative states.
    pub search_evaluations: usize,
    /// The window model the table came from (`hgp.window_steps` > 0).
    pub window: Option<super::window::WindowReport>,
}

fn check_transitions(t: &Transitions) -> Result<(), HgpError> {
    if t.is_empty() {
        return Err(HgpError::Data("the dataset has no transitions".into()));
    }
    let n = t.len();
    let (sd, ad) = (t.state_dim, t.action_dim);
    if sd < 2 || ad == 0 {
        return Err(HgpError::Data(format!(
            "state dimension {sd} (needs the CoP first) / action dimension {ad}"
        )));
    }
    if t.states.len() != n * sd || t.next_states.len() != n * sd || t.actions.len() != n * ad {
        return Err(HgpError::Data(
            "array lengths do not match the dimensions".into(),
        ));
    }
    for i in 0..n {
        let row = t.state(i).iter().chain(t.action(i)).chain(t.next_state(i));
        if row.into_iter().any(|v| !v.is_finite()) {
            return Err(HgpError::Data(format!(
                "transition {i} has a non-finite value"
            )));
        }
    }
    Ok(())
}

/// Layer 1 inputs [s, a] and targets s' - s for the listed transitions.
fn layer1_data(t: &Transitions, rows: &[usize]) -> (Mat<f64>, Mat<f64>) {
    let (sd, ad) = (t.state_dim, t.action_dim);
    let x = Mat::from_fn(rows.len(), sd + ad, |i, j| {
        let r = rows[i];
        if j < sd {
            t.state(r)[j]
        } else {
            t.action(r)[j - sd]
        }
    });
    let y = Mat::from_fn(rows.len(), sd, |i, j| {
        let r = rows[i];
        t.next_state(r)[j] - t.state(r)[j]
    });
    (x, y)
}

fn nlpd(y: f64, mean: f64, var: f64) -> f64 {
    let v = var.max(1e-300);
    0.5 * (2.0 * std::f64::consts::PI * v).ln() + 0.5 * (y - mean).powi(2) / v
}

fn holdout_accuracy(
    layer1: &GpModel,
    train_y: &Mat<f64>,
    x: &Mat<f64>,
    y: &Mat<f64>,
    names: &[String],
) -> Vec<OutputAccuracy> {
    let n = y.nrows();
    let preds = layer1.predict_all(x.as_ref());
    (0..y.ncols())
        .map(|k| {
            let nt = train_y.nrows() as f64;
            let m_tr = (0..train_y.nrows()).map(|i| train_y[(i, k)]).sum::<f64>() / nt;
            let v_tr = ((0..train_y.nrows())
                .map(|i| (train_y[(i, k)] - m_tr).powi(2))
                .sum::<f64>()
                / nt)
                .max(1e-300);
            let ms_tr = ((0..train_y.nrows())
                .map(|i| train_y[(i, k)].powi(2))
                .sum::<f64>()
                / nt)
                .max(1e-300);
            let noise = layer1.noise_var(k);
            let (mut se, mut se0, mut ll, mut ll0) = (0.0, 0.0, 0.0, 0.0);
            for i in 0..n {
                let yi = y[(i, k)];
                let (mu, var) = (preds[k].mean[i], preds[k].var[i] + noise);
                se += (yi - mu).powi(2);
                se0 += yi * yi;
                let trivial = nlpd(yi, m_tr, v_tr);
                ll += nlpd(yi, mu, var) - trivial;
                ll0 += nlpd(yi, 0.0, ms_tr) - trivial;
            }
            let nf = n as f64;
            OutputAccuracy {
                name: names.get(k).cloned().unwrap_or_else(|| format!("s{k}")),
                rmse: (se / nf).sqrt(),
                rmse_no_change: (se0 / nf).sqrt(),
                msll: ll / nf,
                msll_no_change: ll0 / nf,
            }
        })
        .collect()
}

/// k-means (k-means++ seeding, Lloyd iterations) on the normalised states; returns the
/// visited state nearest to each centre (distinct), in raw units.
/// The representative states (rows of the dataset nearest to k-means centres), each with
/// the support foot of its transition's next step (the frame the predicted CoP is in).
fn representative_states(
    t: &Transitions,
    rows: &[usize],
    norm: &Normalisation,
    k: usize,
    rng: &mut crate::seeding::Rng,
) -> Vec<(Vec<f64>, Foot)> {
    let sd = t.state_dim;
    let sample: Vec<usize> = if rows.len() > 5000 {
        random_subset(rows.len(), 5000, rng)
            .into_iter()
            .map(|i| rows[i])
            .collect()
    } else {
        rows.to_vec()
    };
    let pts: Vec<Vec<f64>> = sample
        .iter()
        .map(|&r| {
            (0..sd)
                .map(|j| (t.state(r)[j] - norm.mean[j]) / norm.std[j])
                .collect()
        })
        .collect();
    let chosen = kmeans_nearest(&pts, k, rng);
    chosen
        .iter()
        .map(|&i| (t.state(sample[i]).to_vec(), t.support_foot[sample[i]]))
        .collect()
}

/// Fits the hierarchical GP and the action table on a dataset; the cost aims at each
/// support foot's desired CoP with `desired_offset_m` (`task.desired_cop_offset_m`).
pub fn fit_hgp(
    t: &Transitions,
    config: &HgpConfig,
    desired_offset_m: [f64; 2],
    seed: u64,
) -> Result<HgpFit, HgpError> {
    config
        .validate()
        .map_err(|e| HgpError::Data(e.to_string()))?;
    check_transitions(t)?;
    let (sd, ad) = (t.state_dim, t.action_dim);
    let n = t.len();
    let settings = config.model_settings();

    let (hold_rows, train_rows) = split_rows(n, config, seed);

    // Layer 1.
    let (x1, y1) = layer1_data(t, &train_rows);
    let mut rng1 = rng_for(seed, &[stream::FIT_HGP, 1]);
    let (layer1, layer1_reports) =
        GpModel::fit(x1.as_ref(), y1.as_ref(), None, &settings, &mut rng1)?;
    let names = if sd == crate::task::layout::STATE_DIM {
        crate::task::layout::state_names()
    } else {
        (0..sd).map(|i| format!("s{i}")).collect()
    };
    let holdout = if hold_rows.is_empty() {
        Vec::new()
    } else {
        let (xh, yh) = layer1_data(t, &hold_rows);
        holdout_accuracy(&layer1, &y1, &xh, &yh, &names)
    };

    // Representative states and candidate actions -> D2.
    let state_norm = Normalisation {
        mean: layer1.input.mean[..sd].to_vec(),
        std: layer1.input.std[..sd].to_vec(),
    };
    let mut rng2 = rng_for(seed, &[stream::FIT_HGP, 2]);
    let reps_with_feet = representative_states(
        t,
        &train_rows,
        &state_norm,
        config.representative_states,
        &mut rng2,
    );
    let (reps, rep_feet): (Vec<Vec<f64>>, Vec<Foot>) = reps_with_feet.into_iter().unzip();
    let x2 = layer2_inputs(&reps, ad, config, seed);
    let p1 = layer1.predict(x2.as_ref(), &COP_DIMS);
    let y2 = Mat::from_fn(x2.nrows(), 2, |i, c| p1[c].mean[i]);
    let v2 = Mat::from_fn(x2.nrows(), 2, |i, c| p1[c].var[i]);
    let mut layer2_settings = settings.clone();
    // Layer 2 stays exact: the controller refits it online.
    layer2_settings.max_exact_points = usize::MAX;
    let mut rng3 = rng_for(seed, &[stream::FIT_HGP, 4]);
    let (layer2, layer2_reports) = GpModel::fit(
        x2.as_ref(),
        y2.as_ref(),
        Some(v2.as_ref()),
        &layer2_settings,
        &mut rng3,
    )?;
    let model = HierarchicalGp {
        state_dim: sd,
        action_dim: ad,
        obs_noise_var: [layer1.noise_var(COP_DIMS[0]), layer1.noise_var(COP_DIMS[1])],
        layer1,
        layer2,
        layer2_x: x2,
        layer2_y: y2,
        layer2_noise: v2,
        representative_states: reps,
        cost: CopCost {
            desired_offset_m,
            sigma_m: config.cost_sigma_m,
            horizon_steps: config.cost_horizon_steps,
        },
    };

    let (table, search_evaluations, window) = if config.window_steps > 0 {
        let (table, report, evaluations) =
            super::window::window_table(t, &model.representative_states, &rep_feet, config, seed)?;
        (table, evaluations, Some(report))
    } else {
        let (table, evaluations) = initial_inputs(&model, &rep_feet, config, seed);
        (table, evaluations, None)
    };
    Ok(HgpFit {
        window,
        model,
        table,
        holdout,
        layer1_reports,
        layer2_reports,
        train_points: train_rows.len(),
        holdout_points: hold_rows.len(),
        search_evaluations,
    })
}

/// The hold-out rows and layer 1's training rows (capped at `hgp.max_transitions`, in
/// dataset order), from a seeded shuffle.
fn split_rows(n: usize, config: &HgpConfig, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut rng = rng_for(seed, &[stream::FIT_HGP, 0]);
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let n_hold = if n >= 20 {
        (config.holdout_fraction * n as f64).floor() as usize
    } else {
        0
    };
    let hold_rows: Vec<usize> = order[..n_hold].to_vec();
    let mut train_rows: Vec<usize> = order[n_hold..].to_vec();
    train_rows.truncate(config.max_transitions);
    train_rows.sort_unstable();
    (hold_rows, train_rows)
}

/// Layer 2's inputs D2: each representative state with no action, then
/// `hgp.candidate_actions` random level actions.
fn layer2_inputs(reps: &[Vec<f64>], ad: usize, config: &HgpConfig, seed: u64) -> Mat<f64> {
    let (levels, range) = (config.action_levels, config.search_range_rad());
    let searched = config.searched_mask(ad);
    let mut x2_rows: Vec<Vec<f64>> = Vec::new();
    for (i, s) in reps.iter().enumerate() {
        let mut r = rng_for(seed, &[stream::FIT_HGP, 3, i as u64]);
        for j in 0..=config.candidate_actions {
            // The zero action draws nothing; every other component draws, so that the
            // stream does not depend on the searched joints (an unsearched one is then 0, as
            // the search holds it) and is the one fit-hgp drew before they existed.
            let a: Vec<f64> = (0..ad)
                .map(|d| {
                    if j == 0 {
                        return 0.0;
                    }
                    let value = level_value(r.random_range(0..levels), levels, range);
                    if searched[d] {
                        value
                    } else {
                        0.0
                    }
                })
                .collect();
            x2_rows.push(s.iter().chain(&a).copied().collect());
        }
    }
    let width = reps.first().map_or(0, Vec::len) + ad;
    Mat::from_fn(x2_rows.len(), width, |i, j| x2_rows[i][j])
}

/// The initial control inputs: one action search per representative state, in parallel;
/// the table and the expected-cost evaluations it took.
fn initial_inputs(
    model: &HierarchicalGp,
    rep_feet: &[Foot],
    config: &HgpConfig,
    seed: u64,
) -> (ActionTable, usize) {
    let (sd, ad) = (model.state_dim, model.action_dim);
    let search = SearchSettings::from_config(config);
    let tables = LevelTables::new(model, search.levels, search.range_rad);
    let results: Vec<_> = model
        .representative_states
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let mut r = rng_for(seed, &[stream::FIT_HGP, 5, i as u64]);
            let evaluator = StateEvaluator::with_tables(model, s, rep_feet[i], tables.as_ref());
            search_action(
                |acts, _, _| evaluator.expected_costs(acts),
                ad,
                &search,
                None,
                &mut r,
            )
        })
        .collect();
    table_from_searches(sd, ad, &model.representative_states, &results, rep_feet)
}

/// The action table of one search per representative state (N(μ_A, σ_A) from each
/// search's elites), and the evaluations the searches took.
pub(super) fn table_from_searches(
    state_dim: usize,
    action_dim: usize,
    states: &[Vec<f64>],
    results: &[SearchResult],
    feet: &[Foot],
) -> (ActionTable, usize) {
    let table = ActionTable {
        state_dim,
        action_dim,
        rows: states
            .iter()
            .zip(results)
            .zip(feet)
            .map(|((s, r), &foot)| ActionTableRow {
                state: s.clone(),
                mean_rad: r.mean_rad.clone(),
                std_rad: r.std_rad.clone(),
                expected_cost: r.mean_cost,
                support_foot: foot,
                platform_pitch_rad: None,
            })
            .collect(),
    };
    (table, results.iter().map(|r| r.evaluations).sum())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Layer 2's candidates as fit-hgp drew them before `hgp.searched_joints` existed: the
    /// zero action, then `candidate_actions` actions of `ad` draws each. Every stored prior
    /// (and the figures of docs/results.md made from them) depends on this stream.
    #[test]
    fn layer2_candidates_keep_their_stream_and_zero_the_unsearched_joints() {
        let (seed, ad) = (11, 10);
        let reps = vec![vec![0.5, -0.25], vec![1.0, 2.0]];
        let mut config = HgpConfig {
            candidate_actions: 4,
            ..HgpConfig::default()
        };
        let (levels, range) = (config.action_levels, config.search_range_rad());
        let x2 = layer2_inputs(&reps, ad, &config, seed);
        assert_eq!((x2.nrows(), x2.ncols()), (2 * 5, 2 + ad));
        for (i, s) in reps.iter().enumerate() {
            let mut r = rng_for(seed, &[stream::FIT_HGP, 3, i as u64]);
            for j in 0..5 {
                let row = i * 5 + j;
                assert_eq!((x2[(row, 0)], x2[(row, 1)]), (s[0], s[1]));
                for d in 0..ad {
                    let want = if j == 0 {
                        0.0
                    } else {
                        level_value(r.random_range(0..levels), levels, range)
                    };
                    assert_eq!(
                        x2[(row, 2 + d)],
                        want,
                        "state {i}, candidate {j}, joint {d}"
                    );
                }
            }
        }
        // Searching the knees alone keeps their values and zeroes the other joints.
        config.searched_joints = vec!["LKneePitch".into(), "RKneePitch".into()];
        let knees = layer2_inputs(&reps, ad, &config, seed);
        let mask = config.searched_mask(ad);
        assert_eq!(mask.iter().filter(|m| **m).count(), 2);
        for row in 0..x2.nrows() {
            for d in 0..ad {
                let want = if mask[d] { x2[(row, 2 + d)] } else { 0.0 };
                assert_eq!(knees[(row, 2 + d)], want);
            }
        }
    }
}
