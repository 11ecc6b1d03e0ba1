//! Hierarchical GP config (`[hgp]`): the cost's width (its target is the task's desired
//! CoP, `task.desired_cop_offset_m`), layer sizes, the sparse approximation, the
//! action search and the online updates of the model-based controller.

use serde::{Deserialize, Serialize};

use crate::config_error::ConfigError;

/// Largest `hgp.cost_horizon_steps` (1 s at the 50 Hz control rate, the gait's step).
pub const MAX_COST_HORIZON_STEPS: usize = 50;

/// Keys of levers that lost and were removed; an artifact written before (its `config`
/// records every key) still reads: they had no effect at their defaults.
/// Each with the build of the commit that reproduces its rows.
pub const REMOVED_KEYS: [(&str, &str); 4] = [
    ("fit_generic_start", "ee3d504"),
    ("window_risk", "ee3d504"),
    ("window_model", "ee3d504"),
    ("table_against_baseline", "0d51d03"),
];

/// `json`'s `config` object without [`REMOVED_KEYS`].
pub fn strip_removed_keys(json: &mut serde_json::Value) {
    if let Some(config) = json.get_mut("config").and_then(|c| c.as_object_mut()) {
        for (key, _) in REMOVED_KEYS {
            config.remove(key);
        }
    }
}

/// What the model-based controller plans with (`hgp.planner`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Planner {
    /// The paper's: the next control step's CoP (`hgp::model`), an action every step.
    ControlStep,
    /// The gait step's mean CoP error under offsets held over it (`hgp::gait_step`).
    GaitStep,
}

/// `[hgp]`: every key has a default; units in the names.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HgpConfig {
    /// The model and planner (`control-step`, the paper's one-step model, or `gait-step`,
    /// a departure: a model of each gait step's mean CoP error under offsets held over it,
    /// which sees the lasting answer the one-step model misses; needs data collected with
    /// `collect.hold_per_gait_step`). Default `control-step`.
    pub planner: Planner,
    /// Gait-step planner: the step state also holds the platform's pitch at the step's start,
    /// as the torso's IMU senses it (a departure: the paper's state has the CoP and the
    /// joints only). One model then serves every platform it was collected on (a list in
    /// `collect.stage`): without it the slope is hidden, and the first step of an episode
    /// cannot tell uphill from downhill. Default false.
    pub tilt_input: bool,
    /// Gait-step planner: the largest change (rad) of a group's offset from one gait step to
    /// the next; 0: none. Keeps the plan near the walked steps the model has seen.
    pub max_offset_change_rad: f64,
    /// Gait-step planner with `tilt_input`: the model-based controller plans for the
    /// platform pitch nearest the current one within the pitches of the offline data
    /// (beyond them the model extrapolates); its walked steps still record the true pitch.
    /// Default false.
    pub plan_tilt_within_data: bool,
    /// Gait-step planner: the largest |offset| (rad, each in [0, 0.2]) the model-based
    /// controller plans per joint group, one per `collect.action_joints` entry; empty (the
    /// default): `action_range_rad` for every group.
    pub offset_limit_rad: Vec<f64>,
    /// Gait-step planner: rows of HRL's action table per planned gait step, each with the
    /// step's planned offset (the plan holds it over the step). 1 (the default): the state
    /// after the step's first counted transition; n > 1: n of the step's control steps,
    /// evenly spaced; 0: every control step of the step, so that the actor is fitted over
    /// the whole step in which it is queried. At most 1000.
    pub table_rows_per_step: usize,
    /// Width σ_e (m) of the saturating cost c = 1 - exp(-d²/(2σ_e²)), d the CoP error.
    /// Default 0.01 m: the cost then varies across the errors that occur (0–3 cm).
    pub cost_sigma_m: f64,
    /// Horizon H (control steps) of the expected cost: the cost of an action is the mean of
    /// the expected saturating cost of the CoP 1, 2, …, H steps ahead with the action held
    /// for all H steps (the state mean propagated through the model, the support foot
    /// fixed: `HierarchicalGp::expected_costs`). Default 1: the next CoP only, the paper's
    /// one-step cost. Larger H sees the sustained response of the CoP to a held action,
    /// which can have the other sign than its first step's (docs/results.md, "A cost over
    /// H steps"). In [1, 50]; a search costs about H times as much.
    pub cost_horizon_steps: usize,
    /// Transitions used by layer 1 at most (a seeded random subset above it). Default 20000.
    pub max_transitions: usize,
    /// Fraction of transitions held out of fitting for the accuracy report. Default 0.1.
    pub holdout_fraction: f64,
    /// Largest training set fitted by an exact GP; above it the sparse approximation.
    /// Default 2000.
    pub max_exact_points: usize,
    /// Inducing points of the sparse approximation (also the size of the subset its
    /// hyperparameters are fitted on). Default 500.
    pub inducing_points: usize,
    /// L-BFGS iterations per hyperparameter fit. Default 60.
    pub max_iters: u64,
    /// Make the action table from the held windows (`hgp::window`, a departure): a GP of
    /// the mean reward over each `window_steps`-step window of one held random action,
    /// on the state at its start and the action, and each representative state's best
    /// predicted action. 0 (the default): the table from the hierarchical model's expected
    /// cost, the paper's. Needs data collected with `collect.action_hold_steps` equal to it.
    pub window_steps: usize,
    /// Representative states M (k-means over the visited states). Default 40.
    pub representative_states: usize,
    /// Candidate actions per representative state for layer 2 (random discrete actions,
    /// plus the zero action). Default 24.
    pub candidate_actions: usize,
    /// Levels per action dimension of the discrete action space (odd, so that 0 is one).
    /// Default 11.
    pub action_levels: usize,
    /// Half-width of the searched action range (rad, ≤ 0.1). 0 (the default): the largest
    /// |action| in the dataset, so the search never asks the model about actions it has no
    /// data for; `fit-hgp` writes the resolved value into `hgp/model.json`.
    pub action_range_rad: f64,
    /// Joints the action search moves (`JOINT_NAMES`); the others stay at 0. Empty (the
    /// default): the joints whose actions vary in the dataset (all ten for the paper's
    /// collection; fewer with `collect.action_joints`), so the search never asks the model
    /// about a joint it has no data on; `fit-hgp` writes the resolved list into
    /// `hgp/model.json`.
    pub searched_joints: Vec<String>,
    /// Coordinate-descent sweeps of the action search. Default 3.
    pub search_sweeps: usize,
    /// Cross-entropy iterations after coordinate descent. Default 8.
    pub cem_iterations: usize,
    /// Cross-entropy population per iteration. Default 64.
    pub cem_population: usize,
    /// Elite actions kept per cross-entropy iteration; the last elites give N(μ_A, σ_A).
    /// Default 8.
    pub cem_elites: usize,
    /// Model-based controller: refit layer 2 after this many new transitions. Default 50.
    pub refit_every: usize,
    /// Model-based controller: on-line transitions kept for D2 over the whole trial, a
    /// diversity-preserving subset (when full, the older of the two closest points is
    /// dropped). Default 500.
    pub max_online_points: usize,
    /// Model-based controller: refit layer 2 with its hyperparameters on D2 and the on-line
    /// transitions every this many learning episodes (the new model acts from the next
    /// episode on); 0: never (fixed hyperparameters). Default 5.
    pub refit_every_episodes: usize,
    /// Model-based controller: coordinate-descent sweeps per control step (warm-started at
    /// the action table). Default 1.
    pub online_sweeps: usize,
    /// Model-based controller: search a new action every this many control steps and hold
    /// it in between (default 1: every step, as in Algorithm 1; `naohrl bench hgp` measures
    /// a search at about 0.5–0.8 ms with `online_sweeps = 0`, 29 ms with 1).
    pub decide_every: usize,
}

