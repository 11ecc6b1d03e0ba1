//! The initial control inputs: per representative state, the Gaussian N(μ_A, σ_A) over the
//! best actions and their expected cost. Written by `fit-hgp` as CSV
//! (`hgp/action_table.csv`), read by `pretrain`.
//!
//! CSV columns: `s0..s11` (state), `mu0..mu9` (μ_A, rad), `sigma0..sigma9` (σ_A, rad),
//! `expected_cost`, `support_foot` (0 left, 1 right: the foot whose desired CoP the cost
//! aimed at), and, in tables whose rows know it, `platform_pitch_rad` (the platform's
//! pitch at the row's state, rad: what `pretrain` fits the `platform-tilt` input on).

use std::path::Path;

use crate::task::Foot;

#[derive(Debug, thiserror::Error)]
pub enum ActionTableError {
    #[error("cannot read action table {path}: {message}")]
    Read { path: String, message: String },
    #[error("action table {path} row {row}: {message}")]
    Row {
        path: String,
        row: usize,
        message: String,
    },
    #[error(transparent)]
    Write(#[from] crate::artifact::ArtifactError),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ActionTable {
    pub state_dim: usize,
    pub action_dim: usize,
    /// One row per representative state.
    pub rows: Vec<ActionTableRow>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ActionTableRow {
    pub state: Vec<f64>,
    pub mean_rad: Vec<f64>,
    pub std_rad: Vec<f64>,
    pub expected_cost: f64,
    /// The support foot of the predicted step (its desired CoP is the cost's target).
    pub support_foot: Foot,
    /// The platform's pitch at the row's state (rad); `None` where the table does not
    /// know it (the one-step planner's rows are k-means centres of states).
    pub platform_pitch_rad: Option<f64>,
}

fn foot_code(foot: Foot) -> f64 {
    match foot {
        Foot::Left => 0.0,
        Foot::Right => 1.0,
    }
}

impl ActionTable {
    /// Whether every row records its platform pitch (the CSV then has the column).
    pub fn has_platform_pitch(&self) -> bool {
        !self.rows.is_empty() && self.rows.iter().all(|r| r.platform_pitch_rad.is_some())
    }

    fn header(&self) -> String {
        self.header_with(self.has_platform_pitch())
    }

    fn header_with(&self, platform_pitch: bool) -> String {
        let mut cols: Vec<String> = (0..self.state_dim).map(|i| format!("s{i}")).collect();
        cols.extend((0..self.action_dim).map(|i| format!("mu{i}")));
        cols.extend((0..self.action_dim).map(|i| format!("sigma{i}")));
        cols.push("expected_cost".into());
        cols.push("support_foot".into());
        if platform_pitch {
            cols.push("platform_pitch_rad".into());
        }
        cols.join(",")
    }

    /// Writes the table atomically as CSV.
    pub fn write_csv(&self, path: &Path) -> Result<(), ActionTableError> {
        use std::io::Write;
        let pitch = self.has_platform_pitch();
        crate::artifact::write_atomic(path, |w| {
            writeln!(w, "{}", self.header())?;
            for row in &self.rows {
                let fields: Vec<String> = row
                    .state
                    .iter()
                    .chain(&row.mean_rad)
                    .chain(&row.std_rad)
                    .chain([row.expected_cost, foot_code(row.support_foot)].iter())
                    .chain(row.platform_pitch_rad.iter().filter(|_| pitch))
                    .map(|v| format!("{v:e}"))
                    .collect();
                writeln!(w, "{}", fields.join(","))?;
            }
            Ok(())
        })?;
        Ok(())
    }

    /// Reads a table, checking its header against the expected dimensions.
    pub fn read_csv(
        path: &Path,
        state_dim: usize,
        action_dim: usize,
    ) -> Result<ActionTable, ActionTableError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ActionTableError::Read {
            path: name.clone(),
            message: e.to_string(),
        })?;
        let mut table = ActionTable {
            state_dim,
            action_dim,
            rows: Vec::new(),
        };
        let mut lines = text.lines();
        let header = lines.next().unwrap_or("");
        let pitch = if header == table.header_with(false) {
            false
        } else if header == table.header_with(true) {
            true
        } else {
            return Err(ActionTableError::Read {
                path: name,
                message: format!(
                    "header does not match a {state_dim}-d state and {action_dim}-d action table"
                ),
            });
        };
        let base = state_dim + 2 * action_dim + 2;
        let width = base + usize::from(pitch);
        for (i, line) in lines.enumerate() {
            let row_err = |message: String| ActionTableError::Row {
                path: name.clone(),
                row: i + 1,
                message,
            };
            let values: Vec<f64> = line
                .split(',')
                .map(|f| f.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| row_err(e.to_string()))?;
            if values.len() != width {
                return Err(row_err(format!(
                    "{} fields, expected {width}",
                    values.len()
                )));
            }
            if values.iter().any(|v| !v.is_finite()) {
                return Err(row_err("non-finite value".into()));
            }
            table.rows.push(ActionTableRow {
                state: values[..state_dim].to_vec(),
                mean_rad: values[state_dim..state_dim + action_dim].to_vec(),
                std_rad: values[state_dim + action_dim..base - 2].to_vec(),
                expected_cost: values[base - 2],
                support_foot: match values[base - 1] {
                    0.0 => Foot::Left,
                    1.0 => Foot::Right,
                    other => return Err(row_err(format!("support_foot {other} is not 0 or 1"))),
                },
                platform_pitch_rad: pitch.then(|| values[base]),
            });
        }
        if table.rows.is_empty() {
            return Err(ActionTableError::Read {
                path: name,
                message: "no rows".into(),
            });
        }
        Ok(table)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_exactly_and_rejects_wrong_dimensions() {
        let table = ActionTable {
            state_dim: 2,
            action_dim: 1,
            rows: vec![
                ActionTableRow {
                    state: vec![0.1, -1.0 / 3.0],
                    mean_rad: vec![0.05],
                    std_rad: vec![0.01],
                    expected_cost: 0.3,
                    support_foot: Foot::Left,
                    platform_pitch_rad: None,
                },
                ActionTableRow {
                    state: vec![0.2, 1.0 / 7.0],
                    mean_rad: vec![-0.05],
                    std_rad: vec![0.02],
                    expected_cost: 0.1,
                    support_foot: Foot::Right,
                    platform_pitch_rad: None,
                },
            ],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        table.write_csv(&path).unwrap();
        assert_eq!(ActionTable::read_csv(&path, 2, 1).unwrap(), table);
        assert!(ActionTable::read_csv(&path, 3, 1).is_err());

        // With the platform pitch on every row, the column is written and read back.
        let mut pitched = table.clone();
        pitched.rows[0].platform_pitch_rad = Some(0.122);
        pitched.rows[1].platform_pitch_rad = Some(-1.0 / 3.0);
        pitched.write_csv(&path).unwrap();
        assert!(std::fs::read_to_string(&path)
            .unwrap()
            .starts_with("s0,s1,mu0,sigma0,expected_cost,support_foot,platform_pitch_rad\n"));
        assert_eq!(ActionTable::read_csv(&path, 2, 1).unwrap(), pitched);
    }
}
