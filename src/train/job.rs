//! One `naohrl train` job: a method on a stage for K episodes × T trials (all of them, or
//! one shard's), from the checks before any work through the trials in parallel to the
//! files they leave in `train/<stage>/<method>/`. The command supplies the config sections
//! and run paths, prints, and maps [`TrainError`]s to exit statuses.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rayon::prelude::*;

use super::controllers::{require, TrialControllers};
use super::outputs::{write_method_outputs, write_stage_outputs};
use super::record::{
    write_cop_csv, write_episodes_csv, write_evaluations_csv, EpisodeRecord, EvalRecord,
};
use super::table::Table1Row;
use super::trial::{
    run_trial, run_trial_watched, trial_seed, EpisodeWatch, EvalPlan, TrialOutcome, TrialPlan,
};
use super::{figures, Method, TrainConfig, TrainError};
use crate::artifact::{
    trial_checkpoint, trial_policy_file, CHECKPOINT_DIR, COP_FIRST_LAST_CSV, COP_FIRST_LAST_SVG,
    EVALUATIONS_FILE, HGP_DIR, POLICY_FILE,
};
use crate::control::feedback::FeedbackConfig;
use crate::control::StepObserver;
use crate::progress::Progress;
use crate::rl::ddpg_config::DdpgConfig;
use crate::shard::ShardSpec;
use crate::sim::PlatformSpec;
use crate::task::{BalanceEnv, EnvSpec, Stage};

/// What a train job runs on: the config sections it reads and the command line's choices.
pub struct TrainJob<'a> {
    pub train: &'a TrainConfig,
    pub ddpg: &'a DdpgConfig,
    pub feedback: &'a FeedbackConfig,
    /// Every trial's environment (and `[task]`, which the feedback baseline reads).
    pub env: EnvSpec<'a>,
    /// The root seed.
    pub seed: u64,
    pub stage: Stage,
    /// The stage's platform.
    pub platform: PlatformSpec,
    pub method: Method,
    /// Episodes per trial and trials of the whole (unsharded) job.
    pub episodes: usize,
    pub trials: usize,
    /// Run only this shard's trials.
    pub shard: Option<ShardSpec>,
    /// Continue every trial from its checkpoint, if it has one.
    pub resume: bool,
    /// Test hook: stop every trial once this many episodes are done ([`TrialPlan`]).
    pub interrupt_after: Option<usize>,
    /// The run directory: the inputs (pretrained actor, dataset, `hgp/`) and the outputs.
    pub run_dir: &'a Path,
}

/// Trial 0's training episodes shown to `observer` (e.g. the live view), every `every`-th.
pub struct TrialZeroWatch<'a> {
    pub every: usize,
    pub observer: &'a Mutex<dyn StepObserver<BalanceEnv> + Send + 'a>,
}

/// The records of every trial of a job, in trial order.
pub struct JobRecords {
    pub episodes: Vec<EpisodeRecord>,
    pub evaluations: Vec<EvalRecord>,
}

impl JobRecords {
    pub fn of(outcomes: &[TrialOutcome]) -> JobRecords {
        JobRecords {
            episodes: outcomes
                .iter()
                .flat_map(|o| o.state.records.clone())
                .collect(),
            evaluations: outcomes
                .iter()
                .flat_map(|o| o.state.evaluations.clone())
                .collect(),
        }
    }
}

/// What a shard's manifest records of the job's effective config (the command computes it).
pub struct ShardConfig {
    pub toml: String,
    pub hash: String,
}

impl<'a> TrainJob<'a> {
    /// `train/<stage>/`.
    pub fn stage_dir(&self) -> PathBuf {
        crate::artifact::train_stage_dir(self.run_dir, self.stage.name())
    }

    /// `train/<stage>/<method>/`.
    pub fn method_dir(&self) -> PathBuf {
        self.stage_dir().join(self.method.name())
    }

