//! The command line (docs/design.md section 9): `naohrl <command> [--config FILE]
//! [--set key=value]... [--run-dir DIR] [--seed N] [--threads N] [--json]`. Parsing happens
//! here; validation builds the [`Ctx`] once, before any work starts.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::artifact::LockMode;
use crate::commands::{self, Ctx};
use crate::config::Config;

#[derive(Debug, Parser)]
#[command(
    name = "naohrl",
    version,
    about = "Hybrid RL (hierarchical GP + DDPG) for a simulated NAO balancing on tilting platforms",
    after_help = "Exit status: 0 success, 2 bad usage or bad config, 1 any other failure.\n\
                  With --json, stdout carries only JSON objects, one per line, the last one the summary."
)]
pub struct Cli {
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(subcommand)]
    pub command: Command,
}

/// Options every command takes.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Experiment config (TOML); the embedded default when absent.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config value, e.g. --set collect.episodes=20 (repeatable).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Run directory (default runs/<config name>/).
    #[arg(long, global = true, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Root seed (overrides the config's `seed`).
    #[arg(long, global = true)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores); results do not depend on it.
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    /// JSON lines on stdout instead of text.
    #[arg(long, global = true)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Random discrete actions on the walking robot -> dataset.mcap.
    Collect(commands::collect::Args),
    /// Hierarchical GP model and initial control inputs -> hgp/.
    FitHgp(commands::fit_hgp::Args),
    /// Actor fitted to the initial control inputs -> actor_pretrained.safetensors.
    Pretrain(commands::pretrain::Args),
    /// DDPG fine-tuning online (or a baseline) -> train/<stage>/<method>/.
    Train(commands::train::Args),
    /// Success rate and walking distance over slope and oscillation grids -> robustness/.
    EvalRobustness(commands::eval_robustness::Args),
    /// All stages in sequence, then report.md.
    Run(commands::run::Args),
    /// Combine the shards of `--shard I/N` runs into the unsharded outputs.
    Merge(commands::merge::Args),
    /// Run a controller on a platform and report each episode.
    Rollout(commands::rollout::Args),
    /// Choose the feedback baseline's gains for a stage from a small grid.
    SweepFeedback(commands::sweep_feedback::Args),
    /// Performance figures.
    Bench(commands::bench::Args),
}

impl Cli {
    /// Parses `args` (the program name first). Every `--set` counts, before the command
    /// and after it: clap keeps only the command's occurrences of a global option, which
    /// would drop the ones given before it without a word.
    pub fn try_parse_args<I, T>(args: I) -> Result<Cli, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        let args: Vec<std::ffi::OsString> = args.into_iter().map(Into::into).collect();
        let mut cli = Cli::try_parse_from(&args)?;
        cli.common.sets = set_occurrences(&args);
        Ok(cli)
    }
}

/// The values of every `--set VALUE` and `--set=VALUE` in `args`, in order, up to a `--`.
fn set_occurrences(args: &[std::ffi::OsString]) -> Vec<String> {
    let mut sets = Vec::new();
    let mut tokens = args.iter().skip(1).map(|a| a.to_string_lossy());
    while let Some(token) = tokens.next() {
        if token == "--" {
            break;
        } else if token == "--set" {
            sets.extend(tokens.next().map(|v| v.into_owned()));
        } else if let Some(value) = token.strip_prefix("--set=") {
            sets.push(value.to_string());
        }
    }
    sets
}

impl CommonArgs {
    /// Builds the validated context: config (with overrides), run directory, threads.
    pub fn context(&self) -> anyhow::Result<Ctx> {
        let mut config = Config::load(self.config.as_deref(), &self.sets)?;
        if let Some(seed) = self.seed {
            config.seed = seed;
        }
        let threads = match self.threads {
            Some(0) => {
                return Err(
                    commands::UsageError::Invalid("--threads must be at least 1".into()).into(),
                )
            }
            Some(n) => n,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        let run_dir = self
            .run_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&config.name));
        if run_dir.exists() && !run_dir.is_dir() {
            return Err(commands::UsageError::Invalid(format!(
                "--run-dir {} is a file, not a directory (name a directory, or a path that does not exist yet)",
                run_dir.display()
            ))
            .into());
        }
        Ok(Ctx {
            config,
            config_path: self.config.clone(),
            run_dir,
            threads,
            json: self.json,
            stdout_error: std::sync::Mutex::new(None),
            lock_mode: None,
            command: "naohrl".into(),
            lock: std::sync::OnceLock::new(),
        })
    }
}

