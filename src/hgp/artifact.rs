//! The `hgp/` artifact directory: everything needed to predict with both layers, the
//! design data of layer 2 (so that the controller can extend it), and the action table.
//!
//! | file | content |
//! |---|---|
//! | `arrays.safetensors` | F64 arrays, row-major: `layer1.out{k}.*` and `layer2.out{k}.*` (per output: exact GPs `x`, `y`, `noise` in normalised units; sparse GPs `inducing`, `l_m`, `l_b`, `w`), `layer2.design_x` (n2×22, raw), `layer2.design_y` (n2×2, CoP change in m), `layer2.design_noise` (n2×2, m²), `representative_states` (M×12) |
//! | `action_table.csv` | per representative state: `s0..s11`, `mu0..mu9`, `sigma0..sigma9` (rad), `expected_cost` |
//! | `model.json` | format and version, state and action names, cost (desired offset, width, horizon H), observation noise, the `[hgp]` config used, per-layer normalisation (mean, std per column) and per-output kind and hyperparameters (natural logs, normalised units), the SHA-256 of `arrays.safetensors`, hold-out accuracy and fit reports |
//!
//! Every file is written atomically; `model.json` is written last and names the hash of the
//! arrays it belongs with, so a directory left by an interrupted write is refused on load.

use std::collections::HashMap;
use std::path::Path;

use faer::Mat;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use super::action_table::ActionTable;
use super::config::HgpConfig;
use super::cost::CopCost;
use super::fit::{HgpFit, OutputAccuracy};
use super::model::HierarchicalGp;
use super::HgpError;
use crate::gp::model::{from_row_major, to_row_major, NamedArray, StoredModel};
use crate::gp::{FitReport, GpModel};
use crate::stamp::sha256_hex;

pub const FORMAT: &str = "naohrl-hgp";
/// 2: the cost aims at each support foot's desired CoP (`CopCost`), the action table
/// names the foot. Still 2 with the cost's horizon (`cost.horizon_steps`,
/// `config.cost_horizon_steps`): a `model.json` without them has the one-step cost it
/// was fitted with, H = 1, which is what they default to.
pub const VERSION: u32 = 2;
pub const MODEL_FILE: &str = "model.json";
pub const ARRAYS_FILE: &str = "arrays.safetensors";
pub const TABLE_FILE: &str = "action_table.csv";

/// `model.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelJson {
    pub format: String,
    pub version: u32,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
    pub state_dim: usize,
    pub action_dim: usize,
    pub cost: CopCost,
    /// Observation noise variance of the next CoP x, y (m²).
    pub obs_noise_var: [f64; 2],
    pub config: HgpConfig,
    pub layer1: StoredModel,
    pub layer2: StoredModel,
    pub arrays_sha256: String,
    pub train_points: usize,
    pub holdout_points: usize,
    pub holdout: Vec<OutputAccuracy>,
    pub layer1_reports: Vec<FitReport>,
    pub layer2_reports: Vec<FitReport>,
    /// The dataset's actions were residuals on the feedback baseline
    /// (`collect.residual_on_feedback`): the model predicts what a residual does under the
    /// baseline, not what an action does alone. Absent in older files: false.
    #[serde(default)]
    pub residual_actions: bool,
}

/// What [`load`] returns.
#[derive(Debug, Clone)]
pub struct LoadedHgp {
    pub model: HierarchicalGp,
    pub table: ActionTable,
    pub config: HgpConfig,
    pub meta: ModelJson,
}

fn names(sd: usize, ad: usize) -> (Vec<String>, Vec<String>) {
    use crate::task::layout::{action_names, state_names, ACTION_DIM, STATE_DIM};
    if sd == STATE_DIM && ad == ACTION_DIM {
        (state_names(), action_names())
    } else {
        (
            (0..sd).map(|i| format!("s{i}")).collect(),
            (0..ad).map(|i| format!("a{i}")).collect(),
        )
    }
}

fn matrix_array(name: &str, m: &Mat<f64>) -> NamedArray {
    (
        name.to_string(),
        vec![m.nrows(), m.ncols()],
        to_row_major(m.as_ref()),
    )
}

/// Layer 2's design arrays (x raw, CoP change, noise), in `two_layer_arrays`' order.
const DESIGN_NAMES: [&str; 3] = ["layer2.design_x", "layer2.design_y", "layer2.design_noise"];

