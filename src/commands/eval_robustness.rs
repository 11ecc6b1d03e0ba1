//! naohrl eval-robustness (DESIGN.md section 7; Figures 11 and 12 of the paper): each
//! configured controller on the slope grids (uphill, downhill) and the oscillation grids
//! (pitch; pitch and roll), `robustness.rounds` rounds per cell, written to
//! `<run dir>/robustness/` (see [`crate::robustness::output`] for the files and
//! [`crate::robustness::runner`] for the walking distance and the success rate).
//!
//! Controllers are named in `robustness.controllers`. `nominal` is the gait alone; any
//! other name is looked up in `robustness.controller_specs`, a controller spec
//! (`policy:FILE`, `hgp:DIR`, `nominal`) in which `{stage}` becomes the grid's training
//! stage (uphill grid: uphill, downhill grid: downhill, both oscillation grids: rotating)
//! and a relative path is taken from the run directory. The defaults point at what
//! `naohrl train --stage S --method M` writes: `train/S/M/policy.safetensors`. Every
//! controller of every selected grid is resolved and loaded before any round runs.
//!
//! With `--shard I/N` ([`crate::shard`]) it runs only its share of the rounds (job j over
//! all selected grids in order, j mod N = I − 1) and writes them to
//! `robustness/shards/shard-I-of-N/` (`rounds.csv`, then `manifest.json`); `naohrl merge`
//! summarises them with [`robustness::runner::grid_result`] and writes the same files as an
//! unsharded run ([`write_grid_outputs`]).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use serde_json::json;

use crate::artifact::ROBUSTNESS_DIR;
use crate::control::{ControlError, ControllerSpec, LoadedController};
use crate::progress::{Progress, ProgressMode};
use crate::robustness::{
    self, course_length_m, output, runner::run_grid_jobs, ControllerEntry, Grid, GridKind,
    GridResult, RobustnessConfig, RunPlan,
};
use crate::task::BalanceEnv;
use crate::task::Stage;

use super::{Ctx, UsageError};

/// Methods of `naohrl train` (a controller of that name is made by `train --method`).
const TRAIN_METHODS: [&str; 4] = ["hrl", "model-based", "ddpg", "nominal"];

/// Arguments of `naohrl eval-robustness` beyond the common ones.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Run only this grid (repeatable; overrides robustness.grids).
    #[arg(long = "grid", value_enum)]
    pub grids: Vec<GridKind>,
    /// Evaluate only this controller (repeatable; overrides robustness.controllers).
    #[arg(long = "controller")]
    pub controllers: Vec<String>,
    /// Rounds per cell (overrides robustness.rounds).
    #[arg(long)]
    pub rounds: Option<usize>,
    /// Run only shard I of N of the rounds (round-robin over every grid's rounds); combine
    /// the shards with `naohrl merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::shard::ShardSpec>,
}

/// The entry of controller `name`: a fresh instance of `loaded` for every round (the
/// model-based controller adapts on-line within a round), a policy renamed to `name`.
fn entry(name: &str, loaded: LoadedController) -> ControllerEntry {
    let loaded = loaded.with_policy_name(name);
    ControllerEntry {
        name: name.to_string(),
        make: Box::new(move || Ok(loaded.instantiate())),
    }
}

/// Resolves controller `name` for `stage`: its spec, artifact check and loading.
fn resolve(
    ctx: &Ctx,
    cfg: &RobustnessConfig,
    name: &str,
    stage: Stage,
) -> anyhow::Result<ControllerEntry> {
    if name == "nominal" {
        return Ok(entry(name, LoadedController::Nominal));
    }
    let template = cfg.controller_specs.get(name).ok_or_else(|| {
        UsageError::Invalid(format!(
            "controller {name:?} has no entry in robustness.controller_specs"
        ))
    })?;
    let text = template.replace("{stage}", stage.name());
    let spec: ControllerSpec = text
        .parse()
        .map_err(|e: ControlError| UsageError::Invalid(e.to_string()))?;
    let make_with = if TRAIN_METHODS.contains(&name) {
        format!("naohrl train --stage {stage} --method {name}")
    } else {
        format!(
            "naohrl train --stage {stage} (or point robustness.controller_specs.{name} at an artifact)"
        )
    };
    let absolute = |p: &PathBuf| {
        if p.is_absolute() {
            p.clone()
        } else {
            ctx.path(p)
        }
    };
    let (spec, make_with) = match spec {
        ControllerSpec::Nominal => (ControllerSpec::Nominal, make_with),
        ControllerSpec::Hgp(dir) => (ControllerSpec::Hgp(absolute(&dir)), "naohrl fit-hgp".into()),
        ControllerSpec::Policy(path) => (ControllerSpec::Policy(absolute(&path)), make_with),
        ControllerSpec::Feedback(gains) => (
            ControllerSpec::Feedback(gains),
            "[feedback.gains.NAME] in the config".into(),
        ),
    };
    let seed = crate::seeding::derive_seed(ctx.config.seed, &[crate::seeding::stream::ROBUSTNESS]);
    let loaded = LoadedController::load(&spec, seed, &ctx.config.feedback, &ctx.config.task)
        .map_err(|e| UsageError::controller_load(e, &make_with))?;
    Ok(entry(name, loaded))
}

