//! The on-line stage (`naohrl train`, docs/design.md section 6): one method on one stage for K
//! episodes × T trials, its per-episode records, checkpoints, and the stage-level comparison
//! (learning curves, Table 1).
//!
//! - [`Method`]: `hrl` (DDPG from the pretrained actor), `model-based` (the hierarchical-GP
//!   controller of `fit-hgp`), `ddpg` (DDPG from a random actor), `feedback` (integral CoP
//!   feedback on the ankles, `control::feedback`, learning nothing), `nominal` (zero
//!   action).
//! - [`job`]: one `naohrl train` job, checked, its trials run in parallel and their files
//!   written; [`controllers`]: the controller each trial starts or resumes with.
//! - [`trial`]: runs one trial episode by episode through [`crate::control::run_episode`],
//!   checkpointing its whole state every N episodes.
//! - [`outputs`]: the method's and the stage's files once every trial is done; [`merge`]:
//!   the shards of a sharded job checked and merged into them.
//! - [`record`]: the per-episode record and CoP samples, and their CSV files.
//! - [`table`]: curves over trials and Table 1.
//! - [`figures`]: the SVG figures.
//!
//! Definitions (used in every output):
//! - An *episode* starts with `reset(seed)` (platform at its initial pose, robot at a
//!   random start position drawn from the episode's seed) and ends at a fall, at the
//!   platform's end or time limit, or after `train.max_steps_per_episode` control steps.
//!   After a fall the next episode starts the robot at a new random position.
//! - *Per-episode CoP error*: the mean, over the episode's physical single-support control
//!   steps (gait clock single support and the swing foot carrying less than
//!   `task.single_support_max_swing_load` of the FSR load), of the Euclidean distance
//!   between measured and desired CoP (m). The same mean over the gait clock's
//!   single-support steps is reported beside it, with the number of steps each counts.
//! - *Evaluation*: before the first training episode, every `train.eval_every` episodes and
//!   after the last, `train.eval_episodes` greedy episodes (no exploration noise, no
//!   learning) on seeds shared by every method and every evaluation ([`trial`]). Training
//!   episodes act with exploration noise, as in the paper's curves.
//! - *Curve*: for each evaluation, the mean, minimum and maximum over trials of the
//!   per-trial mean evaluation error (the learning curves; training episodes are the faint
//!   second line).
//! - *Steady-state error*: per trial, the mean error of its last `train.steady_state_evals`
//!   evaluations (default 1: the final one; each evaluation weighs the same); Table 1 gives
//!   its mean over trials (and min, max), with *walking velocity* and *fall rate* over the
//!   same episodes, and *learned − nominal* paired by trial (the same seeds) with a 95% t
//!   interval over trials. A run without evaluations (`train.eval_episodes = 0`) falls
//!   back to the last 10% of its training episodes.
//! - *Paired comparisons* (`paired.md`): each learner's steady-state error minus every other
//!   method's, per trial (trial k of every method is evaluated on the same seeds), with the
//!   95% t interval and the trials on which the learner is lower.
//! - *Settling episode*: the training episodes done at the first evaluation from which
//!   the trial-mean evaluation curve stays at or below the steady-state error × (1 +
//!   `train.settle_tolerance`). (Without evaluations: the training curve smoothed over
//!   max(1, K/20) episodes, one past the last episode above steady state × (1 + tolerance).)
//! - *On-line learning time*: the simulated robot time (s) of the training episodes before
//!   the settling episode, mean over trials (the paper's robot would spend that long
//!   walking); the wall-clock time of the same episodes is reported beside it. Not defined
//!   for `nominal` and `feedback`, which do not learn.
//!
//! Seeds: trial k of method m on stage s uses `derive_seed(seed, [TRAIN, s, m, k])`;
//! episode e of that trial resets from `derive_seed(trial_seed, [EPISODE, e])`, and the
//! agent draws from `rng_for(trial_seed, [AGENT])`. Evaluation episode j of trial k on
//! stage s resets from `derive_seed(seed, [EVAL, s, k, j])`, whatever the method. Trials
//! share nothing, so results do not depend on `--threads`.

pub mod config;
pub mod controllers;
pub mod figures;
pub mod job;
pub mod merge;
pub mod outputs;
pub mod record;
pub mod table;
pub mod trial;

use std::path::PathBuf;
use std::str::FromStr;