/// The two layers and layer 2's design; both planners store them under these names, so
/// one writer keeps their files alike.
pub(crate) fn two_layer_arrays(layers: [&GpModel; 2], design: [&Mat<f64>; 3]) -> Vec<NamedArray> {
    let mut arrays = layers[0].to_arrays("layer1.");
    arrays.extend(layers[1].to_arrays("layer2."));
    for (name, m) in DESIGN_NAMES.into_iter().zip(design) {
        arrays.push(matrix_array(name, m));
    }
    arrays
}

/// The two layers stored by [`two_layer_arrays`].
pub(crate) fn read_layers(
    arrays: &ArraysByName,
    layer1: &StoredModel,
    layer2: &StoredModel,
) -> Result<(GpModel, GpModel), HgpError> {
    let get = |name: &str| arrays.get(name).cloned();
    Ok((
        GpModel::from_stored(layer1, "layer1.", &get)?,
        GpModel::from_stored(layer2, "layer2.", &get)?,
    ))
}

/// The array `name` as a matrix of `cols` columns, all finite.
pub(crate) fn read_matrix(
    dir: &Path,
    arrays: &ArraysByName,
    name: &str,
    cols: usize,
) -> Result<Mat<f64>, HgpError> {
    let err = |m: String| artifact_err(dir, m);
    let (shape, v) = arrays
        .get(name)
        .ok_or_else(|| err(format!("missing array {name}")))?;
    if shape.len() != 2 || shape[1] != cols || v.iter().any(|x| !x.is_finite()) {
        return Err(err(format!(
            "array {name}: shape {shape:?}, expected [_, {cols}]"
        )));
    }
    Ok(from_row_major(shape[0], shape[1], v))
}

/// Writes `dir/` (created if needed); `residual_actions`: the dataset's actions were
/// residuals on the feedback baseline ([`ModelJson::residual_actions`]).
pub fn save(
    dir: &Path,
    fit: &HgpFit,
    config: &HgpConfig,
    residual_actions: bool,
) -> Result<(), HgpError> {
    crate::artifact::ensure_dir(dir)?;
    let m = &fit.model;
    let mut arrays = two_layer_arrays(
        [&m.layer1, &m.layer2],
        [&m.layer2_x, &m.layer2_y, &m.layer2_noise],
    );
    let reps = Mat::from_fn(m.representative_states.len(), m.state_dim, |i, j| {
        m.representative_states[i][j]
    });
    arrays.push(matrix_array("representative_states", &reps));
    let sha = write_arrays(dir, ARRAYS_FILE, arrays)?;
    fit.table.write_csv(&dir.join(TABLE_FILE))?;
    let (state_names, action_names) = names(m.state_dim, m.action_dim);
    let meta = ModelJson {
        format: FORMAT.into(),
        version: VERSION,
        state_names,
        action_names,
        state_dim: m.state_dim,
        action_dim: m.action_dim,
        cost: m.cost,
        obs_noise_var: m.obs_noise_var,
        config: config.clone(),
        layer1: m.layer1.stored(),
        layer2: m.layer2.stored(),
        arrays_sha256: sha,
        train_points: fit.train_points,
        holdout_points: fit.holdout_points,
        holdout: fit.holdout.clone(),
        layer1_reports: fit.layer1_reports.clone(),
        layer2_reports: fit.layer2_reports.clone(),
        residual_actions,
    };
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| artifact_err(dir, e.to_string()))?;
    crate::artifact::write_bytes_atomic(&dir.join(MODEL_FILE), &json)?;
    Ok(())
}

