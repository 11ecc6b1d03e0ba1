//! One trial: episodes in order through [`run_episode`], the records they leave, and the
//! trial checkpoint (`checkpoint/trial{k}.safetensors`).
//!
//! Greedy evaluations: before the first training episode, every `eval_every` episodes and
//! after the last, `eval_episodes` episodes of a [`Controller::frozen`] copy of the
//! trial's controller (no exploration, no learning) on the plan's evaluation seeds, which
//! are the same for every method. An evaluation changes no learner state and uses the
//! environment only through `reset`, so the training episodes are the same bit for bit
//! with or without evaluations.
//!
//! A checkpoint holds everything the rest of the trial depends on: the DDPG agent whole
//! (networks, targets, Adam states, replay buffer, its random generator, counters; see
//! [`Ddpg::write_into`]), the episode and evaluation records so far and the CoP samples of
//! the first and latest episode. Episode seeds are derived from the trial seed and the episode index and
//! the environment is rebuilt by every `reset`, so a trial resumed from a checkpoint is
//! bit-identical to one that never stopped. The other controllers are rebuilt from their
//! files on resume, then given back what they changed on line
//! ([`Controller::checkpoint_state`], stored as JSON in `train.controller`: the
//! model-based controller's on-line data, refit counters, layer 2 and held action).

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::record::{
    CopCollector, CopSample, EpisodeRecord, EvalRecord, EVAL_COLUMNS, RECORD_COLUMNS,
};
use super::{Method, TrainConfig, TrainError};
use crate::control::inputs::LearnerInputs;
use crate::control::residual::FeedbackResidual;
use crate::control::{run_episode, ControlError, Controller, EpisodeStats, StepObserver};
use crate::nn::io::{TensorReader, TensorWriter};
use crate::rl::{Ddpg, Env, Step};
use crate::seeding::{derive_seed, stream};
use crate::task::{Stage, StepInfo};

/// Sub-streams of a trial seed.
pub const STREAM_EPISODE: u64 = 0;
pub const STREAM_AGENT: u64 = 1;

/// The checkpoint's `train.format` metadata.
/// v2: physical and gait-clock single-support columns, evaluation records.
pub const TRIAL_CHECKPOINT_FORMAT: &str = "naohrl-train-trial-v2";

/// DDPG as a [`Controller`] for training: acts with its exploration noise and learns from
/// every step, on the state and the configured extras (`control::inputs`).
pub struct DdpgController {
    pub name: String,
    pub agent: Ddpg,
    pub inputs: LearnerInputs,
    /// The baseline the agent's actions are residuals on (`train.residual_on_feedback`).
    pub residual: Option<FeedbackResidual>,
    /// The input the last action was chosen on and the agent's own action then: the
    /// transition's first half.
    last_input: Option<(Vec<f64>, Vec<f64>)>,
}

impl DdpgController {
    pub fn new(name: &str, agent: Ddpg, inputs: LearnerInputs) -> DdpgController {
        DdpgController {
            name: name.to_string(),
            agent,
            inputs,
            residual: None,
            last_input: None,
        }
    }

    /// The same learner acting as a residual on `residual`'s baseline.
    pub fn on_baseline(mut self, residual: Option<FeedbackResidual>) -> DdpgController {
        self.residual = residual;
        self
    }
}

