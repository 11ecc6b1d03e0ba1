//! Artifacts on disk: atomic writes (temporary file in the same directory, then rename) so
//! an interrupted run never leaves a half-written file that looks finished, and the run
//! directory layout: every name a command writes or reads inside `--run-dir` is here.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The effective config `naohrl run` writes into the run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// The run's summary of every step, written by `run` and `merge`.
pub const REPORT_FILE: &str = "report.md";
/// The pipeline's step stamps (`stamp`).
pub const STAMPS_DIR: &str = "stamps";
/// `collect`'s dataset.
pub const DATASET_FILE: &str = "dataset.mcap";
/// `fit-hgp`'s model directory (`hgp::artifact` owns the files inside).
pub const HGP_DIR: &str = "hgp";
/// The initial control inputs `fit-hgp` writes and `pretrain` fits.
pub const ACTION_TABLE_FILE: &str = "hgp/action_table.csv";
/// The pretrained actor `hrl` starts from.
pub const PRETRAINED_ACTOR_FILE: &str = "actor_pretrained.safetensors";
/// `pretrain`'s directory and its loss curve, as CSV and SVG.
pub const PRETRAIN_DIR: &str = "pretrain";
pub const PRETRAIN_CURVE_CSV: &str = "pretrain/loss_curve.csv";
pub const PRETRAIN_CURVE_SVG: &str = "pretrain/loss_curve.svg";
/// `train`'s outputs: `train/<stage>/` (stage files) and `train/<stage>/<method>/`.
pub const TRAIN_DIR: &str = "train";
/// `eval-robustness`'s outputs.
pub const ROBUSTNESS_DIR: &str = "robustness";
/// A unit's shard directories (`shard`).
pub const SHARDS_DIR: &str = "shards";

/// Inside `train/<stage>/<method>/`.
pub const EPISODES_FILE: &str = "episodes.csv";
pub const EVALUATIONS_FILE: &str = "evaluations.csv";
pub const LEARNING_CURVE_SVG: &str = "learning_curve.svg";
pub const COP_FIRST_LAST_CSV: &str = "cop_first_last.csv";
pub const COP_FIRST_LAST_SVG: &str = "cop_first_last.svg";
pub const POLICY_FILE: &str = "policy.safetensors";
/// The model-based controller's state after trial 0 (its on-line data and layer 2), what
/// `policy.safetensors` is to the DDPG methods.
pub const MODEL_STATE_FILE: &str = "model_state.json";
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// Inside `train/<stage>/` (besides the stage's `learning_curve.svg`).
pub const TABLE1_CSV: &str = "table1.csv";
pub const TABLE1_MD: &str = "table1.md";
/// Per stage: every learner against every other method, paired by trial.
pub const PAIRED_CSV: &str = "paired.csv";
pub const PAIRED_MD: &str = "paired.md";

/// `train/<stage>/`.
pub fn train_stage_dir(run_dir: &Path, stage: &str) -> PathBuf {
    run_dir.join(TRAIN_DIR).join(stage)
}

/// `train/<stage>/<method>/`.
pub fn train_method_dir(run_dir: &Path, stage: &str, method: &str) -> PathBuf {
    train_stage_dir(run_dir, stage).join(method)
}

/// Trial `trial`'s model-based controller state in `train/<stage>/model-based/`.
pub fn trial_model_state_file(trial: usize) -> String {
    format!("model_state_trial{trial}.json")
}

/// Trial `trial`'s policy in a method's directory.
pub fn trial_policy_file(trial: usize) -> String {
    format!("policy_trial{trial}.safetensors")
}

/// Trial `trial`'s checkpoint in a method's directory.
pub fn trial_checkpoint(method_dir: &Path, trial: usize) -> PathBuf {
    method_dir
        .join(CHECKPOINT_DIR)
        .join(format!("trial{trial}.safetensors"))
}

#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    #[error(
        "cannot create or write to directory {path}: {}",
        explain(cause, "make it writable or choose another --run-dir")
    )]
    RunDir {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error(
        "cannot write {path}: {}",
        explain(cause, "is its directory writable?")
    )]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot read {path}: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// Another naohrl process writes into the run directory ([`RunDirLock`]).
    #[error(
        "{} is in use by {holder}: one writer at a time per run directory (wait for it to \
         finish, or choose another --run-dir)",
        dir.display()
    )]
    Locked { dir: PathBuf, holder: String },
}

