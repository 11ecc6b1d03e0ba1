//! Aggregation over trials: the learning curves of a method (greedy evaluations, and the
//! training episodes) and its Table 1 row (definitions in the module doc of [`super`]).

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use std::collections::BTreeMap;

use super::record::{EpisodeRecord, EvalRecord};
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

impl Curve {
    /// Mean, min and max of each point's values over trials; points without values are
    /// left out.
    fn over<'v>(points: impl Iterator<Item = (f64, &'v [f64])>) -> Curve {
        let mut c = Curve {
            episode: Vec::new(),
            mean: Vec::new(),
            min: Vec::new(),
            max: Vec::new(),
        };
        for (x, v) in points.filter(|(_, v)| !v.is_empty()) {
            c.episode.push(x);
            c.mean.push(v.iter().sum::<f64>() / v.len() as f64);
            c.min.push(v.iter().copied().fold(f64::INFINITY, f64::min));
            c.max
                .push(v.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        c
    }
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
        if let Some(e) = r.measured.mean_ss_cop_error_m {
            values[r.episode].push(e);
        }
    }
    Curve::over(
        values
            .iter()
            .enumerate()
            .map(|(k, v)| ((k + 1) as f64, v.as_slice())),
    )
}

/// One row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table1Row {
    pub method: String,
    /// `evaluation` (greedy evaluations, the default) or `training` (the last 10% of the
    /// training episodes, when the run made no evaluations).
    pub source: String,
    pub trials: usize,
    pub episodes: usize,
    /// Episodes per evaluation (`evaluation`) or in the steady-state window (`training`).
    pub steady_window: usize,
    /// Settling episode (None for a method that does not learn or has no curve).
    pub learning_episodes: Option<usize>,
    /// Simulated time before settling, mean over trials (s).
    pub online_learning_time_sim_s: Option<f64>,
    /// Wall-clock time before settling, mean over trials (s).
    pub online_learning_time_wall_s: Option<f64>,
    /// Mean over trials of the per-trial steady-state physical single-support error (m).
    pub steady_state_error_m: Option<f64>,
    pub steady_state_error_min_m: Option<f64>,
    pub steady_state_error_max_m: Option<f64>,
    /// The same over the gait clock's single-support steps (m).
    pub steady_state_clock_error_m: Option<f64>,
    /// Share of the steps the headline counts (physical single support), and the gait
    /// clock's single-support share, over the same episodes.
    pub ss_share: Option<f64>,
    pub clock_ss_share: Option<f64>,
    /// Learned − nominal steady-state error, paired by trial (same evaluation seeds), mean
    /// over trials (m) and the half-width of its 95% t interval (m; None below 2 trials).
    pub vs_nominal_m: Option<f64>,
    pub vs_nominal_ci95_m: Option<f64>,
    /// The first evaluation's error (before any training), mean over trials (m).
    pub first_eval_error_m: Option<f64>,
    /// Mean walking velocity over the same episodes (m/s).
    pub walking_velocity_m_s: Option<f64>,
    /// Falls per episode over the same episodes.
    pub fall_rate: Option<f64>,
}

/// How Table 1 and the paired comparisons summarise a stage's runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryOptions {
    /// `train.settle_tolerance`.
    pub settle_tolerance: f64,
    /// `train.steady_state_evals`.
    pub steady_state_evals: usize,
}

impl SummaryOptions {
    pub fn of(train: &super::config::TrainConfig) -> SummaryOptions {
        SummaryOptions {
            settle_tolerance: train.settle_tolerance,
            steady_state_evals: train.steady_state_evals,
        }
    }
}

/// One evaluation of one trial: means over its evaluation episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalPoint {
    pub error_m: Option<f64>,
    pub clock_error_m: Option<f64>,
    pub ss_steps: usize,
    pub clock_ss_steps: usize,
    pub steps: usize,
    pub falls: f64,
    pub velocity_m_s: f64,
    pub episodes: usize,
}

