//! naohrl train on the real robot with tiny budgets: every method writes its outputs, an
//! interrupted run resumes to the same bits as an uninterrupted one (whatever the thread
//! count), and bad input exits with status 2 and a message that says what to do.

use std::path::Path;

use naohrl::nn::{Actor, Normalizer};
use naohrl::rl::Ddpg;
use naohrl::seeding::rng_for;
use naohrl::task::{ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

use crate::util::{Output, TestDir};

/// Small networks and short episodes (120 control steps reach physical single support),
/// two greedy evaluation episodes per evaluation.
const TINY: [&str; 16] = [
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
];

fn train(t: &TestDir, extra: &[&str]) -> Output {
    train_with(t, &[], extra)
}

/// As [`train`], with more `--set` overrides after the tiny ones (a `--set` after the
/// subcommand would replace the global list).
fn train_with(t: &TestDir, sets: &[&str], extra: &[&str]) -> Output {
    let mut args = vec!["--run-dir", "run"];
    args.extend(TINY);
    for set in sets {
        args.extend(["--set", set]);
    }
    args.push("train");
    args.extend(extra);
    let out = t.naohrl(&args);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    out
}

/// Writes an actor file with the given observation dimension and hidden widths.
fn write_actor(path: &Path, obs_dim: usize, hidden: &[usize]) {
    let mut rng = rng_for(5, &[1]);
    let actor = Actor::<f32>::new(
        Normalizer::identity(obs_dim),
        hidden,
        ACTION_DIM,
        naohrl::config::Config::embedded_default()
            .ddpg
            .action_bound_rad,
        &mut rng,
    )
    .unwrap();
    actor.save(path, &[]).unwrap();
}

fn episodes_csv_without_wall_time(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(10); // wall_time_s
            f.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_tiny_train_of_each_method_writes_all_its_outputs() {
    let t = TestDir::new();
    std::fs::create_dir_all(t.join("run")).unwrap();
    write_actor(
        &t.join("run/actor_pretrained.safetensors"),
        STATE_DIM,
        &[16, 16],
    );
    for method in ["nominal", "feedback", "ddpg", "hrl"] {
        let out = train(
            &t,
            &[
                "--stage",
                "uphill",
                "--method",
                method,
                "--episodes",
                "2",
                "--trials",
                "2",
                "--json",
            ],
        );
        assert_eq!(out.status, 0, "{method}: {}", out.stderr);
        let lines: Vec<serde_json::Value> = out
            .stdout
            .lines()
            .map(|l| serde_json::from_str(l).expect("stdout is JSON lines"))
            .collect();
        assert_eq!(lines.len(), 5, "4 episodes and a summary: {}", out.stdout);
        assert!(lines[..4]
            .iter()
            .all(|v| v["method"] == method && v["steps"] == 120));
        let summary = &lines[4];
        assert_eq!(summary["summary"], true);
        let table1 = &summary["table1"];
        assert_eq!(table1["source"], "evaluation");
        // The physical error counts fewer steps than the gait clock's.
        assert!(
            table1["steady_state_error_m"].as_f64().unwrap() > 0.0,
            "{table1}"
        );
        assert!(table1["steady_state_clock_error_m"].as_f64().unwrap() > 0.0);
        let (ss, clock) = (
            table1["ss_share"].as_f64().unwrap(),
            table1["clock_ss_share"].as_f64().unwrap(),
        );
        assert!(0.0 < ss && ss < clock && clock < 1.0, "{ss} {clock}");

        let dir = t.join(&format!("run/train/uphill/{method}"));
        let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert_eq!(csv.lines().count(), 5, "{csv}");
        assert!(csv.starts_with(
            "trial,episode,mean_ss_cop_error_m,mean_clock_ss_cop_error_m,ss_steps,clock_ss_steps"
        ));
        // Evaluations before the first and after the last episode, 2 episodes each, per
        // trial.
        let evals = std::fs::read_to_string(dir.join("evaluations.csv")).unwrap();
        assert_eq!(evals.lines().count(), 1 + 2 * 2 * 2, "{evals}");
        for file in [
            "learning_curve.svg",
            "cop_first_last.svg",
            "cop_first_last.csv",
        ] {
            assert!(dir.join(file).exists(), "{method}: {file} missing");
        }
        let cop = std::fs::read_to_string(dir.join("cop_first_last.csv")).unwrap();
        assert!(
            cop.lines().any(|l| l.starts_with("1,")),
            "first episode samples"
        );
        assert!(
            cop.lines().any(|l| l.starts_with("2,")),
            "last episode samples"
        );
        for k in 0..2 {
            assert!(dir
                .join(format!("checkpoint/trial{k}.safetensors"))
                .exists());
        }
        let has_policy = method == "ddpg" || method == "hrl";
        assert_eq!(
            dir.join("policy.safetensors").exists(),
            has_policy,
            "{method}"
        );
        if has_policy {
            // The final policy fits the task: the state plus the extras its file names
            // (train.observation_extras).
            let policy = naohrl::control::PolicyController::load(
                &dir.join("policy_trial1.safetensors"),
                STATE_DIM,
                ACTION_DIM,
                ACTION_BOUND_RAD,
                &Default::default(),
            )
            .unwrap();
            assert_eq!(policy.actor.obs_dim(), policy.inputs.dim());
        }
    }
    // The stage-level outputs list every method run so far.
    let stage = t.join("run/train/uphill");
    let table = std::fs::read_to_string(stage.join("table1.csv")).unwrap();
    let methods: Vec<&str> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(methods, ["hrl", "ddpg", "feedback", "nominal"], "{table}");
    // Learners are paired with the nominal gait on the same evaluation seeds; the
    // nominal row has no difference to itself.
    for line in table.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        let vs_nominal = fields[14];
        assert_eq!(vs_nominal.is_empty(), fields[0] == "nominal", "{line}");
    }
    let md = std::fs::read_to_string(stage.join("table1.md")).unwrap();
    assert!(md.contains("| hrl |") && md.contains("| nominal |"), "{md}");
    // Each learner against each other method, paired over both trials.
    let paired = std::fs::read_to_string(stage.join("paired.csv")).unwrap();
    let pairs: Vec<(&str, &str, &str)> = paired
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0], f[1], f[2])
        })
        .collect();
    assert_eq!(
        pairs,
        [
            ("hrl", "ddpg", "2"),
            ("hrl", "feedback", "2"),
            ("hrl", "nominal", "2"),
            ("ddpg", "hrl", "2"),
            ("ddpg", "feedback", "2"),
            ("ddpg", "nominal", "2"),
        ],
        "{paired}"
    );
    let svg = std::fs::read_to_string(stage.join("learning_curve.svg")).unwrap();
    for name in [
        "hrl (2 trials",
        "ddpg (2 trials",
        "feedback (2 trials",
        "nominal (2 trials",
        "hrl training episodes",
    ] {
        assert!(svg.contains(name), "{name} missing from the stage curve");
    }

    // model-based without its model names the command that makes it; an incomplete model
    // directory is refused with a message naming it.
    let out = train(
        &t,
        &[
            "--stage",
            "uphill",
            "--method",
            "model-based",
            "--episodes",
            "1",
        ],
    );
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("naohrl fit-hgp"), "{}", out.stderr);
    std::fs::create_dir_all(t.join("run/hgp")).unwrap();
    let out = train(
        &t,
        &[
            "--stage",
            "uphill",
            "--method",
            "model-based",
            "--episodes",
            "1",
        ],
    );
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("hgp"), "{}", out.stderr);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
}

