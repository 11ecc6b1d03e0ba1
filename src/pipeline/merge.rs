//! `naohrl merge <run dir>`: combines the shards of sharded `train` and `eval-robustness`
//! runs ([`crate::shard`]) into exactly the outputs one unsharded run writes, each stage
//! merging its own units ([`crate::train::merge`], [`crate::robustness::merge`]).
//!
//! Every unit with a `shards/` directory is merged: `train/<stage>/<method>/` (then each
//! such stage's `learning_curve.svg` and Table 1) and `robustness/`. Nothing is written
//! unless every unit's shards are complete and consistent: a missing, unfinished or
//! duplicated shard, shards of different N or of different configs, and results that are
//! not exactly the shards' share are all reported at once, each naming its shards.
//! Merging is idempotent; the shard directories are kept.
//!
//! When the run directory holds the `config.toml` of `naohrl run` and a merged unit was
//! made from exactly that config, the pipeline step it completes gets its stamp (so
//! `naohrl run` then skips it; its wall time is the slowest shard's, summed over a stage's
//! methods) and `report.md` is rewritten.

use std::path::{Path, PathBuf};

use super::report::StepTiming;
use super::{Digests, Step};
use crate::config::{Config, ConfigError};
use crate::shard::{read_shard_set, ShardSet};
use crate::task::Stage;
use crate::train::table::SummaryOptions;
use crate::train::Method;

