//! naohrl sweep-feedback: chooses the `feedback` baseline's gains for a stage from a small
//! grid (`feedback.sweep_pitch_rad_per_m_step` × `feedback.sweep_roll_rad_per_m_step` ×
//! `feedback.sweep_pitch_per_tilt`), each set run for `feedback.sweep_episodes` greedy
//! episodes on `train`'s evaluation seeds (episode i: trial i's first evaluation episode)
//! on every platform of `feedback.sweep_slopes_deg` (offsets from the stage's pitch), each
//! episode at most `feedback.sweep_max_steps` control steps (0: `train`'s step cap). The
//! best set is the one with the fewest falls over all platforms, then the lowest mean
//! physical single-support CoP error over all its episodes.
//!
//! Writes `<run dir>/feedback_sweep/<stage>.csv` (one row per gain set and platform) and
//! prints the table and the `[feedback.gains.<stage>]` lines to put in the config.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use super::{Ctx, UsageError};
use crate::control::feedback::{FeedbackController, FeedbackGains};
use crate::control::EpisodeStats;
use crate::sim::PlatformSpec;
use crate::task::config::TaskConfig;
use crate::task::env::shifted_platform;
use crate::task::{EnvSpec, Stage};
use crate::train::trial::{eval_seeds, greedy_episodes};

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Stage whose platform and evaluation seeds the sweep uses.
    #[arg(long, value_enum)]
    pub stage: Stage,
}

/// One gain set's result on one platform (`platform` "all": over every platform).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SweepRow {
    pub pitch_rad_per_m_step: f64,
    pub roll_rad_per_m_step: f64,
    pub pitch_per_tilt: f64,
    pub platform: String,
    /// Mean over episodes of the physical single-support error (m).
    pub error_m: Option<f64>,
    pub clock_error_m: Option<f64>,
    pub falls: usize,
    pub episodes: usize,
    pub distance_m: f64,
}

impl SweepRow {
    /// The row of `gains` on `platform` from its episodes.
    fn new(gains: FeedbackGains, platform: String, episodes: &[EpisodeStats]) -> SweepRow {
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
            pitch_per_tilt: gains.pitch_per_tilt,
            platform,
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
    let f = &c.feedback;
    let max_steps = match f.sweep_max_steps {
        0 => c.train.step_cap(),
        n => n,
    };
    let platforms: Vec<PlatformSpec> = f
        .sweep_slopes_deg
        .iter()
        .map(|&d| shifted_platform(c.stages.platform(stage), d))
        .collect();
    for &p in &platforms {
        ctx.make_env(p)?;
    }
    let seeds: Vec<u64> = (0..f.sweep_episodes)
        .map(|i| eval_seeds(c.seed, stage, i, 1)[0])
        .collect();
    let sets: Vec<FeedbackGains> = f
        .sweep_pitch_rad_per_m_step
        .iter()
        .flat_map(|&p| f.sweep_roll_rad_per_m_step.iter().map(move |&r| (p, r)))
        .flat_map(|(p, r)| {
            f.sweep_pitch_per_tilt.iter().map(move |&k| FeedbackGains {
                pitch_rad_per_m_step: p,
                roll_rad_per_m_step: r,
                pitch_per_tilt: k,
            })
        })
        .collect();
    ctx.log(format!(
        "sweep-feedback: {stage}, {} gain sets × {} platforms ({}) × {} episodes, step cap {max_steps}",
        sets.len(),
        platforms.len(),
        platforms.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(", "),
        seeds.len(),
    ));
    // The platforms are exact: a sweep compares gains on the slopes it names.
    let task = TaskConfig {
        platform_spread_deg: 0.0,
        ..c.task.clone()
    };
    let env_spec = EnvSpec {
        task: &task,
        ..c.env_spec()
    };
    let jobs: Vec<(usize, usize)> = (0..sets.len())
        .flat_map(|g| (0..platforms.len()).map(move |p| (g, p)))
        .collect();
    let run_job = |&(g, p): &(usize, usize)| -> anyhow::Result<Vec<EpisodeStats>> {
        let mut env = env_spec.make(platforms[p])?;
        let controller = FeedbackController::with_limit("sweep", sets[g], f.max_offset_rad, &task);
        Ok(greedy_episodes(&mut env, &controller, &seeds, max_steps)?)
    };
    let episodes = ctx
        .pool()?
        .install(|| jobs.par_iter().map(run_job).collect::<Vec<_>>())
        .into_iter()
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut rows = Vec::new();
    let mut totals = Vec::new();
    for (g, gains) in sets.iter().enumerate() {
        let mut all = Vec::new();
        for (p, platform) in platforms.iter().enumerate() {
            let stats = &episodes[g * platforms.len() + p];
            rows.push(SweepRow::new(*gains, platform.to_string(), stats));
            all.extend(stats.iter().cloned());
        }
        totals.push(SweepRow::new(*gains, "all".into(), &all));
    }
    let score = |r: &SweepRow| (r.falls, r.error_m.unwrap_or(f64::INFINITY));
    let best = totals
        .iter()
        .min_by(|a, b| {
            let (sa, sb) = (score(a), score(b));
            sa.0.cmp(&sb.0).then(sa.1.total_cmp(&sb.1))
        })
        .ok_or_else(|| UsageError::Invalid("the sweep grid is empty".into()))?
        .clone();
    let dir = ctx.path("feedback_sweep");
    ctx.begin_writing(&ctx.run_dir)?;
    crate::artifact::ensure_dir(&dir)?;
    let csv = dir.join(format!("{stage}.csv"));
    rows.extend(totals.iter().cloned());
    write_csv(&csv, &rows)?;
    let summary = serde_json::json!({
        "summary": true, "stage": stage.name(), "rows": rows, "best": best,
        "output": csv.display().to_string(),
    });
    ctx.emit(&summary, || table_text(stage, &totals, &best, &csv));
    Ok(())
}

/// `<stage>.csv`: one row per gain set and platform, then one per gain set over all.
fn write_csv(csv: &Path, rows: &[SweepRow]) -> anyhow::Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    crate::artifact::write_atomic(csv, |w| {
        writeln!(
            w,
            "pitch_rad_per_m_step,roll_rad_per_m_step,pitch_per_tilt,platform,\
             mean_ss_cop_error_m,mean_clock_ss_cop_error_m,falls,episodes,mean_distance_m"
        )?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{}",
                r.pitch_rad_per_m_step,
                r.roll_rad_per_m_step,
                r.pitch_per_tilt,
                r.platform,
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
        "| pitch gain | roll gain | tilt lean | error (cm) | gait-clock error (cm) | falls |\n\
         |---|---|---|---|---|---|\n",
    );
    for r in rows {
        text.push_str(&format!(
            "| {} | {} | {} | {} | {} | {}/{} |\n",
            r.pitch_rad_per_m_step,
            r.roll_rad_per_m_step,
            r.pitch_per_tilt,
            cm(r.error_m),
            cm(r.clock_error_m),
            r.falls,
            r.episodes
        ));
    }
    text.push_str(&format!(
        "\nbest: [feedback.gains.{stage}]\npitch_rad_per_m_step = {}\nroll_rad_per_m_step = {}\npitch_per_tilt = {}\n(table over every platform; per platform in {})",
        best.pitch_rad_per_m_step,
        best.roll_rad_per_m_step,
        best.pitch_per_tilt,
        csv.display()
    ));
    text
}
