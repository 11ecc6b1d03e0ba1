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
    if ctx.config.hgp.planner == crate::hgp::config::Planner::GaitStep {
        return fit_gait_step(ctx, &transitions, &path, &dir, residual_actions, start);
    }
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
    crate::hgp::gait_step_artifact::remove(&dir)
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

/// `fit-hgp` with `hgp.planner = "gait-step"`: the gait steps of the dataset, both layers,
/// the planner's action table.
fn fit_gait_step(
    ctx: &super::Ctx,
    transitions: &crate::dataset::Transitions,
    path: &std::path::Path,
    dir: &std::path::Path,
    residual_actions: bool,
    start: Instant,
) -> anyhow::Result<()> {
    use crate::hgp::gait_step::{self, FitSettings, OffsetGrid};
    let hgp = &ctx.config.hgp;
    let groups = gait_step::action_groups(transitions);
    let offset = ctx.config.task.desired_cop_offset_m;
    let steps = gait_step::extract_steps(transitions, &groups, hgp.tilt_input, |foot| {
        crate::task::target::desired_cop_m(foot, offset)
    })
    .with_context(|| format!("reading the gait steps of {}", path.display()))?;
    let names = crate::task::layout::JOINT_NAMES;
    let group_names: Vec<String> = groups
        .iter()
        .map(|g| g.iter().map(|&j| names[j]).collect::<Vec<_>>().join("+"))
        .collect();
    let control_steps_per_gait_step =
        (ctx.config.gait.step_period_s * ctx.config.sim.control_hz).round() as usize;
    ctx.log(format!(
        "fit-hgp (gait-step): {} gait steps from {} ({} transitions); offsets on {}; {} representative step states × {} candidates in ±{} rad",
        steps.len(),
        path.display(),
        transitions.len(),
        group_names.join(", "),
        hgp.representative_states,
        hgp.candidate_actions + 1,
        hgp.search_range_rad()
    ));
    let settings = FitSettings {
        model: hgp.model_settings(),
        representative_states: hgp.representative_states,
        candidate_actions: hgp.candidate_actions,
        holdout_fraction: hgp.holdout_fraction,
        cost_sigma_m: hgp.cost_sigma_m,
        grid: OffsetGrid {
            levels: hgp.action_levels,
            range_rad: hgp.search_range_rad(),
        },
        control_steps_per_gait_step,
    };
    let seed = ctx.config.seed;
    let (fit, table) = ctx
        .pool()?
        .install(|| -> Result<_, crate::hgp::HgpError> {
            let fit = gait_step::fit(&steps, groups, &settings, seed)?;
            let table = gait_step::action_table(
                transitions,
                &steps,
                &fit.model,
                &gait_step::TableSettings {
                    steps: hgp.representative_states * 5,
                    rows_per_step: hgp.table_rows_per_step,
                    bound_rad: ctx.config.ddpg.action_bound_rad,
                    search: gait_step::Search::CoordinateDescent {
                        sweeps: hgp.search_sweeps,
                        max_change_rad: hgp.max_offset_change_rad,
                    },
                },
            );
            Ok((fit, table))
        })
        .context("fitting the gait-step model")?;
    crate::hgp::gait_step_artifact::save(dir, &fit, hgp, residual_actions)
        .and_then(|()| Ok(table.write_csv(&dir.join(artifact::TABLE_FILE))?))
        .with_context(|| format!("writing {}", dir.display()))?;
    ctx.step_written(crate::pipeline::Step::FitHgp)?;
    let wall_s = start.elapsed().as_secs_f64();
    if let Some(a) = &fit.accuracy {
        ctx.emit(&json!({ "gait_step_accuracy": a }), || {
            let mut lines = vec![format!(
                "hold-out ({} gait steps): mean CoP error RMSE x {:.2} mm, y {:.2} mm (no change {:.2} / {:.2}, the mean {:.2} / {:.2})",
                a.holdout_steps,
                1e3 * a.rmse_m[0], 1e3 * a.rmse_m[1],
                1e3 * a.rmse_no_change_m[0], 1e3 * a.rmse_no_change_m[1],
                1e3 * a.rmse_mean_m[0], 1e3 * a.rmse_mean_m[1],
            )];
            for o in &a.open_loop {
                lines.push(format!(
                    "  open loop {} gait steps ({} control steps, {} runs): RMSE x {:.2} mm, y {:.2} mm (no change {:.2} / {:.2})",
                    o.gait_steps, o.control_steps, o.runs,
                    1e3 * o.rmse_m[0], 1e3 * o.rmse_m[1],
                    1e3 * o.rmse_no_change_m[0], 1e3 * o.rmse_no_change_m[1],
                ));
            }
            lines.push(format!(
                "  answer of CoP x to {}: measured {:+.4} m/rad, predicted {:+.4} m/rad",
                group_names[0], a.measured_slope_m_per_rad, a.predicted_slope_m_per_rad
            ));
            lines.join("\n")
        });
    }
    let summary = json!({
        "summary": "fit-hgp",
        "planner": "gait-step",
        "gait_steps": steps.len(),
        "train_steps": fit.train_steps,
        "groups": group_names,
        "layer2_points": fit.model.layer2_x.nrows(),
        "table_rows": table.rows.len(),
        "wall_s": wall_s,
    });
    ctx.emit(&summary, || {
        format!(
            "fit-hgp: {} training gait steps, layer 2 {} points, {} rows in the action table, wall {:.1} s -> {}",
            fit.train_steps,
            fit.model.layer2_x.nrows(),
            table.rows.len(),
            wall_s,
            dir.display()
        )
    });
    Ok(())
}
