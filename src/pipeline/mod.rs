//! The pipeline of `naohrl run` (collect → fit-hgp → pretrain → train for each configured
//! stage → eval-robustness): its [`Step`]s, their chained config hashes, and which of them
//! are up to date ([`crate::stamp`]). A step's hash covers the config sections it reads and
//! its upstream step's hash, so changing a training key reruns training and what follows,
//! never collection. Also the effective configs that shards record ([`effective`]), `naohrl
//! merge` and the stamps it writes ([`merge`]), and the run's `report.md` ([`report`]).

pub mod effective;
pub mod merge;
pub mod report;

use std::collections::BTreeMap;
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

/// A step with its config hash, what it reads and what it makes.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedStep {
    pub step: Step,
    pub config_hash: String,
    /// Paths relative to the run directory that must exist for it to count as done.
    pub outputs: Vec<String>,
    /// Files and directories (relative) whose every file is a result of the step: their
    /// content hashes go into its stamp ([`crate::stamp::hash_outputs`]).
    pub results: Vec<String>,
    /// The earlier steps whose outputs it reads.
    pub upstream: Vec<Step>,
}

/// Why a step is not up to date.
#[derive(Debug, Clone, PartialEq)]
pub enum Stale {
    /// Never finished here (or its stamp is of an older naohrl).
    NoStamp,
    /// Made with another config.
    Config,
    /// Made from other outputs of an upstream step.
    Upstream(Step),
    /// A required output is missing.
    Missing(String),
    /// A result file was rewritten, added or removed since the step made it.
    Changed(String),
}

impl fmt::Display for Stale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stale::NoStamp => f.write_str("not done yet"),
            Stale::Config => f.write_str("the config changed"),
            Stale::Upstream(step) => write!(f, "{step}'s outputs changed"),
            Stale::Missing(path) => write!(f, "{path} is missing"),
            Stale::Changed(path) => write!(f, "{path} changed since the step made it"),
        }
    }
}

/// The output digest of every step found up to date so far, by name (what the next
/// steps' stamps record as their inputs).
pub type Digests = BTreeMap<String, String>;

impl PlannedStep {
    pub fn name(&self) -> String {
        self.step.name()
    }

    /// The digests of its upstream steps in `done` ("" for one not up to date).
    pub fn inputs(&self, done: &Digests) -> BTreeMap<String, String> {
        self.upstream
            .iter()
            .map(|s| {
                let name = s.name();
                let digest = done.get(&name).cloned().unwrap_or_default();
                (name, digest)
            })
            .collect()
    }

    /// Its stamp in `run_dir` if that records this config hash and the upstream digests of
    /// `done`, the required outputs exist, and every result file is as the step made it.
    pub fn check(&self, run_dir: &Path, done: &Digests) -> Result<Stamp, Stale> {
        let stamp = crate::stamp::read_stamp(run_dir, &self.name()).ok_or(Stale::NoStamp)?;
        if stamp.config_hash != self.config_hash {
            return Err(Stale::Config);
        }
        let inputs = self.inputs(done);
        if let Some(step) = self
            .upstream
            .iter()
            .find(|s| stamp.inputs.get(&s.name()) != inputs.get(&s.name()))
        {
            return Err(Stale::Upstream(*step));
        }
        if let Some(missing) = self.outputs.iter().find(|o| !run_dir.join(o).exists()) {
            return Err(Stale::Missing(missing.clone()));
        }
        let now = crate::stamp::hash_outputs(run_dir, &self.results)
            .map_err(|e| Stale::Changed(e.to_string()))?;
        if let Some(path) = now
            .iter()
            .find(|(path, hash)| stamp.outputs.get(*path) != Some(*hash))
            .map(|(path, _)| path)
            .or_else(|| stamp.outputs.keys().find(|p| !now.contains_key(*p)))
        {
            return Err(Stale::Changed(path.clone()));
        }
        Ok(stamp)
    }

    /// [`PlannedStep::check`], as an option.
    pub fn up_to_date(&self, run_dir: &Path, done: &Digests) -> Option<Stamp> {
        self.check(run_dir, done).ok()
    }

    /// The stamp of this step finished in `wall_time_s`, from its results as they are now
    /// and the upstream digests of `done`.
    pub fn stamp(
        &self,
        run_dir: &Path,
        done: &Digests,
        wall_time_s: f64,
    ) -> Result<Stamp, crate::artifact::ArtifactError> {
        Ok(Stamp {
            step: self.name(),
            config_hash: self.config_hash.clone(),
            inputs: self.inputs(done),
            outputs: crate::stamp::hash_outputs(run_dir, &self.results)?,
            wall_time_s,
        })
    }
}

/// Each step's stamp if it is up to date, in order (each judged on the digests of the
/// steps before it).
pub fn status(run_dir: &Path, steps: &[PlannedStep]) -> Vec<Option<Stamp>> {
    let mut done = Digests::new();
    steps
        .iter()
        .map(|step| {
            let stamp = step.up_to_date(run_dir, &done);
            if let Some(s) = &stamp {
                done.insert(step.name(), s.digest());
            }
            stamp
        })
        .collect()
}

