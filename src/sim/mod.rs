//! The simulated world on rapier: the NAO legs loaded from URDF as a multibody, the kinematic
//! platform, position servos, FSR and encoder sensors, centre of pressure, falls, and the
//! nominal gait. Knows nothing about learning.

pub mod config;
pub mod platform_spec;

pub use platform_spec::{AxisMotion, PlatformSpec};