impl ArtifactError {
    /// Whether the error is the user's to fix (exit status 2) rather than a failure of the
    /// machine (a full disk, say).
    pub fn is_usage(&self) -> bool {
        matches!(self, ArtifactError::Locked { .. })
    }
}

/// An I/O error with what to do about it: a full disk is named as such (the OS's text
/// for it varies), any other error gets `otherwise`.
pub fn explain(cause: &std::io::Error, otherwise: &str) -> String {
    if is_disk_full(cause) {
        "no space left on device (free some space, or choose another --run-dir)".into()
    } else {
        format!("{cause} ({otherwise})")
    }
}

/// Whether `error` is a full disk (or quota).
pub fn is_disk_full(error: &std::io::Error) -> bool {
    const ENOSPC: i32 = 28;
    const EDQUOT: i32 = 122;
    matches!(
        error.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    ) || matches!(error.raw_os_error(), Some(ENOSPC | EDQUOT))
}

/// Creates `dir` (and parents) and checks that it is writable.
pub fn ensure_dir(dir: &Path) -> Result<(), ArtifactError> {
    let err = |cause| ArtifactError::RunDir {
        path: dir.to_path_buf(),
        cause,
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    // create_dir_all succeeds on an existing read-only directory: probe it.
    tempfile::Builder::new()
        .prefix(".naohrl-probe")
        .tempfile_in(dir)
        .map_err(err)?;
    Ok(())
}

/// Writes `path` atomically: the closure writes into a temporary file beside it, which is
/// flushed, synced and renamed over `path` only if the closure succeeds.
pub fn write_atomic<F>(path: &Path, write: F) -> Result<(), ArtifactError>
where
    F: FnOnce(&mut std::io::BufWriter<&mut std::fs::File>) -> std::io::Result<()>,
{
    let err = |cause| ArtifactError::Write {
        path: path.to_path_buf(),
        cause,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(err)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".tmp-")
        .tempfile_in(dir)
        .map_err(err)?;
    {
        let mut buffered = std::io::BufWriter::new(tmp.as_file_mut());
        write(&mut buffered).map_err(err)?;
        buffered.flush().map_err(err)?;
    }
    tmp.as_file().sync_all().map_err(err)?;
    set_shared_permissions(tmp.path()).map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// tempfile creates 0600 files; artifacts are outputs like any other, readable by all.
pub fn set_shared_permissions(path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// Writes bytes atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), ArtifactError> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Reads a whole file with an error that names it.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, ArtifactError> {
    std::fs::read(path).map_err(|cause| ArtifactError::Read {
        path: path.to_path_buf(),
        cause,
    })
}

/// The run directory's lock file ([`RunDirLock`]).
pub const LOCK_FILE: &str = ".naohrl.lock";
/// Prefixes of the temporary files a write leaves behind when its process is killed.
const TEMPORARY_PREFIXES: [&str; 2] = [".tmp-", ".naohrl-probe"];

/// How a command holds the run directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockMode {
    /// The only writer (every unsharded command).
    Exclusive,
    /// One of several shards, which write apart (`--shard I/N`).
    Shared,
}

/// A lock on a run directory, held until dropped: the operating system's advisory lock on
/// [`LOCK_FILE`] (released when the process ends, however it ends, so a dead holder never
/// blocks), with each holder's pid written in the file to be named to the next one.
#[derive(Debug)]
pub struct RunDirLock {
    _file: std::fs::File,
    /// Temporary files of killed writers removed on taking an exclusive lock.
    pub removed_temporaries: usize,
}

impl RunDirLock {
    /// Locks `dir` (created if needed) as `mode` for `holder` (e.g. `naohrl train`), or
    /// fails with [`ArtifactError::Locked`] naming the pid that holds it.
    pub fn acquire(dir: &Path, mode: LockMode, holder: &str) -> Result<RunDirLock, ArtifactError> {
        ensure_dir(dir)?;
        let path = dir.join(LOCK_FILE);
        let err = |cause| ArtifactError::Write {
            path: path.clone(),
            cause,
        };
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(err)?;
        let locked = match mode {
            LockMode::Exclusive => file.try_lock(),
            LockMode::Shared => file.try_lock_shared(),
        };
        match locked {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(ArtifactError::Locked {
                    dir: dir.to_path_buf(),
                    holder: holders(&path),
                })
            }
            Err(std::fs::TryLockError::Error(cause)) => return Err(err(cause)),
        }
        let line = format!("pid {} ({holder})\n", std::process::id());
        let mut removed_temporaries = 0;
        if mode == LockMode::Exclusive {
            // Alone: earlier holders' lines are stale, and so is any temporary file.
            file.set_len(0).map_err(err)?;
            removed_temporaries = remove_temporaries(dir);
        }
        file.write_all(line.as_bytes()).map_err(err)?;
        Ok(RunDirLock {
            _file: file,
            removed_temporaries,
        })
    }
}

