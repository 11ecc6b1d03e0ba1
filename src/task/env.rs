//! The balance environment (docs/design.md section 2): NAO walking its nominal gait on the
//! platform, corrected by the action. One `step` is one control period (physics substeps
//! at `sim.physics_hz`, the gait's targets re-evaluated at every substep).
//!
//! - Observation (12): measured CoP x, y (m) in the support foot's ankle frame (noisy
//!   FSRs, equations (1)–(4); held at its last value while no foot is loaded), then the
//!   ten noisy encoder angles in `JOINT_NAMES` order.
//! - Action (10): Δq, clipped to ±0.1 rad (`per-step`: to ±`task.offset_limit_rad`, the
//!   paper's 0.1 by default), combined with the gait per
//!   [`ActionMode`](crate::task::config::ActionMode).
//! - Reward: [`crate::task::reward`] (fall, physical single support, other steps).
//! - `terminated` on a fall; `truncated` at the platform's end or the time limit.
//! - Desired CoP and physical single support: [`crate::task::target`]. The ankle frame's
//!   origin is the ankle; the desired point is near the sensor centre, (0.020, ±0.0044) m.
//! - A sinusoidal platform starts its cycle at phase 0 or at a phase drawn from the
//!   episode's seed (`task.platform_phase`); the platform's pitch (a sinusoid's
//!   amplitude) may be spread around the configured one per episode
//!   (`task.platform_spread_deg`, drawn from the episode's seed).
//! - The sensed platform tilt (`StepInfo::sensed_tilt_rad`): the platform's pitch and roll
//!   plus Gaussian noise (`task.tilt_noise_rad`) from a stream of its own, so that turning
//!   it on changes no other reading.
//! - The heading hold (`task.heading_hold_rad_per_rad`, off by default): the ankle pitches
//!   pitched apart against the torso's mean heading over the last gait step, which turns
//!   the walk back on every slope (docs/results.md, "The gait holds its heading").

use crate::config_error::ConfigError;
use crate::env::check_action;
use crate::env::{Env, EnvError, Step};
use crate::seeding::rng_for;
use crate::sim::config::{GaitConfig, SimConfig};
use crate::sim::cop;
use crate::sim::gait::{GaitSample, NominalGait};
use crate::sim::model::RobotModel;
use crate::sim::sensors::Sensors;
use crate::sim::world::{FallReason, World};
use crate::sim::{PlatformSpec, SimError};
#[cfg(test)]
use crate::task::config::ActionMode;
use crate::task::config::{PlatformPhase, TaskConfig};
use crate::task::layout::{ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};
use crate::task::target::{desired_cop_m, is_physical_single_support, swing_load_fraction};
use crate::task::{Foot, StepInfo};
use rand::RngExt;

#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EpisodeEnd {
    /// The robot fell (`terminated`).
    Fall,
    /// The front toe reached the platform's end (`truncated`).
    EndOfPlatform,
    /// The time limit (`truncated`).
    TimeLimit,
}

/// Streams under an episode's seed.
const STREAM_START: u64 = 0;
const STREAM_NOISE: u64 = 1;
const STREAM_PLATFORM_PHASE: u64 = 2;
const STREAM_PLATFORM_SPREAD: u64 = 3;
const STREAM_TILT_NOISE: u64 = 4;

/// Time constant of the filter on the sensed pitch that the slope-following gait follows
/// (s; `gait.slope_follow_per_rad`).
const FOLLOW_FILTER_S: f64 = 0.5;

/// `JOINT_NAMES` indices of the left and right ankle pitch (the heading hold's joints).
const ANKLE_PITCH: [usize; 2] = [3, 8];
#[cfg(test)]
const ANKLE_ROLL: [usize; 2] = [4, 9];

