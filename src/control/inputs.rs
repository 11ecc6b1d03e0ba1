//! What a learner sees: the balance task's 12-d state (the paper's: CoP and joint angles),
//! optionally followed by extras from the same instant's [`StepInfo`]
//! (`train.observation_extras`). The extras are a named departure from the paper:
//!
//! - `gait-phase` (2): sin and cos of the gait's two-step cycle. The state alone does not
//!   say where in the step the robot is, and the CoP's response to an action depends on it.
//! - `support-foot` (1): +1 on the left foot, −1 on the right.
//! - `swing-load` (1): the swing foot's share of the FSR load, which tells physical single
//!   support (the steps the reward counts) from double support.
//! - `offset` (10): the offset the action holds on each joint. In the `accumulated`
//!   action mode the offset is state the policy builds up; without it the policy cannot
//!   see how far it has already leaned.
//!
//! - `cop-error-sum` (2): Σ of the CoP error over the physical single-support steps since
//!   reset, the memory the `feedback` baseline integrates: with it, the actor can
//!   represent that controller (a gain times the sum) and improve on it.
//! - `platform-tilt` (2): the platform's pitch and roll as the robot senses them (rad, with
//!   `task.tilt_noise_rad` of noise; `StepInfo::sensed_tilt_rad`): the inertial unit on
//!   the real NAO, with the leg encoders, gives the support foot's attitude. The paper's
//!   state does not say which slope the robot stands on; trained on one slope, a policy
//!   then cannot tell another from it.
//!
//! - `support-frame` (0): not an input but a frame. The learner sees the state in the
//!   support foot's frame and acts in it: the support leg's five joints first, the swing
//!   leg's second, with the roll joints, the CoP's y and the platform's roll mirrored
//!   (negated) while the right foot supports ([`mirror_joints`]); its action is mirrored
//!   back to the joints ([`LearnerInputs::to_joints`]). A policy then does on the right
//!   foot what it does on the left, so it has no left–right asymmetry to steer the gait
//!   with: 0.01 rad held on one hip, knee or ankle pitch turns the walk by 0.3–0.7 rad and
//!   4 of 9 walks off the 1 m platform's side (docs/results.md, "Robustness (Figures
//!   11–12)"), and the learners' residuals did that. The gait phase is then the phase
//!   within the step (0.5 added on the right foot), `support-foot` is always +1; not with
//!   `cop-error-sum` (a sum over both feet's frames has no mirror). `pretrain` fits
//!   `hrl`'s actor in this frame too: each action-table row on the right foot enters with
//!   its state and action mirrored (`pretrain::learner_frame`).
//!
//! The same [`LearnerInputs`] is applied when DDPG acts and learns, when its actor is
//! evaluated and when an actor file is rolled out (the file records its extras), so the
//! inputs a policy was trained on are the inputs it is run on.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::task::{Foot, StepInfo, ACTION_DIM, STATE_DIM};

/// One extra input group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationExtra {
    GaitPhase,
    SupportFoot,
    SwingLoad,
    Offset,
    CopErrorSum,
    PlatformTilt,
    SupportFrame,
}

