//! `[robustness]`: the section of `eval-robustness`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{Grid, GridKind};
use crate::config_error::ConfigError;
use crate::control::ControllerSpec;

/// `[robustness]`: the grids, rounds and controllers of `eval-robustness`. The struct's
/// defaults are the paper's protocol (100 rounds per cell); `configs/default.toml` runs
/// fewer rounds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobustnessConfig {
    /// Grids to run: `uphill`, `downhill`, `rotating`, `rotating-both` (default all four).
    pub grids: Vec<GridKind>,
    /// Controllers to evaluate, by name (default `nominal`, `feedback`, `hrl`,
    /// `model-based`).
    pub controllers: Vec<String>,
    /// Controller spec per name, `{stage}` replaced by the grid's training stage, relative
    /// paths from the run directory (defaults: `hrl` and `ddpg` =
    /// `policy:train/{stage}/<name>/policy.safetensors`, `model-based` =
    /// `hgp:hgp@train/{stage}/model-based/model_state.json`, the `fit-hgp` model in the
    /// state training trial 0 left it, adapting on line from there in every round;
    /// `feedback` = `feedback:{stage}`, the baseline with the stage's gains).
    pub controller_specs: BTreeMap<String, String>,
    /// Rounds per cell (the paper: 100; default 100). Every round has its own seed.
    pub rounds: usize,
    /// Control steps after which a round is cut (default 2500 = 50 s at 50 Hz). It alone
    /// limits a round: the training episodes' `task.max_episode_s` does not apply.
    pub max_steps_per_round: usize,
    /// Static uphill angles (degrees, the paper's: 0, 4, 6, 10, 12, 15, 17, 20, 22.5, 25, 28).
    pub uphill_angles_deg: Vec<f64>,
    /// Static downhill angles as magnitudes (degrees ≥ 0; the platform is pitched by
    /// −angle; the paper's: 0, 4, 6, 10, 12, 15, 17, 22.5, 25, 28, 33).
    pub downhill_angles_deg: Vec<f64>,
    /// Oscillation magnitudes (degrees, the paper's: 1, 2, 4, 6, 8, 10, 12, 14, 15, 18).
    pub magnitudes_deg: Vec<f64>,
    /// Oscillation frequencies (Hz ≥ 0, the paper's: 0.025, 0.031, 0.0417, 0.0625,
    /// 0.0833, 0.125, 0.25).
    pub frequencies_hz: Vec<f64>,
    /// On `rotating-both`, roll amplitude = this × the pitch magnitude (default 1).
    pub both_roll_amplitude_ratio: f64,
    /// On `rotating-both`, roll frequency = this × the pitch frequency (default 1: pitch and
    /// roll in phase, the platform tilts about its diagonal).
    pub both_roll_frequency_ratio: f64,
    /// The largest platform angle (degrees, about either axis) a grid may ask for; larger
    /// angles are rejected (default 35, above the paper's 33° downhill; must be < 90).
    pub max_platform_angle_deg: f64,
    /// The course length L (m) the success rate divides by; 0 (default) = derived from the
    /// platform, start range, end margin and step length (see
    /// [`crate::robustness::course_length_m`]: 1.645 m by default).
    pub course_length_m: f64,
}

impl Default for RobustnessConfig {
    fn default() -> Self {
        let specs = [
            ("hrl", "policy:train/{stage}/hrl/policy.safetensors"),
            ("ddpg", "policy:train/{stage}/ddpg/policy.safetensors"),
            (
                "model-based",
                "hgp:hgp@train/{stage}/model-based/model_state.json",
            ),
            ("feedback", "feedback:{stage}"),
        ];
        RobustnessConfig {
            grids: GridKind::ALL.to_vec(),
            controllers: ["nominal", "feedback", "hrl", "model-based"]
                .map(String::from)
                .to_vec(),
            controller_specs: specs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            rounds: 100,
            max_steps_per_round: 2500,
            uphill_angles_deg: vec![
                0.0, 4.0, 6.0, 10.0, 12.0, 15.0, 17.0, 20.0, 22.5, 25.0, 28.0,
            ],
            downhill_angles_deg: vec![
                0.0, 4.0, 6.0, 10.0, 12.0, 15.0, 17.0, 22.5, 25.0, 28.0, 33.0,
            ],
            magnitudes_deg: vec![1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 15.0, 18.0],
            frequencies_hz: vec![0.025, 0.031, 0.0417, 0.0625, 0.0833, 0.125, 0.25],
            both_roll_amplitude_ratio: 1.0,
            both_roll_frequency_ratio: 1.0,
            max_platform_angle_deg: 35.0,
            course_length_m: 0.0,
        }
    }
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl RobustnessConfig {
    /// The selected grids, built and checked.
    pub fn build_grids(&self) -> Result<Vec<Grid>, ConfigError> {
        self.grids
            .iter()
            .map(|&kind| {
                Grid::build(kind, self)
                    .map_err(|e| ConfigError::invalid("robustness", e.to_string()))
            })
            .collect()
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.grids.is_empty() {
            return Err(ConfigError::invalid(
                "robustness.grids",
                "is empty: name at least one of uphill, downhill, rotating, rotating-both",
            ));
        }
        if self.rounds == 0 {
            return Err(ConfigError::invalid(
                "robustness.rounds",
                "must be at least 1 (the paper runs 100)",
            ));
        }
        if self.max_steps_per_round == 0 {
            return Err(ConfigError::invalid(
                "robustness.max_steps_per_round",
                "must be at least 1",
            ));
        }
        if !(self.course_length_m.is_finite() && self.course_length_m >= 0.0) {
            return Err(ConfigError::invalid(
                "robustness.course_length_m",
                format!(
                    "{} must be a finite length >= 0 (0: derived from the platform)",
                    self.course_length_m
                ),
            ));
        }
        if self.controllers.is_empty() {
            return Err(ConfigError::invalid(
                "robustness.controllers",
                "is empty: name at least one controller (e.g. nominal)",
            ));
        }
        for (i, name) in self.controllers.iter().enumerate() {
            if !valid_name(name) {
                return Err(ConfigError::invalid(
                    "robustness.controllers",
                    format!("{name:?} must be non-empty ASCII letters, digits, '-' or '_'"),
                ));
            }
            if self.controllers[..i].contains(name) {
                return Err(ConfigError::invalid(
                    "robustness.controllers",
                    format!("{name:?} is listed twice"),
                ));
            }
            if name != "nominal" && !self.controller_specs.contains_key(name) {
                return Err(ConfigError::invalid(
                    "robustness.controllers",
                    format!(
                        "{name:?} has no entry in robustness.controller_specs (known: nominal, {})",
                        self.controller_specs
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        for (name, template) in &self.controller_specs {
            if let Err(e) = template
                .replace("{stage}", "uphill")
                .parse::<ControllerSpec>()
            {
                return Err(ConfigError::invalid(
                    format!("robustness.controller_specs.{name}"),
                    e.to_string(),
                ));
            }
        }
        // Every grid's values are checked, not only the selected grids': a bad list is a
        // bad config even when this run does not use it.
        for kind in GridKind::ALL {
            Grid::build(kind, self)
                .map_err(|e| ConfigError::invalid("robustness", e.to_string()))?;
        }
        Ok(())
    }
}
