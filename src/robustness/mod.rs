//! Robustness of the learned controllers beyond their training platform (DESIGN.md
//! section 7, Figures 11 and 12 of the paper): static slope grids and oscillating-platform
//! grids, each cell tried for a number of rounds.
//!
//! - [`grid`]: the grids and their cells (platform specs), with the input checks;
//! - [`runner`]: rounds in parallel on the shared episode loop, the walking distance and
//!   the course length the success rate divides by;
//! - [`stats`]: success rate, its 95% Student-t interval, maximal and mean distance;
//! - [`output`]: CSVs and SVG plots.
//!
//! The command (`naohrl eval-robustness`, config `[robustness]`) lives in
//! `commands::eval_robustness`.

pub mod config;
pub mod grid;
pub mod output;
pub mod rounds;
pub mod runner;
pub mod stats;

pub use config::RobustnessConfig;
pub use grid::{Cell, CellParams, Grid, GridKind, GridValues};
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
}
