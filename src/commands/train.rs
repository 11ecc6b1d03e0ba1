//! naohrl train: one method on one stage for K episodes × T trials, trials in parallel
//! (library side and definitions: [`crate::train`]).
//!
//! Writes `<run dir>/train/<stage>/<method>/`: `episodes.csv`, `evaluations.csv` (the
//! greedy evaluations), `learning_curve.svg` (this method), `cop_first_last.csv` and `.svg` (trial 0), `policy.safetensors` (trial 0) and
//! `policy_trial{k}.safetensors` (DDPG methods), `checkpoint/trial{k}.safetensors`; and at the
//! stage level `learning_curve.svg`, `table1.csv`, `table1.md` over every method found there.
//!
//! With `--shard I/N` ([`crate::shard`]) it runs only trials k with k mod N = I − 1 and
//! writes their per-trial files (checkpoints, `policy_trial{k}`, and for trial 0
//! `policy.safetensors` and `cop_first_last.*`) where the unsharded run does, plus
//! `shards/shard-I-of-N/` (`episodes.csv` of its trials, `manifest.json`); `naohrl merge`
//! then writes the method's and the stage's outputs with [`crate::train::outputs::write_method_outputs`] and
//! [`crate::train::outputs::write_stage_outputs`], as an unsharded run does.

use std::sync::Mutex;

use super::rollout::Publisher;
use super::{Ctx, UsageError};
use crate::progress::{Progress, ProgressMode};
use crate::recording::live::LiveView;
use crate::recording::topics::Topics;
use crate::shard::ShardSpec;
use crate::train::record::EpisodeRecord;
use crate::train::{JobRecords, Method, PlannedJob, ShardConfig, TrainError, TrainJob};

/// Arguments of `naohrl train`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Stage to train on.
    #[arg(long, value_enum)]
    pub stage: Option<crate::task::Stage>,
    /// Method: hrl, model-based, ddpg, feedback or nominal.
    #[arg(long)]
    pub method: Option<String>,
    /// Episodes per trial (overrides train.episodes_<stage>).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Independent trials (overrides train.trials).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Continue from the last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Testing resume: stop every trial once this many episodes are done, without a
    /// checkpoint beyond the last regular one, as an interrupted run would.
    #[arg(long, hide = true)]
    pub interrupt_after: Option<usize>,
    /// Run only shard I of N of the trials (trial k is shard k mod N + 1); combine the
    /// shards with `naohrl merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::shard::ShardSpec>,
    /// Serve trial 0's training episodes live to the Foxglove app (every --live-every-th,
    /// at --speed) over its WebSocket protocol on ADDR (default 127.0.0.1:8765; port 0
    /// picks a free one). Watching changes nothing in the results; Ctrl-C stops training
    /// (continue with --resume).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<std::net::SocketAddr>,
    /// With --live: show every this many training episodes (default 10).
    #[arg(long, requires = "live", default_value_t = 10)]
    pub live_every: usize,
    /// With --live: simulated seconds per wall-clock second of the shown episodes (default
    /// 1: real time).
    #[arg(long, requires = "live", default_value_t = 1.0)]
    pub speed: f64,
}

fn usage(message: String) -> anyhow::Error {
    UsageError::Invalid(message).into()
}

/// The command's error for `e`: the user's (exit status 2) where [`TrainError::is_usage`]
/// says so, each failed trial named as the context of its error.
fn train_error(e: TrainError) -> anyhow::Error {
    match e {
        TrainError::Trial {
            method,
            stage,
            trial,
            source,
        } => train_error(*source).context(format!("{method} on {stage}, trial {trial}")),
        TrainError::MissingArtifact { path, make_with } => UsageError::MissingArtifact {
            path,
            make_with: make_with.to_string(),
        }
        .into(),
        TrainError::ModelBased(e) => UsageError::controller_load(e, "naohrl fit-hgp").into(),
        e if e.is_usage() => usage(e.to_string()),
        e => e.into(),
    }
}