/// NAO walking its nominal gait on the platform, corrected by the action.
pub struct BalanceEnv {
    sim: SimConfig,
    task: TaskConfig,
    model: RobotModel,
    gait: NominalGait,
    platform: PlatformSpec,
    /// This episode's platform: `platform` with the spread's draw (`task.platform_spread_deg`).
    episode_platform: PlatformSpec,
    world: World,
    sensors: Sensors,
    /// The sensed tilt's noise (`task.tilt_noise_rad`), reseeded at every reset.
    tilt_rng: crate::seeding::Rng,
    /// `task.action_clip_rad()` (resolved once: `step` is the hot path).
    action_clip_rad: f64,
    substeps: usize,
    offset: [f64; ACTION_DIM],
    /// The heading hold's ankle pitch (rad, + on the left ankle, − on the right;
    /// `task.heading_hold_rad_per_rad`),
    /// set at each gait step's start from the mean heading over the step before: the
    /// torso yaws back and forth within a step, which a hold set at every control step
    /// would follow (on flat ground, gain 1: the CoP error 0.0128 -> 0.0169 m).
    heading_hold_rad: f64,
    /// (Σ heading, control steps, gait step index) over the current gait step.
    heading_window: (f64, usize, usize),
    observation: [f64; STATE_DIM],
    measured_cop: [f64; 2],
    /// Σ (measured − desired CoP) over the physical single-support steps since reset (m).
    cop_error_sum: [f64; 2],
    fsr: [[f64; 4]; 2],
    gait_now: GaitSample,
    /// The platform pitch the gait follows (`gait.slope_follow_per_rad`; unused when 0): the
    /// sensed pitch (`StepInfo::sensed_tilt_rad`) filtered over `FOLLOW_FILTER_S`, from the
    /// platform's pitch at reset (the robot stands on the slope in the slope's pose).
    follow_pitch_rad: f64,
    start_position_m: f64,
    info: StepInfo,
    fall: Option<FallReason>,
    end: Option<EpisodeEnd>,
    done: bool,
}

/// `platform` with a pitch spread of ±`spread_deg` drawn from `rng` (`task.platform_spread_deg`):
/// [`shifted_platform`] by a uniform draw in [−spread, +spread]. No draw is made when the
/// spread is 0, so the platform is then exactly `platform`.
pub fn spread_platform(
    platform: PlatformSpec,
    spread_deg: f64,
    rng: &mut crate::seeding::Rng,
) -> PlatformSpec {
    if spread_deg <= 0.0 {
        return platform;
    }
    shifted_platform(platform, rng.random_range(-spread_deg..=spread_deg))
}

/// `platform` made steeper by `offset_deg` (less steep when negative): a static pitch θ
/// becomes sign(θ)·(|θ| + offset) (an uphill slope stays uphill, a downhill one downhill;
/// flat counts as uphill), a sinusoid's amplitude A becomes max(0, A + offset).
pub fn shifted_platform(platform: PlatformSpec, offset_deg: f64) -> PlatformSpec {
    use crate::sim::platform_spec::AxisMotion;
    let u = offset_deg;
    let pitch = match platform.pitch {
        AxisMotion::Static { angle_deg } => AxisMotion::Static {
            angle_deg: if angle_deg < 0.0 {
                angle_deg - u
            } else {
                angle_deg + u
            },
        },
        AxisMotion::Sine {
            amplitude_deg,
            frequency_hz,
        } => AxisMotion::Sine {
            amplitude_deg: (amplitude_deg + u).max(0.0),
            frequency_hz,
        },
    };
    PlatformSpec { pitch, ..platform }
}

fn other(foot: Foot) -> Foot {
    match foot {
        Foot::Left => Foot::Right,
        Foot::Right => Foot::Left,
    }
}

/// What a balance environment is built from (`[sim]`, `[gait]`, `[task]`): the one way
/// every stage and command makes one.
#[derive(Debug, Clone, Copy)]
pub struct EnvSpec<'a> {
    pub sim: &'a SimConfig,
    pub gait: &'a GaitConfig,
    pub task: &'a TaskConfig,
}

impl EnvSpec<'_> {
    /// A fresh environment on `platform`.
    pub fn make(&self, platform: PlatformSpec) -> Result<BalanceEnv, TaskError> {
        BalanceEnv::new(self.sim, self.gait, self.task, platform)
    }
}

