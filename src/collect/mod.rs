//! The `collect` stage (docs/design.md section 3): random discrete actions on the walking robot,
//! written as the dataset. Owns `[collect]`; the loop is [`run`], the storage `dataset`.

pub mod run;

use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;
use crate::task::Stage;

pub use run::{collect_dataset, CollectError, CollectSummary, EpisodeReport};

/// `[collect]`: the off-line random-action dataset.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CollectConfig {
    /// Episodes to collect (the paper: 800). Default 200.
    pub episodes: usize,
    /// Control steps per episode before it is cut (truncated); an episode also ends at a
    /// fall. Default 250 (5 s at the 50 Hz control rate).
    pub steps_per_episode: usize,
    /// Discrete levels per action component, evenly spaced in ±`action_range_rad` (the
    /// paper: 11, in ±0.1 rad). At least 2. Default 11.
    pub action_levels: usize,
    /// Largest random action (rad per joint, in (0, 0.1], default 0.03). The paper's full
    /// ±0.1 rad, drawn afresh every control step, topples the gait within about 1 s, so the
    /// data would hold only falls; ±0.03 keeps the robot walking while it explores.
    pub action_range_rad: f64,
    /// Stage whose platform the data is collected on (`uphill`, `downhill`, `rotating`), or a
    /// list of them: episode k is collected on the (k mod n)-th, so that one model sees the
    /// platforms it will be used on. Default `uphill`.
    pub stage: CollectStages,
    /// Control steps each random action is held before the next is drawn (≥ 1; the
    /// paper draws afresh every step: 1). The CoP's lasting answer to an ankle offset
    /// takes a few steps, and its first answer has the other sign; data of one-step
    /// actions shows the model only the first, so a held action lets it see both.
    pub action_hold_steps: usize,
    /// The random actions are residuals on the stage's `feedback` baseline: the robot gets
    /// the baseline's action plus the random one, the dataset records the random one
    /// (`control::residual`), so the HGP models what a residual learner's action does. For
    /// `train.residual_on_feedback`; a departure from the paper (default false).
    pub residual_on_feedback: bool,
    /// The joints that get random actions (`JOINT_NAMES`); the others get 0. Default all
    /// ten (the paper). Fewer joints let a larger, held residual stand out of the gait's
    /// own CoP change without felling the robot (docs/results.md, "What a held residual
    /// does"); `fit-hgp` then searches only the joints the data varies. A pair name
    /// without its side (`AnklePitch`, one of [`PAIR_NAMES`]) names both legs' joint with
    /// one draw: the same offset on both, as the `feedback` baseline applies it.
    pub action_joints: Vec<String>,
    /// Hold each random action for a whole gait step: a new one is drawn where each step
    /// starts (the middle of the double support in which the feet swap roles) and held
    /// until the next. The gait-step model (`hgp.planner = "gait-step"`) learns from these
    /// steps. Needs `action_hold_steps = 1`. Default false (the paper: a draw every step).
    pub hold_per_gait_step: bool,
}

/// Names of the five joint pairs (both legs' joint of one name, `JOINT_NAMES` without the
/// side letter).
pub const PAIR_NAMES: [&str; 5] = [
    "HipRoll",
    "HipPitch",
    "KneePitch",
    "AnklePitch",
    "AnkleRoll",
];

/// The action components an `action_joints` entry names: one joint, or a pair's two.
pub fn joints_of(name: &str) -> Option<Vec<usize>> {
    let names = crate::task::layout::JOINT_NAMES;
    if let Some(i) = names.iter().position(|j| *j == name) {
        return Some(vec![i]);
    }
    let pair: Vec<usize> = (0..names.len())
        .filter(|&i| &names[i][1..] == name)
        .collect();
    (pair.len() == 2).then_some(pair)
}

/// The stages of `collect.stage`: one (written as a string) or several (a list).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CollectStages(pub Vec<Stage>);

impl CollectStages {
    /// The stage of episode `episode`.
    pub fn of_episode(&self, episode: usize) -> Stage {
        self.0[episode % self.0.len()]
    }

    /// The names joined by `+` (`uphill+downhill`), as the dataset's metadata records them.
    pub fn name(&self) -> String {
        self.0
            .iter()
            .map(|s| s.name())
            .collect::<Vec<_>>()
            .join("+")
    }
}

impl std::fmt::Display for CollectStages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl Serialize for CollectStages {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self.0.as_slice() {
            [one] => one.serialize(serializer),
            many => many.serialize(serializer),
        }
    }
}

impl<'de> Deserialize<'de> for CollectStages {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum OneOrMany {
            One(Stage),
            Many(Vec<Stage>),
        }
        let stages = match OneOrMany::deserialize(deserializer).map_err(|_| {
            serde::de::Error::custom(
                "expected a stage (`uphill`, `downhill`, `rotating`) or a list of them",
            )
        })? {
            OneOrMany::One(s) => vec![s],
            OneOrMany::Many(v) => v,
        };
        Ok(CollectStages(stages))
    }
}

/// Every joint: the paper's collection.
fn all_joints() -> Vec<String> {
    crate::task::layout::JOINT_NAMES
        .iter()
        .map(|j| j.to_string())
        .collect()
}

