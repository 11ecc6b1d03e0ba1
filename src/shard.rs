//! Sharding (`--shard I/N` on `train`, `eval-robustness` and `run`; `naohrl merge`): which
//! work items shard I of N owns, the manifest a finished shard leaves, and the checks that
//! a set of shards is complete and consistent before it is merged.
//!
//! - Work items are numbered from 0 in the unsharded run's order: trial k for `train`;
//!   for `eval-robustness` every (grid, controller, cell, round) job, grids in the run's
//!   order, then controller-major, cell, round (the order of
//!   [`crate::robustness::runner::run_grid_jobs`]). Shard I (1-based, so a Slurm array
//!   index can be passed as is) owns item j exactly when `j mod N = I − 1`: round-robin
//!   keeps the shards' loads even when cost grows along the grid.
//! - Every item already has its own seed derived from the root seed and its index
//!   ([`crate::seeding`]), and items share no state, so a shard's results are exactly the
//!   corresponding rows of the unsharded run.
//! - A shard writes its raw results and, last, `manifest.json` into
//!   `<unit>/shards/shard-I-of-N/` (a unit is `train/<stage>/<method>` or `robustness`):
//!   a directory without a manifest is a shard that did not finish.
//! - The manifest carries the effective config (command-line overrides folded in) and its
//!   hash: shards of one unit must agree on it and on N, each index 1..=N must appear
//!   exactly once, and the items done must be exactly the shard's share.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The directory of a unit's shards.
pub use crate::artifact::SHARDS_DIR;
/// A finished shard's manifest (written last).
pub const MANIFEST_FILE: &str = "manifest.json";
/// `format` of a manifest.
pub const MANIFEST_FORMAT: &str = "naohrl-shard-v1";

/// Errors of sharding (all the user's to fix: the command maps them to exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    #[error("--shard {0:?}: expected I/N with 1 <= I <= N (e.g. 2/8)")]
    Spec(String),
    #[error("{0}")]
    Incomplete(String),
    #[error("{path}: {message}")]
    Corrupt { path: String, message: String },
    #[error(transparent)]
    Artifact(#[from] crate::artifact::ArtifactError),
}

/// Shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ShardSpec {
    pub index: usize,
    pub count: usize,
}

impl ShardSpec {
    /// Whether work item `item` (0-based) is this shard's.
    pub fn owns(self, item: usize) -> bool {
        item % self.count == self.index - 1
    }

    /// The shard's directory name, `shard-I-of-N`.
    pub fn dir_name(self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }

    /// The shard that owns `item` among `count`.
    pub fn owner(item: usize, count: usize) -> ShardSpec {
        ShardSpec {
            index: item % count + 1,
            count,
        }
    }
}

impl fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for ShardSpec {
    type Err = ShardError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ShardError::Spec(s.to_string());
        let (i, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(ShardSpec { index, count })
    }
}

/// What a finished shard did, written last into its directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// `train` or `eval-robustness`.
    pub command: String,
    /// I (1-based) and N.
    pub shard: usize,
    pub shards: usize,
    /// Hash of the command and its effective config; shards of one unit must agree.
    pub config_hash: String,
    /// The effective config as TOML: merge rebuilds every output from it.
    pub config: String,
    /// `train`: the stage and method.
    #[serde(default)]
    pub stage: Option<String>,
    #[serde(default)]
    pub method: Option<String>,
    /// Work items of the whole (unsharded) run.
    pub items: usize,
    /// Work items this shard did.
    pub items_done: usize,
    /// The shard's wall time (s).
    pub wall_time_s: f64,
}

impl Manifest {
    pub fn spec(&self) -> ShardSpec {
        ShardSpec {
            index: self.shard,
            count: self.shards,
        }
    }
}

/// The directory shard `spec` of `unit` writes into.
pub fn shard_dir(unit: &Path, spec: ShardSpec) -> PathBuf {
    unit.join(SHARDS_DIR).join(spec.dir_name())
}

/// Writes the manifest (atomically; the shard's other files must already be written).
pub fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), ShardError> {
    let bytes = serde_json::to_vec_pretty(manifest).expect("a manifest serialises");
    crate::artifact::write_bytes_atomic(&dir.join(MANIFEST_FILE), &bytes)?;
    Ok(())
}

/// A checked, complete set of shards of one unit, ordered by shard index.
#[derive(Debug, Clone)]
pub struct ShardSet {
    pub count: usize,
    pub shards: Vec<(PathBuf, Manifest)>,
}

