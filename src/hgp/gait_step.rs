//! The gait-step model (`hgp.planner = "gait-step"`, a departure): the hierarchical GP on
//! the time scale of the CoP's answer to an action.
//!
//! Why: the CoP's first answer to an ankle offset has the other sign than its lasting one
//! (about 35 control steps), so a model of the next control step, fitted on actions drawn
//! afresh each step, points the controller the wrong way whatever its search (README). Here
//! one model step is one gait step (from the middle of one double support to the middle of
//! the next, 50 control steps by default), the action is an offset held over it
//! (`collect.hold_per_gait_step`), and the target is what the metric counts: the mean CoP
//! error (measured − desired, support-foot frame) over the step's physical single-support
//! control steps.
//!
//! A gait step k is described by z_k = (ē_{k−1}, side_k, o_{k−1}): the previous step's mean
//! error (zero for the first step of an episode, whose predecessor is the weight shift with
//! no single support), the support side (+1 left, −1 right) and the offsets held in the
//! previous step; the action o_k is one value per action group (a joint, or a pair of
//! both legs' joints drawn together). The two layers are the paper's:
//!
//! - **layer 1** (data layer): one GP per error coordinate on the collected steps,
//!   (z_k, o_k) → ē_k;
//! - **layer 2** (design layer): at M representative step states (k-means over z), N
//!   candidate offsets (random levels, and zero) predicted by layer 1, with layer 1's
//!   latent variance as each point's noise; the model the planner queries and the
//!   controller extends on line with the steps it walks (`GaitStepController`).
//!
//! The planner's decision for z is the offset of least expected saturating cost of ē_k
//! (the paper's cost, closed form), over every level combination when there are at most
//! [`MAX_EXHAUSTIVE`] and by coordinate descent otherwise.

use faer::Mat;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::action_table::{ActionTable, ActionTableRow};
use super::cost::SaturatingCost;
use super::sampling::kmeans_nearest;
use super::HgpError;
use crate::dataset::Transitions;
use crate::gp::model::Normalisation;
use crate::gp::{FitReport, GpModel, ModelSettings};
use crate::seeding::{rng_for, stream, Rng};
use crate::task::{gait_step_half, Foot};

/// Fewest physical single-support steps for a gait step's mean error to be a target.
pub const MIN_COUNTED_STEPS: usize = 5;
/// Fewest gait steps layer 1 is fitted on.
pub const MIN_STEPS: usize = 20;
/// The mean error a step in which the robot fell is recorded with (m): beyond every error
/// a walking robot shows (its CoP then lies at the sole's edge), so the saturating cost of
/// the offsets that felled it is about 1 and the planner avoids them. Without it a fall
/// leaves no trace in the model, and a planner that fells the robot early in every step
/// never learns otherwise.
pub const FALL_ERROR_M: f64 = 0.05;

/// The recorded error of a fall: [`FALL_ERROR_M`] in the direction of `toward` (the step's
/// mean error so far, or the last measured one), straight back if that is zero.
pub fn fall_error(toward: [f64; 2]) -> [f64; 2] {
    let norm = toward[0].hypot(toward[1]);
    if norm > 0.0 && norm.is_finite() {
        [
            FALL_ERROR_M * toward[0] / norm,
            FALL_ERROR_M * toward[1] / norm,
        ]
    } else {
        [-FALL_ERROR_M, 0.0]
    }
}

/// Largest number of level combinations searched exhaustively.
pub const MAX_EXHAUSTIVE: usize = 4096;

/// One walked gait step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitStep {
    /// The previous step's mean CoP error (m; zero if it had no counted step).
    pub prev_error_m: [f64; 2],
    pub context: StepContext,
    /// Offsets held in the previous step and in this one, one per action group (rad).
    pub prev_offset_rad: Vec<f64>,
    pub offset_rad: Vec<f64>,
    /// This step's mean CoP error (m) and the control steps it averages.
    pub error_m: [f64; 2],
    pub counted_steps: usize,
    /// The dataset rows of the step (empty for a walked, on-line step).
    #[serde(skip)]
    pub rows: std::ops::Range<usize>,
}

/// +1 for a left-support step, −1 for a right one.
pub fn side_sign(foot: Foot) -> f64 {
    match foot {
        Foot::Left => 1.0,
        Foot::Right => -1.0,
    }
}

/// What a step state knows beside the previous step: its support side, and the platform's
/// pitch at its start as the torso's IMU senses it when the model takes it
/// (`hgp.tilt_input`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepContext {
    pub side: Foot,
    pub tilt_rad: Option<f64>,
}

impl StepContext {
    pub fn new(side: Foot, tilt_rad: Option<f64>) -> StepContext {
        StepContext { side, tilt_rad }
    }
}

/// The model input of a step state z and an offset: [ē_prev, side, (tilt,) o_prev, o].
pub fn input_row(
    prev_error_m: [f64; 2],
    context: StepContext,
    prev: &[f64],
    offset: &[f64],
) -> Vec<f64> {
    let mut x = vec![prev_error_m[0], prev_error_m[1], side_sign(context.side)];
    x.extend(context.tilt_rad);
    x.extend_from_slice(prev);
    x.extend_from_slice(offset);
    x
}

/// Columns of a step state before the offsets: ē_prev, side (and tilt).
pub fn state_columns(tilt_input: bool) -> usize {
    3 + usize::from(tilt_input)
}

impl GaitStep {
    pub fn input(&self) -> Vec<f64> {
        input_row(
            self.prev_error_m,
            self.context,
            &self.prev_offset_rad,
            &self.offset_rad,
        )
    }
}

/// The action groups of a dataset: the varied joints, those whose actions are equal in
/// every transition forming one group (a pair drawn once for both legs).
pub fn action_groups(t: &Transitions) -> Vec<Vec<usize>> {
    let ad = t.action_dim;
    let column = |k: usize| (0..t.len()).map(move |i| t.action(i)[k]);
    let varied: Vec<usize> = (0..ad).filter(|&k| column(k).any(|v| v != 0.0)).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for k in varied {
        match groups
            .iter_mut()
            .find(|g| column(g[0]).zip(column(k)).all(|(a, b)| a == b))
        {
            Some(g) => g.push(k),
            None => groups.push(vec![k]),
        }
    }
    groups
}