impl Controller for DdpgController {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn begin_episode(&mut self) {
        self.last_input = None;
        if let Some(r) = &mut self.residual {
            r.begin_episode();
        }
        // An episode cut at the step cap is not marked truncated: its last n-step
        // transitions are stored here, bootstrapping from its last observation.
        self.agent.end_episode();
    }

    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let input = self.inputs.input(observation, info);
        let action = self.agent.act(&input).map_err(|e| ControlError::Act {
            name: self.name.clone(),
            message: e.to_string(),
        })?;
        // The agent's own action (stored for learning) is in its frame; the joints get it
        // mirrored back under `support-frame` (`control::inputs`).
        let joints = self.inputs.to_joints(action.clone(), info);
        let applied = match &mut self.residual {
            Some(r) => r.compose(observation, info, &joints)?,
            None => joints,
        };
        self.last_input = Some((input, action));
        Ok(applied)
    }

    /// The actor alone, run greedily.
    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(crate::control::PolicyController {
            name: self.name.clone(),
            actor: self.agent.actor().clone(),
            inputs: self.inputs.clone(),
            residual: self.residual.clone(),
        })
    }

    /// Stores the agent's own action (the residual, when on a baseline), not the applied one.
    fn learn(
        &mut self,
        _observation: &[f64],
        _applied: &[f64],
        step: &Step<StepInfo>,
    ) -> Result<(), ControlError> {
        let Some((input, action)) = self.last_input.take() else {
            return Err(ControlError::Learn {
                name: self.name.clone(),
                message: "a transition without the action's input (learn before act)".into(),
            });
        };
        let next_input = self.inputs.input(&step.observation, &step.info);
        self.agent
            .observe(&input, &action, step.reward, &next_input, step.terminated)
            .map_err(|e| ControlError::Learn {
                name: self.name.clone(),
                message: e.to_string(),
            })?;
        if step.done() {
            self.agent.end_episode();
        }
        Ok(())
    }
}

/// The controller a trial runs.
pub enum TrialController {
    Ddpg(Box<DdpgController>),
    Other(Box<dyn Controller>),
}

impl TrialController {
    fn as_dyn(&mut self) -> &mut dyn Controller {
        match self {
            TrialController::Ddpg(c) => c.as_mut(),
            TrialController::Other(c) => c.as_mut(),
        }
    }

    fn as_controller(&self) -> &dyn Controller {
        match self {
            TrialController::Ddpg(c) => c.as_ref(),
            TrialController::Other(c) => c.as_ref(),
        }
    }

    /// The on-line state of a controller that adapts (the model-based one), as JSON.
    pub fn checkpoint_state(&self) -> Option<serde_json::Value> {
        match self {
            TrialController::Ddpg(_) => None,
            TrialController::Other(c) => c.checkpoint_state(),
        }
    }

    pub fn agent(&self) -> Option<&Ddpg> {
        match self {
            TrialController::Ddpg(c) => Some(&c.agent),
            TrialController::Other(_) => None,
        }
    }
}

/// What a trial has done so far.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrialState {
    pub records: Vec<EpisodeRecord>,
    /// Greedy evaluations so far, in order.
    pub evaluations: Vec<EvalRecord>,
    /// CoP samples of episode 0.
    pub first_cop: Vec<CopSample>,
    /// CoP samples of the latest episode.
    pub last_cop: Vec<CopSample>,
    /// The controller's on-line state at the checkpoint ([`Controller::checkpoint_state`]),
    /// restored into the rebuilt controller when the trial resumes.
    pub controller: Option<serde_json::Value>,
}

impl TrialState {
    pub fn episodes_done(&self) -> usize {
        self.records.len()
    }
}

/// How a trial runs.
#[derive(Debug, Clone)]
pub struct TrialPlan {
    pub trial: usize,
    /// The trial's seed (see the module doc of [`super`]).
    pub seed: u64,
    /// Episodes in the whole trial.
    pub episodes: usize,
    /// Step cap per episode.
    pub max_steps: usize,
    /// Checkpoint every this many episodes (0: only at the end).
    pub checkpoint_interval: usize,
    pub checkpoint_path: PathBuf,
    /// Identifies the config; a checkpoint with another one is refused on resume.
    pub fingerprint: super::Fingerprint,
    /// CoP samples kept per foot and episode.
    pub cop_samples_per_foot: usize,
    /// Greedy evaluations.
    pub eval: EvalPlan,
    /// Test hook: stop (without a checkpoint) once this many episodes are done, as an
    /// interrupted run would.
    pub interrupt_after: Option<usize>,
}

/// When and on which seeds a trial is evaluated (module doc).
#[derive(Debug, Clone, Default)]
pub struct EvalPlan {
    /// Evaluate every this many training episodes (0: only before the first and after the
    /// last).
    pub every: usize,
    /// One seed per evaluation episode (empty: no evaluations).
    pub seeds: Vec<u64>,
}

impl EvalPlan {
    /// The plan of trial `trial` on `stage` under `train`, from the root `seed`.
    pub fn for_trial(train: &TrainConfig, seed: u64, stage: Stage, trial: usize) -> EvalPlan {
        EvalPlan {
            every: train.eval_every,
            seeds: eval_seeds(seed, stage, trial, train.eval_episodes),
        }
    }

