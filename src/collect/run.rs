//! The off-line random-action collection (docs/design.md section 3): each episode resets the
//! environment, then applies random discrete actions (every component uniform over
//! `action_levels` evenly spaced levels in [-bound, bound]) until a fall, a cut, or the step
//! limit; the next episode starts with a fresh reset.
//!
//! Determinism: episode `i` resets with `derive_seed(root, [COLLECT, i])` and draws its
//! actions from a stream under that seed, and results are written in episode order, so
//! the file does not depend on the thread count. Each pool thread builds one environment
//! and reuses it across episodes, which relies on [`Env::reset`]'s contract that an episode
//! depends only on its seed. A writer thread puts finished episodes back in order and
//! streams them into the file while the pool simulates, so memory holds only the episodes
//! that finished ahead of an earlier one.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use rand::RngExt;
use rayon::prelude::*;

use crate::control::residual::FeedbackResidual;
use crate::control::{self, ControlError, Controller};
use crate::dataset::format::{DatasetMeta, TransitionRecord, SUMMARY_METADATA_NAME};
use crate::dataset::writer::DatasetWriter;
use crate::dataset::DatasetError;
use crate::env::{Env, EnvError, Step};
use crate::seeding::{self, stream};
use crate::task::StepInfo;

use super::CollectConfig;

/// Stream under an episode's seed that its actions are drawn from.
const ACTION_STREAM: u64 = 0;

#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    #[error("collect needs at least one episode (collect.episodes is 0)")]
    NoEpisodes,
    #[error("collect.episodes is {0}: at most {max} episodes", max = u32::MAX)]
    TooManyEpisodes(usize),
    #[error("collect needs at least one step per episode (collect.steps_per_episode is 0)")]
    NoSteps,
    #[error("collect.action_hold_steps is 0: an action is held at least one step")]
    NoHold,
    #[error("collect.action_joints {0:?} names none of the joints {names:?}", names = crate::task::layout::JOINT_NAMES)]
    NoJoints(Vec<String>),
    #[error("collect.action_levels is {0}: need at least 2 levels (-bound and +bound)")]
    TooFewLevels(usize),
    #[error("cannot build the environment: {0}")]
    MakeEnv(String),
    #[error("the environment has {got}-d {what}s, the dataset layout has {expected}")]
    Dimension {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("collect.action_range_rad is {got}: it must lie in (0, {bound}] rad")]
    Range { got: f64, bound: f64 },
    #[error("the environment's action bound is {got} rad, the dataset layout says {expected}")]
    Bound { got: f64, expected: f64 },
    #[error("episode {episode}, step {step}: {source}")]
    Step {
        episode: u32,
        step: u32,
        source: EnvError,
    },
    #[error("episode {episode}: {message}")]
    Episode { episode: u32, message: String },
    /// Writing the dataset failed on the file system (a full disk, say).
    #[error("cannot write dataset {}: {}", path.display(), crate::artifact::explain(cause, "is its directory writable?"))]
    Write {
        path: std::path::PathBuf,
        cause: std::io::Error,
    },
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

impl CollectError {
    /// A dataset error with the file system's cause in plain words (mcap's own text for
    /// one is "I/O error from writing, or reading a compression stream", without it).
    fn plain(self) -> CollectError {
        match self {
            CollectError::Dataset(DatasetError::Write { path, cause })
            | CollectError::Dataset(DatasetError::Mcap {
                path,
                cause: mcap::McapError::Io(cause),
            }) => CollectError::Write { path, cause },
            other => other,
        }
    }
}

/// One finished episode, as reported to the progress callback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeReport {
    pub episode: u32,
    /// Transitions (control steps) in the episode.
    pub steps: u32,
    /// Ended by a fall.
    pub fell: bool,
}

/// What a collect produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CollectSummary {
    pub episodes: usize,
    pub transitions: u64,
    /// Episodes that ended in a fall.
    pub falls: usize,
    /// Episodes cut by the step limit or the environment.
    pub truncations: usize,
    /// Mean transitions per episode.
    pub mean_episode_length: f64,
    /// Transitions of each episode, in episode order.
    pub episode_lengths: Vec<u32>,
    /// Per-component minimum and maximum over every state (s and s') and action.
    pub state_min: Vec<f64>,
    pub state_max: Vec<f64>,
    pub action_min: Vec<f64>,
    pub action_max: Vec<f64>,
    /// Size of the dataset file (bytes).
    pub bytes: u64,
}

