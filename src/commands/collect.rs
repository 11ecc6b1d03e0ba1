//! naohrl collect: random discrete actions on the walking robot (DESIGN.md section 3),
//! written to `<run dir>/dataset.mcap` by [`crate::dataset::collect::collect_dataset`].

use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, Stage};
use crate::dataset::collect::{collect_dataset, CollectPlan, CollectSummary, EpisodeReport};
use crate::dataset::DatasetMeta;
use crate::progress::{Progress, ProgressMode};
use crate::task::BalanceEnv;

/// The dataset's file name in the run directory.
pub const DATASET_FILE: &str = "dataset.mcap";

/// `[collect]`: the off-line random-action dataset.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CollectConfig {
    /// Episodes to collect (the paper: 800). Default 200.
    pub episodes: usize,
    /// Control steps per episode before it is cut (truncated); an episode also ends at a
    /// fall. Default 250 (5 s at the 50 Hz control rate).
    pub steps_per_episode: usize,
    /// Discrete levels per action component, evenly spaced in [-0.1, 0.1] rad (the paper:
    /// 11). At least 2. Default 11.
    pub action_levels: usize,
    /// Stage whose platform the data is collected on (`uphill`, `downhill`, `rotating`).
    /// Default `uphill`.
    pub stage: Stage,
}

impl Default for CollectConfig {
    fn default() -> Self {
        CollectConfig {
            episodes: 200,
            steps_per_episode: 250,
            action_levels: 11,
            stage: Stage::Uphill,
        }
    }
}

impl CollectConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.episodes == 0 {
            return Err(ConfigError::invalid(
                "collect.episodes",
                "must be at least 1 (the paper collects 800)",
            ));
        }
        if u32::try_from(self.episodes).is_err() {
            return Err(ConfigError::invalid(
                "collect.episodes",
                format!("{} is more than {}", self.episodes, u32::MAX),
            ));
        }
        if self.steps_per_episode == 0 || u32::try_from(self.steps_per_episode).is_err() {
            return Err(ConfigError::invalid(
                "collect.steps_per_episode",
                format!(
                    "{} must be between 1 and {}",
                    self.steps_per_episode,
                    u32::MAX
                ),
            ));
        }
        if self.action_levels < 2 {
            return Err(ConfigError::invalid(
                "collect.action_levels",
                format!(
                    "{} must be at least 2 (the paper uses 11)",
                    self.action_levels
                ),
            ));
        }
        Ok(())
    }
}

/// Arguments of `naohrl collect` beyond the common ones.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Stage whose platform to collect on (overrides collect.stage).
    #[arg(long, value_enum)]
    pub stage: Option<Stage>,
    /// Episodes (overrides collect.episodes).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Step limit per episode (overrides collect.steps_per_episode).
    #[arg(long)]
    pub steps_per_episode: Option<usize>,
}