    /// Whether an evaluation is due after `done` of `episodes` training episodes.
    pub fn due(&self, done: usize, episodes: usize) -> bool {
        !self.seeds.is_empty()
            && (done == 0 || done == episodes || (self.every > 0 && done % self.every == 0))
    }
}

/// How a trial ended.
pub struct TrialOutcome {
    pub state: TrialState,
    pub controller: TrialController,
    /// Stopped by `interrupt_after` before its last episode.
    pub interrupted: bool,
}

/// The stage's index in seed paths.
fn stage_index(stage: Stage) -> u64 {
    Stage::ALL.iter().position(|&s| s == stage).unwrap_or(0) as u64
}

/// The seed of trial `trial` of `method` on `stage`, from the root `seed`.
pub fn trial_seed(seed: u64, stage: Stage, method: Method, trial: usize) -> u64 {
    derive_seed(
        seed,
        &[
            stream::TRAIN,
            stage_index(stage),
            method.seed_index(),
            trial as u64,
        ],
    )
}

/// The first `n` evaluation seeds of trial `trial` on `stage`: they depend on the stage,
/// the trial index and the episode index only, so every method meets the same episodes.
pub fn eval_seeds(seed: u64, stage: Stage, trial: usize, n: usize) -> Vec<u64> {
    (0..n)
        .map(|j| {
            derive_seed(
                seed,
                &[stream::EVAL, stage_index(stage), trial as u64, j as u64],
            )
        })
        .collect()
}

/// The seed of episode `episode` of the trial seeded `trial_seed`.
pub fn episode_seed(trial_seed: u64, episode: usize) -> u64 {
    derive_seed(trial_seed, &[STREAM_EPISODE, episode as u64])
}

/// An extra observer of some of a trial's training episodes (e.g. the live view): it sees
/// episode e when `every` divides e.
pub struct EpisodeWatch<'a, E: ?Sized> {
    pub every: usize,
    pub observer: &'a mut dyn StepObserver<E>,
}

/// The CoP collector and a watcher, side by side.
struct Both<'a, E: ?Sized> {
    cop: &'a mut CopCollector,
    other: &'a mut dyn StepObserver<E>,
}

impl<E: ?Sized> StepObserver<E> for Both<'_, E> {
    fn on_reset(&mut self, env: &E) -> Result<(), ControlError> {
        self.other.on_reset(env)
    }

    fn on_step(&mut self, env: &E, info: &StepInfo) -> Result<(), ControlError> {
        StepObserver::<E>::on_step(self.cop, env, info)?;
        self.other.on_step(env, info)
    }
}

/// Runs the remaining episodes of a trial, checkpointing as planned; `on_episode` sees each
/// record as it is made (from the trial's thread).
pub fn run_trial<E>(
    env: &mut E,
    state: TrialState,
    controller: TrialController,
    plan: &TrialPlan,
    on_episode: &(dyn Fn(&EpisodeRecord) + Sync),
) -> Result<TrialOutcome, TrainError>
where
    E: Env<Info = StepInfo> + ?Sized,
{
    run_trial_watched(env, state, controller, plan, on_episode, None)
}