/// The job `args` ask for, checked.
fn job<'a>(ctx: &'a Ctx, args: &Args) -> anyhow::Result<TrainJob<'a>> {
    let stage = args
        .stage
        .ok_or_else(|| usage("--stage is required (uphill, downhill or rotating)".into()))?;
    let method: Method = args
        .method
        .as_deref()
        .ok_or_else(|| {
            usage("--method is required (hrl, model-based, ddpg, feedback or nominal)".into())
        })?
        .parse()
        .map_err(|e: crate::train::UnknownMethod| usage(e.to_string()))?;
    let c = &ctx.config;
    let episodes = args.episodes.unwrap_or(c.train.episodes(stage));
    let trials = args.trials.unwrap_or(c.train.trials);
    if episodes == 0 || trials == 0 {
        return Err(usage("--episodes and --trials must be at least 1".into()));
    }
    Ok(TrainJob {
        train: &c.train,
        ddpg: &c.ddpg,
        feedback: &c.feedback,
        env: c.env_spec(),
        seed: c.seed,
        stage,
        platform: c.stages.platform(stage),
        method,
        episodes,
        trials,
        shard: args.shard,
        resume: args.resume,
        interrupt_after: args.interrupt_after,
        run_dir: &ctx.run_dir,
    })
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let job = job(ctx, args)?;
    if job.method.is_ddpg() {
        let agents = (0..job.trials)
            .filter(|&k| job.shard.is_none_or(|s| s.owns(k)))
            .count();
        super::check_memory(&ctx.config, super::Networks::Agents(agents))?;
    }
    let planned = job.plan().map_err(train_error)?;
    ctx.begin_writing(&ctx.run_dir)?;
    planned.make_dirs()?;
    let shard_note = args.shard.map_or(String::new(), |s| {
        format!(", shard {s} ({} of the trials)", planned.plans().len())
    });
    ctx.log(format!(
        "train: {} on {} ({}), {} trials × {} episodes, step cap {}, seed {}, {} threads{}\
         {shard_note} -> {}",
        job.method,
        job.stage,
        job.platform,
        job.trials,
        job.episodes,
        job.train.max_steps_per_episode,
        job.seed,
        ctx.threads,
        if args.resume { ", resuming" } else { "" },
        job.method_dir().display()
    ));
    let started = std::time::Instant::now();
    let progress = Progress::new(
        "train",
        "episodes",
        (planned.plans().len() * job.episodes) as u64,
        ProgressMode::Auto,
    );
    let on_episode = |r: &EpisodeRecord| {
        if ctx.json {
            let mut v = serde_json::to_value(r).expect("record serialises");
            v["stage"] = job.stage.name().into();
            v["method"] = job.method.name().into();
            ctx.print(v);
        }
    };
    let live = start_live_view(ctx, args)?;
    let pool = ctx.pool()?;
    let outcomes = run_trials(
        &planned,
        &pool,
        &progress,
        &on_episode,
        live,
        args.live_every,
    );
    let outcomes = outcomes.map_err(train_error)?;
    if outcomes.iter().any(|o| o.interrupted) {
        progress.finish("interrupted");
        anyhow::bail!(
            "interrupted after {} episodes (--interrupt-after): continue with --resume",
            args.interrupt_after.unwrap_or(0)
        );
    }
    progress.finish("done");
    planned.write_trial_outputs(&outcomes)?;
    let records = JobRecords::of(&outcomes);
    let finished = match args.shard {
        Some(shard) => {
            let wall_time_s = started.elapsed().as_secs_f64();
            finish_shard(ctx, &job, &planned, shard, &records, wall_time_s)
        }
        None => finish(ctx, &job, &planned, &records),
    };
    ctx.step_written(crate::pipeline::Step::Train(job.stage))?;
    finished
}

