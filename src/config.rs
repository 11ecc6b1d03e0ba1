//! The experiment config: one TOML file composed of each module's own section, unknown keys
//! rejected everywhere. Without `--config` the embedded default (`configs/default.toml`) is
//! used; `--set key.path=value` overrides one value and goes through the same validation.

use serde::{Deserialize, Serialize};
use std::path::Path;

pub use crate::config_error::ConfigError;
#[cfg(test)]
use crate::sim::platform_spec::PlatformSpec;
pub use crate::task::stage::{Stage, StagesConfig};

/// The default config, embedded so that `naohrl run` works with no file.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../configs/default.toml");

/// The whole experiment.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Experiment name; the default run directory is `runs/<name>/`.
    pub name: String,
    /// Root seed: every random stream is derived from it (see `seeding`).
    pub seed: u64,
    #[serde(default)]
    pub stages: StagesConfig,
    #[serde(default)]
    pub sim: crate::sim::config::SimConfig,
    #[serde(default)]
    pub gait: crate::sim::config::GaitConfig,
    #[serde(default)]
    pub task: crate::task::config::TaskConfig,
    #[serde(default)]
    pub collect: crate::collect::CollectConfig,
    #[serde(default)]
    pub hgp: crate::hgp::config::HgpConfig,
    #[serde(default)]
    pub pretrain: crate::pretrain::PretrainConfig,
    #[serde(default)]
    pub ddpg: crate::rl::ddpg_config::DdpgConfig,
    #[serde(default)]
    pub train: crate::train::TrainConfig,
    #[serde(default)]
    pub feedback: crate::control::feedback::FeedbackConfig,
    #[serde(default)]
    pub robustness: crate::robustness::RobustnessConfig,
    #[serde(default)]
    pub run: RunConfig,
}

/// `[run]`: the experiment's own keys beside `name` and `seed`, which stages run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Stages to train and evaluate, in order (default all three).
    pub stages: Vec<Stage>,
    /// Run eval-robustness after training (default true).
    pub robustness: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            stages: Stage::ALL.to_vec(),
            robustness: true,
        }
    }
}

impl RunConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.stages.is_empty() {
            return Err(ConfigError::invalid(
                "run.stages",
                "needs at least one stage",
            ));
        }
        let mut seen = self.stages.clone();
        seen.sort();
        seen.dedup();
        if seen.len() != self.stages.len() {
            return Err(ConfigError::invalid("run.stages", "lists a stage twice"));
        }
        Ok(())
    }
}

impl Config {
    /// The embedded default config.
    pub fn embedded_default() -> Config {
        Self::from_toml_str(DEFAULT_CONFIG_TOML, "<embedded default>")
            .expect("the embedded default config is valid (checked by a test)")
    }

