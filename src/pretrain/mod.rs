//! The `pretrain` stage (docs/design.md section 5, equation (8) of Xi & Chen): the actor fitted
//! to the initial control inputs, state s_i of the action table → μ_A of s_i, mean squared
//! error, train/validation split, early stopping on the validation error; states and
//! actions in the frame the learner sees and acts in (`train.observation_extras`,
//! [`learner_frame`]). Owns
//! `[pretrain]` and its outputs: the actor (see [`crate::nn::policy`] for the names) and
//! the loss curve (`pretrain/loss_curve.csv`: epoch, train_mse_rad2, val_mse_rad2, and its
//! SVG).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::artifact::{self, PRETRAINED_ACTOR_FILE, PRETRAIN_CURVE_CSV, PRETRAIN_CURVE_SVG};
use crate::config_error::ConfigError;
use crate::control::inputs::LearnerInputs;
use crate::hgp::action_table::ActionTable;
use crate::nn::fit::{fit_actor, FitConfig, FitReport};
use crate::nn::{Actor, NnError, Normalizer};
use crate::task::layout::{action_names, state_names, ACTION_DIM, STATE_DIM};
use crate::task::{Foot, StepInfo};

/// Errors of the pre-training.
#[derive(Debug, thiserror::Error)]
pub enum PretrainError {
    #[error("{0}")]
    Table(String),
    #[error(transparent)]
    Nn(#[from] NnError),
    #[error(transparent)]
    Artifact(#[from] artifact::ArtifactError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// The actor the fit starts from and what it fits: the table's states and their μ_A,
/// clamped to the actor's bound (beyond it, the nearest output it can reach), both in the
/// frame the learner sees and acts in ([`learner_frame`]).
pub struct FitProblem {
    pub states: Vec<f64>,
    pub targets: Vec<f64>,
    pub rows: usize,
    /// Width of a fitted input: the state's, or the learner's whole input where the table
    /// gives every extra ([`fits_whole_input`]).
    pub input_dim: usize,
}

/// Whether the actor is fitted on the learner's whole input: its extras are the sensed
/// platform tilt (and the support foot's frame, no input) and every row of the table
/// records its platform's pitch. Otherwise it is fitted on the state alone and `train`
/// gives the extras zero weights.
pub fn fits_whole_input(inputs: &LearnerInputs, table: &ActionTable) -> bool {
    use crate::control::inputs::ObservationExtra as E;
    let extras = inputs.extras();
    extras.contains(&E::PlatformTilt)
        && extras
            .iter()
            .all(|e| matches!(e, E::PlatformTilt | E::SupportFrame))
        && table.has_platform_pitch()
}

/// A table row's state and action (the joints' frame, `foot` supporting) in the frame of
/// a learner with `inputs`: under `support-frame` on the right foot both mirrored, by the
/// same functions the learner's input and output go through
/// ([`LearnerInputs::input`], [`LearnerInputs::to_joints`], an involution), so that the
/// fitted actor queried as the learner queries it gives the row's action back in the
/// joints' frame. With `platform_pitch_rad` the learner's whole input (the sensed tilt
/// that pitch with no roll: the stages' platforms pitch); without, the state's
/// components alone (the extras get zero weights at `train`).
pub fn learner_frame(
    inputs: &LearnerInputs,
    state: &[f64],
    action: &[f64],
    foot: Foot,
    platform_pitch_rad: Option<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let mut info = StepInfo::standing(foot);
    let x = match platform_pitch_rad {
        Some(pitch) => {
            info.sensed_tilt_rad = [pitch, 0.0];
            inputs.input(state, &info)
        }
        None => {
            let mut x = inputs.input(state, &info);
            x.truncate(state.len());
            x
        }
    };
    (x, inputs.to_joints(action.to_vec(), &info))
}

impl FitProblem {
    pub fn new(
        table: &ActionTable,
        bound_rad: f64,
        inputs: &LearnerInputs,
    ) -> Result<FitProblem, PretrainError> {
        if table.rows.len() < 2 {
            return Err(PretrainError::Table(format!(
                "{} row(s): pre-training needs at least 2 (train and validation)",
                table.rows.len()
            )));
        }
        let whole = fits_whole_input(inputs, table);
        let input_dim = if whole { inputs.dim() } else { table.state_dim };
        let mut states = Vec::with_capacity(table.rows.len() * input_dim);
        let mut targets = Vec::with_capacity(table.rows.len() * table.action_dim);
        for r in &table.rows {
            let pitch = r.platform_pitch_rad.filter(|_| whole);
            let (x, a) = learner_frame(inputs, &r.state, &r.mean_rad, r.support_foot, pitch);
            states.extend(x);
            targets.extend(a.into_iter().map(|v| v.clamp(-bound_rad, bound_rad)));
        }
        Ok(FitProblem {
            states,
            targets,
            rows: table.rows.len(),
            input_dim,
        })
    }

    /// The state normalisation `state_norm`, followed by the extras' fixed scaling where
    /// the fit takes the learner's whole input.
    pub fn normaliser(
        &self,
        state_norm: Normalizer<f32>,
        inputs: &LearnerInputs,
    ) -> Result<Normalizer<f32>, NnError> {
        if self.input_dim == state_norm.dim() {
            return Ok(state_norm);
        }
        let (mean, std) = inputs.extra_scale();
        let extra = Normalizer::<f32>::new(&mean, &std)?;
        let mut norm = state_norm;
        norm.mean.extend(extra.mean);
        norm.std.extend(extra.std);
        if norm.dim() != self.input_dim {
            return Err(NnError::Dimension {
                what: "pretrain input",
                expected: self.input_dim,
                got: norm.dim(),
            });
        }
        Ok(norm)
    }

    /// The `observation_extras` metadata of the fitted actor: the learner's extras where
    /// it takes the whole input, none otherwise (`train` adds them with zero weights).
    pub fn extras_meta(&self, inputs: &LearnerInputs) -> Option<String> {
        (self.input_dim == inputs.dim() && !inputs.is_state_only()).then(|| inputs.to_meta())
    }
}

/// Fits a fresh actor (hidden widths `hidden`, tanh × `bound_rad`) to `problem`, every
/// draw from `seed`'s pretrain stream.
pub fn fit(
    problem: &FitProblem,
    norm: Normalizer<f32>,
    hidden: &[usize],
    bound_rad: f64,
    config: &PretrainConfig,
    seed: u64,
) -> Result<(Actor<f32>, FitReport), PretrainError> {
    let mut rng = crate::seeding::rng_for(seed, &[crate::seeding::stream::PRETRAIN]);
    let mut actor = Actor::<f32>::new(norm, hidden, ACTION_DIM, bound_rad, &mut rng)?;
    let report = fit_actor(
        &mut actor,
        &problem.states,
        &problem.targets,
        &config.fit_config(),
        &mut rng,
    )?;
    Ok((actor, report))
}

/// Checks that both output directories can be written, before any work: a failure then
/// leaves the previous actor and loss curve as they were.
pub fn ensure_output_dirs(run_dir: &Path) -> Result<(), PretrainError> {
    artifact::ensure_dir(run_dir)?;
    artifact::ensure_dir(&run_dir.join(artifact::PRETRAIN_DIR))?;
    Ok(())
}

/// Writes the actor and its loss curve into `run_dir` (see [`ensure_output_dirs`]).
/// `extras_meta`: the extras the actor takes ([`FitProblem::extras_meta`]).
pub fn write_outputs(
    run_dir: &Path,
    actor: &Actor<f32>,
    report: &FitReport,
    extras_meta: Option<String>,
) -> Result<(), PretrainError> {
    ensure_output_dirs(run_dir)?;
    let mut meta = vec![
        ("state_names", state_names().join(",")),
        ("action_names", action_names().join(",")),
        ("normalisation", NORMALISATION.to_string()),
        ("pretrain.best_epoch", report.best_epoch.to_string()),
        (
            "pretrain.val_rmse_rad",
            format!("{:e}", report.best_val_mse.sqrt()),
        ),
    ];
    if let Some(extras) = extras_meta {
        meta.push((crate::control::inputs::EXTRAS_META, extras));
    }
    actor.save(&run_dir.join(PRETRAINED_ACTOR_FILE), &meta)?;
    write_curve_csv(&run_dir.join(PRETRAIN_CURVE_CSV), report)?;
    plot_curve(&run_dir.join(PRETRAIN_CURVE_SVG), report)?;
    Ok(())
}

fn write_curve_csv(path: &Path, report: &FitReport) -> Result<(), artifact::ArtifactError> {
    use std::io::Write;
    artifact::write_atomic(path, |w| {
        writeln!(w, "epoch,train_mse_rad2,val_mse_rad2")?;
        for r in &report.curve {
            writeln!(w, "{},{:e},{:e}", r.epoch, r.train_mse, r.val_mse)?;
        }
        Ok(())
    })
}

/// Train and validation MSE against epoch, log scale.
fn plot_curve(path: &Path, report: &FitReport) -> Result<(), crate::plot::PlotError> {
    use crate::plot::{log_y_plot, Axes, Curve};
    let epochs: Vec<f64> = report.curve.iter().map(|r| r.epoch as f64).collect();
    let line = |name: &str, mse: fn(&crate::nn::fit::EpochRecord) -> f64| Curve {
        name: name.into(),
        x: epochs.clone(),
        y: report.curve.iter().map(mse).collect(),
    };
    log_y_plot(
        path,
        &Axes::new(
            "pretrain: actor fit to the action table",
            "epoch",
            "MSE (rad²)",
        ),
        &[
            line("train", |r| r.train_mse),
            line("validation", |r| r.val_mse),
        ],
    )
}

/// The table's mean μ_A per joint in the learner's frame ([`learner_frame`]), each
/// clamped to 0.995 × `bound_rad` (inside the tanh's range).
pub fn table_mean_action(table: &ActionTable, bound_rad: f64, inputs: &LearnerInputs) -> Vec<f64> {
    let n = table.rows.len().max(1) as f64;
    let limit = 0.995 * bound_rad;
    let framed: Vec<Vec<f64>> = table
        .rows
        .iter()
        .map(|r| learner_frame(inputs, &r.state, &r.mean_rad, r.support_foot, None).1)
        .collect();
    (0..table.action_dim)
        .map(|k| {
            let mean = framed.iter().map(|a| a[k]).sum::<f64>() / n;
            mean.clamp(-limit, limit)
        })
        .collect()
}

/// Where the actor's state normalisation comes from, as its file records it: every state
/// of `dataset.mcap`, what DDPG will see on line (the table's states are k-means centres,
/// whose spread is smaller).
pub const NORMALISATION: &str = "dataset";

/// The state normalisation from `states` (row-major, [`STATE_DIM`] wide, `feet[i]`
/// supporting in row i), each in the learner's frame ([`learner_frame`]).
pub fn normaliser(
    states: &[f64],
    feet: &[Foot],
    inputs: &LearnerInputs,
) -> Result<Normalizer<f32>, NnError> {
    let framed: Vec<f64> = states
        .chunks(STATE_DIM)
        .zip(feet)
        .flat_map(|(s, &foot)| learner_frame(inputs, s, &[], foot, None).0)
        .collect();
    Normalizer::fit(&framed, STATE_DIM)
}

/// `[pretrain]`: the supervised fit. The actor's hidden widths are `ddpg.actor_hidden`
/// (the pretrained actor initialises DDPG's, so they must agree).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PretrainConfig {
    /// Adam step size (default 1e-3; range (0, 1)).
    pub learning_rate: f64,
    /// Minibatch size (default 32; ≥ 1).
    pub batch_size: usize,
    /// Epochs at most (default 3000; ≥ 1).
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation error (default 200; ≥ 1).
    pub patience: usize,
    /// Share of the table's rows held out for validation (default 0.2; in (0, 1)).
    pub validation_fraction: f64,
    /// A residual (rad, one per joint) the pretrained actor outputs in every state: after
    /// the fit its output layer is replaced (`Actor::with_constant_output`). Empty (the
    /// default): the fitted actor. A diagnostic prior, e.g. the constant the held-effect
    /// probe found best (docs/results.md); each entry strictly inside
    /// ±`ddpg.action_bound_rad`.
    pub constant_action_rad: Vec<f64>,
    /// The pretrained actor outputs the action table's mean μ_A over its rows in every
    /// state (each joint's mean clamped to 0.995 × the bound; the output layer replaced as
    /// for `constant_action_rad`): the table's common direction without the per-state
    /// scatter a 40-row fit passes on (docs/results.md, "Does a better prior give a better
    /// HRL?"). Default false. Not with
    /// `constant_action_rad`.
    pub table_mean: bool,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        PretrainConfig {
            learning_rate: 1e-3,
            batch_size: 32,
            max_epochs: 3000,
            patience: 200,
            validation_fraction: 0.2,
            constant_action_rad: Vec::new(),
            table_mean: false,
        }
    }
}

impl PretrainConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fail = |k: &str, m: String| Err(ConfigError::invalid(format!("pretrain.{k}"), m));
        if !(self.learning_rate > 0.0 && self.learning_rate < 1.0) {
            return fail(
                "learning_rate",
                format!("{} must lie in (0, 1)", self.learning_rate),
            );
        }
        if self.batch_size == 0 {
            return fail("batch_size", "must be at least 1".into());
        }
        if self.max_epochs == 0 {
            return fail("max_epochs", "must be at least 1".into());
        }
        if self.patience == 0 {
            return fail("patience", "must be at least 1".into());
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return fail(
                "validation_fraction",
                format!("{} must lie in (0, 1)", self.validation_fraction),
            );
        }
        Ok(())
    }

    pub fn fit_config(&self) -> FitConfig {
        FitConfig {
            learning_rate: self.learning_rate,
            batch_size: self.batch_size,
            max_epochs: self.max_epochs,
            patience: self.patience,
            validation_fraction: self.validation_fraction,
        }
    }
}

