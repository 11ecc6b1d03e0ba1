//! The faults of issue #28, one test per item: results that used to be stale or wrong
//! silently (a run directory that did not know what made its files, `--resume` of another
//! episode count), and failures without a clear line. Each test asserts the exit status,
//! the line, and that no file that was there before changed (SHA-256 before and after);
//! those of items 1–3 assert that `run` redoes the step and that the report then matches
//! `config.toml`.
//!
//! One small pipeline run (`configs/quick.toml`, smaller still) is made once and copied
//! for every test that needs it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::util::{Output, TestDir};

fn quick_config() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/configs/quick.toml").to_string()
}

/// `configs/quick.toml` on one stage, two methods and one trial: the base run takes a few
/// seconds.
const SMALL: [&str; 10] = [
    "--set",
    "run.stages=[\"uphill\"]",
    "--set",
    "train.methods=[\"hrl\", \"nominal\"]",
    "--set",
    "train.trials=1",
    "--set",
    "robustness.grids=[\"uphill\"]",
    "--set",
    "robustness.controllers=[\"nominal\", \"hrl\"]",
];

/// `naohrl --config quick.toml SMALL... <args>` in `t` (the run directory is `run/`).
fn naohrl(t: &TestDir, args: &[&str]) -> Output {
    let config = quick_config();
    let mut all = vec!["--config", config.as_str(), "--run-dir", "run"];
    all.extend(SMALL);
    all.extend(args);
    let out = t.naohrl(&all);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    out
}

/// The base pipeline run, made once per test binary (under Cargo's temporary directory
/// for integration tests).
fn base_run() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("faults-base");
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let t = TestDir::new();
        let out = naohrl(&t, &["run"]);
        assert_eq!(out.status, 0, "base run: {}", out.stderr);
        copy_dir(&t.join("run"), &root.join("run"));
        root.join("run")
    })
}

/// A fresh test directory holding a copy of the base run as `run/`.
fn with_base_run() -> TestDir {
    let t = TestDir::new();
    copy_dir(base_run(), &t.join("run"));
    t
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// SHA-256 of every file under `dir` but the lock file (which names each writer that
/// takes the directory, so a command that got as far as writing rewrites it).
fn hashes(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if !path.ends_with(naohrl::artifact::LOCK_FILE) {
                let bytes = std::fs::read(&path).unwrap();
                let relative = path.strip_prefix(dir).unwrap().display().to_string();
                out.insert(relative, naohrl::stamp::sha256_hex(&bytes));
            }
        }
    }
    out
}

/// Every file in `before` is still there with the same content.
#[track_caller]
fn assert_unchanged(before: &BTreeMap<String, String>, dir: &Path) {
    let after = hashes(dir);
    let changed: Vec<&String> = before
        .iter()
        .filter(|(path, hash)| after.get(*path) != Some(*hash))
        .map(|(path, _)| path)
        .collect();
    assert!(changed.is_empty(), "changed or removed: {changed:?}");
}

/// The error line, checked: exactly one `error: ` line on stderr containing `needles`.
#[track_caller]
fn assert_one_line(out: &Output, status: i32, needles: &[&str]) {
    assert_eq!(out.status, status, "{}", out.stderr);
    let lines: Vec<&str> = out
        .stderr
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    let errors: Vec<&&str> = lines.iter().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "{}", out.stderr);
    for needle in needles {
        assert!(
            errors[0].contains(needle),
            "lacks {needle:?}: {}",
            errors[0]
        );
    }
}

/// The steps `run` ran (its `run: <step> ...` lines).
fn steps_run(stderr: &str) -> Vec<String> {
    stderr
        .lines()
        .filter_map(|l| l.strip_prefix("run: ")?.strip_suffix(" ..."))
        .filter(|s| !s.starts_with("train --stage"))
        .map(str::to_string)
        .collect()
}

/// Each method of `stage`'s Table 1 (its CSV) with the number of episodes its trials
/// made, from the methods' `episodes.csv`.
fn episodes_per_trial(run: &Path, stage: &str, method: &str) -> usize {
    let text =
        std::fs::read_to_string(run.join(format!("train/{stage}/{method}/episodes.csv"))).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let trial = header.iter().position(|h| *h == "trial").unwrap();
    lines
        .filter(|l| l.split(',').nth(trial) == Some("0"))
        .count()
}