use crate::task::{Stage, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

pub use config::TrainConfig;
pub use job::{Fingerprint, JobRecords, PlannedJob, ShardConfig, TrainJob, TrialZeroWatch};

/// Errors of the on-line stage (the command maps the user's, [`TrainError::is_usage`], to
/// exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Trial `trial` failed with `source`.
    #[error("{method} on {stage}, trial {trial}")]
    Trial {
        method: Method,
        stage: Stage,
        trial: usize,
        source: Box<TrainError>,
    },
    /// The config's environment cannot be built.
    #[error(transparent)]
    Env(#[from] crate::task::TaskError),
    #[error("missing artifact {}: run `{make_with}` first", path.display())]
    MissingArtifact {
        path: PathBuf,
        make_with: &'static str,
    },
    #[error(
        "{}: the balance task has a {}-d state and a {}-d action bounded by {}; rerun \
         `naohrl pretrain`",
        .error, STATE_DIM, ACTION_DIM, ACTION_BOUND_RAD
    )]
    PretrainedActorShape { error: crate::nn::NnError },
    #[error(
        "{}: the pretrained actor is bounded by {got} rad, ddpg.action_bound_rad is {want}; \
         rerun `naohrl pretrain` with this config",
        path.display()
    )]
    PretrainedActorBound { path: PathBuf, got: f64, want: f64 },
    #[error("cannot extend the pretrained actor: {0}")]
    ActorExtras(crate::nn::NnError),
    #[error("{}: {error} (rerun `naohrl collect`)", path.display())]
    Dataset {
        path: PathBuf,
        error: crate::dataset::DatasetError,
    },
    #[error(
        "cannot start hrl from {}: {error} (rerun `naohrl pretrain` with this config)",
        path.display()
    )]
    HrlStart {
        path: PathBuf,
        error: crate::rl::RlError,
    },
    #[error("cannot set up DDPG for {method}: {error}")]
    DdpgSetup {
        method: Method,
        error: crate::rl::RlError,
    },
    #[error("{error} (set [feedback.gains.{stage}])")]
    FeedbackGains {
        stage: Stage,
        error: crate::control::ControllerLoadError,
    },
    /// The model-based controller of `fit-hgp` did not load.
    #[error(transparent)]
    ModelBased(crate::control::ControllerLoadError),
    /// `--resume` refused the trial's checkpoint.
    #[error(transparent)]
    Resume(Box<TrainError>),
    #[error("{}: agent missing", path.display())]
    AgentMissing { path: PathBuf },
    #[error(transparent)]
    Shard(#[from] crate::shard::ShardError),
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    #[error(transparent)]
    Rl(#[from] crate::rl::RlError),
    #[error(transparent)]
    Nn(#[from] crate::nn::NnError),
    #[error(transparent)]
    Artifact(#[from] crate::artifact::ArtifactError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
    #[error("{path}: {message}")]
    Records { path: String, message: String },
    /// `naohrl merge`: the unit's shards are not complete and consistent (one problem a
    /// line).
    #[error("{0}")]
    Merge(String),
}

impl TrainError {
    /// Whether the error is the user's to fix: a missing or mismatched input, the config, a
    /// checkpoint `--resume` refuses. ([`TrainError::Trial`] is its source's.)
    pub fn is_usage(&self) -> bool {
        use TrainError::*;
        match self {
            Trial { source, .. } => source.is_usage(),
            Env(_)
            | MissingArtifact { .. }
            | PretrainedActorShape { .. }
            | PretrainedActorBound { .. }
            | ActorExtras(_)
            | Dataset { .. }
            | HrlStart { .. }
            | DdpgSetup { .. }
            | FeedbackGains { .. }
            | ModelBased(_)
            | Resume(_)
            | AgentMissing { .. }
            | Merge(_) => true,
            Control(_)
            | Rl(_)
            | Nn(_)
            | Artifact(_)
            | Plot(_)
            | Checkpoint { .. }
            | Records { .. }
            | Shard(_) => false,
        }
    }
}

/// What is trained (or run) on-line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    Hrl,
    ModelBased,
    Ddpg,
    Feedback,
    Nominal,
}

impl Method {
    /// Every method, in the order of plots and tables.
    pub const ALL: [Method; 5] = [
        Method::Hrl,
        Method::ModelBased,
        Method::Ddpg,
        Method::Feedback,
        Method::Nominal,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Hrl => "hrl",
            Method::ModelBased => "model-based",
            Method::Ddpg => "ddpg",
            Method::Feedback => "feedback",
            Method::Nominal => "nominal",
        }
    }

    /// The method's index in seed paths (stable: never reorder).
    pub fn seed_index(self) -> u64 {
        match self {
            Method::Hrl => 0,
            Method::ModelBased => 1,
            Method::Ddpg => 2,
            Method::Nominal => 3,
            Method::Feedback => 4,
        }
    }

    /// Whether the method changes its behaviour on-line (learning time is defined).
    pub fn learns(self) -> bool {
        !matches!(self, Method::Nominal | Method::Feedback)
    }

    /// Whether the method is a DDPG agent (has a policy file and a full checkpoint).
    pub fn is_ddpg(self) -> bool {
        matches!(self, Method::Hrl | Method::Ddpg)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown method name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method {0:?}: expected hrl, model-based, ddpg, feedback or nominal")]
pub struct UnknownMethod(pub String);

impl FromStr for Method {
    type Err = UnknownMethod;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_parse_back_and_unknown_ones_are_rejected() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
        }
        for bad in ["", "HRL", "model_based", "sac"] {
            assert!(bad.parse::<Method>().is_err(), "{bad:?}");
        }
    }
}