#[test]
fn an_interrupted_run_resumed_gives_the_bits_of_an_uninterrupted_one() {
    resumed_equals_whole(&[]);
}

/// The same for a learner on the feedback baseline (its integrator restarts every
/// episode, so the checkpoint needs nothing more); its policy file names the baseline.
/// (The embedded default sets the key too; here it is set whatever the default.)
#[test]
fn an_interrupted_residual_run_resumed_gives_the_bits_of_an_uninterrupted_one() {
    let dir = resumed_equals_whole(&["train.residual_on_feedback=true"]);
    let (_, meta) = naohrl::nn::Actor::load_with_meta(
        &dir.join("run/train/downhill/ddpg/policy.safetensors"),
        &[naohrl::control::residual::RESIDUAL_META],
    )
    .unwrap();
    assert!(meta[0].as_deref().unwrap().contains("pitch_rad_per_m_step"));
    // Its checkpoints are refused by a run whose learners act alone.
    assert_resume_refused(
        &dir,
        &["train.residual_on_feedback=false"],
        &[],
        "train.residual_on_feedback = true (this run: false)",
    );
}

/// The job the resume tests interrupt and resume.
const RESUMED_JOB: [&str; 8] = [
    "--stage",
    "downhill",
    "--method",
    "ddpg",
    "--episodes",
    "4",
    "--trials",
    "2",
];

