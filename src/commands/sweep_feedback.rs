//! naohrl sweep-feedback: chooses the `feedback` baseline's gains for a stage from a small
//! grid (`feedback.sweep_pitch_rad_per_m_step` × `feedback.sweep_roll_rad_per_m_step`),
//! each pair run for `feedback.sweep_episodes` greedy episodes on `train`'s evaluation
//! seeds (episode i: trial i's first evaluation episode). The best pair is the lowest
//! mean physical single-support CoP error among the pairs with no fall (the lowest
//! error overall if every pair fell).
//!
//! Writes `<run dir>/feedback_sweep/<stage>.csv` (one row per pair) and prints the table
//! and the `[feedback.gains.<stage>]` lines to put in the config.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use super::{Ctx, UsageError};
use crate::control::feedback::{FeedbackController, FeedbackGains};
use crate::control::EpisodeStats;
use crate::task::Stage;
use crate::train::trial::{eval_seeds, greedy_episodes};

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Stage whose platform and evaluation seeds the sweep uses.
    #[arg(long, value_enum)]
    pub stage: Stage,
}

/// One gain pair's result.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SweepRow {
    pub pitch_rad_per_m_step: f64,
    pub roll_rad_per_m_step: f64,
    /// Mean over episodes of the physical single-support error (m).
    pub error_m: Option<f64>,
    pub clock_error_m: Option<f64>,
    pub falls: usize,
    pub episodes: usize,
    pub distance_m: f64,
}

impl SweepRow {
    /// The row of `gains` from its episodes.
    fn new(gains: FeedbackGains, episodes: &[EpisodeStats]) -> SweepRow {
        let (mut errors, mut clock, mut falls, mut distance) = (Vec::new(), Vec::new(), 0, 0.0);
        for s in episodes {
            errors.extend(s.mean_ss_cop_error_m);
            clock.extend(s.mean_clock_ss_cop_error_m);
            falls += usize::from(s.fell);
            distance += s.distance_m / episodes.len() as f64;
        }
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        SweepRow {
            pitch_rad_per_m_step: gains.pitch_rad_per_m_step,
            roll_rad_per_m_step: gains.roll_rad_per_m_step,
            error_m: mean(&errors),
            clock_error_m: mean(&clock),
            falls,
            episodes: episodes.len(),
            distance_m: distance,
        }
    }
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let c = &ctx.config;
    let stage = args.stage;
    let platform = c.stages.platform(stage);
    let f = &c.feedback;
    let max_steps = c.train.step_cap();
    ctx.make_env(platform)?;
    let seeds: Vec<u64> = (0..f.sweep_episodes)
        .map(|i| eval_seeds(c.seed, stage, i, 1)[0])
        .collect();
    let pairs: Vec<(f64, f64)> = f
        .sweep_pitch_rad_per_m_step
        .iter()
        .flat_map(|&p| f.sweep_roll_rad_per_m_step.iter().map(move |&r| (p, r)))
        .collect();
    ctx.log(format!(
        "sweep-feedback: {stage} ({platform}), {} gain pairs × {} episodes, step cap {}",
        pairs.len(),
        seeds.len(),
        c.train.max_steps_per_episode
    ));
    let run_pair = |&(pitch, roll): &(f64, f64)| -> anyhow::Result<SweepRow> {
        let gains = FeedbackGains {
            pitch_rad_per_m_step: pitch,
            roll_rad_per_m_step: roll,
        };
        let mut env = ctx.make_env(platform)?;
        let controller = FeedbackController::with_limit("sweep", gains, f.max_offset_rad, &c.task);
        let stats = greedy_episodes(&mut env, &controller, &seeds, max_steps)?;
        Ok(SweepRow::new(gains, &stats))
    };
    let rows = ctx
        .pool()?
        .install(|| pairs.par_iter().map(run_pair).collect::<Vec<_>>())
        .into_iter()
        .collect::<anyhow::Result<Vec<_>>>()?;
    let score = |r: &SweepRow| r.error_m.unwrap_or(f64::INFINITY);
    let best = rows
        .iter()
        .filter(|r| r.falls == 0)
        .min_by(|a, b| score(a).total_cmp(&score(b)))
        .or_else(|| rows.iter().min_by(|a, b| score(a).total_cmp(&score(b))))
        .ok_or_else(|| UsageError::Invalid("the sweep grid is empty".into()))?
        .clone();
    let dir = ctx.path("feedback_sweep");
    ctx.begin_writing(&ctx.run_dir)?;
    crate::artifact::ensure_dir(&dir)?;
    let csv = dir.join(format!("{stage}.csv"));
    write_csv(&csv, &rows)?;
    let summary = serde_json::json!({
        "summary": true, "stage": stage.name(), "rows": rows, "best": best,
        "output": csv.display().to_string(),
    });
    ctx.emit(&summary, || table_text(stage, &rows, &best, &csv));
    Ok(())
}

/// `<stage>.csv`: one row per gain pair.
fn write_csv(csv: &Path, rows: &[SweepRow]) -> anyhow::Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    crate::artifact::write_atomic(csv, |w| {
        writeln!(
            w,
            "pitch_rad_per_m_step,roll_rad_per_m_step,mean_ss_cop_error_m,\
         mean_clock_ss_cop_error_m,falls,episodes,mean_distance_m"
        )?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                r.pitch_rad_per_m_step,
                r.roll_rad_per_m_step,
                opt(r.error_m),
                opt(r.clock_error_m),
                r.falls,
                r.episodes,
                r.distance_m
            )?;
        }
        Ok(())
    })?;
    Ok(())
}

/// The readable result: the table and the config lines of the best pair.
fn table_text(stage: Stage, rows: &[SweepRow], best: &SweepRow, csv: &Path) -> String {
    let cm = |v: Option<f64>| v.map_or("–".into(), |v| format!("{:.2}", v * 100.0));
    let mut text = String::from(
        "| pitch gain | roll gain | error (cm) | gait-clock error (cm) | falls |\n\
         |---|---|---|---|---|\n",
    );
    for r in rows {
        text.push_str(&format!(
            "| {} | {} | {} | {} | {}/{} |\n",
            r.pitch_rad_per_m_step,
            r.roll_rad_per_m_step,
            cm(r.error_m),
            cm(r.clock_error_m),
            r.falls,
            r.episodes
        ));
    }
    text.push_str(&format!(
        "\nbest: [feedback.gains.{stage}]\npitch_rad_per_m_step = {}\nroll_rad_per_m_step = {}\n(table in {})",
        best.pitch_rad_per_m_step,
        best.roll_rad_per_m_step,
        csv.display()
    ));
    text
}