    /// Checks everything the trials need before any work starts (inputs, a first
    /// controller) and plans this job's trials; writes nothing.
    pub fn plan(&'a self) -> Result<PlannedJob<'a>, TrainError> {
        let controllers = TrialControllers::new(self)?;
        if self.method == Method::ModelBased {
            require(self.run_dir.join(HGP_DIR), "naohrl fit-hgp")?;
        }
        controllers.controller(0)?; // fails early on a bad setup
        let out = self.method_dir();
        let max_steps = self.train.step_cap();
        let fingerprint = self.fingerprint(max_steps)?;
        let plans = (0..self.trials)
            .filter(|&k| self.shard.is_none_or(|s| s.owns(k)))
            .map(|k| TrialPlan {
                trial: k,
                seed: trial_seed(self.seed, self.stage, self.method, k),
                episodes: self.episodes,
                max_steps,
                checkpoint_interval: self.train.checkpoint_interval,
                checkpoint_path: trial_checkpoint(&out, k),
                fingerprint: fingerprint.clone(),
                cop_samples_per_foot: self.train.cop_samples_per_foot,
                eval: EvalPlan::for_trial(self.train, self.seed, self.stage, k),
                interrupt_after: self.interrupt_after,
            })
            .collect();
        Ok(PlannedJob {
            job: self,
            controllers,
            plans,
        })
    }

    /// Everything a trial's results depend on, by config key (so `--resume` refuses a
    /// checkpoint of another config and names the key): the sections and keys it reads,
    /// its episode count, and for `model-based` the content of `hgp/`, which it is rebuilt
    /// from on resume.
    fn fingerprint(&self, max_steps: usize) -> Result<Fingerprint, TrainError> {
        let t = self.train;
        let mut keys = serde_json::json!({
            "seed": self.seed,
            "stage": self.stage.name(),
            "method": self.method.name(),
            format!("stages.{}", self.stage): self.platform.to_string(),
            format!("train.episodes_{} (or --episodes)", self.stage): self.episodes,
            "train.max_steps_per_episode": max_steps,
            "train.cop_samples_per_foot": t.cop_samples_per_foot,
            "train.hrl_random_steps": t.hrl_random_steps,
            "train.eval_every": t.eval_every,
            "train.eval_episodes": t.eval_episodes,
            "train.observation_extras": t.learner_inputs().to_meta(),
            "train.residual_on_feedback": t.residual_on_feedback,
            "sim": self.env.sim, "gait": self.env.gait, "task": self.env.task,
            "ddpg": self.ddpg, "feedback": self.feedback,
        });
        if self.method == Method::ModelBased {
            let files = crate::stamp::hash_outputs(self.run_dir, &[HGP_DIR.to_string()])?;
            keys["hgp/ (the model of `naohrl fit-hgp`)"] = crate::stamp::digest(&files).into();
        }
        let keys = keys.to_string();
        Ok(Fingerprint {
            hash: crate::stamp::hash_parts(std::slice::from_ref(&keys)),
            keys,
        })
    }
}

/// What a trial's results depend on ([`TrainJob::fingerprint`]): the keys as a JSON object
/// and their hash. A checkpoint records both.
#[derive(Debug, Clone, PartialEq)]
pub struct Fingerprint {
    pub hash: String,
    pub keys: String,
}

/// A checked job with its trials planned.
pub struct PlannedJob<'a> {
    job: &'a TrainJob<'a>,
    controllers: TrialControllers<'a>,
    plans: Vec<TrialPlan>,
}

