//! The robot's names the rest of the code shares: its ten controlled leg joints, in the
//! order every state, action and artifact uses, and its feet and support phases.

use serde::{Deserialize, Serialize};

/// The ten controlled joints, in state and action order.
pub const JOINT_NAMES: [&str; 10] = [
    "LHipRoll",
    "LHipPitch",
    "LKneePitch",
    "LAnklePitch",
    "LAnkleRoll",
    "RHipRoll",
    "RHipPitch",
    "RKneePitch",
    "RAnklePitch",
    "RAnkleRoll",
];

/// Which foot carries the robot (the frame the CoP is measured in).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    Left,
    Right,
}

/// The gait phase at a control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SupportPhase {
    Double,
    Single,
}