impl BalanceEnv {
    pub fn new(
        sim: &SimConfig,
        gait: &GaitConfig,
        task: &TaskConfig,
        platform: PlatformSpec,
    ) -> Result<BalanceEnv, TaskError> {
        sim.validate()?;
        gait.validate()?;
        task.validate()?;
        let model = RobotModel::nao()?;
        let gait = NominalGait::new(gait)?;
        let first = gait.sample(0.0)?;
        let world = World::new(&model, sim, platform, sim.start_x_min_m, &first.q)?;
        let mut env = BalanceEnv {
            sim: sim.clone(),
            task: task.clone(),
            model,
            gait,
            platform,
            episode_platform: platform,
            world,
            sensors: Sensors::new(rng_for(0, &[STREAM_NOISE]), 0.0, 0.0),
            tilt_rng: rng_for(0, &[STREAM_TILT_NOISE]),
            action_clip_rad: task.action_clip_rad(),
            substeps: sim.substeps(),
            offset: [0.0; ACTION_DIM],
            heading_hold_rad: 0.0,
            heading_window: (0.0, 0, 0),
            observation: [0.0; STATE_DIM],
            measured_cop: [0.0; 2],
            cop_error_sum: [0.0; 2],
            fsr: [[0.0; 4]; 2],
            gait_now: first,
            follow_pitch_rad: 0.0,
            start_position_m: 0.0,
            info: StepInfo::standing(Foot::Left),
            fall: None,
            end: None,
            done: false,
        };
        env.reset(0);
        Ok(env)
    }

    /// The platform of the next episodes (takes effect at the next `reset`).
    pub fn set_platform(&mut self, platform: PlatformSpec) {
        self.platform = platform;
    }

    pub fn platform(&self) -> PlatformSpec {
        self.platform
    }

    /// The platform of the current episode: [`BalanceEnv::platform`] with this episode's
    /// draw of `task.platform_spread_deg` (the same when the spread is 0).
    pub fn episode_platform(&self) -> PlatformSpec {
        self.episode_platform
    }

    /// The simulated world (for recordings and diagnostics).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The info of the last step (or of the reset).
    pub fn info(&self) -> &StepInfo {
        &self.info
    }

    /// The noisy FSR readings of the last step (N), left then right, sensors in
    /// `sim::cop::FSR_LEFT` order.
    pub fn fsr_readings(&self) -> &[[f64; 4]; 2] {
        &self.fsr
    }

    /// Why the episode ended in a fall, if it did.
    pub fn fall_reason(&self) -> Option<FallReason> {
        self.fall
    }

    /// How the episode ended (`None` while it runs).
    pub fn end(&self) -> Option<EpisodeEnd> {
        self.end
    }

    /// The nominal gait's current joint targets (without the action).
    pub fn gait_targets(&self) -> &[f64; 10] {
        &self.gait_now.q
    }

    /// Control period (s).
    pub fn control_dt_s(&self) -> f64 {
        self.sim.control_dt_s()
    }

    fn targets_at(&self, t_s: f64) -> Result<[f64; 10], EnvError> {
        let g = self
            .gait
            .sample_on_slope(t_s, self.follow_pitch_rad)
            .map_err(|e| EnvError::Simulation(e.to_string()))?;
        let mut q = g.q;
        for k in 0..10 {
            q[k] += self.offset[k];
        }
        q[ANKLE_PITCH[0]] += self.heading_hold_rad;
        q[ANKLE_PITCH[1]] -= self.heading_hold_rad;
        self.model.clamp_to_limits(&mut q);
        Ok(q)
    }

    /// Advances one control period with the current offset; then senses.
    fn advance(&mut self) -> Result<(), EnvError> {
        for _ in 0..self.substeps {
            let q = self.targets_at(self.world.time_s())?;
            self.world.step(&q);
        }
        if !self.world.is_finite() {
            return Err(EnvError::Simulation(
                "a body pose became non-finite".to_string(),
            ));
        }
        let t = self.world.time_s();
        self.gait_now = self
            .gait
            .sample_on_slope(t, self.follow_pitch_rad)
            .map_err(|e| EnvError::Simulation(e.to_string()))?;
        self.sense();
        Ok(())
    }