/// The live view `--live` asks for, with the topics it shows.
fn start_live_view(ctx: &Ctx, args: &Args) -> anyhow::Result<Option<(Topics, LiveView)>> {
    if args.live.is_some()
        && (args.live_every == 0 || !(args.speed > 0.0 && args.speed.is_finite()))
    {
        return Err(usage(
            "--live-every must be at least 1 and --speed a number > 0".into(),
        ));
    }
    let Some(addr) = args.live else {
        return Ok(None);
    };
    let topics = Topics::new(crate::recording::scene::SceneModel::load(&ctx.config.sim)?)?;
    let view = LiveView::start(&topics, addr, args.speed)?;
    ctx.log(format!(
        "live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket): trial                  0, every {} episodes",
        view.addr(),
        args.live_every
    ));
    Ok(Some((topics, view)))
}

/// Runs the planned trials, trial 0 shown on the live view if there is one; the view
/// stops once every trial has.
fn run_trials(
    planned: &PlannedJob,
    pool: &rayon::ThreadPool,
    progress: &Progress,
    on_episode: &(dyn Fn(&EpisodeRecord) + Sync),
    live: Option<(Topics, LiveView)>,
    every: usize,
) -> Result<Vec<crate::train::trial::TrialOutcome>, TrainError> {
    let Some((topics, mut view)) = live else {
        return planned.run(pool, progress, on_episode, None);
    };
    let outcomes = {
        let publisher = Mutex::new(Publisher {
            topics: &topics,
            live: Some(&mut view),
        });
        let watch = crate::train::TrialZeroWatch {
            every,
            observer: &publisher,
        };
        planned.run(pool, progress, on_episode, Some(watch))
    };
    view.stop();
    outcomes
}

/// The method's and the stage's outputs of an unsharded run, and its summary.
fn finish(
    ctx: &Ctx,
    job: &TrainJob,
    planned: &PlannedJob,
    records: &JobRecords,
) -> anyhow::Result<()> {
    let rows = planned.write_outputs(records)?;
    let (stage, method, out) = (job.stage, job.method, job.method_dir());
    let (trials, episodes) = (job.trials, job.episodes);
    let row = rows.iter().find(|r| r.method == method.name());
    let mut summary = serde_json::json!({
        "summary": true, "stage": stage.name(), "method": method.name(), "trials": trials,
        "episodes": episodes, "output": out.display().to_string(),
    });
    if let Some(row) = row {
        summary["table1"] = serde_json::to_value(row)?;
    }
    ctx.emit(&summary, || {
        let err = row
            .and_then(|r| r.steady_state_error_m)
            .map_or("–".into(), |e| format!("{e:.4} m"));
        format!(
            "{method} on {stage}: {trials} trials × {episodes} episodes, steady-state CoP \
             error {err}; outputs in {}",
            out.display()
        )
    });
    Ok(())
}

/// A shard's own files (its manifest holds the effective config) and its summary.
fn finish_shard(
    ctx: &Ctx,
    job: &TrainJob,
    planned: &PlannedJob,
    shard: ShardSpec,
    records: &JobRecords,
    wall_time_s: f64,
) -> anyhow::Result<()> {
    let (stage, method, trials, episodes) = (job.stage, job.method, job.trials, job.episodes);
    let (config, hash) =
        crate::pipeline::effective::train(&ctx.config, stage, method, episodes, trials);
    let config = ShardConfig {
        toml: config.to_toml(),
        hash,
    };
    let (dir, done) = planned.write_shard(shard, records, config, wall_time_s)?;
    let summary = serde_json::json!({
        "summary": true, "stage": stage.name(), "method": method.name(), "trials": trials,
        "episodes": episodes, "shard": shard.to_string(), "trials_done": done,
        "output": dir.display().to_string(),
    });
    ctx.emit(&summary, || {
        format!(
            "{method} on {stage}: shard {shard}, {done} of {trials} trials × {episodes} \
             episodes in {}; combine the shards with `naohrl merge {}`",
            dir.display(),
            ctx.run_dir.display()
        )
    });
    Ok(())
}
