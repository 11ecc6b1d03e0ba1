//! The native halves of `naohrl.BalanceEnv` and `naohrl.BalanceVecEnv` (the Gymnasium
//! classes are in Python, `naohrl/_env.py`). Observations, actions and the vector env's
//! outcomes cross as little-endian f64 (bools as u8) bytes, which numpy reads without a
//! copy; the physics runs with the GIL released, a vector env's environments on worker
//! threads of its own (`workers`). Every environment is independent, so results never
//! depend on the number of threads.

use std::path::PathBuf;

use naohrl::env::check_action;
use naohrl::task::layout::{action_names, state_names};
use naohrl::task::{EpisodeEnd, Foot, StepInfo, SupportPhase, ACTION_BOUND_RAD, ACTION_DIM};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyDict};

use crate::core::{EnvCore, Outcome};
use crate::setup::{ResidualArg, Setup};
use crate::workers::{Pool, Work};

/// f64s as little-endian bytes.
pub fn f64_bytes<'py>(
    py: Python<'py>,
    values: impl IntoIterator<Item = f64>,
) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = values.into_iter().flat_map(f64::to_le_bytes).collect();
    PyBytes::new(py, &bytes)
}

/// Little-endian f64 bytes back to numbers.
pub fn read_f64s(bytes: &[u8]) -> PyResult<Vec<f64>> {
    if !bytes.len().is_multiple_of(8) {
        return Err(PyValueError::new_err(format!(
            "{} bytes are not a whole number of f64s",
            bytes.len()
        )));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("chunks of 8")))
        .collect())
}

pub fn foot_name(foot: Foot) -> &'static str {
    match foot {
        Foot::Left => "left",
        Foot::Right => "right",
    }
}

pub fn end_name(end: EpisodeEnd) -> &'static str {
    match end {
        EpisodeEnd::Fall => "fall",
        EpisodeEnd::EndOfPlatform => "end-of-platform",
        EpisodeEnd::TimeLimit => "time-limit",
    }
}

/// The scalar info keys, f64 then bool, in the order both env kinds report them.
const F64_KEYS: [&str; 7] = [
    "cop_error_m",
    "time_s",
    "distance_m",
    "swing_load_fraction",
    "platform_pitch_rad",
    "platform_roll_rad",
    "heading_rad",
];
const BOOL_KEYS: [&str; 3] = ["physical_single_support", "gait_single_support", "fell"];

fn f64_values(info: &StepInfo) -> [f64; 7] {
    [
        info.cop_error_m,
        info.time_s,
        info.distance_m,
        info.swing_load_fraction,
        info.platform_pitch_rad,
        info.platform_roll_rad,
        info.heading_rad,
    ]
}

fn bool_values(info: &StepInfo) -> [bool; 3] {
    [
        info.physical_single_support,
        info.phase == SupportPhase::Single,
        info.fell,
    ]
}

/// One environment's info as a dict of Python scalars (the CoP vectors as f64 bytes).
fn info_dict<'py>(py: Python<'py>, o: &Outcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, v) in F64_KEYS.iter().zip(f64_values(&o.info)) {
        d.set_item(key, v)?;
    }
    for (key, v) in BOOL_KEYS.iter().zip(bool_values(&o.info)) {
        d.set_item(key, v)?;
    }
    d.set_item("support_foot", foot_name(o.info.support_foot))?;
    d.set_item("measured_cop_m", f64_bytes(py, o.info.measured_cop_m))?;
    d.set_item("desired_cop_m", f64_bytes(py, o.info.desired_cop_m))?;
    d.set_item("end", o.end.map(end_name))?;
    Ok(d)
}

/// The environment's shape, names and bound, shared by both kinds.
fn describe<'py>(
    py: Python<'py>,
    setup: &Setup,
    observation_dim: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mut names = state_names();
    names.extend(setup.inputs.extra_names());
    d.set_item("observation_dim", observation_dim)?;
    d.set_item("action_dim", ACTION_DIM)?;
    d.set_item("action_bound_rad", ACTION_BOUND_RAD)?;
    d.set_item("observation_names", names)?;
    d.set_item("action_names", action_names())?;
    d.set_item("stage", &setup.stage)?;
    d.set_item("platform", setup.platform.to_string())?;
    d.set_item("control_dt_s", setup.config.sim.control_dt_s())?;
    d.set_item(
        "observation_extras",
        setup
            .inputs
            .extras()
            .iter()
            .map(|e| e.name())
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "residual_on_feedback",
        setup.residual.map(|r| {
            (
                r.gains.pitch_rad_per_m_step,
                r.gains.roll_rad_per_m_step,
                r.max_offset_rad,
            )
        }),
    )?;
    Ok(d)
}

/// One balance environment (`naohrl.make`).
#[pyclass(module = "naohrl._native")]
pub struct NativeEnv {
    core: EnvCore,
    description: Py<PyDict>,
}

