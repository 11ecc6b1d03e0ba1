//! The experiment config: one TOML file composed of each module's own section, unknown keys
//! rejected everywhere. Without `--config` the embedded default (`configs/default.toml`) is
//! used; a file may extend another (`base = "default.toml"`, [`BASE_KEY`]), and the config
//! that runs, that the run directory records and that the step hashes see is the resolved
//! one; `--set key.path=value` overrides one value and goes through the same validation.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
        let mut config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: located_message(text, &e),
        })?;
        config.fill_entry_defaults();
        config.validate()?;
        Ok(config)
    }

    /// The maps keyed by name keep a default per entry: a config (or `--set`) that gives
    /// some entries gets the defaults of the others, as it does for any other key.
    fn fill_entry_defaults(&mut self) {
        let feedback = crate::control::feedback::FeedbackConfig::default();
        for (name, gains) in feedback.gains {
            self.feedback.gains.entry(name).or_insert(gains);
        }
        let robustness = crate::robustness::RobustnessConfig::default();
        for (name, spec) in robustness.controller_specs {
            self.robustness.controller_specs.entry(name).or_insert(spec);
        }
    }

    /// Loads the config file (or the embedded default), with its `base` chain resolved
    /// ([`BASE_KEY`]), and applies `--set` overrides.
    pub fn load(path: Option<&Path>, sets: &[String]) -> Result<Config, ConfigError> {
        let files = match path {
            Some(p) => resolve_file(p)?,
            None => ConfigFiles::single(DEFAULT_CONFIG_TOML, "<embedded default>")?,
        };
        let config = files.config()?;
        if sets.is_empty() {
            return Ok(config);
        }
        let mut table = files.table;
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
        config.fill_entry_defaults();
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
        let limits = &self.hgp.offset_limit_rad;
        if !limits.is_empty() && limits.len() != self.collect.action_joints.len() {
            return Err(ConfigError::invalid(
                "hgp.offset_limit_rad",
                format!(
                    "{} values for {} collect.action_joints: give one per joint group, in its order \
                     (or [] for none)",
                    limits.len(),
                    self.collect.action_joints.len()
                ),
            ));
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

/// The key of a config file naming the config it extends: its path, relative to the
/// including file's directory. The file's keys replace the base's, sections merged key by
/// key (an array or a value replaced whole); bases may have bases of their own.
pub const BASE_KEY: &str = "base";

/// A config file with its `base` chain: the merged table, and each file's text (the named
/// file first, then its base, ...) to locate an error in.
struct ConfigFiles {
    table: toml::Table,
    texts: Vec<(String, String)>,
}

impl ConfigFiles {
    /// One text without a base.
    fn single(text: &str, origin: &str) -> Result<ConfigFiles, ConfigError> {
        Ok(ConfigFiles {
            table: parse_table(text, origin)?,
            texts: vec![(origin.to_string(), text.to_string())],
        })
    }

    /// The validated config of the merged table. An unknown key or a wrong type is
    /// reported at its line in the file that holds it.
    fn config(&self) -> Result<Config, ConfigError> {
        if let [(origin, text)] = &self.texts[..] {
            return Config::from_toml_str(text, origin);
        }
        let mut config: Config = toml::Value::Table(self.table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| self.locate(e))?;
        config.fill_entry_defaults();
        config.validate()?;
        Ok(config)
    }

    /// The error of the merged table, at the line of the first file (the named one first)
    /// that fails on its own for another reason than a key left to its base.
    fn locate(&self, merged: toml::de::Error) -> ConfigError {
        for (origin, text) in &self.texts {
            // serde reports a missing field only after every key present has been read,
            // so a file that fails with one holds no unknown key and no wrong type.
            let own = strip_base(text);
            if let Err(e) = toml::from_str::<Config>(&own) {
                if !e.message().starts_with("missing field") {
                    return ConfigError::Parse {
                        origin: origin.clone(),
                        message: located_message(&own, &e),
                    };
                }
            }
        }
        ConfigError::Parse {
            origin: format!("{} (with its bases)", self.texts[0].0),
            message: merged.message().trim().replace('\n', " "),
        }
    }
}

/// `text` with its `base` line blanked (the line count kept), so that the file can be read
/// as a config on its own.
fn strip_base(text: &str) -> String {
    let mut in_section = false;
    text.lines()
        .map(|line| {
            let trimmed = line.trim_start();
            in_section |= trimmed.starts_with('[');
            let is_base = trimmed
                .strip_prefix(BASE_KEY)
                .is_some_and(|rest| rest.trim_start().starts_with('='));
            if is_base && !in_section {
                ""
            } else {
                line
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: located_message(text, &e),
    })
}

/// Reads the config file at `path` and, if it names a `base`, the chain of files it
/// extends, merged into one table. A missing or unreadable base, a `base` that is not a
/// string, and a cycle are errors naming the file.
fn resolve_file(path: &Path) -> Result<ConfigFiles, ConfigError> {
    let mut files = ConfigFiles {
        table: toml::Table::new(),
        texts: Vec::new(),
    };
    let mut visited: Vec<PathBuf> = Vec::new();
    let mut layers: Vec<toml::Table> = Vec::new();
    let mut next = Some(path.to_path_buf());
    while let Some(path) = next.take() {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|cause| match visited.last() {
            None => ConfigError::Read {
                path: path.clone(),
                cause,
            },
            Some(_) => ConfigError::Base {
                origin: files
                    .texts
                    .last()
                    .map_or(origin.clone(), |(o, _)| o.clone()),
                message: format!("cannot read its base {origin}: {cause}"),
            },
        })?;
        let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        if visited.contains(&canonical) {
            let mut cycle: Vec<String> = files.texts.iter().map(|(o, _)| o.clone()).collect();
            cycle.push(origin);
            return Err(ConfigError::Base {
                origin: files.texts[0].0.clone(),
                message: format!("its bases form a cycle: {}", cycle.join(" → ")),
            });
        }
        visited.push(canonical);
        let mut table = parse_table(&text, &origin)?;
        if let Some(base) = table.remove(BASE_KEY) {
            let Some(name) = base.as_str() else {
                return Err(ConfigError::Base {
                    origin,
                    message: format!(
                        "base = {base} must be the path of the config it extends, relative \
                         to this file's directory, e.g. base = \"default.toml\""
                    ),
                });
            };
            let dir = path.parent().unwrap_or(Path::new(""));
            next = Some(dir.join(name));
        }
        layers.push(table);
        files.texts.push((origin, text));
    }
    if layers.len() > 1 && !layers[0].contains_key("name") {
        return Err(ConfigError::Base {
            origin: files.texts[0].0.clone(),
            message: "extends a base but sets no `name`: give it its own, so that it does \
                      not share its base's run directory runs/<name>/"
                .into(),
        });
    }
    // The last file read is the root; each file on top replaces what it sets.
    for layer in layers.into_iter().rev() {
        merge_into(&mut files.table, layer);
    }
    Ok(files)
}

/// `over`'s keys replace `base`'s; a section present in both is merged key by key.
fn merge_into(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(below)), toml::Value::Table(above)) => {
                merge_into(below, above)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// The memory a config's networks and replay buffer ask for (bytes), estimated from the
/// config alone so that a size that cannot fit is refused before anything is allocated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryNeed {
    /// One DDPG agent's replay buffer (f32 transitions, preallocated whole).
    pub replay_bytes: u128,
    /// The actor with what training it keeps: target, Adam's two moments, gradient (and
    /// the prior's copy with `ddpg.prior_l2`).
    pub actor_bytes: u128,
    /// The critic (both with `ddpg.twin_critics`) with its target, moments and gradient,
    /// and a minibatch's activations.
    pub critic_bytes: u128,
}

impl MemoryNeed {
    /// One DDPG agent, whole.
    pub fn agent_bytes(&self) -> u128 {
        self.replay_bytes + self.actor_bytes + self.critic_bytes
    }
}

/// Bytes as a short figure in decimal units (`48.0 TB`).
pub fn human_bytes(bytes: u128) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1000.0 && unit + 1 < units.len() {
        value /= 1000.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", units[unit])
    }
}

