//! The model-based controller (the paper's Algorithm 1, lines 5–12): at each control step
//! choose the action of least expected cost under the transition model (layer 2), warm
//! started at the action-table entry of the nearest representative state; store each new
//! transition in D2 and refit layer 2.
//!
//! On-line learning spans the trial (one controller object serves all its episodes): the
//! transitions accumulate in an [`OnlinePool`] of at most `max_online_points`
//! (diversity-preserving, not a sliding window); layer 2 is refactored on D2 ∪ pool with
//! its hyperparameters fixed every `refit_every` transitions (cheap, within an episode),
//! and refitted with its hyperparameters (the marginal likelihood maximised again) every
//! `refit_every_episodes` learning episodes, at the start of the next one, so that the new
//! model is used from the next episode on. [`Checkpoint`] is everything that changes on
//! line, for a trial's checkpoint.
//!
//! The expected cost is the model's ([`HierarchicalGp::expected_costs`]): its width and
//! its horizon (`hgp.cost_horizon_steps`) are those the artifact was fitted with.
//!
//! Used by `train --method model-based` and `rollout --controller hgp:DIR`:
//! `ModelBasedController::load(dir, seed)`, then `act(state, support_foot)` and
//! `observe(state, action, next_state)` per step. It is `Send`.

use std::path::Path;

use faer::Mat;
use serde::{Deserialize, Serialize};

use super::action_table::ActionTable;
use super::artifact::{load, LoadedHgp};
use super::batch::{LevelTables, Screens, StateEvaluator};
use super::config::HgpConfig;
use super::model::{HierarchicalGp, COP_DIMS};
use super::online::{OnlinePoint, OnlinePool};
use super::search::{rows_to_vecs, search_action, SearchResult, SearchSettings};
use super::HgpError;
use crate::gp::model::{from_row_major, to_row_major, StoredModel};
use crate::gp::GpModel;
use crate::seeding::{rng_for, stream, Rng};
use crate::task::Foot;

/// How a search evaluates its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvalPath {
    /// [`StateEvaluator`]: the state half of the kernel once, each batch in one solve.
    Batched,
    /// [`HierarchicalGp::expected_costs`]: the generic GP prediction (the baseline of
    /// `bench hgp` and of the tests).
    Reference,
}

/// Algorithm 1 on a fitted hierarchical GP.
#[derive(Debug, Clone)]
pub struct ModelBasedController {
    model: HierarchicalGp,
    table: ActionTable,
    config: HgpConfig,
    search: SearchSettings,
    /// The design data of layer 2 as fitted (D2 before any online point).
    base_x: Mat<f64>,
    base_y: Mat<f64>,
    base_noise: Mat<f64>,
    /// Column scales of the pool's distance (layer 2's input std as fitted).
    base_scale: Vec<f64>,
    online: OnlinePool,
    /// Layer 2's action halves on the search grid (rebuilt whenever layer 2 changes).
    tables: Option<LevelTables>,
    /// The last decision's screening subsets (a cache: dropped whenever layer 2 changes,
    /// never checkpointed, no effect on any action).
    screens: Option<Screens>,
    since_refit: usize,
    refits: usize,
    /// Hyperparameter refits done, learning episodes finished, transitions observed in the
    /// current episode (an episode with none does not count: evaluations).
    hyper_refits: usize,
    episodes: usize,
    episode_steps: usize,
    /// Steps since the last search and the action it chose (held for `decide_every`).
    steps_since_search: usize,
    held_action: Option<Vec<f64>>,
    rng: Rng,
}

impl ModelBasedController {
    /// A controller on a loaded artifact. `seed` names its random stream (unused by the
    /// default online search, which is deterministic).
    pub fn new(loaded: LoadedHgp, seed: u64) -> ModelBasedController {
        Self::from_parts(loaded.model, loaded.table, loaded.config, seed)
    }

    /// A controller on a fitted model and its action table (`fit_hgp`'s output), with the
    /// `[hgp]` config it was fitted with.
    pub fn from_parts(
        model: HierarchicalGp,
        table: ActionTable,
        config: HgpConfig,
        seed: u64,
    ) -> ModelBasedController {
        let search = SearchSettings {
            range_rad: config.search_range_rad(),
            levels: config.action_levels,
            sweeps: config.online_sweeps,
            cem_iterations: 0,
            cem_population: 1,
            cem_elites: 1,
            searched: config.searched_mask(model.action_dim),
        };
        let tables = LevelTables::new(&model, search.levels, search.range_rad);
        ModelBasedController {
            tables,
            screens: None,
            online: OnlinePool::new(config.max_online_points, &model.layer2.input.std),
            base_scale: model.layer2.input.std.clone(),
            base_x: model.layer2_x.clone(),
            base_y: model.layer2_y.clone(),
            base_noise: model.layer2_noise.clone(),
            model,
            table,
            config,
            search,
            since_refit: 0,
            refits: 0,
            hyper_refits: 0,
            episodes: 0,
            episode_steps: 0,
            steps_since_search: 0,
            held_action: None,
            rng: rng_for(seed, &[stream::TRAIN, 0x4847_5000]),
        }
    }

