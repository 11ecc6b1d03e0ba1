//! naohrl rollout: runs a controller on a platform and reports each episode (distance
//! walked, fell, mean single-support CoP error, walking velocity); optionally records the
//! first episode as MCAP for Foxglove. Episodes run in parallel, each with its own seed
//! derived from the run seed, so results do not depend on `--threads`.

use std::path::PathBuf;

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use crate::commands::{Ctx, UsageError};
use crate::control::{
    run_episode, ControlError, Controller, ControllerSpec, LoadedController, StepObserver,
};
use crate::recording::EpisodeRecorder;
use crate::seeding::{derive_seed, stream};
use crate::sim::PlatformSpec;
use crate::task::{BalanceEnv, EpisodeEnd, StepInfo};

/// Arguments of `naohrl rollout`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// nominal, policy:FILE.safetensors or hgp:DIR.
    #[arg(long, default_value = "nominal")]
    pub controller: String,
    /// Platform spec: flat, pitch:7, sine-pitch:7@0.25, ...
    #[arg(long, default_value = "flat")]
    pub platform: String,
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Record the (first) episode to this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// One episode's result.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeReport {
    pub episode: usize,
    pub seed: u64,
    pub platform: String,
    pub controller: String,
    pub distance_m: f64,
    pub fell: bool,
    /// Why the episode ended: fall, end-of-platform or time-limit.
    pub end: EpisodeEnd,
    /// Mean CoP error over the single-support control steps (m); null without any.
    pub mean_ss_cop_error_m: Option<f64>,
    /// Distance over simulated time (m/s).
    pub velocity_m_s: f64,
    pub time_s: f64,
    pub steps: usize,
    pub total_reward: f64,
}

/// Builds the environment for `platform`; its errors are the config's (exit 2).
pub fn make_env(ctx: &Ctx, platform: PlatformSpec) -> anyhow::Result<BalanceEnv> {
    let c = &ctx.config;
    BalanceEnv::new(&c.sim, &c.gait, &c.task, platform)
        .map_err(|e| UsageError::Invalid(e.to_string()).into())
}

/// Feeds every state of the episode to the recorder.
struct RecordingObserver<'a>(&'a mut EpisodeRecorder);

impl StepObserver<BalanceEnv> for RecordingObserver<'_> {
    fn on_reset(&mut self, env: &BalanceEnv) -> Result<(), ControlError> {
        self.0
            .record(env, env.info())
            .map_err(|e| ControlError::Observer(e.to_string()))
    }

    fn on_step(&mut self, env: &BalanceEnv, info: &StepInfo) -> Result<(), ControlError> {
        self.0
            .record(env, info)
            .map_err(|e| ControlError::Observer(e.to_string()))
    }
}

/// Runs one episode of `controller`, recording it if asked.
pub fn controlled_episode(
    env: &mut BalanceEnv,
    controller: &mut dyn Controller,
    seed: u64,
    recorder: Option<&mut EpisodeRecorder>,
) -> anyhow::Result<EpisodeReport> {
    let stats = match recorder {
        Some(r) => run_episode(env, controller, seed, usize::MAX, &mut RecordingObserver(r))?,
        None => run_episode(env, controller, seed, usize::MAX, &mut ())?,
    };
    Ok(EpisodeReport {
        episode: 0,
        seed,
        platform: env.platform().to_string(),
        controller: controller.name(),
        distance_m: stats.distance_m,
        fell: stats.fell,
        end: env.end().unwrap_or(EpisodeEnd::TimeLimit),
        mean_ss_cop_error_m: stats.mean_ss_cop_error_m,
        velocity_m_s: stats.velocity_m_s,
        time_s: stats.time_s,
        steps: stats.steps,
        total_reward: stats.total_reward,
    })
}

