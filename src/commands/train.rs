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

use std::path::Path;

use anyhow::Context;
use rayon::prelude::*;

use super::{Ctx, UsageError};
use crate::artifact::{EVALUATIONS_FILE, PRETRAINED_ACTOR_FILE};
use crate::control::inputs::LearnerInputs;
use crate::control::{Controller, ControllerSpec, LoadedController};
use crate::nn::{Actor, Normalizer};
use crate::progress::{Progress, ProgressMode};
use crate::rl::Ddpg;
use crate::seeding::{derive_seed, rng_for, stream};
use crate::task::Stage;
use crate::task::{BalanceEnv, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};
use crate::train::record::{
    write_cop_csv, write_episodes_csv, write_evaluations_csv, EpisodeRecord, EvalRecord,
};
use crate::train::trial::{
    read_checkpoint, run_trial, DdpgController, EvalPlan, TrialController, TrialPlan, TrialState,
    STREAM_AGENT,
};
use crate::train::{figures, Method};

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

/// The model-based controller of `fit-hgp` (`<run dir>/hgp/`), seeded per trial.
pub fn make_model_based_controller(
    ctx: &Ctx,
    hgp_dir: &Path,
    seed: u64,
) -> anyhow::Result<Box<dyn Controller>> {
    let spec = ControllerSpec::Hgp(hgp_dir.to_path_buf());
    let loaded = LoadedController::load(&spec, seed, &ctx.config.feedback, &ctx.config.task)
        .map_err(|e| UsageError::controller_load(e, "naohrl fit-hgp"))?;
    Ok(loaded.instantiate())
}

/// Observation scaling of a DDPG agent without a pretrained actor: CoP about 0 with a 2 cm
/// scale, joints about the gait's standing posture with a 0.1 rad scale, then the extras'
/// fixed scales (`control::inputs`).
pub fn default_normalizer(
    env: &BalanceEnv,
    inputs: &LearnerInputs,
) -> anyhow::Result<Normalizer<f32>> {
    let mut mean = vec![0.0; STATE_DIM];
    mean[2..].copy_from_slice(env.gait_targets());
    let mut std = vec![0.1; STATE_DIM];
    std[0] = 0.02;
    std[1] = 0.02;
    let (extra_mean, extra_std) = inputs.extra_scale();
    mean.extend(extra_mean);
    std.extend(extra_std);
    Ok(Normalizer::new(&mean, &std)?)
}

/// Stores every transition of `t` in the agent's replay buffer (in dataset order; the
/// buffer keeps the newest when it is smaller).
pub fn prefill_replay(
    agent: &mut Ddpg,
    t: &crate::dataset::Transitions,
) -> Result<(), crate::rl::RlError> {
    for i in 0..t.len() {
        agent.store(
            t.state(i),
            t.action(i),
            t.rewards[i],
            t.next_state(i),
            t.terminated[i],
        )?;
    }
    Ok(())
}

/// The evaluation plan of trial `trial` on `stage`: its seeds depend on the stage, the
/// trial index and the episode index only, so every method meets the same episodes.
pub fn eval_plan(c: &crate::config::Config, stage: Stage, trial: usize) -> EvalPlan {
    EvalPlan {
        every: c.train.eval_every,
        seeds: eval_plan_seeds(c, stage, trial, c.train.eval_episodes),
    }
}

/// The first `n` evaluation seeds of trial `trial` on `stage`.
pub fn eval_plan_seeds(
    c: &crate::config::Config,
    stage: Stage,
    trial: usize,
    n: usize,
) -> Vec<u64> {
    let stage_index = Stage::ALL.iter().position(|&s| s == stage).unwrap_or(0) as u64;
    (0..n)
        .map(|j| derive_seed(c.seed, &[stream::EVAL, stage_index, trial as u64, j as u64]))
        .collect()
}

