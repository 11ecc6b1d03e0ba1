//! The action table from the held windows themselves (`hgp.window_steps`, a departure from
//! the paper): a GP of the mean reward over a window of `k` control steps in which one
//! random action is held, as a function of the state at the window's start and the action,
//! fitted to the collected windows; each representative state's initial input is the
//! action it predicts best.
//!
//! Why: the one-step model loses what a held action does. Its target, the next CoP change,
//! is dominated by the gait's own step-to-step change, and the table's cost propagates the
//! model's mean for H steps. The held window's reward is the quantity the table is for, and
//! on `configs/held-prior.toml`'s data a plain linear fit of it on the ten actions already
//! finds most joints' effects at 2.4–4.4 standard errors (docs/results.md, "A table from
//! the held windows").

use faer::Mat;
use rand::seq::SliceRandom;
use rayon::prelude::*;

use super::action_table::ActionTable;
use super::config::HgpConfig;
use super::search::{search_action, SearchSettings};
use super::HgpError;
use crate::dataset::Transitions;
use crate::gp::{GpModel, ModelSettings};
use crate::seeding::{rng_for, stream};
use crate::task::Foot;

/// Fewest windows a window model is fitted on.
pub const MIN_WINDOWS: usize = 20;

/// How well the window model predicts held-out windows.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowReport {
    pub window_steps: usize,
    pub train_windows: usize,
    pub holdout_windows: usize,
    /// RMSE of the held-out windows' mean reward.
    pub holdout_rmse: f64,
    /// The same, predicting the training windows' mean for every window.
    pub holdout_rmse_mean_only: f64,
    pub lml: f64,
}

/// Start rows of the complete windows: `k` consecutive rows of one episode holding one
/// action, starting at a step that is a multiple of `k` (where the collection draws).
pub fn window_starts(t: &Transitions, k: usize) -> Vec<usize> {
    let continues = |j: usize| {
        t.episode[j] == t.episode[j - 1]
            && t.step[j] == t.step[j - 1] + 1
            && t.action(j) == t.action(j - 1)
    };
    (0..t.len())
        .filter(|&i| t.step[i] as usize % k == 0 && i + k <= t.len())
        .filter(|&i| (i + 1..i + k).all(continues))
        .collect()
}

/// The window's value: the mean reward of its counted steps (the reward is positive
/// exactly there: the shaped CoP term), 0 (the worst a counted step pays) if the robot
/// fell in it. Uncounted steps pay 0 and are left out, so an action is not credited for
/// making fewer steps count: the metric is the error on the counted ones.
fn window_reward(t: &Transitions, start: usize, k: usize) -> f64 {
    let window = &t.rewards[start..start + k];
    if window.iter().any(|&r| r < 0.0) {
        return 0.0;
    }
    let counted: Vec<f64> = window.iter().copied().filter(|&r| r > 0.0).collect();
    counted.iter().sum::<f64>() / counted.len().max(1) as f64
}

/// A window the model learns from: one with a counted step or a fall.
fn informative(t: &Transitions, start: usize, k: usize) -> bool {
    t.rewards[start..start + k].iter().any(|&r| r != 0.0)
}

fn rows_of(rows: &[Vec<f64>]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |a, b| rows[a][b])
}

/// The window table's caution κ: it minimises −μ + κ·σ of the predicted window reward (σ
/// the latent standard deviation), so an action the data does not support is not chosen
/// for a guessed gain.
const WINDOW_RISK: f64 = 1.0;

/// The fitted window model: one GP of (state, action).
struct WindowGp {
    gp: GpModel,
    lml: f64,
}

impl WindowGp {
    fn fit(
        t: &Transitions,
        train: &[usize],
        k: usize,
        settings: &ModelSettings,
        rng: &mut crate::seeding::Rng,
    ) -> Result<WindowGp, HgpError> {
        let y = Mat::from_fn(train.len(), 1, |a, _| window_reward(t, train[a], k));
        let x: Vec<Vec<f64>> = train
            .iter()
            .map(|&i| t.state(i).iter().chain(t.action(i)).copied().collect())
            .collect();
        let (gp, r) = GpModel::fit(rows_of(&x).as_ref(), y.as_ref(), None, settings, rng)?;
        Ok(WindowGp { gp, lml: r[0].lml })
    }

    /// Mean and latent variance of the window reward from `state` for each action row.
    fn predict(&self, state: &[f64], actions: &Mat<f64>) -> Vec<(f64, f64)> {
        let n = actions.nrows();
        let sd = state.len();
        let x = Mat::from_fn(n, sd + actions.ncols(), |a, b| {
            if b < sd {
                state[b]
            } else {
                actions[(a, b - sd)]
            }
        });
        let p = &self.gp.predict(x.as_ref(), &[0])[0];
        p.mean.iter().zip(&p.var).map(|(&m, &v)| (m, v)).collect()
    }
}

