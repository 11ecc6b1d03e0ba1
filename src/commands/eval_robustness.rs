//! naohrl eval-robustness (docs/design.md section 7; Figures 11 and 12 of the paper): each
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
//! unsharded run ([`robustness::write_grid_outputs`]). The stage is
//! [`crate::robustness::evaluate`]; this file holds the arguments and what is printed.

use serde_json::json;

use crate::artifact::ROBUSTNESS_DIR;
use crate::progress::{Progress, ProgressMode};
use crate::robustness::{
    self, Evaluated, Evaluation, Grid, GridKind, GridReport, RobustnessConfig, RobustnessError,
};

use super::{Ctx, UsageError};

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

/// The command's errors: what the user can fix exits with status 2, as
/// [`UsageError`] or [`crate::config::ConfigError`].
fn usage(error: RobustnessError) -> anyhow::Error {
    match error {
        RobustnessError::Config(e) => e.into(),
        RobustnessError::Load { error, make_with } => {
            UsageError::controller_load(error, &make_with).into()
        }
        e @ (RobustnessError::Course(_)
        | RobustnessError::UnknownController(_)
        | RobustnessError::Spec(_)
        | RobustnessError::Task(_)) => UsageError::Invalid(e.to_string()).into(),
        e => e.into(),
    }
}

/// `[robustness]` with the command line's overrides.
fn section(ctx: &Ctx, args: &Args) -> RobustnessConfig {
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
    cfg
}

/// A grid's progress bar.
impl robustness::GridObserver for Progress {
    fn cell_done(&self) {
        self.advance(1, String::new);
    }

    fn finished(self, wall_time_s: f64) {
        self.finish(&format!("{:.1} s", wall_time_s));
    }
}

/// Draws the grids' progress and prints each written grid; keeps the grids' summaries.
struct Printer<'a> {
    ctx: &'a Ctx,
    rounds: usize,
    grids: Vec<serde_json::Value>,
}

impl robustness::Observer for Printer<'_> {
    type Grid = Progress;

    fn grid_started(&mut self, grid: &Grid, cells: u64) -> Progress {
        let label = format!("eval-robustness {}", grid.kind);
        Progress::new(&label, "cells", cells, ProgressMode::Auto)
    }

    fn grid_written(&mut self, report: &GridReport<'_>) {
        let grid = &report.result.grid;
        let names = report.controllers;
        if !self.ctx.json {
            self.ctx.print(format_args!(
                "{} grid ({} cells × {} controllers × {} rounds, {:.1} s):",
                grid.kind,
                grid.cells.len(),
                names.len(),
                self.rounds,
                report.wall_time_s
            ));
        }
        for cell in &report.result.cells {
            self.ctx
                .emit(&cell_json(grid.kind, cell), || cell_text(cell));
        }
        self.grids.push(json!({
            "grid": grid.kind.name(),
            "stage": grid.kind.stage().name(),
            "cells": grid.cells.len(),
            "controllers": names,
            "wall_time_s": report.wall_time_s,
            "files": report.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        }));
    }
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let cfg = section(ctx, args);
    let config = &ctx.config;
    let env = config.env_spec();
    let prepared = robustness::prepare(&cfg, config.seed, env, &config.feedback, &ctx.run_dir)
        .map_err(usage)?;
    let (grids, course) = (&prepared.grids, prepared.plan.course_length_m);
    let dir = ctx.path(ROBUSTNESS_DIR);
    ctx.begin_writing(&ctx.run_dir)?;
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
    let pool = ctx.pool()?;
    let run = Evaluation {
        prepared: &prepared,
        env,
        dir: &dir,
        shard: args.shard,
    };
    let mut printer = Printer {
        ctx,
        rounds: cfg.rounds,
        grids: Vec::new(),
    };
    let evaluated = robustness::evaluate(&run, &pool, &mut printer)?;
    ctx.step_written(crate::pipeline::Step::EvalRobustness)?;
    let Evaluated::Shard(shard) = evaluated else {
        let summary = json!({
            "summary": true,
            "command": "eval-robustness",
            "rounds": cfg.rounds,
            "max_steps_per_round": cfg.max_steps_per_round,
            "course_length_m": course,
            "seed": config.seed,
            "output_dir": dir.display().to_string(),
            "grids": printer.grids,
        });
        let text = || {
            format!(
                "eval-robustness: {} grids written to {}",
                grids.len(),
                dir.display()
            )
        };
        ctx.emit(&summary, text);
        return Ok(());
    };
    finish_shard(ctx, &cfg, &dir, &shard)
}

/// Writes a shard's rounds and manifest (with the effective config's hash) and says how
/// to combine the shards.
fn finish_shard(
    ctx: &Ctx,
    cfg: &RobustnessConfig,
    dir: &std::path::Path,
    shard: &robustness::ShardRounds,
) -> anyhow::Result<()> {
    let (effective, config_hash) = crate::pipeline::effective::robustness(&ctx.config, cfg);
    let shard_dir = robustness::write_shard(dir, shard, effective.to_toml(), config_hash)?;
    let (done, total, spec) = (shard.rounds.len(), shard.items, shard.shard);
    let summary = json!({
        "summary": true, "command": "eval-robustness", "shard": spec.to_string(),
        "rounds_done": done, "rounds_total": total,
        "output_dir": shard_dir.display().to_string(),
    });
    ctx.emit(&summary, || {
        format!(
            "eval-robustness: shard {spec}, {done} of {total} rounds in {}; combine the \
             shards with `naohrl merge {}`",
            shard_dir.display(),
            ctx.run_dir.display()
        )
    });
    Ok(())
}