impl Default for CollectConfig {
    fn default() -> Self {
        CollectConfig {
            episodes: 200,
            steps_per_episode: 250,
            action_levels: 11,
            action_range_rad: 0.03,
            stage: CollectStages(vec![Stage::Uphill]),
            action_hold_steps: 1,
            residual_on_feedback: false,
            action_joints: all_joints(),
            hold_per_gait_step: false,
        }
    }
}

impl CollectConfig {
    /// Which action components get random values, in `JOINT_NAMES` order (unknown names are
    /// left out: [`CollectConfig::validate`] refuses them).
    pub fn varied_joints(&self) -> Vec<bool> {
        let mut varied = vec![false; crate::task::layout::JOINT_NAMES.len()];
        for joint in self.action_groups().into_iter().flatten() {
            varied[joint] = true;
        }
        varied
    }

    /// The action components of each draw, in `action_joints` order: one joint, or a pair.
    pub fn action_groups(&self) -> Vec<Vec<usize>> {
        self.action_joints
            .iter()
            .filter_map(|name| joints_of(name))
            .collect()
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let names = crate::task::layout::JOINT_NAMES;
        if self.action_joints.is_empty() {
            return Err(ConfigError::invalid(
                "collect.action_joints",
                format!("is empty: list at least one of {names:?}"),
            ));
        }
        let mut seen = vec![false; names.len()];
        for joint in &self.action_joints {
            let Some(components) = joints_of(joint) else {
                return Err(ConfigError::invalid(
                    "collect.action_joints",
                    format!(
                        "\"{joint}\" is not a joint: the joints are {names:?}, the pairs (both legs) {PAIR_NAMES:?}"
                    ),
                ));
            };
            for c in components {
                if seen[c] {
                    return Err(ConfigError::invalid(
                        "collect.action_joints",
                        format!("\"{joint}\" lists {} a second time", names[c]),
                    ));
                }
                seen[c] = true;
            }
        }
        if self.hold_per_gait_step && self.action_hold_steps != 1 {
            return Err(ConfigError::invalid(
                "collect.hold_per_gait_step",
                format!(
                    "holds each action for a gait step, so collect.action_hold_steps must be 1 (it is {})",
                    self.action_hold_steps
                ),
            ));
        }
        if self.stage.0.is_empty() {
            return Err(ConfigError::invalid(
                "collect.stage",
                "is an empty list: name at least one stage",
            ));
        }
        for (i, stage) in self.stage.0.iter().enumerate() {
            if self.stage.0[..i].contains(stage) {
                return Err(ConfigError::invalid(
                    "collect.stage",
                    format!("lists {stage} twice"),
                ));
            }
        }
        if self.episodes == 0 {
            return Err(ConfigError::invalid(
                "collect.episodes",
                "must be at least 1 (the paper collects 800)",
            ));
        }
        if u32::try_from(self.episodes).is_err() {
            return Err(ConfigError::invalid(
                "collect.episodes",
                format!("{} is more than {}", self.episodes, u32::MAX),
            ));
        }
        if self.steps_per_episode == 0 || u32::try_from(self.steps_per_episode).is_err() {
            return Err(ConfigError::invalid(
                "collect.steps_per_episode",
                format!(
                    "{} must be between 1 and {}",
                    self.steps_per_episode,
                    u32::MAX
                ),
            ));
        }
        if self.action_levels < 2 {
            return Err(ConfigError::invalid(
                "collect.action_levels",
                format!(
                    "{} must be at least 2 (the paper uses 11)",
                    self.action_levels
                ),
            ));
        }
        if self.action_hold_steps == 0 || self.action_hold_steps > self.steps_per_episode {
            return Err(ConfigError::invalid(
                "collect.action_hold_steps",
                format!(
                    "{} must lie in [1, collect.steps_per_episode = {}]",
                    self.action_hold_steps, self.steps_per_episode
                ),
            ));
        }
        let bound = crate::task::layout::ACTION_BOUND_RAD;
        if !(self.action_range_rad > 0.0 && self.action_range_rad <= bound) {
            return Err(ConfigError::invalid(
                "collect.action_range_rad",
                format!("{} must lie in (0, {bound}] rad", self.action_range_rad),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_section_is_valid_and_bad_values_name_their_key() {
        CollectConfig::default().validate().unwrap();
        for (c, key) in [
            (
                CollectConfig {
                    episodes: 0,
                    ..Default::default()
                },
                "collect.episodes",
            ),
            (
                CollectConfig {
                    steps_per_episode: 0,
                    ..Default::default()
                },
                "collect.steps_per_episode",
            ),
            (
                CollectConfig {
                    action_levels: 1,
                    ..Default::default()
                },
                "collect.action_levels",
            ),
            (
                CollectConfig {
                    action_joints: vec![],
                    ..Default::default()
                },
                "collect.action_joints",
            ),
            (
                CollectConfig {
                    action_joints: vec!["LAnklePitch".into(), "Nose".into()],
                    ..Default::default()
                },
                "collect.action_joints",
            ),
            (
                CollectConfig {
                    action_joints: vec!["LAnklePitch".into(), "LAnklePitch".into()],
                    ..Default::default()
                },
                "collect.action_joints",
            ),
            (
                CollectConfig {
                    action_hold_steps: 0,
                    ..Default::default()
                },
                "collect.action_hold_steps",
            ),
        ] {
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(key), "{err}");
        }
    }
}