/// Per trial, its evaluations by `after_episodes`.
pub fn eval_points(evals: &[EvalRecord]) -> BTreeMap<usize, BTreeMap<usize, EvalPoint>> {
    let mut groups: BTreeMap<usize, BTreeMap<usize, Vec<&EvalRecord>>> = BTreeMap::new();
    for e in evals {
        groups
            .entry(e.trial)
            .or_default()
            .entry(e.after_episodes)
            .or_default()
            .push(e);
    }
    groups
        .into_iter()
        .map(|(trial, by_after)| {
            let points = by_after
                .into_iter()
                .map(|(after, v)| {
                    let point = EvalPoint {
                        error_m: mean(v.iter().filter_map(|e| e.measured.mean_ss_cop_error_m)),
                        clock_error_m: mean(
                            v.iter()
                                .filter_map(|e| e.measured.mean_clock_ss_cop_error_m),
                        ),
                        ss_steps: v.iter().map(|e| e.measured.ss_steps).sum(),
                        clock_ss_steps: v.iter().map(|e| e.measured.clock_ss_steps).sum(),
                        steps: v.iter().map(|e| e.measured.steps).sum(),
                        falls: mean(v.iter().map(|e| f64::from(e.measured.falls))).unwrap_or(0.0),
                        velocity_m_s: mean(v.iter().map(|e| e.measured.velocity_m_s))
                            .unwrap_or(0.0),
                        episodes: v.len(),
                    };
                    (after, point)
                })
                .collect();
            (trial, points)
        })
        .collect()
}

/// The evaluation curve over trials: x = training episodes done, mean/min/max of the
/// per-trial evaluation error.
pub fn eval_curve(evals: &[EvalRecord]) -> Curve {
    let mut by_after: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for points in eval_points(evals).values() {
        for (&after, p) in points {
            if let Some(e) = p.error_m {
                by_after.entry(after).or_default().push(e);
            }
        }
    }
    Curve::over(
        by_after
            .iter()
            .map(|(&after, v)| (after as f64, v.as_slice())),
    )
}

/// The 97.5% quantile of Student's t with `df` degrees of freedom (two-sided 95%).
pub fn t_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        d if d <= 30 => TABLE[d - 1],
        d if d <= 60 => 2.042 - (d - 30) as f64 * (2.042 - 2.000) / 30.0,
        _ => 1.96,
    }
}

/// Mean and 95% half-width of paired differences (None below 2 pairs for the width).
pub fn paired_interval(diffs: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = diffs.len();
    let m = mean(diffs.iter().copied());
    let half = (n >= 2).then(|| {
        let mu = m.expect("n >= 2");
        let var = diffs.iter().map(|d| (d - mu).powi(2)).sum::<f64>() / (n - 1) as f64;
        t_975(n - 1) * (var / n as f64).sqrt()
    });
    (m, half)
}

/// Points pooled: errors, falls and velocity are the mean of the points' means (each
/// evaluation weighs the same), step and episode counts their sums.
fn pool(points: &[EvalPoint]) -> Option<EvalPoint> {
    let sum = |f: fn(&EvalPoint) -> usize| points.iter().map(f).sum::<usize>();
    (!points.is_empty()).then(|| EvalPoint {
        error_m: mean(points.iter().filter_map(|p| p.error_m)),
        clock_error_m: mean(points.iter().filter_map(|p| p.clock_error_m)),
        ss_steps: sum(|p| p.ss_steps),
        clock_ss_steps: sum(|p| p.clock_ss_steps),
        steps: sum(|p| p.steps),
        falls: mean(points.iter().map(|p| p.falls)).unwrap_or(0.0),
        velocity_m_s: mean(points.iter().map(|p| p.velocity_m_s)).unwrap_or(0.0),
        episodes: sum(|p| p.episodes),
    })
}

/// Each trial's steady state: its last `last` evaluations pooled (`train.steady_state_evals`;
/// 1: the final evaluation alone).
pub fn steady_points(evals: &[EvalRecord], last: usize) -> BTreeMap<usize, EvalPoint> {
    eval_points(evals)
        .into_iter()
        .filter_map(|(t, points)| {
            let tail: Vec<EvalPoint> = points.into_values().rev().take(last.max(1)).collect();
            pool(&tail).map(|p| (t, p))
        })
        .collect()
}