/// The gait steps of `t` (collected with `collect.hold_per_gait_step`), in order. A step
/// is a run of transitions of one episode that start in the same gait-step half; its
/// offset is its (held) action on each group. Steps with fewer than
/// [`MIN_COUNTED_STEPS`] counted control steps, and the step the episode's end cuts, are no
/// target (they still give the next step its predecessor); a step in which the robot fell
/// is, with the error [`fall_error`]. `desired_m(foot)` is the desired CoP.
pub fn extract_steps(
    t: &Transitions,
    groups: &[Vec<usize>],
    tilt_input: bool,
    desired_m: impl Fn(Foot) -> [f64; 2],
) -> Result<Vec<GaitStep>, HgpError> {
    if t.gait_cycle_phase.len() != t.len() || t.physical_single_support.len() != t.len() {
        return Err(HgpError::Data(
            "the dataset has no gait phase (collected before format 2): run naohrl collect again"
                .into(),
        ));
    }
    let offset_of = |i: usize| -> Vec<f64> { groups.iter().map(|g| t.action(i)[g[0]]).collect() };
    let mut steps = Vec::new();
    let mut i = 0;
    while i < t.len() {
        // One episode: rows i..end.
        let mut end = i + 1;
        while end < t.len() && t.episode[end] == t.episode[i] && t.step[end] == t.step[end - 1] + 1
        {
            end += 1;
        }
        let mut prev_error = [0.0; 2];
        let mut prev_offset = vec![0.0; groups.len()];
        let mut start = i;
        while start < end {
            // A transition starts in the half its predecessor ended in (0 at the reset).
            let half_at = |r: usize| r > i && gait_step_half(t.gait_cycle_phase[r - 1]);
            let half = half_at(start);
            let mut stop = start + 1;
            while stop < end && half_at(stop) == half {
                stop += 1;
            }
            let offset = offset_of(start);
            if (start..stop).any(|r| offset_of(r) != offset) {
                return Err(HgpError::Data(format!(
                    "episode {}: the action changes inside a gait step (steps {}–{}): the \
                     gait-step model needs data collected with collect.hold_per_gait_step = true",
                    t.episode[start],
                    t.step[start],
                    t.step[stop - 1]
                )));
            }
            let mut sum = [0.0; 2];
            let mut counted = 0;
            let mut side = t.support_foot[start];
            for r in start..stop {
                if t.physical_single_support[r] && !t.terminated[r] {
                    let d = desired_m(t.support_foot[r]);
                    let s = t.next_state(r);
                    sum[0] += s[0] - d[0];
                    sum[1] += s[1] - d[1];
                    if counted == 0 {
                        side = t.support_foot[r];
                    }
                    counted += 1;
                }
            }
            let fell = (start..stop).any(|r| t.terminated[r]);
            let mut error = if counted > 0 {
                [sum[0] / counted as f64, sum[1] / counted as f64]
            } else {
                [0.0; 2]
            };
            if fell {
                let last = stop - 1;
                let d = desired_m(t.support_foot[last]);
                let s = t.next_state(last);
                error = fall_error(if counted > 0 {
                    error
                } else {
                    [s[0] - d[0], s[1] - d[1]]
                });
            }
            // A step cut by the episode's end is not the whole step (the controller never
            // closes one either); a fall is recorded ([`FALL_ERROR_M`]).
            let whole = stop < end;
            if fell || (counted >= MIN_COUNTED_STEPS && whole) {
                // The platform's pitch where the step starts (the end of the step before).
                let tilt = t.platform_pitch_rad[if start > i { start - 1 } else { start }];
                steps.push(GaitStep {
                    prev_error_m: prev_error,
                    context: StepContext::new(side, tilt_input.then_some(tilt)),
                    prev_offset_rad: prev_offset.clone(),
                    offset_rad: offset.clone(),
                    error_m: error,
                    counted_steps: counted,
                    rows: start..stop,
                });
            }
            prev_error = error;
            prev_offset = offset;
            start = stop;
        }
        i = end;
    }
    Ok(steps)
}

/// The discrete offsets the planner searches: `levels` values evenly spaced in ±range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OffsetGrid {
    pub levels: usize,
    pub range_rad: f64,
}

impl OffsetGrid {
    pub fn value(&self, k: usize) -> f64 {
        -self.range_rad + 2.0 * self.range_rad * k as f64 / (self.levels - 1) as f64
    }

    /// The level nearest `value`.
    pub fn nearest(&self, value: f64) -> usize {
        let x = (value + self.range_rad) / (2.0 * self.range_rad) * (self.levels - 1) as f64;
        (x.round().max(0.0) as usize).min(self.levels - 1)
    }
}

/// The fitted gait-step model.
#[derive(Debug, Clone)]
pub struct GaitStepModel {
    /// Action groups (joint indices of each), in the order of the offsets.
    pub groups: Vec<Vec<usize>>,
    pub layer1: GpModel,
    pub layer2: GpModel,
    /// D2 (raw units): inputs, mean-error targets (m), per-point noise variances (m²).
    pub layer2_x: Mat<f64>,
    pub layer2_y: Mat<f64>,
    pub layer2_noise: Mat<f64>,
    /// What a walked step's mean error scatters by (m²): layer 1's noise variance.
    pub obs_noise_var: [f64; 2],
    /// The saturating cost's width σ_e (m); its target is zero error.
    pub cost_sigma_m: f64,
    pub grid: OffsetGrid,
    /// The step state holds the sensed platform pitch (`hgp.tilt_input`).
    pub tilt_input: bool,
    /// Largest |offset| (rad) the coordinate descent considers per group; empty: the
    /// grid's range for every group (`hgp.offset_limit_rad`).
    pub group_limit_rad: Vec<f64>,
}

/// The planner's choice for one step state.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// One offset per group (rad).
    pub offset_rad: Vec<f64>,
    pub expected_cost: f64,
    /// Candidates whose cost was computed.
    pub evaluations: usize,
}

impl GaitStepModel {
    pub fn groups_len(&self) -> usize {
        self.groups.len()
    }

    /// Width of a model input row.
    pub fn input_dim(&self) -> usize {
        state_columns(self.tilt_input) + 2 * self.groups.len()
    }

    /// The ten-joint action of one offset per group.
    pub fn action(&self, offset_rad: &[f64], action_dim: usize) -> Vec<f64> {
        let mut a = vec![0.0; action_dim];
        for (g, &v) in self.groups.iter().zip(offset_rad) {
            for &j in g {
                a[j] = v;
            }
        }
        a
    }