fn cell_json(grid: GridKind, result: &robustness::runner::CellResult) -> serde_json::Value {
    let s = &result.summary;
    json!({
        "grid": grid.name(),
        "controller": result.controller,
        "cell": result.cell.params,
        "platform": result.cell.platform.to_string(),
        "rounds": s.rounds,
        "success_rate": s.success_rate,
        "ci_low": s.ci_low,
        "ci_high": s.ci_high,
        "max_distance_m": s.max_distance_m,
        "mean_distance_m": s.mean_distance_m,
        "falls": s.falls,
        "completed": s.completed,
    })
}

fn cell_text(result: &robustness::runner::CellResult) -> String {
    let s = &result.summary;
    format!(
        "  {:<12} {:<22} success {:.3} [{:.3}, {:.3}]  max {:.3} m  mean {:.3} m  ({} falls, {} reached the end, {} rounds)",
        result.controller,
        result.cell.label(),
        s.success_rate,
        s.ci_low,
        s.ci_high,
        s.max_distance_m,
        s.mean_distance_m,
        s.falls,
        s.completed,
        s.rounds
    )
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let mut cfg = ctx.config.robustness.clone();
    if !args.grids.is_empty() {
        cfg.grids = args.grids.clone();
    }
    if !args.controllers.is_empty() {
        cfg.controllers = args.controllers.clone();
    }
    if let Some(rounds) = args.rounds {
        cfg.rounds = rounds;
    }
    let (grids, plan) = grids_and_plan(&ctx.config, &cfg)?;
    let config = &ctx.config;
    let course = plan.course_length_m;
    // Everything the user can get wrong fails here, before any round runs.
    let mut resolved: Vec<Vec<ControllerEntry>> = Vec::new();
    for grid in &grids {
        let entries = cfg
            .controllers
            .iter()
            .map(|name| resolve(ctx, &cfg, name, grid.kind.stage()))
            .collect::<anyhow::Result<Vec<_>>>()?;
        resolved.push(entries);
    }
    BalanceEnv::new(
        &config.sim,
        &config.gait,
        &config.task,
        grids[0].cells[0].platform,
    )
    .map_err(|e| UsageError::Invalid(e.to_string()))?;
    let dir = ctx.path(ROBUSTNESS_DIR);
    crate::artifact::ensure_dir(&dir)?;
    ctx.log(format!(
        "eval-robustness: grids {}, controllers {}, {} rounds per cell, at most {} steps per \
         round, course length {course:.3} m, seed {}, {} threads -> {}",
        grids
            .iter()
            .map(|g| g.kind.name())
            .collect::<Vec<_>>()
            .join(", "),
        cfg.controllers.join(", "),
        cfg.rounds,
        cfg.max_steps_per_round,
        config.seed,
        ctx.threads,
        dir.display()
    ));
    // The paper's rounds start every oscillation at phase 0 (angle 0, rising), whatever
    // the training episodes do.
    let task = crate::task::config::TaskConfig {
        platform_phase: crate::task::config::PlatformPhase::Zero,
        ..config.task.clone()
    };
    let make_env = || {
        BalanceEnv::new(&config.sim, &config.gait, &task, grids[0].cells[0].platform)
            .map_err(|e| e.to_string())
    };
    let pool = ctx.pool()?;
    let mut grid_summaries = Vec::new();
    let started = Instant::now();
    let (mut first_job, mut shard_rounds) = (0, Vec::new());
    for (grid, controllers) in grids.iter().zip(&resolved) {
        let jobs = controllers.len() * grid.cells.len() * cfg.rounds;
        let wanted = |j: usize| args.shard.is_none_or(|s| s.owns(first_job + j));
        let total = (0..controllers.len() * grid.cells.len())
            .filter(|cell| (0..cfg.rounds).any(|r| wanted(cell * cfg.rounds + r)))
            .count() as u64;
        let progress = Progress::new(
            &format!("eval-robustness {}", grid.kind),
            "cells",
            total,
            ProgressMode::Auto,
        );
        let start = Instant::now();
        let on_cell = || progress.advance(1, String::new);
        let rounds = pool
            .install(|| run_grid_jobs(grid, controllers, &plan, &make_env, &on_cell, &wanted))
            .with_context(|| format!("running the {} grid", grid.kind))?;
        first_job += jobs;
        let wall_time_s = start.elapsed().as_secs_f64();
        progress.finish(&format!("{:.1} s", wall_time_s));
        if args.shard.is_some() {
            shard_rounds.extend(rounds.into_iter().map(|r| (grid.kind.name(), r)));
            continue;
        }
        let names: Vec<String> = controllers.iter().map(|c| c.name.clone()).collect();
        let result: GridResult = robustness::runner::grid_result(grid, &names, &plan, rounds);
        let files = write_grid_outputs(&dir, &result, &names)?;
        if !ctx.json {
            println!(
                "{} grid ({} cells × {} controllers × {} rounds, {:.1} s):",
                grid.kind,
                grid.cells.len(),
                names.len(),
                cfg.rounds,
                wall_time_s
            );
        }
        for cell in &result.cells {
            ctx.emit(&cell_json(grid.kind, cell), || cell_text(cell));
        }
        grid_summaries.push(json!({
            "grid": grid.kind.name(),
            "stage": grid.kind.stage().name(),
            "cells": grid.cells.len(),
            "controllers": names,
            "wall_time_s": wall_time_s,
            "files": files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        }));
    }
    if let Some(shard) = args.shard {
        let shard_dir = crate::shard::shard_dir(&dir, shard);
        crate::artifact::ensure_dir(&shard_dir)?;
        let list: Vec<_> = shard_rounds.iter().map(|(g, r)| (*g, r)).collect();
        robustness::rounds::write_rounds(&shard_dir.join(robustness::rounds::ROUNDS_FILE), &list)?;
        let (effective, config_hash) = crate::pipeline::effective::robustness(config, &cfg);
        crate::shard::write_manifest(
            &shard_dir,
            &crate::shard::Manifest {
                format: crate::shard::MANIFEST_FORMAT.into(),
                command: "eval-robustness".into(),
                shard: shard.index,
                shards: shard.count,
                config_hash,
                config: effective.to_toml(),
                stage: None,
                method: None,
                items: first_job,
                items_done: list.len(),
                wall_time_s: started.elapsed().as_secs_f64(),
            },
        )?;
        let summary = json!({
            "summary": true, "command": "eval-robustness", "shard": shard.to_string(),
            "rounds_done": list.len(), "rounds_total": first_job,
            "output_dir": shard_dir.display().to_string(),
        });
        ctx.emit(&summary, || {
            format!(
                "eval-robustness: shard {shard}, {} of {first_job} rounds in {}; combine the \
                 shards with `naohrl merge {}`",
                list.len(),
                shard_dir.display(),
                ctx.run_dir.display()
            )
        });
        return Ok(());
    }
    let _ = std::fs::remove_dir_all(dir.join(crate::shard::SHARDS_DIR)); // superseded
    let summary = json!({
        "summary": true,
        "command": "eval-robustness",
        "rounds": cfg.rounds,
        "max_steps_per_round": cfg.max_steps_per_round,
        "course_length_m": course,
        "seed": config.seed,
        "output_dir": dir.display().to_string(),
        "grids": grid_summaries,
    });
    ctx.emit(&summary, || {
        format!(
            "eval-robustness: {} grids written to {}",
            grids.len(),
            dir.display()
        )
    });
    Ok(())
}

