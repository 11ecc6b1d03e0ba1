//! naohrl run: every stage in sequence from one config (collect → fit-hgp → pretrain →
//! train for each configured stage → eval-robustness), then `report.md`.
//!
//! A step is skipped when its stamp (`<run dir>/stamps/<step>.json`) records the same
//! config hash, the same outputs of the steps it reads, and every file it made is still as
//! it made it (SHA-256), unless `--force`; otherwise it is redone, and the log says why.
//! Hashes chain: a step's hash covers the config sections it reads and its upstream step's
//! hash, so changing a training key reruns training and what follows, never collection.
//!
//! `--until STEP` stops after that step. `--shard I/N` ([`crate::shard`]) runs shard I's
//! share of the steps that can be sharded, for a cluster array or background processes
//! (README, "Scaling out"): the shared steps (collect, fit-hgp, pretrain) must already be
//! up to date (`naohrl run --until pretrain`, once), and are never run by a shard. A shard
//! trains its trials of every stage and method that is not up to date; once those are
//! merged (`naohrl merge`, which stamps them), the same command runs its share of
//! eval-robustness. Shards write no stamps and no report: merge does.

use std::time::Instant;

use anyhow::Context;

use super::{Ctx, UsageError};
use crate::pipeline::{self, report::StepTiming, PlannedStep, Stale, Step};

/// Arguments of `naohrl run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Args {
    /// Rerun every step even if its artifacts are up to date.
    #[arg(long)]
    pub force: bool,
    /// Stop after this step (collect, fit-hgp, pretrain, train-<stage>, eval-robustness),
    /// e.g. `--until pretrain` before sharded training.
    #[arg(long, value_name = "STEP")]
    pub until: Option<String>,
    /// Run only shard I of N of the training, or once that is merged, of eval-robustness
    /// (needs `naohrl run --until pretrain` first; combine with `naohrl merge`).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<crate::shard::ShardSpec>,
}

/// A command's arguments as if typed on the command line after its name (so `run` uses
/// each command's own defaults).
fn args_of<A: clap::Args + clap::FromArgMatches>(argv: &[&str]) -> anyhow::Result<A> {
    let command = A::augment_args(clap::Command::new("naohrl"));
    let matches =
        command.try_get_matches_from(std::iter::once("naohrl").chain(argv.iter().copied()))?;
    Ok(A::from_arg_matches(&matches)?)
}

/// Runs `step`; `extra` is passed to its command (`--shard I/N`).
fn run_step(ctx: &Ctx, step: Step, extra: &[&str]) -> anyhow::Result<()> {
    use super::{collect, eval_robustness, fit_hgp, pretrain, train};
    match step {
        Step::Collect => collect::execute(ctx, &args_of(&[])?),
        Step::FitHgp => fit_hgp::execute(ctx, &args_of(&[])?),
        Step::Pretrain => pretrain::execute(ctx, &args_of(&[])?),
        Step::EvalRobustness => eval_robustness::execute(ctx, &args_of(extra)?),
        Step::Train(stage) => {
            for method in &ctx.config.train.methods {
                ctx.log(format!("run: train --stage {stage} --method {method}"));
                let mut argv = vec!["--stage", stage.name(), "--method", method.as_str()];
                argv.extend_from_slice(extra);
                train::execute(ctx, &args_of(&argv)?)?;
            }
            Ok(())
        }
    }
}

fn usage(message: String) -> anyhow::Error {
    UsageError::Invalid(message).into()
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let steps = pipeline::plan(&ctx.config);
    if let Some(until) = &args.until {
        if !steps.iter().any(|s| &s.name() == until) {
            let names: Vec<String> = steps.iter().map(PlannedStep::name).collect();
            return Err(usage(format!(
                "--until {until:?}: not a step of this config's pipeline ({})",
                names.join(", ")
            )));
        }
    }
    if args.shard.is_some() && args.force {
        return Err(usage(
            "--force does not go with --shard: delete stamps/<step>.json to redo a step".into(),
        ));
    }
    // Up to and including --until.
    let end = steps
        .iter()
        .position(|s| args.until.as_deref() == Some(s.name().as_str()))
        .map_or(steps.len(), |i| i + 1);
    let steps = &steps[..end];
    // Everything that can refuse the run does so before config.toml is written: the robot
    // model (every step builds it), the memory the learners need and, for a shard, the
    // shared steps.
    ctx.make_env(crate::sim::PlatformSpec::FLAT)?;
    let learners = ctx.config.train.methods.iter().any(|m| {
        m.parse::<crate::train::Method>()
            .is_ok_and(crate::train::Method::is_ddpg)
    });
    super::check_memory(
        &ctx.config,
        match learners {
            true => super::Networks::Agents(
                (0..ctx.config.train.trials)
                    .filter(|&k| args.shard.is_none_or(|s| s.owns(k)))
                    .count(),
            ),
            false => super::Networks::Actor,
        },
    )?;
    if args.shard.is_some() {
        shared_steps_done(ctx, steps)?;
    }
    ctx.begin_writing(&ctx.run_dir)?;
    crate::artifact::write_bytes_atomic(
        &ctx.path(crate::artifact::CONFIG_FILE),
        ctx.config.to_toml().as_bytes(),
    )?;
    match args.shard {
        Some(shard) => run_shard(ctx, steps, shard),
        None => run_all(ctx, steps, args.force),
    }
}

