//! naohrl merge <run dir>: combines the shards of sharded `train` and `eval-robustness`
//! runs ([`crate::shard`]) into exactly the outputs one unsharded run writes, with the same
//! writer functions.
//!
//! Every unit with a `shards/` directory is merged: `train/<stage>/<method>/` (then each
//! such stage's `learning_curve.svg` and Table 1) and `robustness/`. Nothing is written
//! unless every unit's shards are complete and consistent: a missing, unfinished or
//! duplicated shard, shards of different N or of different configs, and results that are
//! not exactly the shards' share are all reported at once, each naming its shards, with
//! exit status 2. Merging is idempotent; the shard directories are kept.
//!
//! When the run directory holds the `config.toml` of `naohrl run` and a merged unit was
//! made from exactly that config, the pipeline step it completes gets its stamp (so
//! `naohrl run` then skips it; its wall time is the slowest shard's, summed over a stage's
//! methods) and `report.md` is rewritten.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::json;

use super::{Ctx, UsageError};
use crate::config::Config;
use crate::pipeline::{report::StepTiming, Step};
use crate::robustness::merge::{load_shards, write_merged, Merged};
use crate::shard::{read_shard_set, ShardSet, ShardSpec};
use crate::task::Stage;
use crate::train::record::{read_episodes_csv, read_evaluations_csv, EpisodeRecord, EvalRecord};
use crate::train::table::SummaryOptions;
use crate::train::Method;

/// Arguments of `naohrl merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The run directory whose shards to merge (default: --run-dir, else runs/<config name>/).
    #[arg(value_name = "RUN_DIR")]
    pub dir: Option<PathBuf>,
}

/// A train unit's shards, loaded and checked.
struct TrainMerge {
    stage: Stage,
    method: Method,
    dir: PathBuf,
    config: Config,
    set: ShardSet,
    records: Vec<EpisodeRecord>,
    evaluations: Vec<EvalRecord>,
}

/// The robustness unit's shards, loaded and checked: per grid, its rounds in job order.
struct RobustnessMerge {
    config: Config,
    set: ShardSet,
    merged: Merged,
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
) -> Result<TrainMerge, String> {
    let dir = run_dir.join("train").join(stage.name()).join(method.name());
    let unit = format!("train/{stage}/{method}");
    let m = set.first();
    if m.command != "train"
        || m.stage.as_deref() != Some(stage.name())
        || m.method.as_deref() != Some(method.name())
    {
        return Err(format!(
            "{unit}: the shards' manifest is for {} {:?} {:?}",
            m.command, m.stage, m.method
        ));
    }
    let config = manifest_config(&set, &unit)?;
    let (trials, episodes) = (config.train.trials, config.train.episodes(stage));
    let mut problems = Vec::new();
    let (records, evaluations) = read_train_shards(&set, &unit, &mut problems)?;
    check_episodes(&records, &set, &unit, (trials, episodes), &mut problems);
    problems.extend(shared_file_problems(&dir, method, &set, &unit, trials));
    if !problems.is_empty() {
        return Err(problems.join("\n"));
    }
    Ok(TrainMerge {
        stage,
        method,
        dir,
        config,
        set,
        records,
        evaluations,
    })
}

/// Every shard's episode records and evaluations, sorted; pushes the trials a shard holds
/// that are not its own onto `problems`.
fn read_train_shards(
    set: &ShardSet,
    unit: &str,
    problems: &mut Vec<String>,
) -> Result<(Vec<EpisodeRecord>, Vec<EvalRecord>), String> {
    let mut records = Vec::new();
    let mut evaluations = Vec::new();
    for (path, manifest) in &set.shards {
        let shard_records =
            read_episodes_csv(&path.join("episodes.csv")).map_err(|e| e.to_string())?;
        let evals_path = path.join(crate::artifact::EVALUATIONS_FILE);
        if evals_path.exists() {
            evaluations.extend(read_evaluations_csv(&evals_path).map_err(|e| e.to_string())?);
        }
        if let Some(r) = shard_records
            .iter()
            .find(|r| ShardSpec::owner(r.trial, set.count) != manifest.spec())
        {
            problems.push(format!(
                "{unit}: shard {} holds trial {}, which is shard {}'s",
                manifest.spec(),
                r.trial,
                ShardSpec::owner(r.trial, set.count)
            ));
        }
        records.extend(shard_records);
    }
    records.sort_by_key(|r| (r.trial, r.episode));
    // Each trial's evaluations stay in the order it made them.
    evaluations.sort_by_key(|e| (e.trial, e.after_episodes, e.eval_episode));
    Ok((records, evaluations))
}

