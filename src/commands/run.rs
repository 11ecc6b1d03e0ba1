//! naohrl run: every stage in sequence from one config (collect → fit-hgp → pretrain →
//! train for each configured stage → eval-robustness), then `report.md`.
//!
//! A step is skipped when its stamp (`<run dir>/stamps/<step>.json`) records the same
//! config hash and its outputs still exist, unless `--force`. Hashes chain: a step's hash
//! covers the config sections it reads and its upstream step's hash, so changing a training
//! key reruns training and what follows, never collection.
//!
//! `--until STEP` stops after that step. `--shard I/N` ([`crate::shard`]) runs shard I's
//! share of the steps that can be sharded, for a cluster array or background processes
//! (README, "Scaling out"): the shared steps (collect, fit-hgp, pretrain) must already be
//! up to date (`naohrl run --until pretrain`, once), and are never run by a shard. A shard
//! trains its trials of every stage and method that is not up to date; once those are
//! merged (`naohrl merge`, which stamps them), the same command runs its share of
//! eval-robustness. Shards write no stamps and no report: merge does.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::Ctx;
use crate::config::{Config, ConfigError, Stage};

/// `[run]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Stages to train and evaluate, in order (default all three).
    pub stages: Vec<Stage>,
    /// Run eval-robustness after training (default true).
    pub robustness: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            stages: Stage::ALL.to_vec(),
            robustness: true,
        }
    }
}

impl RunConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.stages.is_empty() {
            return Err(ConfigError::invalid(
                "run.stages",
                "needs at least one stage",
            ));
        }
        let mut seen = self.stages.clone();
        seen.sort();
        seen.dedup();
        if seen.len() != self.stages.len() {
            return Err(ConfigError::invalid("run.stages", "lists a stage twice"));
        }
        Ok(())
    }
}

/// Arguments of `naohrl run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Args {
    /// Rerun every step even if its artifacts are up to date.
    #[arg(long)]
    pub force: bool,
    /// Stop after this step (collect, fit-hgp, pretrain, train-<stage>, eval-robustness),
    /// e.g. `--until pretrain` before sharded training.
    #[arg(long, value_name = "STEP")]
    pub until: Option<String>,
    /// Run only shard I of N of the training, or once that is merged, of eval-robustness
    /// (needs `naohrl run --until pretrain` first; combine with `naohrl merge`).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::shard::ShardSpec>,
}

/// What a finished step leaves behind.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Stamp {
    pub step: String,
    pub config_hash: String,
    pub outputs: Vec<String>,
    pub wall_time_s: f64,
}

/// One step of the pipeline.
pub struct PipelineStep {
    pub name: String,
    pub config_hash: String,
    /// Paths relative to the run directory that must exist for the step to count as done.
    pub outputs: Vec<String>,
}