    /// Loads `dir` (an `hgp/` artifact).
    pub fn load(dir: &Path, seed: u64) -> Result<ModelBasedController, HgpError> {
        Ok(Self::new(load(dir)?, seed))
    }

    pub fn model(&self) -> &HierarchicalGp {
        &self.model
    }

    /// Layer-2 refits done so far.
    pub fn refits(&self) -> usize {
        self.refits
    }

    /// Hyperparameter refits of layer 2 done so far.
    pub fn hyper_refits(&self) -> usize {
        self.hyper_refits
    }

    /// The on-line transitions kept.
    pub fn online(&self) -> &OnlinePool {
        &self.online
    }

    /// Points in D2 now (fitted design points plus online transitions in the model).
    pub fn design_points(&self) -> usize {
        self.model.layer2_x.nrows()
    }

    /// μ_A of the representative state nearest to `state` (normalised distance) among
    /// those of the same support foot (all of them if none is).
    fn warm_start(&self, state: &[f64], foot: Foot) -> Option<Vec<f64>> {
        let norm = &self.model.layer1.input;
        let dist = |row: &[f64]| -> f64 {
            row.iter()
                .zip(state)
                .enumerate()
                .map(|(j, (a, b))| ((a - b) / norm.std[j]).powi(2))
                .sum()
        };
        let same_foot = self.table.rows.iter().any(|r| r.support_foot == foot);
        self.table
            .rows
            .iter()
            .filter(|r| !same_foot || r.support_foot == foot)
            .min_by(|a, b| dist(&a.state).total_cmp(&dist(&b.state)))
            .map(|r| r.mean_rad.clone())
    }

    /// The action (rad) of least expected cost for `state` whose support foot is `foot`
    /// (the cost aims at that foot's desired CoP: the next step's support foot is the
    /// current one except at the instant of a switch). A state of the wrong length or with
    /// a non-finite value gets the zero action (no correction).
    pub fn act(&mut self, state: &[f64], foot: Foot) -> Vec<f64> {
        let ad = self.model.action_dim;
        if state.len() != self.model.state_dim || state.iter().any(|v| !v.is_finite()) {
            return vec![0.0; ad];
        }
        if let Some(held) = &self.held_action {
            if self.steps_since_search < self.config.decide_every {
                self.steps_since_search += 1;
                return held.clone();
            }
        }
        let r = self.decide(state, foot, EvalPath::Batched);
        self.held_action = Some(r.best_rad.clone());
        self.steps_since_search = 1;
        r.best_rad
    }

    /// One search for `state` (finite, the model's width) with the chosen evaluation path;
    /// changes nothing but the random stream (which the default search does not use).
    pub fn decide(&mut self, state: &[f64], foot: Foot, path: EvalPath) -> SearchResult {
        let ad = self.model.action_dim;
        let warm = self.warm_start(state, foot);
        let model = &self.model;
        match path {
            EvalPath::Batched => {
                let evaluator = StateEvaluator::reusing(
                    model,
                    state,
                    foot,
                    self.tables.as_ref(),
                    self.screens.take(),
                );
                let mut r = search_action(
                    |acts, incumbent, least| evaluator.screened_costs(acts, incumbent, least),
                    ad,
                    &self.search,
                    warm.as_deref(),
                    &mut self.rng,
                );
                r.exact_solves = evaluator.exact_solves();
                self.screens = Some(evaluator.into_screens());
                r
            }
            EvalPath::Reference => search_action(
                |acts, _, _| model.expected_costs(state, foot, &rows_to_vecs(acts)),
                ad,
                &self.search,
                warm.as_deref(),
                &mut self.rng,
            ),
        }
    }

    /// Forgets the held action: the next `act` searches afresh.
    pub fn end_episode(&mut self) {
        self.held_action = None;
        self.steps_since_search = 0;
    }