impl CollectSummary {
    fn new(state_dim: usize, action_dim: usize) -> Self {
        CollectSummary {
            episodes: 0,
            transitions: 0,
            falls: 0,
            truncations: 0,
            mean_episode_length: 0.0,
            episode_lengths: Vec::new(),
            state_min: vec![f64::INFINITY; state_dim],
            state_max: vec![f64::NEG_INFINITY; state_dim],
            action_min: vec![f64::INFINITY; action_dim],
            action_max: vec![f64::NEG_INFINITY; action_dim],
            bytes: 0,
        }
    }

    fn add(&mut self, r: &TransitionRecord) {
        self.transitions += 1;
        for s in [&r.state, &r.next_state] {
            for (j, &x) in s.iter().enumerate() {
                self.state_min[j] = self.state_min[j].min(x);
                self.state_max[j] = self.state_max[j].max(x);
            }
        }
        for (j, &x) in r.action.iter().enumerate() {
            self.action_min[j] = self.action_min[j].min(x);
            self.action_max[j] = self.action_max[j].max(x);
        }
    }

    /// Episode-length histogram: `(lower, upper, count)` over `bins` equal bins from 0 to
    /// the step limit (the figure "how quickly random actions make the robot fall").
    pub fn length_histogram(
        &self,
        steps_per_episode: usize,
        bins: usize,
    ) -> Vec<(u32, u32, usize)> {
        let bins = bins.max(1);
        let width = steps_per_episode.div_ceil(bins).max(1);
        let mut counts = vec![0; steps_per_episode.div_ceil(width).max(1)];
        for &len in &self.episode_lengths {
            let bin = ((len as usize).saturating_sub(1) / width).min(counts.len() - 1);
            counts[bin] += 1;
        }
        counts
            .iter()
            .enumerate()
            .map(|(b, &c)| ((b * width + 1) as u32, ((b + 1) * width) as u32, c))
            .collect()
    }

    fn to_metadata(&self) -> std::collections::BTreeMap<String, String> {
        let json = |v: &Vec<f64>| serde_json::to_string(v).expect("finite floats serialise");
        std::collections::BTreeMap::from([
            ("episodes".into(), self.episodes.to_string()),
            ("transitions".into(), self.transitions.to_string()),
            ("falls".into(), self.falls.to_string()),
            ("truncations".into(), self.truncations.to_string()),
            (
                "mean_episode_length".into(),
                self.mean_episode_length.to_string(),
            ),
            (
                "episode_lengths".into(),
                serde_json::to_string(&self.episode_lengths).expect("serialises"),
            ),
            ("state_min".into(), json(&self.state_min)),
            ("state_max".into(), json(&self.state_max)),
            ("action_min".into(), json(&self.action_min)),
            ("action_max".into(), json(&self.action_max)),
        ])
    }
}

/// The `levels` evenly spaced action levels in [-bound, bound] (exactly 0 in the middle for
/// an odd count, exactly ±bound at the ends).
pub fn action_levels(levels: usize, bound: f64) -> Vec<f64> {
    let last = (levels - 1) as f64;
    (0..levels)
        .map(|k| {
            let (a, b) = (k as f64, last - k as f64);
            // Symmetric in k <-> last - k, so level k is exactly -level(last - k).
            bound * (a - b) / last
        })
        .collect()
}

/// The library's own checks of what to collect (the config checks the same at load).
fn check(collect: &CollectConfig) -> Result<(), CollectError> {
    if collect.episodes == 0 {
        return Err(CollectError::NoEpisodes);
    }
    if u32::try_from(collect.episodes).is_err() {
        return Err(CollectError::TooManyEpisodes(collect.episodes));
    }
    if collect.steps_per_episode == 0 {
        return Err(CollectError::NoSteps);
    }
    if collect.action_levels < 2 {
        return Err(CollectError::TooFewLevels(collect.action_levels));
    }
    if collect.action_hold_steps == 0 {
        return Err(CollectError::NoHold);
    }
    if !collect.varied_joints().contains(&true) {
        return Err(CollectError::NoJoints(collect.action_joints.clone()));
    }
    Ok(())
}

fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// Collects `collect`'s episodes under `root_seed` with environments from `make_env` (in the current rayon pool) and writes the
/// dataset to `path` atomically. `on_episode` is called from the workers as episodes finish
/// (in no particular order): it is for progress only.
/// Episode k is collected on the environment `make_env(k mod n)` makes, n the stages of
/// `collect.stage`. With `baselines` (one per stage), the random actions are residuals on
/// them (`collect.residual_on_feedback`).
pub fn collect_dataset<E, F, ME>(
    make_env: F,
    root_seed: u64,
    collect: &CollectConfig,
    baselines: Option<&[FeedbackResidual]>,
    meta: &DatasetMeta,
    path: &Path,
    on_episode: &(dyn Fn(&EpisodeReport) + Sync),
) -> Result<CollectSummary, CollectError>
where
    E: Env<Info = StepInfo> + Send,
    F: Fn(usize) -> Result<E, ME> + Sync,
    ME: std::error::Error,
{
    collect_into(
        make_env, root_seed, collect, baselines, meta, path, on_episode,
    )
    .map_err(CollectError::plain)
}

fn collect_into<E, F, ME>(
    make_env: F,
    root_seed: u64,
    collect: &CollectConfig,
    baselines: Option<&[FeedbackResidual]>,
    meta: &DatasetMeta,
    path: &Path,
    on_episode: &(dyn Fn(&EpisodeReport) + Sync),
) -> Result<CollectSummary, CollectError>
where
    E: Env<Info = StepInfo> + Send,
    F: Fn(usize) -> Result<E, ME> + Sync,
    ME: std::error::Error,
{
    check(collect)?;
    let slots = collect.stage.0.len();
    if baselines.is_some_and(|b| b.len() != slots) {
        return Err(CollectError::MakeEnv(format!(
            "{} baselines for {slots} stages",
            baselines.map_or(0, <[_]>::len)
        )));
    }
    // Bad paths fail before any simulation runs.
    let writer = DatasetWriter::create(path, meta)?;
    let probe = make_env(0).map_err(|e| CollectError::MakeEnv(error_chain(&e)))?;
    for (what, got, expected) in [
        ("observation", probe.observation_dim(), meta.state_dim()),
        ("action", probe.action_dim(), meta.action_dim()),
    ] {
        if got != expected {
            return Err(CollectError::Dimension {
                what,
                got,
                expected,
            });
        }
    }
    let bound = probe.action_bound();
    if bound != meta.action_bound_rad {
        return Err(CollectError::Bound {
            got: bound,
            expected: meta.action_bound_rad,
        });
    }
    drop(probe);
    if !(collect.action_range_rad > 0.0 && collect.action_range_rad <= bound) {
        return Err(CollectError::Range {
            got: collect.action_range_rad,
            bound,
        });
    }
    let levels = action_levels(collect.action_levels, collect.action_range_rad);

    let summary = CollectSummary::new(meta.state_dim(), meta.action_dim());
    let next_episode = AtomicUsize::new(0);
    let abort = AtomicBool::new(false);
    let (sender, receiver) = mpsc::channel::<(usize, EpisodeResult)>();
    let workers = rayon::current_num_threads().clamp(1, collect.episodes);
    let (writer, mut summary) = std::thread::scope(|scope| {
        let abort = &abort;
        // The writer thread puts episodes back in order while the pool simulates.
        let writing = scope.spawn(move || write_in_order(receiver, writer, summary, abort));
        (0..workers)
            .into_par_iter()
            .for_each_with(sender, |sender, _| {
                // Each worker takes the next episode index until none is left, so
                // episodes finish roughly in order and the reorder buffer stays small.
                let mut envs: Vec<Option<E>> = (0..slots).map(|_| None).collect();
                loop {
                    if abort.load(Ordering::Relaxed) {
                        break;
                    }
                    let i = next_episode.fetch_add(1, Ordering::Relaxed);
                    if i >= collect.episodes {
                        break;
                    }
                    let slot = i % slots;
                    let result = run_with(
                        &mut envs[slot],
                        || make_env(slot),
                        (root_seed, collect, baselines.map(|b| &b[slot])),
                        &levels,
                        i as u32,
                    );
                    if let Ok(records) = &result {
                        on_episode(&EpisodeReport {
                            episode: i as u32,
                            steps: records.len() as u32,
                            fell: records.last().is_some_and(|r| r.terminated),
                        });
                    }
                    if sender.send((i, result)).is_err() {
                        break; // the writer stopped on an error
                    }
                }
            });
        writing
            .join()
            .expect("the dataset writer thread does not panic")
    })?;
    summary.mean_episode_length = summary.transitions as f64 / summary.episodes as f64;
    let mut writer = writer;
    writer.write_metadata(SUMMARY_METADATA_NAME, summary.to_metadata())?;
    summary.bytes = writer.finish()?;
    Ok(summary)
}

