//! One file per subcommand; each wires library modules together. This file holds what they
//! share: the run context (config, run directory, threads, output mode) and the errors that
//! map to exit status 2.

pub mod bench;
pub mod bench_gp;
pub mod bench_hgp;
pub mod bench_nn;
pub mod bench_sim;
pub mod bench_train;
pub mod collect;
pub mod eval_robustness;
pub mod fit_hgp;
pub mod merge;
pub mod pretrain;
pub mod rollout;
pub mod run;
pub mod sweep_feedback;
pub mod train;

use std::path::{Path, PathBuf};

use crate::config::{Config, ConfigError};

/// Errors that are the user's to fix (exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    #[error("{0}")]
    Invalid(String),
    #[error("missing artifact {path}: run `{make_with}` first")]
    MissingArtifact { path: PathBuf, make_with: String },
}

impl UsageError {
    /// A controller that failed to load, with how to remake its artifact (`make_with`).
    pub fn controller_load(error: crate::control::ControllerLoadError, make_with: &str) -> Self {
        use crate::control::ControllerLoadError;
        match error {
            ControllerLoadError::Missing { path } => UsageError::MissingArtifact {
                path,
                make_with: make_with.to_string(),
            },
            invalid => UsageError::Invalid(format!("{invalid} (remake it with `{make_with}`)")),
        }
    }
}

/// Exit status for an error chain: 2 for bad usage or config, 1 otherwise. An input
/// artifact that is missing, corrupt or of another layout counts as bad usage (the fix is
/// to remake it), like a missing one; failing to write counts as any other failure.
pub fn exit_status(error: &anyhow::Error) -> i32 {
    use crate::dataset::DatasetError;
    let is_usage = error.chain().any(|cause| {
        cause.is::<UsageError>()
            || cause
                .downcast_ref::<crate::artifact::ArtifactError>()
                .is_some_and(crate::artifact::ArtifactError::is_usage)
            || cause.is::<ConfigError>()
            || cause.is::<crate::sim::platform_spec::PlatformSpecError>()
            || matches!(
                cause.downcast_ref::<DatasetError>(),
                Some(
                    DatasetError::NotMcap { .. }
                        | DatasetError::Truncated { .. }
                        | DatasetError::Corrupt { .. }
                        | DatasetError::Version { .. }
                        | DatasetError::Layout { .. }
                )
            )
    });
    if is_usage {
        2
    } else {
        1
    }
}

/// This machine's memory (bytes), when the system says (`/proc/meminfo`).
fn machine_memory_bytes() -> Option<u128> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// What a job builds, for [`check_memory`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Networks {
    /// `agents` whole DDPG agents, all alive together (a train job keeps every trial's).
    Agents(usize),
    /// The actor alone (pretrain).
    Actor,
}

/// Refuses (exit status 2) a job whose networks and replay buffers would not fit in this
/// machine's memory, with the figure, before any of them is allocated.
pub fn check_memory(config: &Config, networks: Networks) -> anyhow::Result<()> {
    let Some(have) = machine_memory_bytes() else {
        return Ok(());
    };
    let need = config.memory_need();
    let d = &config.ddpg;
    use crate::config::human_bytes;
    let (total, what) = match networks {
        Networks::Actor => (
            need.actor_bytes,
            format!(
                "the actor (ddpg.actor_hidden = {:?}) needs about {} to train",
                d.actor_hidden,
                human_bytes(need.actor_bytes)
            ),
        ),
        Networks::Agents(n) => {
            let one = format!(
                "replay buffer {} for ddpg.replay_capacity = {}, networks {} for \
                 ddpg.actor_hidden = {:?} and ddpg.critic_hidden = {:?}",
                human_bytes(need.replay_bytes),
                d.replay_capacity,
                human_bytes(need.actor_bytes + need.critic_bytes),
                d.actor_hidden,
                d.critic_hidden
            );
            let total = need.agent_bytes() * n as u128;
            let what = match n {
                1 => format!("the DDPG agent needs about {} ({one})", human_bytes(total)),
                n => format!(
                    "{n} DDPG agents (one per trial) need about {} ({} each: {one})",
                    human_bytes(total),
                    human_bytes(need.agent_bytes())
                ),
            };
            (total, what)
        }
    };
    if total > have {
        return Err(UsageError::Invalid(format!(
            "{what}, and this machine has {}: lower them",
            human_bytes(have)
        ))
        .into());
    }
    Ok(())
}