    /// Predicted mean error and its variance (a walked step's: latent + observation noise)
    /// under layer 2, for every candidate offset at one step state.
    pub fn predict(
        &self,
        prev_error_m: [f64; 2],
        context: StepContext,
        prev: &[f64],
        candidates: &[Vec<f64>],
    ) -> Vec<([f64; 2], [f64; 2])> {
        predict_with(
            &self.layer2,
            self.obs_noise_var,
            prev_error_m,
            context,
            prev,
            candidates,
        )
    }

    /// Expected saturating cost of each candidate offset.
    pub fn expected_costs(
        &self,
        prev_error_m: [f64; 2],
        context: StepContext,
        prev: &[f64],
        candidates: &[Vec<f64>],
    ) -> Vec<f64> {
        let cost = SaturatingCost {
            target_m: [0.0, 0.0],
            sigma_m: self.cost_sigma_m,
        };
        self.predict(prev_error_m, context, prev, candidates)
            .into_iter()
            .map(|(mean, var)| cost.expected_diag(mean, var))
            .collect()
    }

    /// The offset of least expected cost (module doc) by `search`; coordinate descent
    /// starts at the offsets held in the step before (the incumbent) and moves one group at
    /// a time to its best level, the others held, until a sweep gains nothing. A bound on
    /// the change from one step to the next keeps the plan where walked steps have been:
    /// the model is trusted near its data, and a swing across the range in one step (which
    /// no random step of the collection made) can fell the robot.
    /// Ties go to the earlier candidate.
    pub fn decide(
        &self,
        prev_error_m: [f64; 2],
        context: StepContext,
        prev: &[f64],
        search: Search,
    ) -> Decision {
        let g = self.groups.len();
        let levels = self.grid.levels;
        let argmin = |costs: &[f64]| {
            costs
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |best, (i, &c)| {
                        if c < best.1 {
                            (i, c)
                        } else {
                            best
                        }
                    },
                )
        };
        let sweeps = match search {
            Search::Exhaustive => {
                let combos = levels.checked_pow(g as u32).unwrap_or(usize::MAX);
                let candidates: Vec<Vec<f64>> = (0..combos.min(MAX_EXHAUSTIVE))
                    .map(|mut c| {
                        (0..g)
                            .map(|_| {
                                let k = c % levels;
                                c /= levels;
                                self.grid.value(k)
                            })
                            .collect()
                    })
                    .collect();
                let costs = self.expected_costs(prev_error_m, context, prev, &candidates);
                let (best, cost) = argmin(&costs);
                return Decision {
                    offset_rad: candidates[best].clone(),
                    expected_cost: cost,
                    evaluations: candidates.len(),
                };
            }
            Search::CoordinateDescent {
                sweeps,
                max_change_rad,
            } => (sweeps, max_change_rad),
        };
        let (sweeps, max_change_rad) = sweeps;
        // Half a level of slack: the start is the level nearest the step before's offset.
        let slack = 0.5 * self.grid.range_rad / (levels - 1) as f64;
        let within_limit = |d: usize, v: f64| {
            self.group_limit_rad
                .get(d)
                .is_none_or(|&limit| v.abs() <= limit + 1e-12)
        };
        let allowed = |d: usize, v: f64| {
            within_limit(d, v)
                && (max_change_rad <= 0.0
                    || (v - prev.get(d).copied().unwrap_or(0.0)).abs() <= max_change_rad + slack)
        };
        let snap = |v: f64| self.grid.value(self.grid.nearest(v));
        let mut current: Vec<f64> = prev
            .iter()
            .enumerate()
            .map(|(d, &v)| {
                let limit = self
                    .group_limit_rad
                    .get(d)
                    .copied()
                    .unwrap_or(f64::INFINITY);
                snap(v.clamp(-limit, limit))
            })
            .collect();
        current.resize(g, self.grid.value(self.grid.nearest(0.0)));
        let mut best_cost = self.expected_costs(prev_error_m, context, prev, &[current.clone()])[0];
        let mut evaluations = 1;
        for _sweep in 0..sweeps {
            let before = best_cost;
            for d in 0..g {
                let candidates: Vec<Vec<f64>> = (0..levels)
                    .map(|k| self.grid.value(k))
                    .filter(|&v| allowed(d, v))
                    .map(|v| {
                        let mut c = current.clone();
                        c[d] = v;
                        c
                    })
                    .collect();
                let costs = self.expected_costs(prev_error_m, context, prev, &candidates);
                evaluations += candidates.len();
                let (k, c) = argmin(&costs);
                if c < best_cost {
                    best_cost = c;
                    current = candidates[k].clone();
                }
            }
            if best_cost >= before {
                break;
            }
        }
        Decision {
            offset_rad: current,
            expected_cost: best_cost,
            evaluations,
        }
    }
}

/// How [`GaitStepModel::decide`] searches the offsets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Search {
    /// Every level combination (at most [`MAX_EXHAUSTIVE`]).
    Exhaustive,
    /// Coordinate descent from the step before's offsets, at most `sweeps` sweeps, each
    /// group's offset within `max_change_rad` of the step before's (0: anywhere).
    CoordinateDescent { sweeps: usize, max_change_rad: f64 },
}

/// What [`action_table`] makes its rows from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableSettings {
    /// Gait steps planned at most (evenly spaced over the dataset's).
    pub steps: usize,
    /// Rows per planned step (`hgp.table_rows_per_step`): 1, the state after the step's
    /// first counted transition; n > 1, n of the step's control steps evenly spaced, each
    /// its state as the actor sees it before it acts; 0, every control step of the step.
    /// Every row of a step has the step's planned offset: the plan holds it over the step.
    pub rows_per_step: usize,
    /// The offsets are searched within ±this (rad) and the model's range, whichever is
    /// smaller: the actor's bound, so that every target is an output the actor can reach
    /// (the nearest reachable offset to a plan beyond it is not the best reachable one).
    pub bound_rad: f64,
    pub search: Search,
}