type EpisodeResult = Result<Vec<TransitionRecord>, CollectError>;

/// Builds the worker's environment on first use, then runs episode `i` on it.
fn run_with<E, F, ME>(
    env: &mut Option<E>,
    make_env: F,
    plan: (u64, &CollectConfig, Option<&FeedbackResidual>),
    levels: &[f64],
    episode: u32,
) -> EpisodeResult
where
    E: Env<Info = StepInfo>,
    F: Fn() -> Result<E, ME>,
    ME: std::error::Error,
{
    if env.is_none() {
        *env = Some(make_env().map_err(|e| CollectError::MakeEnv(error_chain(&e)))?);
    }
    run_episode(env.as_mut().expect("built above"), plan, levels, episode)
}

/// Receives finished episodes in any order and writes them in episode order. On the first
/// failure it raises `abort`; the error returned is the failed episode with the lowest
/// index (indices are handed out in order, so every lower one has run): deterministic.
fn write_in_order(
    receiver: mpsc::Receiver<(usize, EpisodeResult)>,
    mut writer: DatasetWriter,
    mut summary: CollectSummary,
    abort: &AtomicBool,
) -> Result<(DatasetWriter, CollectSummary), CollectError> {
    let mut pending: BTreeMap<usize, Vec<TransitionRecord>> = BTreeMap::new();
    let mut next = 0;
    let mut failed: Option<(usize, CollectError)> = None;
    for (i, result) in receiver {
        match result {
            Ok(records) => {
                pending.insert(i, records);
            }
            Err(e) => {
                abort.store(true, Ordering::Relaxed);
                if failed.as_ref().is_none_or(|(j, _)| i < *j) {
                    failed = Some((i, e));
                }
            }
        }
        if failed.is_some() {
            continue;
        }
        while let Some(records) = pending.remove(&next) {
            if let Err(e) = write_episode(&mut writer, &mut summary, &records) {
                abort.store(true, Ordering::Relaxed);
                failed = Some((usize::MAX, e));
                break;
            }
            next += 1;
        }
    }
    match failed {
        Some((_, e)) => Err(e),
        None => Ok((writer, summary)),
    }
}

fn write_episode(
    writer: &mut DatasetWriter,
    summary: &mut CollectSummary,
    records: &[TransitionRecord],
) -> Result<(), CollectError> {
    for r in records {
        writer.write(r)?;
        summary.add(r);
    }
    summary.episodes += 1;
    summary.episode_lengths.push(records.len() as u32);
    match records.last() {
        Some(r) if r.terminated => summary.falls += 1,
        Some(r) if r.truncated => summary.truncations += 1,
        _ => {}
    }
    Ok(())
}

