//! Aggregation over trials: the learning curve of a method and its Table 1 row (definitions
//! in the module doc of [`super`]).

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::record::EpisodeRecord;
use super::{Method, TrainError};

/// Mean, min and max of the per-episode CoP error over trials, per episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// 1-based episode numbers that have at least one value.
    pub episode: Vec<f64>,
    pub mean: Vec<f64>,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

/// Groups records by trial, each trial's records by episode (sorted).
fn by_trial(records: &[EpisodeRecord]) -> Vec<Vec<&EpisodeRecord>> {
    let trials = records.iter().map(|r| r.trial + 1).max().unwrap_or(0);
    let mut out: Vec<Vec<&EpisodeRecord>> = vec![Vec::new(); trials];
    for r in records {
        out[r.trial].push(r);
    }
    out.retain(|t| !t.is_empty());
    for t in &mut out {
        t.sort_by_key(|r| r.episode);
    }
    out
}

fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values {
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// The curve over trials.
pub fn curve(records: &[EpisodeRecord]) -> Curve {
    let episodes = records.iter().map(|r| r.episode + 1).max().unwrap_or(0);
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); episodes];
    for r in records {
        if let Some(e) = r.mean_ss_cop_error_m {
            values[r.episode].push(e);
        }
    }
    let mut c = Curve {
        episode: Vec::new(),
        mean: Vec::new(),
        min: Vec::new(),
        max: Vec::new(),
    };
    for (k, v) in values.iter().enumerate().filter(|(_, v)| !v.is_empty()) {
        c.episode.push((k + 1) as f64);
        c.mean.push(v.iter().sum::<f64>() / v.len() as f64);
        c.min.push(v.iter().copied().fold(f64::INFINITY, f64::min));
        c.max
            .push(v.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    }
    c
}

/// One row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table1Row {
    pub method: String,
    pub trials: usize,
    pub episodes: usize,
    /// Episodes in the steady-state window (last 10%).
    pub steady_window: usize,
    /// Settling episode (None for a method that does not learn or has no curve).
    pub learning_episodes: Option<usize>,
    /// Simulated time before settling, mean over trials (s).
    pub online_learning_time_sim_s: Option<f64>,
    /// Wall-clock time before settling, mean over trials (s).
    pub online_learning_time_wall_s: Option<f64>,
    /// Mean over trials of the per-trial steady-state error (m).
    pub steady_state_error_m: Option<f64>,
    pub steady_state_error_min_m: Option<f64>,
    pub steady_state_error_max_m: Option<f64>,
    /// Mean walking velocity over the window (m/s).
    pub walking_velocity_m_s: Option<f64>,
    /// Falls per episode over the window.
    pub fall_rate: Option<f64>,
}