    fn sense(&mut self) {
        let support = self.gait_now.support;
        let raw = self.world.fsr_readings();
        self.fsr = self.sensors.fsr(&raw);
        let [left, right] = self.fsr;
        let (a, b) = match support {
            Foot::Left => (left, right),
            Foot::Right => (right, left),
        };
        let offset = self.world.foot_offset(support, other(support));
        if let Some(c) = cop::measured_cop(support, &a, &b, offset) {
            self.measured_cop = c;
        }
        let q = self.sensors.encoders(&self.world.joint_angles());
        self.observation[0] = self.measured_cop[0];
        self.observation[1] = self.measured_cop[1];
        self.observation[2..].copy_from_slice(&q);
        let desired = desired_cop_m(support, self.task.desired_cop_offset_m);
        let e = [
            self.measured_cop[0] - desired[0],
            self.measured_cop[1] - desired[1],
        ];
        self.fall = self.world.fall();
        let (pitch, roll) = self.world.platform_angles_rad();
        let sigma = self.task.tilt_noise_rad;
        let mut noisy = |v: f64| {
            let n: f64 =
                rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut self.tilt_rng);
            v + sigma * n
        };
        let sensed_tilt_rad = [noisy(pitch), noisy(roll)];
        // The gait follows the sensed pitch through a first-order filter: the raw reading's
        // noise (0.5°) shakes the whole upper body at every control step.
        let a = (self.sim.control_dt_s() / FOLLOW_FILTER_S).min(1.0);
        self.follow_pitch_rad += a * (sensed_tilt_rad[0] - self.follow_pitch_rad);
        let heading_rad = self.world.torso_heading_rad();
        let (sum, count, step) = self.heading_window;
        if self.gait_now.step_index != step && count > 0 {
            let mean = sum / count as f64;
            let excess = (mean.abs() - self.task.heading_hold_deadband_rad).max(0.0);
            self.heading_hold_rad = (-self.task.heading_hold_rad_per_rad * excess * mean.signum())
                .clamp(-ACTION_BOUND_RAD, ACTION_BOUND_RAD);
            self.heading_window = (0.0, 0, self.gait_now.step_index);
        }
        self.heading_window.0 += heading_rad;
        self.heading_window.1 += 1;
        let physical_single_support = is_physical_single_support(
            self.gait_now.phase,
            support,
            &self.fsr,
            self.task.single_support_max_swing_load,
        );
        if physical_single_support && self.fall.is_none() {
            self.cop_error_sum[0] += e[0];
            self.cop_error_sum[1] += e[1];
        }
        self.info = StepInfo {
            time_s: self.world.time_s(),
            phase: self.gait_now.phase,
            support_foot: support,
            measured_cop_m: self.measured_cop,
            desired_cop_m: desired,
            cop_error_m: (e[0] * e[0] + e[1] * e[1]).sqrt(),
            swing_load_fraction: swing_load_fraction(support, &self.fsr),
            physical_single_support,
            distance_m: self.world.position_along_platform_m() - self.start_position_m,
            platform_pitch_rad: pitch,
            platform_roll_rad: roll,
            fell: self.fall.is_some(),
            gait_cycle_phase: self.gait.cycle_phase(self.world.time_s()),
            offset_rad: self.offset,
            cop_error_sum_m: self.cop_error_sum,
            sensed_tilt_rad,
            heading_rad,
        };
    }

    fn reward(&self) -> f64 {
        crate::task::reward::reward(&self.task, &self.info)
    }

    /// The platform clock at reset for an episode seeded `seed` (s).
    fn platform_t0_s(&self, seed: u64) -> f64 {
        match (
            self.task.platform_phase,
            self.episode_platform.longest_period_s(),
        ) {
            (PlatformPhase::Random, Some(period)) => {
                rng_for(seed, &[STREAM_PLATFORM_PHASE]).random_range(0.0..period)
            }
            _ => 0.0,
        }
    }
}

impl Env for BalanceEnv {
    type Info = StepInfo;

    fn observation_dim(&self) -> usize {
        STATE_DIM
    }

    fn action_dim(&self) -> usize {
        ACTION_DIM
    }

    fn action_bound(&self) -> f64 {
        ACTION_BOUND_RAD
    }