/// What every command runs with.
pub struct Ctx {
    pub config: Config,
    /// Path of the config file, if one was given (recorded in outputs).
    pub config_path: Option<PathBuf>,
    pub run_dir: PathBuf,
    /// Worker threads for parallel loops (results never depend on it).
    pub threads: usize,
    /// Machine-readable output: JSON lines on stdout, everything else on stderr.
    pub json: bool,
    /// The first failure to write to stdout (a closed pipe, a full disk): printing stops
    /// there, the command's work goes on, and the command then fails with it.
    pub stdout_error: std::sync::Mutex<Option<std::io::Error>>,
    /// How the command holds the run directory once it writes there (`None`: it writes
    /// nothing there), and the lock once taken ([`Ctx::begin_writing`]).
    pub lock_mode: Option<crate::artifact::LockMode>,
    /// The command, as the lock file names its holder.
    pub command: String,
    pub lock: std::sync::OnceLock<crate::artifact::RunDirLock>,
}

/// The run directory this process holds alone, once it does: what the signal handler
/// cleans of temporary files.
pub static EXCLUSIVE_RUN_DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Stdout could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write to stdout: {}", describe_stdout_error(.0))]
pub struct StdoutError(pub std::io::Error);

fn describe_stdout_error(e: &std::io::Error) -> String {
    if crate::artifact::is_disk_full(e) {
        "no space left on device (every file in the run directory was written)".into()
    } else if e.kind() == std::io::ErrorKind::BrokenPipe {
        "its reader closed it (broken pipe; every file in the run directory was written)".into()
    } else {
        e.to_string()
    }
}

impl Ctx {
    /// Prints one result: a JSON line with `--json`, otherwise the readable text.
    pub fn emit(&self, value: &serde_json::Value, text: impl FnOnce() -> String) {
        if self.json {
            self.print(value);
        } else {
            self.print(text());
        }
    }

    /// Prints one line on stdout; the first failure is kept ([`Ctx::stdout_result`]) and
    /// stops printing.
    pub fn print(&self, line: impl std::fmt::Display) {
        use std::io::Write;
        let mut failed = self.stdout_error.lock().unwrap_or_else(|e| e.into_inner());
        if failed.is_some() {
            return;
        }
        let mut out = std::io::stdout().lock();
        if let Err(e) = writeln!(out, "{line}").and_then(|()| out.flush()) {
            *failed = Some(e);
        }
    }

    /// The first failure to write to stdout, if any.
    pub fn stdout_result(&self) -> Result<(), StdoutError> {
        let mut failed = self.stdout_error.lock().unwrap_or_else(|e| e.into_inner());
        match failed.take() {
            Some(e) => Err(StdoutError(e)),
            None => Ok(()),
        }
    }

    /// Progress and log lines always go to stderr.
    pub fn log(&self, message: impl AsRef<str>) {
        eprintln!("{}", message.as_ref());
    }

    /// A rayon pool with the requested number of threads.
    pub fn pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(self.threads)
            .build()?)
    }

    /// The run's balance environment on `platform`; its errors are the config's (exit 2).
    pub fn make_env(
        &self,
        platform: crate::sim::PlatformSpec,
    ) -> anyhow::Result<crate::task::BalanceEnv> {
        self.config
            .env_spec()
            .make(platform)
            .map_err(|e| UsageError::Invalid(e.to_string()).into())
    }

    /// Before the first write into `dir`: takes the run directory's lock (once per
    /// process: `run` calls the other commands), so that a second writer is refused with
    /// the holder's pid; an exclusive holder also removes what killed writers left.
    pub fn begin_writing(&self, dir: &Path) -> anyhow::Result<()> {
        let Some(mode) = self.lock_mode else {
            return Ok(());
        };
        if self.lock.get().is_some() {
            return Ok(());
        }
        let lock = crate::artifact::RunDirLock::acquire(dir, mode, &self.command)?;
        if lock.removed_temporaries > 0 {
            self.log(format!(
                "removed {} temporary files that an interrupted command left in {}",
                lock.removed_temporaries,
                dir.display()
            ));
        }
        if mode == crate::artifact::LockMode::Exclusive {
            let _ = EXCLUSIVE_RUN_DIR.set(dir.to_path_buf());
        }
        let _ = self.lock.set(lock);
        Ok(())
    }

    /// Once a pipeline step's command has written its outputs: the step's stamp is
    /// removed, so that the step no longer looks done with the config that stamped it
    /// (`naohrl run` stamps it again). A command that fails or is stopped before its
    /// outputs leaves the stamp as it was (and one stopped in between leaves outputs that
    /// no longer match the stamp's content hashes).
    pub fn step_written(&self, step: crate::pipeline::Step) -> anyhow::Result<()> {
        crate::pipeline::invalidate(&self.run_dir, step)?;
        Ok(())
    }

    pub fn path(&self, relative: impl AsRef<Path>) -> PathBuf {
        self.run_dir.join(relative)
    }

    /// Fails with a message naming the command that makes `relative` if it is missing.
    pub fn require(&self, relative: impl AsRef<Path>, make_with: &str) -> anyhow::Result<PathBuf> {
        let path = self.path(relative);
        if !path.exists() {
            return Err(UsageError::MissingArtifact {
                path,
                make_with: make_with.to_string(),
            }
            .into());
        }
        Ok(path)
    }
}
