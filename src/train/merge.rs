//! `naohrl merge` for a train unit (`train/<stage>/<method>/`): the shards' episode records
//! and evaluations put back in trial order, each checked to be its shard's and the whole
//! exactly trials × episodes, the per-trial files the shards share checked present, then
//! written as one unsharded run writes them ([`super::outputs`]).

use std::path::{Path, PathBuf};

use super::outputs::write_method_outputs;
use super::record::{read_episodes_csv, read_evaluations_csv, EpisodeRecord, EvalRecord};
use super::{Method, TrainConfig, TrainError};
use crate::artifact::{EPISODES_FILE, EVALUATIONS_FILE};
use crate::shard::{ShardSet, ShardSpec};
use crate::task::Stage;

/// A train unit's shards, loaded and checked.
pub struct Merged {
    pub stage: Stage,
    pub method: Method,
    /// `train/<stage>/<method>/`.
    pub dir: PathBuf,
    pub trials: usize,
    pub episodes: usize,
    pub records: Vec<EpisodeRecord>,
    pub evaluations: Vec<EvalRecord>,
}

/// The unit's name in messages.
fn unit_name(stage: Stage, method: Method) -> String {
    format!("train/{stage}/{method}")
}

/// Whether `set`'s manifest is that of `train --stage stage --method method`.
pub fn check_manifest(set: &ShardSet, stage: Stage, method: Method) -> Result<(), TrainError> {
    let m = set.first();
    if m.command != "train"
        || m.stage.as_deref() != Some(stage.name())
        || m.method.as_deref() != Some(method.name())
    {
        return Err(TrainError::Merge(format!(
            "{}: the shards' manifest is for {} {:?} {:?}",
            unit_name(stage, method),
            m.command,
            m.stage,
            m.method
        )));
    }
    Ok(())
}

/// Loads and checks the shards of `set` in `dir` (`train/<stage>/<method>/`), made with
/// `train` (the shards' `[train]`). Every problem is reported at once, one per line.
pub fn load_shards(
    dir: &Path,
    stage: Stage,
    method: Method,
    set: &ShardSet,
    train: &TrainConfig,
) -> Result<Merged, TrainError> {
    let unit = unit_name(stage, method);
    let (trials, episodes) = (train.trials, train.episodes(stage));
    let mut problems = Vec::new();
    let (records, evaluations) = read_train_shards(set, &unit, &mut problems)?;
    check_episodes(&records, set, &unit, (trials, episodes), &mut problems);
    problems.extend(shared_file_problems(dir, method, set, &unit, trials));
    if !problems.is_empty() {
        return Err(TrainError::Merge(problems.join("\n")));
    }
    Ok(Merged {
        stage,
        method,
        dir: dir.to_path_buf(),
        trials,
        episodes,
        records,
        evaluations,
    })
}

/// Writes the method's outputs from the merged records (the stage's are the caller's, once
/// every method of the stage is merged).
pub fn write_merged(merged: &Merged) -> Result<(), TrainError> {
    write_method_outputs(
        &merged.dir,
        merged.stage,
        merged.method,
        merged.trials,
        &merged.records,
        &merged.evaluations,
    )
}

/// Every shard's episode records and evaluations, sorted; pushes the trials a shard holds
/// that are not its own onto `problems`.
fn read_train_shards(
    set: &ShardSet,
    unit: &str,
    problems: &mut Vec<String>,
) -> Result<(Vec<EpisodeRecord>, Vec<EvalRecord>), TrainError> {
    let mut records = Vec::new();
    let mut evaluations = Vec::new();
    for (path, manifest) in &set.shards {
        let shard_records = read_episodes_csv(&path.join(EPISODES_FILE))?;
        let evals_path = path.join(EVALUATIONS_FILE);
        if evals_path.exists() {
            evaluations.extend(read_evaluations_csv(&evals_path)?);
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
    let mut needed = vec![(0, crate::artifact::COP_FIRST_LAST_CSV.to_string())];
    if method.is_ddpg() {
        needed.push((0, crate::artifact::POLICY_FILE.into()));
        needed.extend((0..trials).map(|k| (k, crate::artifact::trial_policy_file(k))));
    }
    if method == Method::ModelBased {
        needed.push((0, crate::artifact::MODEL_STATE_FILE.into()));
        needed.extend((0..trials).map(|k| (k, crate::artifact::trial_model_state_file(k))));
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