    /// New episode: platform at its initial pose (its spread's draw from `seed`), robot
    /// standing at a start position drawn from `seed` (uniform in [sim.start_x_min_m,
    /// sim.start_x_max_m]), sensor noise from `seed`. Returns the observation after one
    /// control period of standing.
    fn reset(&mut self, seed: u64) -> Vec<f64> {
        let mut start_rng = rng_for(seed, &[STREAM_START]);
        let start_x = if self.sim.start_x_max_m > self.sim.start_x_min_m {
            start_rng.random_range(self.sim.start_x_min_m..self.sim.start_x_max_m)
        } else {
            self.sim.start_x_min_m
        };
        self.sensors = Sensors::new(
            rng_for(seed, &[STREAM_NOISE]),
            self.sim.fsr_noise_n,
            self.sim.encoder_noise_rad,
        );
        self.tilt_rng = rng_for(seed, &[STREAM_TILT_NOISE]);
        self.episode_platform = spread_platform(
            self.platform,
            self.task.platform_spread_deg,
            &mut rng_for(seed, &[STREAM_PLATFORM_SPREAD]),
        );
        self.offset = [0.0; ACTION_DIM];
        let follows = self.gait.config().slope_follow_per_rad > 0.0;
        self.follow_pitch_rad = if follows {
            self.episode_platform
                .pitch
                .angle_rad(self.platform_t0_s(seed))
        } else {
            0.0
        };
        self.heading_hold_rad = 0.0;
        self.heading_window = (0.0, 0, 0);
        self.cop_error_sum = [0.0; 2];
        self.gait_now = self
            .gait
            .sample_on_slope(0.0, self.follow_pitch_rad)
            .expect("checked when the gait was built");
        let build = if follows {
            World::new_on_soles
        } else {
            World::new_at_platform_time
        };
        self.world = build(
            &self.model,
            &self.sim,
            self.episode_platform,
            start_x,
            &self.gait_now.q,
            self.platform_t0_s(seed),
        )
        .expect("the model was checked when the environment was built");
        self.start_position_m = self.world.position_along_platform_m();
        self.measured_cop = desired_cop_m(Foot::Left, self.task.desired_cop_offset_m);
        self.done = false;
        self.end = None;
        if self.advance().is_err() {
            // A world that blows up while standing still is a broken model: report it at
            // the first step.
            self.done = true;
        }
        self.start_position_m = self.world.position_along_platform_m();
        self.info.distance_m = 0.0;
        self.observation.to_vec()
    }

    fn observation(&self) -> Vec<f64> {
        self.observation.to_vec()
    }

