//! Sharding: a tiny train and eval-robustness run as 3 shards in 3 concurrent processes and
//! merged gives the bits of the same run unsharded (wall times aside, which differ between
//! any two runs); merge refuses a missing shard, a duplicated shard and shards of another
//! config, naming them, and writes nothing then.

use std::path::Path;
use std::process::{Command, Stdio};

use crate::util::{Output, TestDir};

/// Small networks, short episodes (as tests/train.rs).
const TRAIN: [&str; 22] = [
    "--set",
    "train.max_steps_per_episode=120",
    "--set",
    "train.eval_episodes=2",
    "--set",
    "ddpg.actor_hidden=[16,16]",
    "--set",
    "ddpg.critic_hidden=[16,16]",
    "--set",
    "ddpg.batch_size=8",
    "--set",
    "ddpg.learning_starts=16",
    "--set",
    "ddpg.random_steps=20",
    "--set",
    "train.checkpoint_interval=2",
    "train",
    "--stage",
    "uphill",
    "--method",
    "ddpg",
    "--episodes",
];

/// Two slope cells and two oscillation cells, three rounds each, 100 steps per round.
const ROBUSTNESS: [&str; 17] = [
    "--set",
    "robustness.max_steps_per_round=100",
    "--set",
    "robustness.uphill_angles_deg=[0, 10]",
    "--set",
    "robustness.magnitudes_deg=[6]",
    "--set",
    "robustness.frequencies_hz=[0.125, 0.25]",
    "eval-robustness",
    "--grid",
    "uphill",
    "--grid",
    "rotating",
    "--controller",
    "nominal",
    "--rounds",
    "3",
];

fn train_args(shard: Option<&str>) -> Vec<String> {
    let mut a: Vec<String> = ["--run-dir", "run", "--threads", "1"]
        .iter()
        .chain(TRAIN.iter())
        .chain(["3", "--trials", "4"].iter())
        .map(|s| s.to_string())
        .collect();
    if let Some(s) = shard {
        a.extend(["--shard".to_string(), s.to_string()]);
    }
    a
}

fn robustness_args(shard: Option<&str>, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["--run-dir", "run", "--threads", "1"]
        .iter()
        .chain(extra.iter())
        .chain(ROBUSTNESS.iter())
        .map(|s| s.to_string())
        .collect();
    if let Some(s) = shard {
        a.extend(["--shard".to_string(), s.to_string()]);
    }
    a
}

/// Runs one naohrl process per argument list, all at once, and waits for every one.
fn concurrently(t: &TestDir, runs: &[Vec<String>]) {
    let children: Vec<_> = runs
        .iter()
        .map(|args| {
            Command::new(env!("CARGO_BIN_EXE_naohrl"))
                .args(args)
                .current_dir(t.path())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawn naohrl")
        })
        .collect();
    for (args, child) in runs.iter().zip(children) {
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {stderr}");
    }
}

fn run(t: &TestDir, args: &[String]) -> Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = t.naohrl(&args);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    out
}

/// A CSV without its wall-clock columns (the only values that differ between two runs).
fn without_wall_time(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<bool> = header.iter().map(|h| !h.contains("wall")).collect();
    assert!(
        keep.iter().any(|k| !k),
        "{} has no wall-time column",
        path.display()
    );
    std::iter::once(header.join(","))
        .chain(lines.map(|l| {
            l.split(',')
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(f, _)| f)
                .collect::<Vec<_>>()
                .join(",")
        }))
        .collect::<Vec<_>>()
        .join("\n")
}