impl PlannedJob<'_> {
    /// Makes the method's checkpoint directory (so an output that cannot be written fails
    /// before the trials run).
    pub fn make_dirs(&self) -> Result<(), TrainError> {
        crate::artifact::ensure_dir(&self.job.method_dir().join(CHECKPOINT_DIR))?;
        Ok(())
    }

    /// This job's trials (a shard's share of them).
    pub fn plans(&self) -> &[TrialPlan] {
        &self.plans
    }

    /// Runs every planned trial on `pool`; `on_episode` sees each record as it is made
    /// (from the trial's thread) and `progress` counts them. The first failed trial's
    /// error (in trial order) is returned once every trial has stopped.
    pub fn run(
        &self,
        pool: &rayon::ThreadPool,
        progress: &Progress,
        on_episode: &(dyn Fn(&EpisodeRecord) + Sync),
        watch: Option<TrialZeroWatch<'_>>,
    ) -> Result<Vec<TrialOutcome>, TrainError> {
        self.make_dirs()?;
        let on_episode = |r: &EpisodeRecord| {
            on_episode(r);
            progress.advance(1, || format!("trial {} episode {}", r.trial, r.episode + 1));
        };
        let run_one = |plan: &TrialPlan| {
            self.run_trial(plan, progress, &on_episode, watch.as_ref())
                .map_err(|e| TrainError::Trial {
                    method: self.job.method,
                    stage: self.job.stage,
                    trial: plan.trial,
                    source: Box::new(e),
                })
        };
        pool.install(|| self.plans.par_iter().map(run_one).collect::<Vec<_>>())
            .into_iter()
            .collect()
    }

    fn run_trial(
        &self,
        plan: &TrialPlan,
        progress: &Progress,
        on_episode: &(dyn Fn(&EpisodeRecord) + Sync),
        watch: Option<&TrialZeroWatch<'_>>,
    ) -> Result<TrialOutcome, TrainError> {
        let mut env = self.job.env.make(self.job.platform)?;
        let (state, controller) = self.controllers.resume_or_start(plan)?;
        progress.advance(state.episodes_done() as u64, String::new);
        match watch.filter(|_| plan.trial == 0) {
            Some(watch) => {
                let mut observer = watch.observer.lock().expect("only trial 0 uses the watch");
                let watch = EpisodeWatch {
                    every: watch.every,
                    observer: &mut *observer,
                };
                run_trial_watched(&mut env, state, controller, plan, on_episode, Some(watch))
            }
            None => run_trial(&mut env, state, controller, plan, on_episode),
        }
    }

    /// What each finished trial leaves in the method's directory: `policy_trial{k}` (DDPG
    /// methods) and, for trial 0, `policy.safetensors` and `cop_first_last.csv`/`.svg`.
    pub fn write_trial_outputs(&self, outcomes: &[TrialOutcome]) -> Result<(), TrainError> {
        for (plan, outcome) in self.plans.iter().zip(outcomes) {
            self.write_one_trial(plan.trial, outcome)?;
        }
        Ok(())
    }

    fn write_one_trial(&self, trial: usize, outcome: &TrialOutcome) -> Result<(), TrainError> {
        let (job, out) = (self.job, self.job.method_dir());
        if trial == 0 {
            let t0 = &outcome.state;
            let first = (0, &t0.first_cop[..]);
            let last = (job.episodes - 1, &t0.last_cop[..]);
            write_cop_csv(&out.join(COP_FIRST_LAST_CSV), first, last)?;
            if !t0.first_cop.is_empty() || !t0.last_cop.is_empty() {
                let title = format!(
                    "{}, {}, trial 0: CoP samples of the first and last episode",
                    job.stage, job.method
                );
                figures::cop_first_last(
                    &out.join(COP_FIRST_LAST_SVG),
                    &title,
                    first,
                    last,
                    job.env.task.desired_cop_offset_m,
                )?;
            }
        }
        if job.method == Method::ModelBased {
            if let Some(state) = outcome.controller.checkpoint_state() {
                let bytes = state.to_string().into_bytes();
                crate::artifact::write_bytes_atomic(
                    &out.join(crate::artifact::trial_model_state_file(trial)),
                    &bytes,
                )?;
                if trial == 0 {
                    crate::artifact::write_bytes_atomic(
                        &out.join(crate::artifact::MODEL_STATE_FILE),
                        &bytes,
                    )?;
                }
            }
        }
        if let Some(agent) = outcome.controller.agent() {
            let mut meta = vec![
                ("stage", job.stage.name().to_string()),
                ("method", job.method.name().to_string()),
                ("trial", trial.to_string()),
                ("episodes", job.episodes.to_string()),
                (
                    crate::control::inputs::EXTRAS_META,
                    job.train.learner_inputs().to_meta(),
                ),
            ];
            if let Some(spec) = self.controllers.residual() {
                meta.push((crate::control::residual::RESIDUAL_META, spec.to_meta()));
            }
            agent
                .actor()
                .save(&out.join(trial_policy_file(trial)), &meta)?;
            if trial == 0 {
                agent.actor().save(&out.join(POLICY_FILE), &meta)?;
            }
        }
        Ok(())
    }

    /// The method's and the stage's outputs over every trial (an unsharded job), replacing
    /// any shards' files; returns Table 1's rows of the stage.
    pub fn write_outputs(&self, records: &JobRecords) -> Result<Vec<Table1Row>, TrainError> {
        let (job, out) = (self.job, self.job.method_dir());
        let _ = std::fs::remove_dir_all(out.join(crate::shard::SHARDS_DIR)); // superseded
        write_method_outputs(
            &out,
            job.stage,
            job.method,
            job.trials,
            &records.episodes,
            &records.evaluations,
        )?;
        write_stage_outputs(
            &job.stage_dir(),
            job.stage,
            &super::table::SummaryOptions::of(job.train),
        )
    }

    /// A shard's own files: its trials' records and, last, its manifest; returns the
    /// shard's directory and the number of trials it did.
    pub fn write_shard(
        &self,
        shard: ShardSpec,
        records: &JobRecords,
        config: ShardConfig,
        wall_time_s: f64,
    ) -> Result<(PathBuf, usize), TrainError> {
        let job = self.job;
        let dir = crate::shard::shard_dir(&job.method_dir(), shard);
        crate::artifact::ensure_dir(&dir)?;
        write_episodes_csv(&dir.join(crate::artifact::EPISODES_FILE), &records.episodes)?;
        write_evaluations_csv(&dir.join(EVALUATIONS_FILE), &records.evaluations)?;
        let done = (0..job.trials).filter(|&k| shard.owns(k)).count();
        let manifest = crate::shard::Manifest {
            format: crate::shard::MANIFEST_FORMAT.into(),
            command: "train".into(),
            shard: shard.index,
            shards: shard.count,
            config_hash: config.hash,
            config: config.toml,
            stage: Some(job.stage.name().into()),
            method: Some(job.method.name().into()),
            items: job.trials,
            items_done: done,
            wall_time_s,
        };
        crate::shard::write_manifest(&dir, &manifest)?;
        Ok((dir, done))
    }
}