    fn last_info(&self) -> StepInfo {
        self.info.clone()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step<StepInfo>, EnvError> {
        check_action(action, ACTION_DIM)?;
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let (mode, lim, clip) = (
            self.task.action_mode,
            self.task.offset_limit_rad,
            self.action_clip_rad,
        );
        for (offset, a) in self.offset.iter_mut().zip(action) {
            *offset = mode.next_offset(*offset, a.clamp(-clip, clip), lim);
        }
        if let Err(e) = self.advance() {
            self.done = true;
            return Err(e);
        }
        self.end = if self.info.fell {
            Some(EpisodeEnd::Fall)
        } else if self.world.front_toe_along_platform_m()
            >= self.world.platform_length_m() - self.task.end_margin_m
        {
            Some(EpisodeEnd::EndOfPlatform)
        } else if self.world.time_s() >= self.task.max_episode_s - 1e-9 {
            Some(EpisodeEnd::TimeLimit)
        } else {
            None
        };
        let terminated = self.end == Some(EpisodeEnd::Fall);
        let truncated = self.end.is_some() && !terminated;
        self.done = terminated || truncated;
        Ok(Step {
            observation: self.observation.to_vec(),
            reward: self.reward(),
            terminated,
            truncated,
            info: self.info.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::platform_spec::AxisMotion;

    fn assert_send<T: Send>() {}

    #[test]
    fn the_environment_can_move_to_another_thread() {
        assert_send::<BalanceEnv>();
    }

    #[test]
    fn the_cop_error_sum_adds_the_counted_steps_errors_and_restarts_at_reset() {
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &TaskConfig::default(),
            PlatformSpec::static_pitch_deg(7.0),
        )
        .unwrap();
        for seed in [3, 4] {
            env.reset(seed);
            let mut sum = [0.0; 2];
            let mut counted = 0;
            for _ in 0..150 {
                let info = env.step(&[0.0; ACTION_DIM]).unwrap().info;
                if info.physical_single_support && !info.fell {
                    counted += 1;
                    for k in 0..2 {
                        sum[k] += info.measured_cop_m[k] - info.desired_cop_m[k];
                    }
                }
                assert_eq!(info.cop_error_sum_m, sum);
            }
            assert!(counted > 10 && sum[0] != 0.0, "{counted} counted steps");
        }
    }

    #[test]
    fn bad_actions_are_errors_and_large_ones_are_clipped() {
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &TaskConfig::default(),
            PlatformSpec::FLAT,
        )
        .unwrap();
        let mut a = vec![0.0; 10];
        a[3] = f64::NAN;
        assert!(matches!(
            env.step(&a),
            Err(EnvError::NonFiniteAction { index: 3, .. })
        ));
        a[3] = f64::INFINITY;
        assert!(env.step(&a).is_err());
        assert!(matches!(
            env.step(&[0.0; 9]),
            Err(EnvError::ActionDimension { .. })
        ));
        let step = env.step(&[5.0; 10]).unwrap();
        assert!(step.observation.iter().all(|v| v.is_finite()));
        assert!(env.offset.iter().all(|&o| o == ACTION_BOUND_RAD));
    }

    #[test]
    fn accumulated_actions_add_up_and_are_clamped() {
        let task = TaskConfig {
            action_mode: ActionMode::Accumulated,
            offset_limit_rad: 0.25,
            ..TaskConfig::default()
        };
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &task,
            PlatformSpec::FLAT,
        )
        .unwrap();
        let mut a = [0.0; 10];
        a[2] = 0.1;
        a[7] = -0.05;
        env.step(&a).unwrap();
        env.step(&a).unwrap();
        assert!((env.offset[2] - 0.2).abs() < 1e-12 && (env.offset[7] + 0.1).abs() < 1e-12);
        env.step(&a).unwrap();
        assert_eq!(env.offset[2], 0.25);
        // The servo target carries the offset on top of the gait (knee, within limits).
        let target = env.world().targets()[2];
        let gait = env
            .gait
            .sample(env.world().time_s() - env.sim.physics_dt_s())
            .unwrap()
            .q[2];
        assert!((target - gait - 0.25).abs() < 1e-9, "{target} {gait}");
    }

    #[test]
    fn a_random_platform_phase_comes_from_the_seed_and_leaves_static_platforms_alone() {
        let spec: PlatformSpec = "sine-pitch:7@0.013".parse().unwrap();
        let random = TaskConfig {
            platform_phase: PlatformPhase::Random,
            ..TaskConfig::default()
        };
        let start_angle = |task: &TaskConfig, spec: PlatformSpec, seed: u64| {
            let mut env =
                BalanceEnv::new(&SimConfig::default(), &GaitConfig::default(), task, spec).unwrap();
            env.reset(seed);
            env.world().commanded_platform_angles_rad().0
        };
        // Phase zero: one control period after angle 0, still below 0.05°.
        let zero = start_angle(&TaskConfig::default(), spec, 1);
        assert!(zero.abs() < 0.05f64.to_radians(), "{zero}");
        let (a, b) = (start_angle(&random, spec, 1), start_angle(&random, spec, 2));
        assert_eq!(
            a,
            start_angle(&random, spec, 1),
            "the same seed, the same phase"
        );
        assert_ne!(a, b);
        assert!(a.abs() <= 7f64.to_radians() + 1e-12 && b.abs() <= 7f64.to_radians() + 1e-12);
        let slope: PlatformSpec = "pitch:7".parse().unwrap();
        assert_eq!(start_angle(&random, slope, 1), 7f64.to_radians());
    }

    #[test]
    fn the_sampled_slopes_lie_in_the_spread_and_come_from_the_seed() {
        let spread = TaskConfig {
            platform_spread_deg: 3.0,
            ..TaskConfig::default()
        };
        let make = |task: &TaskConfig, spec: &str| {
            BalanceEnv::new(
                &SimConfig::default(),
                &GaitConfig::default(),
                task,
                spec.parse().unwrap(),
            )
            .unwrap()
        };
        let mut env = make(&spread, "pitch:7");
        let mut angles = Vec::new();
        for seed in 0..40 {
            env.reset(seed);
            let angle = match env.episode_platform().pitch {
                AxisMotion::Static { angle_deg } => angle_deg,
                other => panic!("{other:?}"),
            };
            assert!((4.0..=10.0).contains(&angle), "seed {seed}: {angle}°");
            // The world stands on the drawn slope; the configured platform is unchanged.
            let pitch = env.world().commanded_platform_angles_rad().0.to_degrees();
            assert!((pitch - angle).abs() < 1e-9, "{pitch} vs {angle}");
            assert_eq!(env.platform(), PlatformSpec::static_pitch_deg(7.0));
            angles.push(angle);
        }
        let (lo, hi) = angles
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &a| (l.min(a), h.max(a)));
        assert!(
            lo < 5.0 && hi > 9.0,
            "the draws cover the range: {lo}..{hi}"
        );
        env.reset(7);
        let again = env.episode_platform();
        env.reset(7);
        assert_eq!(
            env.episode_platform(),
            again,
            "the same seed, the same slope"
        );
        // A sinusoid's amplitude is spread, never below 0; no spread, no change.
        let mut sine = make(
            &TaskConfig {
                platform_spread_deg: 5.0,
                ..TaskConfig::default()
            },
            "sine-pitch:2@0.1",
        );
        for seed in 0..20 {
            sine.reset(seed);
            match sine.episode_platform().pitch {
                AxisMotion::Sine {
                    amplitude_deg,
                    frequency_hz,
                } => {
                    assert!((0.0..=7.0).contains(&amplitude_deg), "{amplitude_deg}");
                    assert_eq!(frequency_hz, 0.1);
                }
                other => panic!("{other:?}"),
            }
        }
        let mut exact = make(&TaskConfig::default(), "pitch:7");
        exact.reset(3);
        assert_eq!(
            exact.episode_platform(),
            PlatformSpec::static_pitch_deg(7.0)
        );
    }