/// A shard runs none of the shared steps: each must be up to date.
fn shared_steps_done(ctx: &Ctx, steps: &[PlannedStep]) -> anyhow::Result<()> {
    let mut done = pipeline::Digests::new();
    for step in steps.iter().filter(|s| !s.step.is_sharded()) {
        match step.check(&ctx.run_dir, &done) {
            Ok(stamp) => {
                done.insert(step.name(), stamp.digest());
            }
            Err(why) => {
                return Err(usage(format!(
                    "run --shard: step {} is not up to date ({why}); the shared steps run \
                     once, before the shards: `naohrl run --until pretrain` with the same \
                     config",
                    step.name()
                )))
            }
        }
    }
    Ok(())
}

/// The steps in order, each skipped when up to date (unless `force`), then `report.md`.
fn run_all(ctx: &Ctx, steps: &[PlannedStep], force: bool) -> anyhow::Result<()> {
    let mut timings: Vec<StepTiming> = Vec::new();
    let mut done = pipeline::Digests::new();
    for step in steps {
        let name = step.name();
        match step.check(&ctx.run_dir, &done) {
            Ok(stamp) if !force => {
                ctx.log(format!("run: {name} is up to date, skipped"));
                done.insert(name.clone(), stamp.digest());
                timings.push(StepTiming {
                    step: name,
                    wall_time_s: stamp.wall_time_s,
                    skipped: true,
                });
                continue;
            }
            Ok(_) | Err(Stale::NoStamp) => {}
            Err(why) => ctx.log(format!("run: {name} is out of date: {why}")),
        }
        ctx.log(format!("run: {name} ..."));
        let started = Instant::now();
        run_step(ctx, step.step, &[]).with_context(|| format!("step {name} of naohrl run"))?;
        let wall_time_s = started.elapsed().as_secs_f64();
        let stamp = step.stamp(&ctx.run_dir, &done, wall_time_s)?;
        crate::stamp::write_stamp(&ctx.run_dir, &stamp)?;
        done.insert(name.clone(), stamp.digest());
        timings.push(StepTiming {
            step: name,
            wall_time_s,
            skipped: false,
        });
    }
    pipeline::report::write_report(&ctx.run_dir, &ctx.config, &timings)?;
    let summary = serde_json::json!({
        "run_dir": ctx.run_dir.display().to_string(),
        "steps": timings.iter().map(|t| serde_json::json!({
            "step": t.step, "wall_time_s": t.wall_time_s, "skipped": t.skipped
        })).collect::<Vec<_>>(),
    });
    ctx.emit(&summary, || {
        let mut text = format!(
            "run finished: {}\n",
            ctx.path(crate::artifact::REPORT_FILE).display()
        );
        for t in &timings {
            let note = if t.skipped {
                " (skipped, time of the last run)"
            } else {
                ""
            };
            text.push_str(&format!(
                "  {:<18} {:>9.1} s{note}\n",
                t.step, t.wall_time_s
            ));
        }
        text
    });
    Ok(())
}

/// Shard `shard`'s share of the sharded steps that are not up to date; the shared steps
/// must be. Writes no stamps and no report: `naohrl merge` does.
fn run_shard(
    ctx: &Ctx,
    steps: &[PlannedStep],
    shard: crate::shard::ShardSpec,
) -> anyhow::Result<()> {
    let (mut shard_ran, mut robustness_waits) = (Vec::<String>::new(), false);
    let mut done = pipeline::Digests::new();
    for step in steps {
        let name = step.name();
        if let Some(stamp) = step.up_to_date(&ctx.run_dir, &done) {
            ctx.log(format!("run: {name} is up to date, skipped"));
            done.insert(name, stamp.digest());
            continue;
        }
        // The shared steps were checked up to date before anything was written.
        if step.step == Step::EvalRobustness && !shard_ran.is_empty() {
            robustness_waits = true; // it needs the merged training outputs
            break;
        }
        ctx.log(format!("run: {name} (shard {shard}) ..."));
        run_step(ctx, step.step, &["--shard", &shard.to_string()])
            .with_context(|| format!("step {name} of naohrl run --shard {shard}"))?;
        shard_ran.push(name);
    }
    let dir = ctx.run_dir.display();
    let next = if shard_ran.is_empty() {
        "nothing to do: every step is up to date".to_string()
    } else if robustness_waits {
        format!(
            "when all {} shards are done: `naohrl merge {dir}`, then the same `naohrl run \
             --shard` again for eval-robustness, then `naohrl merge {dir}`",
            shard.count
        )
    } else {
        format!(
            "when all {} shards are done: `naohrl merge {dir}`",
            shard.count
        )
    };
    let summary = serde_json::json!({
        "run_dir": dir.to_string(), "shard": shard.to_string(), "steps": shard_ran,
        "next": next,
    });
    ctx.emit(&summary, || {
        format!("run shard {shard}: {} done; {next}", shard_ran.join(", "))
    });
    Ok(())
}