impl ShardSet {
    /// The manifest every shard agrees on (the first one).
    pub fn first(&self) -> &Manifest {
        &self.shards[0].1
    }
}

/// `dir` relative to `base` for messages.
fn show(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// Reads every shard directory under `<unit>/shards/` and checks that they form one
/// complete set: every directory has a readable manifest, all agree on N and on the config
/// hash, each index 1..=N appears exactly once, and the items done add up. `rerun` says
/// how to make a missing shard (`{shard}` is replaced by its `I/N`).
/// Every problem is listed, each naming its shards, in one error.
pub fn read_shard_set(unit: &Path, base: &Path, rerun: &str) -> Result<ShardSet, ShardError> {
    let dir = unit.join(SHARDS_DIR);
    let label = show(unit, base);
    let mut problems: Vec<String> = Vec::new();
    let mut shards: Vec<(PathBuf, Manifest)> = Vec::new();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| ShardError::Incomplete(format!("{}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    entries.sort();
    for path in entries {
        let manifest_path = path.join(MANIFEST_FILE);
        let bytes = match std::fs::read(&manifest_path) {
            Ok(b) => b,
            Err(_) => {
                problems.push(format!(
                    "{} has no {MANIFEST_FILE}: that shard did not finish (rerun it, or delete \
                     the directory)",
                    show(&path, base)
                ));
                continue;
            }
        };
        match serde_json::from_slice::<Manifest>(&bytes) {
            Ok(m) if m.format == MANIFEST_FORMAT && m.shard >= 1 && m.shard <= m.shards => {
                shards.push((path, m))
            }
            Ok(_) | Err(_) => problems.push(format!(
                "{} is not a {MANIFEST_FORMAT} manifest",
                show(&manifest_path, base)
            )),
        }
    }
    if shards.is_empty() && problems.is_empty() {
        problems.push(format!("{label}: no shards in {}", show(&dir, base)));
    }
    let names = |list: &[&(PathBuf, Manifest)]| -> String {
        list.iter()
            .map(|(p, m)| format!("{} ({})", m.spec(), show(p, base)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    // N and config must agree.
    let mut by_count: BTreeMap<usize, Vec<&(PathBuf, Manifest)>> = BTreeMap::new();
    let mut by_hash: BTreeMap<&str, Vec<&(PathBuf, Manifest)>> = BTreeMap::new();
    for s in &shards {
        by_count.entry(s.1.shards).or_default().push(s);
        by_hash.entry(s.1.config_hash.as_str()).or_default().push(s);
    }
    if by_count.len() > 1 {
        let groups: Vec<String> = by_count
            .iter()
            .map(|(n, list)| format!("N = {n}: {}", names(list)))
            .collect();
        problems.push(format!(
            "{label}: shards of different shard counts: {} (delete the stale ones)",
            groups.join("; ")
        ));
    }
    if by_hash.len() > 1 {
        let groups: Vec<String> = by_hash
            .iter()
            .map(|(h, list)| format!("config {}…: {}", &h[..h.len().min(12)], names(list)))
            .collect();
        problems.push(format!(
            "{label}: shards made from different configs: {} (rerun the stale ones with the \
             same config and seed)",
            groups.join("; ")
        ));
    }
    if by_count.len() == 1 && problems.is_empty() {
        let count = *by_count.keys().next().expect("one count");
        let mut by_index: BTreeMap<usize, Vec<&(PathBuf, Manifest)>> = BTreeMap::new();
        for s in &shards {
            by_index.entry(s.1.shard).or_default().push(s);
        }
        for list in by_index.values().filter(|l| l.len() > 1) {
            problems.push(format!(
                "{label}: shard {} appears {} times: {} (keep one)",
                list[0].1.spec(),
                list.len(),
                list.iter()
                    .map(|(p, _)| show(p, base))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let missing: Vec<ShardSpec> = (1..=count)
            .map(|index| ShardSpec { index, count })
            .filter(|s| !by_index.contains_key(&s.index))
            .collect();
        if !missing.is_empty() {
            let list: Vec<String> = missing.iter().map(ShardSpec::to_string).collect();
            problems.push(format!(
                "{label}: missing shard{} {}: run {}",
                if missing.len() > 1 { "s" } else { "" },
                list.join(", "),
                rerun.replace("{shard}", &missing[0].to_string())
            ));
        }
        for (path, m) in &shards {
            let share = (0..m.items).filter(|&j| m.spec().owns(j)).count();
            if m.items_done != share || m.items != shards[0].1.items {
                problems.push(format!(
                    "{}: {} of {} items done, its share is {share} of {}",
                    show(path, base),
                    m.items_done,
                    m.items,
                    shards[0].1.items
                ));
            }
        }
    }
    if !problems.is_empty() {
        return Err(ShardError::Incomplete(problems.join("\n")));
    }
    shards.sort_by_key(|(_, m)| m.shard);
    Ok(ShardSet {
        count: shards[0].1.shards,
        shards,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_shards_partition_the_items_round_robin() {
        let s: ShardSpec = "2/3".parse().unwrap();
        assert_eq!(s, ShardSpec { index: 2, count: 3 });
        assert_eq!(s.to_string(), "2/3");
        assert_eq!(s.dir_name(), "shard-2-of-3");
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", "", "-1/2"] {
            assert!(bad.parse::<ShardSpec>().is_err(), "{bad:?}");
        }
        // Every item belongs to exactly one shard, and owner() names it.
        for item in 0..20 {
            let owners: Vec<usize> = (1..=3)
                .filter(|&index| ShardSpec { index, count: 3 }.owns(item))
                .collect();
            assert_eq!(owners, vec![item % 3 + 1]);
            assert_eq!(ShardSpec::owner(item, 3).index, owners[0]);
        }
        assert!((0..5).all(|j| ShardSpec { index: 1, count: 1 }.owns(j)));
    }

    fn manifest(shard: usize, shards: usize, hash: &str) -> Manifest {
        Manifest {
            format: MANIFEST_FORMAT.into(),
            command: "train".into(),
            shard,
            shards,
            config_hash: hash.into(),
            config: String::new(),
            stage: None,
            method: None,
            items: 7,
            items_done: (0..7).filter(|j| j % shards == shard - 1).count(),
            wall_time_s: 1.0,
        }
    }

    fn put(unit: &Path, dir: &str, m: &Manifest) {
        let d = unit.join(SHARDS_DIR).join(dir);
        std::fs::create_dir_all(&d).unwrap();
        write_manifest(&d, m).unwrap();
    }

    fn problems(unit: &Path) -> String {
        read_shard_set(unit, unit, "`naohrl x --shard {shard}`")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_set_is_refused_with_every_missing_duplicate_or_mismatched_shard_named() {
        let tmp = tempfile::tempdir().unwrap();
        let unit = tmp.path();
        put(unit, "shard-1-of-3", &manifest(1, 3, "aaaa"));
        put(unit, "shard-3-of-3", &manifest(3, 3, "aaaa"));
        let e = problems(unit);
        assert!(
            e.contains("missing shard 2/3") && e.contains("--shard 2/3"),
            "{e}"
        );

        put(unit, "shard-2-of-3", &manifest(2, 3, "aaaa"));
        let set = read_shard_set(unit, unit, "").unwrap();
        assert_eq!(set.count, 3);
        let order: Vec<usize> = set.shards.iter().map(|(_, m)| m.shard).collect();
        assert_eq!(order, [1, 2, 3]);

        put(unit, "shard-2-of-3-copy", &manifest(2, 3, "aaaa"));
        let e = problems(unit);
        assert!(e.contains("shard 2/3 appears 2 times"), "{e}");
        assert!(e.contains("shard-2-of-3-copy"), "{e}");
        std::fs::remove_dir_all(unit.join("shards/shard-2-of-3-copy")).unwrap();

        put(unit, "shard-3-of-3", &manifest(3, 3, "bbbb"));
        let e = problems(unit);
        assert!(e.contains("different configs"), "{e}");
        assert!(e.contains("config bbbb…: 3/3 (shards/shard-3-of-3)"), "{e}");
        put(unit, "shard-3-of-3", &manifest(3, 3, "aaaa"));

        put(unit, "shard-1-of-2", &manifest(1, 2, "aaaa"));
        let e = problems(unit);
        assert!(
            e.contains("different shard counts") && e.contains("N = 2: 1/2"),
            "{e}"
        );
        std::fs::remove_dir_all(unit.join("shards/shard-1-of-2")).unwrap();

        std::fs::create_dir_all(unit.join("shards/shard-9-of-9")).unwrap();
        let e = problems(unit);
        assert!(e.contains("shard-9-of-9 has no manifest.json"), "{e}");
        std::fs::remove_dir_all(unit.join("shards/shard-9-of-9")).unwrap();

        let mut short = manifest(2, 3, "aaaa");
        short.items_done -= 1;
        put(unit, "shard-2-of-3", &short);
        let e = problems(unit);
        assert!(e.contains("1 of 7 items done, its share is 2"), "{e}");
    }
}
