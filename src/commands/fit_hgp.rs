//! naohrl fit-hgp: the hierarchical GP on the collected dataset, and the action table.
//!
//! Reads `<run dir>/dataset.mcap` (or `--dataset FILE`), fits both layers and the initial
//! control inputs (`hgp::fit_hgp`), writes `<run dir>/hgp/` (format in `hgp::artifact`),
//! and prints, per state dimension, layer 1's hold-out accuracy on the transitions kept
//! out of fitting (`[hgp] holdout_fraction`): RMSE and MSLL beside the "no change"
//! predictor; then a summary (wall time, σ_A against the full action range).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use serde_json::json;

use crate::hgp::{artifact, fit_hgp, HgpFit};

/// Arguments of `naohrl fit-hgp` beyond the common ones.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Dataset to fit (default: <run dir>/dataset.mcap).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
}

/// Standard deviation of one action dimension drawn uniformly over the levels (rad): the
/// spread of the full action range that σ_A is compared with.
pub fn full_range_std_rad(levels: usize) -> f64 {
    let step = 2.0 * crate::task::layout::ACTION_BOUND_RAD / (levels - 1) as f64;
    step * (((levels * levels - 1) as f64) / 12.0).sqrt()
}

/// The summary line of a fit.
pub fn summary(fit: &HgpFit, levels: usize, range_rad: f64, wall_s: f64) -> serde_json::Value {
    let sigmas: Vec<f64> = fit
        .table
        .rows
        .iter()
        .flat_map(|r| r.std_rad.clone())
        .collect();
    let mean_sigma = sigmas.iter().sum::<f64>() / sigmas.len().max(1) as f64;
    let costs: Vec<f64> = fit.table.rows.iter().map(|r| r.expected_cost).collect();
    let mean_cost = costs.iter().sum::<f64>() / costs.len().max(1) as f64;
    let max_jitter = fit
        .layer1_reports
        .iter()
        .chain(&fit.layer2_reports)
        .map(|r| r.max_jitter)
        .fold(0.0, f64::max);
    json!({
        "summary": "fit-hgp",
        "train_points": fit.train_points,
        "holdout_points": fit.holdout_points,
        "layer1_kind": fit.model.layer1.outputs.first().map(|o| o.kind()),
        "layer2_points": fit.model.layer2_x.nrows(),
        "representative_states": fit.table.rows.len(),
        "search_evaluations": fit.search_evaluations,
        "mean_sigma_a_rad": mean_sigma,
        "full_range_std_rad": full_range_std_rad(levels),
        "search_range_rad": range_rad,
        "sigma_a_over_full_range": mean_sigma / full_range_std_rad(levels),
        "mean_expected_cost": mean_cost,
        "max_jitter": max_jitter,
        "wall_s": wall_s,
    })
}

pub fn execute(ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    let path = match &args.dataset {
        Some(p) if !p.exists() => {
            return Err(super::UsageError::MissingArtifact {
                path: p.clone(),
                make_with: "naohrl collect".into(),
            }
            .into())
        }
        Some(p) if p.is_dir() => {
            return Err(super::UsageError::Invalid(format!(
                "--dataset {} is a directory, not a dataset: name the file (e.g. {})",
                p.display(),
                p.join(crate::artifact::DATASET_FILE).display()
            ))
            .into())
        }
        Some(p) => p.clone(),
        None => ctx.require(crate::artifact::DATASET_FILE, "naohrl collect")?,
    };
    // An output directory that cannot be written fails before the fit, not after it.
    let dir = ctx.path(crate::artifact::HGP_DIR);
    crate::artifact::ensure_dir(if dir.exists() { &dir } else { &ctx.run_dir })?;
    ctx.begin_writing(&ctx.run_dir)?;
    let start = Instant::now();
    let dataset = crate::dataset::read_dataset(&path)
        .with_context(|| format!("reading {}", path.display()))?;
    let residual_actions = dataset.meta.residual_actions();
    let transitions = dataset.transitions;
    let mut hgp_resolved = ctx.config.hgp.clone();
    hgp_resolved.action_range_rad = hgp_resolved.resolve_action_range(&transitions.actions);
    hgp_resolved.searched_joints =
        hgp_resolved.resolve_searched_joints(&transitions.actions, transitions.action_dim);
    let hgp = &hgp_resolved;
    ctx.log(format!(
        "fit-hgp: {} transitions from {}; layer 1 on at most {}, {} representative states × {} candidate actions in ±{} rad",
        transitions.len(),
        path.display(),
        hgp.max_transitions,
        hgp.representative_states,
        hgp.candidate_actions + 1,
        hgp.action_range_rad
    ));
    let fit = ctx
        .pool()?
        .install(|| {
            fit_hgp(
                &transitions,
                hgp,
                ctx.config.task.desired_cop_offset_m,
                ctx.config.seed,
            )
        })
        .context("fitting the hierarchical GP")?;
    for (layer, reports) in [(1, &fit.layer1_reports), (2, &fit.layer2_reports)] {
        for (k, r) in reports.iter().enumerate() {
            if r.max_jitter > 0.0 {
                ctx.log(format!(
                    "warning: layer {layer} output {k}: kernel matrix needed diagonal jitter {:.1e} (near-duplicate inputs)",
                    r.max_jitter
                ));
            }
            if r.termination.starts_with("stopped early") {
                ctx.log(format!(
                    "warning: layer {layer} output {k}: {}",
                    r.termination
                ));
            }
        }
    }
    artifact::save(&dir, &fit, hgp, residual_actions)
        .with_context(|| format!("writing {}", dir.display()))?;
    ctx.step_written(crate::pipeline::Step::FitHgp)?;
    let wall_s = start.elapsed().as_secs_f64();
    for acc in &fit.holdout {
        ctx.emit(&json!({ "holdout": acc }), || {
            format!(
                "{:<18} RMSE {:.3e} (no change {:.3e})   MSLL {:+.3} (no change {:+.3})",
                acc.name, acc.rmse, acc.rmse_no_change, acc.msll, acc.msll_no_change
            )
        });
    }
    if let Some(w) = &fit.window {
        ctx.emit(&json!({ "window_model": w }), || {
            format!(
                "window model ({} steps): {} training / {} hold-out windows, hold-out RMSE of the window's mean reward {:.4} (the mean alone {:.4}), LML {:.1}; the action table is its best predicted actions",
                w.window_steps, w.train_windows, w.holdout_windows, w.holdout_rmse, w.holdout_rmse_mean_only, w.lml
            )
        });
    }
    let s = summary(&fit, hgp.action_levels, hgp.action_range_rad, wall_s);
    ctx.emit(&s, || {
        format!(
            "fit-hgp: {} train / {} hold-out transitions, {} states in the action table, \
             mean σ_A {:.4} rad ({:.0}% of the full range's {:.4}), mean expected cost {:.3}, \
             wall {:.1} s -> {}",
            fit.train_points,
            fit.holdout_points,
            fit.table.rows.len(),
            s["mean_sigma_a_rad"].as_f64().unwrap_or(0.0),
            100.0 * s["sigma_a_over_full_range"].as_f64().unwrap_or(0.0),
            full_range_std_rad(hgp.action_levels),
            s["mean_expected_cost"].as_f64().unwrap_or(0.0),
            wall_s,
            dir.display()
        )
    });
    Ok(())
}