#[pymethods]
impl NativeEnv {
    #[new]
    #[pyo3(signature = (stage, config, sets, residual_from_config, residual_spec, observation_extras))]
    fn new(
        py: Python<'_>,
        stage: &str,
        config: Option<PathBuf>,
        sets: Vec<String>,
        residual_from_config: bool,
        residual_spec: Option<(f64, f64, f64)>,
        observation_extras: Option<Vec<String>>,
    ) -> PyResult<NativeEnv> {
        let residual = ResidualArg::new(residual_from_config, residual_spec)?;
        let setup = Setup::new(stage, config, &sets, residual, observation_extras)?;
        let core = EnvCore::new(&setup)?;
        let description = describe(py, &setup, core.observation_dim())?.unbind();
        Ok(NativeEnv { core, description })
    }

    /// Shape, names, bound, stage and platform.
    fn describe(&self, py: Python<'_>) -> Py<PyDict> {
        self.description.clone_ref(py)
    }

    /// (observation bytes, info).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyDict>)> {
        let core = &mut self.core;
        let o = py.detach(|| core.reset(seed));
        Ok((
            f64_bytes(py, o.observation.iter().copied()),
            info_dict(py, &o)?,
        ))
    }

    /// (observation bytes, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &[u8],
    ) -> PyResult<(Bound<'py, PyBytes>, f64, bool, bool, Bound<'py, PyDict>)> {
        let action = read_f64s(action)?;
        let core = &mut self.core;
        let o = py.detach(|| core.step(&action))?;
        Ok((
            f64_bytes(py, o.observation.iter().copied()),
            o.reward,
            o.terminated,
            o.truncated,
            info_dict(py, &o)?,
        ))
    }
}

/// Characters of the support foot's name in the batch (numpy's `<U5`, "right").
const FOOT_CHARS: usize = 5;

/// The fields of `batch`, in order: (name, numpy dtype, shape); Python reads a batch as
/// one record of these.
fn batch_fields(n: usize, dim: usize) -> Vec<(String, String, Vec<usize>)> {
    let field = |name: &str, dtype: &str, shape: &[usize]| {
        (name.to_string(), dtype.to_string(), shape.to_vec())
    };
    let mut fields = vec![
        field("observation", "<f8", &[n, dim]),
        field("reward", "<f8", &[n]),
    ];
    fields.extend(F64_KEYS.iter().map(|k| field(k, "<f8", &[n])));
    fields.push(field("measured_cop_m", "<f8", &[n, 2]));
    fields.push(field("desired_cop_m", "<f8", &[n, 2]));
    fields.push(field("support_foot", &format!("<U{FOOT_CHARS}"), &[n]));
    fields.push(field("terminated", "|b1", &[n]));
    fields.push(field("truncated", "|b1", &[n]));
    fields.extend(BOOL_KEYS.iter().map(|k| field(k, "|b1", &[n])));
    fields
}

/// A step's or reset's outcomes as one buffer numpy reads without a copy (`batch_fields`):
/// f64s, each key every environment's in order, the support feet as UCS-4, then bools
/// as u8.
fn batch<'py>(
    py: Python<'py>,
    outcomes: &[Outcome],
    dim: usize,
) -> PyResult<Bound<'py, PyByteArray>> {
    let n = outcomes.len();
    let f64s = n * (dim + 1 + F64_KEYS.len() + 4);
    let len = 8 * f64s + 4 * FOOT_CHARS * n + (2 + BOOL_KEYS.len()) * n;
    PyByteArray::new_with(py, len, |buf| {
        let (floats, rest) = buf.split_at_mut(8 * f64s);
        let (feet, bools) = rest.split_at_mut(4 * FOOT_CHARS * n);
        let observations = outcomes.iter().flat_map(|o| {
            debug_assert_eq!(o.observation.len(), dim);
            o.observation.iter().copied()
        });
        let scalars =
            (0..F64_KEYS.len()).flat_map(|k| outcomes.iter().map(move |o| f64_values(&o.info)[k]));
        let values = observations
            .chain(outcomes.iter().map(|o| o.reward))
            .chain(scalars)
            .chain(outcomes.iter().flat_map(|o| o.info.measured_cop_m))
            .chain(outcomes.iter().flat_map(|o| o.info.desired_cop_m));
        for (out, v) in floats.chunks_exact_mut(8).zip(values) {
            out.copy_from_slice(&v.to_le_bytes());
        }
        for (out, o) in feet.chunks_exact_mut(4 * FOOT_CHARS).zip(outcomes) {
            // Zero-padded, as numpy pads shorter strings.
            for (c, ch) in out
                .chunks_exact_mut(4)
                .zip(foot_name(o.info.support_foot).chars())
            {
                c.copy_from_slice(&u32::from(ch).to_le_bytes());
            }
        }
        let flags = (outcomes.iter().map(|o| o.terminated))
            .chain(outcomes.iter().map(|o| o.truncated))
            .chain(
                (0..BOOL_KEYS.len())
                    .flat_map(|k| outcomes.iter().map(move |o| bool_values(&o.info)[k])),
            );
        for (out, v) in bools.iter_mut().zip(flags) {
            *out = u8::from(v);
        }
        Ok(())
    })
}

