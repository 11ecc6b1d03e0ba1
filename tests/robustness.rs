//! naohrl eval-robustness on tiny grids (two cells, two rounds, a few control steps per
//! round): files, the success rate recomputed from the per-round distances, thread-count
//! independence, a trained-policy controller, and the bad inputs.

use std::collections::BTreeMap;
use std::path::Path;

use crate::util::{Output, TestDir};

/// Rounds cut after this many control steps (2 s: the first steps of the walk) keep the
/// tests fast.
const STEPS: &str = "robustness.max_steps_per_round=100";

/// Two slope cells and two oscillation cells (one magnitude × two frequencies).
fn tiny(t: &TestDir, run_dir: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "eval-robustness",
        "--run-dir",
        run_dir,
        "--grid",
        "uphill",
        "--grid",
        "rotating",
        "--rounds",
        "2",
        "--set",
        STEPS,
        "--set",
        "robustness.uphill_angles_deg=[0, 10]",
        "--set",
        "robustness.magnitudes_deg=[6]",
        "--set",
        "robustness.frequencies_hz=[0.125, 0.25]",
        "--json",
    ];
    args.extend_from_slice(extra);
    t.naohrl(&args)
}

/// A CSV as a header → column map and its rows.
fn read_csv(path: &Path) -> (BTreeMap<String, usize>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .enumerate()
        .map(|(i, h)| (h.to_string(), i))
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

fn num(row: &[String], header: &BTreeMap<String, usize>, column: &str) -> f64 {
    row[header[column]]
        .parse()
        .unwrap_or_else(|_| panic!("{column} = {:?} is not a number", row[header[column]]))
}

#[test]
fn tiny_grid_writes_csvs_and_plots_and_the_rate_is_mean_distance_over_course() {
    let t = TestDir::new();
    let out = tiny(&t, "run", &["--controller", "nominal", "--threads", "2"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let dir = t.join("run/robustness");
    for f in [
        "uphill.csv",
        "uphill_rounds.csv",
        "uphill_success_rate.svg",
        "uphill_max_distance.svg",
        "rotating.csv",
        "rotating_rounds.csv",
        "rotating_nominal_success_rate.svg",
    ] {
        let path = dir.join(f);
        assert!(path.exists(), "{f} missing");
        if f.ends_with(".svg") {
            let svg = std::fs::read_to_string(&path).unwrap();
            assert!(svg.contains("<svg"), "{f} is not an SVG");
            let expected = if f.starts_with("rotating") {
                "success rate"
            } else {
                "nominal"
            };
            assert!(svg.contains(expected), "{f} lacks {expected:?}");
        }
    }
    // The JSON lines: one per cell (2 + 2), then the summary.
    let lines: Vec<serde_json::Value> = out
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("stdout carries only JSON lines"))
        .collect();
    assert_eq!(lines.len(), 5, "{}", out.stdout);
    let summary = lines.last().unwrap();
    assert_eq!(summary["summary"], true);
    let course = summary["course_length_m"].as_f64().unwrap();
    assert!(
        (course - 1.645).abs() < 1e-12,
        "default course length {course}"
    );

    for (grid, cell_columns) in [
        ("uphill", vec!["angle_deg"]),
        ("rotating", vec!["magnitude_deg", "frequency_hz"]),
    ] {
        let (h, cells) = read_csv(&dir.join(format!("{grid}.csv")));
        let (rh, rounds) = read_csv(&dir.join(format!("{grid}_rounds.csv")));
        assert_eq!(cells.len(), 2, "{grid}: two cells");
        assert_eq!(rounds.len(), 4, "{grid}: two rounds per cell");
        for cell in &cells {
            let key: Vec<&String> = cell_columns.iter().map(|c| &cell[h[*c]]).collect();
            let mine: Vec<&Vec<String>> = rounds
                .iter()
                .filter(|r| cell_columns.iter().map(|c| &r[rh[*c]]).collect::<Vec<_>>() == key)
                .collect();
            assert_eq!(mine.len(), 2, "{grid} {key:?}");
            let d: Vec<f64> = mine.iter().map(|r| num(r, &rh, "distance_m")).collect();
            for (r, &di) in mine.iter().zip(&d) {
                // Cut by the step cap: credited distance = walked distance clamped to [0, L].
                assert_eq!(r[rh["end"]], "limit");
                assert_eq!(di, num(r, &rh, "walked_m").clamp(0.0, course));
            }
            let mean = (d[0] + d[1]) / 2.0;
            assert_eq!(num(cell, &h, "course_length_m"), course);
            assert!((num(cell, &h, "success_rate") - mean / course).abs() < 1e-15);
            assert!((num(cell, &h, "mean_distance_m") - mean).abs() < 1e-15);
            assert_eq!(num(cell, &h, "max_distance_m"), d[0].max(d[1]));
            let (lo, hi) = (num(cell, &h, "ci_low"), num(cell, &h, "ci_high"));
            assert!(lo <= mean / course + 1e-15 && mean / course <= hi + 1e-15);
            // Two rounds: half-width t_{0.975,1} · |f1 − f2| / 2 (clipped to [0, 1]).
            let half = 12.706_204_736 * (d[0] - d[1]).abs() / course / 2.0;
            assert!(
                (lo - (mean / course - half).max(0.0)).abs() < 1e-8,
                "{lo} {half}"
            );
            assert!(
                (hi - (mean / course + half).min(1.0)).abs() < 1e-8,
                "{hi} {half}"
            );
            // The first steps of the walk in 2 s: a positive distance, far from the course.
            assert!(d.iter().all(|&x| x > 0.0 && x < 0.3), "{d:?}");
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let t = TestDir::new();
    let one = tiny(&t, "one", &["--controller", "nominal", "--threads", "1"]);
    let two = tiny(&t, "two", &["--controller", "nominal", "--threads", "2"]);
    assert_eq!(one.status, 0, "{}", one.stderr);
    assert_eq!(two.status, 0, "{}", two.stderr);
    for f in [
        "uphill.csv",
        "uphill_rounds.csv",
        "rotating.csv",
        "rotating_rounds.csv",
    ] {
        let a = std::fs::read_to_string(t.join(&format!("one/robustness/{f}"))).unwrap();
        let b = std::fs::read_to_string(t.join(&format!("two/robustness/{f}"))).unwrap();
        assert_eq!(a, b, "{f} differs between 1 and 2 threads");
    }
    // Rounds have their own seeds: the two rounds of a cell differ.
    let (rh, rounds) = read_csv(&t.join("one/robustness/uphill_rounds.csv"));
    assert_ne!(rounds[0][rh["seed"]], rounds[1][rh["seed"]]);
    assert_ne!(rounds[0][rh["walked_m"]], rounds[1][rh["walked_m"]]);
}

#[test]
fn a_trained_policy_is_found_at_the_train_path_and_used() {
    use naohrl::nn::policy::{Actor, Normalizer};
    let t = TestDir::new();
    let mut rng = naohrl::seeding::rng_for(9, &[1]);
    let mut actor = Actor::<f32>::new(Normalizer::identity(12), &[16], 10, 0.1, &mut rng).unwrap();
    // Output biases of 2: the actor asks for about +0.096 rad on every joint, a correction
    // that visibly changes the walk (freshly initialised actors output almost 0).
    let last = *actor.net.layers().last().unwrap();
    let params = actor.net.params_mut();
    params[last.bias_offset..last.bias_offset + last.fan_out].fill(2.0);
    actor
        .save(&t.join("run/train/uphill/hrl/policy.safetensors"), &[])
        .unwrap();
    let out = t.naohrl(&[
        "eval-robustness",
        "--run-dir",
        "run",
        "--grid",
        "uphill",
        "--controller",
        "nominal",
        "--controller",
        "hrl",
        "--rounds",
        "1",
        "--set",
        STEPS,
        "--set",
        "robustness.uphill_angles_deg=[4]",
    ]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let (rh, rounds) = read_csv(&t.join("run/robustness/uphill_rounds.csv"));
    assert_eq!(rounds.len(), 2);
    assert_eq!(
        (rounds[0][0].as_str(), rounds[1][0].as_str()),
        ("nominal", "hrl")
    );
    // Same seed (common random numbers), different controller: different walk.
    assert_eq!(rounds[0][rh["seed"]], rounds[1][rh["seed"]]);
    assert_ne!(rounds[0][rh["walked_m"]], rounds[1][rh["walked_m"]]);
}

#[test]
fn bad_inputs_exit_2_with_a_clear_message() {
    let t = TestDir::new();
    let cases: [(&[&str], &str); 6] = [
        (
            &["--set", "robustness.uphill_angles_deg=[]"],
            "uphill_angles_deg is empty",
        ),
        (
            &["--set", "robustness.frequencies_hz=[0.1, -0.2]"],
            "frequencies_hz contains -0.2",
        ),
        (
            &["--set", "robustness.uphill_angles_deg=[10, 40]"],
            "40° is beyond the allowed platform angle of 35°",
        ),
        (
            &[
                "--set",
                "robustness.magnitudes_deg=[20]",
                "--set",
                "robustness.max_platform_angle_deg=15",
            ],
            "beyond the allowed",
        ),
        (&["--rounds", "0"], "robustness.rounds"),
        (
            &["--controller", "hrl"],
            "run `naohrl train --stage uphill --method hrl` first",
        ),
    ];
    for (extra, expected) in cases {
        let mut args = vec![
            "eval-robustness",
            "--run-dir",
            "run",
            "--grid",
            "uphill",
            "--set",
            STEPS,
        ];
        args.extend_from_slice(extra);
        let out = t.naohrl(&args);
        assert_eq!(out.status, 2, "{extra:?}: {}", out.stderr);
        assert!(
            out.stderr.contains(expected),
            "{extra:?}: {:?} lacks {expected:?}",
            out.stderr
        );
        assert!(
            !t.join("run/robustness/uphill.csv").exists(),
            "{extra:?} ran"
        );
    }
    // The model-based controller without a fitted model names the command that makes it,
    // before any round runs.
    let out = t.naohrl(&[
        "eval-robustness",
        "--run-dir",
        "run",
        "--grid",
        "rotating",
        "--controller",
        "model-based",
    ]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("naohrl fit-hgp"), "{}", out.stderr);
    assert!(!t.join("run/robustness").exists());
}

/// `sweep-feedback` tries every gain set on every platform of `feedback.sweep_slopes_deg`
/// and picks the set with the fewest falls over all of them, then the lowest error.
#[test]
fn the_feedback_sweep_picks_the_gains_that_hold_across_its_slopes() {
    let t = TestDir::new();
    let out = t.naohrl(&[
        "sweep-feedback",
        "--stage",
        "uphill",
        "--run-dir",
        "run",
        "--set",
        "feedback.sweep_pitch_rad_per_m_step=[0.0, 0.08]",
        "--set",
        "feedback.sweep_roll_rad_per_m_step=[0]",
        "--set",
        "feedback.sweep_pitch_per_tilt=[0, 1]",
        "--set",
        "feedback.sweep_slopes_deg=[-7, 8]",
        "--set",
        "feedback.sweep_episodes=2",
        "--set",
        "feedback.sweep_max_steps=60",
        "--json",
    ]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let (h, rows) = read_csv(&t.join("run/feedback_sweep/uphill.csv"));
    // 4 sets × 2 platforms (7 − 7 = 0°, 7 + 8 = 15°), then one row per set over both.
    assert_eq!(rows.len(), 4 * 2 + 4);
    let platforms: Vec<&str> = rows.iter().map(|r| r[h["platform"]].as_str()).collect();
    assert_eq!(&platforms[..2], ["flat", "pitch:15"]);
    assert!(platforms[8..].iter().all(|p| *p == "all"));
    for (k, all) in rows[8..].iter().enumerate() {
        let per: Vec<&Vec<String>> = rows[2 * k..2 * k + 2].iter().collect();
        let falls: f64 = per.iter().map(|r| num(r, &h, "falls")).sum();
        assert_eq!(num(all, &h, "falls"), falls);
        assert_eq!(num(all, &h, "episodes"), 4.0);
    }
    let summary: serde_json::Value =
        serde_json::from_str(out.stdout.lines().last().unwrap()).unwrap();
    let best = &summary["best"];
    let fewest = rows[8..]
        .iter()
        .map(|r| num(r, &h, "falls"))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best["falls"].as_f64().unwrap(), fewest);
    let error = |r: &Vec<String>| {
        r[h["mean_ss_cop_error_m"]]
            .parse::<f64>()
            .unwrap_or(f64::INFINITY)
    };
    let lowest = rows[8..]
        .iter()
        .filter(|r| num(r, &h, "falls") == fewest)
        .map(error)
        .fold(f64::INFINITY, f64::min);
    let best_error = best["error_m"].as_f64().unwrap_or(f64::INFINITY);
    assert_eq!(best_error, lowest, "{best}");
}

#[test]
fn a_run_trained_under_another_gait_is_named_when_evaluated_without_its_config() {
    let t = TestDir::new();
    std::fs::create_dir_all(t.join("run")).unwrap();
    // What `naohrl run --config configs/slope-gait.toml` would have written.
    t.write(
        "run/config.toml",
        "base = \"default.toml\"\nname = \"slope\"\n[gait]\nslope_follow_per_rad = 1.0\n",
    );
    std::fs::write(
        t.join("run/default.toml"),
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/default.toml"))
            .unwrap(),
    )
    .unwrap();
    let out = tiny(&t, "run", &["--controller", "nominal"]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("warning: ") && out.stderr.contains("[gait]"),
        "{}",
        out.stderr
    );
    assert!(out.stderr.contains("--config"), "{}", out.stderr);
    // Under the config it was trained with, nothing to say.
    let same = tiny(
        &t,
        "run",
        &["--controller", "nominal", "--config", "run/config.toml"],
    );
    assert_eq!(same.status, 0, "{}", same.stderr);
    assert!(!same.stderr.contains("warning: "), "{}", same.stderr);
}
