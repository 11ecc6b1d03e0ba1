//! The native half of `naohrl.Actor`: an actor file (`pretrain`'s or `train`'s
//! `*.safetensors`) loaded and checked as `rollout --controller policy:FILE` loads it, with
//! the inputs and the baseline its metadata names.

use std::path::PathBuf;

use naohrl::control::{ControllerLoadError, PolicyController};
use naohrl::task::config::TaskConfig;
use naohrl::task::layout::state_names;
use naohrl::task::{ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::env::{f64_bytes, read_f64s};

/// A Python exception for a controller that could not be loaded.
pub fn load_error(e: ControllerLoadError) -> PyErr {
    match e {
        ControllerLoadError::Missing { .. } => PyFileNotFoundError::new_err(e.to_string()),
        ControllerLoadError::Invalid { .. } => PyValueError::new_err(e.to_string()),
    }
}

#[pyclass(module = "naohrl._native")]
pub struct NativeActor {
    pub policy: PolicyController,
    pub path: PathBuf,
}

#[pymethods]
impl NativeActor {
    /// Loads and checks an actor file. The baseline's action mode is the built-in
    /// default's; `evaluate` rebuilds the baseline with the evaluation's config.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<NativeActor> {
        if !path.exists() {
            return Err(load_error(ControllerLoadError::Missing { path }));
        }
        let policy = PolicyController::load(
            &path,
            STATE_DIM,
            ACTION_DIM,
            ACTION_BOUND_RAD,
            &TaskConfig::default(),
        )
        .map_err(load_error)?;
        Ok(NativeActor { policy, path })
    }

    fn describe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let inputs = &self.policy.inputs;
        let mut names = state_names();
        names.extend(inputs.extra_names());
        d.set_item("path", &self.path)?;
        d.set_item("observation_dim", inputs.dim())?;
        d.set_item("observation_names", names)?;
        d.set_item("action_dim", self.policy.actor.action_dim())?;
        d.set_item("action_bound_rad", self.policy.actor.action_bound())?;
        d.set_item(
            "observation_extras",
            inputs.extras().iter().map(|e| e.name()).collect::<Vec<_>>(),
        )?;
        d.set_item(
            "residual_on_feedback",
            self.policy.residual.as_ref().map(|r| {
                let s = r.spec();
                (
                    s.gains.pitch_rad_per_m_step,
                    s.gains.roll_rad_per_m_step,
                    s.max_offset_rad,
                )
            }),
        )?;
        Ok(d)
    }

    /// The network's action for each of `rows` observations (rows × observation_dim f64
    /// bytes): the residual alone when the actor was trained on a baseline.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        observations: &[u8],
        rows: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let x = read_f64s(observations)?;
        let dim = self.policy.inputs.dim();
        if rows == 0 || x.len() != rows * dim {
            return Err(PyValueError::new_err(format!(
                "observation has {} components per row, the actor expects {dim} (the state's \
                 {STATE_DIM} then its extras: {})",
                x.len() as f64 / rows.max(1) as f64,
                self.policy.inputs.to_meta()
            )));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "observation component {} is {}: observations must be finite numbers",
                i % dim,
                x[i]
            )));
        }
        let actor = &mut self.policy.actor;
        let out = py.detach(|| {
            x.chunks_exact(dim)
                .map(|row| actor.act(row))
                .collect::<Result<Vec<_>, _>>()
        });
        let out = out.map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(f64_bytes(py, out.into_iter().flatten()))
    }
}