/// Unless the records are exactly trials 0..trials × episodes 0..episodes: adds the
/// trials that are short (or, if there is no problem yet, that the records are not those).
fn check_episodes(
    records: &[EpisodeRecord],
    set: &ShardSet,
    unit: &str,
    (trials, episodes): (usize, usize),
    problems: &mut Vec<String>,
) {
    let keys: Vec<(usize, usize)> = records.iter().map(|r| (r.trial, r.episode)).collect();
    let expected: Vec<(usize, usize)> = (0..trials)
        .flat_map(|k| (0..episodes).map(move |e| (k, e)))
        .collect();
    if keys != expected {
        for k in 0..trials {
            let have = keys.iter().filter(|(t, _)| *t == k).count();
            if have != episodes {
                problems.push(format!(
                    "{unit}: trial {k} has {have} of {episodes} episodes (shard {})",
                    ShardSpec::owner(k, set.count)
                ));
            }
        }
        if problems.is_empty() {
            problems.push(format!(
                "{unit}: the episode records are not trials 0..{trials} × episodes 0..{episodes}"
            ));
        }
    }
}

/// Per-trial files are written by the shard that ran the trial, into the shared run
/// directory: the ones missing there.
fn shared_file_problems(
    dir: &Path,
    method: Method,
    set: &ShardSet,
    unit: &str,
    trials: usize,
) -> Vec<String> {
    let mut needed = vec![(0, "cop_first_last.csv".to_string())];
    if method.is_ddpg() {
        needed.push((0, "policy.safetensors".into()));
        needed.extend((0..trials).map(|k| (k, format!("policy_trial{k}.safetensors"))));
    }
    needed
        .into_iter()
        .filter(|(_, file)| !dir.join(file).exists())
        .map(|(k, file)| {
            format!(
                "{unit}/{file} is missing: shard {} writes it into the run directory (the \
                 shards must share it)",
                ShardSpec::owner(k, set.count)
            )
        })
        .collect()
}

