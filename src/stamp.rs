//! Hashing and step stamps, one scheme for all: a config hash is SHA-256 over
//! length-prefixed parts ([`hash_parts`]), written as lower-case hex ([`hex`]). The
//! pipeline's steps, the shards' manifests and the trial checkpoints' fingerprints all use
//! it, and a finished step leaves a [`Stamp`] in `<run dir>/stamps/<step>.json`.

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

/// What a finished pipeline step leaves behind.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Stamp {
    pub step: String,
    pub config_hash: String,
    /// Paths relative to the run directory that must exist for the step to count as done.
    pub outputs: Vec<String>,
    pub wall_time_s: f64,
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

/// The stamp of `step` if it records `config_hash` and every output it names still exists.
pub fn up_to_date(run_dir: &Path, step: &str, config_hash: &str) -> Option<Stamp> {
    let bytes = std::fs::read(stamp_path(run_dir, step)).ok()?;
    let stamp: Stamp = serde_json::from_slice(&bytes).ok()?;
    let outputs_exist = stamp.outputs.iter().all(|o| run_dir.join(o).exists());
    (stamp.config_hash == config_hash && outputs_exist).then_some(stamp)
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
    fn a_stamp_is_up_to_date_only_with_its_hash_and_outputs() {
        let dir = tempfile::tempdir().unwrap();
        let stamp = Stamp {
            step: "collect".into(),
            config_hash: "h".into(),
            outputs: vec!["out.txt".into()],
            wall_time_s: 1.5,
        };
        write_stamp(dir.path(), &stamp).unwrap();
        assert!(
            up_to_date(dir.path(), "collect", "h").is_none(),
            "output missing"
        );
        std::fs::write(dir.path().join("out.txt"), b"x").unwrap();
        assert_eq!(up_to_date(dir.path(), "collect", "h"), Some(stamp));
        assert!(up_to_date(dir.path(), "collect", "other").is_none());
    }
}
