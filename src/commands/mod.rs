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
}

impl Ctx {
    /// Prints one result: a JSON line with `--json`, otherwise the readable text.
    pub fn emit(&self, value: &serde_json::Value, text: impl FnOnce() -> String) {
        if self.json {
            println!("{value}");
        } else {
            println!("{}", text());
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