fn load_robustness(set: ShardSet) -> Result<RobustnessMerge, String> {
    let unit = "robustness";
    if set.first().command != "eval-robustness" {
        return Err(format!(
            "{unit}: the shards' manifest is not eval-robustness's"
        ));
    }
    let config = manifest_config(&set, unit)?;
    let merged = load_shards(&set, &config.robustness, config.seed, config.env_spec())
        .map_err(|e| e.to_string())?;
    Ok(RobustnessMerge {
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
fn load_units(run_dir: &Path) -> (Vec<TrainMerge>, Option<RobustnessMerge>, Vec<String>) {
    let mut problems: Vec<String> = Vec::new();
    let mut trains: Vec<TrainMerge> = Vec::new();
    for stage in Stage::ALL {
        for method in Method::ALL {
            let unit = run_dir.join("train").join(stage.name()).join(method.name());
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

/// Writes what the unsharded runs write, from every (complete) unit; returns each unit's
/// summary.
fn write_units(
    run_dir: &Path,
    trains: &[TrainMerge],
    robustness: Option<&RobustnessMerge>,
) -> anyhow::Result<Vec<serde_json::Value>> {
    let mut merged = Vec::new();
    let mut stages: Vec<(Stage, SummaryOptions)> = Vec::new();
    for t in trains {
        crate::train::outputs::write_method_outputs(
            &t.dir,
            t.stage,
            t.method,
            t.config.train.trials,
            &t.records,
            &t.evaluations,
        )?;
        if !stages.iter().any(|(s, _)| *s == t.stage) {
            stages.push((t.stage, SummaryOptions::of(&t.config.train)));
        }
        merged.push(json!({
            "unit": format!("train/{}/{}", t.stage, t.method), "shards": t.set.count,
            "trials": t.config.train.trials, "episodes": t.config.train.episodes(t.stage),
        }));
    }
    for (stage, summary) in &stages {
        crate::train::outputs::write_stage_outputs(
            &run_dir.join("train").join(stage.name()),
            *stage,
            summary,
        )?;
    }
    if let Some(r) = robustness {
        let dir = run_dir.join(crate::artifact::ROBUSTNESS_DIR);
        write_merged(&dir, &r.config.robustness.controllers, &r.merged)?;
        merged.push(json!({
            "unit": "robustness", "shards": r.set.count,
            "grids": r.merged.grids.iter().map(|(g, _)| g.kind.name()).collect::<Vec<_>>(),
            "rounds": r.merged.plan.rounds,
        }));
    }
    Ok(merged)
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let run_dir = args.dir.clone().unwrap_or_else(|| ctx.run_dir.clone());
    if !run_dir.is_dir() {
        return Err(
            UsageError::Invalid(format!("{} is not a run directory", run_dir.display())).into(),
        );
    }
    let (trains, robustness, problems) = load_units(&run_dir);
    if trains.is_empty() && robustness.is_none() && problems.is_empty() {
        return Err(UsageError::Invalid(format!(
            "no shards to merge in {} (looked for train/<stage>/<method>/shards/ and \
             robustness/shards/): run `naohrl train`, `eval-robustness` or `run` with \
             --shard I/N first",
            run_dir.display()
        ))
        .into());
    }
    if !problems.is_empty() {
        return Err(UsageError::Invalid(format!(
            "merge refused, nothing written:\n{}",
            problems.join("\n")
        ))
        .into());
    }
    // Everything is complete: write what the unsharded runs write.
    let merged = write_units(&run_dir, &trains, robustness.as_ref())?;
    let stamped = stamp_and_report(&run_dir, &trains, robustness.as_ref())?;
    let summary = json!({
        "summary": true, "command": "merge", "run_dir": run_dir.display().to_string(),
        "merged": merged, "stamped": stamped,
    });
    ctx.emit(&summary, || {
        let mut text = format!("merged into {}:\n", run_dir.display());
        for m in &merged {
            text.push_str(&format!(
                "  {} ({} shards)\n",
                m["unit"].as_str().unwrap_or(""),
                m["shards"]
            ));
        }
        if !stamped.is_empty() {
            text.push_str(&format!(
                "  steps of naohrl run now up to date: {}; report.md rewritten",
                stamped.join(", ")
            ));
        }
        text.trim_end().to_string()
    });
    Ok(())
}

/// With the `config.toml` of `naohrl run` in the run directory: stamps the pipeline steps
/// the merged units complete (made from exactly that config) and rewrites `report.md`.
/// Returns the stamped steps.
fn stamp_and_report(
    run_dir: &Path,
    trains: &[TrainMerge],
    robustness: Option<&RobustnessMerge>,
) -> anyhow::Result<Vec<String>> {
    let config_path = run_dir.join("config.toml");
    let Ok(text) = std::fs::read_to_string(&config_path) else {
        return Ok(Vec::new());
    };
    let config = Config::from_toml_str(&text, &config_path.display().to_string())
        .with_context(|| "the run directory's config.toml".to_string())?;
    let config = &config;
    let mut stamped = Vec::new();
    let steps = crate::pipeline::plan(config);
    for step in &steps {
        let wall_time_s = match step.step {
            Step::Train(stage) => {
                let mut total = Some(0.0);
                for name in &config.train.methods {
                    let method: Method = name.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
                    let (_, hash) = crate::pipeline::effective::train(
                        config,
                        stage,
                        method,
                        config.train.episodes(stage),
                        config.train.trials,
                    );
                    let found = trains.iter().find(|t| {
                        t.stage == stage && t.method == method && t.set.first().config_hash == hash
                    });
                    total = match (total, found) {
                        (Some(sum), Some(t)) => Some(sum + slowest_shard_s(&t.set)),
                        _ => None,
                    };
                }
                total
            }
            Step::EvalRobustness => {
                let (_, hash) = crate::pipeline::effective::robustness(config, &config.robustness);
                robustness
                    .filter(|r| r.set.first().config_hash == hash)
                    .map(|r| slowest_shard_s(&r.set))
            }
            _ => None,
        };
        let Some(wall_time_s) = wall_time_s else {
            continue;
        };
        crate::stamp::write_stamp(run_dir, &step.stamp(wall_time_s))?;
        stamped.push(step.name());
    }
    let timings: Vec<StepTiming> = steps
        .iter()
        .filter_map(|step| {
            step.up_to_date(run_dir).map(|stamp| StepTiming {
                step: step.name(),
                wall_time_s: stamp.wall_time_s,
                skipped: !stamped.contains(&step.name()),
            })
        })
        .collect();
    crate::pipeline::report::write_report(run_dir, config, &timings)?;
    Ok(stamped)
}
