//! naohrl pretrain: the actor fitted to the initial control inputs (DESIGN.md section 5,
//! equation (8) of Xi & Chen): state s_i of the action table → μ_A of s_i, mean squared
//! error, train/validation split, early stopping on the validation error.
//!
//! Reads `<run dir>/hgp/action_table.csv` (from `fit-hgp`) and, for the state
//! normalisation, `<run dir>/dataset.mcap` (from `collect`): the statistics of all visited
//! states, which are also what DDPG will see on line. The table's own states are k-means
//! centres, whose spread is smaller than the data's; `pretrain.normalisation =
//! "action-table"` uses them anyway (for tests or a table without its dataset), and the
//! choice is recorded in the weight file.
//!
//! Writes `<run dir>/actor_pretrained.safetensors` (see [`crate::nn::policy`] for the
//! names), `<run dir>/pretrain/loss_curve.csv` (epoch, train_mse_rad2, val_mse_rad2) and
//! `<run dir>/pretrain/loss_curve.svg`; prints the validation RMSE in radians.

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::hgp::action_table::ActionTable;
use crate::nn::fit::{fit_actor, FitConfig, FitReport};
use crate::nn::{Actor, Normalizer};
use crate::task::layout::{action_names, state_names, ACTION_DIM, STATE_DIM};

/// Where the state normalisation statistics come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NormalisationSource {
    /// Mean and std of every state in `dataset.mcap`.
    Dataset,
    /// Mean and std of the action table's states.
    ActionTable,
}

impl NormalisationSource {
    pub fn name(self) -> &'static str {
        match self {
            NormalisationSource::Dataset => "dataset",
            NormalisationSource::ActionTable => "action-table",
        }
    }
}

/// `[pretrain]`: the supervised fit. The actor's hidden widths are `ddpg.actor_hidden`
/// (the pretrained actor initialises DDPG's, so they must agree).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PretrainConfig {
    /// Adam step size (default 1e-3; range (0, 1)).
    pub learning_rate: f64,
    /// Minibatch size (default 32; ≥ 1).
    pub batch_size: usize,
    /// Epochs at most (default 3000; ≥ 1).
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation error (default 200; ≥ 1).
    pub patience: usize,
    /// Share of the table's rows held out for validation (default 0.2; in (0, 1)).
    pub validation_fraction: f64,
    /// `dataset` (default) or `action-table`: where the state normalisation comes from.
    pub normalisation: NormalisationSource,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        PretrainConfig {
            learning_rate: 1e-3,
            batch_size: 32,
            max_epochs: 3000,
            patience: 200,
            validation_fraction: 0.2,
            normalisation: NormalisationSource::Dataset,
        }
    }
}

impl PretrainConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fail = |k: &str, m: String| Err(ConfigError::invalid(format!("pretrain.{k}"), m));
        if !(self.learning_rate > 0.0 && self.learning_rate < 1.0) {
            return fail(
                "learning_rate",
                format!("{} must lie in (0, 1)", self.learning_rate),
            );
        }
        if self.batch_size == 0 {
            return fail("batch_size", "must be at least 1".into());
        }
        if self.max_epochs == 0 {
            return fail("max_epochs", "must be at least 1".into());
        }
        if self.patience == 0 {
            return fail("patience", "must be at least 1".into());
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return fail(
                "validation_fraction",
                format!("{} must lie in (0, 1)", self.validation_fraction),
            );
        }
        Ok(())
    }

    fn fit_config(&self) -> FitConfig {
        FitConfig {
            learning_rate: self.learning_rate,
            batch_size: self.batch_size,
            max_epochs: self.max_epochs,
            patience: self.patience,
            validation_fraction: self.validation_fraction,
        }
    }
}

/// Arguments of `naohrl pretrain` beyond the common ones (none).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {}

pub const ACTOR_FILE: &str = "actor_pretrained.safetensors";
pub const ACTION_TABLE_FILE: &str = "hgp/action_table.csv";
pub const DATASET_FILE: &str = "dataset.mcap";

fn normaliser(
    ctx: &super::Ctx,
    source: NormalisationSource,
    table_states: &[f64],
) -> anyhow::Result<Normalizer<f32>> {
    match source {
        NormalisationSource::ActionTable => Ok(Normalizer::fit(table_states, STATE_DIM)?),
        NormalisationSource::Dataset => {
            let path = ctx.require(DATASET_FILE, "naohrl collect")?;
            let data = crate::dataset::read_transitions(&path)
                .with_context(|| format!("reading the state statistics from {}", path.display()))?;
            if data.state_dim != STATE_DIM || data.is_empty() {
                return Err(super::UsageError::Invalid(format!(
                    "{} holds {} states of dimension {}, expected dimension {STATE_DIM}",
                    path.display(),
                    data.len(),
                    data.state_dim
                ))
                .into());
            }
            Ok(Normalizer::fit(&data.states, STATE_DIM)?)
        }
    }
}

