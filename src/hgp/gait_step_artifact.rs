//! The gait-step model in `hgp/` (`hgp.planner = "gait-step"`):
//!
//! | file | content |
//! |---|---|
//! | `gait_step.safetensors` | F64 arrays, row-major: `layer1.out{k}.*`, `layer2.out{k}.*` (as in `arrays.safetensors`), `layer2.design_x` (n2 × (3 + t + 2g), raw; t = 1 with the tilt input), `layer2.design_y` (n2 × 2, mean CoP error in m), `layer2.design_noise` (n2 × 2, m²) |
//! | `gait_step.json` | format and version, the action groups (joint names), the offset grid, the cost width, the observation noise, the `[hgp]` config used, both layers' normalisation and hyperparameters, the SHA-256 of the arrays, the fit reports and the hold-out accuracy (one gait step, open loop over 1, 2, 4, the answer to an offset) |
//! | `action_table.csv` | as for the control-step model: per representative control state, the planner's offsets (HRL's initial control inputs) |
//!
//! `gait_step.json` is written last and names the hash of its arrays; a fit of one planner
//! removes the other's files, so the directory holds one model.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::artifact::{
    artifact_err, read_arrays, read_layers, read_matrix, two_layer_arrays, write_arrays,
    ARRAYS_FILE, MODEL_FILE,
};
use super::config::HgpConfig;
use super::gait_step::{GaitStepFit, GaitStepModel, OffsetGrid, StepAccuracy};
use super::HgpError;
use crate::gp::model::StoredModel;
use crate::gp::FitReport;

pub const FORMAT: &str = "naohrl-hgp-gait-step";
pub const VERSION: u32 = 1;
pub const JSON_FILE: &str = "gait_step.json";
pub const ARRAYS: &str = "gait_step.safetensors";

/// `gait_step.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GaitStepJson {
    pub format: String,
    pub version: u32,
    /// Joint names of each action group, in the order of the offsets.
    pub groups: Vec<Vec<String>>,
    pub grid: OffsetGrid,
    /// The step state holds the sensed platform pitch (`hgp.tilt_input`).
    #[serde(default)]
    pub tilt_input: bool,
    pub cost_sigma_m: f64,
    pub obs_noise_var: [f64; 2],
    pub config: HgpConfig,
    pub layer1: StoredModel,
    pub layer2: StoredModel,
    pub arrays_sha256: String,
    pub train_steps: usize,
    /// Layer 2's design points D2 as fitted.
    pub layer2_points: usize,
    pub accuracy: Option<StepAccuracy>,
    pub layer1_reports: Vec<FitReport>,
    pub layer2_reports: Vec<FitReport>,
    /// The dataset's actions were residuals on the feedback baseline.
    pub residual_actions: bool,
}

/// What [`load`] returns.
#[derive(Debug, Clone)]
pub struct LoadedGaitStep {
    pub model: GaitStepModel,
    pub config: HgpConfig,
    pub meta: GaitStepJson,
}

/// True when `dir` holds a gait-step model.
pub fn is_gait_step(dir: &Path) -> bool {
    dir.join(JSON_FILE).exists()
}

/// Writes the model files (the caller writes the action table); removes the control-step
/// model's files.
pub fn save(
    dir: &Path,
    fit: &GaitStepFit,
    config: &HgpConfig,
    residual_actions: bool,
) -> Result<(), HgpError> {
    crate::artifact::ensure_dir(dir)?;
    let m = &fit.model;
    let arrays = two_layer_arrays(
        [&m.layer1, &m.layer2],
        [&m.layer2_x, &m.layer2_y, &m.layer2_noise],
    );
    let sha = write_arrays(dir, ARRAYS, arrays)?;
    let names = crate::task::layout::JOINT_NAMES;
    let meta = GaitStepJson {
        format: FORMAT.into(),
        version: VERSION,
        groups: m
            .groups
            .iter()
            .map(|g| g.iter().map(|&j| names[j].to_string()).collect())
            .collect(),
        grid: m.grid,
        tilt_input: m.tilt_input,
        cost_sigma_m: m.cost_sigma_m,
        obs_noise_var: m.obs_noise_var,
        config: config.clone(),
        layer1: m.layer1.stored(),
        layer2: m.layer2.stored(),
        arrays_sha256: sha,
        train_steps: fit.train_steps,
        layer2_points: m.layer2_x.nrows(),
        accuracy: fit.accuracy.clone(),
        layer1_reports: fit.layer1_reports.clone(),
        layer2_reports: fit.layer2_reports.clone(),
        residual_actions,
    };
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| artifact_err(dir, e.to_string()))?;
    crate::artifact::write_bytes_atomic(&dir.join(JSON_FILE), &json)?;
    for other in [MODEL_FILE, ARRAYS_FILE] {
        let path = dir.join(other);
        if path.exists() {
            std::fs::remove_file(&path).map_err(|e| {
                artifact_err(
                    dir,
                    format!("cannot remove the other planner's {other}: {e}"),
                )
            })?;
        }
    }
    Ok(())
}