#[cfg(test)]
mod table_mean_tests {
    use super::*;
    use crate::hgp::action_table::ActionTableRow;
    use crate::task::Foot;

    #[test]
    fn the_table_mean_averages_the_rows_inside_the_bound() {
        let row = |mean_rad: Vec<f64>| ActionTableRow {
            state: vec![0.0],
            std_rad: vec![0.0; 2],
            mean_rad,
            expected_cost: 0.0,
            support_foot: Foot::Left,
            platform_pitch_rad: None,
        };
        let table = ActionTable {
            state_dim: 1,
            action_dim: 2,
            rows: vec![row(vec![-0.01, 0.03]), row(vec![-0.02, 0.03])],
        };
        let mean = table_mean_action(&table, 0.02, &LearnerInputs::state_only());
        assert!((mean[0] + 0.015).abs() < 1e-15);
        assert!((mean[1] - 0.995 * 0.02).abs() < 1e-15, "{mean:?}");
    }
}

#[cfg(test)]
mod frame_tests {
    use super::*;
    use crate::control::inputs::ObservationExtra;
    use crate::hgp::action_table::ActionTableRow;

    /// A table of one state's rows, each (its support foot, its platform pitch).
    fn table(state: &[f64], action: &[f64], rows: &[(Foot, Option<f64>)]) -> ActionTable {
        ActionTable {
            state_dim: STATE_DIM,
            action_dim: ACTION_DIM,
            rows: rows
                .iter()
                .map(|&(foot, pitch)| ActionTableRow {
                    state: state.to_vec(),
                    mean_rad: action.to_vec(),
                    std_rad: vec![0.0; ACTION_DIM],
                    expected_cost: 0.0,
                    support_foot: foot,
                    platform_pitch_rad: pitch,
                })
                .collect(),
        }
    }