/// A command-line parse error on one line (docs/design.md section 9: every error is one
/// line): clap's message, its hints (possible values, tips) and where to read more, without
/// the usage block.
pub fn one_line_usage_error(error: &clap::Error) -> String {
    let text = error.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information")
        })
        .collect();
    let mut line = parts.join(" ");
    if !line.starts_with("error:") {
        line = format!("error: {line}");
    }
    if error.kind() == clap::error::ErrorKind::InvalidSubcommand {
        if let Some(names) = subcommands_of_usage(&text) {
            line = format!("{line}; expected one of {}", names.join(", "));
        }
    }
    format!("{line} (see --help)")
}

/// The subcommands of the command whose usage line `text` shows (`Usage: naohrl bench
/// [OPTIONS] <COMMAND>`): clap names the unknown word but not what it expected.
fn subcommands_of_usage(text: &str) -> Option<Vec<String>> {
    let usage = text.lines().find_map(|l| l.trim().strip_prefix("Usage:"))?;
    let mut command = <Cli as clap::CommandFactory>::command();
    for word in usage
        .split_whitespace()
        .skip(1)
        .take_while(|w| !w.starts_with(['[', '<', '-']))
    {
        command = command.find_subcommand(word)?.clone();
    }
    let names: Vec<String> = command
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .filter(|name| name != "help")
        .collect();
    (!names.is_empty()).then_some(names)
}

impl Command {
    /// The command's name, as typed.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Collect(_) => "collect",
            Command::FitHgp(_) => "fit-hgp",
            Command::Pretrain(_) => "pretrain",
            Command::Train(_) => "train",
            Command::EvalRobustness(_) => "eval-robustness",
            Command::Run(_) => "run",
            Command::Merge(_) => "merge",
            Command::Rollout(_) => "rollout",
            Command::SweepFeedback(_) => "sweep-feedback",
            Command::Bench(_) => "bench",
        }
    }

    /// How the command holds its run directory while it writes there: shards share it
    /// (they write apart), every other writer holds it alone; `rollout` and `bench` write
    /// nothing there.
    fn lock_mode(&self) -> Option<LockMode> {
        let shared = |shard: &Option<crate::shard::ShardSpec>| match shard {
            Some(_) => LockMode::Shared,
            None => LockMode::Exclusive,
        };
        match self {
            Command::Collect(_)
            | Command::FitHgp(_)
            | Command::Pretrain(_)
            | Command::Merge(_)
            | Command::SweepFeedback(_) => Some(LockMode::Exclusive),
            Command::Train(a) => Some(shared(&a.shard)),
            Command::EvalRobustness(a) => Some(shared(&a.shard)),
            Command::Run(a) => Some(shared(&a.shard)),
            Command::Rollout(_) | Command::Bench(_) => None,
        }
    }

    /// Whether the command serves the live view, which handles Ctrl-C itself.
    fn is_live(&self) -> bool {
        match self {
            Command::Train(a) => a.live.is_some(),
            Command::Rollout(a) => a.live.is_some(),
            _ => false,
        }
    }
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let mut ctx = cli.common.context()?;
    ctx.lock_mode = cli.command.lock_mode();
    ctx.command = format!("naohrl {}", cli.command.name());
    if !cli.command.is_live() {
        stop_cleanly_on_signals();
    }
    if matches!(cli.command, Command::EvalRobustness(_)) && ctx.config_path.is_none() {
        warn_if_trained_under_another_config(&ctx);
    }
    match &cli.command {
        Command::Collect(a) => commands::collect::execute(&ctx, a),
        Command::FitHgp(a) => commands::fit_hgp::execute(&ctx, a),
        Command::Pretrain(a) => commands::pretrain::execute(&ctx, a),
        Command::Train(a) => commands::train::execute(&ctx, a),
        Command::EvalRobustness(a) => commands::eval_robustness::execute(&ctx, a),
        Command::Run(a) => commands::run::execute(&ctx, a),
        Command::Merge(a) => commands::merge::execute(&ctx, a),
        Command::Rollout(a) => commands::rollout::execute(&ctx, a),
        Command::SweepFeedback(a) => commands::sweep_feedback::execute(&ctx, a),
        Command::Bench(a) => commands::bench::execute(&ctx, a),
    }?;
    ctx.stdout_result()?;
    Ok(())
}

