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
}