/// HRL's initial control inputs from the planner: for up to `settings.steps` steps of
/// `steps` (evenly spaced), control states of the step ([`TableSettings::rows_per_step`])
/// and the planner's offsets for the step's state, as a ten-joint action; σ_A is half a
/// level on the planned joints (the planner keeps one action, not a distribution).
pub fn action_table(
    t: &Transitions,
    steps: &[GaitStep],
    model: &GaitStepModel,
    settings: &TableSettings,
) -> ActionTable {
    let (sd, ad) = (t.state_dim, t.action_dim);
    let rows = settings.steps;
    let chosen: Vec<&GaitStep> = if steps.len() <= rows {
        steps.iter().collect()
    } else {
        (0..rows).map(|i| &steps[i * steps.len() / rows]).collect()
    };
    let range = model.grid.range_rad.min(settings.bound_rad);
    let narrowed;
    let model = if range < model.grid.range_rad {
        let mut m = model.clone();
        m.grid.range_rad = range;
        narrowed = m;
        &narrowed
    } else {
        model
    };
    let half_level = model.grid.range_rad / (model.grid.levels - 1) as f64;
    let planned = model.action(&vec![half_level; model.groups_len()], ad);
    let mut table_rows = Vec::new();
    for s in chosen {
        let Some(first) = s.rows.clone().find(|&r| t.physical_single_support[r]) else {
            continue;
        };
        let d = model.decide(
            s.prev_error_m,
            s.context,
            &s.prev_offset_rad,
            settings.search,
        );
        let mean_rad = model.action(&d.offset_rad, ad);
        let row = |state: &[f64], r: usize| ActionTableRow {
            state: state.to_vec(),
            mean_rad: mean_rad.clone(),
            std_rad: planned.clone(),
            expected_cost: d.expected_cost,
            support_foot: t.support_foot[r],
            platform_pitch_rad: Some(t.platform_pitch_rad[r]),
        };
        let n = s.rows.len();
        match settings.rows_per_step {
            1 => table_rows.push(row(t.next_state(first), first)),
            k => {
                let k = if k == 0 { n } else { k.min(n) };
                for j in 0..k {
                    let r = s.rows.start + j * n / k;
                    table_rows.push(row(t.state(r), r));
                }
            }
        }
    }
    ActionTable {
        state_dim: sd,
        action_dim: ad,
        rows: table_rows,
    }
}

/// Predictions of `gp` (inputs [z, o]) for candidates at one step state.
pub fn predict_with(
    gp: &GpModel,
    obs_noise_var: [f64; 2],
    prev_error_m: [f64; 2],
    context: StepContext,
    prev: &[f64],
    candidates: &[Vec<f64>],
) -> Vec<([f64; 2], [f64; 2])> {
    if candidates.is_empty() {
        return Vec::new();
    }
    let rows: Vec<Vec<f64>> = candidates
        .iter()
        .map(|o| input_row(prev_error_m, context, prev, o))
        .collect();
    let x = rows_matrix(&rows);
    let p = gp.predict_all(x.as_ref());
    (0..candidates.len())
        .map(|i| {
            (
                [p[0].mean[i], p[1].mean[i]],
                [
                    p[0].var[i] + obs_noise_var[0],
                    p[1].var[i] + obs_noise_var[1],
                ],
            )
        })
        .collect()
}

pub fn rows_matrix(rows: &[Vec<f64>]) -> Mat<f64> {
    let width = rows.first().map_or(0, Vec::len);
    Mat::from_fn(rows.len(), width, |i, j| rows[i][j])
}

/// How well a model predicts held-out gait steps, beside "no change" (ē_k = ē_{k−1}) and
/// the training mean; and how the predicted and the measured answer to the first group's
/// offset compare.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepAccuracy {
    pub holdout_steps: usize,
    /// RMSE of the held-out steps' mean error, per coordinate (m).
    pub rmse_m: [f64; 2],
    pub rmse_no_change_m: [f64; 2],
    pub rmse_mean_m: [f64; 2],
    /// Open-loop predictions k gait steps ahead (each step's predicted error fed as the
    /// next one's ē_prev, the offsets as walked): (k, RMSE per coordinate), against no
    /// change over the same k steps.
    pub open_loop: Vec<OpenLoopAccuracy>,
    /// d ē_x / d o of the first group, in m per rad: the measured one (least squares of
    /// the held-out steps' error on their offsets and state) and the model's (central
    /// difference of its mean at those steps, averaged).
    pub measured_slope_m_per_rad: f64,
    pub predicted_slope_m_per_rad: f64,
}

/// The open-loop error k gait steps ahead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenLoopAccuracy {
    pub gait_steps: usize,
    pub control_steps: usize,
    pub runs: usize,
    pub rmse_m: [f64; 2],
    pub rmse_no_change_m: [f64; 2],
}

/// Everything `fit` produced.
#[derive(Debug, Clone)]
pub struct GaitStepFit {
    pub model: GaitStepModel,
    pub train_steps: usize,
    pub accuracy: Option<StepAccuracy>,
    pub layer1_reports: Vec<FitReport>,
    pub layer2_reports: Vec<FitReport>,
    /// The representative step states (inputs without the offset) of layer 2.
    pub representative: Vec<Vec<f64>>,
}

/// Settings of [`fit`].
#[derive(Debug, Clone)]
pub struct FitSettings {
    pub model: ModelSettings,
    pub representative_states: usize,
    pub candidate_actions: usize,
    pub holdout_fraction: f64,
    pub cost_sigma_m: f64,
    pub grid: OffsetGrid,
    /// Control steps per gait step (for the report).
    pub control_steps_per_gait_step: usize,
}

fn column_matrix(steps: &[&GaitStep]) -> (Mat<f64>, Mat<f64>) {
    let rows: Vec<Vec<f64>> = steps.iter().map(|s| s.input()).collect();
    (
        rows_matrix(&rows),
        Mat::from_fn(steps.len(), 2, |i, c| steps[i].error_m[c]),
    )
}

