//! Supervised fitting of an actor to (state, action) targets by mean squared error, with a
//! train/validation split and early stopping on the validation error: equation (8) of
//! Xi & Chen, the pre-training of the policy on the initial control inputs.

use rand::seq::SliceRandom;

use super::adam::{Adam, AdamConfig};
use super::policy::Actor;
use super::NnError;

/// How the fit runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    pub learning_rate: f64,
    pub batch_size: usize,
    pub max_epochs: usize,
    /// Stop after this many epochs without a new best validation error.
    pub patience: usize,
    /// Share of the rows held out for validation (at least one row).
    pub validation_fraction: f64,
}

/// One epoch of the loss curve; errors are mean squared errors over all action components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochRecord {
    pub epoch: usize,
    /// Mean over the epoch's minibatches, before each step (rad²).
    pub train_mse: f64,
    /// On the held-out rows after the epoch (rad²).
    pub val_mse: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    pub curve: Vec<EpochRecord>,
    /// The epoch whose parameters were kept (lowest validation error), 1-based.
    pub best_epoch: usize,
    pub best_val_mse: f64,
    pub train_rows: usize,
    pub val_rows: usize,
    /// Stopped by patience before `max_epochs`.
    pub stopped_early: bool,
}

/// Fits `actor` to `targets` (rows × action_dim) at `inputs` (rows × obs_dim); leaves the
/// actor with the parameters of the best validation epoch.
pub fn fit_actor(
    actor: &mut Actor<f32>,
    inputs: &[f64],
    targets: &[f64],
    config: &FitConfig,
    rng: &mut crate::seeding::Rng,
) -> Result<FitReport, NnError> {
    let (od, ad) = (actor.obs_dim(), actor.action_dim());
    let rows = inputs.len() / od;
    if inputs.len() != rows * od || targets.len() != rows * ad {
        return Err(NnError::Dimension {
            what: "fit targets",
            expected: rows * ad,
            got: targets.len(),
        });
    }
    if rows < 2 {
        return Err(NnError::Layout(format!(
            "{rows} rows: need at least 2 to split into train and validation"
        )));
    }
    for (what, v) in [("fit inputs", inputs), ("fit targets", targets)] {
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(NnError::NonFinite { what, index });
        }
    }
    if !(config.validation_fraction > 0.0 && config.validation_fraction < 1.0)
        || config.batch_size == 0
        || config.max_epochs == 0
    {
        return Err(NnError::Layout(format!("fit config {config:?}")));
    }
    let x: Vec<f32> = inputs.iter().map(|&v| v as f32).collect();
    let t: Vec<f32> = targets.iter().map(|&v| v as f32).collect();
    let mut order: Vec<usize> = (0..rows).collect();
    order.shuffle(rng);
    let val_rows = ((rows as f64 * config.validation_fraction).round() as usize).clamp(1, rows - 1);
    let (val_idx, train_idx) = order.split_at(val_rows);
    let mut train_idx = train_idx.to_vec();
    let gather = |idx: &[usize], src: &[f32], dim: usize| -> Vec<f32> {
        idx.iter()
            .flat_map(|&i| src[i * dim..(i + 1) * dim].iter().copied())
            .collect()
    };
    let val_x = gather(val_idx, &x, od);
    let val_t = gather(val_idx, &t, ad);

    let mut adam = Adam::new(
        AdamConfig::with_lr(config.learning_rate),
        actor.net.num_params(),
    )?;
    let mut best = (f64::INFINITY, 0usize, actor.net.params().to_vec());
    let mut curve = Vec::new();
    let mut stopped_early = false;
    let (mut bx, mut bt, mut grad) = (Vec::new(), Vec::new(), Vec::new());
    for epoch in 1..=config.max_epochs {
        train_idx.shuffle(rng);
        let (mut sum, mut batches) = (0.0, 0usize);
        for chunk in train_idx.chunks(config.batch_size) {
            let n = chunk.len();
            bx.clear();
            bt.clear();
            for &i in chunk {
                bx.extend_from_slice(&x[i * od..(i + 1) * od]);
                bt.extend_from_slice(&t[i * ad..(i + 1) * ad]);
            }
            let y = actor.forward(&bx, n)?;
            let scale = 2.0 / (n * ad) as f32;
            grad.clear();
            let mut sq = 0.0f64;
            for (a, b) in y.iter().zip(&bt) {
                let e = a - b;
                sq += (e * e) as f64;
                grad.push(scale * e);
            }
            sum += sq / (n * ad) as f64;
            batches += 1;
            actor.backward(&grad)?;
            let (p, g) = actor.net.params_and_grads_mut();
            adam.step(p, g)?;
        }
        let y = actor.forward(&val_x, val_rows)?;
        let val_mse = y
            .iter()
            .zip(&val_t)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            / (val_rows * ad) as f64;
        curve.push(EpochRecord {
            epoch,
            train_mse: sum / batches as f64,
            val_mse,
        });
        if val_mse < best.0 {
            best = (val_mse, epoch, actor.net.params().to_vec());
        } else if epoch - best.1 >= config.patience {
            stopped_early = true;
            break;
        }
    }
    actor.net.set_params(&best.2)?;
    Ok(FitReport {
        curve,
        best_epoch: best.1,
        best_val_mse: best.0,
        train_rows: rows - val_rows,
        val_rows,
        stopped_early,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Normalizer;
    use rand::RngExt;

    /// A smooth map from 12 inputs to 10 actions within ±0.1.
    fn target(x: &[f64], j: usize) -> f64 {
        let s: f64 = x
            .iter()
            .enumerate()
            .map(|(k, v)| ((j + 2 * k) % 5) as f64 * 0.3 * v - 0.2 * (k % 3) as f64 * v * v)
            .sum();
        0.08 * (0.3 * s + 0.5 * j as f64).sin()
    }

    #[test]
    fn fitting_a_smooth_function_of_12_inputs_brings_validation_error_down() {
        let mut rng = crate::seeding::rng_for(77, &[]);
        let rows = 1500;
        let x: Vec<f64> = (0..rows * 12)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let t: Vec<f64> = x
            .chunks_exact(12)
            .flat_map(|row| (0..10).map(move |j| target(row, j)))
            .collect();
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        let variance = t.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / t.len() as f64;
        let norm = Normalizer::fit(&x, 12).unwrap();
        let mut actor = Actor::<f32>::new(norm, &[64, 64], 10, 0.1, &mut rng).unwrap();
        let config = FitConfig {
            learning_rate: 3e-3,
            batch_size: 64,
            max_epochs: 80,
            patience: 20,
            validation_fraction: 0.2,
        };
        let report = fit_actor(&mut actor, &x, &t, &config, &mut rng).unwrap();
        let first = report.curve[0].val_mse;
        eprintln!(
            "fit: val MSE {:e} after {} epochs (first epoch {first:e}, target variance {variance:e})",
            report.best_val_mse,
            report.curve.len()
        );
        // Threshold: validation MSE below 1% of the targets' variance (R² > 0.99).
        assert!(
            report.best_val_mse < 0.01 * variance,
            "val MSE {:e} vs variance {variance:e} (first epoch {first:e})",
            report.best_val_mse
        );
        assert_eq!(report.val_rows, 300);
        // The actor keeps the best epoch's parameters.
        let val_again = report.curve[report.best_epoch - 1].val_mse;
        assert_eq!(val_again, report.best_val_mse);
    }

    #[test]
    fn fit_rejects_bad_data() {
        let mut rng = crate::seeding::rng_for(1, &[]);
        let mut actor = Actor::<f32>::new(Normalizer::identity(2), &[4], 1, 0.1, &mut rng).unwrap();
        let config = FitConfig {
            learning_rate: 1e-3,
            batch_size: 4,
            max_epochs: 2,
            patience: 1,
            validation_fraction: 0.5,
        };
        assert!(fit_actor(&mut actor, &[0.0, 1.0], &[0.0], &config, &mut rng).is_err());
        assert!(fit_actor(&mut actor, &[0.0; 8], &[0.0; 3], &config, &mut rng).is_err());
        let mut x = vec![0.0; 8];
        x[3] = f64::NAN;
        assert!(fit_actor(&mut actor, &x, &[0.0; 4], &config, &mut rng).is_err());
    }
}
