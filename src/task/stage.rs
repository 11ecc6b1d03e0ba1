//! The paper's three stages and the platform each one runs on (`[stages]`).

use serde::{Deserialize, Serialize};

use crate::sim::platform_spec::PlatformSpec;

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