/// Fits both layers on the walked steps (episodes held out whole for the accuracy).
pub fn fit(
    steps: &[GaitStep],
    groups: Vec<Vec<usize>>,
    settings: &FitSettings,
    seed: u64,
) -> Result<GaitStepFit, HgpError> {
    if groups.is_empty() {
        return Err(HgpError::Data(
            "the dataset's actions are all zero: nothing for the gait-step model to learn".into(),
        ));
    }
    let (holdout, train) = split_holdout(steps, settings.holdout_fraction, seed);
    if train.len() < MIN_STEPS {
        return Err(HgpError::Data(format!(
            "the dataset has {} gait steps with at least {MIN_COUNTED_STEPS} counted control \
             steps to fit on (needs {MIN_STEPS}): collect more or longer episodes",
            train.len()
        )));
    }
    let (x1, y1) = column_matrix(&train);
    let mut rng1 = rng_for(seed, &[stream::FIT_HGP, 0x6753_0001]);
    let (layer1, layer1_reports) =
        GpModel::fit(x1.as_ref(), y1.as_ref(), None, &settings.model, &mut rng1)?;
    let obs_noise_var = [layer1.noise_var(0), layer1.noise_var(1)];

    // Layer 2: representative step states × candidate offsets, predicted by layer 1.
    let g = groups.len();
    let tilt_input = steps.first().is_some_and(|s| s.context.tilt_rad.is_some());
    let columns = state_columns(tilt_input) + g;
    let states: Vec<Vec<f64>> = train
        .iter()
        .map(|s| s.input()[..columns].to_vec())
        .collect();
    let mut rng2 = rng_for(seed, &[stream::FIT_HGP, 0x6753_0002]);
    let representative = kmeans_rows(&states, settings.representative_states, &mut rng2);
    let mut rows = Vec::new();
    for z in &representative {
        for c in 0..=settings.candidate_actions {
            let offset: Vec<f64> = (0..g)
                .map(|_| {
                    if c == 0 {
                        0.0
                    } else {
                        settings
                            .grid
                            .value(rng2.random_range(0..settings.grid.levels))
                    }
                })
                .collect();
            let mut row = z.clone();
            row.extend(offset);
            rows.push(row);
        }
    }
    let x2 = rows_matrix(&rows);
    let p = layer1.predict_all(x2.as_ref());
    let y2 = Mat::from_fn(rows.len(), 2, |i, c| p[c].mean[i]);
    let noise2 = Mat::from_fn(rows.len(), 2, |i, c| p[c].var[i].max(0.0));
    let mut rng3 = rng_for(seed, &[stream::FIT_HGP, 0x6753_0003]);
    let (layer2, layer2_reports) = GpModel::fit(
        x2.as_ref(),
        y2.as_ref(),
        Some(noise2.as_ref()),
        &settings.model,
        &mut rng3,
    )?;
    let model = GaitStepModel {
        groups,
        layer1,
        layer2,
        layer2_x: x2,
        layer2_y: y2,
        layer2_noise: noise2,
        obs_noise_var,
        cost_sigma_m: settings.cost_sigma_m,
        grid: settings.grid,
        tilt_input,
        group_limit_rad: Vec::new(),
    };
    let accuracy =
        (!holdout.is_empty()).then(|| accuracy(&model, &train, &holdout, steps, settings));
    Ok(GaitStepFit {
        model,
        train_steps: train.len(),
        accuracy,
        layer1_reports,
        layer2_reports,
        representative,
    })
}

/// Holds out a seeded fraction of the steps, whole episodes at a time (consecutive steps
/// of one episode share the predecessor chain: [`GaitStep::prev_error_m`]).
fn split_holdout(steps: &[GaitStep], fraction: f64, seed: u64) -> (Vec<&GaitStep>, Vec<&GaitStep>) {
    let mut rng = rng_for(seed, &[stream::FIT_HGP, 0x6753_0004]);
    let episodes = episode_runs(steps);
    let mut holdout = Vec::new();
    let mut train = Vec::new();
    for run in episodes {
        let out = fraction > 0.0 && rng.random::<f64>() < fraction;
        for s in &steps[run] {
            if out {
                holdout.push(s);
            } else {
                train.push(s);
            }
        }
    }
    (holdout, train)
}

/// Index ranges of consecutive steps that chain (each step's predecessor is the one before
/// it): a new run starts where a step's ē_prev is not the step before's error.
fn episode_runs(steps: &[GaitStep]) -> Vec<std::ops::Range<usize>> {
    let mut runs = Vec::new();
    let mut start = 0;
    for i in 1..=steps.len() {
        let chained = i < steps.len()
            && steps[i].prev_error_m == steps[i - 1].error_m
            && steps[i].prev_offset_rad == steps[i - 1].offset_rad;
        if !chained {
            runs.push(start..i);
            start = i;
        }
    }
    runs
}

fn rmse(pairs: impl Iterator<Item = ([f64; 2], [f64; 2])>) -> [f64; 2] {
    let (mut se, mut n) = ([0.0; 2], 0usize);
    for (a, b) in pairs {
        for c in 0..2 {
            se[c] += (a[c] - b[c]).powi(2);
        }
        n += 1;
    }
    let n = n.max(1) as f64;
    [(se[0] / n).sqrt(), (se[1] / n).sqrt()]
}

fn accuracy(
    model: &GaitStepModel,
    train: &[&GaitStep],
    holdout: &[&GaitStep],
    all: &[GaitStep],
    settings: &FitSettings,
) -> StepAccuracy {
    let g = model.groups.len();
    let (xh, _) = column_matrix(holdout);
    let p = model.layer2.predict_all(xh.as_ref());
    let predicted: Vec<[f64; 2]> = (0..holdout.len())
        .map(|i| [p[0].mean[i], p[1].mean[i]])
        .collect();
    let nt = train.len() as f64;
    let mean = [
        train.iter().map(|s| s.error_m[0]).sum::<f64>() / nt,
        train.iter().map(|s| s.error_m[1]).sum::<f64>() / nt,
    ];
    let rmse_m = rmse(holdout.iter().zip(&predicted).map(|(s, p)| (s.error_m, *p)));
    let rmse_no_change_m = rmse(holdout.iter().map(|s| (s.error_m, s.prev_error_m)));
    let rmse_mean_m = rmse(holdout.iter().map(|s| (s.error_m, mean)));

    // Open loop over the held-out episodes' chains.
    let held: std::collections::HashSet<*const GaitStep> =
        holdout.iter().map(|s| *s as *const GaitStep).collect();
    let chains: Vec<&[GaitStep]> = episode_runs(all)
        .into_iter()
        .map(|r| &all[r])
        .filter(|c| held.contains(&(&c[0] as *const GaitStep)))
        .collect();
    let open_loop = [1usize, 2, 3]
        .iter()
        .map(|&k| {
            let (mut model_pairs, mut flat_pairs) = (Vec::new(), Vec::new());
            for chain in &chains {
                for start in 0..chain.len().saturating_sub(k - 1) {
                    let mut e = chain[start].prev_error_m;
                    for s in &chain[start..start + k] {
                        let pred = predict_with(
                            &model.layer2,
                            [0.0; 2],
                            e,
                            s.context,
                            &s.prev_offset_rad,
                            std::slice::from_ref(&s.offset_rad),
                        );
                        e = pred[0].0;
                    }
                    let last = &chain[start + k - 1];
                    model_pairs.push((last.error_m, e));
                    flat_pairs.push((last.error_m, chain[start].prev_error_m));
                }
            }
            OpenLoopAccuracy {
                gait_steps: k,
                control_steps: k * settings.control_steps_per_gait_step,
                runs: model_pairs.len(),
                rmse_m: rmse(model_pairs.into_iter()),
                rmse_no_change_m: rmse(flat_pairs.into_iter()),
            }
        })
        .collect();

    // The answer to the first group's offset: measured by least squares on the held-out
    // steps (error x on [1, z, o]), predicted by the model's central difference.
    let rows: Vec<Vec<f64>> = holdout
        .iter()
        .map(|s| {
            let mut r = vec![1.0];
            r.extend(s.input());
            r
        })
        .collect();
    let targets: Vec<f64> = holdout.iter().map(|s| s.error_m[0]).collect();
    let measured_slope_m_per_rad = least_squares(&rows, &targets)
        .map(|beta| beta[1 + state_columns(model.tilt_input) + g])
        .unwrap_or(f64::NAN);
    let h = 0.01;
    let mut slope_sum = 0.0;
    for s in holdout {
        let mut up = s.offset_rad.clone();
        let mut down = s.offset_rad.clone();
        up[0] += h;
        down[0] -= h;
        let p = model.predict(s.prev_error_m, s.context, &s.prev_offset_rad, &[up, down]);
        slope_sum += (p[0].0[0] - p[1].0[0]) / (2.0 * h);
    }
    StepAccuracy {
        holdout_steps: holdout.len(),
        rmse_m,
        rmse_no_change_m,
        rmse_mean_m,
        open_loop,
        measured_slope_m_per_rad,
        predicted_slope_m_per_rad: slope_sum / holdout.len() as f64,
    }
}

