//! The on-disk layout of `dataset.mcap` (format version [`FORMAT_VERSION`]): one JSON message
//! per transition on the [`TRANSITION_TOPIC`] channel, described by a JSON schema (so that
//! Foxglove and the standard MCAP readers open it), and a [`METADATA_NAME`] metadata record
//! with the config, seed and state/action layout. The writer and the reader share this file.
//!
//! Timing: `log_time` and `publish_time` are *simulated* nanoseconds, never wall-clock ones,
//! so that the same seed and config give a byte-identical file. Episode `k` starts where
//! episode `k - 1` ended on one continuous simulated clock, so the log times increase over
//! the file; the per-episode simulated time is the message's `time_s`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::task::layout::{self, Foot, SupportPhase};

/// Bumped whenever the message fields or the metadata keys change meaning.
/// 2: each record carries the gait phase and physical single support (the gait-step model's
/// windows); a version-1 file reads with those fields absent.
pub const FORMAT_VERSION: u32 = 2;
/// The oldest version the reader accepts.
pub const OLDEST_READABLE_VERSION: u32 = 1;
/// The channel the transitions are on.
pub const TRANSITION_TOPIC: &str = "/naohrl/transition";
/// Name of the JSON schema of a transition message.
pub const TRANSITION_SCHEMA_NAME: &str = "naohrl.Transition";
/// Name of the metadata record describing the dataset.
pub const METADATA_NAME: &str = "naohrl.dataset";
/// Name of the metadata record with the collect summary (written at the end).
pub const SUMMARY_METADATA_NAME: &str = "naohrl.collect_summary";
/// MCAP profile string (empty profile = no ROS conventions).
pub const PROFILE: &str = "";

/// One transition `(s, a, r, s')` as stored in a message. `time_s`, the platform angles, the
/// support foot and the phase are the environment's values at the end of the step (the
/// time of `next_state`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionRecord {
    /// Episode index (0-based), the index its seed is derived from.
    pub episode: u32,
    /// Control step within the episode (0-based).
    pub step: u32,
    /// Simulated time since the episode's reset, at the end of the step (s).
    pub time_s: f64,
    /// State before the step (layout in the metadata: CoP in m, joints in rad).
    pub state: Vec<f64>,
    /// Action applied (rad, one of the discrete levels per component).
    pub action: Vec<f64>,
    pub reward: f64,
    /// State after the step.
    pub next_state: Vec<f64>,
    /// The episode ended in a fall at this step.
    pub terminated: bool,
    /// The episode was cut at this step (step limit or end of the platform).
    pub truncated: bool,
    /// Platform pitch about y at the end of the step (rad, positive = uphill along +x).
    pub platform_pitch_rad: f64,
    /// Platform roll about x at the end of the step (rad).
    pub platform_roll_rad: f64,
    pub support_foot: Foot,
    pub phase: SupportPhase,
    /// Where the gait is in its two-step cycle at the end of the step, in [0, 1)
    /// (`StepInfo::gait_cycle_phase`); 0 in a version-1 file.
    #[serde(default)]
    pub gait_cycle_phase: f64,
    /// The step ended in physical single support (the steps the metric counts); false in a
    /// version-1 file.
    #[serde(default)]
    pub physical_single_support: bool,
}

/// The JSON schema (draft 2020-12) of [`TransitionRecord`], for the MCAP schema record.
pub fn transition_json_schema(state_dim: usize, action_dim: usize) -> serde_json::Value {
    let vector = |n: usize, what: &str| {
        serde_json::json!({
            "type": "array", "items": {"type": "number"},
            "minItems": n, "maxItems": n, "description": what,
        })
    };
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": TRANSITION_SCHEMA_NAME,
        "description": "One transition (s, a, r, s') of naohrl collect; names and units of the \
                        vector components are in the naohrl.dataset metadata record",
        "type": "object",
        "additionalProperties": false,
        "required": ["episode", "step", "time_s", "state", "action", "reward", "next_state",
                     "terminated", "truncated", "platform_pitch_rad", "platform_roll_rad",
                     "support_foot", "phase"],
        "properties": {
            "episode": {"type": "integer", "minimum": 0, "description": "episode index"},
            "step": {"type": "integer", "minimum": 0, "description": "control step in the episode"},
            "time_s": {"type": "number", "description": "simulated time since reset at the end of the step (s)"},
            "state": vector(state_dim, "state before the step"),
            "action": vector(action_dim, "action (rad)"),
            "reward": {"type": "number"},
            "next_state": vector(state_dim, "state after the step"),
            "terminated": {"type": "boolean", "description": "fell at this step"},
            "truncated": {"type": "boolean", "description": "cut at this step (limit)"},
            "platform_pitch_rad": {"type": "number", "description": "platform pitch (rad)"},
            "platform_roll_rad": {"type": "number", "description": "platform roll (rad)"},
            "support_foot": {"type": "string", "enum": ["left", "right"]},
            "phase": {"type": "string", "enum": ["double", "single"]},
            "gait_cycle_phase": {"type": "number", "minimum": 0, "maximum": 1,
                                 "description": "gait cycle phase at the end of the step, [0, 1)"},
            "physical_single_support": {"type": "boolean",
                                        "description": "the step ended in physical single support"},
        },
    })
}

/// The unit of a layout name: the part after the last underscore (`cop_x_m` -> `m`).
pub fn unit_of(name: &str) -> String {
    name.rsplit_once('_')
        .map_or(String::new(), |(_, unit)| unit.to_string())
}