    /// Starts an episode: forgets the held action and, if the episode before observed
    /// transitions, counts it; every `refit_every_episodes` counted episodes layer 2 is
    /// refitted with its hyperparameters (module doc). Call once per episode, before its
    /// first `act`.
    pub fn begin_episode(&mut self) -> Result<(), HgpError> {
        self.end_episode();
        if self.episode_steps == 0 {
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

    /// Stores a transition in D2 (Algorithm 1, lines 10–11); refits layer 2 every
    /// `refit_every` transitions. Transitions with wrong sizes or non-finite values are
    /// ignored.
    pub fn observe(
        &mut self,
        state: &[f64],
        action: &[f64],
        next_state: &[f64],
    ) -> Result<(), HgpError> {
        let (sd, ad) = (self.model.state_dim, self.model.action_dim);
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if state.len() != sd
            || next_state.len() != sd
            || action.len() != ad
            || !(finite(state) && finite(action) && finite(next_state))
        {
            return Ok(());
        }
        self.online.insert(OnlinePoint {
            x: state.iter().chain(action).copied().collect(),
            dcop: [
                next_state[COP_DIMS[0]] - state[COP_DIMS[0]],
                next_state[COP_DIMS[1]] - state[COP_DIMS[1]],
            ],
        });
        self.since_refit += 1;
        self.episode_steps += 1;
        if self.since_refit >= self.config.refit_every {
            self.refit()?;
        }
        Ok(())
    }

    /// Refits layer 2 on D2 ∪ D_new now (fixed hyperparameters).
    pub fn refit(&mut self) -> Result<(), HgpError> {
        let (x, y, noise) = self.design_data();
        self.model.refit_layer2(x, y, noise)?;
        self.rebuild_tables();
        self.since_refit = 0;
        self.refits += 1;
        Ok(())
    }

    /// Refits layer 2 on D2 ∪ D_new now, hyperparameters and normalisation included (the
    /// marginal likelihood maximised from the data-driven start, as `fit-hgp` does).
    pub fn refit_hyperparameters(&mut self) -> Result<(), HgpError> {
        let (x, y, noise) = self.design_data();
        let mut settings = self.config.model_settings();
        // Layer 2 stays exact (as fitted): the search reuses its Cholesky factor.
        settings.max_exact_points = usize::MAX;
        let mut rng = rng_for(self.hyper_refits as u64, &[stream::TRAIN, 0x4847_5001]);
        let (layer2, _) = GpModel::fit(
            x.as_ref(),
            y.as_ref(),
            Some(noise.as_ref()),
            &settings,
            &mut rng,
        )?;
        self.model.layer2 = layer2;
        self.model.layer2_x = x;
        self.model.layer2_y = y;
        self.model.layer2_noise = noise;
        self.rebuild_tables();
        self.since_refit = 0;
        self.refits += 1;
        self.hyper_refits += 1;
        Ok(())
    }

    fn rebuild_tables(&mut self) {
        self.tables = LevelTables::new(&self.model, self.search.levels, self.search.range_rad);
        self.screens = None;
    }

    /// D2 ∪ D_new: the fitted design points, then the pool's transitions.
    fn design_data(&self) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let base = [&self.base_x, &self.base_y, &self.base_noise];
        self.online.design_data(base, self.model.obs_noise_var)
    }

    /// Everything that changed on line (module doc).
    pub fn checkpoint(&self) -> Checkpoint {
        let m = &self.model;
        Checkpoint {
            online: self.online.points().to_vec(),
            online_seen: self.online.seen(),
            since_refit: self.since_refit,
            refits: self.refits,
            hyper_refits: self.hyper_refits,
            episodes: self.episodes,
            episode_steps: self.episode_steps,
            steps_since_search: self.steps_since_search,
            held_action: self.held_action.clone(),
            layer2: m.layer2.stored(),
            layer2_x: to_row_major(m.layer2_x.as_ref()),
            layer2_y: to_row_major(m.layer2_y.as_ref()),
            layer2_noise: to_row_major(m.layer2_noise.as_ref()),
        }
    }

    /// Puts the controller (freshly made from the same artifact) into the checkpointed
    /// state: layer 2 is refactored on its stored design data with its stored
    /// hyperparameters and normalisation, which gives the same factor bit for bit.
    pub fn restore(&mut self, c: &Checkpoint) -> Result<(), HgpError> {
        let width = self.model.state_dim + self.model.action_dim;
        let bad = |message: &str| HgpError::Data(format!("controller checkpoint: {message}"));
        if c.layer2_x.len() % width != 0
            || c.layer2_y.len() != 2 * (c.layer2_x.len() / width)
            || c.layer2_noise.len() != c.layer2_y.len()
            || c.online.iter().any(|p| p.x.len() != width)
            || c.held_action
                .as_ref()
                .is_some_and(|a| a.len() != self.model.action_dim)
        {
            return Err(bad("arrays of the wrong size"));
        }
        let n = c.layer2_x.len() / width;
        let x = from_row_major(n, width, &c.layer2_x);
        let y = from_row_major(n, 2, &c.layer2_y);
        let noise = from_row_major(n, 2, &c.layer2_noise);
        let layer2 = GpModel::exact_from_stored(&c.layer2, x.as_ref(), y.as_ref(), noise.as_ref())?;
        self.model.layer2 = layer2;
        self.model.layer2_x = x;
        self.model.layer2_y = y;
        self.model.layer2_noise = noise;
        self.rebuild_tables();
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
        self.steps_since_search = c.steps_since_search;
        self.held_action = c.held_action.clone();
        Ok(())
    }
}

/// The on-line state of a [`ModelBasedController`] (its random stream is not in it: the
/// on-line search draws nothing from it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub online: Vec<OnlinePoint>,
    pub online_seen: u64,
    pub since_refit: usize,
    pub refits: usize,
    pub hyper_refits: usize,
    pub episodes: usize,
    pub episode_steps: usize,
    pub steps_since_search: usize,
    pub held_action: Option<Vec<f64>>,
    /// Layer 2's normalisation and hyperparameters, and its design data (row-major).
    pub layer2: StoredModel,
    pub layer2_x: Vec<f64>,
    pub layer2_y: Vec<f64>,
    pub layer2_noise: Vec<f64>,
}

#[cfg(test)]
mod tests {
    #[test]
    fn controller_is_send() {
        fn assert_send<T: Send + 'static>() {}
        assert_send::<super::ModelBasedController>();
    }
}