/// Draws every action component uniformly from the levels and records each transition:
/// the collection's controller on the shared episode loop.
#[derive(Clone)]
struct RandomLevels {
    levels: Vec<f64>,
    /// The components of each draw (one joint, or a pair given the same value); the others
    /// stay 0.
    groups: Vec<Vec<usize>>,
    rng: seeding::Rng,
    episode: u32,
    steps_per_episode: usize,
    /// Each drawn action is applied this many control steps before the next draw.
    hold_steps: usize,
    /// Draw where each gait step starts instead (`collect.hold_per_gait_step`); the gait
    /// step half (0 or 1) the held action was drawn in.
    per_gait_step: bool,
    drawn_in_half: Option<bool>,
    held: Vec<f64>,
    /// The random action is a residual on this baseline; the record holds the residual.
    baseline: Option<FeedbackResidual>,
    records: Vec<TransitionRecord>,
}

impl RandomLevels {
    /// The index of the step being taken (the count recorded so far).
    fn step_index(&self) -> u32 {
        self.records.len() as u32
    }
}

impl Controller for RandomLevels {
    fn name(&self) -> String {
        "random-levels".into()
    }

    fn begin_episode(&mut self) {
        self.drawn_in_half = None;
        if let Some(b) = &mut self.baseline {
            b.begin_episode();
        }
    }

    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let draw = if self.per_gait_step {
            let half = crate::task::gait_step_half(info.gait_cycle_phase);
            let new_step = self.drawn_in_half != Some(half);
            self.drawn_in_half = Some(half);
            new_step
        } else {
            self.records.len() % self.hold_steps == 0
        };
        if draw {
            // One draw per group, in joint order when every group is one joint, so that
            // the paper's collection draws the stream as before.
            let (levels, rng) = (&self.levels, &mut self.rng);
            self.held = vec![0.0; crate::task::ACTION_DIM];
            for group in &self.groups {
                let value = levels[rng.random_range(0..levels.len())];
                for &j in group {
                    self.held[j] = value;
                }
            }
        }
        match &mut self.baseline {
            Some(b) => b.compose(observation, info, &self.held),
            None => Ok(self.held.clone()),
        }
    }

    /// The same draws from here on, recording afresh (collection evaluates nothing).
    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(RandomLevels {
            records: Vec::new(),
            ..self.clone()
        })
    }

    /// Records the drawn action (on a baseline: the residual, not what was applied).
    fn learn(
        &mut self,
        observation: &[f64],
        _applied: &[f64],
        out: &Step<StepInfo>,
    ) -> Result<(), ControlError> {
        let step = self.step_index();
        let at_limit = step as usize + 1 == self.steps_per_episode;
        let terminated = out.terminated;
        let info = &out.info;
        self.records.push(TransitionRecord {
            episode: self.episode,
            step,
            time_s: info.time_s,
            state: observation.to_vec(),
            action: self.held.clone(),
            reward: out.reward,
            next_state: out.observation.clone(),
            terminated,
            truncated: !terminated && (out.truncated || at_limit),
            platform_pitch_rad: info.platform_pitch_rad,
            platform_roll_rad: info.platform_roll_rad,
            support_foot: info.support_foot,
            phase: info.phase,
            gait_cycle_phase: info.gait_cycle_phase,
            physical_single_support: info.physical_single_support,
        });
        Ok(())
    }
}

/// The groups of one draw each, ordered by their first joint (`JOINT_NAMES` order), so that
/// the listed order never changes the stream.
fn draw_groups(collect: &CollectConfig) -> Vec<Vec<usize>> {
    let mut groups = collect.action_groups();
    groups.sort_by_key(|g| g[0]);
    groups
}