    #[test]
    fn the_sensed_tilt_is_the_platforms_plus_the_configured_noise() {
        let run = |task: &TaskConfig| {
            let mut env = BalanceEnv::new(
                &SimConfig::default(),
                &GaitConfig::default(),
                task,
                "sine-both:6@0.5,3@0.25".parse().unwrap(),
            )
            .unwrap();
            env.reset(11);
            (0..400)
                .map(|_| env.step(&[0.0; ACTION_DIM]).unwrap())
                .collect::<Vec<_>>()
        };
        let exact = run(&TaskConfig {
            tilt_noise_rad: 0.0,
            ..TaskConfig::default()
        });
        for s in &exact {
            assert_eq!(
                s.info.sensed_tilt_rad,
                [s.info.platform_pitch_rad, s.info.platform_roll_rad]
            );
        }
        let sigma = 0.01;
        let noisy = run(&TaskConfig {
            tilt_noise_rad: sigma,
            ..TaskConfig::default()
        });
        let mut errors = Vec::new();
        for (a, b) in exact.iter().zip(&noisy) {
            // The noise has a stream of its own: every other reading is unchanged.
            assert_eq!(a.observation, b.observation);
            assert_eq!(a.info.platform_pitch_rad, b.info.platform_pitch_rad);
            errors.push(b.info.sensed_tilt_rad[0] - b.info.platform_pitch_rad);
            errors.push(b.info.sensed_tilt_rad[1] - b.info.platform_roll_rad);
        }
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        // 800 draws: the sample mean within 4 standard errors of 0, the deviation within 10%.
        assert!(mean.abs() < 4.0 * sigma / n.sqrt(), "mean {mean}");
        assert!((std / sigma - 1.0).abs() < 0.1, "std {std}");
    }

