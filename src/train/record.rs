//! The per-episode record of a trial and the CoP samples of an episode, with their CSV
//! files. Numbers are written with Rust's shortest round-trip formatting, so reading a CSV
//! back gives the same f64 bits.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::TrainError;
use crate::control::{EpisodeStats, StepObserver};
use crate::task::{Foot, StepInfo, SupportPhase};

/// One training episode of one trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRecord {
    pub trial: usize,
    /// 0-based episode index within the trial.
    pub episode: usize,
    /// Mean single-support CoP error (m); `None` without a single-support step.
    pub mean_ss_cop_error_m: Option<f64>,
    /// Sum of rewards.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// 1 if the episode ended in a fall, else 0.
    pub falls: u32,
    pub distance_m: f64,
    pub velocity_m_s: f64,
    /// Wall-clock time of the episode, learning included (s). The only field that differs
    /// between two runs of the same config.
    pub wall_time_s: f64,
    /// Control steps.
    pub steps: usize,
    /// Simulated duration (s).
    pub sim_time_s: f64,
}

/// The CSV header of `episodes.csv`.
pub const EPISODES_HEADER: &str = "trial,episode,mean_ss_cop_error_m,return,falls,distance_m,\
velocity_m_s,wall_time_s,steps,sim_time_s";

/// Number of f64 columns in [`EpisodeRecord::to_row`].
pub const RECORD_COLUMNS: usize = 10;

impl EpisodeRecord {
    pub fn new(trial: usize, episode: usize, stats: &EpisodeStats, wall_time_s: f64) -> Self {
        EpisodeRecord {
            trial,
            episode,
            mean_ss_cop_error_m: stats.mean_ss_cop_error_m,
            episode_return: stats.total_reward,
            falls: u32::from(stats.fell),
            distance_m: stats.distance_m,
            velocity_m_s: stats.velocity_m_s,
            wall_time_s,
            steps: stats.steps,
            sim_time_s: stats.time_s,
        }
    }

    /// The record as f64s (-1 for a missing CoP error: checkpoints hold finite numbers only).
    pub fn to_row(&self) -> [f64; RECORD_COLUMNS] {
        [
            self.trial as f64,
            self.episode as f64,
            self.mean_ss_cop_error_m.unwrap_or(-1.0),
            self.episode_return,
            f64::from(self.falls),
            self.distance_m,
            self.velocity_m_s,
            self.wall_time_s,
            self.steps as f64,
            self.sim_time_s,
        ]
    }

    pub fn from_row(row: &[f64]) -> EpisodeRecord {
        EpisodeRecord {
            trial: row[0] as usize,
            episode: row[1] as usize,
            mean_ss_cop_error_m: (row[2] >= 0.0).then_some(row[2]),
            episode_return: row[3],
            falls: row[4] as u32,
            distance_m: row[5],
            velocity_m_s: row[6],
            wall_time_s: row[7],
            steps: row[8] as usize,
            sim_time_s: row[9],
        }
    }

    fn csv_line(&self) -> String {
        let err = self
            .mean_ss_cop_error_m
            .map_or(String::new(), |e| e.to_string());
        format!(
            "{},{},{},{},{},{},{},{},{},{}",
            self.trial,
            self.episode,
            err,
            self.episode_return,
            self.falls,
            self.distance_m,
            self.velocity_m_s,
            self.wall_time_s,
            self.steps,
            self.sim_time_s
        )
    }
}

/// Writes `episodes.csv` atomically (records in the given order).
pub fn write_episodes_csv(path: &Path, records: &[EpisodeRecord]) -> Result<(), TrainError> {
    crate::artifact::write_atomic(path, |w| {
        writeln!(w, "{EPISODES_HEADER}")?;
        for r in records {
            writeln!(w, "{}", r.csv_line())?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Reads an `episodes.csv` written by [`write_episodes_csv`].
pub fn read_episodes_csv(path: &Path) -> Result<Vec<EpisodeRecord>, TrainError> {
    let bytes = crate::artifact::read_bytes(path)?;
    let fail = |line: usize, message: String| TrainError::Records {
        path: path.display().to_string(),
        message: format!("line {line}: {message}"),
    };
    let text = String::from_utf8(bytes).map_err(|_| fail(1, "not UTF-8 text".into()))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(EPISODES_HEADER) {
        return Err(fail(1, format!("header is not {EPISODES_HEADER:?}")));
    }
    let mut records = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != RECORD_COLUMNS {
            return Err(fail(
                i + 2,
                format!("{} fields, expected {RECORD_COLUMNS}", fields.len()),
            ));
        }
        let mut row = [0.0; RECORD_COLUMNS];
        for (k, f) in fields.iter().enumerate() {
            row[k] = if k == 2 && f.is_empty() {
                -1.0
            } else {
                f.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| fail(i + 2, format!("field {} is {f:?}", k + 1)))?
            };
        }
        records.push(EpisodeRecord::from_row(&row));
    }
    Ok(records)
}

/// A measured CoP during single support (m, in the support foot's frame).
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

/// Collects the single-support CoP of an episode, per foot.
#[derive(Debug, Default)]
pub struct CopCollector {
    pub left: Vec<CopSample>,
    pub right: Vec<CopSample>,
}

impl<E: ?Sized> StepObserver<E> for CopCollector {
    fn on_step(&mut self, _env: &E, info: &StepInfo) -> Result<(), crate::control::ControlError> {
        if info.phase != SupportPhase::Single || info.fell {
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
                mean_ss_cop_error_m: Some(0.1 + 0.2),
                episode_return: -3.25e-7,
                falls: 1,
                distance_m: 1.0 / 3.0,
                velocity_m_s: 0.0123,
                wall_time_s: 2.5,
                steps: 17,
                sim_time_s: 0.34,
            },
            EpisodeRecord {
                mean_ss_cop_error_m: None,
                episode: 1,
                ..EpisodeRecord::from_row(&[0.0; RECORD_COLUMNS])
            },
        ];
        write_episodes_csv(&path, &records).unwrap();
        assert_eq!(read_episodes_csv(&path).unwrap(), records);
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
