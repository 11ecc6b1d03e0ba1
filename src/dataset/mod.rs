//! The collected transitions as MCAP: the file layout ([`format`]), the atomic writer
//! ([`writer`]) and the checked reader ([`reader`]). Storage only: the collection loop
//! that fills it is the `collect` stage's.

pub mod format;
pub mod reader;
pub mod writer;

pub use format::{DatasetMeta, TransitionRecord, FORMAT_VERSION};
pub use reader::{read_dataset, read_transitions, Dataset, DatasetError};
pub use writer::DatasetWriter;

use crate::task::layout::Foot;

/// A dataset loaded into arrays, one row per transition (the reader's output and the input
/// of `fit-hgp`). Row-major: `states[i * STATE_DIM + j]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Transitions {
    pub state_dim: usize,
    pub action_dim: usize,
    pub states: Vec<f64>,
    pub actions: Vec<f64>,
    pub next_states: Vec<f64>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub episode: Vec<u32>,
    pub step: Vec<u32>,
    pub time_s: Vec<f64>,
    pub platform_pitch_rad: Vec<f64>,
    pub support_foot: Vec<Foot>,
    /// Gait cycle phase at the end of each step (0 in a version-1 file).
    pub gait_cycle_phase: Vec<f64>,
    /// The step ended in physical single support (false in a version-1 file).
    pub physical_single_support: Vec<bool>,
}

impl Transitions {
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    pub fn action(&self, i: usize) -> &[f64] {
        &self.actions[i * self.action_dim..(i + 1) * self.action_dim]
    }

    pub fn next_state(&self, i: usize) -> &[f64] {
        &self.next_states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// Test fixtures: appends one non-terminal step on flat ground, left foot, 50 Hz.
    #[cfg(test)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push_step(
        &mut self,
        episode: u32,
        step: u32,
        state: &[f64],
        action: &[f64],
        next_state: &[f64],
        reward: f64,
        truncated: bool,
    ) {
        self.states.extend(state);
        self.actions.extend(action);
        self.next_states.extend(next_state);
        self.rewards.push(reward);
        self.terminated.push(false);
        self.truncated.push(truncated);
        self.episode.push(episode);
        self.step.push(step);
        self.time_s.push(0.02 * f64::from(step));
        self.platform_pitch_rad.push(0.0);
        self.support_foot.push(crate::task::Foot::Left);
        self.gait_cycle_phase.push(0.0);
        self.physical_single_support.push(false);
    }
}
