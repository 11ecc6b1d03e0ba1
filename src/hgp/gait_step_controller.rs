//! The model-based controller on the gait-step model (`hgp.planner = "gait-step"`): where
//! each gait step starts it plans the offsets to hold over it (the least expected cost of
//! the step's mean CoP error under layer 2, `GaitStepModel::decide`); when the step ends,
//! the walked step (its state, offsets and measured mean error) joins the on-line pool,
//! and layer 2 is refactored on D2 ∪ pool every `hgp.refit_every` walked steps and refitted
//! with its hyperparameters every `hgp.refit_every_episodes` learning episodes (Algorithm
//! 1, lines 5–12, on the gait step's time scale).
//!
//! The pool is the control-step controller's [`OnlinePool`] (capped at
//! `hgp.max_online_points`, diversity-preserving). A step cut by the episode's end is not
//! added (its mean error is not the step's); a step in which the robot fell is, with the
//! error `gait_step::fall_error` ([`GaitStepController::fell`]), and layer 2 is refactored
//! at once. [`GaitStepCheckpoint`] is
//! everything that changes on line; checkpoints fall between episodes.

use faer::Mat;
use serde::{Deserialize, Serialize};

use super::config::HgpConfig;
use super::gait_step::{
    fall_error, GaitStep, GaitStepModel, Search, StepContext, MIN_COUNTED_STEPS,
};
use super::gait_step_artifact::LoadedGaitStep;
use super::online::{OnlinePoint, OnlinePool};
use super::HgpError;
use crate::gp::model::{from_row_major, to_row_major, StoredModel};
use crate::gp::GpModel;
use crate::task::{gait_step_half, Foot, StepInfo, ACTION_DIM};

/// The step being walked.
#[derive(Debug, Clone, PartialEq)]
struct StepInProgress {
    half: bool,
    side: Foot,
    /// The platform's pitch where the step started (rad), when the model takes it.
    tilt_rad: Option<f64>,
    prev_error_m: [f64; 2],
    prev_offset_rad: Vec<f64>,
    offset_rad: Vec<f64>,
    error_sum_m: [f64; 2],
    counted: usize,
    /// The last measured CoP error (m), counted or not.
    last_error_m: [f64; 2],
}

/// Algorithm 1 on a fitted gait-step model.
#[derive(Debug, Clone)]
pub struct GaitStepController {
    model: GaitStepModel,
    config: HgpConfig,
    base_x: Mat<f64>,
    base_y: Mat<f64>,
    base_noise: Mat<f64>,
    base_scale: Vec<f64>,
    /// The offline data's platform pitches (min, max), where a step is planned
    /// (`hgp.plan_tilt_within_data`); `None`: the platform's own pitch.
    planning_tilt_range_rad: Option<(f64, f64)>,
    online: OnlinePool,
    step: Option<StepInProgress>,
    since_refit: usize,
    refits: usize,
    hyper_refits: usize,
    episodes: usize,
    /// Walked steps added in the current episode (an episode with none is not counted).
    episode_steps: usize,
    decisions: usize,
}

impl GaitStepController {
    pub fn new(loaded: LoadedGaitStep) -> GaitStepController {
        Self::from_parts(loaded.model, loaded.config)
    }