/// The grids and the run plan of `cfg` (the `[robustness]` section after the command
/// line's overrides), checked: what an unsharded run and `naohrl merge` both use.
pub fn grids_and_plan(
    config: &crate::config::Config,
    cfg: &RobustnessConfig,
) -> anyhow::Result<(Vec<Grid>, RunPlan)> {
    cfg.validate()?;
    let grids = cfg.build_grids()?;
    let course = if cfg.course_length_m > 0.0 {
        cfg.course_length_m
    } else {
        course_length_m(&config.sim, &config.gait, &config.task)
    };
    if course.is_nan() || course <= 0.0 {
        return Err(UsageError::Invalid(format!(
            "the course length {course} m is not positive: sim.platform_length_m is too short \
             for sim.start_x_max_m, task.end_margin_m and the foot"
        ))
        .into());
    }
    let plan = RunPlan {
        root_seed: config.seed,
        rounds: cfg.rounds,
        max_steps_per_round: cfg.max_steps_per_round,
        course_length_m: course,
        end_margin_m: config.task.end_margin_m,
    };
    Ok((grids, plan))
}

/// A grid's CSVs and plots in `dir` (the robustness directory); returns their paths.
pub fn write_grid_outputs(
    dir: &std::path::Path,
    result: &GridResult,
    names: &[String],
) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = output::write_csvs(dir, result, names)?;
    files.extend(output::write_plots(dir, result, names)?);
    Ok(files)
}