/// Resuming `dir`'s 2-trial ddpg checkpoints with `sets` and `extra` arguments is refused
/// as another config's, naming the key and both values (`difference`).
fn assert_resume_refused(dir: &TestDir, sets: &[&str], extra: &[&str], difference: &str) {
    let mut args = vec!["--resume"];
    args.extend(RESUMED_JOB);
    args.extend(extra);
    let out = train_with(dir, sets, &args);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(
        out.stderr.contains(&format!("written with {difference}")),
        "{}",
        out.stderr
    );
    assert!(out.stderr.contains("without --resume"), "{}", out.stderr);
}

/// Runs a 2-trial ddpg job whole and interrupted-then-resumed with `sets`, checks they
/// agree bit for bit, and returns the resumed run's directory.
fn resumed_equals_whole(sets: &[&str]) -> TestDir {
    let train = |t: &TestDir, extra: &[&str]| train_with(t, sets, extra);
    let whole = TestDir::new();
    let parts = TestDir::new();
    let common = RESUMED_JOB;
    let mut args = vec!["--threads", "2"];
    args.extend(common);
    let out = train(&whole, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);

    // Interrupted before episode 4 (index 3): the checkpoint on disk is the one after
    // episode 2, so the resumed run redoes episode 3.
    let mut args = vec!["--threads", "1", "--interrupt-after", "3"];
    args.extend(common);
    let out = train(&parts, &args);
    assert_ne!(out.status, 0);
    assert!(out.stderr.contains("--resume"), "{}", out.stderr);
    assert!(!parts.join("run/train/downhill/ddpg/episodes.csv").exists());
    let mut args = vec!["--threads", "1", "--resume"];
    args.extend(common);
    let out = train(&parts, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(out.stderr.contains("resuming"), "{}", out.stderr);

    let a = whole.join("run/train/downhill/ddpg");
    let b = parts.join("run/train/downhill/ddpg");
    assert_eq!(
        episodes_csv_without_wall_time(&a.join("episodes.csv")),
        episodes_csv_without_wall_time(&b.join("episodes.csv"))
    );
    for file in [
        "policy.safetensors",
        "policy_trial1.safetensors",
        "cop_first_last.csv",
        "checkpoint/trial0.safetensors",
        "checkpoint/trial1.safetensors",
    ] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        if file.starts_with("checkpoint") {
            // Checkpoints also hold the records' wall times: compare the agents whole.
            let x = Ddpg::from_checkpoint_bytes(&x, "whole").unwrap();
            let y = Ddpg::from_checkpoint_bytes(&y, "parts").unwrap();
            assert!(x.same_state_as(&y), "{file}: agents differ");
        } else {
            assert!(x == y, "{file} differs");
        }
    }
    if !sets.is_empty() {
        return parts;
    }
    // Resuming a checkpoint with another config is refused.
    assert_resume_refused(&parts, sets, &["--seed", "9"], "seed = 1 (this run: 9)");
    // So is one with another episode count (#28: it used to go on, "60/6 episodes").
    let mut fewer = RESUMED_JOB;
    fewer[5] = "3";
    let mut args = vec!["--resume"];
    args.extend(fewer);
    let out = train_with(&parts, sets, &args);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(
        out.stderr
            .contains("train.episodes_downhill (or --episodes) = 4 (this run: 3)"),
        "{}",
        out.stderr
    );
    parts
}