    /// Parses and validates a config text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: located_message(text, &e),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Loads the config file (or the embedded default) and applies `--set` overrides.
    pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Config, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|cause| ConfigError::Read {
                    path: p.to_path_buf(),
                    cause,
                })?,
                p.display().to_string(),
            ),
            None => (
                DEFAULT_CONFIG_TOML.to_string(),
                "<embedded default>".to_string(),
            ),
        };
        let config = Self::from_toml_str(&text, &origin)?;
        if sets.is_empty() {
            return Ok(config);
        }
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            origin: origin.clone(),
            message: located_message(&text, &e),
        })?;
        let mut config = config;
        // Deserialised after each assignment so that an error names the one at fault.
        for assignment in sets {
            apply_set(&mut table, assignment)?;
            config =
                toml::Value::Table(table.clone())
                    .try_into()
                    .map_err(|e: toml::de::Error| ConfigError::Set {
                        assignment: assignment.clone(),
                        message: e.message().to_string(),
                    })?;
        }
        config.validate()?;
        Ok(config)
    }

    /// Checks every section's ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(ConfigError::invalid(
                "name",
                format!(
                    "{:?} must be non-empty ASCII letters, digits, '-' or '_'",
                    self.name
                ),
            ));
        }
        self.sim.validate()?;
        self.gait.validate()?;
        self.task.validate()?;
        self.collect.validate()?;
        self.hgp.validate()?;
        self.pretrain.validate()?;
        self.ddpg.validate()?;
        self.ddpg
            .validate_action_bound(crate::task::ACTION_BOUND_RAD)?;
        self.train.validate()?;
        self.feedback.validate()?;
        self.robustness.validate()?;
        self.run.validate()?;
        if self.collect.residual_on_feedback {
            // The model of residual actions predicts under the baseline; the model-based
            // controller acts alone on the gait (refused again when it loads the model).
            for (key, list) in [
                ("train.methods", &self.train.methods),
                ("robustness.controllers", &self.robustness.controllers),
            ] {
                if list.iter().any(|m| m == "model-based") {
                    return Err(ConfigError::invalid(
                        key,
                        "lists model-based, whose model collect.residual_on_feedback = true \
                         fits on residual actions, while it acts alone on the gait: leave it \
                         out, or collect with collect.residual_on_feedback = false",
                    ));
                }
            }
        }
        if self.feedback.max_offset_rad > self.task.offset_limit_rad {
            return Err(ConfigError::invalid(
                "feedback.max_offset_rad",
                format!(
                    "{} rad is beyond task.offset_limit_rad = {} rad, the largest offset the \
                     environment holds: raise both together",
                    self.feedback.max_offset_rad, self.task.offset_limit_rad
                ),
            ));
        }
        let constant = &self.pretrain.constant_action_rad;
        let bound = self.ddpg.action_bound_rad;
        if !constant.is_empty()
            && (constant.len() != crate::task::ACTION_DIM
                || constant.iter().any(|a| !(a.is_finite() && a.abs() < bound)))
        {
            return Err(ConfigError::invalid(
                "pretrain.constant_action_rad",
                format!(
                    "{constant:?}: give {} values, one per joint, each strictly inside \
                     ±ddpg.action_bound_rad = {bound} (or [] for the fitted actor)",
                    crate::task::ACTION_DIM
                ),
            ));
        }
        if self.pretrain.table_mean && !constant.is_empty() {
            return Err(ConfigError::invalid(
                "pretrain.table_mean",
                "and pretrain.constant_action_rad both set the actor's output: keep one",
            ));
        }
        let window = self.hgp.window_steps;
        if window > 0 && self.collect.action_hold_steps % window != 0 {
            return Err(ConfigError::invalid(
                "hgp.window_steps",
                format!(
                    "is {window}, but collect.action_hold_steps = {} holds each random action \
                     for a number of steps that is not a multiple of it, so the dataset has \
                     few or no windows of one held action: set both to the same value",
                    self.collect.action_hold_steps
                ),
            ));
        }
        Ok(())
    }

    /// What the balance environment is built from.
    pub fn env_spec(&self) -> crate::task::EnvSpec<'_> {
        crate::task::EnvSpec {
            sim: &self.sim,
            gait: &self.gait,
            task: &self.task,
        }
    }

    /// The config as TOML, as written into every run directory.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }
}

/// A TOML error on one line: line, column, the section and the offending line, then the
/// parser's message (which names the unknown key and the keys expected, or the type
/// expected).
fn located_message(text: &str, error: &toml::de::Error) -> String {
    let Some(span) = error.span() else {
        return error.message().to_string();
    };
    let start = span.start.min(text.len());
    if !text.is_char_boundary(start) {
        return error.message().to_string();
    }
    let before = &text[..start];
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = text[line_start..start].chars().count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let section = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| format!(" in {}", l.split('#').next().unwrap_or(l).trim()))
        .unwrap_or_default();
    let mut message = error.message().trim().replace('\n', " ");
    if message.contains("unknown field `desired_cop_m`") {
        message.push_str(
            " (removed: the desired CoP is the support foot's sensor centre plus \
             `task.desired_cop_offset_m`, shared by the reward, the metric and the model-based \
             cost)",
        );
    }
    format!("line {line_no}, column {column}{section} (`{line}`): {message}")
}

