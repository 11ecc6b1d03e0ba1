//! The controllers of `robustness.controllers`, resolved for a grid's training stage and
//! loaded: `nominal` is the gait alone; any other name is looked up in
//! `robustness.controller_specs`, whose `{stage}` becomes the grid's stage and whose
//! relative paths are taken from the run directory. A failure says which command remakes
//! the artifact.

use std::path::{Path, PathBuf};

use crate::control::feedback::FeedbackConfig;
use crate::control::{ControllerLoadError, ControllerSpec, LoadedController};
use crate::seeding::{derive_seed, stream};
use crate::task::config::TaskConfig;
use crate::task::Stage;

use super::{ControllerEntry, Grid, RobustnessConfig, RobustnessError};

/// Methods of `naohrl train` (a controller of that name is made by `train --method`).
const TRAIN_METHODS: [&str; 4] = ["hrl", "model-based", "ddpg", "nominal"];

/// Where the controllers' artifacts and settings come from.
#[derive(Debug, Clone, Copy)]
pub struct Sources<'a> {
    /// Relative artifact paths are taken from here.
    pub run_dir: &'a Path,
    /// The run's root seed.
    pub seed: u64,
    pub feedback: &'a FeedbackConfig,
    pub task: &'a TaskConfig,
}

/// The entry of controller `name`: a fresh instance of `loaded` for every round (the
/// model-based controller adapts on-line within a round), a policy renamed to `name`.
fn entry(name: &str, loaded: LoadedController) -> ControllerEntry {
    let loaded = loaded.with_policy_name(name);
    ControllerEntry {
        name: name.to_string(),
        make: Box::new(move || Ok(loaded.instantiate())),
    }
}

/// Resolves controller `name` for `stage`: its spec, artifact check and loading.
fn resolve(
    cfg: &RobustnessConfig,
    sources: &Sources<'_>,
    name: &str,
    stage: Stage,
) -> Result<ControllerEntry, RobustnessError> {
    if name == "nominal" {
        return Ok(entry(name, LoadedController::Nominal));
    }
    let template = cfg
        .controller_specs
        .get(name)
        .ok_or_else(|| RobustnessError::UnknownController(name.to_string()))?;
    let text = template.replace("{stage}", stage.name());
    let spec: ControllerSpec = text.parse().map_err(RobustnessError::Spec)?;
    let make_with = if TRAIN_METHODS.contains(&name) {
        format!("naohrl train --stage {stage} --method {name}")
    } else {
        format!(
            "naohrl train --stage {stage} (or point robustness.controller_specs.{name} at an artifact)"
        )
    };
    let absolute = |p: &PathBuf| {
        if p.is_absolute() {
            p.clone()
        } else {
            sources.run_dir.join(p)
        }
    };
    let (spec, make_with) = match spec {
        ControllerSpec::Nominal => (ControllerSpec::Nominal, make_with),
        ControllerSpec::Hgp { dir, state } => {
            let (dir, state) = (absolute(&dir), state.as_ref().map(absolute));
            (ControllerSpec::Hgp { dir, state }, "naohrl fit-hgp".into())
        }
        ControllerSpec::Policy(path) => (ControllerSpec::Policy(absolute(&path)), make_with),
        ControllerSpec::Feedback(gains) => (
            ControllerSpec::Feedback(gains),
            "[feedback.gains.NAME] in the config".into(),
        ),
    };
    let seed = derive_seed(sources.seed, &[stream::ROBUSTNESS]);
    let trained_state = match &spec {
        ControllerSpec::Hgp { state, .. } => state.clone(),
        _ => None,
    };
    let loaded =
        LoadedController::load(&spec, seed, sources.feedback, sources.task).map_err(|error| {
            // The model's state after training is made by the train step, not fit-hgp.
            let make_with = match &error {
                ControllerLoadError::Missing { path } if Some(path) == trained_state.as_ref() => {
                    format!("naohrl train --stage {stage} --method model-based")
                }
                _ => make_with,
            };
            RobustnessError::Load { error, make_with }
        })?;
    Ok(entry(name, loaded))
}

/// Every configured controller for every grid (in the grids' order), all loaded before
/// any round runs so that a missing artifact fails at once.
pub fn resolve_controllers(
    cfg: &RobustnessConfig,
    grids: &[Grid],
    sources: &Sources<'_>,
) -> Result<Vec<Vec<ControllerEntry>>, RobustnessError> {
    grids
        .iter()
        .map(|grid| -> Result<Vec<_>, _> {
            cfg.controllers
                .iter()
                .map(|name| resolve(cfg, sources, name, grid.kind.stage()))
                .collect()
        })
        .collect()
}
