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

use rayon::prelude::*;

use super::{Ctx, UsageError};
use crate::control::feedback::{FeedbackController, FeedbackGains};
use crate::control::run_episode;
use crate::task::Stage;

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

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let c = &ctx.config;
    let stage = args.stage;
    let platform = c.stages.platform(stage);
    let f = &c.feedback;
    let max_steps = match c.train.max_steps_per_episode {
        0 => usize::MAX,
        n => n,
    };
    ctx.make_env(platform)?;
    let seeds: Vec<u64> = (0..f.sweep_episodes)
        .map(|i| super::train::eval_plan_seeds(c, stage, i, 1)[0])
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
        let mut controller =
            FeedbackController::with_limit("sweep", gains, f.max_offset_rad, &c.task);
        let (mut errors, mut clock, mut falls, mut distance) = (Vec::new(), Vec::new(), 0, 0.0);
        for &seed in &seeds {
            let s = run_episode(&mut env, &mut controller, seed, max_steps, &mut ())?;
            errors.extend(s.mean_ss_cop_error_m);
            clock.extend(s.mean_clock_ss_cop_error_m);
            falls += usize::from(s.fell);
            distance += s.distance_m / seeds.len() as f64;
        }
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        Ok(SweepRow {
            pitch_rad_per_m_step: pitch,
            roll_rad_per_m_step: roll,
            error_m: mean(&errors),
            clock_error_m: mean(&clock),
            falls,
            episodes: seeds.len(),
            distance_m: distance,
        })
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
    crate::artifact::ensure_dir(&dir)?;
    let csv = dir.join(format!("{stage}.csv"));
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    crate::artifact::write_atomic(&csv, |w| {
        writeln!(
            w,
            "pitch_rad_per_m_step,roll_rad_per_m_step,mean_ss_cop_error_m,\
             mean_clock_ss_cop_error_m,falls,episodes,mean_distance_m"
        )?;
        for r in &rows {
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
    let summary = serde_json::json!({
        "summary": true, "stage": stage.name(), "rows": rows, "best": best,
        "output": csv.display().to_string(),
    });
    ctx.emit(&summary, || {
        let cm = |v: Option<f64>| v.map_or("–".into(), |v| format!("{:.2}", v * 100.0));
        let mut text = String::from(
            "| pitch gain | roll gain | error (cm) | gait-clock error (cm) | falls |\n\
             |---|---|---|---|---|\n",
        );
        for r in &rows {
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
    });
    Ok(())
}