/// A hash of everything a trial's results depend on (so `--resume` refuses a checkpoint of
/// another config).
fn fingerprint(ctx: &Ctx, stage: Stage, method: Method, max_steps: usize) -> String {
    let c = &ctx.config;
    let mut text = serde_json::json!({
        "stage": stage.name(), "method": method.name(), "seed": c.seed,
        "platform": c.stages.platform(stage).to_string(), "sim": c.sim, "gait": c.gait,
        "task": c.task, "ddpg": c.ddpg, "max_steps": max_steps,
        "cop_samples": c.train.cop_samples_per_foot, "hrl_random_steps": c.train.hrl_random_steps,
        "hrl_prefill_replay": c.train.hrl_prefill_replay,
        "feedback": c.feedback, "eval_every": c.train.eval_every,
        "eval_episodes": c.train.eval_episodes,
    });
    // Only when set, so that the fingerprints of configs without extras stay as they were.
    if !c.train.observation_extras.is_empty() {
        text["observation_extras"] = c.train.learner_inputs().to_meta().into();
    }
    crate::stamp::hash_parts(&[text.to_string()])
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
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
    let max_steps = match c.train.max_steps_per_episode {
        0 => usize::MAX,
        n => n,
    };
    let platform = c.stages.platform(stage);
    let stage_dir = ctx.path("train").join(stage.name());
    let out = stage_dir.join(method.name());

    // Everything the trials need, checked before any work starts.
    let probe = ctx.make_env(platform)?;
    let mut ddpg_config = c.ddpg.clone();
    let pretrained = match method {
        Method::Hrl => {
            let path = ctx.require(PRETRAINED_ACTOR_FILE, "naohrl pretrain")?;
            let actor =
                Actor::load(&path, STATE_DIM, ACTION_DIM, ACTION_BOUND_RAD).map_err(|e| {
                    usage(format!(
                        "{e}: the balance task has a {STATE_DIM}-d state and a {ACTION_DIM}-d \
                         action bounded by {ACTION_BOUND_RAD}; rerun `naohrl pretrain`"
                    ))
                })?;
            let (got, want) = (actor.action_bound(), c.ddpg.action_bound_rad);
            if ((got - want) / want).abs() > 1e-6 {
                return Err(usage(format!(
                    "{}: the pretrained actor is bounded by {got} rad, ddpg.action_bound_rad \
                     is {want}; rerun `naohrl pretrain` with this config",
                    path.display()
                )));
            }
            ddpg_config.random_steps = c.train.hrl_random_steps;
            let (mean, std) = c.train.learner_inputs().extra_scale();
            let actor = if mean.is_empty() {
                actor
            } else {
                actor
                    .with_extra_inputs(&mean, &std)
                    .map_err(|e| usage(format!("cannot extend the pretrained actor: {e}")))?
            };
            Some(actor)
        }
        _ => None,
    };
    let prefill =
        match method {
            Method::Hrl if c.train.hrl_prefill_replay => {
                let path = ctx.require(crate::artifact::DATASET_FILE, "naohrl collect")?;
                Some(crate::dataset::read_transitions(&path).map_err(|e| {
                    usage(format!("{}: {e} (rerun `naohrl collect`)", path.display()))
                })?)
            }
            _ => None,
        };
    let new_agent = |seed: u64| -> anyhow::Result<Ddpg> {
        let rng = rng_for(seed, &[STREAM_AGENT]);
        let agent = match &pretrained {
            Some(actor) => Ddpg::with_actor(ddpg_config.clone(), actor.clone(), rng),
            None => Ddpg::new(
                ddpg_config.clone(),
                default_normalizer(&probe, &c.train.learner_inputs())?,
                ACTION_DIM,
                ddpg_config.action_bound_rad,
                rng,
            ),
        };
        let mut agent = agent.map_err(|e| match &pretrained {
            Some(_) => usage(format!(
                "cannot start hrl from {}: {e} (rerun `naohrl pretrain` with this config)",
                ctx.path(PRETRAINED_ACTOR_FILE).display()
            )),
            None => usage(format!("cannot set up DDPG for {method}: {e}")),
        })?;
        if let Some(t) = &prefill {
            prefill_replay(&mut agent, t)
                .map_err(|e| usage(format!("cannot prefill the replay buffer: {e}")))?;
        }
        Ok(agent)
    };
    let hgp_dir = ctx.path(crate::artifact::HGP_DIR);
    let new_controller = |seed: u64| -> anyhow::Result<TrialController> {
        Ok(match method {
            Method::Hrl | Method::Ddpg => TrialController::Ddpg(Box::new(DdpgController::new(
                method.name(),
                new_agent(seed)?,
                c.train.learner_inputs(),
            ))),
            Method::Nominal => TrialController::Other(LoadedController::Nominal.instantiate()),
            Method::Feedback => {
                let spec = ControllerSpec::Feedback(stage.name().to_string());
                let loaded = LoadedController::load(&spec, seed, &c.feedback, &c.task)
                    .map_err(|e| usage(format!("{e} (set [feedback.gains.{stage}])")))?;
                TrialController::Other(loaded.instantiate())
            }
            Method::ModelBased => {
                TrialController::Other(make_model_based_controller(ctx, &hgp_dir, seed)?)
            }
        })
    };
    if method == Method::ModelBased {
        ctx.require(crate::artifact::HGP_DIR, "naohrl fit-hgp")?;
    }
    new_controller(0)?; // fails early on a bad setup
    crate::artifact::ensure_dir(&out.join("checkpoint"))?;

    let stage_index = Stage::ALL.iter().position(|&s| s == stage).unwrap_or(0) as u64;
    let fingerprint = fingerprint(ctx, stage, method, max_steps);
    let plans: Vec<TrialPlan> = (0..trials)
        .filter(|&k| args.shard.is_none_or(|s| s.owns(k)))
        .map(|k| TrialPlan {
            trial: k,
            seed: derive_seed(
                c.seed,
                &[stream::TRAIN, stage_index, method.seed_index(), k as u64],
            ),
            episodes,
            max_steps,
            checkpoint_interval: c.train.checkpoint_interval,
            checkpoint_path: out.join("checkpoint").join(format!("trial{k}.safetensors")),
            fingerprint: fingerprint.clone(),
            cop_samples_per_foot: c.train.cop_samples_per_foot,
            eval: eval_plan(c, stage, k),
            interrupt_after: args.interrupt_after,
        })
        .collect();
    let shard_note = args.shard.map_or(String::new(), |s| {
        format!(", shard {s} ({} of the trials)", plans.len())
    });
    ctx.log(format!(
        "train: {method} on {stage} ({platform}), {trials} trials × {episodes} episodes, \
         step cap {}, seed {}, {} threads{}{shard_note} -> {}",
        c.train.max_steps_per_episode,
        c.seed,
        ctx.threads,
        if args.resume { ", resuming" } else { "" },
        out.display()
    ));
    let started = std::time::Instant::now();

    let progress = Progress::new(
        "train",
        "episodes",
        (plans.len() * episodes) as u64,
        ProgressMode::Auto,
    );
    let on_episode = |r: &crate::train::record::EpisodeRecord| {
        if ctx.json {
            let mut v = serde_json::to_value(r).expect("record serialises");
            v["stage"] = stage.name().into();
            v["method"] = method.name().into();
            println!("{v}");
        }
        progress.advance(1, || format!("trial {} episode {}", r.trial, r.episode + 1));
    };
    if args.live.is_some()
        && (args.live_every == 0 || !(args.speed > 0.0 && args.speed.is_finite()))
    {
        return Err(usage(
            "--live-every must be at least 1 and --speed a number > 0".into(),
        ));
    }
    let topics = match args.live {
        Some(_) => Some(crate::recording::topics::Topics::new(
            crate::recording::scene::SceneModel::load(&c.sim)?,
        )?),
        None => None,
    };
    let live = match (&topics, args.live) {
        (Some(topics), Some(addr)) => {
            let view = crate::recording::live::LiveView::start(topics, addr, args.speed)?;
            ctx.log(format!(
                "live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket): trial                  0, every {} episodes",
                view.addr(),
                args.live_every
            ));
            Some(std::sync::Mutex::new(view))
        }
        _ => None,
    };
    let run_one = |plan: &TrialPlan| -> anyhow::Result<_> {
        let mut env = ctx.make_env(platform)?;
        let resumed = if args.resume && plan.checkpoint_path.exists() {
            Some(read_checkpoint(&plan.checkpoint_path, plan).map_err(|e| usage(e.to_string()))?)
        } else {
            None
        };
        let (state, controller) = match resumed {
            Some((state, Some(agent))) if method.is_ddpg() => (
                state,
                TrialController::Ddpg(Box::new(DdpgController::new(
                    method.name(),
                    agent,
                    c.train.learner_inputs(),
                ))),
            ),
            Some((state, None)) if !method.is_ddpg() => (state, new_controller(plan.seed)?),
            Some(_) => {
                return Err(usage(format!(
                    "{}: agent missing",
                    plan.checkpoint_path.display()
                )))
            }
            None => (TrialState::default(), new_controller(plan.seed)?),
        };
        progress.advance(state.episodes_done() as u64, String::new);
        let watched = match (&topics, &live) {
            (Some(topics), Some(view)) if plan.trial == 0 => Some((topics, view)),
            _ => None,
        };
        match watched {
            Some((topics, view)) => {
                let mut view = view.lock().expect("only trial 0 uses the live view");
                let mut publisher = super::rollout::Publisher {
                    topics,
                    live: Some(&mut view),
                };
                let watch = crate::train::trial::EpisodeWatch {
                    every: args.live_every,
                    observer: &mut publisher,
                };
                crate::train::trial::run_trial_watched(
                    &mut env,
                    state,
                    controller,
                    plan,
                    &on_episode,
                    Some(watch),
                )
            }
            None => run_trial(&mut env, state, controller, plan, &on_episode),
        }
        .with_context(|| format!("{method} on {stage}, trial {}", plan.trial))
    };
    let pool = ctx.pool()?;
    let outcomes = pool
        .install(|| plans.par_iter().map(run_one).collect::<Vec<_>>())
        .into_iter()
        .collect::<Vec<_>>();
    if let Some(view) = live {
        view.into_inner().expect("trials are done").stop();
    }
    let outcomes = outcomes.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    if outcomes.iter().any(|o| o.interrupted) {
        progress.finish("interrupted");
        anyhow::bail!(
            "interrupted after {} episodes (--interrupt-after): continue with --resume",
            args.interrupt_after.unwrap_or(0)
        );
    }
    progress.finish("done");

    for (plan, o) in plans.iter().zip(&outcomes) {
        write_trial_outputs(ctx, &out, stage, method, episodes, plan.trial, o)?;
    }
    let records: Vec<_> = outcomes
        .iter()
        .flat_map(|o| o.state.records.clone())
        .collect();
    let evaluations: Vec<_> = outcomes
        .iter()
        .flat_map(|o| o.state.evaluations.clone())
        .collect();
    if let Some(shard) = args.shard {
        return finish_shard(
            ctx,
            args,
            shard,
            &out,
            (records, evaluations),
            started.elapsed().as_secs_f64(),
        );
    }
    let _ = std::fs::remove_dir_all(out.join(crate::shard::SHARDS_DIR)); // superseded
    crate::train::outputs::write_method_outputs(
        &out,
        stage,
        method,
        trials,
        &records,
        &evaluations,
    )?;
    let rows =
        crate::train::outputs::write_stage_outputs(&stage_dir, stage, c.train.settle_tolerance)?;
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

/// What trial `trial` leaves in the method's directory `out`: `policy_trial{k}` (DDPG
/// methods) and, for trial 0, `policy.safetensors` and `cop_first_last.csv`/`.svg`.
fn write_trial_outputs(
    ctx: &Ctx,
    out: &Path,
    stage: Stage,
    method: Method,
    episodes: usize,
    trial: usize,
    outcome: &crate::train::trial::TrialOutcome,
) -> anyhow::Result<()> {
    if trial == 0 {
        let t0 = &outcome.state;
        let (first, last) = ((0, &t0.first_cop[..]), (episodes - 1, &t0.last_cop[..]));
        write_cop_csv(&out.join("cop_first_last.csv"), first, last)?;
        if !t0.first_cop.is_empty() || !t0.last_cop.is_empty() {
            let title =
                format!("{stage}, {method}, trial 0: CoP samples of the first and last episode");
            figures::cop_first_last(
                &out.join("cop_first_last.svg"),
                &title,
                first,
                last,
                ctx.config.task.desired_cop_offset_m,
            )?;
        }
    }
    if let Some(agent) = outcome.controller.agent() {
        let meta = [
            ("stage", stage.name().to_string()),
            ("method", method.name().to_string()),
            ("trial", trial.to_string()),
            ("episodes", episodes.to_string()),
            (
                crate::control::inputs::EXTRAS_META,
                ctx.config.train.learner_inputs().to_meta(),
            ),
        ];
        agent
            .actor()
            .save(&out.join(format!("policy_trial{trial}.safetensors")), &meta)?;
        if trial == 0 {
            agent.actor().save(&out.join("policy.safetensors"), &meta)?;
        }
    }
    Ok(())
}

/// A shard's own files: its trials' records and, last, its manifest.
fn finish_shard(
    ctx: &Ctx,
    args: &Args,
    shard: crate::shard::ShardSpec,
    out: &Path,
    (records, evaluations): (Vec<EpisodeRecord>, Vec<EvalRecord>),
    wall_time_s: f64,
) -> anyhow::Result<()> {
    let (stage, method) = (
        args.stage.expect("checked"),
        args.method.as_deref().expect("checked"),
    );
    let method: Method = method.parse().expect("checked");
    let c = &ctx.config;
    let episodes = args.episodes.unwrap_or(c.train.episodes(stage));
    let trials = args.trials.unwrap_or(c.train.trials);
    let (config, config_hash) =
        crate::pipeline::effective::train(c, stage, method, episodes, trials);
    let dir = crate::shard::shard_dir(out, shard);
    crate::artifact::ensure_dir(&dir)?;
    write_episodes_csv(&dir.join("episodes.csv"), &records)?;
    write_evaluations_csv(&dir.join(EVALUATIONS_FILE), &evaluations)?;
    let done = (0..trials).filter(|&k| shard.owns(k)).count();
    let manifest = crate::shard::Manifest {
        format: crate::shard::MANIFEST_FORMAT.into(),
        command: "train".into(),
        shard: shard.index,
        shards: shard.count,
        config_hash,
        config: config.to_toml(),
        stage: Some(stage.name().into()),
        method: Some(method.name().into()),
        items: trials,
        items_done: done,
        wall_time_s,
    };
    crate::shard::write_manifest(&dir, &manifest)?;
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
