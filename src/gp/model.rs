//! One independent GP per output dimension (the diagonal predictive covariance of the
//! paper's equation (6)), with input and target normalisation, exact or sparse per size:
//!
//! - N ≤ `max_exact_points`: exact GP, hyperparameters fitted on all N points.
//! - N > `max_exact_points`: hyperparameters fitted by the exact marginal likelihood on a
//!   random subset of `inducing_points` rows (subset of data); that subset then serves as
//!   the inducing inputs of the VFE posterior over all N points ([`super::sparse`]).
//!
//! Normalisation: inputs and targets are shifted to zero mean and scaled to unit standard
//! deviation with the training statistics (a constant column is only shifted, scale 1).
//! Outputs are fitted in parallel (rayon), each with sequential faer calls.

use faer::{Mat, MatRef};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::exact::{ExactGp, Prediction};
use super::fit::{fit_hyperparameters, FitOptions, FitReport};
use super::kernel::SeArd;
use super::sparse::{random_subset, select_rows, SparseGp};
use super::GpError;

/// How a [`GpModel`] is fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSettings {
    /// Largest N fitted exactly; above it, the sparse approximation.
    pub max_exact_points: usize,
    /// Inducing inputs (and hyperparameter subset size) of the sparse approximation.
    pub inducing_points: usize,
    pub fit: FitOptions,
}

impl Default for ModelSettings {
    fn default() -> Self {
        ModelSettings {
            max_exact_points: 2000,
            inducing_points: 500,
            fit: FitOptions::default(),
        }
    }
}

/// Which approximation a model or output uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    Exact,
    Sparse,
}

/// Shift and scale of each column: normalised = (raw - mean) / std.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl Normalisation {
    /// Column statistics of `x`; a (near-)constant column gets scale 1.
    pub fn of_columns(x: MatRef<'_, f64>) -> Normalisation {
        let n = x.nrows().max(1) as f64;
        let mut mean = vec![0.0; x.ncols()];
        let mut std = vec![1.0; x.ncols()];
        for j in 0..x.ncols() {
            let m = (0..x.nrows()).map(|i| x[(i, j)]).sum::<f64>() / n;
            let v = (0..x.nrows()).map(|i| (x[(i, j)] - m).powi(2)).sum::<f64>() / n;
            mean[j] = m;
            let s = v.sqrt();
            std[j] = if s > 1e-12 * (1.0 + m.abs()) { s } else { 1.0 };
        }
        Normalisation { mean, std }
    }

    pub fn apply(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        Mat::from_fn(x.nrows(), x.ncols(), |i, j| {
            (x[(i, j)] - self.mean[j]) / self.std[j]
        })
    }
}

/// One output's fitted GP.
#[derive(Debug, Clone)]
pub enum OutputGp {
    Exact(ExactGp),
    Sparse(SparseGp),
}

impl OutputGp {
    pub fn hyper(&self) -> &SeArd {
        match self {
            OutputGp::Exact(g) => &g.hyper,
            OutputGp::Sparse(g) => &g.hyper,
        }
    }

    pub fn kind(&self) -> ModelKind {
        match self {
            OutputGp::Exact(_) => ModelKind::Exact,
            OutputGp::Sparse(_) => ModelKind::Sparse,
        }
    }

    pub fn jitter(&self) -> f64 {
        match self {
            OutputGp::Exact(g) => g.jitter,
            OutputGp::Sparse(g) => g.jitter,
        }
    }

    fn predict(&self, xs: MatRef<'_, f64>) -> Prediction {
        match self {
            OutputGp::Exact(g) => g.predict(xs),
            OutputGp::Sparse(g) => g.predict(xs),
        }
    }

    fn predict_mean(&self, xs: MatRef<'_, f64>) -> Vec<f64> {
        match self {
            OutputGp::Exact(g) => g.predict_mean(xs),
            OutputGp::Sparse(g) => g.predict_mean(xs),
        }
    }
}