/// As [`run_trial`], with `watch` shown every `watch.every`-th training episode (it changes
/// nothing in the trial).
pub fn run_trial_watched<E>(
    env: &mut E,
    mut state: TrialState,
    mut controller: TrialController,
    plan: &TrialPlan,
    on_episode: &(dyn Fn(&EpisodeRecord) + Sync),
    mut watch: Option<EpisodeWatch<'_, E>>,
) -> Result<TrialOutcome, TrainError>
where
    E: Env<Info = StepInfo> + ?Sized,
{
    if let Some(saved) = &state.controller {
        controller.as_dyn().restore_state(saved)?;
    }
    if plan.eval.due(0, plan.episodes) && state.episodes_done() == 0 && state.evaluations.is_empty()
    {
        evaluate(env, &controller, plan, 0, &mut state)?;
    }
    while state.episodes_done() < plan.episodes {
        if plan.interrupt_after == Some(state.episodes_done()) {
            return Ok(TrialOutcome {
                state,
                controller,
                interrupted: true,
            });
        }
        let episode = state.episodes_done();
        let mut cop = CopCollector::default();
        let start = Instant::now();
        let seed = episode_seed(plan.seed, episode);
        let stats = match watch.as_mut() {
            Some(w) if episode % w.every.max(1) == 0 => {
                let mut both = Both {
                    cop: &mut cop,
                    other: &mut *w.observer,
                };
                run_episode(env, controller.as_dyn(), seed, plan.max_steps, &mut both)?
            }
            _ => run_episode(env, controller.as_dyn(), seed, plan.max_steps, &mut cop)?,
        };
        let record = EpisodeRecord::new(plan.trial, episode, &stats, start.elapsed().as_secs_f64());
        let samples = cop.subsample(plan.cop_samples_per_foot);
        if episode == 0 {
            state.first_cop = samples.clone();
        }
        state.last_cop = samples;
        on_episode(&record);
        state.records.push(record);
        let done = state.episodes_done();
        if plan.eval.due(done, plan.episodes) {
            evaluate(env, &controller, plan, done, &mut state)?;
        }
        let due = plan.checkpoint_interval > 0 && done % plan.checkpoint_interval == 0;
        if due || done == plan.episodes {
            state.controller = controller.checkpoint_state();
            write_checkpoint(&plan.checkpoint_path, plan, &state, controller.agent())?;
        }
    }
    Ok(TrialOutcome {
        state,
        controller,
        interrupted: false,
    })
}

/// The greedy evaluation after `done` training episodes (module doc).
fn evaluate<E>(
    env: &mut E,
    controller: &TrialController,
    plan: &TrialPlan,
    done: usize,
    state: &mut TrialState,
) -> Result<(), TrainError>
where
    E: Env<Info = StepInfo> + ?Sized,
{
    let stats = greedy_episodes(
        env,
        controller.as_controller(),
        &plan.eval.seeds,
        plan.max_steps,
    )?;
    for (j, stats) in stats.iter().enumerate() {
        state
            .evaluations
            .push(EvalRecord::new(plan.trial, done, j, stats));
    }
    Ok(())
}

/// One greedy episode per seed, each of a fresh [`Controller::frozen`] copy of
/// `controller` (so none changes it), cut at `max_steps`.
pub fn greedy_episodes<E>(
    env: &mut E,
    controller: &dyn Controller,
    seeds: &[u64],
    max_steps: usize,
) -> Result<Vec<EpisodeStats>, ControlError>
where
    E: Env<Info = StepInfo> + ?Sized,
{
    seeds
        .iter()
        .map(|&seed| run_episode(env, controller.frozen().as_mut(), seed, max_steps, &mut ()))
        .collect()
}

fn put_rows<const N: usize>(w: &mut TensorWriter, name: &str, rows: &[[f64; N]]) {
    if rows.is_empty() {
        return;
    }
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    w.put(name, &[rows.len(), N], &flat);
}

fn get_rows(r: &TensorReader, name: &str, columns: usize) -> Result<Vec<Vec<f64>>, TrainError> {
    if !r.has(name) {
        return Ok(Vec::new());
    }
    let shape = r.shape(name)?;
    if shape.len() != 2 || shape[1] != columns {
        return Err(TrainError::Checkpoint {
            path: r.source().to_string(),
            message: format!("{name} has shape {shape:?}, expected [n, {columns}]"),
        });
    }
    let flat: Vec<f64> = r.get(name, &shape)?;
    Ok(flat.chunks_exact(columns).map(<[f64]>::to_vec).collect())
}