/// Errors of `naohrl merge`.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// The run directory holds no unit with shards.
    #[error(
        "no shards to merge in {} (looked for train/<stage>/<method>/shards/ and \
         robustness/shards/): run `naohrl train`, `eval-robustness` or `run` with \
         --shard I/N first",
        .0.display()
    )]
    NoShards(PathBuf),
    /// Some unit's shards are not complete and consistent: one problem a line.
    #[error("merge refused, nothing written:\n{}", .0.join("\n"))]
    Refused(Vec<String>),
    /// The run directory's `config.toml` does not load.
    #[error("the run directory's config.toml")]
    RunConfig(#[source] ConfigError),
    #[error(transparent)]
    Train(#[from] crate::train::TrainError),
    #[error(transparent)]
    Robustness(#[from] crate::robustness::RobustnessError),
    #[error(transparent)]
    Artifact(#[from] crate::artifact::ArtifactError),
}

/// A unit merged.
#[derive(Debug, Clone, PartialEq)]
pub enum MergedUnit {
    Train {
        stage: Stage,
        method: Method,
        shards: usize,
        trials: usize,
        episodes: usize,
    },
    Robustness {
        shards: usize,
        grids: Vec<String>,
        rounds: usize,
    },
}

impl MergedUnit {
    /// `train/<stage>/<method>` or `robustness`.
    pub fn name(&self) -> String {
        match self {
            MergedUnit::Train { stage, method, .. } => format!("train/{stage}/{method}"),
            MergedUnit::Robustness { .. } => crate::artifact::ROBUSTNESS_DIR.into(),
        }
    }

    pub fn shards(&self) -> usize {
        match self {
            MergedUnit::Train { shards, .. } | MergedUnit::Robustness { shards, .. } => *shards,
        }
    }
}

/// What a merge did: the units merged and the pipeline steps it stamped.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeOutcome {
    pub units: Vec<MergedUnit>,
    pub stamped: Vec<String>,
}

/// A train unit's shards, loaded and checked.
struct TrainUnit {
    set: ShardSet,
    config: Config,
    merged: crate::train::merge::Merged,
}

/// The robustness unit's shards, loaded and checked: per grid, its rounds in job order.
struct RobustnessUnit {
    config: Config,
    set: ShardSet,
    merged: crate::robustness::merge::Merged,
}

/// Merges every unit with shards in `run_dir` (a directory), then stamps the steps they
/// complete and rewrites `report.md` (module doc).
pub fn merge(run_dir: &Path) -> Result<MergeOutcome, MergeError> {
    let (trains, robustness, problems) = load_units(run_dir);
    if trains.is_empty() && robustness.is_none() && problems.is_empty() {
        return Err(MergeError::NoShards(run_dir.to_path_buf()));
    }
    if !problems.is_empty() {
        return Err(MergeError::Refused(problems));
    }
    // Everything is complete: write what the unsharded runs write.
    let units = write_units(run_dir, &trains, robustness.as_ref())?;
    let stamped = stamp_and_report(run_dir, &trains, robustness.as_ref())?;
    Ok(MergeOutcome { units, stamped })
}

fn manifest_config(set: &ShardSet, unit: &str) -> Result<Config, String> {
    Config::from_toml_str(
        &set.first().config,
        &format!("{unit}: the shards' manifest"),
    )
    .map_err(|e| e.to_string())
}

fn load_train(
    run_dir: &Path,
    stage: Stage,
    method: Method,
    set: ShardSet,
) -> Result<TrainUnit, String> {
    let dir = crate::artifact::train_method_dir(run_dir, stage.name(), method.name());
    crate::train::merge::check_manifest(&set, stage, method).map_err(|e| e.to_string())?;
    let config = manifest_config(&set, &format!("train/{stage}/{method}"))?;
    let merged = crate::train::merge::load_shards(&dir, stage, method, &set, &config.train)
        .map_err(|e| e.to_string())?;
    Ok(TrainUnit {
        set,
        config,
        merged,
    })
}

fn load_robustness(set: ShardSet) -> Result<RobustnessUnit, String> {
    let unit = "robustness";
    if set.first().command != "eval-robustness" {
        return Err(format!(
            "{unit}: the shards' manifest is not eval-robustness's"
        ));
    }
    let config = manifest_config(&set, unit)?;
    let merged = crate::robustness::merge::load_shards(
        &set,
        &config.robustness,
        config.seed,
        config.env_spec(),
    )
    .map_err(|e| e.to_string())?;
    Ok(RobustnessUnit {
        config,
        set,
        merged,
    })
}

fn slowest_shard_s(set: &ShardSet) -> f64 {
    set.shards
        .iter()
        .map(|(_, m)| m.wall_time_s)
        .fold(0.0, f64::max)
}

/// The run directory's units with shards, each loaded and checked; the problems of those
/// that are not complete and consistent.
fn load_units(run_dir: &Path) -> (Vec<TrainUnit>, Option<RobustnessUnit>, Vec<String>) {
    let mut problems: Vec<String> = Vec::new();
    let mut trains: Vec<TrainUnit> = Vec::new();
    for stage in Stage::ALL {
        for method in Method::ALL {
            let unit = crate::artifact::train_method_dir(run_dir, stage.name(), method.name());
            if !unit.join(crate::shard::SHARDS_DIR).is_dir() {
                continue;
            }
            let rerun = format!(
                "`naohrl train --stage {stage} --method {method} --shard {{shard}}` (or `naohrl \
                 run --shard {{shard}}`) with the shards' config"
            );
            match read_shard_set(&unit, run_dir, &rerun)
                .map_err(|e| e.to_string())
                .and_then(|set| load_train(run_dir, stage, method, set))
            {
                Ok(t) => trains.push(t),
                Err(e) => problems.push(e),
            }
        }
    }
    let robustness_unit = run_dir.join(crate::artifact::ROBUSTNESS_DIR);
    let mut robustness = None;
    if robustness_unit.join(crate::shard::SHARDS_DIR).is_dir() {
        let rerun = "`naohrl eval-robustness --shard {shard}` (or `naohrl run --shard \
                     {shard}`) with the shards' config";
        match read_shard_set(&robustness_unit, run_dir, rerun)
            .map_err(|e| e.to_string())
            .and_then(load_robustness)
        {
            Ok(r) => robustness = Some(r),
            Err(e) => problems.push(e),
        }
    }
    (trains, robustness, problems)
}

/// Writes what the unsharded runs write, from every (complete) unit; returns the units.
fn write_units(
    run_dir: &Path,
    trains: &[TrainUnit],
    robustness: Option<&RobustnessUnit>,
) -> Result<Vec<MergedUnit>, MergeError> {
    let mut units = Vec::new();
    let mut stages: Vec<(Stage, SummaryOptions)> = Vec::new();
    for t in trains {
        crate::train::merge::write_merged(&t.merged)?;
        let stage = t.merged.stage;
        if !stages.iter().any(|(s, _)| *s == stage) {
            stages.push((stage, SummaryOptions::of(&t.config.train)));
        }
        units.push(MergedUnit::Train {
            stage,
            method: t.merged.method,
            shards: t.set.count,
            trials: t.merged.trials,
            episodes: t.merged.episodes,
        });
    }
    for (stage, summary) in &stages {
        crate::train::outputs::write_stage_outputs(
            &crate::artifact::train_stage_dir(run_dir, stage.name()),
            *stage,
            summary,
        )?;
    }
    if let Some(r) = robustness {
        let dir = run_dir.join(crate::artifact::ROBUSTNESS_DIR);
        crate::robustness::merge::write_merged(&dir, &r.config.robustness.controllers, &r.merged)?;
        units.push(MergedUnit::Robustness {
            shards: r.set.count,
            grids: r
                .merged
                .grids
                .iter()
                .map(|(g, _)| g.kind.name().to_string())
                .collect(),
            rounds: r.merged.plan.rounds,
        });
    }
    Ok(units)
}

/// With the `config.toml` of `naohrl run` in the run directory: stamps the pipeline steps
/// the merged units complete (made from exactly that config) and rewrites `report.md`.
/// Returns the stamped steps.
fn stamp_and_report(
    run_dir: &Path,
    trains: &[TrainUnit],
    robustness: Option<&RobustnessUnit>,
) -> Result<Vec<String>, MergeError> {
    let config_path = run_dir.join(crate::artifact::CONFIG_FILE);
    let Ok(text) = std::fs::read_to_string(&config_path) else {
        return Ok(Vec::new());
    };
    let config = Config::from_toml_str(&text, &config_path.display().to_string())
        .map_err(MergeError::RunConfig)?;
    let config = &config;
    let (mut stamped, mut timings) = (Vec::new(), Vec::new());
    let mut done = Digests::new();
    for step in &super::plan(config) {
        let wall_time_s = match step.step {
            Step::Train(stage) => {
                let mut total = Some(0.0);
                for name in &config.train.methods {
                    let Ok(method) = name.parse::<Method>() else {
                        // The config validated: every name is a method.
                        total = None;
                        continue;
                    };
                    let (_, hash) = super::effective::train(
                        config,
                        stage,
                        method,
                        config.train.episodes(stage),
                        config.train.trials,
                    );
                    let found = trains.iter().find(|t| {
                        t.merged.stage == stage
                            && t.merged.method == method
                            && t.set.first().config_hash == hash
                    });
                    total = match (total, found) {
                        (Some(sum), Some(t)) => Some(sum + slowest_shard_s(&t.set)),
                        _ => None,
                    };
                }
                total
            }
            Step::EvalRobustness => {
                let (_, hash) = super::effective::robustness(config, &config.robustness);
                robustness
                    .filter(|r| r.set.first().config_hash == hash)
                    .map(|r| slowest_shard_s(&r.set))
            }
            _ => None,
        };
        let (stamp, skipped) = match wall_time_s {
            Some(wall_time_s) => {
                let stamp = step.stamp(run_dir, &done, wall_time_s)?;
                crate::stamp::write_stamp(run_dir, &stamp)?;
                stamped.push(step.name());
                (stamp, false)
            }
            None => match step.up_to_date(run_dir, &done) {
                Some(stamp) => (stamp, true),
                None => continue,
            },
        };
        done.insert(step.name(), stamp.digest());
        timings.push(StepTiming {
            step: step.name(),
            wall_time_s: stamp.wall_time_s,
            skipped,
        });
    }
    super::report::write_report(run_dir, config, &timings)?;
    Ok(stamped)
}