/// Removes the stamp of `step` in `run_dir`: a command is about to rewrite its outputs
/// (so a killed or differently configured command never leaves it looking done).
pub fn invalidate(run_dir: &Path, step: Step) -> Result<(), crate::artifact::ArtifactError> {
    crate::stamp::remove_stamp(run_dir, &step.name())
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
    // The gait-step table searches within the actor's bound; the actor is fitted with its
    // widths and bound, in the learner's frame.
    let fit_hash = hash_parts(&[
        "fit-hgp".into(),
        collect_hash.clone(),
        toml_of(&config.hgp),
        format!("actor bound {}", config.ddpg.action_bound_rad),
    ]);
    let pretrain_hash = hash_parts(&[
        "pretrain".into(),
        fit_hash.clone(),
        toml_of(&config.pretrain),
        format!(
            "actor {:?} bound {} inputs {}",
            config.ddpg.actor_hidden,
            config.ddpg.action_bound_rad,
            config.train.learner_inputs().to_meta()
        ),
    ]);
    let mut steps = vec![
        PlannedStep {
            step: Step::Collect,
            config_hash: collect_hash,
            outputs: vec![artifact::DATASET_FILE.into()],
            results: vec![artifact::DATASET_FILE.into()],
            upstream: vec![],
        },
        PlannedStep {
            step: Step::FitHgp,
            config_hash: fit_hash,
            outputs: vec![artifact::ACTION_TABLE_FILE.into()],
            results: vec![artifact::HGP_DIR.into()],
            upstream: vec![Step::Collect],
        },
        PlannedStep {
            step: Step::Pretrain,
            config_hash: pretrain_hash.clone(),
            outputs: vec![artifact::PRETRAINED_ACTOR_FILE.into()],
            results: vec![
                artifact::PRETRAINED_ACTOR_FILE.into(),
                artifact::PRETRAIN_DIR.into(),
            ],
            upstream: vec![Step::Collect, Step::FitHgp],
        },
    ];
    let shared = vec![Step::Collect, Step::FitHgp, Step::Pretrain];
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
            results: vec![format!("{}/{stage}", artifact::TRAIN_DIR)],
            upstream: shared.clone(),
        });
    }
    if config.run.robustness {
        let mut parts = vec!["eval-robustness".to_string(), toml_of(&config.robustness)];
        parts.extend(train_hashes);
        let mut upstream = shared;
        upstream.extend(config.run.stages.iter().map(|&s| Step::Train(s)));
        steps.push(PlannedStep {
            step: Step::EvalRobustness,
            config_hash: hash_parts(&parts),
            outputs: vec![artifact::ROBUSTNESS_DIR.into()],
            results: vec![artifact::ROBUSTNESS_DIR.into()],
            upstream,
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

    /// A stamp used to hash the config only, so a rewritten output looked done (#28).
    #[test]
    fn a_step_is_up_to_date_only_with_its_config_its_inputs_and_its_files() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let steps = plan(&Config::load(None, &[]).unwrap());
        let (collect, fit) = (&steps[0], &steps[1]);
        assert_eq!(collect.check(run, &Digests::new()), Err(Stale::NoStamp));
        std::fs::write(run.join(artifact::DATASET_FILE), b"data").unwrap();
        let stamp = collect.stamp(run, &Digests::new(), 1.0).unwrap();
        crate::stamp::write_stamp(run, &stamp).unwrap();
        assert_eq!(collect.check(run, &Digests::new()), Ok(stamp.clone()));
        std::fs::write(run.join(artifact::DATASET_FILE), b"other").unwrap();
        assert_eq!(
            collect.check(run, &Digests::new()),
            Err(Stale::Changed(artifact::DATASET_FILE.into()))
        );
        std::fs::write(run.join(artifact::DATASET_FILE), b"data").unwrap();
        let mut other = collect.clone();
        other.config_hash = "another".into();
        assert_eq!(other.check(run, &Digests::new()), Err(Stale::Config));

        // fit-hgp, made from this dataset, then the dataset remade differently.
        std::fs::create_dir_all(run.join(artifact::HGP_DIR)).unwrap();
        std::fs::write(run.join(artifact::ACTION_TABLE_FILE), b"table").unwrap();
        let done: Digests = [("collect".to_string(), stamp.digest())].into();
        crate::stamp::write_stamp(run, &fit.stamp(run, &done, 1.0).unwrap()).unwrap();
        assert!(fit.check(run, &done).is_ok());
        let remade: Digests = [("collect".to_string(), "new".to_string())].into();
        assert_eq!(fit.check(run, &remade), Err(Stale::Upstream(Step::Collect)));
        std::fs::write(run.join("hgp/model.json"), b"{}").unwrap();
        assert_eq!(
            fit.check(run, &done),
            Err(Stale::Changed("hgp/model.json".into()))
        );
        std::fs::remove_file(run.join(artifact::ACTION_TABLE_FILE)).unwrap();
        assert_eq!(
            fit.check(run, &done),
            Err(Stale::Missing(artifact::ACTION_TABLE_FILE.into()))
        );
        let status = status(run, &steps);
        assert!(status[0].is_some() && status[1].is_none());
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
