//! Sensor noise: Gaussian noise on the FSR readings (clamped at zero, an FSR cannot pull)
//! and on the joint encoders, drawn from the episode's own generator.

use rand_distr::{Distribution, StandardNormal};

use crate::seeding::Rng;

/// Noisy sensors for one episode.
pub struct Sensors {
    rng: Rng,
    fsr_sigma_n: f64,
    encoder_sigma_rad: f64,
}

impl Sensors {
    pub fn new(rng: Rng, fsr_sigma_n: f64, encoder_sigma_rad: f64) -> Self {
        Sensors {
            rng,
            fsr_sigma_n,
            encoder_sigma_rad,
        }
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// Noisy FSR readings (N): true reading + N(0, σ²), clamped at 0.
    pub fn fsr(&mut self, raw: &[[f64; 4]; 2]) -> [[f64; 4]; 2] {
        let mut out = *raw;
        if self.fsr_sigma_n > 0.0 {
            for v in out.iter_mut().flatten() {
                *v = (*v + self.fsr_sigma_n * self.normal()).max(0.0);
            }
        }
        out
    }

    /// Noisy joint angles (rad).
    pub fn encoders(&mut self, q: &[f64; 10]) -> [f64; 10] {
        let mut out = *q;
        if self.encoder_sigma_rad > 0.0 {
            for v in out.iter_mut() {
                *v += self.encoder_sigma_rad * self.normal();
            }
        }
        out
    }
}
