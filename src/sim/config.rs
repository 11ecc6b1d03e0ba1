//! Simulator and nominal-gait config sections (`[sim]`, `[gait]`): rates, solver, servos,
//! sensor noise, platform size, start position, fall thresholds; gait step length, period,
//! foot lift and sway. Every field documents its unit and default.

use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;

/// `[sim]`: the physics world.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics rate (Hz, default 100). With 8 Gauss-Seidel iterations, 100 Hz stands,
    /// walks and fails like 200 Hz with 4 (same falls and distances, CoP errors within
    /// 0.15 cm over the six platforms of `naohrl rollout`, 5–10 episodes each) at half
    /// the cost; 100 Hz with 4 iterations falls on flat. Accepted range: 50–5000 Hz.
    pub physics_hz: f64,
    /// Control rate (Hz, default 50): one `step(action)` per control period. Accepted
    /// range: 1–1000 Hz.
    pub control_hz: f64,
    /// Solver iterations (substeps) per physics step (default 1). Each one rebuilds and
    /// factors the multibody's mass matrix, most of the step's cost: at 200 Hz, 1 substep
    /// with 4 Gauss-Seidel iterations walked as well as 4 substeps (`naohrl rollout`) at
    /// about three times the speed (`naohrl bench sim`).
    pub solver_iterations: usize,
    /// Projected Gauss-Seidel iterations inside each solver iteration (default 8).
    pub pgs_iterations: usize,
    /// Position-servo stiffness (N·m/rad, default 100).
    pub servo_kp: f64,
    /// Position-servo damping (N·m·s/rad, default 1).
    pub servo_kd: f64,
    /// Reflected rotor inertia per joint (kg·m², default 0.005): removes jitter.
    pub armature: f64,
    /// Sole/platform friction coefficient (default 0.8).
    pub friction: f64,
    /// Platform size along x (length), y (width) and thickness (m; default 2.0, 1.0, 0.04).
    pub platform_length_m: f64,
    pub platform_width_m: f64,
    pub platform_thickness_m: f64,
    /// Start position of the robot (midpoint of the ankles) along the platform, measured
    /// from its rear edge (m): drawn uniformly in [min, max] at each reset (default 0.12,
    /// 0.20).
    pub start_x_min_m: f64,
    pub start_x_max_m: f64,
    /// Standard deviation of the FSR noise (N, default 0.1), added to every reading.
    pub fsr_noise_n: f64,
    /// Standard deviation of the joint-encoder noise (rad, default 0.0017 ≈ 0.1°).
    pub encoder_noise_rad: f64,
    /// A fall: the torso tilts more than this from the platform normal (deg, default 45).
    pub fall_tilt_deg: f64,
    /// A fall: the torso origin drops below this height above the platform surface (m,
    /// default 0.2; standing is about 0.31).
    pub fall_height_m: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            physics_hz: 100.0,
            control_hz: 50.0,
            solver_iterations: 1,
            pgs_iterations: 8,
            servo_kp: 100.0,
            servo_kd: 1.0,
            armature: 0.005,
            friction: 0.8,
            platform_length_m: 2.0,
            platform_width_m: 1.0,
            platform_thickness_m: 0.04,
            start_x_min_m: 0.12,
            start_x_max_m: 0.20,
            fsr_noise_n: 0.1,
            encoder_noise_rad: 0.0017,
            fall_tilt_deg: 45.0,
            fall_height_m: 0.2,
        }
    }
}

fn positive(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("{value} must be a positive finite number"),
        ))
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("{value} must be a finite number >= 0"),
        ))
    }
}

/// Accepted physics rates (Hz): below, a step is too long for stable contacts; above, an
/// episode crawls (100 Hz runs a 34 s episode in 0.33 s here, so 1e5 Hz would take about
/// 6 min per episode and 1e9 Hz weeks, with no output meanwhile).
pub const PHYSICS_HZ_RANGE: (f64, f64) = (50.0, 5000.0);
/// Accepted control rates (Hz).
pub const CONTROL_HZ_RANGE: (f64, f64) = (1.0, 1000.0);

fn within(key: &str, value: f64, (lo, hi): (f64, f64)) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("{value} Hz is outside the supported range [{lo}, {hi}] Hz"),
        ))
    }
}

impl SimConfig {
    /// Physics substeps per control step.
    pub fn substeps(&self) -> usize {
        (self.physics_hz / self.control_hz).round() as usize
    }

    pub fn physics_dt_s(&self) -> f64 {
        1.0 / self.physics_hz
    }