/// SHA-256 over length-prefixed parts, as hex (also the shards' config hash).
pub fn hash_parts(parts: &[String]) -> String {
    let mut hasher = Sha256::new();
    for part in parts {
        hasher.update((part.len() as u64).to_le_bytes());
        hasher.update(part.as_bytes());
    }
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn toml_of<T: Serialize>(value: &T) -> String {
    toml::to_string(value).expect("config sections serialise")
}

/// The pipeline's steps for `config`, with chained config hashes.
pub fn pipeline(config: &Config) -> Vec<PipelineStep> {
    let collect_hash = hash_parts(&[
        "collect".into(),
        config.seed.to_string(),
        toml_of(&config.stages),
        toml_of(&config.sim),
        toml_of(&config.gait),
        toml_of(&config.task),
        toml_of(&config.collect),
    ]);
    let fit_hash = hash_parts(&["fit-hgp".into(), collect_hash.clone(), toml_of(&config.hgp)]);
    let pretrain_hash = hash_parts(&[
        "pretrain".into(),
        fit_hash.clone(),
        toml_of(&config.pretrain),
    ]);
    let mut steps = vec![
        PipelineStep {
            name: "collect".into(),
            config_hash: collect_hash,
            outputs: vec!["dataset.mcap".into()],
        },
        PipelineStep {
            name: "fit-hgp".into(),
            config_hash: fit_hash,
            outputs: vec!["hgp/action_table.csv".into()],
        },
        PipelineStep {
            name: "pretrain".into(),
            config_hash: pretrain_hash.clone(),
            outputs: vec!["actor_pretrained.safetensors".into()],
        },
    ];
    let mut train_hashes = Vec::new();
    for stage in &config.run.stages {
        let hash = hash_parts(&[
            format!("train:{stage}"),
            pretrain_hash.clone(),
            toml_of(&config.ddpg),
            toml_of(&config.train),
            toml_of(&config.feedback),
        ]);
        train_hashes.push(hash.clone());
        steps.push(PipelineStep {
            name: format!("train-{stage}"),
            config_hash: hash,
            outputs: vec![format!("train/{stage}/table1.csv")],
        });
    }
    if config.run.robustness {
        let mut parts = vec!["eval-robustness".to_string(), toml_of(&config.robustness)];
        parts.extend(train_hashes);
        steps.push(PipelineStep {
            name: "eval-robustness".into(),
            config_hash: hash_parts(&parts),
            outputs: vec!["robustness".into()],
        });
    }
    steps
}

/// Where the stamp of `step` lives.
pub fn stamp_path(ctx: &Ctx, step: &str) -> PathBuf {
    ctx.path("stamps").join(format!("{step}.json"))
}

/// The stamp of `step` if it is up to date for `config_hash` and its outputs exist.
pub fn up_to_date(ctx: &Ctx, step: &PipelineStep) -> Option<Stamp> {
    let bytes = std::fs::read(stamp_path(ctx, &step.name)).ok()?;
    let stamp: Stamp = serde_json::from_slice(&bytes).ok()?;
    let outputs_exist = stamp.outputs.iter().all(|o| ctx.path(o).exists());
    (stamp.config_hash == step.config_hash && outputs_exist).then_some(stamp)
}

/// A command's arguments as if typed on the command line after its name (so `run` uses
/// each command's own defaults).
fn args_of<A: clap::Args + clap::FromArgMatches>(argv: &[&str]) -> anyhow::Result<A> {
    let command = A::augment_args(clap::Command::new("naohrl"));
    let matches =
        command.try_get_matches_from(std::iter::once("naohrl").chain(argv.iter().copied()))?;
    Ok(A::from_arg_matches(&matches)?)
}

/// Runs `step`; `extra` is passed to its command (`--shard I/N`).
fn run_step(ctx: &Ctx, step: &PipelineStep, extra: &[&str]) -> anyhow::Result<()> {
    use super::{collect, eval_robustness, fit_hgp, pretrain, train};
    match step.name.as_str() {
        "collect" => collect::execute(ctx, &args_of(&[])?),
        "fit-hgp" => fit_hgp::execute(ctx, &args_of(&[])?),
        "pretrain" => pretrain::execute(ctx, &args_of(&[])?),
        "eval-robustness" => eval_robustness::execute(ctx, &args_of(extra)?),
        name => {
            let stage = name
                .strip_prefix("train-")
                .with_context(|| format!("unknown pipeline step {name}"))?;
            for method in &ctx.config.train.methods {
                ctx.log(format!("run: train --stage {stage} --method {method}"));
                let mut argv = vec!["--stage", stage, "--method", method.as_str()];
                argv.extend_from_slice(extra);
                train::execute(ctx, &args_of(&argv)?)?;
            }
            Ok(())
        }
    }
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let steps = pipeline(&ctx.config);
    let usage = |message: String| -> anyhow::Error { super::UsageError::Invalid(message).into() };
    if let Some(until) = &args.until {
        if !steps.iter().any(|s| &s.name == until) {
            let names: Vec<&str> = steps.iter().map(|s| s.name.as_str()).collect();
            return Err(usage(format!(
                "--until {until:?}: not a step of this config's pipeline ({})",
                names.join(", ")
            )));
        }
    }
    if args.shard.is_some() && args.force {
        return Err(usage(
            "--force does not go with --shard: delete stamps/<step>.json to redo a step".into(),
        ));
    }
    crate::artifact::ensure_dir(&ctx.run_dir)?;
    crate::artifact::write_bytes_atomic(&ctx.path("config.toml"), ctx.config.to_toml().as_bytes())?;
    let mut timings: Vec<(String, f64, bool)> = Vec::new();
    let (mut shard_ran, mut robustness_waits) = (Vec::<String>::new(), false);
    for step in steps {
        let last = args.until.as_deref() == Some(step.name.as_str());
        if !args.force {
            if let Some(stamp) = up_to_date(ctx, &step) {
                ctx.log(format!("run: {} is up to date, skipped", step.name));
                timings.push((step.name.clone(), stamp.wall_time_s, true));
                if last {
                    break;
                }
                continue;
            }
        }
        if let Some(shard) = args.shard {
            if !(step.name.starts_with("train-") || step.name == "eval-robustness") {
                return Err(usage(format!(
                    "run --shard: step {} is not up to date; the shared steps run once, before \
                     the shards: `naohrl run --until pretrain` with the same config",
                    step.name
                )));
            }
            if step.name == "eval-robustness" && !shard_ran.is_empty() {
                robustness_waits = true; // it needs the merged training outputs
                break;
            }
            ctx.log(format!("run: {} (shard {shard}) ...", step.name));
            run_step(ctx, &step, &["--shard", &shard.to_string()])
                .with_context(|| format!("step {} of naohrl run --shard {shard}", step.name))?;
            shard_ran.push(step.name.clone());
            if last {
                break;
            }
            continue;
        }
        ctx.log(format!("run: {} ...", step.name));
        let started = Instant::now();
        run_step(ctx, &step, &[]).with_context(|| format!("step {} of naohrl run", step.name))?;
        let wall_time_s = started.elapsed().as_secs_f64();
        let stamp = Stamp {
            step: step.name.clone(),
            config_hash: step.config_hash.clone(),
            outputs: step.outputs.clone(),
            wall_time_s,
        };
        crate::artifact::write_bytes_atomic(
            &stamp_path(ctx, &step.name),
            &serde_json::to_vec_pretty(&stamp)?,
        )?;
        timings.push((step.name.clone(), wall_time_s, false));
        if last {
            break;
        }
    }
    if let Some(shard) = args.shard {
        let dir = ctx.run_dir.display();
        let next = if shard_ran.is_empty() {
            "nothing to do: every step is up to date".to_string()
        } else if robustness_waits {
            format!(
                "when all {} shards are done: `naohrl merge {dir}`, then the same `naohrl run \
                 --shard` again for eval-robustness, then `naohrl merge {dir}`",
                shard.count
            )
        } else {
            format!(
                "when all {} shards are done: `naohrl merge {dir}`",
                shard.count
            )
        };
        let summary = serde_json::json!({
            "run_dir": dir.to_string(), "shard": shard.to_string(), "steps": shard_ran,
            "next": next,
        });
        ctx.emit(&summary, || {
            format!("run shard {shard}: {} done; {next}", shard_ran.join(", "))
        });
        return Ok(());
    }
    let step_timings: Vec<crate::report::StepTiming> = timings
        .iter()
        .map(|(step, wall_time_s, skipped)| crate::report::StepTiming {
            step: step.clone(),
            wall_time_s: *wall_time_s,
            skipped: *skipped,
        })
        .collect();
    crate::report::write_report(&ctx.run_dir, &ctx.config, &step_timings)?;
    let summary = serde_json::json!({
        "run_dir": ctx.run_dir.display().to_string(),
        "steps": timings.iter().map(|(n, t, skipped)| serde_json::json!({
            "step": n, "wall_time_s": t, "skipped": skipped
        })).collect::<Vec<_>>(),
    });
    ctx.emit(&summary, || {
        let mut text = format!("run finished: {}\n", ctx.path("report.md").display());
        for (name, t, skipped) in &timings {
            let note = if *skipped {
                " (skipped, time of the last run)"
            } else {
                ""
            };
            text.push_str(&format!("  {name:<18} {t:>9.1} s{note}\n"));
        }
        text
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hashes(sets: &[&str]) -> Vec<(String, String)> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        pipeline(&Config::load(None, &sets).unwrap())
            .into_iter()
            .map(|s| (s.name, s.config_hash))
            .collect()
    }

    #[test]
    fn changing_a_training_key_reruns_training_and_after_but_not_collection() {
        let base = hashes(&[]);
        assert_eq!(base, hashes(&[]), "hashes are deterministic");
        let changed = hashes(&["ddpg.gamma=0.95"]);
        for ((name, a), (_, b)) in base.iter().zip(&changed) {
            let upstream = ["collect", "fit-hgp", "pretrain"].contains(&name.as_str());
            assert_eq!(a == b, upstream, "{name}");
        }
        let reseeded = hashes(&["seed=2"]);
        assert!(base.iter().zip(&reseeded).all(|(a, b)| a.1 != b.1));
    }
}
