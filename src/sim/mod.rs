//! The simulated world on rapier: the NAO legs loaded from URDF as a multibody, the kinematic
//! platform, position servos, FSR and encoder sensors, centre of pressure, falls, and the
//! nominal gait. Knows nothing about learning.
//!
//! - [`joints`]: the controlled joints' names, the feet and the support phases.
//! - [`model`]: the URDF, parsed and checked once.
//! - [`world`]: physics stepping, platform motion, servos, raw sensors, falls.
//! - [`sensors`]: Gaussian noise on FSRs and encoders.
//! - [`cop`]: FSR positions and equations (1)–(4).
//! - [`kinematics`]: analytic leg inverse kinematics.
//! - [`gait`]: the nominal statically stable walk.

pub mod config;
pub mod cop;
pub mod gait;
pub mod joints;
pub mod kinematics;
pub mod model;
pub mod platform_spec;
pub mod sensors;
pub mod world;

pub use joints::{Foot, SupportPhase, JOINT_NAMES};
pub use platform_spec::{AxisMotion, PlatformSpec};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("robot model {origin}: {message}")]
    Urdf { origin: String, message: String },
    #[error("nominal gait: {0}")]
    Gait(String),
}