    pub fn control_dt_s(&self) -> f64 {
        self.substeps() as f64 / self.physics_hz
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("sim.physics_hz", self.physics_hz)?;
        positive("sim.control_hz", self.control_hz)?;
        within("sim.physics_hz", self.physics_hz, PHYSICS_HZ_RANGE)?;
        within("sim.control_hz", self.control_hz, CONTROL_HZ_RANGE)?;
        if self.control_hz > self.physics_hz {
            return Err(ConfigError::invalid(
                "sim.control_hz",
                format!(
                    "{} Hz is above sim.physics_hz = {} Hz",
                    self.control_hz, self.physics_hz
                ),
            ));
        }
        let ratio = self.physics_hz / self.control_hz;
        if (ratio - ratio.round()).abs() > 1e-9 {
            return Err(ConfigError::invalid(
                "sim.control_hz",
                format!(
                    "sim.physics_hz / sim.control_hz = {ratio} must be a whole number of substeps"
                ),
            ));
        }
        if self.solver_iterations == 0 {
            return Err(ConfigError::invalid(
                "sim.solver_iterations",
                "must be at least 1",
            ));
        }
        if self.pgs_iterations == 0 {
            return Err(ConfigError::invalid(
                "sim.pgs_iterations",
                "must be at least 1",
            ));
        }
        positive("sim.servo_kp", self.servo_kp)?;
        non_negative("sim.servo_kd", self.servo_kd)?;
        non_negative("sim.armature", self.armature)?;
        non_negative("sim.friction", self.friction)?;
        positive("sim.platform_length_m", self.platform_length_m)?;
        positive("sim.platform_width_m", self.platform_width_m)?;
        positive("sim.platform_thickness_m", self.platform_thickness_m)?;
        non_negative("sim.start_x_min_m", self.start_x_min_m)?;
        non_negative("sim.start_x_max_m", self.start_x_max_m)?;
        if self.start_x_min_m > self.start_x_max_m || self.start_x_max_m >= self.platform_length_m {
            return Err(ConfigError::invalid(
                "sim.start_x_max_m",
                format!(
                    "start range [{}, {}] m must be ordered and lie on the {} m platform",
                    self.start_x_min_m, self.start_x_max_m, self.platform_length_m
                ),
            ));
        }
        non_negative("sim.fsr_noise_n", self.fsr_noise_n)?;
        non_negative("sim.encoder_noise_rad", self.encoder_noise_rad)?;
        positive("sim.fall_tilt_deg", self.fall_tilt_deg)?;
        positive("sim.fall_height_m", self.fall_height_m)?;
        Ok(())
    }
}

/// `[gait]`: the nominal walk (a statically stable, periodic gait, see `sim::gait`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Forward distance per step (m, default 0.06): each swing lands this far ahead of
    /// the support foot.
    pub step_length_m: f64,
    /// Duration of one step: double support plus single support (s, default 1.0). With
    /// 0.8 s the gait walks but falls under ±0.02 rad of random joint offsets; with 1.0 s
    /// and the lower hips it takes ±0.03 rad, the margin exploration needs.
    pub step_period_s: f64,
    /// Fraction of the step spent in double support, shifting the weight (default 0.4).
    pub double_support_fraction: f64,
    /// Peak height of the swing foot above the platform (m, default 0.02).
    pub foot_lift_m: f64,
    /// Amplitude of the hips' sideways sway toward the support foot (m, default 0.055).
    pub sway_m: f64,
    /// Height of the hip joints above the sole plane (m, default 0.215; straight legs
    /// are 0.248).
    pub hip_height_m: f64,
    /// Hips ahead of the ankles in standing (m, default 0.015): puts the CoM over the
    /// sensors' middle.
    pub hip_forward_m: f64,
    /// Standing still before the first step (s, default 0.4).
    pub start_delay_s: f64,
    /// Slope following (rad/rad, default 0: off, the paper's gait). **A departure from the
    /// paper**, whose nominal gait is the flat-ground walk that the learner adapts: with a
    /// gain k > 0 the gait reads the sensed platform pitch p (the inertial unit) and turns
    /// the upper body by θ = k·p (clamped to the steepest angle, up to ±35°, at which the
    /// legs reach the whole cycle) from the platform's normal toward gravity's vertical: the
    /// torso pitches by θ relative to the platform and the hips move about
    /// `hip_height_m`·sin θ along it (uphill when climbing; `slope_shift_fraction`,
    /// `slope_lower_fraction`), while the feet still step along the platform with the soles
    /// flat on it. The pitch is filtered (0.5 s) in the environment, and each episode
    /// starts standing in the slope's pose. At k = 1 the torso is upright and the hips sit
    /// straight above the support foot along gravity. Measured (probe, 3 seeds): the
    /// nominal gait walks every slope from 33° down to 17° up without a fall and lowers the
    /// single-support CoP error at ±7° (3.1 → 1.6 cm up, 1.9 → 1.5 cm down); at 28° up it
    /// still falls (with `slope_shift_fraction` = 0.6 after 0.3–0.8 m). Why: the paper's gait keeps the torso parallel to the
    /// platform and the hips over the feet along its normal, so on a steep slope the centre
    /// of mass projects far behind (uphill) or ahead (downhill) of the support foot, and
    /// leaning by the ±0.1 rad ankle offsets cannot bring it back: nothing walked 17° or
    /// steeper, where the paper reports 28° up and 33° down (issue #31). Accepted: [0, 1.5].
    pub slope_follow_per_rad: f64,
    /// With slope following: how far the hips move along the platform, as a fraction of
    /// `hip_height_m`·sin θ (default 1: straight above the flat gait's point along
    /// gravity; 0: the torso turns alone). Accepted: [0, 2].
    pub slope_shift_fraction: f64,
    /// With slope following: how much the hips come down, λ: their height above their
    /// ground point along gravity is `hip_height_m`·(1 − λ(1 − cos θ)) (default 0: full
    /// height, which keeps the knees as bent as on flat ground and the ankles within their
    /// dorsiflexion limit, -1.19 rad; 1: `hip_height_m`·cos θ, which keeps the trailing leg
    /// in reach up to 35° uphill, but at 28° uphill bends the knees so far that the ankles
    /// hit their limit and the robot slides off backwards, and at 33° downhill drops the
    /// torso below `sim.fall_height_m` within 3 s; with 0 the follow angle stops where the
    /// legs no longer reach, see `NominalGait::follow_range_rad`). Accepted: [0, 1].
    pub slope_lower_fraction: f64,
}