    #[test]
    fn a_right_foot_row_is_fitted_mirrored_and_comes_back_as_its_action() {
        let state: Vec<f64> = (0..STATE_DIM).map(|i| 0.01 * (i + 1) as f64).collect();
        let action = vec![
            0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.008, 0.009, 0.03,
        ];
        let table = table(&state, &action, &[(Foot::Left, None), (Foot::Right, None)]);
        let frame = LearnerInputs::new(&[ObservationExtra::SupportFrame]).unwrap();
        let problem = FitProblem::new(&table, 0.02, &frame).unwrap();
        let clamped: Vec<f64> = action.iter().map(|a| a.clamp(-0.02, 0.02)).collect();
        // The left row as it is.
        assert_eq!(&problem.states[..STATE_DIM], &state[..]);
        assert_eq!(&problem.targets[..ACTION_DIM], &clamped[..]);
        // The right row: the state the learner sees on the right foot, and a target that
        // the learner's output mirror turns back into the row's action.
        let info = StepInfo::standing(Foot::Right);
        assert_eq!(
            &problem.states[STATE_DIM..],
            &frame.input(&state, &info)[..]
        );
        assert_ne!(&problem.states[STATE_DIM..], &state[..]);
        let target = problem.targets[ACTION_DIM..].to_vec();
        assert_ne!(target, clamped);
        assert_eq!(frame.to_joints(target, &info), clamped);
        // In the joints' frame nothing is mirrored.
        let plain = FitProblem::new(&table, 0.02, &LearnerInputs::state_only()).unwrap();
        assert_eq!(&plain.states[STATE_DIM..], &state[..]);
        assert_eq!(&plain.targets[ACTION_DIM..], &clamped[..]);
        // The normalisation sees the states as the learner does.
        let both: Vec<f64> = state.iter().chain(&state).copied().collect();
        let feet = [Foot::Left, Foot::Right];
        let framed = normaliser(&both, &feet, &frame).unwrap();
        let fitted = Normalizer::fit(&problem.states, STATE_DIM).unwrap();
        assert_eq!(framed, fitted);
        // The table mean is taken in the learner's frame too.
        let mean = table_mean_action(&table, 0.02, &frame);
        let mirrored = mirror(&action);
        for k in 0..ACTION_DIM {
            let want = 0.5 * (action[k] + mirrored[k]);
            assert!(
                (mean[k] - want.clamp(-0.0199, 0.0199)).abs() < 1e-12,
                "{mean:?}"
            );
        }
    }