impl Default for HgpConfig {
    fn default() -> Self {
        HgpConfig {
            planner: Planner::ControlStep,
            max_offset_change_rad: 0.0,
            plan_tilt_within_data: false,
            offset_limit_rad: Vec::new(),
            table_rows_per_step: 1,
            tilt_input: false,
            cost_sigma_m: 0.01,
            cost_horizon_steps: 1,
            max_transitions: 20_000,
            holdout_fraction: 0.1,
            max_exact_points: 2000,
            inducing_points: 500,
            max_iters: 60,
            window_steps: 0,
            representative_states: 40,
            candidate_actions: 24,
            action_levels: 11,
            action_range_rad: 0.0,
            searched_joints: Vec::new(),
            decide_every: 1,
            search_sweeps: 3,
            cem_iterations: 8,
            cem_population: 64,
            cem_elites: 8,
            refit_every: 50,
            max_online_points: 500,
            refit_every_episodes: 5,
            online_sweeps: 1,
        }
    }
}

impl HgpConfig {
    /// The searched half-width (rad): `action_range_rad`, or the full bound while it is
    /// still unresolved (0).
    pub fn search_range_rad(&self) -> f64 {
        if self.action_range_rad > 0.0 {
            self.action_range_rad
        } else {
            crate::task::layout::ACTION_BOUND_RAD
        }
    }

    /// `action_range_rad` resolved against a dataset: the configured value, or the largest
    /// |action| in `actions` (the full bound if there is none).
    pub fn resolve_action_range(&self, actions: &[f64]) -> f64 {
        if self.action_range_rad > 0.0 {
            return self.action_range_rad;
        }
        let bound = crate::task::layout::ACTION_BOUND_RAD;
        let largest = actions
            .iter()
            .filter(|a| a.is_finite())
            .fold(0.0f64, |m, a| m.max(a.abs()));
        if largest > 0.0 {
            largest.min(bound)
        } else {
            bound
        }
    }

