//! Hashing and step stamps, one scheme for all: a config hash is SHA-256 over
//! length-prefixed parts ([`hash_parts`]), written as lower-case hex ([`hex`]). The
//! pipeline's steps, the shards' manifests and the trial checkpoints' fingerprints all use
//! it, and a finished step leaves a [`Stamp`] in `<run dir>/stamps/<step>.json`: its config
//! hash, the digests of the upstream outputs it was made from, and the SHA-256 of every file
//! it made, so that a file rewritten since (by another command, another config, a killed
//! run, a flipped bit) makes the step out of date.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::artifact::{self, ArtifactError};

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut text = String::with_capacity(2 * bytes.len());
    for b in bytes {
        text.push(DIGITS[usize::from(b >> 4)] as char);
        text.push(DIGITS[usize::from(b & 0xf)] as char);
    }
    text
}

/// The bytes of a hex text of exactly `N` bytes, or `None` if it is not one.
pub fn parse_hex<const N: usize>(text: &str) -> Option<[u8; N]> {
    if text.len() != 2 * N || !text.is_ascii() {
        return None;
    }
    let mut bytes = [0u8; N];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(bytes)
}

/// SHA-256 of `bytes`, as hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// SHA-256 over length-prefixed parts, as hex: the config hash of a step, a shard or a
/// trial (the prefix keeps `["ab", "c"]` and `["a", "bc"]` apart).
pub fn hash_parts(parts: &[String]) -> String {
    let mut hasher = Sha256::new();
    for part in parts {
        hasher.update((part.len() as u64).to_le_bytes());
        hasher.update(part.as_bytes());
    }
    hex(&hasher.finalize())
}

/// What a finished pipeline step leaves behind: what made it and what it made.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Stamp {
    pub step: String,
    pub config_hash: String,
    /// The output digest ([`Stamp::digest`]) of each upstream step the step read, by step.
    pub inputs: BTreeMap<String, String>,
    /// Every file the step made, relative to the run directory, with the SHA-256 of its
    /// content when the step finished.
    pub outputs: BTreeMap<String, String>,
    pub wall_time_s: f64,
}

impl Stamp {
    /// One hash of every output file's path and content.
    pub fn digest(&self) -> String {
        digest(&self.outputs)
    }
}

/// One hash of `outputs` (path → content hash).
pub fn digest(outputs: &BTreeMap<String, String>) -> String {
    let parts: Vec<String> = outputs
        .iter()
        .flat_map(|(path, hash)| [path.clone(), hash.clone()])
        .collect();
    hash_parts(&parts)
}

/// Directories inside a step's outputs that are not results: a unit's shards (what merge
/// reads) and trial checkpoints (what `--resume` reads; they hold wall times).
const NOT_RESULTS: [&str; 2] = [artifact::SHARDS_DIR, artifact::CHECKPOINT_DIR];

/// The SHA-256 of every file under `roots` (files or directories relative to `run_dir`;
/// a missing one adds nothing), leaving out [`NOT_RESULTS`] and temporary files.
pub fn hash_outputs(
    run_dir: &Path,
    roots: &[String],
) -> Result<BTreeMap<String, String>, ArtifactError> {
    let mut files = Vec::new();
    for root in roots {
        collect_files(run_dir, Path::new(root), &mut files)?;
    }
    let mut hashes = BTreeMap::new();
    for relative in files {
        let path = run_dir.join(&relative);
        let hash = sha256_file(&path)?;
        hashes.insert(relative.to_string_lossy().replace('\\', "/"), hash);
    }
    Ok(hashes)
}