/// Writes named F64 arrays as `dir/file` (safetensors, atomic); returns the file's SHA-256.
pub(crate) fn write_arrays(
    dir: &Path,
    file: &str,
    arrays: Vec<NamedArray>,
) -> Result<String, HgpError> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = arrays
        .into_iter()
        .map(|(n, shape, v)| (n, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect()))
        .collect();
    let views: Vec<(String, TensorView<'_>)> = bytes
        .iter()
        .map(|(n, shape, b)| {
            TensorView::new(Dtype::F64, shape.clone(), b)
                .map(|v| (n.clone(), v))
                .map_err(|e| artifact_err(dir, e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let mut info = HashMap::new();
    info.insert("format".to_string(), FORMAT.to_string());
    let blob =
        safetensors::serialize(views, Some(info)).map_err(|e| artifact_err(dir, e.to_string()))?;
    let sha = sha256_hex(&blob);
    crate::artifact::write_bytes_atomic(&dir.join(file), &blob)?;
    Ok(sha)
}

/// F64 arrays by name: (shape, row-major values).
pub(crate) type ArraysByName = HashMap<String, (Vec<usize>, Vec<f64>)>;

/// The F64 arrays of `dir/file` by name (shape, row-major values), after checking that the
/// file is the one `meta_file` names by its hash.
pub(crate) fn read_arrays(
    dir: &Path,
    file: &str,
    meta_file: &str,
    sha256: &str,
) -> Result<ArraysByName, HgpError> {
    let err = |m: String| artifact_err(dir, m);
    let blob = crate::artifact::read_bytes(&dir.join(file))?;
    if sha256_hex(&blob) != sha256 {
        return Err(err(format!(
            "{file} does not match {meta_file} (interrupted write?): fit again"
        )));
    }
    let tensors = SafeTensors::deserialize(&blob).map_err(|e| err(format!("{file}: {e}")))?;
    Ok(tensors
        .tensors()
        .into_iter()
        .filter(|(_, t)| t.dtype() == Dtype::F64)
        .map(|(name, t)| {
            let v = t
                .data()
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect();
            (name, (t.shape().to_vec(), v))
        })
        .collect())
}

pub(crate) fn artifact_err(dir: &Path, message: String) -> HgpError {
    HgpError::Artifact {
        path: dir.display().to_string(),
        message,
    }
}

/// Reads `dir/`, checking format, version, dimensions and the arrays' hash.
pub fn load(dir: &Path) -> Result<LoadedHgp, HgpError> {
    let err = |m: String| artifact_err(dir, m);
    let json = crate::artifact::read_bytes(&dir.join(MODEL_FILE))?;
    let mut value: serde_json::Value =
        serde_json::from_slice(&json).map_err(|e| err(format!("{MODEL_FILE}: {e}")))?;
    super::config::strip_removed_keys(&mut value);
    let meta: ModelJson =
        serde_json::from_value(value).map_err(|e| err(format!("{MODEL_FILE}: {e}")))?;
    if meta.format != FORMAT || meta.version != VERSION {
        return Err(err(format!(
            "format {} v{} (expected {FORMAT} v{VERSION})",
            meta.format, meta.version
        )));
    }
    let max_h = super::config::MAX_COST_HORIZON_STEPS;
    if !(1..=max_h).contains(&meta.cost.horizon_steps) {
        return Err(err(format!(
            "cost horizon {} steps (expected 1 to {max_h})",
            meta.cost.horizon_steps
        )));
    }
    let arrays = read_arrays(dir, ARRAYS_FILE, MODEL_FILE, &meta.arrays_sha256)?;
    let matrix = |name: &str, cols: usize| read_matrix(dir, &arrays, name, cols);
    let (sd, ad) = (meta.state_dim, meta.action_dim);
    let (layer1, layer2) = read_layers(&arrays, &meta.layer1, &meta.layer2)?;
    if layer1.input_dim() != sd + ad || layer2.input_dim() != sd + ad || layer2.output_dim() != 2 {
        return Err(err(
            "layer dimensions do not match the state and action".into()
        ));
    }
    let reps = matrix("representative_states", sd)?;
    let model = HierarchicalGp {
        state_dim: sd,
        action_dim: ad,
        layer1,
        layer2,
        layer2_x: matrix("layer2.design_x", sd + ad)?,
        layer2_y: matrix("layer2.design_y", 2)?,
        layer2_noise: matrix("layer2.design_noise", 2)?,
        obs_noise_var: meta.obs_noise_var,
        representative_states: (0..reps.nrows())
            .map(|i| (0..sd).map(|j| reps[(i, j)]).collect())
            .collect(),
        cost: meta.cost,
    };
    let table = ActionTable::read_csv(&dir.join(TABLE_FILE), sd, ad)?;
    Ok(LoadedHgp {
        model,
        table,
        config: meta.config.clone(),
        meta,
    })
}