/// What the metadata record says about a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetMeta {
    pub format_version: u32,
    /// `naohrl` version that wrote the file.
    pub crate_version: String,
    /// Root seed of the run.
    pub seed: u64,
    /// Stage name and platform spec the data was collected on.
    pub stage: String,
    pub platform: String,
    /// The full config the run used (TOML).
    pub config_toml: String,
    /// State component names (unit suffix) and units, in order.
    pub state_names: Vec<String>,
    pub state_units: Vec<String>,
    /// Action component names (unit suffix) and units, in order.
    pub action_names: Vec<String>,
    pub action_units: Vec<String>,
    /// Action component bound (rad) and number of discrete levels in [-bound, bound].
    pub action_bound_rad: f64,
    pub action_levels: usize,
    /// Episodes collected and the step limit of each.
    pub episodes: usize,
    pub steps_per_episode: usize,
}

impl DatasetMeta {
    /// Whether the random actions were residuals on the feedback baseline
    /// (`collect.residual_on_feedback` of the config the file records; absent: false).
    pub fn residual_actions(&self) -> bool {
        toml::from_str::<toml::Table>(&self.config_toml)
            .ok()
            .and_then(|t| t.get("collect")?.get("residual_on_feedback")?.as_bool())
            .unwrap_or(false)
    }

    /// Metadata with this build's version and layout; the caller fills in the run fields.
    pub fn current(
        seed: u64,
        stage: &str,
        platform: &str,
        config_toml: &str,
        action_levels: usize,
        episodes: usize,
        steps_per_episode: usize,
    ) -> DatasetMeta {
        let state_names = layout::state_names();
        let action_names = layout::action_names();
        DatasetMeta {
            format_version: FORMAT_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            seed,
            stage: stage.to_string(),
            platform: platform.to_string(),
            config_toml: config_toml.to_string(),
            state_units: state_names.iter().map(|n| unit_of(n)).collect(),
            action_units: action_names.iter().map(|n| unit_of(n)).collect(),
            state_names,
            action_names,
            action_bound_rad: layout::ACTION_BOUND_RAD,
            action_levels,
            episodes,
            steps_per_episode,
        }
    }

    pub fn state_dim(&self) -> usize {
        self.state_names.len()
    }

    pub fn action_dim(&self) -> usize {
        self.action_names.len()
    }

    /// The metadata record's key/value map (vectors as JSON arrays).
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let json = |v: &Vec<String>| serde_json::to_string(v).expect("strings serialise");
        BTreeMap::from([
            ("format_version".into(), self.format_version.to_string()),
            ("crate_version".into(), self.crate_version.clone()),
            ("seed".into(), self.seed.to_string()),
            ("stage".into(), self.stage.clone()),
            ("platform".into(), self.platform.clone()),
            ("config_toml".into(), self.config_toml.clone()),
            ("state_names".into(), json(&self.state_names)),
            ("state_units".into(), json(&self.state_units)),
            ("action_names".into(), json(&self.action_names)),
            ("action_units".into(), json(&self.action_units)),
            ("action_bound_rad".into(), self.action_bound_rad.to_string()),
            ("action_levels".into(), self.action_levels.to_string()),
            ("episodes".into(), self.episodes.to_string()),
            (
                "steps_per_episode".into(),
                self.steps_per_episode.to_string(),
            ),
        ])
    }

    /// Parses the metadata record; the error names the missing or malformed key.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<DatasetMeta, String> {
        let get = |key: &str| {
            map.get(key)
                .ok_or_else(|| format!("metadata key {key:?} is missing"))
        };
        fn parse<T: std::str::FromStr>(key: &str, text: &str) -> Result<T, String> {
            text.parse()
                .map_err(|_| format!("metadata key {key:?} has the malformed value {text:?}"))
        }
        let list = |key: &str| -> Result<Vec<String>, String> {
            serde_json::from_str(get(key)?)
                .map_err(|e| format!("metadata key {key:?} is not a JSON list of names: {e}"))
        };
        Ok(DatasetMeta {
            // The version first, so that an old file is reported as such, not as malformed.
            format_version: parse("format_version", get("format_version")?)?,
            crate_version: get("crate_version")?.clone(),
            seed: parse("seed", get("seed")?)?,
            stage: get("stage")?.clone(),
            platform: get("platform")?.clone(),
            config_toml: get("config_toml")?.clone(),
            state_names: list("state_names")?,
            state_units: list("state_units")?,
            action_names: list("action_names")?,
            action_units: list("action_units")?,
            action_bound_rad: parse("action_bound_rad", get("action_bound_rad")?)?,
            action_levels: parse("action_levels", get("action_levels")?)?,
            episodes: parse("episodes", get("episodes")?)?,
            steps_per_episode: parse("steps_per_episode", get("steps_per_episode")?)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorded_config_says_whether_the_actions_are_residuals() {
        let meta = |toml: &str| DatasetMeta::current(7, "uphill", "pitch:7", toml, 11, 3, 50);
        assert!(meta("[collect]\nresidual_on_feedback = true\n").residual_actions());
        assert!(!meta("[collect]\nresidual_on_feedback = false\n").residual_actions());
        // Written before the key existed, or not a config at all: plain actions.
        assert!(!meta("[collect]\nepisodes = 3\n").residual_actions());
        assert!(!meta("not = [toml").residual_actions());
    }

    #[test]
    fn metadata_map_round_trips_and_units_follow_the_names() {
        let meta = DatasetMeta::current(7, "uphill", "pitch:7", "name = \"x\"\n", 11, 3, 50);
        assert_eq!(DatasetMeta::from_map(&meta.to_map()).unwrap(), meta);
        assert_eq!(meta.state_units[0], "m");
        assert_eq!(meta.state_units[2], "rad");
        assert_eq!(meta.action_units.len(), meta.action_dim());
        let mut map = meta.to_map();
        map.remove("seed");
        assert!(DatasetMeta::from_map(&map).unwrap_err().contains("seed"));
    }
}