impl ObservationExtra {
    pub const ALL: [ObservationExtra; 7] = [
        ObservationExtra::GaitPhase,
        ObservationExtra::SupportFoot,
        ObservationExtra::SwingLoad,
        ObservationExtra::Offset,
        ObservationExtra::CopErrorSum,
        ObservationExtra::PlatformTilt,
        ObservationExtra::SupportFrame,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ObservationExtra::GaitPhase => "gait-phase",
            ObservationExtra::SupportFoot => "support-foot",
            ObservationExtra::SwingLoad => "swing-load",
            ObservationExtra::Offset => "offset",
            ObservationExtra::CopErrorSum => "cop-error-sum",
            ObservationExtra::PlatformTilt => "platform-tilt",
            ObservationExtra::SupportFrame => "support-frame",
        }
    }

    /// Components this group adds.
    pub fn dim(self) -> usize {
        match self {
            ObservationExtra::GaitPhase
            | ObservationExtra::CopErrorSum
            | ObservationExtra::PlatformTilt => 2,
            ObservationExtra::SupportFoot | ObservationExtra::SwingLoad => 1,
            ObservationExtra::Offset => ACTION_DIM,
            ObservationExtra::SupportFrame => 0,
        }
    }

    /// Input names with units, in order.
    fn component_names(self) -> Vec<String> {
        match self {
            ObservationExtra::GaitPhase => vec!["gait_phase_sin".into(), "gait_phase_cos".into()],
            ObservationExtra::SupportFoot => vec!["support_foot_sign".into()],
            ObservationExtra::SwingLoad => vec!["swing_load_fraction".into()],
            ObservationExtra::Offset => crate::task::layout::JOINT_NAMES
                .iter()
                .map(|j| format!("offset_{j}_rad"))
                .collect(),
            ObservationExtra::CopErrorSum => {
                vec!["cop_error_sum_x_m".into(), "cop_error_sum_y_m".into()]
            }
            ObservationExtra::PlatformTilt => {
                vec!["sensed_pitch_rad".into(), "sensed_roll_rad".into()]
            }
            ObservationExtra::SupportFrame => Vec::new(),
        }
    }

    /// A fixed scaling for the input normaliser: (mean, std) per component, from each
    /// group's range (sin/cos in [−1, 1], a sign, a share in [0, 1], offsets of a few
    /// hundredths of a radian).
    fn scale(self) -> (f64, f64) {
        match self {
            ObservationExtra::GaitPhase => (0.0, 0.7),
            ObservationExtra::SupportFoot => (0.0, 1.0),
            ObservationExtra::SwingLoad => (0.2, 0.3),
            ObservationExtra::Offset => (0.0, 0.05),
            // 0.3 m: the sum at which the uphill feedback gain (0.32 rad per m·step) reaches
            // its 0.1 rad clamp.
            ObservationExtra::CopErrorSum => (0.0, 0.3),
            // 0.2 rad: about the steepest slope (12°) the gait walks on with ±0.1 rad.
            ObservationExtra::PlatformTilt => (0.0, 0.2),
            ObservationExtra::SupportFrame => (0.0, 1.0),
        }
    }

    /// Appends this group's components; `mirrored`: in the right support foot's mirrored
    /// frame (`support-frame`).
    fn push(self, info: &StepInfo, mirrored: bool, out: &mut Vec<f64>) {
        match self {
            ObservationExtra::GaitPhase => {
                let phase = info.gait_cycle_phase + if mirrored { 0.5 } else { 0.0 };
                let angle = std::f64::consts::TAU * phase;
                out.push(angle.sin());
                out.push(angle.cos());
            }
            ObservationExtra::SupportFoot => out.push(match info.support_foot {
                _ if mirrored => 1.0,
                Foot::Left => 1.0,
                Foot::Right => -1.0,
            }),
            ObservationExtra::SwingLoad => out.push(info.swing_load_fraction),
            ObservationExtra::Offset if mirrored => {
                out.extend_from_slice(&mirror_joints(&info.offset_rad))
            }
            ObservationExtra::Offset => out.extend_from_slice(&info.offset_rad),
            ObservationExtra::CopErrorSum => out.extend_from_slice(&info.cop_error_sum_m),
            ObservationExtra::PlatformTilt if mirrored => {
                out.extend_from_slice(&[info.sensed_tilt_rad[0], -info.sensed_tilt_rad[1]])
            }
            ObservationExtra::PlatformTilt => out.extend_from_slice(&info.sensed_tilt_rad),
            ObservationExtra::SupportFrame => {}
        }
    }
}

impl fmt::Display for ObservationExtra {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ObservationExtra {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ObservationExtra::ALL
            .into_iter()
            .find(|e| e.name() == s.trim())
            .ok_or_else(|| {
                format!(
                    "unknown observation extra {s:?} (expected one of: {})",
                    ObservationExtra::ALL.map(|e| e.name()).join(", ")
                )
            })
    }
}