/// `a − b` of the steady-state errors, paired by trial (the same evaluation seeds): the
/// per-trial differences of the trials both have.
pub fn paired_differences(
    a: &BTreeMap<usize, EvalPoint>,
    b: &BTreeMap<usize, EvalPoint>,
) -> Vec<f64> {
    a.iter()
        .filter_map(|(t, p)| Some(p.error_m? - b.get(t)?.error_m?))
        .collect()
}

/// Table 1's row from the greedy evaluations: each trial's steady state (its last
/// `steady_state_evals` evaluations pooled), paired by trial with `nominal` (the nominal
/// gait's evaluations on the same seeds) if given.
pub fn table1_row_from_evaluations(
    method: Method,
    records: &[EpisodeRecord],
    evals: &[EvalRecord],
    nominal: Option<&[EvalRecord]>,
    settle_tolerance: f64,
    steady_state_evals: usize,
) -> Table1Row {
    let trials = by_trial(records);
    let episodes = trials.iter().map(Vec::len).max().unwrap_or(0);
    let finals = steady_points(evals, steady_state_evals);
    let errors: Vec<f64> = finals.values().filter_map(|p| p.error_m).collect();
    let fold = |f: fn(f64, f64) -> f64, init: f64| {
        (!errors.is_empty()).then(|| errors.iter().copied().fold(init, f))
    };
    let steps: usize = finals.values().map(|p| p.steps).sum();
    let share = |n: usize| (steps > 0).then(|| n as f64 / steps as f64);
    let (vs_nominal_m, vs_nominal_ci95_m) = match nominal {
        Some(nominal) => paired_interval(&paired_differences(
            &finals,
            &steady_points(nominal, steady_state_evals),
        )),
        None => (None, None),
    };
    let first = mean(
        eval_points(evals)
            .values()
            .filter_map(|points| points.get(&0).and_then(|p| p.error_m)),
    );
    let mut learning = (None, None, None);
    let curve = eval_curve(evals);
    let steady = mean(errors.iter().copied()).filter(|_| !curve.mean.is_empty());
    if let (true, Some(steady)) = (method.learns(), steady) {
        let threshold = steady * (1.0 + settle_tolerance);
        // The first evaluation from which the trial-mean curve stays within the band.
        let from = curve
            .mean
            .iter()
            .rposition(|&v| v > threshold)
            .map_or(0, |i| i + 1)
            .min(curve.mean.len() - 1);
        let settle = curve.episode[from] as usize;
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
            before(|r| r.measured.sim_time_s),
            before(|r| r.wall_time_s),
        );
    }
    Table1Row {
        method: method.name().to_string(),
        source: "evaluation".into(),
        trials: finals.len(),
        episodes,
        steady_window: finals.values().map(|p| p.episodes).max().unwrap_or(0),
        learning_episodes: learning.0,
        online_learning_time_sim_s: learning.1,
        online_learning_time_wall_s: learning.2,
        steady_state_error_m: mean(errors.iter().copied()),
        steady_state_error_min_m: fold(f64::min, f64::INFINITY),
        steady_state_error_max_m: fold(f64::max, f64::NEG_INFINITY),
        steady_state_clock_error_m: mean(finals.values().filter_map(|p| p.clock_error_m)),
        ss_share: share(finals.values().map(|p| p.ss_steps).sum()),
        clock_ss_share: share(finals.values().map(|p| p.clock_ss_steps).sum()),
        vs_nominal_m,
        vs_nominal_ci95_m,
        first_eval_error_m: first,
        walking_velocity_m_s: mean(finals.values().map(|p| p.velocity_m_s)),
        fall_rate: mean(finals.values().map(|p| p.falls)),
    }
}

/// `method − against` of the steady-state errors, paired by trial (`paired.md`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedRow {
    pub method: String,
    pub against: String,
    /// Trials both methods have.
    pub trials: usize,
    /// Mean per-trial difference (m) and the half-width of its 95% t interval (m; None
    /// below 2 trials).
    pub difference_m: Option<f64>,
    pub ci95_m: Option<f64>,
    /// Trials on which `method`'s error is below `against`'s.
    pub trials_below: usize,
}

