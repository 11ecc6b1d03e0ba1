//! The experiment config: one TOML file composed of each module's own section, unknown keys
//! rejected everywhere. Without `--config` the embedded default (`configs/default.toml`) is
//! used; `--set key.path=value` overrides one value and goes through the same validation.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::sim::platform_spec::PlatformSpec;

/// The default config, embedded so that `naohrl run` works with no file.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../configs/default.toml");

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(
        "cannot read config {path}: {cause} (check the --config path; configs/ holds \
         default.toml, quick.toml and paper.toml)"
    )]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("config {origin}, {message}")]
    Parse { origin: String, message: String },
    #[error("--set {assignment:?}: {message} (write --set section.key=value)")]
    Set { assignment: String, message: String },
    #[error("config key {key}: {message}")]
    Invalid { key: String, message: String },
}

impl ConfigError {
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError::Invalid {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// The three stages of the paper and the platform each one runs on.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct StagesConfig {
    /// Static uphill slope.
    pub uphill: PlatformSpec,
    /// Static downhill slope.
    pub downhill: PlatformSpec,
    /// The rotating platform (Figure 7 of the paper: 7° at 0.013 Hz).
    pub rotating: PlatformSpec,
}

impl Default for StagesConfig {
    fn default() -> Self {
        StagesConfig {
            uphill: PlatformSpec::static_pitch_deg(7.0),
            downhill: PlatformSpec::static_pitch_deg(-7.0),
            rotating: PlatformSpec::sine_pitch(7.0, 0.013),
        }
    }
}

/// A stage of the paper's experiment.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    Uphill,
    Downhill,
    Rotating,
}

impl Stage {
    pub const ALL: [Stage; 3] = [Stage::Uphill, Stage::Downhill, Stage::Rotating];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Uphill => "uphill",
            Stage::Downhill => "downhill",
            Stage::Rotating => "rotating",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl StagesConfig {
    pub fn platform(&self, stage: Stage) -> PlatformSpec {
        match stage {
            Stage::Uphill => self.uphill,
            Stage::Downhill => self.downhill,
            Stage::Rotating => self.rotating,
        }
    }
}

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
    pub collect: crate::commands::collect::CollectConfig,
    #[serde(default)]
    pub hgp: crate::hgp::config::HgpConfig,
    #[serde(default)]
    pub pretrain: crate::commands::pretrain::PretrainConfig,
    #[serde(default)]
    pub ddpg: crate::rl::ddpg_config::DdpgConfig,
    #[serde(default)]
    pub train: crate::commands::train::TrainConfig,
    #[serde(default)]
    pub feedback: crate::control::feedback::FeedbackConfig,
    #[serde(default)]
    pub robustness: crate::commands::eval_robustness::RobustnessConfig,
    #[serde(default)]
    pub run: crate::commands::run::RunConfig,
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
        self.train.validate()?;
        self.feedback.validate()?;
        self.robustness.validate()?;
        self.run.validate()?;
        Ok(())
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
        for name in ["default", "quick", "paper"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
            let config = Config::load(Some(&path), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(config.name, name);
        }
    }
}