/// Writes the trial checkpoint atomically.
pub fn write_checkpoint(
    path: &Path,
    plan: &TrialPlan,
    state: &TrialState,
    agent: Option<&Ddpg>,
) -> Result<(), TrainError> {
    let mut w = TensorWriter::new();
    if let Some(agent) = agent {
        agent.write_into(&mut w);
    }
    w.put_meta("train.format", TRIAL_CHECKPOINT_FORMAT);
    w.put_meta("train.fingerprint", plan.fingerprint.hash.clone());
    w.put_meta("train.fingerprint_keys", plan.fingerprint.keys.clone());
    w.put_meta("train.trial", plan.trial.to_string());
    w.put_meta("train.episodes_done", state.episodes_done().to_string());
    w.put_meta("train.has_agent", agent.is_some().to_string());
    let rows: Vec<[f64; RECORD_COLUMNS]> = state.records.iter().map(|r| r.to_row()).collect();
    put_rows(&mut w, "train.records", &rows);
    let evals: Vec<[f64; EVAL_COLUMNS]> = state.evaluations.iter().map(|r| r.to_row()).collect();
    put_rows(&mut w, "train.evaluations", &evals);
    let cop = |v: &[CopSample]| v.iter().map(|s| s.to_row()).collect::<Vec<_>>();
    put_rows(&mut w, "train.first_cop", &cop(&state.first_cop));
    put_rows(&mut w, "train.last_cop", &cop(&state.last_cop));
    if let Some(c) = &state.controller {
        w.put_meta("train.controller", c.to_string());
    }
    let bytes = w.to_bytes()?;
    crate::artifact::write_bytes_atomic(path, &bytes)?;
    Ok(())
}

/// What to do about a checkpoint `--resume` cannot use.
const START_OVER: &str = "rerun without --resume to start the trial over";

/// Reads a trial checkpoint written for `plan` (same trial and config fingerprint). A
/// checkpoint of another config is refused naming the keys that differ and both values;
/// one that does not read (truncated, corrupt) says how to go on.
pub fn read_checkpoint(
    path: &Path,
    plan: &TrialPlan,
) -> Result<(TrialState, Option<Ddpg>), TrainError> {
    read_checkpoint_as_is(path, plan).map_err(|e| match e {
        TrainError::Checkpoint { path, message } if !message.contains("--resume") => {
            TrainError::Checkpoint {
                path,
                message: format!("{message}: delete it, or {START_OVER}"),
            }
        }
        e @ TrainError::Checkpoint { .. } => e,
        other => TrainError::Checkpoint {
            path: path.display().to_string(),
            message: format!(
                "unreadable ({}): it is truncated or corrupt; delete it, or {START_OVER}",
                strip_path(&other.to_string(), path)
            ),
        },
    })
}

/// `message` without a leading `<path>: ` (or `weight file <path>: `).
fn strip_path(message: &str, path: &Path) -> String {
    let path = format!("{}: ", path.display());
    let weights = format!("weight file {path}");
    message
        .strip_prefix(&weights)
        .or_else(|| message.strip_prefix(&path))
        .unwrap_or(message)
        .to_string()
}