/// Every learning method against every other method with evaluations, in `methods`' order.
pub fn paired_rows(
    methods: &[(Method, &[EvalRecord])],
    steady_state_evals: usize,
) -> Vec<PairedRow> {
    let steady: Vec<(Method, BTreeMap<usize, EvalPoint>)> = methods
        .iter()
        .filter(|(_, e)| !e.is_empty())
        .map(|(m, e)| (*m, steady_points(e, steady_state_evals)))
        .collect();
    let mut rows = Vec::new();
    for (m, a) in steady.iter().filter(|(m, _)| m.learns()) {
        for (against, b) in steady.iter().filter(|(o, _)| o != m) {
            let diffs = paired_differences(a, b);
            let (difference_m, ci95_m) = paired_interval(&diffs);
            rows.push(PairedRow {
                method: m.name().into(),
                against: against.name().into(),
                trials: diffs.len(),
                difference_m,
                ci95_m,
                trials_below: diffs.iter().filter(|d| **d < 0.0).count(),
            });
        }
    }
    rows
}

/// Writes `paired.csv` and `paired.md` atomically.
pub fn write_paired(csv: &Path, md: &Path, rows: &[PairedRow]) -> Result<(), TrainError> {
    crate::artifact::write_atomic(csv, |w| {
        writeln!(w, "method,against,trials,difference_m,ci95_m,trials_below")?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{}",
                r.method,
                r.against,
                r.trials,
                opt(r.difference_m),
                opt(r.ci95_m),
                r.trials_below
            )?;
        }
        Ok(())
    })?;
    crate::artifact::write_atomic(md, |w| write_paired_md(w, rows))?;
    Ok(())
}

/// The paired comparisons as Markdown (also in `report.md`).
pub fn write_paired_md(w: &mut dyn Write, rows: &[PairedRow]) -> std::io::Result<()> {
    writeln!(
        w,
        "| method | − against | steady-state difference (m, 95% CI) | trials below / trials |"
    )?;
    writeln!(w, "|---|---|---|---|")?;
    for r in rows {
        writeln!(
            w,
            "| {} | {} | {} | {} / {} |",
            r.method,
            r.against,
            plus_minus(r.difference_m, r.ci95_m),
            r.trials_below,
            r.trials
        )?;
    }
    writeln!(
        w,
        "\nEach learner's steady-state error minus the other method's, paired by trial (the \
         same evaluation seeds); negative: the learner is lower. An interval that excludes 0 \
         resolves the difference."
    )
}

/// Table 1's row for `method` from its training records alone (a run without
/// evaluations); `settle_tolerance` as in the module doc.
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
        .filter_map(|t| {
            mean(
                tail(t)
                    .iter()
                    .filter_map(|r| r.measured.mean_ss_cop_error_m),
            )
        })
        .collect();
    let steady = mean(per_trial_error.iter().copied());
    let velocity = mean(
        trials
            .iter()
            .flat_map(|t| tail(t).into_iter().map(|r| r.measured.velocity_m_s)),
    );
    let fall_rate = mean(
        trials
            .iter()
            .flat_map(|t| tail(t).into_iter().map(|r| f64::from(r.measured.falls))),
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
            before(|r| r.measured.sim_time_s),
            before(|r| r.wall_time_s),
        );
    }
    let fold = |f: fn(f64, f64) -> f64, init: f64| {
        (!per_trial_error.is_empty()).then(|| per_trial_error.iter().copied().fold(init, f))
    };
    let steps: usize = trials
        .iter()
        .flat_map(|t| tail(t).into_iter().map(|r| r.measured.steps))
        .sum();
    let share = |f: fn(&EpisodeRecord) -> usize| {
        let n: usize = trials
            .iter()
            .flat_map(|t| tail(t).into_iter().map(|r| f(&r)))
            .sum();
        (steps > 0).then(|| n as f64 / steps as f64)
    };
    Table1Row {
        method: method.name().to_string(),
        source: "training".into(),
        trials: trials.len(),
        episodes,
        steady_window: window,
        learning_episodes: learning.0,
        online_learning_time_sim_s: learning.1,
        online_learning_time_wall_s: learning.2,
        steady_state_error_m: steady,
        steady_state_error_min_m: fold(f64::min, f64::INFINITY),
        steady_state_error_max_m: fold(f64::max, f64::NEG_INFINITY),
        steady_state_clock_error_m: mean(trials.iter().filter_map(|t| {
            mean(
                tail(t)
                    .iter()
                    .filter_map(|r| r.measured.mean_clock_ss_cop_error_m),
            )
        })),
        ss_share: share(|r| r.measured.ss_steps),
        clock_ss_share: share(|r| r.measured.clock_ss_steps),
        vs_nominal_m: None,
        vs_nominal_ci95_m: None,
        first_eval_error_m: None,
        walking_velocity_m_s: velocity,
        fall_rate,
    }
}

