//! Robustness of the learned controllers beyond their training platform (docs/design.md
//! section 7, Figures 11 and 12 of the paper): static slope grids and oscillating-platform
//! grids, each cell tried for a number of rounds.
//!
//! - [`grid`]: the grids and their cells (platform specs), with the input checks;
//! - [`runner`]: rounds in parallel on the shared episode loop, the walking distance and
//!   the course length the success rate divides by;
//! - [`stats`]: success rate, its 95% Student-t interval, maximal and mean distance;
//! - [`output`]: CSVs and SVG plots;
//! - [`paper`]: the values the paper's text gives for its HRL, drawn beside ours;
//! - [`controllers`]: the configured controllers, resolved and loaded per grid;
//! - [`evaluate`]: the stage itself, checked inputs first, then every grid (or a shard's
//!   share of the rounds, [`rounds`]);
//! - [`merge`]: a sharded run's rounds, checked and summarised into the unsharded outputs.
//!
//! The command (`naohrl eval-robustness`, config `[robustness]`) lives in
//! `commands::eval_robustness`.

pub mod config;
pub mod controllers;
pub mod evaluate;
pub mod grid;
pub mod merge;
pub mod output;
pub mod paper;
pub mod rounds;
pub mod runner;
pub mod stats;

pub use config::RobustnessConfig;
pub use controllers::resolve_controllers;
pub use evaluate::{
    evaluate, grids_and_plan, prepare, write_shard, Evaluated, Evaluation, GridObserver,
    GridReport, Observer, Prepared, ShardRounds,
};
pub use grid::{Cell, CellParams, Grid, GridKind};
pub use output::write_grid_outputs;
pub use runner::{course_length_m, run_grid, ControllerEntry, GridResult, RoundEnd, RunPlan};
pub use stats::{summarise, CellSummary};

/// Errors of the robustness evaluation.
#[derive(Debug, thiserror::Error)]
pub enum RobustnessError {
    /// A bad grid or plan (the user's to fix).
    #[error("robustness grid: {0}")]
    Grid(String),
    #[error("environment: {0}")]
    Env(String),
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Shard(#[from] crate::shard::ShardError),
    /// A bad `[robustness]` section (the user's to fix).
    #[error(transparent)]
    Config(#[from] crate::config_error::ConfigError),
    /// The derived course length L is not positive (the user's to fix).
    #[error(
        "the course length {0} m is not positive: sim.platform_length_m is too short for \
         sim.start_x_max_m, task.end_margin_m and the foot"
    )]
    Course(f64),
    /// A controller named without a spec (the user's to fix).
    #[error("controller {0:?} has no entry in robustness.controller_specs")]
    UnknownController(String),
    /// A controller spec that does not parse (the user's to fix).
    #[error("{0}")]
    Spec(crate::control::ControlError),
    /// A controller whose artifact is missing or bad; `make_with` remakes it.
    #[error("{error} (remake it with `{make_with}`)")]
    Load {
        error: crate::control::ControllerLoadError,
        make_with: String,
    },
    /// The environment cannot be built from the config (the user's to fix).
    #[error("{0}")]
    Task(crate::task::TaskError),
    /// A grid's rounds failed; the cause is the source.
    #[error("running the {kind} grid")]
    Run {
        kind: GridKind,
        #[source]
        source: Box<RobustnessError>,
    },
    /// Shards that do not merge: every problem, one per line (the user's to fix).
    #[error("{0}")]
    Merge(String),
}