/// The keys whose values differ between two fingerprints' key objects, one level into
/// the sections: `key: the checkpoint's value, this run's value`.
pub fn fingerprint_differences(recorded: &str, current: &str) -> Vec<(String, String, String)> {
    fn walk(
        prefix: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
        out: &mut Vec<(String, String, String)>,
    ) {
        match (a, b) {
            (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
                let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
                keys.sort();
                keys.dedup();
                let null = serde_json::Value::Null;
                for k in keys {
                    let name = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(
                        &name,
                        a.get(k).unwrap_or(&null),
                        b.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            (a, b) if a != b => {
                let show = |v: &serde_json::Value| match v {
                    serde_json::Value::Null => "(not recorded)".to_string(),
                    v => v.to_string(),
                };
                out.push((prefix.to_string(), show(a), show(b)));
            }
            _ => {}
        }
    }
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap_or_default();
    let mut out = Vec::new();
    walk("", &parse(recorded), &parse(current), &mut out);
    out
}

fn read_checkpoint_as_is(
    path: &Path,
    plan: &TrialPlan,
) -> Result<(TrialState, Option<Ddpg>), TrainError> {
    let source = path.display().to_string();
    let fail = |message: String| TrainError::Checkpoint {
        path: source.clone(),
        message,
    };
    let bytes = crate::artifact::read_bytes(path)?;
    let r = TensorReader::parse(&bytes, &source)?;
    if r.meta_opt("train.format") != Some(TRIAL_CHECKPOINT_FORMAT) {
        return Err(fail(format!(
            "not a naohrl train checkpoint of this version: {START_OVER}"
        )));
    }
    if r.meta("train.fingerprint")? != plan.fingerprint.hash {
        let differences = r
            .meta_opt("train.fingerprint_keys")
            .map(|recorded| fingerprint_differences(recorded, &plan.fingerprint.keys))
            .unwrap_or_default();
        let what = if differences.is_empty() {
            "another config, method or stage".to_string()
        } else {
            differences
                .iter()
                .take(3)
                .map(|(key, was, now)| format!("{key} = {was} (this run: {now})"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(fail(format!(
            "written with {what}: resume with the checkpoint's values, or {START_OVER}"
        )));
    }
    let trial: usize = r.meta_parse("train.trial")?;
    if trial != plan.trial {
        return Err(fail(format!(
            "holds trial {trial}, expected {}",
            plan.trial
        )));
    }
    let records: Vec<EpisodeRecord> = get_rows(&r, "train.records", RECORD_COLUMNS)?
        .iter()
        .map(|row| EpisodeRecord::from_row(row))
        .collect();
    let done: usize = r.meta_parse("train.episodes_done")?;
    let in_order = records
        .iter()
        .enumerate()
        .all(|(i, rec)| rec.episode == i && rec.trial == plan.trial);
    if records.len() != done || !in_order {
        return Err(fail("episode records are inconsistent".into()));
    }
    let cop = |name| -> Result<Vec<CopSample>, TrainError> {
        Ok(get_rows(&r, name, 3)?
            .iter()
            .map(|row| CopSample::from_row(row))
            .collect())
    };
    let evaluations: Vec<EvalRecord> = get_rows(&r, "train.evaluations", EVAL_COLUMNS)?
        .iter()
        .map(|row| EvalRecord::from_row(row))
        .collect();
    if evaluations
        .iter()
        .any(|e| e.trial != plan.trial || e.after_episodes > done)
    {
        return Err(fail("evaluation records are inconsistent".into()));
    }
    let state = TrialState {
        records,
        evaluations,
        first_cop: cop("train.first_cop")?,
        last_cop: cop("train.last_cop")?,
        controller: match r.meta_opt("train.controller") {
            Some(text) => Some(
                serde_json::from_str(text).map_err(|e| fail(format!("controller state: {e}")))?,
            ),
            None => None,
        },
    };
    let agent = if r.meta("train.has_agent")? == "true" {
        Some(Ddpg::read_from(&r)?)
    } else {
        None
    };
    Ok((state, agent))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::inputs::ObservationExtra;
    use crate::nn::Normalizer;
    use crate::rl::ddpg_config::DdpgConfig;
    use crate::sim::config::{GaitConfig, SimConfig};
    use crate::sim::PlatformSpec;
    use crate::task::config::TaskConfig;
    use crate::task::{BalanceEnv, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

    #[test]
    fn ddpg_learns_on_the_state_and_its_extras_and_transitions_chain() {
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &TaskConfig::default(),
            PlatformSpec::FLAT,
        )
        .unwrap();
        let inputs =
            LearnerInputs::new(&[ObservationExtra::GaitPhase, ObservationExtra::Offset]).unwrap();
        let dim = inputs.dim();
        assert_eq!(dim, STATE_DIM + 12);
        let config = DdpgConfig {
            actor_hidden: vec![8],
            critic_hidden: vec![8],
            batch_size: 4,
            learning_starts: 8,
            random_steps: 0,
            ..DdpgConfig::default()
        };
        let agent = Ddpg::new(
            config.clone(),
            Normalizer::identity(dim),
            ACTION_DIM,
            config.action_bound_rad,
            crate::seeding::rng_for(3, &[]),
        )
        .unwrap();
        let mut c = DdpgController::new("test", agent, inputs);
        let stats = run_episode(&mut env, &mut c, 11, 30, &mut ()).unwrap();
        assert_eq!(stats.steps, 30);
        let replay = c.agent.replay();
        assert_eq!(replay.len(), 30);
        for i in 0..29 {
            let (obs, next) = replay.observations(i).unwrap();
            assert_eq!(obs.len(), dim);
            // One step's next input is the next step's input: extras included.
            assert_eq!(next, replay.observations(i + 1).unwrap().0, "step {i}");
        }
        // The offset extras are the offsets the environment held (per-step: the action).
        let (_, last_next) = replay.observations(29).unwrap();
        let offsets: Vec<f64> = last_next[STATE_DIM + 2..]
            .iter()
            .map(|&v| v as f64)
            .collect();
        let held = env.info().offset_rad;
        for (a, b) in offsets.iter().zip(held) {
            assert!((a - b).abs() < 1e-6, "{offsets:?} vs {held:?}");
        }
        assert!(offsets.iter().any(|&v| v != 0.0));
        // The greedy copy runs on the same inputs.
        let mut frozen = c.frozen();
        let stats = run_episode(&mut env, frozen.as_mut(), 12, 5, &mut ()).unwrap();
        assert_eq!(stats.steps, 5);
    }

    /// On a baseline, the environment gets the baseline's action plus the agent's, and the
    /// replay buffer the agent's own; the greedy copy runs on the same baseline.
    #[test]
    fn a_residual_learner_applies_the_baseline_plus_its_action_and_stores_its_own() {
        use crate::control::feedback::{FeedbackGains, ANKLE_PITCH};
        use crate::control::residual::{FeedbackResidual, ResidualSpec};
        let task = TaskConfig::default();
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &task,
            PlatformSpec::FLAT,
        )
        .unwrap();
        let config = DdpgConfig {
            actor_hidden: vec![8],
            critic_hidden: vec![8],
            batch_size: 4,
            learning_starts: 1000,
            random_steps: 0,
            ..DdpgConfig::default()
        };
        let agent = Ddpg::new(
            config.clone(),
            Normalizer::identity(STATE_DIM),
            ACTION_DIM,
            config.action_bound_rad,
            crate::seeding::rng_for(5, &[]),
        )
        .unwrap();
        let spec = ResidualSpec {
            gains: FeedbackGains {
                pitch_rad_per_m_step: 2.0,
                roll_rad_per_m_step: 0.0,
                pitch_per_tilt: 0.0,
            },
            max_offset_rad: 0.1,
        };
        let mut c = DdpgController::new("test", agent, LearnerInputs::state_only())
            .on_baseline(Some(FeedbackResidual::new(spec, &task)));
        // What the environment got (the offsets it holds after each step; per-step mode:
        // the applied action), and a second baseline fed the same diagnostics in the same
        // order as the controller's: its action before each step.
        struct Applied {
            held: Vec<Vec<f64>>,
            base: FeedbackResidual,
            base_actions: Vec<Vec<f64>>,
        }
        impl Applied {
            fn base_for(&mut self, info: &StepInfo) -> Result<(), ControlError> {
                let a = self.base.compose(&[], info, &[0.0; ACTION_DIM])?;
                self.base_actions.push(a);
                Ok(())
            }
        }
        impl StepObserver<BalanceEnv> for Applied {
            fn on_reset(&mut self, env: &BalanceEnv) -> Result<(), ControlError> {
                self.base.begin_episode();
                self.base_for(env.info())
            }
            fn on_step(&mut self, _env: &BalanceEnv, info: &StepInfo) -> Result<(), ControlError> {
                self.held.push(info.offset_rad.to_vec());
                self.base_for(info)
            }
        }
        let mut applied = Applied {
            held: Vec::new(),
            base: FeedbackResidual::new(spec, &task),
            base_actions: Vec::new(),
        };
        let stats = run_episode(&mut env, &mut c, 21, 150, &mut applied).unwrap();
        assert_eq!(stats.steps, 150);
        let replay = c.agent.replay();
        assert_eq!(replay.len(), 150);
        let mut moved = false;
        for (i, a) in applied.held.iter().enumerate() {
            let own = replay.action(i).unwrap();
            let base = &applied.base_actions[i];
            for k in 0..ACTION_DIM {
                // Applied = baseline + own (stored as f32), within the bound.
                let want = (base[k] + own[k] as f64).clamp(-ACTION_BOUND_RAD, ACTION_BOUND_RAD);
                assert!((a[k] - want).abs() < 1e-6, "step {i} joint {k}");
                moved |= ANKLE_PITCH.contains(&k) && base[k] != 0.0;
            }
        }
        assert!(moved, "the baseline integrated a CoP error on the ankles");
        let frozen = c.frozen();
        let mut frozen = frozen;
        assert_eq!(
            run_episode(&mut env, frozen.as_mut(), 22, 5, &mut ())
                .unwrap()
                .steps,
            5
        );
    }
}