const TABLE1_HEADER: &str = "method,source,trials,episodes,steady_window,learning_episodes,\
online_learning_time_sim_s,online_learning_time_wall_s,steady_state_error_m,\
steady_state_error_min_m,steady_state_error_max_m,steady_state_clock_error_m,ss_share,\
clock_ss_share,vs_nominal_m,vs_nominal_ci95_m,first_eval_error_m,walking_velocity_m_s,fall_rate";

/// A paired difference and its 95% half-width, as the Markdown tables print them (m).
fn plus_minus(mean_m: Option<f64>, half_width_m: Option<f64>) -> String {
    match (mean_m, half_width_m) {
        (Some(m), Some(h)) => format!("{m:+.4} ± {h:.4}"),
        (Some(m), None) => format!("{m:+.4}"),
        _ => "–".into(),
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// Writes `table1.csv` and `table1.md` atomically.
pub fn write_table1(csv: &Path, md: &Path, rows: &[Table1Row]) -> Result<(), TrainError> {
    crate::artifact::write_atomic(csv, |w| {
        writeln!(w, "{TABLE1_HEADER}")?;
        for r in rows {
            let fields = [
                r.method.clone(),
                r.source.clone(),
                r.trials.to_string(),
                r.episodes.to_string(),
                r.steady_window.to_string(),
                opt(r.learning_episodes),
                opt(r.online_learning_time_sim_s),
                opt(r.online_learning_time_wall_s),
                opt(r.steady_state_error_m),
                opt(r.steady_state_error_min_m),
                opt(r.steady_state_error_max_m),
                opt(r.steady_state_clock_error_m),
                opt(r.ss_share),
                opt(r.clock_ss_share),
                opt(r.vs_nominal_m),
                opt(r.vs_nominal_ci95_m),
                opt(r.first_eval_error_m),
                opt(r.walking_velocity_m_s),
                opt(r.fall_rate),
            ];
            writeln!(w, "{}", fields.join(","))?;
        }
        Ok(())
    })?;
    crate::artifact::write_atomic(md, |w| write_table1_md(w, rows))?;
    Ok(())
}

/// Table 1 as Markdown (also printed by `report.md`).
pub fn write_table1_md(w: &mut dyn Write, rows: &[Table1Row]) -> std::io::Result<()> {
    let f = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("–".to_string(), |v| format!("{:.*}", digits, v * scale))
    };
    writeln!(
        w,
        "| method | trials | episodes | steady-state CoP error (m) [min, max over trials] | \
         learned − nominal (m, 95% CI) | gait-clock error (m) | physical / clock \
         single-support share | first evaluation (m) | learning episodes | on-line learning \
         time (simulated min) | wall time to settle (s) | walking velocity (m/s) | falls per \
         episode |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for r in rows {
        writeln!(
            w,
            "| {} | {} | {} | {} [{}, {}] | {} | {} | {} / {} | {} | {} | {} | {} | {} | {} |",
            r.method,
            r.trials,
            r.episodes,
            f(r.steady_state_error_m, 1.0, 4),
            f(r.steady_state_error_min_m, 1.0, 4),
            f(r.steady_state_error_max_m, 1.0, 4),
            plus_minus(r.vs_nominal_m, r.vs_nominal_ci95_m),
            f(r.steady_state_clock_error_m, 1.0, 4),
            f(r.ss_share, 1.0, 2),
            f(r.clock_ss_share, 1.0, 2),
            f(r.first_eval_error_m, 1.0, 4),
            opt(r.learning_episodes),
            f(r.online_learning_time_sim_s, 1.0 / 60.0, 1),
            f(r.online_learning_time_wall_s, 1.0, 1),
            f(r.walking_velocity_m_s, 1.0, 4),
            f(r.fall_rate, 1.0, 2)
        )?;
    }
    let source = rows.first().map_or("evaluation", |r| r.source.as_str());
    if source == "evaluation" {
        writeln!(
            w,
            "\nErrors over physical single support (the swing foot unloaded), from each \
             trial's steady state: its last `train.steady_state_evals` greedy evaluations \
             ({} episodes in all, the same seeds for every method); learned − nominal is \
             paired by trial. Definitions: module doc of `naohrl::train`.",
            rows.first().map_or(0, |r| r.steady_window)
        )
    } else {
        writeln!(
            w,
            "\nNo evaluations in this run: steady state is the last {} of {} training \
             episodes (10%). Definitions: module doc of `naohrl::train`.",
            rows.first().map_or(0, |r| r.steady_window),
            rows.first().map_or(0, |r| r.episodes)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::record::EvalRecord;

    fn rec(trial: usize, episode: usize, err: f64) -> EpisodeRecord {
        EpisodeRecord {
            trial,
            episode,
            measured: crate::train::record::EpisodeMeasures {
                mean_ss_cop_error_m: Some(err),
                mean_clock_ss_cop_error_m: Some(err + 0.01),
                ss_steps: 4,
                clock_ss_steps: 5,
                episode_return: 0.0,
                falls: 0,
                distance_m: 1.0,
                velocity_m_s: 0.1,
                steps: 10,
                sim_time_s: 2.0,
            },
            wall_time_s: 1.0,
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

    fn eval(trial: usize, after: usize, j: usize, err: f64) -> EvalRecord {
        let mut r = EvalRecord::from_row(&[0.0; crate::train::record::EVAL_COLUMNS]);
        r.trial = trial;
        r.after_episodes = after;
        r.eval_episode = j;
        r.measured.mean_ss_cop_error_m = Some(err);
        r.measured.ss_steps = 3;
        r.measured.clock_ss_steps = 5;
        r.measured.steps = 10;
        r
    }

    #[test]
    fn table1_from_evaluations_pairs_with_nominal_and_settles_on_the_evaluation_curve() {
        // 3 trials, evaluations after 0, 5, 10, 15 episodes, 2 episodes each: the learner
        // falls from 0.04 to 0.02 + 0.001·trial by episode 10; the nominal gait is flat at
        // 0.03 + 0.002·trial.
        let (mut learned, mut nominal, mut records) = (Vec::new(), Vec::new(), Vec::new());
        for t in 0..3 {
            for after in [0, 5, 10, 15] {
                let target = 0.02 + 0.001 * t as f64;
                let e = match after {
                    0 => 0.04,
                    5 => 0.03,
                    _ => target,
                };
                for j in 0..2 {
                    learned.push(eval(t, after, j, e));
                    nominal.push(eval(t, after, j, 0.03 + 0.002 * t as f64));
                }
            }
            for e in 0..15 {
                records.push(rec(t, e, 0.05));
            }
        }
        let row =
            table1_row_from_evaluations(Method::Hrl, &records, &learned, Some(&nominal), 0.1, 1);
        assert_eq!(row.source, "evaluation");
        assert_eq!((row.trials, row.episodes, row.steady_window), (3, 15, 2));
        assert!((row.steady_state_error_m.unwrap() - 0.021).abs() < 1e-12);
        assert_eq!(row.steady_state_error_min_m, Some(0.02));
        assert!((row.first_eval_error_m.unwrap() - 0.04).abs() < 1e-12);
        // Differences −0.010, −0.011, −0.012: mean −0.011, sd 0.001, t(2) = 4.303.
        assert!((row.vs_nominal_m.unwrap() + 0.011).abs() < 1e-12);
        let half = 4.303 * 0.001 / 3f64.sqrt();
        assert!((row.vs_nominal_ci95_m.unwrap() - half).abs() < 1e-9);
        assert_eq!((row.ss_share, row.clock_ss_share), (Some(0.3), Some(0.5)));
        // Within 10% of the final 0.021 from the evaluation after 10 episodes on.
        assert_eq!(row.learning_episodes, Some(10));
        assert!((row.online_learning_time_sim_s.unwrap() - 20.0).abs() < 1e-12);
        let flat = table1_row_from_evaluations(Method::Feedback, &records, &nominal, None, 0.1, 1);
        assert_eq!((flat.learning_episodes, flat.vs_nominal_m), (None, None));
        assert_eq!(t_975(1), 12.706);
        assert_eq!(paired_interval(&[0.5]), (Some(0.5), None));

        // The last 3 evaluations pooled: trial t's steady state is (0.03 + 2·(0.02 +
        // 0.001·t)) / 3, their mean 0.024, over 3 × 2 episodes.
        let pooled =
            table1_row_from_evaluations(Method::Hrl, &records, &learned, Some(&nominal), 0.1, 3);
        assert!((pooled.steady_state_error_m.unwrap() - 0.024).abs() < 1e-12);
        assert_eq!(pooled.steady_window, 6);
        // Per trial −0.02/3 − 0.004·t/3: mean −0.008.
        assert!((pooled.vs_nominal_m.unwrap() + 0.008).abs() < 1e-12);
        // Settled once within 10% of 0.024: after 10 episodes (0.03 at 5 is above 0.0264).
        assert_eq!(pooled.learning_episodes, Some(10));

        // Settling is judged against the pooled steady state, not the final evaluation:
        // 0.04, 0.023, 0.02, 0.02 is settled after 10 episodes against the final 0.02 (0.023
        // > 0.022) and after 5 against the last three pooled (0.021, band 0.0231).
        let settling: Vec<EvalRecord> = [(0, 0.04), (5, 0.023), (10, 0.02), (15, 0.02)]
            .into_iter()
            .map(|(after, err)| eval(0, after, 0, err))
            .collect();
        let single = &records[..15];
        let at = |k| table1_row_from_evaluations(Method::Hrl, single, &settling, None, 0.1, k);
        assert_eq!(at(1).learning_episodes, Some(10));
        assert_eq!(at(3).learning_episodes, Some(5));

        // Paired rows: every learner against every other method; non-learners only as
        // the other side.
        let methods = [(Method::Hrl, &learned[..]), (Method::Nominal, &nominal[..])];
        let rows = paired_rows(&methods, 1);
        assert_eq!(rows.len(), 1);
        assert_eq!(
            (rows[0].method.as_str(), rows[0].against.as_str()),
            ("hrl", "nominal")
        );
        assert_eq!((rows[0].trials, rows[0].trials_below), (3, 3));
        assert!((rows[0].difference_m.unwrap() + 0.011).abs() < 1e-12);
        assert!((rows[0].ci95_m.unwrap() - half).abs() < 1e-9);
        let rows = paired_rows(&methods, 3);
        assert!((rows[0].difference_m.unwrap() + 0.008).abs() < 1e-12);
        // A learner above the other on one trial of three.
        let mut worse = learned.clone();
        for e in worse
            .iter_mut()
            .filter(|e| e.trial == 2 && e.after_episodes == 15)
        {
            e.measured.mean_ss_cop_error_m = Some(0.05);
        }
        let methods = [(Method::Ddpg, &worse[..]), (Method::Hrl, &learned[..])];
        let rows = paired_rows(&methods, 1);
        let names: Vec<(&str, &str)> = rows
            .iter()
            .map(|r| (r.method.as_str(), r.against.as_str()))
            .collect();
        assert_eq!(names, [("ddpg", "hrl"), ("hrl", "ddpg")]);
        assert_eq!((rows[0].trials_below, rows[1].trials_below), (0, 1));
        assert!((rows[1].difference_m.unwrap() + 0.028 / 3.0).abs() < 1e-12);
    }
}
