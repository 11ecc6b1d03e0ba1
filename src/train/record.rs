//! The per-episode record of a trial and the CoP samples of an episode, with their CSV
//! files. Numbers are written with Rust's shortest round-trip formatting, so reading a CSV
//! back gives the same f64 bits.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::TrainError;
use crate::control::{EpisodeStats, StepObserver};
use crate::task::{Foot, StepInfo};

/// What one episode measured, apart from the wall clock (which differs between two runs
/// of the same config): shared by training and evaluation records.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeMeasures {
    /// Mean CoP error over the physical single-support steps (m): the headline; `None`
    /// without such a step.
    pub mean_ss_cop_error_m: Option<f64>,
    /// Mean CoP error over the gait clock's single-support steps (m); `None` without one.
    pub mean_clock_ss_cop_error_m: Option<f64>,
    /// Control steps the headline counts (physical single support).
    pub ss_steps: usize,
    /// Control steps in the gait clock's single support.
    pub clock_ss_steps: usize,
    /// Sum of rewards.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// 1 if the episode ended in a fall, else 0.
    pub falls: u32,
    pub distance_m: f64,
    pub velocity_m_s: f64,
    /// Control steps.
    pub steps: usize,
    /// Simulated duration (s).
    pub sim_time_s: f64,
}

impl EpisodeMeasures {
    pub fn new(stats: &EpisodeStats) -> Self {
        EpisodeMeasures {
            mean_ss_cop_error_m: stats.mean_ss_cop_error_m,
            mean_clock_ss_cop_error_m: stats.mean_clock_ss_cop_error_m,
            ss_steps: stats.ss_steps,
            clock_ss_steps: stats.clock_ss_steps,
            episode_return: stats.total_reward,
            falls: u32::from(stats.fell),
            distance_m: stats.distance_m,
            velocity_m_s: stats.velocity_m_s,
            steps: stats.steps,
            sim_time_s: stats.time_s,
        }
    }

    /// The columns from the errors to the velocity, then the steps and the simulated time:
    /// both files put their own columns (the wall time) between the two.
    fn row_parts(&self) -> ([f64; 8], [f64; 2]) {
        (
            [
                opt_row(self.mean_ss_cop_error_m),
                opt_row(self.mean_clock_ss_cop_error_m),
                self.ss_steps as f64,
                self.clock_ss_steps as f64,
                self.episode_return,
                f64::from(self.falls),
                self.distance_m,
                self.velocity_m_s,
            ],
            [self.steps as f64, self.sim_time_s],
        )
    }

    /// The inverse of [`Self::row_parts`].
    fn from_row_parts(head: &[f64], tail: &[f64]) -> Self {
        EpisodeMeasures {
            mean_ss_cop_error_m: row_opt(head[0]),
            mean_clock_ss_cop_error_m: row_opt(head[1]),
            ss_steps: head[2] as usize,
            clock_ss_steps: head[3] as usize,
            episode_return: head[4],
            falls: head[5] as u32,
            distance_m: head[6],
            velocity_m_s: head[7],
            steps: tail[0] as usize,
            sim_time_s: tail[1],
        }
    }

    /// [`Self::row_parts`] as CSV fields (an absent error is an empty field).
    fn csv_parts(&self) -> (String, String) {
        (
            format!(
                "{},{},{},{},{},{},{},{}",
                opt_csv(self.mean_ss_cop_error_m),
                opt_csv(self.mean_clock_ss_cop_error_m),
                self.ss_steps,
                self.clock_ss_steps,
                self.episode_return,
                self.falls,
                self.distance_m,
                self.velocity_m_s
            ),
            format!("{},{}", self.steps, self.sim_time_s),
        )
    }
}

/// `[prefix..., head..., middle..., tail...]` as one row of `N` columns.
fn join_row<const N: usize>(
    prefix: &[f64],
    head: &[f64],
    middle: &[f64],
    tail: &[f64],
) -> [f64; N] {
    let mut row = [0.0; N];
    let parts = prefix.iter().chain(head).chain(middle).chain(tail);
    for (slot, &v) in row.iter_mut().zip(parts) {
        *slot = v;
    }
    row
}