#[test]
fn bad_input_exits_2_and_says_what_to_do() {
    let t = TestDir::new();
    let out = train(
        &t,
        &["--stage", "uphill", "--method", "hrl", "--episodes", "1"],
    );
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("actor_pretrained.safetensors"),
        "{}",
        out.stderr
    );
    assert!(out.stderr.contains("naohrl pretrain"), "{}", out.stderr);

    std::fs::create_dir_all(t.join("run")).unwrap();
    let actor = t.join("run/actor_pretrained.safetensors");
    write_actor(&actor, STATE_DIM - 1, &[16, 16]);
    let out = train(
        &t,
        &["--stage", "uphill", "--method", "hrl", "--episodes", "1"],
    );
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("policy observation"), "{}", out.stderr);
    assert!(out.stderr.contains("12-d state"), "{}", out.stderr);

    write_actor(&actor, STATE_DIM, &[8]);
    let out = train(
        &t,
        &["--stage", "uphill", "--method", "hrl", "--episodes", "1"],
    );
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("actor_hidden"), "{}", out.stderr);

    for (args, needle) in [
        (
            vec!["--stage", "uphill", "--method", "sac"],
            "unknown method \"sac\"",
        ),
        (vec!["--stage", "sideways", "--method", "ddpg"], "sideways"),
        (vec!["--method", "ddpg"], "--stage"),
        (vec!["--stage", "uphill"], "--method"),
        (
            vec!["--stage", "uphill", "--method", "ddpg", "--trials", "0"],
            "--trials",
        ),
    ] {
        let out = train(&t, &args);
        assert_eq!(out.status, 2, "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(needle), "{args:?}: {}", out.stderr);
    }
    let out = t.naohrl(&[
        "--set",
        "train.methods=[\"sac\"]",
        "train",
        "--stage",
        "uphill",
    ]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("train.methods"), "{}", out.stderr);
    assert!(!t.join("run/train/uphill/hrl/episodes.csv").exists());
}

#[test]
fn evaluations_change_no_learner_state_and_feedback_is_thread_count_independent() {
    let common = [
        "--stage",
        "uphill",
        "--method",
        "ddpg",
        "--episodes",
        "3",
        "--trials",
        "2",
    ];
    let (with, without) = (TestDir::new(), TestDir::new());
    assert_eq!(
        train_with(&with, &["train.eval_every=1"], &common).status,
        0
    );
    let out = train_with(&without, &["train.eval_episodes=0"], &common);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let (a, b) = (
        with.join("run/train/uphill/ddpg"),
        without.join("run/train/uphill/ddpg"),
    );
    // Evaluations before and after every episode, 2 episodes each, 2 trials.
    let evals = std::fs::read_to_string(a.join("evaluations.csv")).unwrap();
    assert_eq!(evals.lines().count(), 1 + 4 * 2 * 2, "{evals}");
    assert_eq!(
        episodes_csv_without_wall_time(&a.join("episodes.csv")),
        episodes_csv_without_wall_time(&b.join("episodes.csv"))
    );
    for file in ["policy_trial0.safetensors", "policy_trial1.safetensors"] {
        assert_eq!(
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
            "{file}"
        );
    }
    // Without evaluations Table 1 says it comes from the training episodes.
    let table = std::fs::read_to_string(without.join("run/train/uphill/table1.csv")).unwrap();
    assert!(
        table.lines().nth(1).unwrap().starts_with("ddpg,training,"),
        "{table}"
    );

    // The feedback baseline: the same bits whatever the thread count.
    let runs: Vec<TestDir> = ["1", "2"]
        .iter()
        .map(|threads| {
            let t = TestDir::new();
            let out = train(
                &t,
                &[
                    "--threads",
                    threads,
                    "--stage",
                    "uphill",
                    "--method",
                    "feedback",
                    "--episodes",
                    "2",
                    "--trials",
                    "3",
                ],
            );
            assert_eq!(out.status, 0, "{}", out.stderr);
            t
        })
        .collect();
    let dir = |t: &TestDir| t.join("run/train/uphill/feedback");
    assert_eq!(
        std::fs::read(dir(&runs[0]).join("evaluations.csv")).unwrap(),
        std::fs::read(dir(&runs[1]).join("evaluations.csv")).unwrap()
    );
    assert_eq!(
        episodes_csv_without_wall_time(&dir(&runs[0]).join("episodes.csv")),
        episodes_csv_without_wall_time(&dir(&runs[1]).join("episodes.csv"))
    );
}