/// Loads the controller named by `--controller`, checked against the task's dimensions.
fn load_controller(
    ctx: &Ctx,
    spec: &ControllerSpec,
    seed: u64,
) -> anyhow::Result<LoadedController> {
    LoadedController::load(spec, seed, &ctx.config.feedback, &ctx.config.task).map_err(|e| {
        let make_with = match spec {
            ControllerSpec::Hgp(_) => "naohrl fit-hgp",
            ControllerSpec::Feedback(_) => "[feedback.gains.NAME] in the config",
            _ => "naohrl pretrain` or `naohrl train",
        };
        UsageError::controller_load(e, make_with).into()
    })
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let platform: PlatformSpec = args.platform.parse()?;
    if args.episodes == 0 {
        return Err(UsageError::Invalid("--episodes must be at least 1".into()).into());
    }
    let spec: ControllerSpec = args
        .controller
        .parse()
        .map_err(|e: ControlError| UsageError::Invalid(e.to_string()))?;
    let controller_seed = derive_seed(ctx.config.seed, &[stream::ROLLOUT, u64::MAX]);
    // Load the controller once (errors before any work); each episode gets a fresh copy
    // of its initial state, since the model-based controller adapts within an episode.
    let loaded = load_controller(ctx, &spec, controller_seed)?;
    // A recording that could not be written fails here, not after the episode.
    if let Some(path) = &args.record {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        std::fs::create_dir_all(dir)
            .and_then(|()| tempfile::tempfile_in(dir).map(drop))
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot write the recording {}: {e} (choose another --record path)",
                    path.display()
                )
            })?;
    }
    // Build one env first so that config and model errors surface before any work.
    let mut first_env = make_env(ctx, platform)?;
    let seed_of = |episode: usize| derive_seed(ctx.config.seed, &[stream::ROLLOUT, episode as u64]);
    let mut recorder = match &args.record {
        Some(_) => Some(EpisodeRecorder::new()?),
        None => None,
    };
    let first = controlled_episode(
        &mut first_env,
        loaded.instantiate().as_mut(),
        seed_of(0),
        recorder.as_mut(),
    )?;
    if let (Some(rec), Some(path)) = (recorder, &args.record) {
        rec.finish(path)
            .with_context(|| format!("writing the recording {}", path.display()))?;
        ctx.log(format!("recorded episode 0 to {}", path.display()));
    }
    let pool = ctx.pool()?;
    let rest: Vec<anyhow::Result<EpisodeReport>> = pool.install(|| {
        (1..args.episodes)
            .into_par_iter()
            .map(|episode| {
                let mut env = make_env(ctx, platform)?;
                let mut controller = loaded.instantiate();
                controlled_episode(&mut env, controller.as_mut(), seed_of(episode), None)
            })
            .collect()
    });
    let mut reports = vec![first];
    for r in rest {
        reports.push(r?);
    }
    for (i, r) in reports.iter_mut().enumerate() {
        r.episode = i;
        r.controller = args.controller.clone();
        ctx.emit(&serde_json::to_value(&*r)?, || {
            format!(
                "episode {:>3}  {}  distance {:.3} m  {}  mean SS CoP error {}  velocity {:.4} m/s  ({:.1} s)",
                r.episode,
                r.platform,
                r.distance_m,
                match r.end {
                    EpisodeEnd::Fall => "FELL",
                    EpisodeEnd::EndOfPlatform => "end of platform",
                    EpisodeEnd::TimeLimit => "time limit",
                },
                r.mean_ss_cop_error_m
                    .map_or("n/a (no single support)".into(), |e| format!("{:.2} cm", 100.0 * e)),
                r.velocity_m_s,
                r.time_s
            )
        });
    }
    let n = reports.len() as f64;
    let mean = |f: &dyn Fn(&EpisodeReport) -> f64| reports.iter().map(f).sum::<f64>() / n;
    let falls = reports.iter().filter(|r| r.fell).count();
    let ss_errors: Vec<f64> = reports
        .iter()
        .filter_map(|r| r.mean_ss_cop_error_m)
        .collect();
    let mean_ss_error =
        (!ss_errors.is_empty()).then(|| ss_errors.iter().sum::<f64>() / ss_errors.len() as f64);
    let summary = serde_json::json!({
        "summary": true,
        "controller": args.controller,
        "platform": platform.to_string(),
        "episodes": reports.len(),
        "falls": falls,
        "mean_distance_m": mean(&|r| r.distance_m),
        "mean_ss_cop_error_m": mean_ss_error,
        "mean_velocity_m_s": mean(&|r| r.velocity_m_s),
    });
    ctx.emit(&summary, || {
        format!(
            "{} on {}: {} episodes, {} falls, mean distance {:.3} m, mean SS CoP error {}, mean velocity {:.4} m/s",
            args.controller,
            platform,
            reports.len(),
            falls,
            mean(&|r| r.distance_m),
            mean_ss_error.map_or("n/a".into(), |e| format!("{:.2} cm", 100.0 * e)),
            mean(&|r| r.velocity_m_s)
        )
    });
    Ok(())
}
