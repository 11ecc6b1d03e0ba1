//! naohrl pretrain: the actor fitted to the initial control inputs (docs/design.md section 5,
//! equation (8) of Xi & Chen): state s_i of the action table → μ_A of s_i, mean squared
//! error, train/validation split, early stopping on the validation error.
//!
//! Reads `<run dir>/hgp/action_table.csv` (from `fit-hgp`) and, for the state
//! normalisation, `<run dir>/dataset.mcap` (from `collect`): the statistics of all visited
//! states, which are also what DDPG will see on line (the table's own states are k-means
//! centres, whose spread is smaller than the data's).
//!
//! Writes `<run dir>/actor_pretrained.safetensors` (see [`crate::nn::policy`] for the
//! names), `<run dir>/pretrain/loss_curve.csv` (epoch, train_mse_rad2, val_mse_rad2) and
//! `<run dir>/pretrain/loss_curve.svg`; prints the validation RMSE in radians.

use anyhow::Context;

use super::{Ctx, UsageError};
use crate::artifact::{ACTION_TABLE_FILE, DATASET_FILE, PRETRAINED_ACTOR_FILE, PRETRAIN_CURVE_CSV};
use crate::hgp::action_table::ActionTable;
use crate::nn::Normalizer;
use crate::pretrain::{FitProblem, NORMALISATION};
use crate::task::layout::{ACTION_DIM, STATE_DIM};

/// Arguments of `naohrl pretrain` beyond the common ones (none).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {}

/// The state normalisation from every state of the run's dataset.
fn normaliser(ctx: &Ctx) -> anyhow::Result<Normalizer<f32>> {
    let path = ctx.require(DATASET_FILE, "naohrl collect")?;
    let data = crate::dataset::read_transitions(&path)
        .with_context(|| format!("reading the state statistics from {}", path.display()))?;
    if data.state_dim != STATE_DIM || data.is_empty() {
        return Err(UsageError::Invalid(format!(
            "{} holds {} states of dimension {}, expected dimension {STATE_DIM}",
            path.display(),
            data.len(),
            data.state_dim
        ))
        .into());
    }
    Ok(crate::pretrain::normaliser(
        &data.states,
        &data.support_foot,
        &ctx.config.train.learner_inputs(),
    )?)
}

pub fn execute(ctx: &Ctx, _args: &Args) -> anyhow::Result<()> {
    super::check_memory(&ctx.config, super::Networks::Actor)?;
    let config = &ctx.config.pretrain;
    let table_path = ctx.require(ACTION_TABLE_FILE, "naohrl fit-hgp")?;
    let table = ActionTable::read_csv(&table_path, STATE_DIM, ACTION_DIM)
        .map_err(|e| UsageError::Invalid(format!("{e} (remake it with `naohrl fit-hgp`)")))?;
    let bound = ctx.config.ddpg.action_bound_rad;
    let inputs = ctx.config.train.learner_inputs();
    let problem = FitProblem::new(&table, bound, &inputs)
        .map_err(|e| UsageError::Invalid(format!("{}: {e}", table_path.display())))?;
    let norm = problem.normaliser(normaliser(ctx)?, &inputs)?;
    ctx.begin_writing(&ctx.run_dir)?;
    crate::pretrain::ensure_output_dirs(&ctx.run_dir)?;
    let hidden = &ctx.config.ddpg.actor_hidden;
    ctx.log(format!(
        "pretrain: {} rows, actor {}-{}-{ACTION_DIM}, normalisation from {}, lr {}, batch {}, up to {} epochs (patience {})",
        problem.rows,
        problem.input_dim,
        hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-"),
        NORMALISATION,
        config.learning_rate,
        config.batch_size,
        config.max_epochs,
        config.patience
    ));
    let started = std::time::Instant::now();
    let (mut actor, report) =
        crate::pretrain::fit(&problem, norm, hidden, bound, config, ctx.config.seed)?;
    let constant = if config.table_mean {
        Some((
            "pretrain.table_mean",
            crate::pretrain::table_mean_action(&table, bound, &inputs),
        ))
    } else if !config.constant_action_rad.is_empty() {
        Some((
            "pretrain.constant_action_rad",
            config.constant_action_rad.clone(),
        ))
    } else {
        None
    };
    if let Some((key, action)) = constant {
        actor = actor
            .with_constant_output(&action)
            .map_err(|e| UsageError::Invalid(format!("{key}: {e}")))?;
        ctx.log(format!(
            "pretrain: the actor's output layer replaced ({key}): it outputs {action:?} rad in every state"
        ));
    }
    let wall_s = started.elapsed().as_secs_f64();
    crate::pretrain::write_outputs(&ctx.run_dir, &actor, &report, problem.extras_meta(&inputs))?;
    ctx.step_written(crate::pipeline::Step::Pretrain)?;
    let val_rmse_rad = report.best_val_mse.sqrt();
    let out_path = ctx.path(PRETRAINED_ACTOR_FILE);
    let summary = serde_json::json!({
        "command": "pretrain",
        "rows": problem.rows,
        "train_rows": report.train_rows,
        "val_rows": report.val_rows,
        "epochs": report.curve.len(),
        "best_epoch": report.best_epoch,
        "stopped_early": report.stopped_early,
        "val_mse_rad2": report.best_val_mse,
        "val_rmse_rad": val_rmse_rad,
        "normalisation": NORMALISATION,
        "wall_s": wall_s,
        "actor": out_path.display().to_string(),
        "loss_curve": ctx.path(PRETRAIN_CURVE_CSV).display().to_string(),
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