/// One training episode of one trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRecord {
    pub trial: usize,
    /// 0-based episode index within the trial.
    pub episode: usize,
    #[serde(flatten)]
    pub measured: EpisodeMeasures,
    /// Wall-clock time of the episode, learning included (s).
    pub wall_time_s: f64,
}

/// The CSV header of `episodes.csv`.
pub const EPISODES_HEADER: &str = "trial,episode,mean_ss_cop_error_m,mean_clock_ss_cop_error_m,\
ss_steps,clock_ss_steps,return,falls,distance_m,velocity_m_s,wall_time_s,steps,sim_time_s";

/// Number of f64 columns in [`EpisodeRecord::to_row`].
pub const RECORD_COLUMNS: usize = 13;

/// -1 for a missing error: checkpoints hold finite numbers only.
fn opt_row(v: Option<f64>) -> f64 {
    v.unwrap_or(-1.0)
}

fn row_opt(v: f64) -> Option<f64> {
    (v >= 0.0).then_some(v)
}

fn opt_csv(v: Option<f64>) -> String {
    v.map_or(String::new(), |e| e.to_string())
}

impl EpisodeRecord {
    pub fn new(trial: usize, episode: usize, stats: &EpisodeStats, wall_time_s: f64) -> Self {
        EpisodeRecord {
            trial,
            episode,
            measured: EpisodeMeasures::new(stats),
            wall_time_s,
        }
    }

    /// The record as f64s.
    pub fn to_row(&self) -> [f64; RECORD_COLUMNS] {
        let (head, tail) = self.measured.row_parts();
        let ids = [self.trial as f64, self.episode as f64];
        join_row(&ids, &head, &[self.wall_time_s], &tail)
    }

    pub fn from_row(row: &[f64]) -> EpisodeRecord {
        EpisodeRecord {
            trial: row[0] as usize,
            episode: row[1] as usize,
            measured: EpisodeMeasures::from_row_parts(&row[2..10], &row[11..13]),
            wall_time_s: row[10],
        }
    }

    fn csv_line(&self) -> String {
        let (head, tail) = self.measured.csv_parts();
        format!(
            "{},{},{head},{},{tail}",
            self.trial, self.episode, self.wall_time_s
        )
    }
}

/// One greedy evaluation episode (no exploration, no learning) of a trial's controller as
/// it was after `after_episodes` training episodes. Its seed depends on the stage, the
/// trial index and `eval_episode` only, so every method (and the nominal gait) is judged on
/// the same episodes, at every evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalRecord {
    pub trial: usize,
    /// Training episodes done when the evaluation ran (0: before any).
    pub after_episodes: usize,
    /// 0-based index of the evaluation episode.
    pub eval_episode: usize,
    /// No wall time: evaluations are deterministic, bit for bit.
    #[serde(flatten)]
    pub measured: EpisodeMeasures,
}

/// The CSV header of `evaluations.csv`.
pub const EVALUATIONS_HEADER: &str = "trial,after_episodes,eval_episode,mean_ss_cop_error_m,\
mean_clock_ss_cop_error_m,ss_steps,clock_ss_steps,return,falls,distance_m,velocity_m_s,steps,\
sim_time_s";

/// Number of f64 columns in [`EvalRecord::to_row`].
pub const EVAL_COLUMNS: usize = 13;

impl EvalRecord {
    pub fn new(
        trial: usize,
        after_episodes: usize,
        eval_episode: usize,
        stats: &EpisodeStats,
    ) -> Self {
        EvalRecord {
            trial,
            after_episodes,
            eval_episode,
            measured: EpisodeMeasures::new(stats),
        }
    }

    pub fn to_row(&self) -> [f64; EVAL_COLUMNS] {
        let (head, tail) = self.measured.row_parts();
        let ids = [
            self.trial as f64,
            self.after_episodes as f64,
            self.eval_episode as f64,
        ];
        join_row(&ids, &head, &[], &tail)
    }

    pub fn from_row(row: &[f64]) -> EvalRecord {
        EvalRecord {
            trial: row[0] as usize,
            after_episodes: row[1] as usize,
            eval_episode: row[2] as usize,
            measured: EpisodeMeasures::from_row_parts(&row[3..11], &row[11..13]),
        }
    }

