//! naohrl collect: random discrete actions on the walking robot (docs/design.md section 3),
//! written to `<run dir>/dataset.mcap` by [`crate::collect::collect_dataset`].

use std::sync::atomic::{AtomicU64, Ordering};

use crate::artifact::DATASET_FILE;
use crate::collect::{collect_dataset, CollectSummary, EpisodeReport};
use crate::control::residual::{FeedbackResidual, ResidualSpec};
use crate::dataset::DatasetMeta;
use crate::progress::{Progress, ProgressMode};
use crate::task::Stage;
use anyhow::Context;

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
        config.collect.stage = crate::collect::CollectStages(vec![stage]);
    }
    if let Some(n) = args.episodes {
        config.collect.episodes = n;
    }
    if let Some(n) = args.steps_per_episode {
        config.collect.steps_per_episode = n;
    }
    config.collect.validate()?;
    let c = &config.collect;
    let platforms: Vec<_> = c
        .stage
        .0
        .iter()
        .map(|&s| config.stages.platform(s))
        .collect();
    let platform = platforms
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join(", ");
    ctx.begin_writing(&ctx.run_dir)?;
    crate::artifact::ensure_dir(&ctx.run_dir)?;
    let path = ctx.path(DATASET_FILE);

    let meta = DatasetMeta::current(
        config.seed,
        &c.stage.name(),
        &platform,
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
    let make_env = |slot: usize| config.env_spec().make(platforms[slot]);
    let baselines = match c.residual_on_feedback {
        false => None,
        true => Some(
            c.stage
                .0
                .iter()
                .map(|stage| {
                    ResidualSpec::from_config(&config.feedback, stage.name())
                        .map(|spec| FeedbackResidual::new(spec, &config.task))
                        .map_err(|e| {
                            super::UsageError::Invalid(format!(
                                "collect.residual_on_feedback: {e}; add them or set it to false"
                            ))
                        })
                })
                .collect::<Result<Vec<_>, _>>()?,
        ),
    };
    let summary = ctx
        .pool()?
        .install(|| {
            collect_dataset(
                make_env,
                config.seed,
                c,
                baselines.as_deref(),
                &meta,
                &path,
                &on_episode,
            )
        })
        .with_context(|| format!("collect on the {} platform ({platform})", c.stage))?;
    ctx.step_written(crate::pipeline::Step::Collect)?;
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
    let figures = Figures {
        summary: s,
        steps_per_episode,
        wall_s,
        path,
        threads: ctx.threads,
    };
    ctx.emit(&figures.json(), || figures.text());
}

/// The end-of-collect summary, as JSON and as text.
struct Figures<'a> {
    summary: &'a CollectSummary,
    steps_per_episode: usize,
    wall_s: f64,
    path: &'a std::path::Path,
    threads: usize,
}

impl Figures<'_> {
    fn transitions_per_s(&self) -> f64 {
        self.summary.transitions as f64 / self.wall_s.max(1e-9)
    }

    fn bytes_per_100k(&self) -> f64 {
        self.summary.bytes as f64 * 1e5 / self.summary.transitions.max(1) as f64
    }

    fn json(&self) -> serde_json::Value {
        let s = self.summary;
        serde_json::json!({
            "summary": "collect",
            "dataset": self.path.display().to_string(),
            "episodes": s.episodes,
            "transitions": s.transitions,
            "falls": s.falls,
            "truncations": s.truncations,
            "mean_episode_length": s.mean_episode_length,
            "episode_length_histogram": s
                .length_histogram(self.steps_per_episode, 10)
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
            "bytes_per_100k_transitions": self.bytes_per_100k(),
            "wall_s": self.wall_s,
            "transitions_per_s": self.transitions_per_s(),
            "threads": self.threads,
        })
    }

    fn text(&self) -> String {
        let s = self.summary;
        let mut text = format!(
            "collected {} episodes, {} transitions, {} falls, {} cut at the limit; mean \
             episode length {:.1} steps\n{} ({} bytes, {:.0} bytes per 100k transitions); \
             {:.1} s wall, {:.0} transitions/s on {} threads\nepisode lengths (steps: episodes):",
            s.episodes,
            s.transitions,
            s.falls,
            s.truncations,
            s.mean_episode_length,
            self.path.display(),
            s.bytes,
            self.bytes_per_100k(),
            self.wall_s,
            self.transitions_per_s(),
            self.threads,
        );
        for (lo, hi, n) in s.length_histogram(self.steps_per_episode, 10) {
            text.push_str(&format!("\n  {lo:>5}-{hi:<5} {n}"));
        }
        text.push_str("\nranges (min .. max):");
        let ranges = crate::task::layout::state_names()
            .into_iter()
            .zip(s.state_min.iter().zip(&s.state_max))
            .chain(
                crate::task::layout::action_names()
                    .into_iter()
                    .zip(s.action_min.iter().zip(&s.action_max)),
            );
        for (name, (lo, hi)) in ranges {
            text.push_str(&format!("\n  {name:<18} {lo:>10.4} .. {hi:<10.4}"));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::layout::{ACTION_DIM, STATE_DIM};

    #[test]
    fn the_summary_reports_every_figure_in_json_and_text() {
        let summary = CollectSummary {
            episodes: 4,
            transitions: 200,
            falls: 3,
            truncations: 1,
            mean_episode_length: 50.0,
            episode_lengths: vec![10, 20, 70, 100],
            state_min: vec![-1.0; STATE_DIM],
            state_max: vec![2.0; STATE_DIM],
            action_min: vec![-0.1; ACTION_DIM],
            action_max: vec![0.1; ACTION_DIM],
            bytes: 50_000,
        };
        let path = std::path::Path::new("runs/x/dataset.mcap");
        let f = Figures {
            summary: &summary,
            steps_per_episode: 100,
            wall_s: 2.0,
            path,
            threads: 2,
        };
        let json = f.json();
        assert_eq!(json["transitions_per_s"], 100.0);
        assert_eq!(json["bytes_per_100k_transitions"], 25_000_000.0);
        let histogram = json["episode_length_histogram"].as_array().unwrap();
        assert_eq!(histogram.len(), 10);
        let counted: u64 = histogram
            .iter()
            .map(|b| b["episodes"].as_u64().unwrap())
            .sum();
        assert_eq!(counted, 4);
        let text = f.text();
        for needle in [
            "4 episodes, 200 transitions, 3 falls, 1 cut",
            "mean episode length 50.0",
            "100 transitions/s on 2 threads",
            "cop_x_m",
            "d_RAnkleRoll_rad",
            "91-100   1",
        ] {
            assert!(text.contains(needle), "{needle:?} missing:\n{text}");
        }
    }
}
