//! The native half of `naohrl.evaluate`: episodes through `control::run_episode`, the loop
//! `rollout`, `train` and `eval-robustness` share, so the metric is the project's by
//! construction (mean CoP error over the physical single-support steps, falls), and the
//! summary `rollout` prints. Three kinds of policy: an actor file (as `policy:FILE`), a
//! controller spec (`nominal`, `feedback:NAME`, `policy:FILE`, `hgp:DIR`: `rollout
//! --controller`) and any Python callable.

use std::path::PathBuf;

use naohrl::control::inputs::LearnerInputs;
use naohrl::control::residual::FeedbackResidual;
use naohrl::control::{
    run_episode, ControlError, Controller, ControllerSpec, EpisodeStats, LoadedController,
    PolicyController,
};
use naohrl::seeding::{derive_seed, stream};
use naohrl::task::{EpisodeEnd, StepInfo, ACTION_DIM};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use rayon::prelude::*;

use crate::actor::{load_error, NativeActor};
use crate::core::env_error;
use crate::env::{end_name, f64_bytes, read_f64s};
use crate::setup::{ResidualArg, Setup};

/// One episode's figures.
struct Episode {
    seed: u64,
    stats: EpisodeStats,
    end: Option<EpisodeEnd>,
}

fn control_error(e: ControlError) -> PyErr {
    match e {
        ControlError::Env(e) => env_error(e),
        ControlError::Spec(_) => PyValueError::new_err(e.to_string()),
        other => PyRuntimeError::new_err(other.to_string()),
    }
}

/// Runs one episode per seed, in parallel on `threads`, each on a fresh environment and a
/// fresh controller; results in seed order.
fn run_parallel(
    setup: &Setup,
    seeds: &[u64],
    max_steps: usize,
    threads: usize,
    controller: &(dyn Fn() -> Box<dyn Controller> + Sync),
) -> PyResult<Vec<Episode>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    pool.install(|| {
        seeds
            .par_iter()
            .map(|&seed| {
                let mut env = setup.make_env()?;
                let mut c = controller();
                let stats = run_episode(&mut env, c.as_mut(), seed, max_steps, &mut ())
                    .map_err(control_error)?;
                Ok(Episode {
                    seed,
                    stats,
                    end: env.end(),
                })
            })
            .collect()
    })
}

/// Episodes and the summary as `rollout` reports them.
fn report<'py>(
    py: Python<'py>,
    episodes: &[Episode],
) -> PyResult<(Vec<Bound<'py, PyDict>>, Bound<'py, PyDict>)> {
    let mut rows = Vec::with_capacity(episodes.len());
    for e in episodes {
        let s = &e.stats;
        let d = PyDict::new(py);
        d.set_item("seed", e.seed)?;
        d.set_item("steps", s.steps)?;
        d.set_item("total_reward", s.total_reward)?;
        d.set_item("fell", s.fell)?;
        d.set_item("end", e.end.map(end_name))?;
        d.set_item("distance_m", s.distance_m)?;
        d.set_item("time_s", s.time_s)?;
        d.set_item("velocity_m_s", s.velocity_m_s)?;
        d.set_item("mean_ss_cop_error_m", s.mean_ss_cop_error_m)?;
        d.set_item("ss_steps", s.ss_steps)?;
        d.set_item("mean_clock_ss_cop_error_m", s.mean_clock_ss_cop_error_m)?;
        d.set_item("clock_ss_steps", s.clock_ss_steps)?;
        rows.push(d);
    }
    // `rollout`'s summary: distance and velocity over every episode, the CoP error over
    // those with a physical single-support step.
    let n = episodes.len() as f64;
    let ss: Vec<f64> = episodes
        .iter()
        .filter_map(|e| e.stats.mean_ss_cop_error_m)
        .collect();
    let summary = PyDict::new(py);
    summary.set_item("episodes", episodes.len())?;
    summary.set_item("falls", episodes.iter().filter(|e| e.stats.fell).count())?;
    summary.set_item(
        "mean_ss_cop_error_m",
        (!ss.is_empty()).then(|| ss.iter().sum::<f64>() / ss.len() as f64),
    )?;
    summary.set_item(
        "mean_distance_m",
        episodes.iter().map(|e| e.stats.distance_m).sum::<f64>() / n,
    )?;
    summary.set_item(
        "mean_velocity_m_s",
        episodes.iter().map(|e| e.stats.velocity_m_s).sum::<f64>() / n,
    )?;
    Ok((rows, summary))
}