/// n balance environments stepped together (`naohrl.make_vec`).
#[pyclass(module = "naohrl._native")]
pub struct NativeVecEnv {
    pool: Pool,
    /// Which environments have been reset (a step before is refused).
    started: Vec<bool>,
    observation_dim: usize,
    description: Py<PyDict>,
}

impl NativeVecEnv {
    /// The batch, and whether an episode ended (Python then draws the next step's seeds).
    fn answer<'py>(
        &self,
        py: Python<'py>,
        outcomes: &[Outcome],
    ) -> PyResult<(Bound<'py, PyByteArray>, bool)> {
        let ended = outcomes.iter().any(|o| o.terminated || o.truncated);
        Ok((batch(py, outcomes, self.observation_dim)?, ended))
    }
}

#[pymethods]
impl NativeVecEnv {
    #[new]
    #[pyo3(signature = (num_envs, threads, stage, config, sets, residual_from_config, residual_spec, observation_extras))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        threads: Option<usize>,
        stage: &str,
        config: Option<PathBuf>,
        sets: Vec<String>,
        residual_from_config: bool,
        residual_spec: Option<(f64, f64, f64)>,
        observation_extras: Option<Vec<String>>,
    ) -> PyResult<NativeVecEnv> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let threads = match threads {
            Some(0) => return Err(PyValueError::new_err("threads must be at least 1")),
            Some(t) => t,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
        .min(num_envs);
        let residual = ResidualArg::new(residual_from_config, residual_spec)?;
        let setup = Setup::new(stage, config, &sets, residual, observation_extras)?;
        let cores = py.detach(|| {
            (0..num_envs)
                .map(|_| EnvCore::new(&setup))
                .collect::<PyResult<Vec<_>>>()
        })?;
        let observation_dim = cores[0].observation_dim();
        let pool = Pool::new(cores, threads).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let description = describe(py, &setup, observation_dim)?;
        description.set_item("threads", threads)?;
        description.set_item("info_f64_keys", F64_KEYS)?;
        description.set_item("info_bool_keys", BOOL_KEYS)?;
        description.set_item("batch_fields", batch_fields(num_envs, observation_dim))?;
        Ok(NativeVecEnv {
            pool,
            started: vec![false; num_envs],
            observation_dim,
            description: description.unbind(),
        })
    }

    fn describe(&self, py: Python<'_>) -> Py<PyDict> {
        self.description.clone_ref(py)
    }

    /// Resets every environment, environment i with `seeds[i]`: (batch, false).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<(Bound<'py, PyByteArray>, bool)> {
        if seeds.len() != self.started.len() {
            return Err(PyValueError::new_err(format!(
                "{} seeds for {} environments",
                seeds.len(),
                self.started.len()
            )));
        }
        let pool = &self.pool;
        let outcomes: PyResult<Vec<Outcome>> =
            py.detach(|| pool.run(Work::Reset(seeds)).into_iter().collect());
        self.started.fill(true);
        self.answer(py, &outcomes?)
    }

    /// Steps environment i with its row of `actions` (n × action_dim f64 bytes), or,
    /// where `reset_seeds[i]` is given, resets it with that seed instead (Gymnasium's
    /// next-step autoreset; None: no resets). Every action is checked before any
    /// environment moves. (batch, whether an episode ended).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
        reset_seeds: Option<Vec<Option<u64>>>,
    ) -> PyResult<(Bound<'py, PyByteArray>, bool)> {
        let n = self.started.len();
        let actions = read_f64s(actions)?;
        let seeds = reset_seeds.unwrap_or_else(|| vec![None; n]);
        if actions.len() != n * ACTION_DIM || seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "actions for {} environments of {ACTION_DIM} components and {} reset seeds, \
                 the vector env has {n} environments",
                actions.len() as f64 / ACTION_DIM as f64,
                seeds.len()
            )));
        }
        for (i, (action, seed)) in actions.chunks_exact(ACTION_DIM).zip(&seeds).enumerate() {
            if seed.is_none() {
                if !self.started[i] {
                    return Err(PyRuntimeError::new_err("call reset() before step()"));
                }
                check_action(action, ACTION_DIM)
                    .map_err(|e| PyValueError::new_err(format!("environment {i}: {e}")))?;
            }
        }
        for (started, seed) in self.started.iter_mut().zip(&seeds) {
            *started |= seed.is_some();
        }
        let pool = &self.pool;
        let outcomes: PyResult<Vec<Outcome>> = py.detach(|| {
            pool.run(Work::Step { actions, seeds })
                .into_iter()
                .collect()
        });
        self.answer(py, &outcomes?)
    }
}