/// Applies one `key.path=value` override to the raw table. The value is read as a TOML
/// value (number, bool, array, quoted string); a bare word is taken as a string.
fn apply_set(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let fail = |message: String| ConfigError::Set {
        assignment: assignment.to_string(),
        message,
    };
    let (path, raw_value) = assignment
        .split_once('=')
        .ok_or_else(|| fail("no '=' in the assignment".into()))?;
    let keys: Vec<&str> = path.trim().split('.').map(str::trim).collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(fail("empty key in the path".into()));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {}", raw_value.trim())) {
        Ok(mut t) => t.remove("v").expect("parsed table has v"),
        Err(_) => toml::Value::String(raw_value.trim().to_string()),
    };
    let (last, parents) = keys.split_last().expect("at least one key");
    let mut current = table;
    for key in parents {
        let entry = current
            .entry(key.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = entry
            .as_table_mut()
            .ok_or_else(|| fail(format!("{key} is a value, not a section")))?;
    }
    current.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_valid_and_round_trips() {
        let config = Config::embedded_default();
        let again = Config::from_toml_str(&config.to_toml(), "round trip").unwrap();
        assert_eq!(again.to_toml(), config.to_toml());
    }

    #[test]
    fn set_overrides_and_validates() {
        let config = Config::load(
            None,
            &["seed=42".into(), "stages.uphill=\"pitch:9\"".into()],
        )
        .unwrap();
        assert_eq!(config.seed, 42);
        assert_eq!(config.stages.uphill, PlatformSpec::static_pitch_deg(9.0));
        assert!(Config::load(None, &["nonsense.key=1".into()]).is_err());
        assert!(Config::load(None, &["seed=\"x\"".into()]).is_err());
        assert!(Config::load(None, &["seed".into()]).is_err());
        assert!(Config::load(None, &["stages.uphill=pitch:abc".into()]).is_err());
    }

    #[test]
    fn the_default_actor_bound_is_the_tasks() {
        assert_eq!(
            crate::rl::ddpg_config::DEFAULT_ACTION_BOUND_RAD,
            crate::task::ACTION_BOUND_RAD
        );
    }

    #[test]
    fn a_constant_prior_names_one_value_per_joint_inside_the_bound() {
        let set = |v: &str| vec![format!("pretrain.constant_action_rad={v}")];
        assert!(Config::load(
            None,
            &set("[0, 0, -0.019, -0.019, 0, 0, 0, -0.019, -0.019, 0]")
        )
        .is_ok());
        for bad in [
            "[0.01]",
            "[0, 0, -0.02, 0, 0, 0, 0, 0, 0, 0]",
            "[0, 0, nan, 0, 0, 0, 0, 0, 0, 0]",
        ] {
            let e = Config::load(None, &set(bad)).unwrap_err().to_string();
            assert!(e.contains("pretrain.constant_action_rad"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_window_table_needs_windows_of_one_held_action() {
        let err = Config::load(None, &["hgp.window_steps=25".into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("hgp.window_steps") && err.contains("collect.action_hold_steps"),
            "{err}"
        );
        let held = |k: &str| {
            [
                "hgp.window_steps=25".into(),
                format!("collect.action_hold_steps={k}"),
            ]
        };
        assert!(Config::load(None, &held("50")).is_ok());
        assert!(Config::load(None, &held("30")).is_err());
    }

    #[test]
    fn a_model_of_residual_actions_leaves_the_model_based_controller_out() {
        let err = Config::load(None, &["collect.residual_on_feedback=true".into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("train.methods") && err.contains("model-based"),
            "{err}"
        );
        let without = |key: &str| format!("{key}=[\"hrl\", \"nominal\"]");
        let err = Config::load(
            None,
            &[
                "collect.residual_on_feedback=true".into(),
                without("train.methods"),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("robustness.controllers"), "{err}");
        assert!(Config::load(
            None,
            &[
                "collect.residual_on_feedback=true".into(),
                without("train.methods"),
                without("robustness.controllers"),
            ],
        )
        .is_ok());
    }

    #[test]
    fn unknown_keys_are_rejected_with_their_name() {
        let text = format!("{DEFAULT_CONFIG_TOML}\nbogus_key = 1\n");
        let err = Config::from_toml_str(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus_key"), "{err}");
    }
}

#[cfg(test)]
mod shipped_configs {
    use super::*;

    #[test]
    fn every_shipped_config_is_valid() {
        for name in [
            "default",
            "quick",
            "paper",
            "all-stages",
            "long",
            "held-prior",
            "window-prior",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
            let config = Config::load(Some(&path), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(config.name, name);
        }
    }
}
