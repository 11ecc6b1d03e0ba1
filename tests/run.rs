//! `naohrl run`: the whole pipeline on `configs/quick.toml`, skipping up-to-date steps.

use crate::util::TestDir;

fn quick_config() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/configs/quick.toml").to_string()
}

fn steps_run(stderr: &str) -> Vec<String> {
    stderr
        .lines()
        .filter_map(|l| l.strip_prefix("run: ")?.strip_suffix(" ..."))
        .map(str::to_string)
        .collect()
}

#[test]
fn quick_run_writes_the_report_then_skips_and_reruns_only_what_a_change_touches() {
    let t = TestDir::new();
    let config = quick_config();
    let args = ["--config", config.as_str(), "--run-dir", "q", "run"];
    let first = t.naohrl(&args);
    assert_eq!(first.status, 0, "{}", first.stderr);
    assert_eq!(
        steps_run(&first.stderr),
        [
            "collect",
            "fit-hgp",
            "pretrain",
            "train-uphill",
            "train-rotating",
            "eval-robustness"
        ]
    );
    let report = std::fs::read_to_string(t.join("q/report.md")).unwrap();
    for section in [
        "## Wall time per step",
        "## Hierarchical GP",
        "## Pre-training",
        "## Training: uphill",
        "## Training: rotating",
        "### uphill",
        "### rotating",
        "| hrl |",
        "| model-based |",
        "| ddpg |",
        "| nominal |",
    ] {
        assert!(
            report.contains(section),
            "report lacks {section:?}:\n{report}"
        );
    }
    let dataset_before = std::fs::read(t.join("q/dataset.mcap")).unwrap();

    let second = t.naohrl(&args);
    assert_eq!(second.status, 0, "{}", second.stderr);
    assert!(steps_run(&second.stderr).is_empty(), "{}", second.stderr);

    let changed = t.naohrl(&[
        "--config",
        config.as_str(),
        "--run-dir",
        "q",
        "--set",
        "train.trials=1",
        "run",
    ]);
    assert_eq!(changed.status, 0, "{}", changed.stderr);
    assert_eq!(
        steps_run(&changed.stderr),
        ["train-uphill", "train-rotating", "eval-robustness"]
    );
    assert_eq!(
        std::fs::read(t.join("q/dataset.mcap")).unwrap(),
        dataset_before
    );

    // A bad config fails before any work and leaves every artifact as it was.
    let bad = t.naohrl(&[
        "--config",
        config.as_str(),
        "--run-dir",
        "q",
        "--set",
        "train.trials=-1",
        "run",
    ]);
    assert_eq!(bad.status, 2, "{}", bad.stderr);
    assert!(bad.stderr.contains("trials"), "{}", bad.stderr);
    assert_eq!(
        std::fs::read(t.join("q/dataset.mcap")).unwrap(),
        dataset_before
    );
}