    fn csv_line(&self) -> String {
        let (head, tail) = self.measured.csv_parts();
        format!(
            "{},{},{},{head},{tail}",
            self.trial, self.after_episodes, self.eval_episode
        )
    }
}

/// Writes `episodes.csv` atomically (records in the given order).
pub fn write_episodes_csv(path: &Path, records: &[EpisodeRecord]) -> Result<(), TrainError> {
    write_csv(
        path,
        EPISODES_HEADER,
        records.iter().map(EpisodeRecord::csv_line),
    )
}

/// Writes `evaluations.csv` atomically (records in the given order).
pub fn write_evaluations_csv(path: &Path, records: &[EvalRecord]) -> Result<(), TrainError> {
    write_csv(
        path,
        EVALUATIONS_HEADER,
        records.iter().map(EvalRecord::csv_line),
    )
}

fn write_csv(
    path: &Path,
    header: &str,
    lines: impl Iterator<Item = String>,
) -> Result<(), TrainError> {
    crate::artifact::write_atomic(path, |w| {
        writeln!(w, "{header}")?;
        for line in lines {
            writeln!(w, "{line}")?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Reads the rows of a CSV written by [`write_csv`]: `optional` columns may be empty
/// (read as -1).
fn read_rows<const N: usize>(
    path: &Path,
    header: &str,
    optional: &[usize],
) -> Result<Vec<[f64; N]>, TrainError> {
    let bytes = crate::artifact::read_bytes(path)?;
    let fail = |line: usize, message: String| TrainError::Records {
        path: path.display().to_string(),
        message: format!("line {line}: {message}"),
    };
    let text = String::from_utf8(bytes).map_err(|_| fail(1, "not UTF-8 text".into()))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(header) {
        return Err(fail(1, format!("header is not {header:?}")));
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != N {
            return Err(fail(
                i + 2,
                format!("{} fields, expected {N}", fields.len()),
            ));
        }
        let mut row = [0.0; N];
        for (k, f) in fields.iter().enumerate() {
            row[k] = if optional.contains(&k) && f.is_empty() {
                -1.0
            } else {
                f.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| fail(i + 2, format!("field {} is {f:?}", k + 1)))?
            };
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Reads an `episodes.csv` written by [`write_episodes_csv`].
pub fn read_episodes_csv(path: &Path) -> Result<Vec<EpisodeRecord>, TrainError> {
    Ok(read_rows::<RECORD_COLUMNS>(path, EPISODES_HEADER, &[2, 3])?
        .iter()
        .map(|row| EpisodeRecord::from_row(row))
        .collect())
}

/// Reads an `evaluations.csv` written by [`write_evaluations_csv`].
pub fn read_evaluations_csv(path: &Path) -> Result<Vec<EvalRecord>, TrainError> {
    Ok(
        read_rows::<EVAL_COLUMNS>(path, EVALUATIONS_HEADER, &[3, 4])?
            .iter()
            .map(|row| EvalRecord::from_row(row))
            .collect(),
    )
}

/// A measured CoP during physical single support (m, in the support foot's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CopSample {
    pub foot: Foot,
    pub x_m: f64,
    pub y_m: f64,
}

impl CopSample {
    pub fn to_row(self) -> [f64; 3] {
        let foot = match self.foot {
            Foot::Left => 0.0,
            Foot::Right => 1.0,
        };
        [foot, self.x_m, self.y_m]
    }

    pub fn from_row(row: &[f64]) -> CopSample {
        CopSample {
            foot: if row[0] == 0.0 {
                Foot::Left
            } else {
                Foot::Right
            },
            x_m: row[1],
            y_m: row[2],
        }
    }
}

/// Collects the physical single-support CoP of an episode, per foot.
#[derive(Debug, Default)]
pub struct CopCollector {
    pub left: Vec<CopSample>,
    pub right: Vec<CopSample>,
}

impl<E: ?Sized> StepObserver<E> for CopCollector {
    fn on_step(&mut self, _env: &E, info: &StepInfo) -> Result<(), crate::control::ControlError> {
        if !info.physical_single_support || info.fell {
            return Ok(());
        }
        let s = CopSample {
            foot: info.support_foot,
            x_m: info.measured_cop_m[0],
            y_m: info.measured_cop_m[1],
        };
        match info.support_foot {
            Foot::Left => self.left.push(s),
            Foot::Right => self.right.push(s),
        }
        Ok(())
    }
}

impl CopCollector {
    /// At most `per_foot` samples per foot, evenly spaced in time (deterministic), left
    /// foot first.
    pub fn subsample(&self, per_foot: usize) -> Vec<CopSample> {
        let pick = |v: &[CopSample]| -> Vec<CopSample> {
            if v.len() <= per_foot {
                return v.to_vec();
            }
            (0..per_foot).map(|i| v[i * v.len() / per_foot]).collect()
        };
        let mut out = pick(&self.left);
        out.extend(pick(&self.right));
        out
    }
}

/// Writes the CoP samples of the first and last episode (`cop_first_last.csv`).
pub fn write_cop_csv(
    path: &Path,
    first: (usize, &[CopSample]),
    last: (usize, &[CopSample]),
) -> Result<(), TrainError> {
    crate::artifact::write_atomic(path, |w| {
        writeln!(w, "episode,foot,cop_x_m,cop_y_m")?;
        for (episode, samples) in [first, last] {
            for s in samples {
                let foot = match s.foot {
                    Foot::Left => "left",
                    Foot::Right => "right",
                };
                writeln!(w, "{},{foot},{},{}", episode + 1, s.x_m, s.y_m)?;
            }
        }
        Ok(())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episodes_csv_round_trips_bit_for_bit_including_a_missing_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        let records = vec![
            EpisodeRecord {
                trial: 1,
                episode: 0,
                measured: EpisodeMeasures {
                    mean_ss_cop_error_m: Some(0.1 + 0.2),
                    mean_clock_ss_cop_error_m: Some(0.7),
                    ss_steps: 12,
                    clock_ss_steps: 15,
                    episode_return: -3.25e-7,
                    falls: 1,
                    distance_m: 1.0 / 3.0,
                    velocity_m_s: 0.0123,
                    steps: 17,
                    sim_time_s: 0.34,
                },
                wall_time_s: 2.5,
            },
            {
                let mut r = EpisodeRecord::from_row(&[0.0; RECORD_COLUMNS]);
                r.measured.mean_ss_cop_error_m = None;
                r.episode = 1;
                r
            },
        ];
        write_episodes_csv(&path, &records).unwrap();
        assert_eq!(read_episodes_csv(&path).unwrap(), records);
        let evals = vec![
            EvalRecord {
                trial: 2,
                after_episodes: 5,
                eval_episode: 1,
                measured: EpisodeMeasures {
                    mean_ss_cop_error_m: Some(1.0 / 7.0),
                    mean_clock_ss_cop_error_m: None,
                    ss_steps: 3,
                    clock_ss_steps: 4,
                    episode_return: 0.1,
                    falls: 0,
                    distance_m: 0.2,
                    velocity_m_s: 0.3,
                    steps: 9,
                    sim_time_s: 0.18,
                },
            },
            EvalRecord::from_row(&[0.0; EVAL_COLUMNS]),
        ];
        let eval_path = dir.path().join("evaluations.csv");
        write_evaluations_csv(&eval_path, &evals).unwrap();
        assert_eq!(read_evaluations_csv(&eval_path).unwrap(), evals);
        std::fs::write(&path, "trial,episode\n1,2\n").unwrap();
        assert!(read_episodes_csv(&path).is_err());
    }

    #[test]
    fn subsampling_keeps_at_most_n_per_foot_evenly_spaced() {
        let mut c = CopCollector::default();
        for i in 0..10 {
            c.left.push(CopSample {
                foot: Foot::Left,
                x_m: i as f64,
                y_m: 0.0,
            });
        }
        c.right.push(CopSample {
            foot: Foot::Right,
            x_m: 5.0,
            y_m: 1.0,
        });
        let s = c.subsample(4);
        let xs: Vec<f64> = s.iter().map(|s| s.x_m).collect();
        assert_eq!(xs, vec![0.0, 2.0, 5.0, 7.0, 5.0]);
        assert_eq!(s[4].foot, Foot::Right);
    }
}