impl Default for GaitConfig {
    fn default() -> Self {
        GaitConfig {
            step_length_m: 0.06,
            step_period_s: 1.0,
            double_support_fraction: 0.4,
            foot_lift_m: 0.02,
            sway_m: 0.055,
            hip_height_m: 0.215,
            hip_forward_m: 0.015,
            start_delay_s: 0.4,
            slope_follow_per_rad: 0.0,
            slope_shift_fraction: 1.0,
            slope_lower_fraction: 0.0,
        }
    }
}

impl GaitConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative("gait.step_length_m", self.step_length_m)?;
        positive("gait.step_period_s", self.step_period_s)?;
        if !(self.double_support_fraction > 0.0 && self.double_support_fraction < 1.0) {
            return Err(ConfigError::invalid(
                "gait.double_support_fraction",
                format!("{} must lie in (0, 1)", self.double_support_fraction),
            ));
        }
        non_negative("gait.foot_lift_m", self.foot_lift_m)?;
        non_negative("gait.sway_m", self.sway_m)?;
        positive("gait.hip_height_m", self.hip_height_m)?;
        if !self.hip_forward_m.is_finite() {
            return Err(ConfigError::invalid("gait.hip_forward_m", "must be finite"));
        }
        non_negative("gait.start_delay_s", self.start_delay_s)?;
        if !(self.slope_follow_per_rad.is_finite()
            && (0.0..=1.5).contains(&self.slope_follow_per_rad))
        {
            return Err(ConfigError::invalid(
                "gait.slope_follow_per_rad",
                format!("{} must be in [0, 1.5] rad/rad", self.slope_follow_per_rad),
            ));
        }
        if !(self.slope_shift_fraction.is_finite()
            && (0.0..=2.0).contains(&self.slope_shift_fraction))
        {
            return Err(ConfigError::invalid(
                "gait.slope_shift_fraction",
                format!("{} must be in [0, 2]", self.slope_shift_fraction),
            ));
        }
        if !(self.slope_lower_fraction.is_finite()
            && (0.0..=1.0).contains(&self.slope_lower_fraction))
        {
            return Err(ConfigError::invalid(
                "gait.slope_lower_fraction",
                format!("{} must be in [0, 1]", self.slope_lower_fraction),
            ));
        }
        if self.step_length_m > 0.1 || self.hip_height_m > 0.245 || self.sway_m > 0.08 {
            return Err(ConfigError::invalid(
                "gait",
                "the leg cannot reach: keep step_length_m <= 0.1, hip_height_m <= 0.245, sway_m <= 0.08",
            ));
        }
        Ok(())
    }
}
