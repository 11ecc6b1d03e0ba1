//! Layer 2's action half of the kernel on the search's level grid, and the cross-covariance
//! of a batch of grid candidates kept in factored form.
//!
//! The action half exp(-½ (ζ_dk - z_id)²) for every level k of every action dimension d and
//! every training row i does not depend on the state, so one table per layer-2 output
//! serves every decision until layer 2 changes; a grid candidate's column of K*ᵀ is then the
//! state half times one table column per dimension (the product of the factors equals the
//! exponential of the sum to rounding).
//!
//! A batch of the search mostly differs from one base level vector in at most one dimension
//! (the single-joint moves, a coordinate sweep). The product over every dimension but d,
//! `all_but[d]`, is formed once per dimension (prefix times suffix), and such a candidate's
//! column is `all_but[d]` times one table column. The columns are not formed unless asked
//! for: the means K*ᵀα are, per dimension, one product of that dimension's table block with
//! `all_but[d]`·α; the screening needs only the subset's rows; only the candidates that need
//! the exact solve get their whole columns.

use faer::{Mat, MatRef};

use super::model::{HierarchicalGp, COP_DIMS};
use crate::gp::OutputGp;

/// The action halves of layer 2's kernel on the level grid (module doc).
#[derive(Debug, Clone)]
pub struct LevelTables {
    levels: usize,
    range_rad: f64,
    /// Per output: n × (action dim · levels), column `d · levels + k`.
    tables: Vec<Mat<f64>>,
}

impl LevelTables {
    /// The tables of `model`'s layer 2 for `levels` levels in [-range, range] (`None` if a
    /// layer-2 output is not exact).
    pub fn new(model: &HierarchicalGp, levels: usize, range_rad: f64) -> Option<LevelTables> {
        let (sd, ad) = (model.state_dim, model.action_dim);
        let norm = &model.layer2.input;
        let tables = (0..COP_DIMS.len())
            .map(|c| {
                let OutputGp::Exact(gp) = model.layer2.outputs.get(c)? else {
                    return None;
                };
                let z = gp.scaled_inputs();
                let mut out = Mat::<f64>::zeros(z.nrows(), ad * levels);
                for d in 0..ad {
                    let inv = (-gp.hyper.log_lengthscales[sd + d]).exp();
                    for k in 0..levels {
                        let v = super::search::level_value(k, levels, range_rad);
                        let zeta = (v - norm.mean[sd + d]) / norm.std[sd + d] * inv;
                        let col = out.col_as_slice_mut(d * levels + k);
                        for (t, &zi) in col.iter_mut().zip(z.col_as_slice(sd + d)) {
                            *t = crate::gp::kernel::exp_nonpositive(
                                -0.5 * (zi - zeta) * (zi - zeta),
                            );
                        }
                    }
                }
                Some(out)
            })
            .collect::<Option<Vec<_>>>()?;
        Some(LevelTables {
            levels,
            range_rad,
            tables,
        })
    }

    /// The table entry (`d · levels + k`) of every entry of `actions` (row-major), if all
    /// lie on the grid.
    pub(crate) fn indices(&self, actions: MatRef<'_, f64>) -> Option<Vec<usize>> {
        let mut out = Vec::with_capacity(actions.nrows() * actions.ncols());
        for i in 0..actions.nrows() {
            for j in 0..actions.ncols() {
                let v = actions[(i, j)];
                let k = super::search::nearest_level(v, self.levels, self.range_rad);
                if super::search::level_value(k, self.levels, self.range_rad) != v {
                    return None;
                }
                out.push(j * self.levels + k);
            }
        }
        Some(out)
    }

    /// K*ᵀ of output `c`, factored (module doc), for the candidates whose table entries are
    /// `idx` (row-major, `ad` per candidate), with state half `state_factor`.
    pub(crate) fn factored<'t>(
        &'t self,
        c: usize,
        state_factor: &'t [f64],
        idx: &[usize],
        ad: usize,
    ) -> FactoredCross<'t> {
        let table = &self.tables[c];
        let n = state_factor.len();
        let m = idx.len() / ad;
        // The base: per dimension, the entry most candidates use (the lowest on a tie).
        let base: Vec<usize> = (0..ad)
            .map(|d| {
                let mut counts = vec![0usize; self.levels];
                for j in 0..m {
                    counts[idx[j * ad + d] - d * self.levels] += 1;
                }
                let k = (0..self.levels).max_by_key(|&k| (counts[k], usize::MAX - k));
                d * self.levels + k.unwrap_or(0)
            })
            .collect();
        let columns: Vec<Column> = (0..m)
            .map(|j| {
                let entries = &idx[j * ad..(j + 1) * ad];
                let moved: Vec<usize> = (0..ad).filter(|&d| entries[d] != base[d]).collect();
                match moved.as_slice() {
                    [d] => Column::Moved {
                        dim: *d,
                        entry: entries[*d],
                    },
                    _ => Column::Product(entries.to_vec()),
                }
            })
            .collect();
        let mut needed = vec![false; ad];
        for col in &columns {
            if let Column::Moved { dim, .. } = col {
                needed[*dim] = true;
            }
        }
        let mut all_but: Vec<Option<Vec<f64>>> = vec![None; ad];
        if needed.iter().any(|&b| b) {
            // suffix[d] = Π_{e>d} T[base_e]; prefix = state half × Π_{e<d} T[base_e].
            let mut suffix = vec![vec![1.0; n]; ad];
            for d in (0..ad.saturating_sub(1)).rev() {
                let (head, tail) = suffix.split_at_mut(d + 1);
                let f = table.col_as_slice(base[d + 1]);
                for ((s, t), f) in head[d].iter_mut().zip(&tail[0]).zip(f) {
                    *s = t * f;
                }
            }
            let mut prefix = state_factor.to_vec();
            for d in 0..ad {
                if needed[d] {
                    all_but[d] = Some(prefix.iter().zip(&suffix[d]).map(|(p, s)| p * s).collect());
                }
                for (p, f) in prefix.iter_mut().zip(table.col_as_slice(base[d])) {
                    *p *= f;
                }
            }
        }
        FactoredCross {
            table,
            state_factor,
            all_but,
            columns,
        }
    }
}