/// Removes the gait-step files from `dir` (a control-step fit writes there).
pub fn remove(dir: &Path) -> Result<(), HgpError> {
    for file in [JSON_FILE, ARRAYS] {
        let path = dir.join(file);
        if path.exists() {
            std::fs::remove_file(&path).map_err(|e| {
                artifact_err(
                    dir,
                    format!("cannot remove the other planner's {file}: {e}"),
                )
            })?;
        }
    }
    Ok(())
}

/// Reads `dir/`, checking format, version, dimensions and the arrays' hash.
pub fn load(dir: &Path) -> Result<LoadedGaitStep, HgpError> {
    let err = |m: String| artifact_err(dir, m);
    let json = crate::artifact::read_bytes(&dir.join(JSON_FILE))?;
    let mut value: serde_json::Value =
        serde_json::from_slice(&json).map_err(|e| err(format!("{JSON_FILE}: {e}")))?;
    super::config::strip_removed_keys(&mut value);
    let meta: GaitStepJson =
        serde_json::from_value(value).map_err(|e| err(format!("{JSON_FILE}: {e}")))?;
    if meta.format != FORMAT || meta.version != VERSION {
        return Err(err(format!(
            "format {} v{} (expected {FORMAT} v{VERSION})",
            meta.format, meta.version
        )));
    }
    let names = crate::task::layout::JOINT_NAMES;
    let mut groups = Vec::new();
    for g in &meta.groups {
        let joints: Option<Vec<usize>> = g
            .iter()
            .map(|n| names.iter().position(|j| j == n))
            .collect();
        match joints {
            Some(j) if !j.is_empty() => groups.push(j),
            _ => return Err(err(format!("{JSON_FILE}: unknown action group {g:?}"))),
        }
    }
    if groups.is_empty()
        || meta.grid.levels < 2
        || !(meta.grid.range_rad > 0.0 && meta.grid.range_rad <= crate::task::ACTION_BOUND_RAD)
        || !(meta.cost_sigma_m.is_finite() && meta.cost_sigma_m > 0.0)
        || meta
            .obs_noise_var
            .iter()
            .any(|v| !(v.is_finite() && *v >= 0.0))
    {
        return Err(err(format!(
            "{JSON_FILE}: groups, grid, cost width or noise out of range"
        )));
    }
    let arrays = read_arrays(dir, ARRAYS, JSON_FILE, &meta.arrays_sha256)?;
    let width = super::gait_step::state_columns(meta.tilt_input) + 2 * groups.len();
    let matrix = |name: &str, cols: usize| read_matrix(dir, &arrays, name, cols);
    let (layer1, layer2) = read_layers(&arrays, &meta.layer1, &meta.layer2)?;
    if layer1.input_dim() != width
        || layer2.input_dim() != width
        || layer1.output_dim() != 2
        || layer2.output_dim() != 2
    {
        return Err(err("layer dimensions do not match the action groups".into()));
    }
    let layer2_x = matrix("layer2.design_x", width)?;
    let layer2_y = matrix("layer2.design_y", 2)?;
    let layer2_noise = matrix("layer2.design_noise", 2)?;
    if layer2_y.nrows() != layer2_x.nrows() || layer2_noise.nrows() != layer2_x.nrows() {
        return Err(err("layer 2's design arrays differ in length".into()));
    }
    let model = GaitStepModel {
        groups,
        layer1,
        layer2,
        layer2_x,
        layer2_y,
        layer2_noise,
        obs_noise_var: meta.obs_noise_var,
        cost_sigma_m: meta.cost_sigma_m,
        grid: meta.grid,
        tilt_input: meta.tilt_input,
        group_limit_rad: Vec::new(),
    };
    Ok(LoadedGaitStep {
        model,
        config: meta.config.clone(),
        meta,
    })
}