fn collect_files(
    run_dir: &Path,
    relative: &Path,
    out: &mut Vec<PathBuf>,
) -> Result<(), ArtifactError> {
    let path = run_dir.join(relative);
    let read_err = |cause| ArtifactError::Read {
        path: path.clone(),
        cause,
    };
    let Ok(meta) = std::fs::metadata(&path) else {
        return Ok(());
    };
    if meta.is_file() {
        out.push(relative.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<_> = std::fs::read_dir(&path)
        .map_err(read_err)?
        .filter_map(|e| e.ok().map(|e| e.file_name()))
        .collect();
    entries.sort();
    for name in entries {
        let text = name.to_string_lossy();
        if text.starts_with('.') || NOT_RESULTS.contains(&text.as_ref()) {
            continue;
        }
        collect_files(run_dir, &relative.join(&name), out)?;
    }
    Ok(())
}

/// SHA-256 of a file's content, as hex, read in blocks.
pub fn sha256_file(path: &Path) -> Result<String, ArtifactError> {
    let err = |cause| ArtifactError::Read {
        path: path.to_path_buf(),
        cause,
    };
    let mut file = std::fs::File::open(path).map_err(err)?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buffer).map_err(err)?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// Where the stamp of `step` lives.
pub fn stamp_path(run_dir: &Path, step: &str) -> PathBuf {
    run_dir
        .join(artifact::STAMPS_DIR)
        .join(format!("{step}.json"))
}

/// Writes `stamp` into `run_dir` (atomically).
pub fn write_stamp(run_dir: &Path, stamp: &Stamp) -> Result<(), ArtifactError> {
    let bytes = serde_json::to_vec_pretty(stamp).expect("a stamp serialises");
    artifact::write_bytes_atomic(&stamp_path(run_dir, &stamp.step), &bytes)
}

/// The stamp of `step`, if there is a readable one (a stamp of an older layout is none).
pub fn read_stamp(run_dir: &Path, step: &str) -> Option<Stamp> {
    let bytes = std::fs::read(stamp_path(run_dir, step)).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// Removes the stamp of `step`, if any: its outputs are about to change.
pub fn remove_stamp(run_dir: &Path, step: &str) -> Result<(), ArtifactError> {
    let path = stamp_path(run_dir, step);
    match std::fs::remove_file(&path) {
        Err(cause) if cause.kind() != std::io::ErrorKind::NotFound => {
            Err(ArtifactError::Write { path, cause })
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trips_and_matches_the_formatter() {
        let bytes: Vec<u8> = (0..=255).collect();
        let text = hex(&bytes);
        let formatted: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(text, formatted);
        let back: [u8; 256] = parse_hex(&text).unwrap();
        assert_eq!(back.to_vec(), bytes);
        assert!(parse_hex::<2>("abc").is_none());
        assert!(parse_hex::<1>("zz").is_none());
        assert!(parse_hex::<1>("é").is_none());
    }

    #[test]
    fn parts_are_length_prefixed() {
        let a = hash_parts(&["ab".into(), "c".into()]);
        let b = hash_parts(&["a".into(), "bc".into()]);
        assert_ne!(a, b);
        assert_eq!(a.len(), 64);
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }

    #[test]
    fn output_hashes_see_every_result_file_and_leave_out_shards_checkpoints_and_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        for file in [
            "train/uphill/table1.csv",
            "train/uphill/hrl/episodes.csv",
            "train/uphill/hrl/checkpoint/trial0.safetensors",
            "train/uphill/hrl/shards/shard-1-of-2/episodes.csv",
            "train/uphill/hrl/.tmp-x",
            "dataset.mcap",
        ] {
            std::fs::create_dir_all(run.join(file).parent().unwrap()).unwrap();
            std::fs::write(run.join(file), file).unwrap();
        }
        let roots = ["train/uphill".to_string(), "missing".to_string()];
        let hashes = hash_outputs(run, &roots).unwrap();
        let files: Vec<&str> = hashes.keys().map(String::as_str).collect();
        assert_eq!(
            files,
            ["train/uphill/hrl/episodes.csv", "train/uphill/table1.csv"]
        );
        assert_eq!(
            hashes["train/uphill/table1.csv"],
            sha256_hex(b"train/uphill/table1.csv")
        );
        let before = digest(&hashes);
        std::fs::write(run.join("train/uphill/hrl/episodes.csv"), "other").unwrap();
        assert_ne!(digest(&hash_outputs(run, &roots).unwrap()), before);
    }

    #[test]
    fn a_stamp_round_trips_and_removing_a_missing_one_is_fine() {
        let dir = tempfile::tempdir().unwrap();
        let stamp = Stamp {
            step: "collect".into(),
            config_hash: "h".into(),
            inputs: BTreeMap::new(),
            outputs: [("dataset.mcap".to_string(), "abc".to_string())].into(),
            wall_time_s: 1.5,
        };
        write_stamp(dir.path(), &stamp).unwrap();
        assert_eq!(read_stamp(dir.path(), "collect"), Some(stamp));
        remove_stamp(dir.path(), "collect").unwrap();
        assert!(read_stamp(dir.path(), "collect").is_none());
        remove_stamp(dir.path(), "collect").unwrap();
        // A stamp of the old layout (output paths only) counts as none.
        std::fs::write(
            stamp_path(dir.path(), "collect"),
            r#"{"step":"collect","config_hash":"h","outputs":["dataset.mcap"],"wall_time_s":1}"#,
        )
        .unwrap();
        assert!(read_stamp(dir.path(), "collect").is_none());
    }
}