/// The report and the tables match `config.toml`: every method of `[train]` at its
/// episode count, and the report names each one.
#[track_caller]
fn assert_report_matches_config(run: &Path) {
    let config = naohrl::config::Config::load(Some(&run.join("config.toml")), &[]).unwrap();
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    for stage in &config.run.stages {
        for method in &config.train.methods {
            assert_eq!(
                episodes_per_trial(run, stage.name(), method),
                config.train.episodes(*stage),
                "{stage} {method}"
            );
            assert!(report.contains(&format!("| {method} |")), "{report}");
        }
    }
}

/// Item 1: a standalone `train` with another config rewrote a method's files and Table 1
/// but not the step's stamp, and `run` then called the step (and eval-robustness, on the
/// new policies) up to date.
#[test]
fn run_redoes_a_step_whose_outputs_another_config_rewrote() {
    let t = with_base_run();
    let run = t.join("run");
    let upstream: BTreeMap<String, String> = hashes(&run)
        .into_iter()
        .filter(|(p, _)| !p.starts_with("train") && !p.starts_with("robustness"))
        .filter(|(p, _)| !p.starts_with("stamps") && p != "report.md")
        .collect();
    let out = naohrl(
        &t,
        &[
            "--set",
            "train.episodes_uphill=4",
            "train",
            "--stage",
            "uphill",
            "--method",
            "hrl",
        ],
    );
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_eq!(episodes_per_trial(&run, "uphill", "hrl"), 4);

    let out = naohrl(&t, &["run"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_eq!(
        steps_run(&out.stderr),
        ["train-uphill", "eval-robustness"],
        "{}",
        out.stderr
    );
    assert_report_matches_config(&run);
    assert_unchanged(&upstream, &run);
    // And now everything is up to date.
    let out = naohrl(&t, &["run"]);
    assert!(steps_run(&out.stderr).is_empty(), "{}", out.stderr);
}

/// Item 2: `--resume` with fewer episodes went on ("60/6 episodes (1000%)"), kept the
/// longer run's results and wrote the smaller count into the policy's metadata.
#[test]
fn resume_with_another_episode_count_is_refused_naming_both_values() {
    let t = with_base_run();
    let run = t.join("run");
    let job = [
        "train", "--stage", "uphill", "--method", "hrl", "--trials", "1",
    ];
    let mut args = job.to_vec();
    args.extend(["--episodes", "4"]);
    let out = naohrl(&t, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let before = hashes(&run);
    let mut args = job.to_vec();
    args.extend(["--episodes", "2", "--resume"]);
    let out = naohrl(&t, &args);
    assert_one_line(
        &out,
        2,
        &[
            "checkpoint",
            "train.episodes_uphill (or --episodes) = 4 (this run: 2)",
            "without --resume",
        ],
    );
    assert_unchanged(&before, &run);
}

/// Item 3: `rollout --record <run dir>/dataset.mcap` overwrote the run's dataset, and a
/// truncated dataset or a header-corrupted policy was called up to date.
#[test]
fn run_redoes_a_step_whose_files_were_damaged_and_a_recording_never_overwrites_one() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let out = naohrl(
        &t,
        &[
            "rollout",
            "--controller",
            "nominal",
            "--platform",
            "flat",
            "--record",
            "run/dataset.mcap",
        ],
    );
    assert_one_line(
        &out,
        2,
        &["run/dataset.mcap", "step collect", "record elsewhere"],
    );
    assert_unchanged(&before, &run);

    // A truncated dataset: collect is redone, and what follows from it.
    let dataset = run.join("dataset.mcap");
    let bytes = std::fs::read(&dataset).unwrap();
    std::fs::write(&dataset, &bytes[..bytes.len() / 2]).unwrap();
    let out = naohrl(&t, &["run"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(
        out.stderr
            .contains("run: collect is out of date: dataset.mcap changed"),
        "{}",
        out.stderr
    );
    assert_eq!(steps_run(&out.stderr)[0], "collect", "{}", out.stderr);
    assert_eq!(std::fs::read(&dataset).unwrap(), bytes);
    assert_report_matches_config(&run);

    // A policy whose header was corrupted: training is redone.
    let policy = run.join("train/uphill/hrl/policy.safetensors");
    let mut bytes = std::fs::read(&policy).unwrap();
    bytes[12] ^= 0x20;
    std::fs::write(&policy, &bytes).unwrap();
    let out = naohrl(&t, &["run"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_eq!(
        steps_run(&out.stderr),
        ["train-uphill", "eval-robustness"],
        "{}",
        out.stderr
    );
    assert_report_matches_config(&run);
}

/// Item 4: `train.methods = []` was accepted (training "done" in 0 s, robustness on an
/// earlier config's policies) and `["hrl", "hrl"]` trained hrl twice.
#[test]
fn an_empty_or_repeated_method_list_is_refused() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    for (methods, needle) in [("[]", "is empty"), ("[\"hrl\", \"hrl\"]", "\"hrl\" twice")] {
        let set = format!("train.methods={methods}");
        let out = naohrl(&t, &["--set", &set, "run"]);
        assert_one_line(&out, 2, &["train.methods", needle]);
        assert_unchanged(&before, &run);
    }
}

/// Item 5: `--set` on one entry of a map dropped the other entries' defaults, so that a
/// controller spec for hrl alone failed with "model-based has no entry".
#[test]
fn setting_one_map_entry_keeps_the_other_entries() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let out = naohrl(
        &t,
        &[
            "--set",
            "feedback.gains.uphill={pitch_rad_per_m_step = 0.05, roll_rad_per_m_step = 0.0}",
            "--set",
            "robustness.controller_specs.hrl=\"policy:train/{stage}/hrl/policy.safetensors\"",
            "--set",
            "robustness.controllers=[\"model-based\", \"hrl\", \"feedback\"]",
            "rollout",
            "--controller",
            "feedback:rotating",
            "--platform",
            "flat",
            "--episodes",
            "1",
        ],
    );
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_unchanged(&before, &run);
}

/// Item 6: `sine-pitch:7@1e308` passed and failed later ("step called after the episode
/// ended"); `@1000` aliased to an almost still platform at 100 Hz physics.
#[test]
fn a_platform_too_fast_to_simulate_is_refused_where_it_is_parsed() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    for frequency in ["1e308", "1000"] {
        let spec = format!("stages.rotating=\"sine-pitch:7@{frequency}\"");
        let out = naohrl(&t, &["--set", &spec, "run"]);
        assert_one_line(&out, 2, &["stages.rotating", "above 5 Hz", "alias"]);
        let platform = format!("sine-pitch:7@{frequency}");
        let out = naohrl(
            &t,
            &[
                "rollout",
                "--controller",
                "nominal",
                "--platform",
                &platform,
            ],
        );
        assert_one_line(&out, 2, &["above 5 Hz"]);
    }
    assert_unchanged(&before, &run);
}

/// Item 7: a full or closed stdout panicked (exit 101 with a backtrace).
#[test]
fn a_full_or_closed_stdout_gives_one_line_and_exit_1() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let config = quick_config();
    let args = [
        "--config",
        config.as_str(),
        "--run-dir",
        "run",
        "rollout",
        "--controller",
        "nominal",
        "--platform",
        "flat",
        "--episodes",
        "2",
    ];
    let run_with = |stdout: Stdio, close_early: bool| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_naohrl"))
            .args(args)
            .current_dir(t.path())
            .stdout(stdout)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        if close_early {
            drop(child.stdout.take());
        }
        let out = child.wait_with_output().unwrap();
        Output {
            status: out.status.code().unwrap_or(-1),
            stdout: String::new(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    };
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = run_with(Stdio::from(full), false);
    assert_one_line(
        &out,
        1,
        &["cannot write to stdout", "no space left on device"],
    );
    let out = run_with(Stdio::piped(), true);
    assert_one_line(&out, 1, &["cannot write to stdout", "broken pipe"]);
    assert_unchanged(&before, &run);
}

/// Item 8: sizes that cannot fit aborted (exit 134) asking for terabytes.
#[test]
fn a_config_too_big_for_memory_is_refused_with_the_figure() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let hrl = ["train", "--stage", "uphill", "--method", "hrl"];
    let mut args = vec!["--set", "ddpg.replay_capacity=1000000000000"];
    args.extend(hrl);
    let out = naohrl(&t, &args);
    assert_one_line(
        &out,
        2,
        &[
            "the DDPG agent needs about 148.0 TB",
            "ddpg.replay_capacity = 1000000000000",
            "this machine has",
        ],
    );
    let mut args = vec!["--set", "ddpg.actor_hidden=[65536, 65536]"];
    args.extend(hrl);
    let out = naohrl(&t, &args);
    assert_one_line(
        &out,
        2,
        &[
            "ddpg.actor_hidden = [65536, 65536]",
            "GB",
            "this machine has",
        ],
    );
    let out = naohrl(
        &t,
        &["--set", "ddpg.actor_hidden=[65536, 65536]", "pretrain"],
    );
    assert_one_line(&out, 2, &["the actor", "this machine has"]);
    assert_unchanged(&before, &run);
}

/// Starts `naohrl --config quick.toml SMALL... args` in `t` and waits until `ready(run
/// dir)` holds.
fn start(t: &TestDir, args: &[&str], ready: impl Fn(&Path) -> bool) -> std::process::Child {
    let config = quick_config();
    let mut all = vec!["--config", config.as_str(), "--run-dir", "run"];
    all.extend(SMALL);
    all.extend(args);
    let child = Command::new(env!("CARGO_BIN_EXE_naohrl"))
        .args(&all)
        .current_dir(t.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !ready(&t.join("run")) {
        assert!(started.elapsed() < Duration::from_secs(120), "never ready");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

fn temporaries(dir: &Path) -> Vec<String> {
    hashes(dir)
        .into_keys()
        .filter(|p| p.rsplit('/').next().is_some_and(|f| f.starts_with(".tmp-")))
        .collect()
}

fn signal(child: &std::process::Child, name: &str) {
    let status = Command::new("kill")
        .args([format!("-{name}"), child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

fn finish(child: std::process::Child) -> Output {
    let out = child.wait_with_output().unwrap();
    Output {
        status: out.status.code().unwrap_or(-1),
        stdout: String::new(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A long collect, under way once its temporary dataset exists.
const LONG_COLLECT: [&str; 3] = ["collect", "--episodes", "2000"];

fn collecting(run: &Path) -> bool {
    !temporaries(run).is_empty()
}

/// Item 9: SIGTERM during `collect` left a `.tmp-dataset-*.mcap` that no later command
/// removed (nor one of a process killed outright).
#[test]
fn an_interrupted_collect_leaves_no_temporary_file() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let child = start(&t, &LONG_COLLECT, collecting);
    signal(&child, "TERM");
    let out = finish(child);
    assert_one_line(&out, 143, &["interrupted by SIGTERM", "rerun"]);
    assert!(temporaries(&run).is_empty(), "{:?}", temporaries(&run));
    assert_unchanged(&before, &run);

    // Killed outright, it leaves its temporary file: the next writer removes it.
    let child = start(&t, &LONG_COLLECT, collecting);
    signal(&child, "KILL");
    finish(child);
    assert!(!temporaries(&run).is_empty());
    let out = naohrl(&t, &["run"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("removed 1 temporary files"),
        "{}",
        out.stderr
    );
    assert!(temporaries(&run).is_empty(), "{:?}", temporaries(&run));
    // Every step up to date: the run rewrote its report and nothing else.
    assert!(steps_run(&out.stderr).is_empty(), "{}", out.stderr);
    let mut results = before;
    results.remove("report.md");
    assert_unchanged(&results, &run);
}

/// Item 10: a full disk said "I/O error from writing, or reading a compression stream"
/// (collect) or suggested "is its directory writable?" (train). No file system fills up
/// here on demand: the line is checked on the error values (as here, and in the
/// `artifact` and `collect::run` unit tests), the device with stdout (item 7).
#[test]
fn a_full_disk_is_named_with_the_path_and_is_a_runtime_fault() {
    let error = naohrl::artifact::ArtifactError::Write {
        path: "run/train/uphill/hrl/episodes.csv".into(),
        cause: std::io::Error::from_raw_os_error(28),
    };
    let line = format!("error: {:#}", anyhow::Error::from(error));
    assert_eq!(
        line,
        "error: cannot write run/train/uphill/hrl/episodes.csv: no space left on device \
         (free some space, or choose another --run-dir)"
    );
    let error = anyhow::Error::from(naohrl::artifact::ArtifactError::Write {
        path: "x".into(),
        cause: std::io::Error::from_raw_os_error(28),
    });
    assert_eq!(naohrl::commands::exit_status(&error), 1);
}

/// Item 11: the smaller ones.
#[test]
fn nothing_is_written_before_a_refusal_and_json_scripts_get_the_error() {
    // config.toml used to be written before a bad URDF or a refused --shard was found.
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let out = naohrl(&t, &["--set", "sim.urdf=/nonexistent/nao.urdf", "run"]);
    assert_one_line(&out, 2, &["/nonexistent/nao.urdf"]);
    assert_unchanged(&before, &run);
    let out = naohrl(
        &t,
        &["--set", "collect.episodes=9", "run", "--shard", "1/2"],
    );
    assert_one_line(&out, 2, &["run --shard", "collect", "--until pretrain"]);
    assert_unchanged(&before, &run);

    // --json printed nothing on stdout when a command failed.
    let out = naohrl(&t, &["--json", "train", "--stage", "uphill"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    let value: serde_json::Value = serde_json::from_str(out.stdout.trim()).unwrap();
    assert_eq!(value["exit_status"], 2);
    assert!(
        value["error"].as_str().unwrap().contains("--method"),
        "{value}"
    );

    // fit-hgp --dataset <dir> exited 1 where --config <dir> exits 2.
    let out = naohrl(&t, &["fit-hgp", "--dataset", "run"]);
    assert_one_line(
        &out,
        2,
        &["--dataset run", "is a directory", "dataset.mcap"],
    );
    assert_unchanged(&before, &run);
}

/// Item 11: a truncated checkpoint with --resume named no fix; a flipped bit in a policy
/// or a checkpoint was accepted silently.
#[test]
fn damaged_policies_and_checkpoints_are_refused_with_the_fix() {
    let t = with_base_run();
    let run = t.join("run");
    let checkpoint = run.join("train/uphill/hrl/checkpoint/trial0.safetensors");
    let policy = run.join("train/uphill/hrl/policy.safetensors");
    let resume = ["train", "--stage", "uphill", "--method", "hrl", "--resume"];

    let bytes = std::fs::read(&checkpoint).unwrap();
    std::fs::write(&checkpoint, &bytes[..bytes.len() - 100]).unwrap();
    let before = hashes(&run);
    let out = naohrl(&t, &resume);
    assert_one_line(
        &out,
        2,
        &["trial0.safetensors", "truncated", "without --resume"],
    );
    assert_unchanged(&before, &run);

    // A flipped bit in the last tensor's data (the header still parses).
    let mut flipped = bytes.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x01;
    std::fs::write(&checkpoint, &flipped).unwrap();
    let before = hashes(&run);
    let out = naohrl(&t, &resume);
    assert_one_line(
        &out,
        2,
        &["trial0.safetensors", "checksum", "without --resume"],
    );
    assert_unchanged(&before, &run);

    let mut bytes = std::fs::read(&policy).unwrap();
    let last = bytes.len() - 3;
    bytes[last] ^= 0x01;
    std::fs::write(&policy, &bytes).unwrap();
    let before = hashes(&run);
    let spec = "policy:run/train/uphill/hrl/policy.safetensors";
    let out = naohrl(&t, &["rollout", "--controller", spec, "--platform", "flat"]);
    assert_one_line(&out, 2, &["policy.safetensors", "checksum", "remake it"]);
    assert_unchanged(&before, &run);
}

/// Item 11: SIGINT exited 130 without a word, and two writers on one run directory were
/// not stopped (a dead one's lock must not block).
#[test]
fn a_second_writer_is_refused_naming_the_first_and_sigint_says_what_is_kept() {
    let t = with_base_run();
    let run = t.join("run");
    let before = hashes(&run);
    let first = start(&t, &LONG_COLLECT, collecting);
    let out = naohrl(&t, &["train", "--stage", "uphill", "--method", "nominal"]);
    assert_one_line(
        &out,
        2,
        &[
            "is in use by",
            &format!("pid {} (naohrl collect)", first.id()),
            "one writer at a time",
        ],
    );
    // A reader is not a writer.
    let out = naohrl(
        &t,
        &["rollout", "--controller", "nominal", "--platform", "flat"],
    );
    assert_eq!(out.status, 0, "{}", out.stderr);
    signal(&first, "INT");
    let out = finish(first);
    assert_one_line(&out, 130, &["interrupted by SIGINT", "rerun"]);
    assert_unchanged(&before, &run);

    // The lock file still names the dead process: it blocks nothing.
    let lock = std::fs::read_to_string(run.join(naohrl::artifact::LOCK_FILE)).unwrap();
    assert!(lock.contains("naohrl collect"), "{lock}");
    let out = naohrl(&t, &["run"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(steps_run(&out.stderr).is_empty(), "{}", out.stderr);
}
