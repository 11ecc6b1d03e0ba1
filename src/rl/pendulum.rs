//! The classic pendulum swing-up (Gym/Gymnasium `Pendulum-v1`), a task no one here
//! designed, used to check DDPG. θ = 0 is upright; observation (cos θ, sin θ, θ̇); torque
//! u ∈ [−2, 2]; reward −(θ² + 0.1 θ̇² + 0.001 u²) with θ wrapped to [−π, π), computed
//! from the state before the step; θ̈ = 3g/(2l) sin θ + 3u/(ml²), semi-implicit Euler with
//! dt = 0.05 s, θ̇ clipped to ±8; g = 10, m = l = 1; start θ ~ U(−π, π), θ̇ ~ U(−1, 1);
//! 200 steps, then truncated (never terminated).

use rand::RngExt;

use crate::env::{check_action, Env, EnvError, Step};

pub const MAX_TORQUE: f64 = 2.0;
pub const MAX_SPEED: f64 = 8.0;
pub const DT_S: f64 = 0.05;
pub const GRAVITY: f64 = 10.0;
pub const MASS: f64 = 1.0;
pub const LENGTH: f64 = 1.0;
pub const EPISODE_STEPS: usize = 200;

#[derive(Debug, Clone, Default)]
pub struct Pendulum {
    theta_rad: f64,
    omega_rad_s: f64,
    steps: usize,
}

/// θ wrapped to [−π, π).
pub fn wrap_angle(theta: f64) -> f64 {
    use std::f64::consts::PI;
    (theta + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the state directly (tests).
    pub fn set_state(&mut self, theta_rad: f64, omega_rad_s: f64) {
        self.theta_rad = theta_rad;
        self.omega_rad_s = omega_rad_s;
        self.steps = 0;
    }
}

impl Env for Pendulum {
    type Info = ();

    fn last_info(&self) {}

    fn observation_dim(&self) -> usize {
        3
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn action_bound(&self) -> f64 {
        MAX_TORQUE
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        let mut rng = crate::seeding::rng_for(seed, &[]);
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let omega = rng.random_range(-1.0..1.0);
        self.set_state(theta, omega);
        self.observation()
    }

    fn observation(&self) -> Vec<f64> {
        vec![self.theta_rad.cos(), self.theta_rad.sin(), self.omega_rad_s]
    }

    fn step(&mut self, action: &[f64]) -> Result<Step<()>, EnvError> {
        check_action(action, 1)?;
        if self.steps >= EPISODE_STEPS {
            return Err(EnvError::EpisodeOver);
        }
        let u = action[0].clamp(-MAX_TORQUE, MAX_TORQUE);
        let th = wrap_angle(self.theta_rad);
        let cost = th * th + 0.1 * self.omega_rad_s * self.omega_rad_s + 0.001 * u * u;
        let accel = 3.0 * GRAVITY / (2.0 * LENGTH) * self.theta_rad.sin()
            + 3.0 / (MASS * LENGTH * LENGTH) * u;
        self.omega_rad_s = (self.omega_rad_s + accel * DT_S).clamp(-MAX_SPEED, MAX_SPEED);
        self.theta_rad += self.omega_rad_s * DT_S;
        self.steps += 1;
        Ok(Step {
            observation: self.observation(),
            reward: -cost,
            terminated: false,
            truncated: self.steps >= EPISODE_STEPS,
            info: (),
        })
    }
}
