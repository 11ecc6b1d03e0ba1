//! A preallocated ring buffer of transitions (s, a, r, s', terminated, horizon) in f32,
//! sampled uniformly with replacement. Only `terminated` is stored: a time-limit cut is not
//! a terminal state, so it bootstraps like any other step. `horizon` is the number of
//! environment steps the transition spans (1, or up to n for n-step returns: r is then the
//! discounted sum of those steps' rewards and s' the state after the last one).

use rand::RngExt;

use crate::nn::io::{TensorReader, TensorWriter};
use crate::nn::NnError;

/// A minibatch gathered from the buffer (row-major, `batch` rows).
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub len: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1 for a terminal transition, else 0.
    pub terminated: Vec<f32>,
    /// Environment steps each transition spans (its bootstrap is discounted by γ^horizon).
    pub horizon: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    horizon: Vec<f32>,
    /// Transitions stored (≤ capacity).
    len: usize,
    /// Slot the next transition goes into.
    next: usize,
}

impl ReplayBuffer {
    /// All storage is allocated here, once.
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Self {
        ReplayBuffer {
            capacity,
            obs_dim,
            action_dim,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * action_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
            horizon: vec![1.0; capacity],
            len: 0,
            next: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores one one-step transition (already checked by the caller), overwriting the
    /// oldest when full.
    pub fn push(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) {
        self.push_spanning(obs, action, reward, next_obs, terminated, 1);
    }

    /// Stores a transition spanning `horizon` environment steps (`reward`: their
    /// discounted sum).
    pub fn push_spanning(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
        horizon: usize,
    ) {
        let (od, ad, i) = (self.obs_dim, self.action_dim, self.next);
        for (dst, &v) in self.obs[i * od..(i + 1) * od].iter_mut().zip(obs) {
            *dst = v as f32;
        }
        for (dst, &v) in self.action[i * ad..(i + 1) * ad].iter_mut().zip(action) {
            *dst = v as f32;
        }
        for (dst, &v) in self.next_obs[i * od..(i + 1) * od].iter_mut().zip(next_obs) {
            *dst = v as f32;
        }
        self.reward[i] = reward as f32;
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.horizon[i] = horizon as f32;
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// The observations of stored slot `i` (< `len`): (obs, next_obs), as stored (f32).
    pub fn observations(&self, i: usize) -> Option<(&[f32], &[f32])> {
        let od = self.obs_dim;
        (i < self.len).then(|| {
            (
                &self.obs[i * od..(i + 1) * od],
                &self.next_obs[i * od..(i + 1) * od],
            )
        })
    }

    /// The action of stored slot `i` (< `len`), as stored (f32).
    pub fn action(&self, i: usize) -> Option<&[f32]> {
        let ad = self.action_dim;
        (i < self.len).then(|| &self.action[i * ad..(i + 1) * ad])
    }

    /// Reward, terminal flag and horizon of stored slot `i` (< `len`).
    pub fn outcome(&self, i: usize) -> Option<(f32, bool, usize)> {
        (i < self.len).then(|| {
            (
                self.reward[i],
                self.terminated[i] == 1.0,
                self.horizon[i] as usize,
            )
        })
    }

    /// Fills `batch` with `size` transitions drawn uniformly (with replacement).
    pub fn sample(&self, size: usize, rng: &mut crate::seeding::Rng, batch: &mut Batch) {
        assert!(self.len > 0, "sample from an empty replay buffer");
        let (od, ad) = (self.obs_dim, self.action_dim);
        batch.len = size;
        for v in [
            &mut batch.obs,
            &mut batch.action,
            &mut batch.reward,
            &mut batch.next_obs,
            &mut batch.terminated,
            &mut batch.horizon,
        ] {
            v.clear();
        }
        for _ in 0..size {
            let i = rng.random_range(0..self.len);
            batch.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            batch
                .action
                .extend_from_slice(&self.action[i * ad..(i + 1) * ad]);
            batch
                .next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            batch.reward.push(self.reward[i]);
            batch.terminated.push(self.terminated[i]);
            batch.horizon.push(self.horizon[i]);
        }
    }

    /// Writes the stored rows: tensors `replay.obs` (len × obs), `replay.action`,
    /// `replay.reward` (len), `replay.next_obs`, `replay.terminated`, `replay.horizon`
    /// (absent in older checkpoints: all 1); metadata
    /// `replay.capacity`, `replay.len`, `replay.next`.
    pub fn write_into(&self, w: &mut TensorWriter) {
        let (n, od, ad) = (self.len, self.obs_dim, self.action_dim);
        w.put("replay.obs", &[n, od], &self.obs[..n * od]);
        w.put("replay.action", &[n, ad], &self.action[..n * ad]);
        w.put("replay.reward", &[n], &self.reward[..n]);
        w.put("replay.next_obs", &[n, od], &self.next_obs[..n * od]);
        w.put("replay.terminated", &[n], &self.terminated[..n]);
        w.put("replay.horizon", &[n], &self.horizon[..n]);
        w.put_meta("replay.capacity", self.capacity.to_string());
        w.put_meta("replay.len", n.to_string());
        w.put_meta("replay.next", self.next.to_string());
    }

    pub fn read_from(r: &TensorReader, obs_dim: usize, action_dim: usize) -> Result<Self, NnError> {
        let capacity: usize = r.meta_parse("replay.capacity")?;
        let n: usize = r.meta_parse("replay.len")?;
        let next: usize = r.meta_parse("replay.next")?;
        if n > capacity || next >= capacity.max(1) || (n < capacity && next != n) || capacity == 0 {
            return Err(NnError::format(
                r.source(),
                "replay buffer counters are inconsistent",
            ));
        }
        let mut buf = ReplayBuffer::new(capacity, obs_dim, action_dim);
        buf.obs[..n * obs_dim].copy_from_slice(&r.get::<f32>("replay.obs", &[n, obs_dim])?);
        buf.action[..n * action_dim]
            .copy_from_slice(&r.get::<f32>("replay.action", &[n, action_dim])?);
        buf.reward[..n].copy_from_slice(&r.get::<f32>("replay.reward", &[n])?);
        buf.next_obs[..n * obs_dim]
            .copy_from_slice(&r.get::<f32>("replay.next_obs", &[n, obs_dim])?);
        buf.terminated[..n].copy_from_slice(&r.get::<f32>("replay.terminated", &[n])?);
        if r.has("replay.horizon") {
            let horizon = r.get::<f32>("replay.horizon", &[n])?;
            if horizon.iter().any(|&h| !(h >= 1.0 && h.fract() == 0.0)) {
                return Err(NnError::format(
                    r.source(),
                    "replay.horizon holds a value that is not a whole number of steps >= 1",
                ));
            }
            buf.horizon[..n].copy_from_slice(&horizon);
        }
        buf.len = n;
        buf.next = next;
        Ok(buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_buffer_overwrites_the_oldest_and_keeps_terminated_apart() {
        let mut buf = ReplayBuffer::new(3, 1, 1);
        for i in 0..5 {
            buf.push(&[i as f64], &[0.0], i as f64, &[i as f64 + 1.0], i == 4);
        }
        assert_eq!(buf.len(), 3);
        // Slots hold transitions 3, 4, 2 (ring order).
        assert_eq!(buf.reward, vec![3.0, 4.0, 2.0]);
        assert_eq!(buf.terminated, vec![0.0, 1.0, 0.0]);
        let mut rng = crate::seeding::rng_for(1, &[]);
        let mut batch = Batch::default();
        buf.sample(100, &mut rng, &mut batch);
        assert!(batch.reward.iter().all(|r| [2.0, 3.0, 4.0].contains(r)));
        for k in 0..100 {
            assert_eq!(batch.next_obs[k], batch.obs[k] + 1.0, "rows stay aligned");
        }
    }
}