    #[test]
    fn with_the_sensed_tilt_a_pitched_table_is_fitted_on_the_whole_input() {
        let state: Vec<f64> = (0..STATE_DIM).map(|i| 0.01 * (i + 1) as f64).collect();
        let pitched = table(
            &state,
            &[0.01; ACTION_DIM],
            &[(Foot::Left, Some(0.12)), (Foot::Right, Some(-0.05))],
        );
        let tilt = LearnerInputs::new(&[
            ObservationExtra::SupportFrame,
            ObservationExtra::PlatformTilt,
        ])
        .unwrap();
        let problem = FitProblem::new(&pitched, 0.02, &tilt).unwrap();
        assert_eq!(problem.input_dim, STATE_DIM + 2);
        assert_eq!(problem.states.len(), 2 * (STATE_DIM + 2));
        // Each row ends with its pitch and no roll, as the learner senses them.
        assert_eq!(&problem.states[STATE_DIM..STATE_DIM + 2], &[0.12, 0.0]);
        let right = &problem.states[STATE_DIM + 2..];
        let mut info = StepInfo::standing(Foot::Right);
        info.sensed_tilt_rad = [-0.05, 0.0];
        assert_eq!(right, &tilt.input(&state, &info)[..]);
        assert_eq!(
            problem.extras_meta(&tilt).as_deref(),
            Some("support-frame,platform-tilt")
        );
        let norm = Normalizer::fit(&problem.states[..STATE_DIM], STATE_DIM).unwrap();
        let norm = problem.normaliser(norm, &tilt).unwrap();
        assert_eq!(norm.dim(), STATE_DIM + 2);
        assert_eq!((norm.mean[STATE_DIM], norm.std[STATE_DIM]), (0.0, 0.2));

        // A table without the pitch, or an extra the table cannot give: the state alone.
        let mut unpitched = pitched.clone();
        unpitched.rows[1].platform_pitch_rad = None;
        let problem = FitProblem::new(&unpitched, 0.02, &tilt).unwrap();
        assert_eq!(
            (problem.input_dim, problem.extras_meta(&tilt)),
            (STATE_DIM, None)
        );
        let phase =
            LearnerInputs::new(&[ObservationExtra::PlatformTilt, ObservationExtra::GaitPhase])
                .unwrap();
        let problem = FitProblem::new(&pitched, 0.02, &phase).unwrap();
        assert_eq!(problem.input_dim, STATE_DIM);
        assert_eq!(problem.states.len(), 2 * STATE_DIM);
    }

    fn mirror(a: &[f64]) -> Vec<f64> {
        let a: [f64; ACTION_DIM] = std::array::from_fn(|k| a[k]);
        crate::control::inputs::mirror_joints(&a).to_vec()
    }
}