/// Fits the window model (a seeded hold-out of `hgp.holdout_fraction`, at most
/// `hgp.max_exact_points` training windows) and searches every representative state.
pub fn window_table(
    t: &Transitions,
    reps: &[Vec<f64>],
    rep_feet: &[Foot],
    config: &HgpConfig,
    seed: u64,
) -> Result<(ActionTable, WindowReport, usize), HgpError> {
    let k = config.window_steps;
    let mut starts = window_starts(t, k);
    starts.retain(|&i| informative(t, i, k));
    if starts.len() < MIN_WINDOWS {
        return Err(HgpError::Data(format!(
            "hgp.window_steps = {k}: the dataset has {} complete windows of {k} steps holding one action with a counted step (needs {MIN_WINDOWS}); collect with collect.action_hold_steps = {k}",
            starts.len()
        )));
    }
    starts.shuffle(&mut rng_for(seed, &[stream::FIT_HGP, 6]));
    let n_hold = ((config.holdout_fraction * starts.len() as f64).floor() as usize)
        .min(starts.len() - MIN_WINDOWS / 2);
    let (hold, train) = starts.split_at(n_hold);
    let train = &train[..train.len().min(config.max_exact_points)];
    let settings = ModelSettings {
        max_exact_points: usize::MAX,
        ..config.model_settings()
    };
    let mut rng = rng_for(seed, &[stream::FIT_HGP, 7]);
    let model = WindowGp::fit(t, train, k, &settings, &mut rng)?;
    let train_mean =
        train.iter().map(|&i| window_reward(t, i, k)).sum::<f64>() / train.len() as f64;
    let (holdout_rmse, holdout_rmse_mean_only) = if hold.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        let rms = |e: &mut dyn Iterator<Item = f64>| {
            (e.map(|v| v * v).sum::<f64>() / hold.len() as f64).sqrt()
        };
        let predicted: Vec<f64> = hold
            .iter()
            .map(|&i| model.predict(t.state(i), &rows_of(&[t.action(i).to_vec()]))[0].0)
            .collect();
        (
            rms(&mut hold
                .iter()
                .zip(&predicted)
                .map(|(&i, p)| p - window_reward(t, i, k))),
            rms(&mut hold.iter().map(|&i| train_mean - window_reward(t, i, k))),
        )
    };
    let report = WindowReport {
        window_steps: k,
        train_windows: train.len(),
        holdout_windows: hold.len(),
        holdout_rmse,
        holdout_rmse_mean_only,
        lml: model.lml,
    };

    let search = SearchSettings::from_config(config);
    let ad = t.action_dim;
    let results: Vec<_> = reps
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let mut r = rng_for(seed, &[stream::FIT_HGP, 8, i as u64]);
            search_action(
                |acts, _, _| {
                    // The search minimises: the cost is the negated lower confidence bound.
                    model
                        .predict(s, &acts.to_owned())
                        .iter()
                        .map(|(m, v)| -m + WINDOW_RISK * v.max(0.0).sqrt())
                        .collect()
                },
                ad,
                &search,
                None,
                &mut r,
            )
        })
        .collect();
    let (table, evaluations) =
        super::fit::table_from_searches(t.state_dim, ad, reps, &results, rep_feet);
    Ok((table, report, evaluations))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    /// Episodes of held random actions whose every step is counted and pays
    /// 3 − 1000·((a₀ − 0.02)² + a₁²) plus noise: the best action is (0.02, 0).
    fn held_windows(k: usize) -> Transitions {
        let mut t = Transitions {
            state_dim: 2,
            action_dim: 2,
            ..Default::default()
        };
        let mut rng = rng_for(5, &[1]);
        for episode in 0..40u32 {
            let mut a = [0.0; 2];
            for step in 0..(10 * k) as u32 {
                if step as usize % k == 0 {
                    a = [
                        0.06 * rng.random::<f64>() - 0.03,
                        0.06 * rng.random::<f64>() - 0.03,
                    ];
                }
                let s = [0.01 * rng.random::<f64>(), 0.0];
                let reward = 3.0 - ((a[0] - 0.02).powi(2) + a[1] * a[1]) * 1e3
                    + 0.05 * (rng.random::<f64>() - 0.5);
                t.push_step(
                    episode,
                    step,
                    &s,
                    &a,
                    &s,
                    reward,
                    step as usize == 10 * k - 1,
                );
            }
        }
        t
    }

    #[test]
    fn windows_start_where_a_held_action_starts_and_are_complete() {
        let mut t = held_windows(5);
        assert_eq!(window_starts(&t, 5).len(), 400);
        // A changed action inside a window drops that window only.
        t.actions[2 * 7] = 0.5;
        let starts = window_starts(&t, 5);
        assert_eq!(starts.len(), 399);
        assert!(!starts.contains(&5));
    }

    #[test]
    fn the_table_finds_the_best_held_action() {
        let t = held_windows(5);
        let config = HgpConfig {
            window_steps: 5,
            action_range_rad: 0.03,
            action_levels: 7,
            ..Default::default()
        };
        let reps = vec![vec![0.005, 0.0]];
        let (table, report, _) = window_table(&t, &reps, &[Foot::Left], &config, 1).unwrap();
        let best = &table.rows[0].mean_rad;
        assert!(
            (best[0] - 0.02).abs() < 0.011 && best[1].abs() < 0.011,
            "{best:?}"
        );
        assert!(
            report.holdout_rmse < 0.5 * report.holdout_rmse_mean_only,
            "{report:?}"
        );
        // Too few windows: an error naming the key.
        let short = HgpConfig {
            window_steps: 50,
            ..config
        };
        let e = window_table(&t, &reps, &[Foot::Left], &short, 1).unwrap_err();
        assert!(e.to_string().contains("hgp.window_steps"), "{e}");
    }
}