/// The sagittal mirror of ten joint values (`JOINT_NAMES` order, left leg then right):
/// the legs swapped and the roll joints (hip and ankle roll) negated. It is its own
/// inverse.
pub fn mirror_joints(q: &[f64; ACTION_DIM]) -> [f64; ACTION_DIM] {
    const ROLL: [bool; 5] = [true, false, false, false, true];
    std::array::from_fn(|k| {
        let (leg, joint) = (k / 5, k % 5);
        let v = q[(1 - leg) * 5 + joint];
        if ROLL[joint] {
            -v
        } else {
            v
        }
    })
}

/// The inputs of a learner: the state, then its extras in the configured order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LearnerInputs {
    extras: Vec<ObservationExtra>,
}

impl LearnerInputs {
    /// Refuses a repeated group (it would only duplicate inputs).
    pub fn new(extras: &[ObservationExtra]) -> Result<LearnerInputs, String> {
        for (i, e) in extras.iter().enumerate() {
            if extras[..i].contains(e) {
                return Err(format!("observation extra {e} is listed twice"));
            }
        }
        if extras.contains(&ObservationExtra::SupportFrame)
            && extras.contains(&ObservationExtra::CopErrorSum)
        {
            return Err(
                "support-frame and cop-error-sum do not combine (a sum over both feet's \
                 frames has no mirror)"
                    .into(),
            );
        }
        Ok(LearnerInputs {
            extras: extras.to_vec(),
        })
    }

    /// The paper's inputs: the state alone.
    pub fn state_only() -> LearnerInputs {
        LearnerInputs::default()
    }

    pub fn extras(&self) -> &[ObservationExtra] {
        &self.extras
    }

    pub fn is_state_only(&self) -> bool {
        self.extras.is_empty()
    }

    /// Extra components beyond the state.
    pub fn extra_dim(&self) -> usize {
        self.extras.iter().map(|e| e.dim()).sum()
    }

    /// The learner's input dimension.
    pub fn dim(&self) -> usize {
        STATE_DIM + self.extra_dim()
    }

    /// The extras' input names with units, in order.
    pub fn extra_names(&self) -> Vec<String> {
        self.extras
            .iter()
            .flat_map(|e| e.component_names())
            .collect()
    }

    /// Normaliser (mean, std) of the extra components.
    pub fn extra_scale(&self) -> (Vec<f64>, Vec<f64>) {
        let mut mean = Vec::with_capacity(self.extra_dim());
        let mut std = Vec::with_capacity(self.extra_dim());
        for e in &self.extras {
            let (m, s) = e.scale();
            mean.extend(std::iter::repeat_n(m, e.dim()));
            std.extend(std::iter::repeat_n(s, e.dim()));
        }
        (mean, std)
    }

    /// Whether the learner sees and acts in the support foot's frame (`support-frame`)
    /// and the right foot supports now.
    fn mirrored(&self, info: &StepInfo) -> bool {
        info.support_foot == Foot::Right && self.extras.contains(&ObservationExtra::SupportFrame)
    }

    /// The learner's input at the instant of `observation` and `info`.
    pub fn input(&self, observation: &[f64], info: &StepInfo) -> Vec<f64> {
        let mut out = Vec::with_capacity(observation.len() + self.extra_dim());
        let mirrored = self.mirrored(info);
        if mirrored && observation.len() == STATE_DIM {
            let q: [f64; ACTION_DIM] = std::array::from_fn(|k| observation[2 + k]);
            out.push(observation[0]);
            out.push(-observation[1]);
            out.extend_from_slice(&mirror_joints(&q));
        } else {
            out.extend_from_slice(observation);
        }
        for e in &self.extras {
            e.push(info, mirrored, &mut out);
        }
        out
    }

    /// The joints' action (`JOINT_NAMES` order) of the learner's output `action` at the
    /// instant of `info`: the output itself, or its mirror while the right foot supports
    /// under `support-frame`.
    pub fn to_joints(&self, action: Vec<f64>, info: &StepInfo) -> Vec<f64> {
        if !self.mirrored(info) || action.len() != ACTION_DIM {
            return action;
        }
        let a: [f64; ACTION_DIM] = std::array::from_fn(|k| action[k]);
        mirror_joints(&a).to_vec()
    }