#[test]
fn train_serves_trial_0_live_and_changes_nothing() {
    let common = [
        "--stage",
        "uphill",
        "--method",
        "feedback",
        "--episodes",
        "2",
        "--trials",
        "2",
    ];
    let (watched, plain) = (TestDir::new(), TestDir::new());
    let mut args = vec![
        "--live",
        "127.0.0.1:0",
        "--live-every",
        "1",
        "--speed",
        "50",
    ];
    args.extend(common);
    let out = train(&watched, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("live view on ws://127.0.0.1:"),
        "{}",
        out.stderr
    );
    assert_eq!(train(&plain, &common).status, 0);
    let csv =
        |t: &TestDir| std::fs::read(t.join("run/train/uphill/feedback/evaluations.csv")).unwrap();
    assert_eq!(csv(&watched), csv(&plain));
    let mut args = vec!["--live-every", "0", "--live", "127.0.0.1:0"];
    args.extend(common);
    let out = train(&watched, &args);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("--live-every"), "{}", out.stderr);
}

/// A tiny fitted `hgp/` in `run/`: a linear CoP response to actions 0 and 5 (synthetic
/// transitions), refitting its hyperparameters every episode so that a resumed trial
/// must restore a refitted layer 2 and a part-filled on-line pool.
fn write_tiny_hgp(t: &TestDir) {
    use naohrl::dataset::Transitions;
    use naohrl::hgp::config::HgpConfig;
    use naohrl::hgp::search::level_value;
    use naohrl::task::layout::Foot;
    use rand::RngExt;
    let mut rng = rng_for(8, &[2]);
    let mut d = Transitions {
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        ..Default::default()
    };
    for i in 0..120 {
        let s: Vec<f64> = (0..STATE_DIM)
            .map(|j| {
                if j < 2 {
                    rng.random_range(-0.02..0.02)
                } else {
                    rng.random_range(-1.0..1.0)
                }
            })
            .collect();
        let a: Vec<f64> = (0..ACTION_DIM)
            .map(|_| level_value(rng.random_range(0..7), 7, 0.03))
            .collect();
        let mut next = s.clone();
        next[0] += 0.1 * a[0];
        next[1] += 0.1 * a[5];
        d.states.extend(&s);
        d.actions.extend(&a);
        d.next_states.extend(&next);
        d.rewards.push(0.0);
        d.terminated.push(false);
        d.truncated.push(false);
        d.episode.push(0);
        d.step.push(i);
        d.time_s.push(0.02 * i as f64);
        d.platform_pitch_rad.push(0.0);
        d.support_foot
            .push(if i % 2 == 0 { Foot::Left } else { Foot::Right });
    }
    let config = HgpConfig {
        max_iters: 15,
        representative_states: 3,
        candidate_actions: 12,
        action_levels: 7,
        action_range_rad: 0.03,
        search_sweeps: 1,
        cem_iterations: 1,
        cem_population: 8,
        cem_elites: 2,
        refit_every: 25,
        max_online_points: 40,
        refit_every_episodes: 1,
        online_sweeps: 0,
        ..Default::default()
    };
    let fit = naohrl::hgp::fit_hgp(&d, &config, [0.0; 2], 3).unwrap();
    naohrl::hgp::artifact::save(&t.join("run/hgp"), &fit, &config, false).unwrap();
}

