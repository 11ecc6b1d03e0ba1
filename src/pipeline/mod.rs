//! The pipeline of `naohrl run` (collect → fit-hgp → pretrain → train for each configured
//! stage → eval-robustness): its [`Step`]s, their chained config hashes, and which of them
//! are up to date ([`crate::stamp`]). A step's hash covers the config sections it reads and
//! its upstream step's hash, so changing a training key reruns training and what follows,
//! never collection. Also the effective configs that shards record ([`effective`]), `naohrl
//! merge` and the stamps it writes ([`merge`]), and the run's `report.md` ([`report`]).

pub mod effective;
pub mod merge;
pub mod report;

use std::fmt;
use std::path::Path;

use serde::Serialize;

use crate::artifact;
use crate::config::Config;
use crate::stamp::{hash_parts, Stamp};
use crate::task::Stage;

/// A step of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    Collect,
    FitHgp,
    Pretrain,
    Train(Stage),
    EvalRobustness,
}

impl Step {
    /// The step's name, as `--until` takes it and its stamp file is named.
    pub fn name(self) -> String {
        match self {
            Step::Collect => "collect".into(),
            Step::FitHgp => "fit-hgp".into(),
            Step::Pretrain => "pretrain".into(),
            Step::Train(stage) => format!("train-{stage}"),
            Step::EvalRobustness => "eval-robustness".into(),
        }
    }

    /// Whether `--shard` splits the step (the others are shared and run once, before).
    pub fn is_sharded(self) -> bool {
        matches!(self, Step::Train(_) | Step::EvalRobustness)
    }
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// A step with its config hash and the outputs that must exist for it to count as done.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedStep {
    pub step: Step,
    pub config_hash: String,
    /// Paths relative to the run directory.
    pub outputs: Vec<String>,
}

impl PlannedStep {
    pub fn name(&self) -> String {
        self.step.name()
    }

    /// Its stamp in `run_dir` if that records this hash and the outputs still exist.
    pub fn up_to_date(&self, run_dir: &Path) -> Option<Stamp> {
        crate::stamp::up_to_date(run_dir, &self.name(), &self.config_hash)
    }

    /// The stamp of this step finished in `wall_time_s`.
    pub fn stamp(&self, wall_time_s: f64) -> Stamp {
        Stamp {
            step: self.name(),
            config_hash: self.config_hash.clone(),
            outputs: self.outputs.clone(),
            wall_time_s,
        }
    }
}

fn toml_of<T: Serialize>(value: &T) -> String {
    toml::to_string(value).expect("config sections serialise")
}

/// The pipeline's steps for `config`, with chained config hashes.
pub fn plan(config: &Config) -> Vec<PlannedStep> {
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
        PlannedStep {
            step: Step::Collect,
            config_hash: collect_hash,
            outputs: vec![artifact::DATASET_FILE.into()],
        },
        PlannedStep {
            step: Step::FitHgp,
            config_hash: fit_hash,
            outputs: vec![artifact::ACTION_TABLE_FILE.into()],
        },
        PlannedStep {
            step: Step::Pretrain,
            config_hash: pretrain_hash.clone(),
            outputs: vec![artifact::PRETRAINED_ACTOR_FILE.into()],
        },
    ];
    let mut train_hashes = Vec::new();
    for &stage in &config.run.stages {
        let hash = hash_parts(&[
            format!("train:{stage}"),
            pretrain_hash.clone(),
            toml_of(&config.ddpg),
            toml_of(&config.train),
            toml_of(&config.feedback),
        ]);
        train_hashes.push(hash.clone());
        steps.push(PlannedStep {
            step: Step::Train(stage),
            config_hash: hash,
            outputs: vec![format!(
                "{}/{stage}/{}",
                artifact::TRAIN_DIR,
                artifact::TABLE1_CSV
            )],
        });
    }
    if config.run.robustness {
        let mut parts = vec!["eval-robustness".to_string(), toml_of(&config.robustness)];
        parts.extend(train_hashes);
        steps.push(PlannedStep {
            step: Step::EvalRobustness,
            config_hash: hash_parts(&parts),
            outputs: vec![artifact::ROBUSTNESS_DIR.into()],
        });
    }
    steps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hashes(sets: &[&str]) -> Vec<(String, String)> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        plan(&Config::load(None, &sets).unwrap())
            .into_iter()
            .map(|s| (s.name(), s.config_hash))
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

    #[test]
    fn step_names_are_the_stamp_names() {
        let every_stage = ["run.stages=[\"uphill\", \"downhill\", \"rotating\"]".to_string()];
        let names: Vec<String> = plan(&Config::load(None, &every_stage).unwrap())
            .iter()
            .map(PlannedStep::name)
            .collect();
        assert_eq!(
            names,
            [
                "collect",
                "fit-hgp",
                "pretrain",
                "train-uphill",
                "train-downhill",
                "train-rotating",
                "eval-robustness"
            ]
        );
    }
}