    /// Per action component (`JOINT_NAMES` order, `action_dim` long): searched or held at
    /// 0. An empty `searched_joints` (unresolved) searches every component.
    pub fn searched_mask(&self, action_dim: usize) -> Vec<bool> {
        if self.searched_joints.is_empty() {
            return vec![true; action_dim];
        }
        let names = crate::task::layout::JOINT_NAMES;
        (0..action_dim)
            .map(|k| {
                names
                    .get(k)
                    .is_some_and(|j| self.searched_joints.iter().any(|s| s == j))
            })
            .collect()
    }

    /// `searched_joints` resolved against a dataset's actions (row-major, `action_dim`
    /// wide): the configured list, or the joints with a non-zero action somewhere (every
    /// joint if none has one, or if the actions are not the task's ten).
    pub fn resolve_searched_joints(&self, actions: &[f64], action_dim: usize) -> Vec<String> {
        let names = crate::task::layout::JOINT_NAMES;
        if !self.searched_joints.is_empty() {
            return names
                .iter()
                .filter(|j| self.searched_joints.iter().any(|s| s == *j))
                .map(|j| j.to_string())
                .collect();
        }
        if action_dim != names.len() {
            return Vec::new();
        }
        let varied: Vec<&str> = (0..action_dim)
            .filter(|&k| actions.chunks(action_dim).any(|a| a[k] != 0.0))
            .map(|k| names[k])
            .collect();
        let chosen = if varied.is_empty() {
            names.to_vec()
        } else {
            varied
        };
        chosen.into_iter().map(String::from).collect()
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, msg: &str| Err(ConfigError::invalid(format!("hgp.{key}"), msg));
        if self.window_steps > 250 {
            return bad(
                "window_steps",
                "must be at most 250 control steps (0: the table from the model's cost)",
            );
        }
        let names = crate::task::layout::JOINT_NAMES;
        for (i, joint) in self.searched_joints.iter().enumerate() {
            if !names.contains(&joint.as_str()) {
                return bad(
                    "searched_joints",
                    &format!("\"{joint}\" is not a joint: the joints are {names:?}"),
                );
            }
            if self.searched_joints[..i].contains(joint) {
                return bad("searched_joints", &format!("\"{joint}\" is listed twice"));
            }
        }
        if self
            .offset_limit_rad
            .iter()
            .any(|l| !(l.is_finite() && (0.0..=0.2).contains(l)))
        {
            return bad(
                "offset_limit_rad",
                &format!(
                    "{:?}: each limit must lie in [0, 0.2] rad",
                    self.offset_limit_rad
                ),
            );
        }
        if self.table_rows_per_step > 1000 {
            return bad("table_rows_per_step", "must be at most 1000");
        }
        if !(self.max_offset_change_rad >= 0.0 && self.max_offset_change_rad <= 0.2) {
            return bad(
                "max_offset_change_rad",
                "must lie in [0, 0.2] rad (0: no bound on the change between gait steps)",
            );
        }
        if !(self.cost_sigma_m.is_finite() && self.cost_sigma_m > 0.0 && self.cost_sigma_m < 1.0) {
            return bad("cost_sigma_m", "must be in (0, 1) m");
        }
        if !(1..=MAX_COST_HORIZON_STEPS).contains(&self.cost_horizon_steps) {
            return bad(
                "cost_horizon_steps",
                &format!(
                    "must be in [1, {MAX_COST_HORIZON_STEPS}] control steps (1: the next CoP only)"
                ),
            );
        }
        if self.max_transitions < 10 {
            return bad("max_transitions", "must be at least 10");
        }
        if !(self.holdout_fraction >= 0.0 && self.holdout_fraction < 0.9) {
            return bad("holdout_fraction", "must be in [0, 0.9)");
        }
        if self.max_exact_points < 10 {
            return bad("max_exact_points", "must be at least 10");
        }
        if self.inducing_points < 10 || self.inducing_points > self.max_exact_points {
            return bad("inducing_points", "must be in [10, max_exact_points]");
        }
        if self.max_iters == 0 {
            return bad("max_iters", "must be at least 1");
        }
        if self.representative_states == 0 {
            return bad("representative_states", "must be at least 1");
        }
        if self.candidate_actions == 0 {
            return bad("candidate_actions", "must be at least 1");
        }
        if self.representative_states * (self.candidate_actions + 1) > 4000 {
            return bad(
                "candidate_actions",
                "representative_states × (candidate_actions + 1) must be at most 4000 \
                 (layer 2 is an exact GP)",
            );
        }
        if self.action_levels < 3 || self.action_levels % 2 == 0 {
            return bad("action_levels", "must be odd and at least 3");
        }
        if self.decide_every == 0 {
            return bad(
                "decide_every",
                "must be at least 1 (1: search at every step)",
            );
        }
        let bound = crate::task::layout::ACTION_BOUND_RAD;
        if !(self.action_range_rad >= 0.0 && self.action_range_rad <= bound) {
            return bad(
                "action_range_rad",
                "must lie in [0, 0.1] rad (0: the dataset's largest |action|)",
            );
        }
        if self.cem_population == 0 || self.cem_elites == 0 || self.cem_elites > self.cem_population
        {
            return bad("cem_elites", "need 1 <= cem_elites <= cem_population");
        }
        if self.refit_every == 0 {
            return bad("refit_every", "must be at least 1");
        }
        Ok(())
    }