/// Parameters of a dense network through `sizes` (weights and biases).
fn dense_params(sizes: &[usize]) -> u128 {
    sizes
        .windows(2)
        .map(|w| w[0] as u128 * w[1] as u128 + w[1] as u128)
        .sum()
}

impl Config {
    /// [`MemoryNeed`] of this config's DDPG agents.
    pub fn memory_need(&self) -> MemoryNeed {
        const F32: u128 = 4;
        let d = &self.ddpg;
        let obs = self.train.learner_inputs().dim();
        let act = crate::task::ACTION_DIM;
        let sizes = |input: usize, hidden: &[usize], output: usize| {
            let mut s = vec![input];
            s.extend_from_slice(hidden);
            s.push(output);
            s
        };
        let actor = dense_params(&sizes(obs, &d.actor_hidden, act));
        let critic = dense_params(&sizes(obs + act, &d.critic_hidden, 1));
        // Network, target, two Adam moments, gradient.
        let copies: u128 = 5;
        let prior = u128::from(d.prior_l2 > 0.0);
        let critics = if d.twin_critics { 2 } else { 1 };
        let widest = |h: &[usize]| h.iter().copied().max().unwrap_or(0) as u128;
        let layers = (d.actor_hidden.len() + d.critic_hidden.len()) as u128;
        // Forward values and backward gradients of a minibatch, per layer.
        let activations = 2
            * d.batch_size as u128
            * widest(&d.actor_hidden).max(widest(&d.critic_hidden))
            * layers;
        let per_transition = (2 * obs + act + 3) as u128;
        MemoryNeed {
            replay_bytes: d.replay_capacity as u128 * per_transition * F32,
            actor_bytes: (copies + prior) * actor * F32,
            critic_bytes: (critics * copies * critic + activations) * F32,
        }
    }
}

