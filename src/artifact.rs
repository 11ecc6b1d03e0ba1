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
        "cannot create or write to directory {path}: {cause} (make it writable or choose \
         another --run-dir)"
    )]
    RunDir {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot write {path}: {cause} (is its directory writable?)")]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot read {path}: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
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

#[cfg(test)]
mod tests {
    use super::*;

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