    /// The settings of the per-output GP fits.
    pub fn model_settings(&self) -> crate::gp::ModelSettings {
        crate::gp::ModelSettings {
            max_exact_points: self.max_exact_points,
            inducing_points: self.inducing_points,
            fit: crate::gp::FitOptions {
                max_iters: self.max_iters,
                ..Default::default()
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_artifact_config_with_a_removed_key_reads_and_an_unknown_one_does_not() {
        let mut json = serde_json::json!({ "config": HgpConfig::default() });
        json["config"]["window_risk"] = serde_json::json!(1.0);
        let raw: Result<HgpConfig, _> = serde_json::from_value(json["config"].clone());
        assert!(raw.is_err(), "the removed key is unknown to the config");
        strip_removed_keys(&mut json);
        let read: HgpConfig = serde_json::from_value(json["config"].clone()).unwrap();
        assert_eq!(read.window_steps, HgpConfig::default().window_steps);
        json["config"]["bogus"] = serde_json::json!(1);
        strip_removed_keys(&mut json);
        assert!(serde_json::from_value::<HgpConfig>(json["config"].clone()).is_err());
    }

    #[test]
    fn the_searched_joints_resolve_to_those_the_data_varies() {
        let names = crate::task::layout::JOINT_NAMES;
        let mut actions = vec![0.0; 30];
        actions[3] = 0.02; // row 0, LAnklePitch
        actions[10 + 8] = -0.01; // row 1, RAnklePitch
        let config = HgpConfig::default();
        let resolved = config.resolve_searched_joints(&actions, 10);
        assert_eq!(resolved, vec!["LAnklePitch", "RAnklePitch"]);
        let resolved_config = HgpConfig {
            searched_joints: resolved,
            ..Default::default()
        };
        let mask = resolved_config.searched_mask(10);
        assert_eq!((0..10).filter(|&k| mask[k]).collect::<Vec<_>>(), vec![3, 8]);
        // No action anywhere, or unresolved: every joint.
        assert_eq!(config.resolve_searched_joints(&[0.0; 20], 10).len(), 10);
        assert_eq!(config.searched_mask(10), vec![true; 10]);
        // A configured list wins over the data, in joint order.
        let listed = HgpConfig {
            searched_joints: vec![names[9].into(), names[0].into()],
            ..Default::default()
        };
        assert_eq!(
            listed.resolve_searched_joints(&actions, 10),
            vec![names[0], names[9]]
        );
        for bad in [
            vec!["Nose".to_string()],
            vec![names[1].into(), names[1].into()],
        ] {
            let c = HgpConfig {
                searched_joints: bad,
                ..Default::default()
            };
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains("hgp.searched_joints"), "{e}");
        }
    }

    #[test]
    fn defaults_are_valid_and_bad_values_are_rejected_by_name() {
        assert!(HgpConfig::default().validate().is_ok());
        let bad = [
            HgpConfig {
                cost_sigma_m: 0.0,
                ..Default::default()
            },
            HgpConfig {
                cost_sigma_m: f64::NAN,
                ..Default::default()
            },
            HgpConfig {
                action_levels: 10,
                ..Default::default()
            },
            HgpConfig {
                cem_elites: 100,
                ..Default::default()
            },
            HgpConfig {
                inducing_points: 5000,
                ..Default::default()
            },
            HgpConfig {
                candidate_actions: 1000,
                ..Default::default()
            },
        ];
        for c in bad {
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains("hgp."), "{err}");
        }
    }

    #[test]
    fn cost_horizon_outside_one_to_fifty_steps_is_refused_by_name() {
        for h in [1, 3, MAX_COST_HORIZON_STEPS] {
            let c = HgpConfig {
                cost_horizon_steps: h,
                ..Default::default()
            };
            assert!(c.validate().is_ok(), "H = {h}");
        }
        for h in [0, MAX_COST_HORIZON_STEPS + 1, 1000] {
            let c = HgpConfig {
                cost_horizon_steps: h,
                ..Default::default()
            };
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains("hgp.cost_horizon_steps"), "H = {h}: {err}");
        }
    }
}