fn threads_or_default(threads: Option<usize>, episodes: usize) -> PyResult<usize> {
    match threads {
        Some(0) => Err(PyValueError::new_err("threads must be at least 1")),
        Some(t) => Ok(t),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
    .map(|t| t.min(episodes.max(1)))
}

type Report<'py> = (Vec<Bound<'py, PyDict>>, Bound<'py, PyDict>);

/// An actor file's policy, on the baseline its file names (rebuilt with this config's
/// action mode, as `rollout --controller policy:FILE` loads it).
#[pyfunction]
#[pyo3(signature = (actor, stage, seeds, config, sets, max_steps, threads))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_actor<'py>(
    py: Python<'py>,
    actor: PyRef<'py, NativeActor>,
    stage: &str,
    seeds: Vec<u64>,
    config: Option<PathBuf>,
    sets: Vec<String>,
    max_steps: Option<usize>,
    threads: Option<usize>,
) -> PyResult<Report<'py>> {
    let setup = Setup::new(stage, config, &sets, ResidualArg::Off, None)?;
    let p = &actor.policy;
    let policy = PolicyController {
        name: format!("policy:{}", actor.path.display()),
        actor: p.actor.clone(),
        inputs: p.inputs.clone(),
        residual: p
            .residual
            .as_ref()
            .map(|r| FeedbackResidual::new(r.spec(), &setup.config.task)),
    };
    let threads = threads_or_default(threads, seeds.len())?;
    let make = || -> Box<dyn Controller> { Box::new(policy.clone()) };
    let episodes = py.detach(|| {
        run_parallel(
            &setup,
            &seeds,
            max_steps.unwrap_or(usize::MAX),
            threads,
            &make,
        )
    })?;
    report(py, &episodes)
}

/// A `rollout --controller` spec, loaded as `rollout` loads it (the model-based
/// controller's stream included).
#[pyfunction]
#[pyo3(signature = (spec, stage, seeds, config, sets, max_steps, threads))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_spec<'py>(
    py: Python<'py>,
    spec: &str,
    stage: &str,
    seeds: Vec<u64>,
    config: Option<PathBuf>,
    sets: Vec<String>,
    max_steps: Option<usize>,
    threads: Option<usize>,
) -> PyResult<Report<'py>> {
    let setup = Setup::new(stage, config, &sets, ResidualArg::Off, None)?;
    let spec: ControllerSpec = spec.parse().map_err(control_error)?;
    let c = &setup.config;
    let controller_seed = derive_seed(c.seed, &[stream::ROLLOUT, u64::MAX]);
    let loaded =
        LoadedController::load(&spec, controller_seed, &c.feedback, &c.task).map_err(load_error)?;
    let threads = threads_or_default(threads, seeds.len())?;
    let make = || loaded.instantiate();
    let episodes = py.detach(|| {
        run_parallel(
            &setup,
            &seeds,
            max_steps.unwrap_or(usize::MAX),
            threads,
            &make,
        )
    })?;
    report(py, &episodes)
}

/// A Python callable as a controller: it gets the learner's input as f64 bytes and returns
/// the action (the residual, on a baseline) as f64 bytes (`naohrl._evaluate` wraps the
/// user's function). An exception it raises ends the episode and is raised again.
struct PyController {
    function: Py<PyAny>,
    inputs: LearnerInputs,
    residual: Option<FeedbackResidual>,
    raised: Option<PyErr>,
}

impl Controller for PyController {
    fn name(&self) -> String {
        "python".into()
    }

    fn begin_episode(&mut self) {
        if let Some(r) = &mut self.residual {
            r.begin_episode();
        }
    }

    fn act(&mut self, observation: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let input = self.inputs.input(observation, info);
        let action = Python::attach(|py| -> PyResult<Vec<f64>> {
            let out = self.function.call1(py, (f64_bytes(py, input),))?;
            read_f64s(out.bind(py).cast::<PyBytes>()?.as_bytes())
        });
        let action = match action {
            Ok(a) => a,
            Err(e) => {
                self.raised = Some(e);
                return Err(ControlError::Act {
                    name: self.name(),
                    message: "the policy raised an exception".into(),
                });
            }
        };
        match &mut self.residual {
            Some(r) if action.len() == ACTION_DIM => r.compose(observation, info, &action),
            // A wrong length reaches the environment's own check.
            _ => Ok(action),
        }
    }

    fn frozen(&self) -> Box<dyn Controller> {
        unreachable!("evaluation runs the controller itself")
    }
}

/// A Python callable on the learner's inputs (state and extras as `make` gives them),
/// one episode after another, the GIL released while the physics runs.
#[pyfunction]
#[pyo3(signature = (function, stage, seeds, config, sets, residual_from_config, residual_spec, observation_extras, max_steps))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_callable<'py>(
    py: Python<'py>,
    function: Py<PyAny>,
    stage: &str,
    seeds: Vec<u64>,
    config: Option<PathBuf>,
    sets: Vec<String>,
    residual_from_config: bool,
    residual_spec: Option<(f64, f64, f64)>,
    observation_extras: Option<Vec<String>>,
    max_steps: Option<usize>,
) -> PyResult<Report<'py>> {
    let residual = ResidualArg::new(residual_from_config, residual_spec)?;
    let setup = Setup::new(stage, config, &sets, residual, observation_extras)?;
    let mut env = setup.make_env()?;
    let mut controller = PyController {
        function,
        inputs: setup.inputs.clone(),
        residual: setup
            .residual
            .map(|spec| FeedbackResidual::new(spec, &setup.config.task)),
        raised: None,
    };
    let mut episodes = Vec::with_capacity(seeds.len());
    for &seed in &seeds {
        let stats = py.detach(|| {
            run_episode(
                &mut env,
                &mut controller,
                seed,
                max_steps.unwrap_or(usize::MAX),
                &mut (),
            )
        });
        if let Some(e) = controller.raised.take() {
            return Err(e);
        }
        episodes.push(Episode {
            seed,
            stats: stats.map_err(control_error)?,
            end: env.end(),
        });
    }
    report(py, &episodes)
}