    #[test]
    fn per_step_actions_are_clipped_to_the_offset_limit() {
        let mut env = BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &TaskConfig {
                offset_limit_rad: 0.3,
                ..TaskConfig::default()
            },
            PlatformSpec::FLAT,
        )
        .unwrap();
        let mut a = [0.0; ACTION_DIM];
        a[3] = 0.25;
        a[8] = -5.0;
        env.step(&a).unwrap();
        assert_eq!((env.offset[3], env.offset[8]), (0.25, -0.3));
        assert_eq!(env.step(&a).unwrap().info.offset_rad[3], 0.25);
    }

    /// The environment on flat ground with the heading hold at `gain` and `deadband_rad`.
    fn held_on_flat(gain: f64, deadband_rad: f64) -> BalanceEnv {
        let task = TaskConfig {
            heading_hold_rad_per_rad: gain,
            heading_hold_deadband_rad: deadband_rad,
            ..TaskConfig::default()
        };
        BalanceEnv::new(
            &SimConfig::default(),
            &GaitConfig::default(),
            &task,
            PlatformSpec::FLAT,
        )
        .unwrap()
    }

    #[test]
    fn the_heading_hold_pitches_the_ankles_apart_against_the_last_gait_steps_mean_heading() {
        let gain = 0.5;
        for deadband in [0.0, 0.05] {
            let mut env = held_on_flat(gain, deadband);
            env.reset(2);
            // A common roll on both ankles turns the walk, so the hold has something to hold.
            let mut action = [0.0; ACTION_DIM];
            action[ANKLE_ROLL[0]] = 0.04;
            action[ANKLE_ROLL[1]] = 0.04;
            action[ANKLE_PITCH[0]] = -0.03;
            action[ANKLE_PITCH[1]] = -0.03;
            let (mut sum, mut count) = (env.info().heading_rad, 1usize);
            let mut step = env.gait_now.step_index;
            let mut expected: f64 = 0.0;
            let (mut held, mut let_pass) = (0, 0);
            for _ in 0..600 {
                let info = env.step(&action).unwrap().info;
                if env.gait_now.step_index != step {
                    let mean = sum / count as f64;
                    let excess = (mean.abs() - deadband).max(0.0);
                    expected =
                        (-gain * excess * mean.signum()).clamp(-ACTION_BOUND_RAD, ACTION_BOUND_RAD);
                    (sum, count, step) = (0.0, 0, env.gait_now.step_index);
                    held += (expected != 0.0) as usize;
                    let_pass += (expected == 0.0 && mean.abs() > 0.01) as usize;
                }
                sum += info.heading_rad;
                count += 1;
                assert!((env.heading_hold_rad - expected).abs() < 1e-15);
                // On top of the gait and the action, + on the left ankle, − on the right;
                // the rolls carry the action alone.
                let q = env.targets_at(env.world.time_s()).unwrap();
                let g = env.gait.sample(env.world.time_s()).unwrap().q;
                let [left, right] = ANKLE_PITCH;
                assert!((q[left] - g[left] + 0.03 - expected).abs() < 1e-12);
                assert!((q[right] - g[right] + 0.03 + expected).abs() < 1e-12);
                for k in ANKLE_ROLL {
                    assert!((q[k] - g[k] - 0.04).abs() < 1e-12);
                }
            }
            assert!(held >= 3, "{held}");
            // Within the deadband the hold stays at 0 though the heading is not.
            assert_eq!(let_pass > 0, deadband > 0.0, "{let_pass}");
        }
    }

    #[test]
    fn the_heading_hold_keeps_a_turning_walk_on_the_platform() {
        // Both ankles rolled by 0.05 rad turn the nominal walk off the platform's side
        // (probe: heading 1.2 rad, off at 0.97 m); held at 0.2 rad/rad it walks to the end.
        let walk = |gain: f64| {
            let mut env = held_on_flat(gain, 0.0);
            env.reset(1);
            let mut action = [0.0; ACTION_DIM];
            action[ANKLE_ROLL[0]] = 0.05;
            action[ANKLE_ROLL[1]] = 0.05;
            let mut max_heading: f64 = 0.0;
            loop {
                let s = env.step(&action).unwrap();
                max_heading = max_heading.max(s.info.heading_rad.abs());
                if s.done() {
                    return (env.end(), max_heading);
                }
            }
        };
        let (free_end, free_heading) = walk(0.0);
        let (held_end, held_heading) = walk(0.2);
        assert_eq!(free_end, Some(EpisodeEnd::Fall));
        assert!(free_heading > 0.8, "{free_heading}");
        assert_eq!(held_end, Some(EpisodeEnd::EndOfPlatform));
        assert!(held_heading < 0.3, "{held_heading}");
    }
}