/// One candidate's column of K*ᵀ.
enum Column {
    /// The base moved in dimension `dim` alone, to table entry `entry`.
    Moved { dim: usize, entry: usize },
    /// Any other: the state half times these table entries, one per dimension.
    Product(Vec<usize>),
}

/// K*ᵀ (n×m) of one output for a batch on the level grid, not formed (module doc).
pub(crate) struct FactoredCross<'t> {
    table: &'t Mat<f64>,
    state_factor: &'t [f64],
    all_but: Vec<Option<Vec<f64>>>,
    columns: Vec<Column>,
}

impl FactoredCross<'_> {
    pub(crate) fn ncols(&self) -> usize {
        self.columns.len()
    }

    /// Column `j` into `out` (n).
    fn column_into(&self, j: usize, out: &mut [f64]) {
        match &self.columns[j] {
            Column::Moved { dim, entry } => {
                let rest = self.all_but[*dim]
                    .as_deref()
                    .expect("formed for a moved dimension");
                let f = self.table.col_as_slice(*entry);
                for ((v, r), f) in out.iter_mut().zip(rest).zip(f) {
                    *v = r * f;
                }
            }
            Column::Product(entries) => {
                out.copy_from_slice(self.state_factor);
                for &e in entries {
                    for (v, f) in out.iter_mut().zip(self.table.col_as_slice(e)) {
                        *v *= f;
                    }
                }
            }
        }
    }

    /// The columns `which` of K*ᵀ, formed (n × which.len()).
    pub(crate) fn dense(&self, which: &[usize]) -> Mat<f64> {
        let mut k = Mat::<f64>::zeros(self.state_factor.len(), which.len());
        for (r, &j) in which.iter().enumerate() {
            self.column_into(j, k.col_as_slice_mut(r));
        }
        k
    }

    /// The rows `rows` of K*ᵀ (rows.len() × m).
    pub(crate) fn rows(&self, rows: &[usize]) -> Mat<f64> {
        let gather = |col: &[f64]| -> Vec<f64> { rows.iter().map(|&i| col[i]).collect() };
        let all_but: Vec<Option<Vec<f64>>> = self
            .all_but
            .iter()
            .map(|a| a.as_deref().map(gather))
            .collect();
        let mut out = Mat::<f64>::zeros(rows.len(), self.columns.len());
        for (j, column) in self.columns.iter().enumerate() {
            let col = out.col_as_slice_mut(j);
            match column {
                Column::Moved { dim, entry } => {
                    let rest = all_but[*dim]
                        .as_deref()
                        .expect("formed for a moved dimension");
                    let f = self.table.col_as_slice(*entry);
                    for ((v, r), &i) in col.iter_mut().zip(rest).zip(rows) {
                        *v = r * f[i];
                    }
                }
                Column::Product(entries) => {
                    for (v, &i) in col.iter_mut().zip(rows) {
                        *v = self.state_factor[i];
                    }
                    for &e in entries {
                        let f = self.table.col_as_slice(e);
                        for (v, &i) in col.iter_mut().zip(rows) {
                            *v *= f[i];
                        }
                    }
                }
            }
        }
        out
    }

    /// K*ᵀα per candidate (α in the GP's normalised target units): a moved candidate's
    /// is the dot product of its table column with all_but[d]·α, formed once per dimension.
    pub(crate) fn means(&self, alpha: &[f64]) -> Vec<f64> {
        let weighted: Vec<Option<Vec<f64>>> = self
            .all_but
            .iter()
            .map(|rest| {
                rest.as_deref()
                    .map(|r| r.iter().zip(alpha).map(|(r, a)| r * a).collect())
            })
            .collect();
        let mut col = vec![0.0; alpha.len()];
        (0..self.columns.len())
            .map(|j| match &self.columns[j] {
                Column::Moved { dim, entry } => dot(
                    weighted[*dim]
                        .as_deref()
                        .expect("formed for a moved dimension"),
                    self.table.col_as_slice(*entry),
                ),
                Column::Product(_) => {
                    self.column_into(j, &mut col);
                    dot(&col, alpha)
                }
            })
            .collect()
    }
}

/// Σ a_i b_i with eight partial sums (vectorisable; the order is fixed, so the result is
/// deterministic).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = a8
        .remainder()
        .iter()
        .zip(b8.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a8.zip(b8) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}
