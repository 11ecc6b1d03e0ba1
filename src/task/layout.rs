//! The state and action layout shared by every stage (docs/design.md section 2), and the per-step
//! info the environment reports. Datasets and weight files record these names so that a
//! mismatch is caught when an artifact is loaded.

use serde::{Deserialize, Serialize};

pub use crate::sim::joints::{Foot, SupportPhase, JOINT_NAMES};

/// 12-d state: measured CoP x, y in the support-foot frame, then the ten joint angles.
pub const STATE_DIM: usize = 12;
/// 10-d action: a change of the ten joint targets.
pub const ACTION_DIM: usize = JOINT_NAMES.len();
/// Each action component lies in [-ACTION_BOUND_RAD, ACTION_BOUND_RAD].
pub const ACTION_BOUND_RAD: f64 = 0.1;

/// State component names with units, in order.
pub fn state_names() -> Vec<String> {
    let mut names = vec!["cop_x_m".to_string(), "cop_y_m".to_string()];
    names.extend(JOINT_NAMES.iter().map(|j| format!("{j}_rad")));
    names
}

/// Action component names with units, in order.
pub fn action_names() -> Vec<String> {
    JOINT_NAMES.iter().map(|j| format!("d_{j}_rad")).collect()
}

/// Diagnostics of one control step of the balance task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Simulated time since reset (s).
    pub time_s: f64,
    pub phase: SupportPhase,
    /// The support foot (in double support, the foot that landed last).
    pub support_foot: Foot,
    /// Measured CoP in the support-foot frame (m).
    pub measured_cop_m: [f64; 2],
    /// Desired CoP in the support-foot frame (m).
    pub desired_cop_m: [f64; 2],
    /// Euclidean distance between measured and desired CoP (m).
    pub cop_error_m: f64,
    /// The swing (non-support) foot's share of the summed FSR load (0 when nothing is
    /// loaded).
    pub swing_load_fraction: f64,
    /// Gait-clock single support with the swing foot (almost) unloaded: the steps the
    /// metric and the reward count (`task::target`).
    pub physical_single_support: bool,
    /// Distance walked along the platform's x axis since reset (m).
    pub distance_m: f64,
    /// Platform pitch (about y) and roll (about x) at this step (rad).
    pub platform_pitch_rad: f64,
    pub platform_roll_rad: f64,
    /// The robot fell at this step.
    pub fell: bool,
    /// Where the gait is in its two-step cycle, in [0, 1): 0 at the start of a left-support
    /// step, 0.5 at the start of a right-support one (0 before the walk starts).
    #[serde(default)]
    pub gait_cycle_phase: f64,
    /// The offset the action holds on each joint target at this step (rad,
    /// `JOINT_NAMES` order; `task.action_mode` says how actions build it).
    #[serde(default)]
    pub offset_rad: [f64; ACTION_DIM],
    /// Σ of (measured − desired CoP) over the physical single-support steps since reset,
    /// this one included (m): what the `feedback` baseline's integrator holds, before gains.
    #[serde(default)]
    pub cop_error_sum_m: [f64; 2],
    /// The platform's (pitch, roll) as the robot senses it (rad): the true angles plus
    /// Gaussian noise of `task.tilt_noise_rad` (`task::env`).
    #[serde(default)]
    pub sensed_tilt_rad: [f64; 2],
    /// The torso's heading in the platform frame (rad, positive to the left): 0 walking
    /// straight along the platform.
    #[serde(default)]
    pub heading_rad: f64,
}

/// Which half of the two-step gait cycle `gait_cycle_phase` lies in: false in a
/// left-support step (and before the walk), true in a right-support one. A gait step starts
/// where this changes, in the middle of the double support in which the feet swap roles.
pub fn gait_step_half(gait_cycle_phase: f64) -> bool {
    gait_cycle_phase >= 0.5
}

impl StepInfo {
    /// The info of a robot standing still at t = 0 on `foot`, nothing measured yet.
    pub fn standing(foot: Foot) -> StepInfo {
        StepInfo {
            time_s: 0.0,
            phase: SupportPhase::Double,
            support_foot: foot,
            measured_cop_m: [0.0; 2],
            desired_cop_m: [0.0; 2],
            cop_error_m: 0.0,
            swing_load_fraction: 0.0,
            physical_single_support: false,
            distance_m: 0.0,
            platform_pitch_rad: 0.0,
            platform_roll_rad: 0.0,
            fell: false,
            gait_cycle_phase: 0.0,
            offset_rad: [0.0; ACTION_DIM],
            cop_error_sum_m: [0.0; 2],
            sensed_tilt_rad: [0.0; 2],
            heading_rad: 0.0,
        }
    }
}
