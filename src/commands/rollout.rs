//! naohrl rollout: runs a controller on a platform and reports each episode (distance
//! walked, fell, mean single-support CoP error, walking velocity); optionally records the
//! first episode as MCAP for Foxglove (`--record`) and serves it live over the Foxglove
//! WebSocket protocol at real time (`--live`, `--speed`). Episodes run in parallel, each
//! with its own seed derived from the run seed, so results do not depend on `--threads`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;

use crate::commands::{Ctx, UsageError};
use crate::control::{
    run_episode, ControlError, Controller, ControllerSpec, LoadedController, StepObserver,
};
use crate::recording::live::LiveView;
use crate::recording::{EpisodeRecorder, SceneModel, Topics};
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
    /// Serve the (first) episode live to the Foxglove app over its WebSocket protocol on
    /// ADDR (default 127.0.0.1:8765; port 0 picks a free one). The episode starts when a
    /// client subscribes, runs at real time (see --speed), and the server stops with it.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<SocketAddr>,
    /// With --live: simulated seconds per wall-clock second (default 1: real time).
    #[arg(long, requires = "live", default_value_t = 1.0)]
    pub speed: f64,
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

/// Publishes every state of the episode on its topics (to the recording and the live
/// view, whichever are attached), held to the live view's clock if there is one.
pub struct Publisher<'a> {
    pub topics: &'a Topics,
    pub live: Option<&'a mut LiveView>,
}

impl Publisher<'_> {
    fn publish(&mut self, env: &BalanceEnv, info: &StepInfo) -> Result<(), ControlError> {
        if let Some(live) = self.live.as_deref_mut() {
            live.pace(info.time_s)
                .map_err(|e| ControlError::Observer(e.to_string()))?;
        }
        self.topics.publish(env, info);
        Ok(())
    }
}

impl StepObserver<BalanceEnv> for Publisher<'_> {
    fn on_reset(&mut self, env: &BalanceEnv) -> Result<(), ControlError> {
        if let Some(live) = self.live.as_deref_mut() {
            live.restart_clock();
        }
        self.publish(env, env.info())
    }

    fn on_step(&mut self, env: &BalanceEnv, info: &StepInfo) -> Result<(), ControlError> {
        self.publish(env, info)
    }
}

/// Runs one episode of `controller`, publishing it if asked.
pub fn controlled_episode(
    env: &mut BalanceEnv,
    controller: &mut dyn Controller,
    seed: u64,
    publisher: Option<&mut Publisher>,
) -> anyhow::Result<EpisodeReport> {
    let stats = match publisher {
        Some(p) => run_episode(env, controller, seed, usize::MAX, p)?,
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
            ControllerSpec::Hgp { .. } => "naohrl fit-hgp",
            ControllerSpec::Feedback(_) => "[feedback.gains.NAME] in the config",
            _ => "naohrl pretrain` or `naohrl train",
        };
        UsageError::controller_load(e, make_with).into()
    })
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let (platform, spec) = validate(args)?;
    let controller_seed = derive_seed(ctx.config.seed, &[stream::ROLLOUT, u64::MAX]);
    // Load the controller once (errors before any work); each episode gets a fresh copy
    // of its initial state, since the model-based controller adapts within an episode.
    let loaded = load_controller(ctx, &spec, controller_seed)?;
    // A recording that could not be written fails here, not after the episode.
    if let Some(path) = &args.record {
        check_writable(path)?;
    }
    // Build one env first so that config and model errors surface before any work.
    let mut first_env = ctx.make_env(platform)?;
    let first = first_episode(ctx, args, &mut first_env, &loaded)?;
    let rest = other_episodes(ctx, args, platform, &loaded)?;
    let mut reports = vec![first];
    for r in rest {
        reports.push(r?);
    }
    for (i, r) in reports.iter_mut().enumerate() {
        r.episode = i;
        r.controller = args.controller.clone();
        report_episode(ctx, r)?;
    }
    report_summary(ctx, args, platform, &reports);
    Ok(())
}

/// The episode seed.
fn seed_of(ctx: &Ctx, episode: usize) -> u64 {
    derive_seed(ctx.config.seed, &[stream::ROLLOUT, episode as u64])
}

/// The platform and controller of the arguments, checked.
fn validate(args: &Args) -> anyhow::Result<(PlatformSpec, ControllerSpec)> {
    let platform: PlatformSpec = args.platform.parse()?;
    if args.episodes == 0 {
        return Err(UsageError::Invalid("--episodes must be at least 1".into()).into());
    }
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(UsageError::Invalid(format!(
            "--speed {} must be a positive finite number (1 = real time)",
            args.speed
        ))
        .into());
    }
    let spec: ControllerSpec = args
        .controller
        .parse()
        .map_err(|e: ControlError| UsageError::Invalid(e.to_string()))?;
    Ok((platform, spec))
}