pub fn execute(ctx: &super::Ctx, _args: &Args) -> anyhow::Result<()> {
    let config = &ctx.config.pretrain;
    let table_path = ctx.require(ACTION_TABLE_FILE, "naohrl fit-hgp")?;
    let table = ActionTable::read_csv(&table_path, STATE_DIM, ACTION_DIM).map_err(|e| {
        super::UsageError::Invalid(format!("{e} (remake it with `naohrl fit-hgp`)"))
    })?;
    let states: Vec<f64> = table
        .rows
        .iter()
        .flat_map(|r| r.state.iter().copied())
        .collect();
    // Targets beyond the actor's bound (ddpg.action_bound_rad) are its nearest reachable
    // output.
    let bound = ctx.config.ddpg.action_bound_rad;
    let targets: Vec<f64> = table
        .rows
        .iter()
        .flat_map(|r| r.mean_rad.iter().map(move |&a| a.clamp(-bound, bound)))
        .collect();
    if table.rows.len() < 2 {
        return Err(super::UsageError::Invalid(format!(
            "{} has {} row(s): pre-training needs at least 2 (train and validation)",
            table_path.display(),
            table.rows.len()
        ))
        .into());
    }
    let norm = normaliser(ctx, config.normalisation, &states)?;
    // Both output directories are checked before anything is written, so that a failure
    // leaves the previous actor and loss curve as they were.
    crate::artifact::ensure_dir(&ctx.run_dir)?;
    crate::artifact::ensure_dir(&ctx.path("pretrain"))?;
    let mut rng = crate::seeding::rng_for(ctx.config.seed, &[crate::seeding::stream::PRETRAIN]);
    let hidden = &ctx.config.ddpg.actor_hidden;
    ctx.log(format!(
        "pretrain: {} rows, actor {STATE_DIM}-{}-{ACTION_DIM}, normalisation from {}, lr {}, batch {}, up to {} epochs (patience {})",
        table.rows.len(),
        hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-"),
        config.normalisation.name(),
        config.learning_rate,
        config.batch_size,
        config.max_epochs,
        config.patience
    ));
    let mut actor = Actor::<f32>::new(
        norm,
        hidden,
        ACTION_DIM,
        ctx.config.ddpg.action_bound_rad,
        &mut rng,
    )?;
    let started = std::time::Instant::now();
    let report = fit_actor(
        &mut actor,
        &states,
        &targets,
        &config.fit_config(),
        &mut rng,
    )?;
    let wall_s = started.elapsed().as_secs_f64();
    let val_rmse_rad = report.best_val_mse.sqrt();

    let out_path = ctx.path(ACTOR_FILE);
    actor.save(
        &out_path,
        &[
            ("state_names", state_names().join(",")),
            ("action_names", action_names().join(",")),
            ("normalisation", config.normalisation.name().to_string()),
            ("pretrain.best_epoch", report.best_epoch.to_string()),
            ("pretrain.val_rmse_rad", format!("{val_rmse_rad:e}")),
        ],
    )?;
    let curve_csv = ctx.path("pretrain/loss_curve.csv");
    write_curve_csv(&curve_csv, &report)?;
    let curve_svg = ctx.path("pretrain/loss_curve.svg");
    plot_curve(&curve_svg, &report).context("plotting the loss curve")?;

    let summary = serde_json::json!({
        "command": "pretrain",
        "rows": table.rows.len(),
        "train_rows": report.train_rows,
        "val_rows": report.val_rows,
        "epochs": report.curve.len(),
        "best_epoch": report.best_epoch,
        "stopped_early": report.stopped_early,
        "val_mse_rad2": report.best_val_mse,
        "val_rmse_rad": val_rmse_rad,
        "normalisation": config.normalisation.name(),
        "wall_s": wall_s,
        "actor": out_path.display().to_string(),
        "loss_curve": curve_csv.display().to_string(),
    });
    ctx.emit(&summary, || {
        format!(
            "pretrain: validation RMSE {val_rmse_rad:.5} rad (best epoch {} of {}, {} train / {} validation rows, {wall_s:.1} s) -> {}",
            report.best_epoch,
            report.curve.len(),
            report.train_rows,
            report.val_rows,
            out_path.display()
        )
    });
    Ok(())
}

fn write_curve_csv(path: &std::path::Path, report: &FitReport) -> anyhow::Result<()> {
    use std::io::Write;
    crate::artifact::write_atomic(path, |w| {
        writeln!(w, "epoch,train_mse_rad2,val_mse_rad2")?;
        for r in &report.curve {
            writeln!(w, "{},{:e},{:e}", r.epoch, r.train_mse, r.val_mse)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Train and validation MSE against epoch, log scale.
fn plot_curve(path: &std::path::Path, report: &FitReport) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let values = report.curve.iter().flat_map(|r| [r.train_mse, r.val_mse]);
        let (lo, hi) = values
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo * 0.8, hi * 1.25)
        } else {
            (1e-8, 1.0)
        };
        let epochs = report.curve.len().max(2) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "pretrain: actor fit to the action table",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(1.0..epochs, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("epoch")
            .y_desc("MSE (rad²)")
            .draw()?;
        chart
            .draw_series(LineSeries::new(
                report
                    .curve
                    .iter()
                    .map(|r| (r.epoch as f64, r.train_mse.max(lo))),
                &BLUE,
            ))?
            .label("train")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
        chart
            .draw_series(LineSeries::new(
                report
                    .curve
                    .iter()
                    .map(|r| (r.epoch as f64, r.val_mse.max(lo))),
                &RED,
            ))?
            .label("validation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED));
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()?;
        root.present()?;
    }
    crate::artifact::write_bytes_atomic(path, svg.as_bytes())?;
    Ok(())
}