/// One episode: reset with the episode's seed, random actions until it ends.
fn run_episode<E: Env<Info = StepInfo>>(
    env: &mut E,
    (root_seed, collect, baseline): (u64, &CollectConfig, Option<&FeedbackResidual>),
    levels: &[f64],
    episode: u32,
) -> Result<Vec<TransitionRecord>, CollectError> {
    let seed = seeding::derive_seed(root_seed, &[stream::COLLECT, u64::from(episode)]);
    let mut controller = RandomLevels {
        levels: levels.to_vec(),
        groups: draw_groups(collect),
        rng: seeding::rng_for(seed, &[ACTION_STREAM]),
        episode,
        steps_per_episode: collect.steps_per_episode,
        hold_steps: collect.action_hold_steps,
        per_gait_step: collect.hold_per_gait_step,
        drawn_in_half: None,
        held: Vec::new(),
        baseline: baseline.cloned(),
        records: Vec::with_capacity(collect.steps_per_episode.min(4096)),
    };
    match control::run_episode(
        env,
        &mut controller,
        seed,
        collect.steps_per_episode,
        &mut (),
    ) {
        Ok(_) => Ok(controller.records),
        Err(ControlError::Env(source)) => Err(CollectError::Step {
            episode,
            step: controller.step_index(),
            source,
        }),
        Err(e) => Err(CollectError::Episode {
            episode,
            message: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_evenly_spaced_symmetric_and_hit_the_bounds() {
        let l = action_levels(11, 0.1);
        assert_eq!(l.len(), 11);
        assert_eq!((l[0], l[5], l[10]), (-0.1, 0.0, 0.1));
        for k in 0..11 {
            assert_eq!(l[k], -l[10 - k]);
            assert!((l[k] - (-0.1 + 0.02 * k as f64)).abs() < 1e-15);
        }
        assert_eq!(action_levels(2, 0.1), vec![-0.1, 0.1]);
    }

    /// On a baseline the robot gets the baseline's action plus the drawn one, and the
    /// record holds the drawn one; without one, the drawn one is applied and recorded.
    #[test]
    fn residual_collection_applies_the_baseline_and_records_the_draw() {
        use crate::control::feedback::{FeedbackGains, ANKLE_PITCH};
        use crate::control::residual::ResidualSpec;
        use crate::task::config::TaskConfig;
        use crate::task::Foot;
        let spec = ResidualSpec {
            gains: FeedbackGains {
                pitch_rad_per_m_step: 1.0,
                roll_rad_per_m_step: 0.0,
                pitch_per_tilt: 0.0,
            },
            max_offset_rad: 0.1,
        };
        let info = StepInfo {
            physical_single_support: true,
            measured_cop_m: [0.05, 0.0],
            desired_cop_m: [0.02, 0.0],
            ..StepInfo::standing(Foot::Left)
        };
        for baseline in [
            None,
            Some(FeedbackResidual::new(spec, &TaskConfig::default())),
        ] {
            let on_baseline = baseline.is_some();
            let mut c = RandomLevels {
                levels: action_levels(5, 0.02),
                groups: (0..10).map(|j| vec![j]).collect(),
                rng: seeding::rng_for(1, &[]),
                episode: 0,
                steps_per_episode: 10,
                hold_steps: 1,
                per_gait_step: false,
                drawn_in_half: None,
                held: Vec::new(),
                baseline,
                records: Vec::new(),
            };
            c.begin_episode();
            let applied = c.act(&[0.0; 12], &info).unwrap();
            let step = Step {
                observation: vec![0.0; 12],
                reward: 0.0,
                terminated: false,
                truncated: false,
                info: info.clone(),
            };
            c.learn(&[0.0; 12], &applied, &step).unwrap();
            let recorded = &c.records[0].action;
            for k in 0..10 {
                // The baseline integrates 3 cm of error at 1 rad/m: 0.03 rad on the ankles.
                let base = if on_baseline && ANKLE_PITCH.contains(&k) {
                    0.03
                } else {
                    0.0
                };
                assert!(
                    (applied[k] - (recorded[k] + base)).abs() < 1e-12,
                    "joint {k}"
                );
            }
        }
    }

    #[test]
    fn only_the_listed_joints_get_random_actions() {
        use crate::control::feedback::ANKLE_PITCH;
        // Held one step and nothing recorded: every call draws afresh.
        let collect = CollectConfig {
            action_joints: vec!["RAnklePitch".into(), "LAnklePitch".into()],
            ..Default::default()
        };
        let varied = collect.varied_joints();
        let mut c = RandomLevels {
            levels: action_levels(5, 0.02),
            groups: draw_groups(&collect),
            rng: seeding::rng_for(1, &[]),
            episode: 0,
            steps_per_episode: 50,
            hold_steps: 1,
            per_gait_step: false,
            drawn_in_half: None,
            held: Vec::new(),
            baseline: None,
            records: Vec::new(),
        };
        let info = StepInfo::standing(crate::task::Foot::Left);
        let mut seen_nonzero = [false; 10];
        for _ in 0..50 {
            let a = c.act(&[0.0; 12], &info).unwrap();
            for k in 0..10 {
                if !varied[k] {
                    assert_eq!(a[k], 0.0, "joint {k} is not listed");
                }
                seen_nonzero[k] |= a[k] != 0.0;
            }
        }
        let listed: Vec<usize> = (0..10).filter(|&k| seen_nonzero[k]).collect();
        assert_eq!(listed, vec![ANKLE_PITCH[0], ANKLE_PITCH[1]]);
    }

    /// A pair name draws once for both legs; held per gait step, the action changes exactly
    /// where the gait step half changes.
    #[test]
    fn pairs_share_a_draw_and_gait_step_holds_change_only_at_step_starts() {
        use crate::control::feedback::{ANKLE_PITCH, ANKLE_ROLL};
        let collect = CollectConfig {
            action_joints: vec!["AnklePitch".into(), "AnkleRoll".into()],
            hold_per_gait_step: true,
            ..Default::default()
        };
        collect.validate().unwrap();
        let mut c = RandomLevels {
            levels: action_levels(11, 0.1),
            groups: draw_groups(&collect),
            rng: seeding::rng_for(1, &[]),
            episode: 0,
            steps_per_episode: 200,
            hold_steps: 1,
            per_gait_step: true,
            drawn_in_half: None,
            held: Vec::new(),
            baseline: None,
            records: Vec::new(),
        };
        c.begin_episode();
        let mut last: Option<(bool, Vec<f64>)> = None;
        let mut changes = 0;
        for step in 0..200 {
            let info = StepInfo {
                gait_cycle_phase: (step as f64 / 100.0).fract(),
                ..StepInfo::standing(crate::task::Foot::Left)
            };
            let a = c.act(&[0.0; 12], &info).unwrap();
            assert_eq!(a[ANKLE_PITCH[0]], a[ANKLE_PITCH[1]]);
            assert_eq!(a[ANKLE_ROLL[0]], a[ANKLE_ROLL[1]]);
            for k in [0, 1, 2, 5, 6, 7] {
                assert_eq!(a[k], 0.0);
            }
            let half = crate::task::gait_step_half(info.gait_cycle_phase);
            if let Some((last_half, last_a)) = &last {
                if *last_half == half {
                    assert_eq!(&a, last_a, "step {step}: changed inside a gait step");
                } else if &a != last_a {
                    changes += 1;
                }
            }
            last = Some((half, a));
        }
        // 4 gait steps (each 50 control steps here): 3 new draws, most of them different.
        assert!(changes >= 2, "{changes}");
        let bad = CollectConfig {
            hold_per_gait_step: true,
            action_hold_steps: 5,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("action_hold_steps"));
        let twice = CollectConfig {
            action_joints: vec!["AnklePitch".into(), "LAnklePitch".into()],
            ..Default::default()
        };
        assert!(twice
            .validate()
            .unwrap_err()
            .to_string()
            .contains("second time"));
    }

    #[test]
    fn histogram_counts_every_episode_once() {
        let mut s = CollectSummary::new(1, 1);
        s.episode_lengths = vec![1, 5, 10, 10, 3];
        let h = s.length_histogram(10, 2);
        assert_eq!(h, vec![(1, 5, 3), (6, 10, 2)]);
    }

    /// A full disk used to read "I/O error from writing, or reading a compression stream"
    /// (mcap's text, without the cause), or "is its directory writable?" (#28).
    #[test]
    fn a_full_disk_is_named_with_the_dataset_path() {
        let path = std::path::PathBuf::from("/runs/q/dataset.mcap");
        for error in [
            DatasetError::Mcap {
                path: path.clone(),
                cause: mcap::McapError::Io(std::io::Error::from_raw_os_error(28)),
            },
            DatasetError::Write {
                path: path.clone(),
                cause: std::io::Error::from_raw_os_error(28),
            },
        ] {
            let text = CollectError::Dataset(error).plain().to_string();
            assert_eq!(
                text,
                "cannot write dataset /runs/q/dataset.mcap: no space left on device (free \
                 some space, or choose another --run-dir)"
            );
        }
    }
}