    /// The `observation_extras` metadata of an actor file ("" for the state alone).
    pub fn to_meta(&self) -> String {
        self.extras
            .iter()
            .map(|e| e.name())
            .collect::<Vec<_>>()
            .join(",")
    }

    /// Reads [`LearnerInputs::to_meta`] back (a missing entry: the state alone).
    pub fn from_meta(meta: Option<&str>) -> Result<LearnerInputs, String> {
        let extras = match meta.map(str::trim) {
            None | Some("") => Vec::new(),
            Some(list) => list
                .split(',')
                .map(str::parse)
                .collect::<Result<Vec<_>, _>>()?,
        };
        LearnerInputs::new(&extras)
    }
}

/// The metadata key of an actor file that names its extras.
pub const EXTRAS_META: &str = "observation_extras";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::SupportPhase;

    #[test]
    fn extras_follow_the_state_in_order_with_their_documented_values() {
        let info = StepInfo {
            phase: SupportPhase::Single,
            support_foot: Foot::Right,
            swing_load_fraction: 0.25,
            gait_cycle_phase: 0.75,
            offset_rad: [
                0.01, 0.02, 0.03, 0.04, 0.05, -0.01, -0.02, -0.03, -0.04, -0.05,
            ],
            ..StepInfo::standing(Foot::Right)
        };
        let state: Vec<f64> = (0..STATE_DIM).map(|i| i as f64).collect();
        let inputs = LearnerInputs::new(&ObservationExtra::ALL[..4]).unwrap();
        assert_eq!(inputs.dim(), STATE_DIM + 2 + 1 + 1 + 10);
        let x = inputs.input(&state, &info);
        assert_eq!(x.len(), inputs.dim());
        assert_eq!(&x[..STATE_DIM], &state[..]);
        // 0.75 of the cycle: angle 3π/2, sin −1, cos 0.
        assert!((x[12] + 1.0).abs() < 1e-15 && x[13].abs() < 1e-15);
        assert_eq!(x[14], -1.0);
        assert_eq!(x[15], 0.25);
        assert_eq!(&x[16..], &info.offset_rad[..]);
        assert_eq!(inputs.extra_names().len(), inputs.extra_dim());
        let (mean, std) = inputs.extra_scale();
        assert_eq!((mean.len(), std.len()), (14, 14));
        assert!(std.iter().all(|&s| s > 0.0));
        // The state alone is the paper's input.
        let paper = LearnerInputs::state_only();
        assert_eq!(paper.input(&state, &info), state);
        assert_eq!(paper.dim(), STATE_DIM);
    }

    #[test]
    fn the_cop_error_sum_follows_the_state_as_the_environment_reports_it() {
        let info = StepInfo {
            cop_error_sum_m: [-0.12, 0.03],
            ..StepInfo::standing(Foot::Left)
        };
        let state: Vec<f64> = (0..STATE_DIM).map(|i| i as f64).collect();
        let inputs = LearnerInputs::new(&[ObservationExtra::CopErrorSum]).unwrap();
        assert_eq!(inputs.input(&state, &info)[STATE_DIM..], [-0.12, 0.03]);
        assert_eq!(
            inputs.extra_names(),
            ["cop_error_sum_x_m", "cop_error_sum_y_m"]
        );
        assert_eq!(inputs.extra_scale(), (vec![0.0; 2], vec![0.3; 2]));
    }

    #[test]
    fn the_platform_tilt_follows_the_state_as_the_environment_senses_it() {
        let info = StepInfo {
            sensed_tilt_rad: [0.12, -0.01],
            ..StepInfo::standing(Foot::Left)
        };
        let state: Vec<f64> = (0..STATE_DIM).map(|i| i as f64).collect();
        let inputs = LearnerInputs::new(&[ObservationExtra::PlatformTilt]).unwrap();
        assert_eq!(inputs.input(&state, &info)[STATE_DIM..], [0.12, -0.01]);
        assert_eq!(
            inputs.extra_names(),
            ["sensed_pitch_rad", "sensed_roll_rad"]
        );
        assert_eq!(
            LearnerInputs::from_meta(Some("platform-tilt")).unwrap(),
            inputs
        );
    }

    #[test]
    fn the_support_frame_mirrors_the_right_foots_state_and_action_only() {
        let frame = LearnerInputs::new(&[
            ObservationExtra::SupportFrame,
            ObservationExtra::Offset,
            ObservationExtra::PlatformTilt,
            ObservationExtra::GaitPhase,
        ])
        .unwrap();
        assert_eq!(frame.dim(), STATE_DIM + 10 + 2 + 2);
        let state: Vec<f64> = (0..STATE_DIM).map(|i| 0.01 * (i + 1) as f64).collect();
        let offset = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
        let info = |foot| StepInfo {
            offset_rad: offset,
            sensed_tilt_rad: [0.05, 0.02],
            gait_cycle_phase: 0.6,
            ..StepInfo::standing(foot)
        };
        // Left support: the state and the extras as they are.
        let left = frame.input(&state, &info(Foot::Left));
        assert_eq!(&left[..STATE_DIM], &state[..]);
        assert_eq!(&left[STATE_DIM..STATE_DIM + 10], &offset[..]);
        // Right support: CoP y negated, legs swapped, rolls (hip 0/5, ankle 4/9) negated.
        let right = frame.input(&state, &info(Foot::Right));
        let s = &state;
        let expected = [
            s[0], -s[1], -s[7], s[8], s[9], s[10], -s[11], -s[2], s[3], s[4], s[5], -s[6],
        ];
        for (got, want) in right[..STATE_DIM].iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{right:?}");
        }
        assert_eq!(
            &right[STATE_DIM..STATE_DIM + 10],
            &[-0.6, 0.7, 0.8, 0.9, -1.0, -0.1, 0.2, 0.3, 0.4, -0.5]
        );
        assert_eq!(&right[STATE_DIM + 10..STATE_DIM + 12], &[0.05, -0.02]);
        // The phase within the step: 0.6 of the cycle on the right foot is 0.1 on the left.
        let angle = std::f64::consts::TAU * 1.1;
        assert!((right[STATE_DIM + 12] - angle.sin()).abs() < 1e-12);
        // The action goes back through the same mirror, and the mirror is an involution.
        let action: Vec<f64> = offset.to_vec();
        assert_eq!(frame.to_joints(action.clone(), &info(Foot::Left)), action);
        let back = frame.to_joints(action.clone(), &info(Foot::Right));
        assert_eq!(back, mirror_joints(&offset).to_vec());
        assert_eq!(mirror_joints(&mirror_joints(&offset)), offset);
        // Without the frame nothing is mirrored; with the CoP sum it is refused.
        let plain = LearnerInputs::new(&[ObservationExtra::Offset]).unwrap();
        assert_eq!(plain.to_joints(action.clone(), &info(Foot::Right)), action);
        assert!(LearnerInputs::new(&[
            ObservationExtra::SupportFrame,
            ObservationExtra::CopErrorSum
        ])
        .is_err());
        assert_eq!(
            LearnerInputs::from_meta(Some(&frame.to_meta())).unwrap(),
            frame
        );
    }

    #[test]
    fn metadata_round_trips_and_bad_lists_are_refused() {
        let inputs =
            LearnerInputs::new(&[ObservationExtra::Offset, ObservationExtra::GaitPhase]).unwrap();
        assert_eq!(inputs.to_meta(), "offset,gait-phase");
        assert_eq!(
            LearnerInputs::from_meta(Some(&inputs.to_meta())).unwrap(),
            inputs
        );
        assert!(LearnerInputs::from_meta(None).unwrap().is_state_only());
        assert!(LearnerInputs::from_meta(Some("")).unwrap().is_state_only());
        assert!(LearnerInputs::from_meta(Some("offset,phase"))
            .unwrap_err()
            .contains("unknown observation extra \"phase\""));
        assert!(
            LearnerInputs::new(&[ObservationExtra::Offset, ObservationExtra::Offset])
                .unwrap_err()
                .contains("listed twice")
        );
    }
}