/// Keys of levers that lost and were removed (docs/results.md, its introduction).
/// Each with the build of the commit that reproduces its rows.
const REMOVED_TRAIN_KEYS: [(&str, &str); 2] = [
    ("hrl_prefill_replay", "ee3d504"),
    ("hrl_offline_updates", "ee3d504"),
];

fn removed_levers() -> impl Iterator<Item = (&'static str, &'static str)> {
    crate::hgp::config::REMOVED_KEYS
        .into_iter()
        .chain(REMOVED_TRAIN_KEYS)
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
    if let Some((key, build)) =
        removed_levers().find(|(k, _)| message.contains(&format!("unknown field `{k}`")))
    {
        message.push_str(&format!(
            " (removed: `{key}` was a lever that lost, docs/results.md; delete the line, or \
             run the build of commit {build} to reproduce its rows)"
        ));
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

    /// `--set` on one entry of a map used to drop the other entries' defaults (#28): the
    /// rotating gains, or the model-based controller's spec.
    #[test]
    fn setting_one_entry_of_a_map_keeps_the_other_entries_defaults() {
        let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
        let config = Config::load(
            Some(&quick),
            &[
                "feedback.gains.uphill={pitch_rad_per_m_step = 0.5, roll_rad_per_m_step = 0.1}"
                    .into(),
                "robustness.controller_specs.hrl=\"policy:elsewhere.safetensors\"".into(),
            ],
        )
        .unwrap();
        let defaults = crate::control::feedback::FeedbackConfig::default();
        let uphill = config.feedback.gains("uphill").unwrap();
        assert_eq!(uphill.pitch_rad_per_m_step, 0.5);
        for stage in ["downhill", "rotating"] {
            assert_eq!(
                config.feedback.gains(stage),
                defaults.gains(stage),
                "{stage}"
            );
        }
        let specs = &config.robustness.controller_specs;
        assert_eq!(specs["hrl"], "policy:elsewhere.safetensors");
        let default_specs = crate::robustness::RobustnessConfig::default().controller_specs;
        assert_eq!(specs["model-based"], default_specs["model-based"]);
        // And a config file that gives one entry.
        let text = format!(
            "{}\n[feedback.gains.uphill]\npitch_rad_per_m_step = 0.5\nroll_rad_per_m_step = 0.0\n",
            std::fs::read_to_string(&quick).unwrap()
        );
        let config = Config::from_toml_str(&text, "one entry").unwrap();
        assert_eq!(
            config.feedback.gains("rotating"),
            defaults.gains("rotating")
        );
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
                "collect.hold_per_gait_step=false".into(),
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

    #[test]
    fn a_removed_lever_is_named_as_removed_with_the_build_that_has_it() {
        let text = "name = \"x\"\nseed = 1\n[hgp]\nwindow_risk = 3.0\n";
        let err = Config::from_toml_str(text, "old.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("window_risk") && err.contains("removed") && err.contains("ee3d504"),
            "{err}"
        );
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
            "measure",
            "ablation-uphill",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
            let config = Config::load(Some(&path), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(config.name, name);
        }
    }
}

#[cfg(test)]
mod base_tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        path
    }

    fn load_err(path: &Path) -> String {
        Config::load(Some(path), &[]).unwrap_err().to_string()
    }

    #[test]
    fn a_base_chain_resolves_each_base_from_its_own_files_directory() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "a/root.toml",
            "name = \"root\"\nseed = 7\n[ddpg]\ngamma = 0.9\n[train]\ntrials = 3\n\
             [feedback.gains.uphill]\npitch_rad_per_m_step = 0.5\nroll_rad_per_m_step = 0.1\n",
        );
        write(
            dir.path(),
            "b/mid.toml",
            "base = \"../a/root.toml\"\nname = \"mid\"\n[ddpg]\ntau = 0.01\n",
        );
        let child = write(
            dir.path(),
            "child.toml",
            "base = \"b/mid.toml\"\nname = \"child\"\n[train]\ntrials = 5\n\
             [feedback.gains.uphill]\nroll_rad_per_m_step = -0.2\n",
        );
        let c = Config::load(Some(&child), &["ddpg.tau=0.02".into()]).unwrap();
        assert_eq!((c.name.as_str(), c.seed), ("child", 7));
        assert_eq!((c.ddpg.gamma, c.ddpg.tau), (0.9, 0.02));
        assert_eq!(c.train.trials, 5);
        // A section set in two files is merged key by key.
        let gains = &c.feedback.gains["uphill"];
        assert_eq!(
            (gains.pitch_rad_per_m_step, gains.roll_rad_per_m_step),
            (0.5, -0.2)
        );
        // What no file sets keeps its default.
        assert_eq!(
            c.ddpg.batch_size,
            crate::rl::ddpg_config::DdpgConfig::default().batch_size
        );
    }

    #[test]
    fn a_cycle_a_missing_base_and_a_bad_base_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let a = write(dir.path(), "a.toml", "base = \"b.toml\"\nname = \"a\"\n");
        write(dir.path(), "b.toml", "base = \"a.toml\"\nname = \"b\"\n");
        let e = load_err(&a);
        assert!(
            e.contains("cycle") && e.contains("a.toml") && e.contains("b.toml"),
            "{e}"
        );
        let own = write(
            dir.path(),
            "own.toml",
            "base = \"own.toml\"\nname = \"own\"\n",
        );
        assert!(load_err(&own).contains("cycle"));

        let lost = write(
            dir.path(),
            "lost.toml",
            "base = \"gone.toml\"\nname = \"lost\"\n",
        );
        let e = load_err(&lost);
        assert!(e.contains("lost.toml") && e.contains("gone.toml"), "{e}");

        let bad = write(dir.path(), "bad.toml", "base = 3\nname = \"bad\"\n");
        let e = load_err(&bad);
        assert!(e.contains("bad.toml") && e.contains("base = 3"), "{e}");

        let root = write(dir.path(), "root.toml", "name = \"root\"\nseed = 1\n");
        let nameless = write(
            dir.path(),
            "nameless.toml",
            "base = \"root.toml\"\nseed = 2\n",
        );
        let e = load_err(&nameless);
        assert!(e.contains("nameless.toml") && e.contains("name"), "{e}");
        assert_eq!(Config::load(Some(&root), &[]).unwrap().seed, 1);
    }

    #[test]
    fn an_unknown_key_or_a_wrong_type_is_located_in_the_file_that_holds_it() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "root.toml",
            "name = \"root\"\nseed = 1\n\n[ddpg]\nbogus_root = 1\n",
        );
        let child = write(
            dir.path(),
            "child.toml",
            "base = \"root.toml\"\nname = \"child\"\n",
        );
        let e = load_err(&child);
        assert!(
            e.contains("root.toml") && e.contains("line 5") && e.contains("bogus_root"),
            "{e}"
        );
        write(dir.path(), "root.toml", "name = \"root\"\nseed = 1\n");
        let child = write(
            dir.path(),
            "child.toml",
            "base = \"root.toml\"\nname = \"child\"\n[train]\ntrials = \"five\"\n",
        );
        let e = load_err(&child);
        assert!(
            e.contains("child.toml") && e.contains("line 4") && e.contains("trials"),
            "{e}"
        );
    }
}