/// Independent GPs for the p outputs of one input space.
#[derive(Debug, Clone)]
pub struct GpModel {
    pub input: Normalisation,
    pub target: Normalisation,
    pub outputs: Vec<OutputGp>,
}

/// Checks shapes and finiteness of a raw training set.
fn check_raw(
    x: MatRef<'_, f64>,
    y: MatRef<'_, f64>,
    extra_noise: Option<MatRef<'_, f64>>,
) -> Result<(), GpError> {
    if x.nrows() == 0 {
        return Err(GpError::Empty);
    }
    let shape_err = |what: &str, expected: usize, got: usize| GpError::Dimension {
        what: what.into(),
        expected,
        got,
    };
    if y.nrows() != x.nrows() {
        return Err(shape_err("target rows", x.nrows(), y.nrows()));
    }
    if let Some(v) = extra_noise {
        if v.nrows() != y.nrows() || v.ncols() != y.ncols() {
            return Err(shape_err("per-point noise", y.nrows(), v.nrows()));
        }
    }
    for (what, m) in [
        ("inputs", Some(x)),
        ("targets", Some(y)),
        ("per-point noise", extra_noise),
    ] {
        if let Some(m) = m {
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    if !m[(i, j)].is_finite() {
                        return Err(GpError::NonFinite {
                            what: what.into(),
                            row: i,
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

impl GpModel {
    /// Fits one GP per column of `y` (raw units) on inputs `x` (raw units), with optional
    /// per-point noise variances (raw units of each output). Returns a report per output.
    pub fn fit(
        x: MatRef<'_, f64>,
        y: MatRef<'_, f64>,
        extra_noise: Option<MatRef<'_, f64>>,
        settings: &ModelSettings,
        rng: &mut crate::seeding::Rng,
    ) -> Result<(GpModel, Vec<FitReport>), GpError> {
        check_raw(x, y, extra_noise)?;
        let input = Normalisation::of_columns(x);
        let target = Normalisation::of_columns(y);
        let xn = input.apply(x);
        let yn = target.apply(y);
        let n = x.nrows();
        let sparse = n > settings.max_exact_points;
        let subset = if sparse {
            random_subset(n, settings.inducing_points.max(1), rng)
        } else {
            Vec::new()
        };
        let x_sub = select_rows(xn.as_ref(), &subset);
        let fitted: Vec<Result<(OutputGp, FitReport), GpError>> = (0..y.ncols())
            .into_par_iter()
            .map(|k| {
                let yk: Vec<f64> = (0..n).map(|i| yn[(i, k)]).collect();
                let vk: Option<Vec<f64>> = extra_noise.map(|v| {
                    (0..n)
                        .map(|i| v[(i, k)] / (target.std[k] * target.std[k]))
                        .collect()
                });
                if !sparse {
                    let (gp, report) =
                        fit_hyperparameters(xn.as_ref(), &yk, vk.as_deref(), &settings.fit)?;
                    return Ok((OutputGp::Exact(gp), report));
                }
                let y_sub: Vec<f64> = subset.iter().map(|&i| yk[i]).collect();
                let v_sub: Option<Vec<f64>> =
                    vk.as_ref().map(|v| subset.iter().map(|&i| v[i]).collect());
                let (sub_gp, report) =
                    fit_hyperparameters(x_sub.as_ref(), &y_sub, v_sub.as_deref(), &settings.fit)?;
                let gp = SparseGp::fit(
                    xn.as_ref(),
                    &yk,
                    vk.as_deref(),
                    sub_gp.hyper,
                    x_sub.as_ref(),
                )?;
                Ok((OutputGp::Sparse(gp), report))
            })
            .collect();
        let mut outputs = Vec::new();
        let mut reports = Vec::new();
        for r in fitted {
            let (gp, report) = r?;
            outputs.push(gp);
            reports.push(report);
        }
        Ok((
            GpModel {
                input,
                target,
                outputs,
            },
            reports,
        ))
    }

    /// Refits every output as an exact GP on new data (raw units), keeping the
    /// normalisation and the hyperparameters (the online update of Algorithm 1).
    pub fn refit_exact(
        &self,
        x: MatRef<'_, f64>,
        y: MatRef<'_, f64>,
        extra_noise: Option<MatRef<'_, f64>>,
    ) -> Result<GpModel, GpError> {
        check_raw(x, y, extra_noise)?;
        if x.ncols() != self.input_dim() || y.ncols() != self.output_dim() {
            return Err(GpError::Dimension {
                what: "refit data columns".into(),
                expected: self.input_dim() + self.output_dim(),
                got: x.ncols() + y.ncols(),
            });
        }
        let xn = self.input.apply(x);
        let yn = self.target.apply(y);
        let n = x.nrows();
        let outputs: Result<Vec<OutputGp>, GpError> = (0..y.ncols())
            .into_par_iter()
            .map(|k| {
                let yk: Vec<f64> = (0..n).map(|i| yn[(i, k)]).collect();
                let s2 = self.target.std[k] * self.target.std[k];
                let vk: Option<Vec<f64>> =
                    extra_noise.map(|v| (0..n).map(|i| v[(i, k)] / s2).collect());
                let hyper = self.outputs[k].hyper().clone();
                Ok(OutputGp::Exact(ExactGp::fit(
                    xn.as_ref(),
                    &yk,
                    vk.as_deref(),
                    hyper,
                )?))
            })
            .collect();
        Ok(GpModel {
            input: self.input.clone(),
            target: self.target.clone(),
            outputs: outputs?,
        })
    }

    /// Refits every output as an exact GP on new data (raw units) with its hyperparameters
    /// fitted again, starting from the current ones and keeping the normalisation: when the
    /// data grew by a little, the optimum is near and the search short.
    pub fn refit_hyperparameters(
        &self,
        x: MatRef<'_, f64>,
        y: MatRef<'_, f64>,
        extra_noise: Option<MatRef<'_, f64>>,
        options: &FitOptions,
    ) -> Result<(GpModel, Vec<FitReport>), GpError> {
        check_raw(x, y, extra_noise)?;
        if x.ncols() != self.input_dim() || y.ncols() != self.output_dim() {
            return Err(GpError::Dimension {
                what: "refit data columns".into(),
                expected: self.input_dim() + self.output_dim(),
                got: x.ncols() + y.ncols(),
            });
        }
        let xn = self.input.apply(x);
        let yn = self.target.apply(y);
        let n = x.nrows();
        let fitted: Result<Vec<(OutputGp, FitReport)>, GpError> = (0..y.ncols())
            .into_par_iter()
            .map(|k| {
                let yk: Vec<f64> = (0..n).map(|i| yn[(i, k)]).collect();
                let s2 = self.target.std[k] * self.target.std[k];
                let vk: Option<Vec<f64>> =
                    extra_noise.map(|v| (0..n).map(|i| v[(i, k)] / s2).collect());
                let options = FitOptions {
                    init: Some(self.outputs[k].hyper().clone()),
                    generic_start: false,
                    ..options.clone()
                };
                let (gp, report) = fit_hyperparameters(xn.as_ref(), &yk, vk.as_deref(), &options)?;
                Ok((OutputGp::Exact(gp), report))
            })
            .collect();
        let (outputs, reports) = fitted?.into_iter().unzip();
        Ok((
            GpModel {
                input: self.input.clone(),
                target: self.target.clone(),
                outputs,
            },
            reports,
        ))
    }

    /// Exact GPs with stored normalisation and hyperparameters factored on data (raw
    /// units): the model [`GpModel::refit_exact`] or [`GpModel::fit`] made on these data
    /// with them, bit for bit (what a checkpoint restores).
    pub fn exact_from_stored(
        stored: &StoredModel,
        x: MatRef<'_, f64>,
        y: MatRef<'_, f64>,
        extra_noise: MatRef<'_, f64>,
    ) -> Result<GpModel, GpError> {
        let d = x.ncols();
        if stored.input.mean.len() != d
            || stored.input.std.len() != d
            || stored.target.mean.len() != y.ncols()
            || stored.target.std.len() != y.ncols()
            || stored.outputs.len() != y.ncols()
            || stored.outputs.iter().any(|o| o.hyper.dim() != d)
        {
            return Err(GpError::Dimension {
                what: "stored model against its data".into(),
                expected: d,
                got: stored.input.mean.len(),
            });
        }
        check_raw(x, y, Some(extra_noise))?;
        let xn = stored.input.apply(x);
        let yn = stored.target.apply(y);
        let n = x.nrows();
        let outputs: Result<Vec<OutputGp>, GpError> = (0..y.ncols())
            .into_par_iter()
            .map(|k| {
                let yk: Vec<f64> = (0..n).map(|i| yn[(i, k)]).collect();
                let s2 = stored.target.std[k] * stored.target.std[k];
                let vk: Vec<f64> = (0..n).map(|i| extra_noise[(i, k)] / s2).collect();
                Ok(OutputGp::Exact(ExactGp::fit(
                    xn.as_ref(),
                    &yk,
                    Some(&vk),
                    stored.outputs[k].hyper.clone(),
                )?))
            })
            .collect();
        Ok(GpModel {
            input: stored.input.clone(),
            target: stored.target.clone(),
            outputs: outputs?,
        })
    }

    pub fn input_dim(&self) -> usize {
        self.input.mean.len()
    }

    pub fn output_dim(&self) -> usize {
        self.outputs.len()
    }

    /// Predictive mean and latent variance (raw units) of the listed outputs at the rows of
    /// `xs` (raw units). Add [`GpModel::noise_var`] for the variance of an observation.
    pub fn predict(&self, xs: MatRef<'_, f64>, outputs: &[usize]) -> Vec<Prediction> {
        let xn = self.input.apply(xs);
        outputs
            .iter()
            .map(|&k| {
                let mut p = self.outputs[k].predict(xn.as_ref());
                let (m, s) = (self.target.mean[k], self.target.std[k]);
                for v in p.mean.iter_mut() {
                    *v = *v * s + m;
                }
                for v in p.var.iter_mut() {
                    *v *= s * s;
                }
                p
            })
            .collect()
    }

    /// Predictive means alone (raw units) of the listed outputs at the rows of `xs` (raw
    /// units): [`GpModel::predict`]'s means, without the variances' solves.
    pub fn predict_mean(&self, xs: MatRef<'_, f64>, outputs: &[usize]) -> Vec<Vec<f64>> {
        let xn = self.input.apply(xs);
        outputs
            .iter()
            .map(|&k| {
                let (m, s) = (self.target.mean[k], self.target.std[k]);
                self.outputs[k]
                    .predict_mean(xn.as_ref())
                    .into_iter()
                    .map(|v| v * s + m)
                    .collect()
            })
            .collect()
    }

    /// All outputs.
    pub fn predict_all(&self, xs: MatRef<'_, f64>) -> Vec<Prediction> {
        let all: Vec<usize> = (0..self.output_dim()).collect();
        self.predict(xs, &all)
    }

    /// Homoscedastic noise variance of output `k` (raw units).
    pub fn noise_var(&self, k: usize) -> f64 {
        self.outputs[k].hyper().noise_var() * self.target.std[k] * self.target.std[k]
    }

    /// Length scales of output `k` in raw input units.
    pub fn raw_lengthscales(&self, k: usize) -> Vec<f64> {
        self.outputs[k]
            .hyper()
            .lengthscales()
            .iter()
            .zip(&self.input.std)
            .map(|(l, s)| l * s)
            .collect()
    }
}

/// Metadata of one stored output GP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredOutput {
    pub kind: ModelKind,
    pub hyper: SeArd,
    pub jitter: f64,
}

/// The JSON half of a stored [`GpModel`]; the arrays go beside it (see
/// [`GpModel::to_arrays`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredModel {
    pub input: Normalisation,
    pub target: Normalisation,
    pub outputs: Vec<StoredOutput>,
}

/// A named array: name, shape, row-major values.
pub type NamedArray = (String, Vec<usize>, Vec<f64>);

/// Looks a stored array up by name: its shape and row-major values.
pub type ArrayLookup<'a> = dyn Fn(&str) -> Option<(Vec<usize>, Vec<f64>)> + 'a;

impl GpModel {
    /// Metadata for storage.
    pub fn stored(&self) -> StoredModel {
        StoredModel {
            input: self.input.clone(),
            target: self.target.clone(),
            outputs: self
                .outputs
                .iter()
                .map(|o| StoredOutput {
                    kind: o.kind(),
                    hyper: o.hyper().clone(),
                    jitter: o.jitter(),
                })
                .collect(),
        }
    }

    /// The arrays needed to predict, named `{prefix}out{k}.{part}` (normalised units):
    /// exact outputs store `x`, `y`, `noise` (per-point noise, may be empty) and are
    /// refactored on load; sparse outputs store `inducing`, `l_m`, `l_b`, `w`.
    pub fn to_arrays(&self, prefix: &str) -> Vec<NamedArray> {
        let mut out = Vec::new();
        for (k, o) in self.outputs.iter().enumerate() {
            let name = |part: &str| format!("{prefix}out{k}.{part}");
            match o {
                OutputGp::Exact(g) => {
                    let (n, d) = (g.x.nrows(), g.x.ncols());
                    out.push((name("x"), vec![n, d], to_row_major(g.x.as_ref())));
                    out.push((name("y"), vec![n], g.y.clone()));
                    out.push((
                        name("noise"),
                        vec![g.extra_noise.len()],
                        g.extra_noise.clone(),
                    ));
                }
                OutputGp::Sparse(g) => {
                    let (m, d) = (g.inducing.nrows(), g.inducing.ncols());
                    out.push((
                        name("inducing"),
                        vec![m, d],
                        to_row_major(g.inducing.as_ref()),
                    ));
                    out.push((name("l_m"), vec![m, m], to_row_major(g.l_m.as_ref())));
                    out.push((name("l_b"), vec![m, m], to_row_major(g.l_b.as_ref())));
                    out.push((name("w"), vec![m], g.w.clone()));
                }
            }
        }
        out
    }

    /// Rebuilds a model from its metadata and arrays (`get` looks an array up by name and
    /// returns its shape and values).
    pub fn from_stored(
        stored: &StoredModel,
        prefix: &str,
        get: &ArrayLookup<'_>,
    ) -> Result<GpModel, GpError> {
        let d = stored.input.mean.len();
        if stored.input.std.len() != d
            || stored.target.mean.len() != stored.outputs.len()
            || stored.target.std.len() != stored.outputs.len()
        {
            return Err(GpError::Dimension {
                what: "stored normalisation".into(),
                expected: d,
                got: stored.input.std.len(),
            });
        }
        let mut outputs = Vec::new();
        for (k, o) in stored.outputs.iter().enumerate() {
            let fetch = |part: &str, dims: usize| -> Result<(Vec<usize>, Vec<f64>), GpError> {
                let name = format!("{prefix}out{k}.{part}");
                let (shape, values) = get(&name).ok_or_else(|| GpError::Dimension {
                    what: format!("missing array {name}"),
                    expected: 1,
                    got: 0,
                })?;
                if shape.len() != dims || shape.iter().product::<usize>() != values.len() {
                    return Err(GpError::Dimension {
                        what: format!("array {name} shape"),
                        expected: dims,
                        got: shape.len(),
                    });
                }
                super::check_finite(&name, &values, 1)?;
                Ok((shape, values))
            };
            let gp = match o.kind {
                ModelKind::Exact => {
                    let (xs, xv) = fetch("x", 2)?;
                    let (_, y) = fetch("y", 1)?;
                    let (_, noise) = fetch("noise", 1)?;
                    let x = from_row_major(xs[0], xs[1], &xv);
                    let noise = if noise.is_empty() {
                        None
                    } else {
                        Some(noise.as_slice())
                    };
                    OutputGp::Exact(ExactGp::fit(x.as_ref(), &y, noise, o.hyper.clone())?)
                }
                ModelKind::Sparse => {
                    let (us, uv) = fetch("inducing", 2)?;
                    let (ms, mv) = fetch("l_m", 2)?;
                    let (bs, bv) = fetch("l_b", 2)?;
                    let (_, w) = fetch("w", 1)?;
                    OutputGp::Sparse(SparseGp::from_parts(
                        o.hyper.clone(),
                        from_row_major(us[0], us[1], &uv),
                        from_row_major(ms[0], ms[1], &mv),
                        from_row_major(bs[0], bs[1], &bv),
                        w,
                    )?)
                }
            };
            if gp.hyper().dim() != d {
                return Err(GpError::Dimension {
                    what: "stored length scales".into(),
                    expected: d,
                    got: gp.hyper().dim(),
                });
            }
            outputs.push(gp);
        }
        Ok(GpModel {
            input: stored.input.clone(),
            target: stored.target.clone(),
            outputs,
        })
    }
}

/// Row-major copy of a matrix (the layout of stored arrays).
pub fn to_row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(m[(i, j)]);
        }
    }
    v
}

/// A matrix from row-major values.
pub fn from_row_major(rows: usize, cols: usize, v: &[f64]) -> Mat<f64> {
    Mat::from_fn(rows, cols, |i, j| v[i * cols + j])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::rng_for;
    use rand::RngExt;

    #[test]
    fn normalised_model_predicts_raw_units_and_switches_to_sparse() {
        let mut rng = rng_for(3, &[4]);
        let n = 400;
        // Raw units far from unit scale: inputs ~ 1e-2, targets ~ 1e3 + 10 sin.
        let x = Mat::from_fn(n, 2, |_, _| rng.random_range(-0.02..0.02_f64));
        let f = |a: f64, b: f64| 1000.0 + 10.0 * (100.0 * a).sin() + 500.0 * b;
        let y = Mat::from_fn(n, 2, |i, k| {
            if k == 0 {
                f(x[(i, 0)], x[(i, 1)])
            } else {
                -3.0
            }
        });
        let test = Mat::from_fn(50, 2, |_, _| rng.random_range(-0.015..0.015_f64));
        for max_exact in [1000, 100] {
            let settings = ModelSettings {
                max_exact_points: max_exact,
                inducing_points: 150,
                ..Default::default()
            };
            let (model, _) =
                GpModel::fit(x.as_ref(), y.as_ref(), None, &settings, &mut rng).unwrap();
            let kind = model.outputs[0].kind();
            assert_eq!(kind == ModelKind::Sparse, max_exact == 100);
            let p = model.predict_all(test.as_ref());
            // The means alone are the full prediction's, bit for bit.
            let means: Vec<Vec<f64>> = p.iter().map(|q| q.mean.clone()).collect();
            assert_eq!(
                model.predict_mean(test.as_ref(), &[0, 1]),
                means,
                "{kind:?}"
            );
            for i in 0..50 {
                let want = f(test[(i, 0)], test[(i, 1)]);
                assert!(
                    (p[0].mean[i] - want).abs() < 0.5,
                    "{kind:?}: {} vs {want}",
                    p[0].mean[i]
                );
                // The constant output is predicted exactly.
                assert!((p[1].mean[i] + 3.0).abs() < 1e-9);
                assert!(p[1].var[i].is_finite());
            }
        }
    }
}