/// Without `--config`, `eval-robustness` evaluates under the embedded default: if the run
/// directory's `config.toml` (written by `naohrl run`) sets the robot, gait, task or baseline
/// otherwise, its controllers would be tried on another walk than they were trained on.
fn warn_if_trained_under_another_config(ctx: &Ctx) {
    let path = ctx.run_dir.join("config.toml");
    if !path.is_file() {
        return;
    }
    let Ok(trained) = Config::load(Some(&path), &[]) else {
        return;
    };
    let sections = |c: &Config| {
        [
            ("stages", serde_json::to_value(&c.stages).ok()),
            ("sim", serde_json::to_value(&c.sim).ok()),
            ("gait", serde_json::to_value(&c.gait).ok()),
            ("task", serde_json::to_value(&c.task).ok()),
            ("feedback", serde_json::to_value(&c.feedback).ok()),
        ]
    };
    let differing: Vec<&str> = sections(&trained)
        .into_iter()
        .zip(sections(&ctx.config))
        .filter(|((_, a), (_, b))| a != b)
        .map(|((key, _), _)| key)
        .collect();
    if !differing.is_empty() {
        eprintln!(
            "warning: {} sets [{}] otherwise than the config in use (the embedded default, \
             with any --set); pass --config {} to evaluate under the config the run trained with",
            path.display(),
            differing.join("], ["),
            path.display()
        );
    }
}

/// From here on, Ctrl-C (SIGINT) and SIGTERM stop the command with one line saying what is
/// kept (exit status 130 and 143, as a shell reports those signals). If this process holds
/// its run directory alone ([`commands::EXCLUSIVE_RUN_DIR`]), the temporary files of the
/// writes in progress are removed first, so that none is left behind. The handler runs on
/// a thread of its own with a one-thread tokio runtime, as the live view's does.
fn stop_cleanly_on_signals() {
    #[cfg(unix)]
    {
        use std::task::Poll;
        use tokio::signal::unix::{signal, SignalKind};
        let Ok(runtime) = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
        else {
            return;
        };
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                runtime.block_on(async move {
                    // Registered before reporting ready, so that no signal is missed.
                    let handlers = (
                        signal(SignalKind::interrupt()),
                        signal(SignalKind::terminate()),
                    );
                    ready_tx.send(()).ok();
                    let (Ok(mut interrupt), Ok(mut terminate)) = handlers else {
                        return;
                    };
                    let (name, status) = std::future::poll_fn(|cx| {
                        if interrupt.poll_recv(cx).is_ready() {
                            Poll::Ready(("SIGINT (Ctrl-C)", 130))
                        } else if terminate.poll_recv(cx).is_ready() {
                            Poll::Ready(("SIGTERM", 143))
                        } else {
                            Poll::Pending
                        }
                    })
                    .await;
                    if let Some(dir) = commands::EXCLUSIVE_RUN_DIR.get() {
                        crate::artifact::remove_temporaries(dir);
                    }
                    eprintln!(
                        "error: interrupted by {name}: every file written so far is whole \
                         (writes are atomic); rerun the command to finish (`naohrl run` \
                         redoes only the steps not up to date, `naohrl train --resume` \
                         continues from the last checkpoint)"
                    );
                    std::process::exit(status);
                })
            });
        if spawned.is_ok() {
            ready_rx.recv().ok();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_set_counts_before_and_after_the_command() {
        let cli = Cli::try_parse_args([
            "naohrl",
            "--set",
            "seed=3",
            "--set=collect.episodes=2",
            "--threads",
            "1",
            "collect",
            "--set",
            "train.trials=4",
        ])
        .unwrap();
        assert_eq!(
            cli.common.sets,
            ["seed=3", "collect.episodes=2", "train.trials=4"]
        );
        assert_eq!(cli.common.threads, Some(1));
        let config = Config::load(None, &cli.common.sets).unwrap();
        assert_eq!(
            (config.seed, config.collect.episodes, config.train.trials),
            (3, 2, 4)
        );
    }
}