pub fn execute(ctx: &super::Ctx, args: &Args) -> anyhow::Result<()> {
    let mut config = ctx.config.clone();
    if let Some(stage) = args.stage {
        config.collect.stage = stage;
    }
    if let Some(n) = args.episodes {
        config.collect.episodes = n;
    }
    if let Some(n) = args.steps_per_episode {
        config.collect.steps_per_episode = n;
    }
    config.collect.validate()?;
    let c = &config.collect;
    let platform = config.stages.platform(c.stage);
    crate::artifact::ensure_dir(&ctx.run_dir)?;
    let path = ctx.path(DATASET_FILE);

    let plan = CollectPlan {
        root_seed: config.seed,
        episodes: c.episodes,
        steps_per_episode: c.steps_per_episode,
        action_levels: c.action_levels,
    };
    let meta = DatasetMeta::current(
        config.seed,
        c.stage.name(),
        &platform.to_string(),
        &config.to_toml(),
        c.action_levels,
        c.episodes,
        c.steps_per_episode,
    );
    ctx.log(format!(
        "collect: {} episodes of at most {} steps on {} ({platform}), {} action levels, \
         seed {}, {} threads -> {}",
        c.episodes,
        c.steps_per_episode,
        c.stage,
        c.action_levels,
        config.seed,
        ctx.threads,
        path.display()
    ));

    let progress = Progress::new("collect", "episodes", c.episodes as u64, ProgressMode::Auto);
    let transitions = AtomicU64::new(0);
    let falls = AtomicU64::new(0);
    let on_episode = |r: &EpisodeReport| {
        let t = transitions.fetch_add(u64::from(r.steps), Ordering::Relaxed) + u64::from(r.steps);
        let f = falls.fetch_add(u64::from(r.fell), Ordering::Relaxed) + u64::from(r.fell);
        progress.advance(1, || {
            format!("{:.0} transitions/s, {f} falls", progress.rate_per_s(t))
        });
    };
    let make_env = || BalanceEnv::new(&config.sim, &config.gait, &config.task, platform);
    let summary = ctx
        .pool()?
        .install(|| collect_dataset(make_env, &plan, &meta, &path, &on_episode))
        .with_context(|| format!("collect on the {} platform ({platform})", c.stage))?;
    let wall_s = progress.elapsed().as_secs_f64();
    progress.finish(&format!(
        "{} transitions, {} falls",
        summary.transitions, summary.falls
    ));
    report(ctx, &summary, c.steps_per_episode, wall_s, &path);
    Ok(())
}

fn report(
    ctx: &super::Ctx,
    s: &CollectSummary,
    steps_per_episode: usize,
    wall_s: f64,
    path: &std::path::Path,
) {
    let histogram = s.length_histogram(steps_per_episode, 10);
    let transitions_per_s = s.transitions as f64 / wall_s.max(1e-9);
    let value = serde_json::json!({
        "summary": "collect",
        "dataset": path.display().to_string(),
        "episodes": s.episodes,
        "transitions": s.transitions,
        "falls": s.falls,
        "truncations": s.truncations,
        "mean_episode_length": s.mean_episode_length,
        "episode_length_histogram": histogram
            .iter()
            .map(|(lo, hi, n)| serde_json::json!({"from": lo, "to": hi, "episodes": n}))
            .collect::<Vec<_>>(),
        "state_names": crate::task::layout::state_names(),
        "state_min": s.state_min,
        "state_max": s.state_max,
        "action_names": crate::task::layout::action_names(),
        "action_min": s.action_min,
        "action_max": s.action_max,
        "bytes": s.bytes,
        "bytes_per_100k_transitions": s.bytes as f64 * 1e5 / s.transitions.max(1) as f64,
        "wall_s": wall_s,
        "transitions_per_s": transitions_per_s,
        "threads": ctx.threads,
    });
    ctx.emit(&value, || {
        let mut text = format!(
            "collected {} episodes, {} transitions, {} falls, {} cut at the limit; mean \
             episode length {:.1} steps\n{} ({} bytes, {:.0} bytes per 100k transitions); \
             {wall_s:.1} s wall, {transitions_per_s:.0} transitions/s on {} threads\n\
             episode lengths (steps: episodes):",
            s.episodes,
            s.transitions,
            s.falls,
            s.truncations,
            s.mean_episode_length,
            path.display(),
            s.bytes,
            s.bytes as f64 * 1e5 / s.transitions.max(1) as f64,
            ctx.threads,
        );
        for (lo, hi, n) in &histogram {
            text.push_str(&format!("\n  {lo:>5}-{hi:<5} {n}"));
        }
        text.push_str("\nranges (min .. max):");
        let names = crate::task::layout::state_names()
            .into_iter()
            .zip(s.state_min.iter().zip(&s.state_max))
            .chain(
                crate::task::layout::action_names()
                    .into_iter()
                    .zip(s.action_min.iter().zip(&s.action_max)),
            );
        for (name, (lo, hi)) in names {
            text.push_str(&format!("\n  {name:<18} {lo:>10.4} .. {hi:<10.4}"));
        }
        text
    });
}