/// The live holders named in the lock file at `path`.
fn holders(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let alive: Vec<&str> = text
        .lines()
        .filter(|line| {
            let pid = line
                .strip_prefix("pid ")
                .and_then(|rest| rest.split_whitespace().next());
            pid.is_some_and(process_alive)
        })
        .collect();
    if alive.is_empty() {
        "another naohrl process".into()
    } else {
        alive.join(", ")
    }
}

/// Whether process `pid` runs (unknown off Linux: taken as yes).
fn process_alive(pid: &str) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid).exists()
}

/// Removes the temporary files under `dir` that killed writers left (only safe while no
/// other process writes there); returns how many.
pub fn remove_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if kind.is_dir() {
            removed += remove_temporaries(&entry.path());
        } else if kind.is_file()
            && TEMPORARY_PREFIXES.iter().any(|p| name.starts_with(p))
            && std::fs::remove_file(entry.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_named_and_other_errors_keep_their_hint() {
        let full = std::io::Error::from_raw_os_error(28);
        let e = ArtifactError::Write {
            path: "/x/a.csv".into(),
            cause: full,
        };
        let text = e.to_string();
        assert!(
            text.contains("/x/a.csv") && text.contains("no space left on device"),
            "{text}"
        );
        assert!(!text.contains("writable"), "{text}");
        let denied = ArtifactError::Write {
            path: "/x/a.csv".into(),
            cause: std::io::Error::from(std::io::ErrorKind::PermissionDenied),
        };
        assert!(denied.to_string().contains("is its directory writable?"));
    }

    #[test]
    fn a_second_writer_is_refused_naming_the_first_and_a_dead_one_blocks_nothing() {
        let dir = tempfile::tempdir().unwrap();
        // A dead writer's line and a temporary file it left.
        std::fs::write(dir.path().join(LOCK_FILE), "pid 4194999 (naohrl run)\n").unwrap();
        std::fs::create_dir_all(dir.path().join("train")).unwrap();
        std::fs::write(dir.path().join("train/.tmp-abc"), "half").unwrap();
        let first = RunDirLock::acquire(dir.path(), LockMode::Exclusive, "naohrl run").unwrap();
        assert_eq!(first.removed_temporaries, 1);
        assert!(!dir.path().join("train/.tmp-abc").exists());
        // Locks are per open file, so a second open in this process conflicts like another
        // process would.
        for mode in [LockMode::Exclusive, LockMode::Shared] {
            let e = RunDirLock::acquire(dir.path(), mode, "naohrl train").unwrap_err();
            assert!(e.is_usage());
            let text = e.to_string();
            assert!(text.contains("is in use by pid"), "{text}");
            assert!(!text.contains("4194999"), "{text}");
        }
        drop(first);
        let a = RunDirLock::acquire(dir.path(), LockMode::Shared, "shard 1/2").unwrap();
        let b = RunDirLock::acquire(dir.path(), LockMode::Shared, "shard 2/2").unwrap();
        let e = RunDirLock::acquire(dir.path(), LockMode::Exclusive, "naohrl run").unwrap_err();
        assert!(e.to_string().contains("shard 1/2"), "{e}");
        drop((a, b));
        RunDirLock::acquire(dir.path(), LockMode::Exclusive, "naohrl run").unwrap();
    }

    #[test]
    fn failed_write_leaves_no_file_and_keeps_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        write_bytes_atomic(&path, b"old").unwrap();
        let result = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(result.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "temporary file left behind");
    }

    #[cfg(unix)]
    #[test]
    fn artifacts_are_readable_by_others() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        write_bytes_atomic(&path, b"x").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o644);
    }
}