/// Table 1's row for `method` from its records; `settle_tolerance` as in the module doc.
pub fn table1_row(method: Method, records: &[EpisodeRecord], settle_tolerance: f64) -> Table1Row {
    let trials = by_trial(records);
    let episodes = trials.iter().map(Vec::len).max().unwrap_or(0);
    let window = episodes.div_ceil(10).max(1);
    let tail = |t: &Vec<&EpisodeRecord>| -> Vec<EpisodeRecord> {
        t.iter()
            .filter(|r| r.episode + window >= episodes)
            .map(|r| (*r).clone())
            .collect()
    };
    let per_trial_error: Vec<f64> = trials
        .iter()
        .filter_map(|t| mean(tail(t).iter().filter_map(|r| r.mean_ss_cop_error_m)))
        .collect();
    let steady = mean(per_trial_error.iter().copied());
    let velocity = mean(
        trials
            .iter()
            .flat_map(|t| tail(t).into_iter().map(|r| r.velocity_m_s)),
    );
    let fall_rate = mean(
        trials
            .iter()
            .flat_map(|t| tail(t).into_iter().map(|r| f64::from(r.falls))),
    );

    let mut learning = (None, None, None);
    if let (true, Some(steady)) = (method.learns(), steady) {
        let c = curve(records);
        let w = (episodes / 20).max(1);
        let threshold = steady * (1.0 + settle_tolerance);
        let smoothed: Vec<f64> = (0..c.mean.len())
            .map(|i| {
                let lo = i.saturating_sub(w / 2);
                let hi = (i + w - w / 2).min(c.mean.len());
                c.mean[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
            })
            .collect();
        // The curve may skip episodes without a value: map back to episode numbers.
        let settle = smoothed
            .iter()
            .rposition(|&v| v > threshold)
            .map_or(0, |i| c.episode[i] as usize);
        let before = |f: fn(&EpisodeRecord) -> f64| {
            mean(trials.iter().map(|t| {
                t.iter()
                    .filter(|r| r.episode < settle)
                    .map(|r| f(r))
                    .sum::<f64>()
            }))
        };
        learning = (
            Some(settle),
            before(|r| r.sim_time_s),
            before(|r| r.wall_time_s),
        );
    }
    let fold = |f: fn(f64, f64) -> f64, init: f64| {
        (!per_trial_error.is_empty()).then(|| per_trial_error.iter().copied().fold(init, f))
    };
    Table1Row {
        method: method.name().to_string(),
        trials: trials.len(),
        episodes,
        steady_window: window,
        learning_episodes: learning.0,
        online_learning_time_sim_s: learning.1,
        online_learning_time_wall_s: learning.2,
        steady_state_error_m: steady,
        steady_state_error_min_m: fold(f64::min, f64::INFINITY),
        steady_state_error_max_m: fold(f64::max, f64::NEG_INFINITY),
        walking_velocity_m_s: velocity,
        fall_rate,
    }
}

const TABLE1_HEADER: &str = "method,trials,episodes,steady_window,learning_episodes,\
online_learning_time_sim_s,online_learning_time_wall_s,steady_state_error_m,\
steady_state_error_min_m,steady_state_error_max_m,walking_velocity_m_s,fall_rate";

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// Writes `table1.csv` and `table1.md` atomically.
pub fn write_table1(csv: &Path, md: &Path, rows: &[Table1Row]) -> Result<(), TrainError> {
    crate::artifact::write_atomic(csv, |w| {
        writeln!(w, "{TABLE1_HEADER}")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                r.method,
                r.trials,
                r.episodes,
                r.steady_window,
                opt(r.learning_episodes),
                opt(r.online_learning_time_sim_s),
                opt(r.online_learning_time_wall_s),
                opt(r.steady_state_error_m),
                opt(r.steady_state_error_min_m),
                opt(r.steady_state_error_max_m),
                opt(r.walking_velocity_m_s),
                opt(r.fall_rate)
            )?;
        }
        Ok(())
    })?;
    let f = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("–".to_string(), |v| format!("{:.*}", digits, v * scale))
    };
    crate::artifact::write_atomic(md, |w| {
        writeln!(
            w,
            "| method | trials | episodes | on-line learning time (simulated min) | \
             learning episodes | wall time to settle (s) | steady-state CoP error (m) \
             [min, max over trials] | walking velocity (m/s) | falls per episode |"
        )?;
        writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
        for r in rows {
            writeln!(
                w,
                "| {} | {} | {} | {} | {} | {} | {} [{}, {}] | {} | {} |",
                r.method,
                r.trials,
                r.episodes,
                f(r.online_learning_time_sim_s, 1.0 / 60.0, 1),
                opt(r.learning_episodes),
                f(r.online_learning_time_wall_s, 1.0, 1),
                f(r.steady_state_error_m, 1.0, 4),
                f(r.steady_state_error_min_m, 1.0, 4),
                f(r.steady_state_error_max_m, 1.0, 4),
                f(r.walking_velocity_m_s, 1.0, 4),
                f(r.fall_rate, 1.0, 2)
            )?;
        }
        writeln!(
            w,
            "\nSteady state: the last {} of {} episodes (10%). Definitions: module doc of \
             `naohrl::train`.",
            rows.first().map_or(0, |r| r.steady_window),
            rows.first().map_or(0, |r| r.episodes)
        )
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(trial: usize, episode: usize, err: f64) -> EpisodeRecord {
        EpisodeRecord {
            trial,
            episode,
            mean_ss_cop_error_m: Some(err),
            episode_return: 0.0,
            falls: 0,
            distance_m: 1.0,
            velocity_m_s: 0.1,
            wall_time_s: 1.0,
            steps: 10,
            sim_time_s: 2.0,
        }
    }

    #[test]
    fn steady_state_is_the_mean_of_the_last_tenth_and_settling_follows_the_curve() {
        // 20 episodes, 2 trials: error 0.05 - 0.002 e until episode 10, then flat at
        // 0.03 (trial 0) and 0.01 (trial 1).
        let mut records = Vec::new();
        for t in 0..2 {
            for e in 0..20 {
                let flat = if t == 0 { 0.03 } else { 0.01 };
                let err = if e < 10 {
                    flat + 0.02 * (10 - e) as f64 / 10.0
                } else {
                    flat
                };
                records.push(rec(t, e, err));
            }
        }
        let row = table1_row(Method::Hrl, &records, 0.05);
        assert_eq!(row.trials, 2);
        assert_eq!(row.episodes, 20);
        assert_eq!(row.steady_window, 2);
        assert!((row.steady_state_error_m.unwrap() - 0.02).abs() < 1e-15);
        assert_eq!(row.steady_state_error_min_m, Some(0.01));
        assert_eq!(row.steady_state_error_max_m, Some(0.03));
        // Smoothing window 1: the last episode above 0.021 is episode index 9 (0.022).
        assert_eq!(row.learning_episodes, Some(10));
        assert!((row.online_learning_time_sim_s.unwrap() - 20.0).abs() < 1e-12);
        let nominal = table1_row(Method::Nominal, &records, 0.05);
        assert_eq!(nominal.learning_episodes, None);
        let c = curve(&records);
        assert_eq!(c.episode.len(), 20);
        assert!((c.mean[0] - 0.04).abs() < 1e-15);
        assert_eq!((c.min[19], c.max[19]), (0.01, 0.03));
    }
}