/// The model-based controller learns across a trial's episodes, and its on-line state
/// used to be lost on resume (it was rebuilt from `hgp/`): the checkpoint now holds it.
#[test]
fn an_interrupted_model_based_run_resumed_gives_the_bits_of_an_uninterrupted_one() {
    let whole = TestDir::new();
    let parts = TestDir::new();
    write_tiny_hgp(&whole);
    write_tiny_hgp(&parts);
    let common = [
        "--stage",
        "uphill",
        "--method",
        "model-based",
        "--episodes",
        "4",
        "--trials",
        "1",
    ];
    let out = train(&whole, &common);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let mut args = vec!["--interrupt-after", "3"];
    args.extend(common);
    let out = train(&parts, &args);
    assert_ne!(out.status, 0);
    let mut args = vec!["--resume"];
    args.extend(common);
    let out = train(&parts, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(out.stderr.contains("resuming"), "{}", out.stderr);
    let (a, b) = (
        whole.join("run/train/uphill/model-based"),
        parts.join("run/train/uphill/model-based"),
    );
    assert_eq!(
        episodes_csv_without_wall_time(&a.join("episodes.csv")),
        episodes_csv_without_wall_time(&b.join("episodes.csv"))
    );
    assert_eq!(
        std::fs::read(a.join("evaluations.csv")).unwrap(),
        std::fs::read(b.join("evaluations.csv")).unwrap()
    );
}

/// The gait-step model's settings on a tiny real collection (3 walked gait steps per
/// 250-step episode), with a pool small enough to fill and a hyperparameter refit every
/// second episode.
const GAIT_STEP: [&str; 14] = [
    "collect.episodes=12",
    "collect.steps_per_episode=250",
    "collect.action_joints=[\"AnklePitch\", \"AnkleRoll\"]",
    "collect.hold_per_gait_step=true",
    "hgp.planner=\"gait-step\"",
    "hgp.action_range_rad=0.1",
    "hgp.representative_states=8",
    "hgp.candidate_actions=4",
    "hgp.max_iters=15",
    "hgp.refit_every=1",
    "hgp.max_online_points=5",
    "hgp.refit_every_episodes=2",
    "train.max_steps_per_episode=250",
    "train.eval_every=2",
];

/// The gait-step controller's on-line state (pool, refits, layer 2) is in the checkpoint:
/// a run interrupted and resumed gives the bits of an uninterrupted one.
#[test]
fn an_interrupted_gait_step_model_based_run_resumed_gives_the_bits_of_an_uninterrupted_one() {
    let whole = TestDir::new();
    let parts = TestDir::new();
    for t in [&whole, &parts] {
        for command in ["collect", "fit-hgp"] {
            let mut args = vec!["--run-dir", "run"];
            for set in GAIT_STEP {
                args.extend(["--set", set]);
            }
            args.push(command);
            let out = t.naohrl(&args);
            assert_eq!(out.status, 0, "{command}: {}", out.stderr);
        }
        assert!(t.join("run/hgp/gait_step.json").exists());
    }
    let common = [
        "--stage",
        "uphill",
        "--method",
        "model-based",
        "--episodes",
        "4",
        "--trials",
        "1",
    ];
    let out = train_with(&whole, &GAIT_STEP, &common);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let mut args = vec!["--interrupt-after", "3"];
    args.extend(common);
    let out = train_with(&parts, &GAIT_STEP, &args);
    assert_ne!(out.status, 0);
    let mut args = vec!["--resume"];
    args.extend(common);
    let out = train_with(&parts, &GAIT_STEP, &args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert!(out.stderr.contains("resuming"), "{}", out.stderr);
    let (a, b) = (
        whole.join("run/train/uphill/model-based"),
        parts.join("run/train/uphill/model-based"),
    );
    assert_eq!(
        episodes_csv_without_wall_time(&a.join("episodes.csv")),
        episodes_csv_without_wall_time(&b.join("episodes.csv"))
    );
    assert_eq!(
        std::fs::read(a.join("evaluations.csv")).unwrap(),
        std::fs::read(b.join("evaluations.csv")).unwrap()
    );
    // What the trial learnt is kept for robustness and rollouts (model_state.json), the
    // same after a resume, and a controller loaded with it starts in that state.
    let state = std::fs::read(a.join("model_state.json")).unwrap();
    assert_eq!(state, std::fs::read(b.join("model_state.json")).unwrap());
    assert_eq!(
        state,
        std::fs::read(a.join("model_state_trial0.json")).unwrap()
    );
    use naohrl::control::{feedback::FeedbackConfig, ControllerSpec, LoadedController};
    let (fb, task) = (
        FeedbackConfig::default(),
        naohrl::task::config::TaskConfig::default(),
    );
    let load = |state: Option<std::path::PathBuf>| {
        let spec = ControllerSpec::Hgp {
            dir: whole.join("run/hgp"),
            state,
        };
        let c = LoadedController::load(&spec, 1, &fb, &task)
            .unwrap()
            .instantiate();
        c.checkpoint_state().unwrap()
    };
    let stored: serde_json::Value = serde_json::from_slice(&state).unwrap();
    assert_eq!(load(Some(a.join("model_state.json"))), stored);
    assert_ne!(
        load(None),
        stored,
        "the trained state is not the untrained model's"
    );
}