/// The pipeline step of a run directory whose output `path` is (a recording there would
/// overwrite it), with that directory.
fn step_output_at(path: &Path) -> Option<(String, PathBuf)> {
    let absolute = std::path::absolute(path).ok()?;
    for dir in absolute.ancestors().skip(1) {
        let stamps = dir.join(crate::artifact::STAMPS_DIR);
        let Ok(entries) = std::fs::read_dir(&stamps) else {
            continue;
        };
        let relative = absolute
            .strip_prefix(dir)
            .ok()?
            .to_string_lossy()
            .replace('\\', "/");
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(step) = name.strip_suffix(".json") else {
                continue;
            };
            if crate::stamp::read_stamp(dir, step)
                .is_some_and(|s| s.outputs.contains_key(&relative))
            {
                return Some((step.to_string(), dir.to_path_buf()));
            }
        }
    }
    None
}

/// Fails unless a file can be created in the directory of the recording `path`, and
/// `path` is no pipeline step's output (`--record <run dir>/dataset.mcap` used to
/// overwrite the run's dataset).
fn check_writable(path: &Path) -> anyhow::Result<()> {
    if let Some((step, dir)) = step_output_at(path) {
        return Err(UsageError::Invalid(format!(
            "--record {}: that is the output of step {step} of the run in {} (a recording \
             would overwrite it): record elsewhere",
            path.display(),
            dir.display()
        ))
        .into());
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .and_then(|()| tempfile::tempfile_in(dir).map(drop))
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot write the recording {}: {e} (choose another --record path)",
                path.display()
            )
        })
}

/// Episode 0, recorded (`--record`) and served live (`--live`) if asked.
fn first_episode(
    ctx: &Ctx,
    args: &Args,
    env: &mut BalanceEnv,
    loaded: &LoadedController,
) -> anyhow::Result<EpisodeReport> {
    let topics = match args.record.is_some() || args.live.is_some() {
        true => Some(Topics::new(SceneModel::load(&ctx.config.sim)?)?),
        false => None,
    };
    let recorder = match (&topics, &args.record) {
        (Some(topics), Some(_)) => Some(EpisodeRecorder::new(topics)?),
        _ => None,
    };
    let mut live = match (&topics, args.live) {
        (Some(topics), Some(addr)) => Some(start_live(ctx, topics, addr, args.speed)?),
        _ => None,
    };
    let first = (|| {
        if let Some(live) = &live {
            live.wait_for_client()?;
            ctx.log("client subscribed: running the episode");
        }
        let mut publisher = topics.as_ref().map(|topics| Publisher {
            topics,
            live: live.as_mut(),
        });
        controlled_episode(
            env,
            loaded.instantiate().as_mut(),
            seed_of(ctx, 0),
            publisher.as_mut(),
        )
    })();
    // The server stops with the episode, whether it ended, failed or was interrupted.
    if let Some(live) = live {
        live.stop();
    }
    let first = first?;
    if let (Some(rec), Some(path)) = (recorder, &args.record) {
        rec.finish(path)
            .with_context(|| format!("writing the recording {}", path.display()))?;
        ctx.log(format!("recorded episode 0 to {}", path.display()));
    }
    Ok(first)
}

/// The live view on `addr`, announced.
fn start_live(
    ctx: &Ctx,
    topics: &Topics,
    addr: SocketAddr,
    speed: f64,
) -> anyhow::Result<LiveView> {
    let live = LiveView::start(topics, addr, speed)?;
    ctx.log(format!(
        "live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket); \
         the episode starts when a client subscribes",
        live.addr()
    ));
    Ok(live)
}

/// Episodes 1.., in parallel, each on its own env and copy of the controller.
fn other_episodes(
    ctx: &Ctx,
    args: &Args,
    platform: PlatformSpec,
    loaded: &LoadedController,
) -> anyhow::Result<Vec<anyhow::Result<EpisodeReport>>> {
    let pool = ctx.pool()?;
    Ok(pool.install(|| {
        (1..args.episodes)
            .into_par_iter()
            .map(|episode| {
                let mut env = ctx.make_env(platform)?;
                let mut controller = loaded.instantiate();
                controlled_episode(&mut env, controller.as_mut(), seed_of(ctx, episode), None)
            })
            .collect()
    }))
}

fn report_episode(ctx: &Ctx, r: &EpisodeReport) -> anyhow::Result<()> {
    ctx.emit(&serde_json::to_value(r)?, || {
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
    Ok(())
}

fn report_summary(ctx: &Ctx, args: &Args, platform: PlatformSpec, reports: &[EpisodeReport]) {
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
}