    pub fn from_parts(mut model: GaitStepModel, config: HgpConfig) -> GaitStepController {
        model.group_limit_rad = config.offset_limit_rad.clone();
        let x = &model.layer2_x;
        let planning_tilt_range_rad =
            (config.plan_tilt_within_data && model.tilt_input && x.nrows() > 0).then(|| {
                let column = super::gait_step::state_columns(false);
                (0..x.nrows())
                    .map(|i| x[(i, column)])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                        (lo.min(t), hi.max(t))
                    })
            });
        GaitStepController {
            planning_tilt_range_rad,
            online: OnlinePool::new(config.max_online_points, &model.layer2.input.std),
            base_scale: model.layer2.input.std.clone(),
            base_x: model.layer2_x.clone(),
            base_y: model.layer2_y.clone(),
            base_noise: model.layer2_noise.clone(),
            model,
            config,
            step: None,
            since_refit: 0,
            refits: 0,
            hyper_refits: 0,
            episodes: 0,
            episode_steps: 0,
            decisions: 0,
        }
    }

    /// The pitch a step is planned for (`hgp.plan_tilt_within_data`): `pitch_rad`, or the
    /// nearest within the offline data's pitches.
    pub fn planning_tilt(&self, pitch_rad: f64) -> f64 {
        match self.planning_tilt_range_rad {
            Some((lo, hi)) => pitch_rad.clamp(lo, hi),
            None => pitch_rad,
        }
    }

    pub fn model(&self) -> &GaitStepModel {
        &self.model
    }

    pub fn online(&self) -> &OnlinePool {
        &self.online
    }

    pub fn refits(&self) -> usize {
        self.refits
    }

    pub fn hyper_refits(&self) -> usize {
        self.hyper_refits
    }

    /// Plans made so far.
    pub fn decisions(&self) -> usize {
        self.decisions
    }

    /// Starts an episode: forgets the step in progress and, if the episode before added
    /// walked steps, counts it; refits with hyperparameters on schedule (module doc).
    pub fn begin_episode(&mut self, learning: bool) -> Result<(), HgpError> {
        self.step = None;
        if !learning || self.episode_steps == 0 {
            return Ok(());
        }
        self.episode_steps = 0;
        self.episodes += 1;
        let every = self.config.refit_every_episodes;
        if every > 0 && self.episodes % every == 0 && !self.online.is_empty() {
            self.refit_hyperparameters()?;
        }
        Ok(())
    }

    /// The action for the step whose diagnostics are `info` (the state the action acts on):
    /// `info` first closes the control step before it into the gait step in progress; a
    /// new gait step is planned where one starts. `learning`: a closed gait step joins the
    /// pool.
    pub fn act(&mut self, info: &StepInfo, learning: bool) -> Result<Vec<f64>, HgpError> {
        let half = gait_step_half(info.gait_cycle_phase);
        if let Some(step) = &mut self.step {
            // `info` ends a control step of the gait step in progress.
            step.last_error_m = [
                info.measured_cop_m[0] - info.desired_cop_m[0],
                info.measured_cop_m[1] - info.desired_cop_m[1],
            ];
            if info.physical_single_support && !info.fell {
                step.error_sum_m[0] += info.measured_cop_m[0] - info.desired_cop_m[0];
                step.error_sum_m[1] += info.measured_cop_m[1] - info.desired_cop_m[1];
                if step.counted == 0 {
                    step.side = info.support_foot;
                }
                step.counted += 1;
            }
        }
        let starts = self.step.as_ref().is_none_or(|s| s.half != half);
        if starts {
            let (prev_error_m, prev_offset_rad) = match self.step.take() {
                Some(done) => {
                    let error = if done.counted > 0 {
                        let n = done.counted as f64;
                        [done.error_sum_m[0] / n, done.error_sum_m[1] / n]
                    } else {
                        [0.0; 2]
                    };
                    if learning && done.counted >= MIN_COUNTED_STEPS {
                        self.add_walked_step(GaitStep {
                            prev_error_m: done.prev_error_m,
                            context: StepContext::new(done.side, done.tilt_rad),
                            prev_offset_rad: done.prev_offset_rad,
                            offset_rad: done.offset_rad.clone(),
                            error_m: error,
                            counted_steps: done.counted,
                            rows: 0..0,
                        })?;
                    }
                    (error, done.offset_rad)
                }
                None => ([0.0; 2], vec![0.0; self.model.groups_len()]),
            };
            let tilt_rad = self.model.tilt_input.then_some(info.platform_pitch_rad);
            let decision = self.model.decide(
                prev_error_m,
                StepContext::new(info.support_foot, tilt_rad.map(|t| self.planning_tilt(t))),
                &prev_offset_rad,
                Search::CoordinateDescent {
                    sweeps: self.config.search_sweeps,
                    max_change_rad: self.config.max_offset_change_rad,
                },
            );
            self.decisions += 1;
            self.step = Some(StepInProgress {
                half,
                side: info.support_foot,
                tilt_rad,
                prev_error_m,
                prev_offset_rad,
                offset_rad: decision.offset_rad,
                error_sum_m: [0.0; 2],
                counted: 0,
                last_error_m: [0.0; 2],
            });
        }
        let offset = &self.step.as_ref().expect("a step in progress").offset_rad;
        Ok(self.model.action(offset, ACTION_DIM))
    }

    /// The robot fell in the step in progress (the episode's last step): learning, the step
    /// joins the pool with the fall's error and layer 2 is refactored now, so that the next
    /// episode does not repeat it.
    pub fn fell(&mut self, learning: bool) -> Result<(), HgpError> {
        let Some(step) = self.step.take() else {
            return Ok(());
        };
        if !learning {
            return Ok(());
        }
        let toward = if step.counted > 0 {
            let n = step.counted as f64;
            [step.error_sum_m[0] / n, step.error_sum_m[1] / n]
        } else {
            step.last_error_m
        };
        self.online.insert(OnlinePoint {
            x: super::gait_step::input_row(
                step.prev_error_m,
                StepContext::new(step.side, step.tilt_rad),
                &step.prev_offset_rad,
                &step.offset_rad,
            ),
            dcop: fall_error(toward),
        });
        self.episode_steps += 1;
        self.refit()
    }

    /// Adds a walked gait step to the pool (refits on schedule), as a learning episode does.
    pub fn add_walked_step(&mut self, step: GaitStep) -> Result<(), HgpError> {
        self.online.insert(OnlinePoint {
            x: step.input(),
            dcop: step.error_m,
        });
        self.episode_steps += 1;
        self.since_refit += 1;
        if self.since_refit >= self.config.refit_every {
            self.refit()?;
        }
        Ok(())
    }

    /// Refactors layer 2 on D2 ∪ pool (fixed hyperparameters).
    pub fn refit(&mut self) -> Result<(), HgpError> {
        let (x, y, noise) = self.design_data();
        self.model.layer2 =
            self.model
                .layer2
                .refit_exact(x.as_ref(), y.as_ref(), Some(noise.as_ref()))?;
        self.set_design(x, y, noise);
        self.since_refit = 0;
        self.refits += 1;
        Ok(())
    }

    /// Refits layer 2's hyperparameters on D2 ∪ pool, from the current ones (its
    /// normalisation kept).
    pub fn refit_hyperparameters(&mut self) -> Result<(), HgpError> {
        let (x, y, noise) = self.design_data();
        let options = self.config.model_settings().fit;
        let (layer2, _) = self.model.layer2.refit_hyperparameters(
            x.as_ref(),
            y.as_ref(),
            Some(noise.as_ref()),
            &options,
        )?;
        self.model.layer2 = layer2;
        self.set_design(x, y, noise);
        self.since_refit = 0;
        self.refits += 1;
        self.hyper_refits += 1;
        Ok(())
    }

    fn set_design(&mut self, x: Mat<f64>, y: Mat<f64>, noise: Mat<f64>) {
        self.model.layer2_x = x;
        self.model.layer2_y = y;
        self.model.layer2_noise = noise;
    }

    /// D2 ∪ pool; a walked step scatters by the observation noise.
    fn design_data(&self) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let base = [&self.base_x, &self.base_y, &self.base_noise];
        self.online.design_data(base, self.model.obs_noise_var)
    }

    pub fn checkpoint(&self) -> GaitStepCheckpoint {
        let m = &self.model;
        GaitStepCheckpoint {
            online: self.online.points().to_vec(),
            online_seen: self.online.seen(),
            since_refit: self.since_refit,
            refits: self.refits,
            hyper_refits: self.hyper_refits,
            episodes: self.episodes,
            episode_steps: self.episode_steps,
            decisions: self.decisions,
            layer2: m.layer2.stored(),
            layer2_x: to_row_major(m.layer2_x.as_ref()),
            layer2_y: to_row_major(m.layer2_y.as_ref()),
            layer2_noise: to_row_major(m.layer2_noise.as_ref()),
        }
    }

    /// Puts a controller freshly made from the same artifact into the checkpointed state
    /// (layer 2 refactored on its stored data and hyperparameters: the same factor).
    pub fn restore(&mut self, c: &GaitStepCheckpoint) -> Result<(), HgpError> {
        let width = self.model.input_dim();
        if c.layer2_x.len() % width != 0
            || c.layer2_y.len() != 2 * (c.layer2_x.len() / width)
            || c.layer2_noise.len() != c.layer2_y.len()
            || c.online.iter().any(|p| p.x.len() != width)
        {
            return Err(HgpError::Data(
                "gait-step controller checkpoint: arrays of the wrong size".into(),
            ));
        }
        let n = c.layer2_x.len() / width;
        let x = from_row_major(n, width, &c.layer2_x);
        let y = from_row_major(n, 2, &c.layer2_y);
        let noise = from_row_major(n, 2, &c.layer2_noise);
        self.model.layer2 =
            GpModel::exact_from_stored(&c.layer2, x.as_ref(), y.as_ref(), noise.as_ref())?;
        self.set_design(x, y, noise);
        self.online = OnlinePool::from_points(
            self.config.max_online_points,
            &self.base_scale,
            c.online.clone(),
            c.online_seen,
        );
        self.since_refit = c.since_refit;
        self.refits = c.refits;
        self.hyper_refits = c.hyper_refits;
        self.episodes = c.episodes;
        self.episode_steps = c.episode_steps;
        self.decisions = c.decisions;
        self.step = None;
        Ok(())
    }
}

/// The on-line state of a [`GaitStepController`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitStepCheckpoint {
    pub online: Vec<OnlinePoint>,
    pub online_seen: u64,
    pub since_refit: usize,
    pub refits: usize,
    pub hyper_refits: usize,
    pub episodes: usize,
    pub episode_steps: usize,
    pub decisions: usize,
    pub layer2: StoredModel,
    pub layer2_x: Vec<f64>,
    pub layer2_y: Vec<f64>,
    pub layer2_noise: Vec<f64>,
}