fn refused(t: &TestDir, needles: &[&str]) {
    let out = t.naohrl(&["merge", "run"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    for needle in needles {
        assert!(
            out.stderr.contains(needle),
            "{needle:?} not in {}",
            out.stderr
        );
    }
    // Nothing was written.
    assert!(!t.join("run/robustness/uphill.csv").exists());
    assert!(!t.join("run/train/uphill/ddpg/episodes.csv").exists());
}

#[test]
fn three_shards_merged_give_the_unsharded_bits_and_bad_sets_are_refused() {
    let whole = TestDir::new();
    assert_eq!(run(&whole, &train_args(None)).status, 0);
    assert_eq!(run(&whole, &robustness_args(None, &[])).status, 0);

    let sharded = TestDir::new();
    let shards = ["1/3", "2/3", "3/3"];
    let train: Vec<_> = shards.iter().map(|s| train_args(Some(s))).collect();
    concurrently(&sharded, &train);
    let robustness: Vec<_> = shards
        .iter()
        .map(|s| robustness_args(Some(s), &[]))
        .collect();
    concurrently(&sharded, &robustness);
    // Shards write only their share, and no merged output.
    let unit = sharded.join("run/train/uphill/ddpg");
    let shard2 = std::fs::read_to_string(unit.join("shards/shard-2-of-3/episodes.csv")).unwrap();
    let trials: Vec<&str> = shard2
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(trials, ["1", "1", "1"], "shard 2/3 runs trial 1 only");
    assert!(!unit.join("episodes.csv").exists());
    assert!(!sharded.join("run/robustness/uphill.csv").exists());

    let merged = sharded.naohrl(&["--json", "merge", "run"]);
    assert_eq!(merged.status, 0, "{}", merged.stderr);
    let summary: serde_json::Value = serde_json::from_str(merged.stdout.trim()).unwrap();
    assert_eq!(summary["merged"].as_array().unwrap().len(), 2, "{summary}");

    let compare = |t: &TestDir| {
        let (a, b) = (whole.join("run"), t.join("run"));
        // Evaluations are deterministic, bit for bit, with no wall-clock column.
        let evals = "train/uphill/ddpg/evaluations.csv";
        assert_eq!(
            std::fs::read(a.join(evals)).unwrap(),
            std::fs::read(b.join(evals)).unwrap(),
            "{evals}"
        );
        for csv in ["train/uphill/ddpg/episodes.csv", "train/uphill/table1.csv"] {
            assert_eq!(
                without_wall_time(&a.join(csv)),
                without_wall_time(&b.join(csv)),
                "{csv}"
            );
        }
        for file in [
            "train/uphill/ddpg/cop_first_last.csv",
            "train/uphill/ddpg/learning_curve.svg",
            "train/uphill/ddpg/policy.safetensors",
            "train/uphill/ddpg/policy_trial3.safetensors",
            "train/uphill/learning_curve.svg",
            "robustness/uphill.csv",
            "robustness/uphill_rounds.csv",
            "robustness/rotating.csv",
            "robustness/rotating_rounds.csv",
            "robustness/uphill_success_rate.svg",
            "robustness/rotating_nominal_success_rate.svg",
        ] {
            let (x, y) = (
                std::fs::read(a.join(file)).unwrap(),
                std::fs::read(b.join(file)).unwrap_or_default(),
            );
            assert!(
                x == y,
                "{file} differs between the whole and the merged run"
            );
        }
    };
    compare(&sharded);

    // From here on every refused merge must leave these absent.
    std::fs::remove_file(sharded.join("run/robustness/uphill.csv")).unwrap();
    std::fs::remove_file(unit.join("episodes.csv")).unwrap();

    // A missing shard.
    let shards_dir = sharded.join("run/robustness/shards");
    let aside = sharded.join("aside");
    std::fs::rename(shards_dir.join("shard-2-of-3"), &aside).unwrap();
    refused(
        &sharded,
        &[
            "robustness: missing shard 2/3",
            "naohrl eval-robustness --shard 2/3",
        ],
    );
    std::fs::rename(&aside, shards_dir.join("shard-2-of-3")).unwrap();

    // A duplicated shard (a copy under another name).
    let copy = unit.join("shards/shard-1-of-3-copy");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["episodes.csv", "manifest.json"] {
        std::fs::copy(unit.join("shards/shard-1-of-3").join(f), copy.join(f)).unwrap();
    }
    refused(
        &sharded,
        &[
            "shard 1/3 appears 2 times",
            "train/uphill/ddpg/shards/shard-1-of-3,",
            "shard-1-of-3-copy",
        ],
    );
    std::fs::remove_dir_all(&copy).unwrap();

    // A shard of another config (another seed) and one of another N.
    let reseeded = robustness_args(Some("3/3"), &["--seed", "9"]);
    assert_eq!(run(&sharded, &reseeded).status, 0);
    refused(
        &sharded,
        &["different configs", "3/3 (robustness/shards/shard-3-of-3)"],
    );
    assert_eq!(run(&sharded, &robustness_args(Some("3/3"), &[])).status, 0);
    assert_eq!(run(&sharded, &robustness_args(Some("1/2"), &[])).status, 0);
    refused(&sharded, &["different shard counts", "N = 2: 1/2"]);
    std::fs::remove_dir_all(shards_dir.join("shard-1-of-2")).unwrap();

    // Restored: merging again gives the same bits.
    let merged = sharded.naohrl(&["merge", "run"]);
    assert_eq!(merged.status, 0, "{}", merged.stderr);
    compare(&sharded);

    // Nothing to merge, and a sharded pipeline without its shared steps.
    let empty = TestDir::new();
    std::fs::create_dir_all(empty.join("run")).unwrap();
    let out = empty.naohrl(&["merge", "run"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("no shards to merge"), "{}", out.stderr);
    let out = empty.naohrl(&["--run-dir", "run", "run", "--shard", "1/2"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("naohrl run --until pretrain"),
        "{}",
        out.stderr
    );
    let out = empty.naohrl(&[
        "--run-dir",
        "run",
        "train",
        "--stage",
        "uphill",
        "--method",
        "nominal",
        "--shard",
        "4/3",
    ]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("4/3"), "{}", out.stderr);
}

/// The quick config without its slowest method (model-based).
const QUICK_CHEAP: [&str; 4] = [
    "--set",
    "train.methods=[\"hrl\", \"ddpg\", \"feedback\", \"nominal\"]",
    "--set",
    "robustness.controllers=[\"nominal\", \"hrl\"]",
];

/// Every CSV under `train/` and `robustness/` of a run directory but the shards' own,
/// wall-clock columns left out.
fn csvs(run_dir: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![run_dir.join("train"), run_dir.join("robustness")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                if !path.ends_with("shards") {
                    stack.push(path);
                }
            } else if path.extension().is_some_and(|e| e == "csv") {
                let text = std::fs::read_to_string(&path).unwrap();
                let text = if text.lines().next().unwrap_or("").contains("wall") {
                    without_wall_time(&path)
                } else {
                    text
                };
                let name = path.strip_prefix(run_dir).unwrap().display().to_string();
                out.push((name, text));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_local_script_runs_the_pipeline_as_2_shards_like_one_unsharded_run() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/quick.toml");
    let mut common = vec!["--config", config, "--run-dir", "run"];
    common.extend(QUICK_CHEAP);

    let whole = TestDir::new();
    let mut args = common.clone();
    args.extend(["--threads", "2", "run"]);
    let out = whole.naohrl(&args);
    assert_eq!(out.status, 0, "{}", out.stderr);

    let sharded = TestDir::new();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/local-shards.sh");
    let out = Command::new("sh")
        .arg(script)
        .arg("2")
        .args(&common)
        .env("NAOHRL", env!("CARGO_BIN_EXE_naohrl"))
        .env("LOG_DIR", "logs")
        .current_dir(sharded.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for log in ["train-shard-2-of-2.log", "robustness-shard-2-of-2.log"] {
        let text = std::fs::read_to_string(sharded.join("logs").join(log)).unwrap();
        assert!(text.contains("shard 2/2"), "{log}: {text}");
    }

    let (a, b) = (csvs(&whole.join("run")), csvs(&sharded.join("run")));
    assert!(
        a.len() >= 12,
        "{:?}",
        a.iter().map(|c| &c.0).collect::<Vec<_>>()
    );
    assert_eq!(
        a.iter().map(|c| &c.0).collect::<Vec<_>>(),
        b.iter().map(|c| &c.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert_eq!(x, y, "{name} differs between the whole and the sharded run");
    }
    // The merges stamped every step: a plain run has nothing left to do.
    let report = std::fs::read_to_string(sharded.join("run/report.md")).unwrap();
    assert!(report.contains("## Training: rotating"), "{report}");
    assert!(report.contains("### rotating"), "{report}");
    let mut args = common.clone();
    args.push("run");
    let out = sharded.naohrl(&args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(
        !out.stderr.lines().any(|l| l.ends_with(" ...")),
        "{}",
        out.stderr
    );
}