/// Least squares by the normal equations with a vanishing ridge (a constant column, such
/// as a coordinate the data never varies, gets a zero coefficient instead of a singular
/// system); `None` when they are still singular.
fn least_squares(rows: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    let p = rows.first()?.len();
    let mut a = vec![vec![0.0; p + 1]; p];
    for (r, &t) in rows.iter().zip(y) {
        for i in 0..p {
            for j in 0..p {
                a[i][j] += r[i] * r[j];
            }
            a[i][p] += r[i] * t;
        }
    }
    for (i, row) in a.iter_mut().enumerate() {
        row[i] += 1e-12 * (1.0 + row[i]);
    }
    // Gauss-Jordan with partial pivoting.
    for col in 0..p {
        let pivot = (col..p).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, pivot);
        for i in 0..p {
            if i != col {
                let f = a[i][col] / a[col][col];
                for j in col..=p {
                    a[i][j] -= f * a[col][j];
                }
            }
        }
    }
    Some((0..p).map(|i| a[i][p] / a[i][i]).collect())
}

/// k-means (k-means++ seeding, Lloyd iterations) on normalised rows; the row nearest each
/// centre (distinct), raw.
fn kmeans_rows(rows: &[Vec<f64>], k: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let m = rows_matrix(rows);
    let norm = Normalisation::of_columns(m.as_ref());
    let pts: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.iter()
                .enumerate()
                .map(|(j, v)| (v - norm.mean[j]) / norm.std[j])
                .collect()
        })
        .collect();
    let chosen = kmeans_nearest(&pts, k, rng);
    chosen.into_iter().map(|i| rows[i].clone()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::target::desired_cop_m;
    use crate::task::StepInfo;
    use rand_distr::{Distribution, Normal};

    /// A linear plant with a non-minimum-phase answer, on the gait's clock: the CoP error
    /// relaxes toward bias + K·u (K > 0, so the lasting answer to u > 0 is up), but its first
    /// answer to a change of u is −C·Δu, larger than the relaxation's 0.06·K·u: one step
    /// after a change, the error moves the other way. 50 control steps per gait step, the
    /// middle 30 counted, the sides alternating.
    struct Plant;
    const BIAS_M: f64 = -0.02;
    const K_M_PER_RAD: f64 = 0.3;
    const C_M_PER_RAD: f64 = 0.05;
    const STEPS_PER_GAIT_STEP: u32 = 50;

    impl Plant {
        /// `held`: one random offset per gait step; otherwise one per control step.
        fn transitions(held: bool, episodes: u32, seed: u64) -> Transitions {
            let mut rng = rng_for(seed, &[]);
            let noise = Normal::new(0.0, 0.0005).unwrap();
            let mut t = Transitions {
                state_dim: 2,
                action_dim: crate::task::ACTION_DIM,
                ..Transitions::default()
            };
            let level = |rng: &mut Rng| -0.03 + 0.006 * rng.random_range(0..11) as f64;
            for episode in 0..episodes {
                let (mut e, mut u_prev, mut u) = (BIAS_M, 0.0, 0.0);
                for step in 0..250u32 {
                    let gait_step = step / STEPS_PER_GAIT_STEP;
                    if !held || step % STEPS_PER_GAIT_STEP == 0 {
                        u = level(&mut rng);
                    }
                    let foot = if gait_step % 2 == 0 {
                        Foot::Left
                    } else {
                        Foot::Right
                    };
                    let d = desired_cop_m(foot, [0.0; 2]);
                    let state = [d[0] + e, d[1]];
                    let next_e = 0.94 * e + 0.06 * (BIAS_M + K_M_PER_RAD * u)
                        - C_M_PER_RAD * (u - u_prev)
                        + noise.sample(&mut rng);
                    let end = step + 1;
                    let within = end % STEPS_PER_GAIT_STEP;
                    let next_foot = if (end / STEPS_PER_GAIT_STEP) % 2 == 0 {
                        Foot::Left
                    } else {
                        Foot::Right
                    };
                    let dn = desired_cop_m(next_foot, [0.0; 2]);
                    let mut action = vec![0.0; crate::task::ACTION_DIM];
                    action[3] = u;
                    action[8] = u;
                    t.states.extend(state);
                    t.actions.extend(&action);
                    t.next_states.extend([dn[0] + next_e, dn[1]]);
                    t.rewards.push(0.0);
                    t.terminated.push(false);
                    t.truncated.push(end == 250);
                    t.episode.push(episode);
                    t.step.push(step);
                    t.time_s.push(0.02 * f64::from(end));
                    t.platform_pitch_rad.push(0.0);
                    t.support_foot.push(next_foot);
                    t.gait_cycle_phase.push(
                        f64::from(end % (2 * STEPS_PER_GAIT_STEP))
                            / f64::from(2 * STEPS_PER_GAIT_STEP),
                    );
                    t.physical_single_support.push((10..40).contains(&within));
                    e = next_e;
                    u_prev = u;
                }
            }
            t
        }
    }

    /// The one-step model's table points the offset the wrong way (its first answer); the
    /// gait-step planner, on held data of the same plant, finds the lasting answer's sign.
    #[test]
    fn the_gait_step_planner_finds_the_sign_the_one_step_argmin_misses() {
        // The one-step (control-step) HGP on per-step random actions.
        let per_step = Plant::transitions(false, 12, 1);
        let config = crate::hgp::config::HgpConfig {
            max_transitions: 800,
            max_iters: 40,
            representative_states: 8,
            candidate_actions: 8,
            action_range_rad: 0.03,
            searched_joints: vec!["LAnklePitch".into(), "RAnklePitch".into()],
            ..Default::default()
        };
        let one_step = crate::hgp::fit_hgp(&per_step, &config, [0.0; 2], 3).unwrap();
        let behind: Vec<f64> = one_step
            .table
            .rows
            .iter()
            .filter(|r| r.state[0] - desired_cop_m(r.support_foot, [0.0; 2])[0] < -0.01)
            .map(|r| r.mean_rad[3])
            .collect();
        assert!(!behind.is_empty());
        let mean_one_step = behind.iter().sum::<f64>() / behind.len() as f64;
        assert!(
            mean_one_step < 0.0,
            "the one-step table should push the wrong way here: {behind:?}"
        );

        // The gait-step model on held offsets.
        let held = Plant::transitions(true, 40, 2);
        let groups = action_groups(&held);
        assert_eq!(groups, vec![vec![3, 8]]);
        let steps = extract_steps(&held, &groups, false, |f| desired_cop_m(f, [0.0; 2])).unwrap();
        // 5 gait steps an episode: the weight-shift-free first one counts, the cut last not.
        assert_eq!(steps.len(), 40 * 4);
        let settings = FitSettings {
            model: ModelSettings::default(),
            representative_states: 10,
            candidate_actions: 8,
            holdout_fraction: 0.1,
            cost_sigma_m: 0.01,
            grid: grid(),
            control_steps_per_gait_step: 50,
        };
        let fit = fit(&steps, groups, &settings, 4).unwrap();
        let d = fit.model.decide(
            [BIAS_M, 0.0],
            StepContext::new(Foot::Left, None),
            &[0.0],
            Search::Exhaustive,
        );
        // The lasting answer: bias + K·u = 0 at u ≈ +0.067 rad.
        assert!(
            d.offset_rad[0] > 0.02,
            "the gait-step planner should push the right way: {d:?}"
        );
        // Coordinate descent from the other side (the step before held −0.1): its cost falls
        // with every sweep (never rises), down to the exhaustive search's from there.
        let best = fit.model.decide(
            [BIAS_M, 0.0],
            StepContext::new(Foot::Left, None),
            &[-0.1],
            Search::Exhaustive,
        );
        let costs: Vec<f64> = (0..=2)
            .map(|sweeps| {
                fit.model
                    .decide(
                        [BIAS_M, 0.0],
                        StepContext::new(Foot::Left, None),
                        &[-0.1],
                        Search::CoordinateDescent {
                            sweeps,
                            max_change_rad: 0.0,
                        },
                    )
                    .expected_cost
            })
            .collect();
        assert!(costs[1] < costs[0], "{costs:?}");
        assert!(costs[2] <= costs[1], "{costs:?}");
        assert!(
            (costs[2] - best.expected_cost).abs() < 1e-12,
            "{costs:?} vs {best:?}"
        );
        assert!(best.offset_rad[0] > 0.02, "{best:?}");
        // HRL's table: searched within the actor's bound, the best reachable offset (the
        // bound's edge here, where the lasting answer lies beyond it), one row per step or
        // one per control step of the step, each with the step's plan.
        let table = |rows_per_step| {
            action_table(
                &held,
                &steps,
                &fit.model,
                &TableSettings {
                    steps: 10,
                    rows_per_step,
                    bound_rad: 0.02,
                    search: Search::Exhaustive,
                },
            )
        };
        let first = table(1);
        assert_eq!(first.rows.len(), 10);
        let behind = |t: &ActionTable| {
            t.rows
                .iter()
                .filter(|r| r.state[0] - desired_cop_m(r.support_foot, [0.0; 2])[0] < -0.01)
                .map(|r| r.mean_rad[3])
                .collect::<Vec<_>>()
        };
        assert!(!behind(&first).is_empty());
        assert!(behind(&first).iter().all(|&a| (a - 0.02).abs() < 1e-12));
        let every = table(0);
        assert_eq!(every.rows.len(), 10 * STEPS_PER_GAIT_STEP as usize);
        for t in [&first, &every] {
            assert!(t
                .rows
                .iter()
                .all(|r| r.mean_rad.iter().all(|a| a.abs() <= 0.02)));
        }
        // Every control step of a planned step has the step's plan and its own state.
        let n = STEPS_PER_GAIT_STEP as usize;
        let plan = &every.rows[..n];
        assert!(plan.iter().all(|r| r.mean_rad == plan[0].mean_rad));
        assert_eq!(plan[0].state, held.state(steps[0].rows.start));
        assert_eq!(table(5).rows.len(), 10 * 5);
        let a = fit.accuracy.as_ref().unwrap();
        assert!(a.rmse_m[0] < a.rmse_mean_m[0], "{a:?}");
        assert!(
            a.measured_slope_m_per_rad > 0.0 && a.predicted_slope_m_per_rad > 0.0,
            "{a:?}"
        );
    }

    fn grid() -> OffsetGrid {
        OffsetGrid {
            levels: 11,
            range_rad: 0.1,
        }
    }

    /// A small fit of the plant's held steps, for the controller's tests.
    fn small_fit_settings() -> FitSettings {
        FitSettings {
            model: ModelSettings::default(),
            representative_states: 5,
            candidate_actions: 4,
            holdout_fraction: 0.0,
            cost_sigma_m: 0.01,
            grid: grid(),
            control_steps_per_gait_step: 50,
        }
    }

    /// The controller on the plant: every gait step it walks joins the pool, which never
    /// holds more than its cap, and layer 2 is always D2 plus the pool; a frozen copy
    /// (learning off) adds nothing.
    #[test]
    fn the_controller_learns_from_walked_steps_within_its_memory_bound() {
        use crate::hgp::config::HgpConfig;
        use crate::hgp::gait_step_controller::GaitStepController;
        let held = Plant::transitions(true, 20, 5);
        let groups = action_groups(&held);
        let steps = extract_steps(&held, &groups, false, |f| desired_cop_m(f, [0.0; 2])).unwrap();
        let fit = fit(&steps, groups, &small_fit_settings(), 6).unwrap();
        let base = fit.model.layer2_x.nrows();
        let config = HgpConfig {
            refit_every: 1,
            max_online_points: 7,
            refit_every_episodes: 2,
            max_iters: 10,
            ..Default::default()
        };
        let mut c = GaitStepController::from_parts(fit.model, config);
        let mut frozen = c.clone();
        for episode in 0..6 {
            c.begin_episode(true).unwrap();
            frozen.begin_episode(false).unwrap();
            for step in 0..250u32 {
                let within = step % STEPS_PER_GAIT_STEP;
                let foot = if (step / STEPS_PER_GAIT_STEP) % 2 == 0 {
                    Foot::Left
                } else {
                    Foot::Right
                };
                let info = StepInfo {
                    gait_cycle_phase: f64::from(step % 100) / 100.0,
                    physical_single_support: (10..40).contains(&within),
                    support_foot: foot,
                    measured_cop_m: [0.01 * f64::from(episode) - 0.02, 0.0],
                    desired_cop_m: [0.0, 0.0],
                    ..StepInfo::standing(foot)
                };
                let a = c.act(&info, true).unwrap();
                assert_eq!(a[3], a[8]);
                frozen.act(&info, false).unwrap();
                assert!(c.online().len() <= 7);
                assert_eq!(c.model().layer2_x.nrows(), base + c.online().len());
            }
        }
        // 4 complete gait steps an episode (the fifth is cut), the first episode's too.
        assert_eq!(c.online().seen(), 6 * 4);
        assert_eq!(c.online().len(), 7);
        assert!(c.hyper_refits() >= 2, "{}", c.hyper_refits());
        assert_eq!(frozen.online().seen(), 0);
        assert_eq!(frozen.model().layer2_x.nrows(), base);
    }

    /// With `hgp.plan_tilt_within_data` a step is planned for the nearest pitch the
    /// offline data hold; without it, for the platform's own.
    #[test]
    fn the_controller_plans_beyond_the_data_s_pitches_as_at_their_edge() {
        use crate::hgp::config::HgpConfig;
        use crate::hgp::gait_step_controller::GaitStepController;
        let mut held = Plant::transitions(true, 6, 5);
        // Each episode on its own slope, which biases its CoP x error (0.2 m per rad), so
        // that the plan depends on the pitch.
        for i in 0..held.len() {
            let pitch = -0.1 + 0.1 * f64::from(held.episode[i] % 3);
            held.platform_pitch_rad[i] = pitch;
            held.states[2 * i] += 0.2 * pitch;
            held.next_states[2 * i] += 0.2 * pitch;
        }
        let groups = action_groups(&held);
        let steps = extract_steps(&held, &groups, true, |f| desired_cop_m(f, [0.0; 2])).unwrap();
        let fit = fit(&steps, groups, &small_fit_settings(), 6).unwrap();
        assert!(fit.model.tilt_input);
        let within = GaitStepController::from_parts(
            fit.model.clone(),
            HgpConfig {
                plan_tilt_within_data: true,
                ..Default::default()
            },
        );
        assert_eq!(within.planning_tilt(0.3), 0.1);
        assert_eq!(within.planning_tilt(-0.25), -0.1);
        assert_eq!(within.planning_tilt(0.04), 0.04);
        let free = GaitStepController::from_parts(fit.model.clone(), HgpConfig::default());
        assert_eq!(free.planning_tilt(0.3), 0.3);
        // The controller acts on it: its first step at 0.3 rad is its step at 0.1, which
        // the model plans otherwise.
        let first_action = |c: &GaitStepController, pitch: f64| {
            let mut c = c.clone();
            c.begin_episode(false).unwrap();
            let info = StepInfo {
                platform_pitch_rad: pitch,
                ..StepInfo::standing(Foot::Left)
            };
            c.act(&info, false).unwrap()
        };
        assert_eq!(first_action(&within, 0.3), first_action(&within, 0.1));
        assert_ne!(first_action(&free, 0.3), first_action(&free, 0.1));

        // `hgp.offset_limit_rad`: every candidate of the descent within the group's limit,
        // from any start; none, the plant's lasting answer pushes to the grid's edge.
        let search = Search::CoordinateDescent {
            sweeps: 3,
            max_change_rad: 0.0,
        };
        let context = StepContext::new(Foot::Left, Some(0.0));
        let unlimited = fit.model.decide([BIAS_M, 0.0], context, &[0.0], search);
        assert!(unlimited.offset_rad[0].abs() > 0.02, "{unlimited:?}");
        let limited = GaitStepController::from_parts(
            fit.model,
            HgpConfig {
                offset_limit_rad: vec![0.02],
                ..Default::default()
            },
        );
        for prev in [-0.1, 0.0, 0.1] {
            let d = limited
                .model()
                .decide([BIAS_M, 0.0], context, &[prev], search);
            assert!(d.offset_rad[0].abs() <= 0.02 + 1e-12, "{prev}: {d:?}");
        }
    }

    #[test]
    fn grid_values_and_nearest_levels_round_trip() {
        let g = grid();
        for k in 0..11 {
            assert_eq!(g.nearest(g.value(k)), k);
        }
        assert!((g.value(5)).abs() < 1e-15);
        assert_eq!(g.nearest(-5.0), 0);
        assert_eq!(g.nearest(5.0), 10);
    }

    #[test]
    fn least_squares_recovers_a_linear_law() {
        let rows: Vec<Vec<f64>> = (0..30)
            .map(|i| vec![1.0, (i as f64).sin(), (i as f64 * 0.7).cos()])
            .collect();
        let y: Vec<f64> = rows.iter().map(|r| 0.5 - 2.0 * r[1] + 3.0 * r[2]).collect();
        let b = least_squares(&rows, &y).unwrap();
        for (got, want) in b.iter().zip([0.5, -2.0, 3.0]) {
            assert!((got - want).abs() < 1e-9, "{b:?}");
        }
    }
}
