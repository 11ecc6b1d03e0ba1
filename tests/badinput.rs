//! The bad-input corpus (issue #8): every command fed malformed TOML, unknown keys, wrong
//! types, out-of-range values, bad `--set`s, missing and corrupt artifacts, mismatched
//! dimensions, unknown names and unwritable outputs. Each case must
//!
//! - exit with the status of docs/design.md section 9: 2 for bad usage, bad config and
//!   input artifacts that are missing, corrupt or of the wrong shape (the fix is the
//!   user's: remake them); 1 for failures to write;
//! - print exactly one stderr line, `error: ...`, naming the file, key or artifact and what
//!   to do (the case's needles), never a panic;
//! - leave every file of the run directory as it was (same bytes, same modification time:
//!   not even rewritten with the same content) and add none (the lock file aside, which
//!   names the last writer).
//!
//! One small valid run directory (collect, fit-hgp and pretrain at tiny sizes) is built
//! once and copied for every case.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use naohrl::nn::{Actor, Normalizer};
use naohrl::seeding::rng_for;
use naohrl::task::{ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

use crate::util::{Output, TestDir};

/// Tiny sizes (those of `configs/quick.toml` and `tests/train.rs`, smaller still): the
/// base run directory takes about a second to make. Grids, rounds and episodes are tiny
/// too, so that a case that wrongly got past its checks would still finish quickly.
const TINY_TOML: &str = r#"name = "tiny"
seed = 1

[collect]
episodes = 4
steps_per_episode = 60

[hgp]
max_exact_points = 150
inducing_points = 50
max_iters = 10
representative_states = 6
candidate_actions = 4
cem_iterations = 2
cem_population = 16
cem_elites = 4

[pretrain]
max_epochs = 50
patience = 20

[ddpg]
actor_hidden = [16, 16]
critic_hidden = [16, 16]
batch_size = 8
random_steps = 20
learning_starts = 16

[train]
episodes_uphill = 1
trials = 1
max_steps_per_episode = 5

[robustness]
grids = ["uphill"]
rounds = 1
max_steps_per_round = 5
uphill_angles_deg = [0.0]
"#;

/// What a case plants in its test directory (the run directory is `run/` in it) before
/// the command runs.
type Plant = Box<dyn Fn(&Path)>;

struct Case {
    what: &'static str,
    /// Command line; `--config tiny.toml` and `--run-dir run` are added unless given.
    args: Vec<&'static str>,
    plant: Plant,
    status: i32,
    /// Substrings of the error line: the file, key or artifact, and the fix.
    needles: Vec<&'static str>,
}

fn case(what: &'static str, args: &[&'static str], status: i32, needles: &[&'static str]) -> Case {
    Case {
        what,
        args: args.to_vec(),
        plant: Box::new(|_| {}),
        status,
        needles: needles.to_vec(),
    }
}

impl Case {
    fn plant(mut self, plant: impl Fn(&Path) + 'static) -> Case {
        self.plant = Box::new(plant);
        self
    }
}

fn write(path: &Path, bytes: &[u8]) {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(path, bytes).unwrap();
}

fn truncate(path: &Path, keep_fraction: f64) {
    let bytes = std::fs::read(path).unwrap();
    let keep = (bytes.len() as f64 * keep_fraction) as usize;
    std::fs::write(path, &bytes[..keep]).unwrap();
}

/// An actor file of the given observation dimension and hidden widths.
fn write_actor(path: &Path, obs_dim: usize, hidden: &[usize]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut rng = rng_for(5, &[1]);
    Actor::<f32>::new(
        Normalizer::identity(obs_dim),
        hidden,
        ACTION_DIM,
        ACTION_BOUND_RAD,
        &mut rng,
    )
    .unwrap()
    .save(path, &[])
    .unwrap();
}

/// Replaces a directory of the run by a plain file, so nothing can be written under it.
fn block_with_file(path: &Path) {
    if path.is_dir() {
        std::fs::remove_dir_all(path).unwrap();
    }
    write(path, b"not a directory");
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

/// Every file under `dir`: its bytes and modification time. The run directory's lock file
/// aside: it names each writer that takes the directory, and a command that got as far as
/// writing (then failed to) takes it.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (Vec<u8>, SystemTime)> {
    let mut files = BTreeMap::new();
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
                let modified = std::fs::metadata(&path).unwrap().modified().unwrap();
                files.insert(
                    path.strip_prefix(dir).unwrap().to_path_buf(),
                    (bytes, modified),
                );
            }
        }
    }
    files
}

fn naohrl(t: &TestDir, args: &[&str]) -> Output {
    let mut all: Vec<&str> = Vec::new();
    if !args.contains(&"--config") {
        all.extend(["--config", "tiny.toml"]);
    }
    if !args.contains(&"--run-dir") {
        all.extend(["--run-dir", "run"]);
    }
    all.extend(args);
    t.naohrl(&all)
}

/// collect → fit-hgp → pretrain at tiny sizes.
fn base_run_dir() -> TestDir {
    let t = TestDir::new();
    t.write("tiny.toml", TINY_TOML);
    for command in ["collect", "fit-hgp", "pretrain"] {
        let out = naohrl(&t, &[command]);
        assert_eq!(out.status, 0, "base run dir, {command}: {}", out.stderr);
    }
    for file in [
        "dataset.mcap",
        "hgp/model.json",
        "hgp/arrays.safetensors",
        "hgp/action_table.csv",
        "actor_pretrained.safetensors",
        "pretrain/loss_curve.csv",
    ] {
        assert!(
            t.join("run").join(file).is_file(),
            "base run dir lacks {file}"
        );
    }
    t
}

fn running_as_root() -> bool {
    std::process::Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

fn corpus() -> Vec<Case> {
    let hrl_train: &[&str] = &["train", "--stage", "uphill", "--method", "hrl"];
    let mut cases = vec![
        // ---- The config file.
        case(
            "malformed TOML",
            &["--config", "malformed.toml", "collect"],
            2,
            &[
                "malformed.toml",
                "line 4",
                "column 9",
                "in [collect]",
                "stage = uphill",
            ],
        )
        .plant(|t| {
            write(
                &t.join("malformed.toml"),
                b"name = \"x\"\n[collect]\nepisodes = 3\nstage = uphill\n",
            )
        }),
        case(
            "unknown key",
            &["--config", "unknown.toml", "fit-hgp"],
            2,
            &[
                "unknown.toml",
                "line 4",
                "in [collect]",
                "episodez",
                "expected one of",
                "`episodes`",
            ],
        )
        .plant(|t| {
            write(
                &t.join("unknown.toml"),
                b"name = \"x\"\nseed = 1\n[collect]\nepisodez = 3\n",
            )
        }),
        case(
            "unknown section",
            &["--config", "section.toml", "pretrain"],
            2,
            &[
                "section.toml",
                "line 3",
                "bogus",
                "expected one of",
                "`collect`",
            ],
        )
        .plant(|t| {
            write(
                &t.join("section.toml"),
                b"name = \"x\"\nseed = 1\n[bogus]\na = 1\n",
            )
        }),
        case(
            "wrong type",
            &[
                "--config",
                "type.toml",
                "train",
                "--stage",
                "uphill",
                "--method",
                "ddpg",
            ],
            2,
            &[
                "type.toml",
                "line 4",
                "in [collect]",
                "episodes = \"three\"",
                "expected usize",
            ],
        )
        .plant(|t| {
            write(
                &t.join("type.toml"),
                b"name = \"x\"\nseed = 1\n[collect]\nepisodes = \"three\"\n",
            )
        }),
        case(
            "missing config file",
            &["--config", "nope.toml", "eval-robustness"],
            2,
            &["nope.toml", "No such file", "--config", "configs/"],
        ),
        // ---- Out-of-range values, one per section.
        case(
            "collect.episodes = 0",
            &["--set", "collect.episodes=0", "collect"],
            2,
            &["collect.episodes", "at least 1"],
        ),
        case(
            "negative task value",
            &[
                "--set",
                "task.max_episode_s=-5",
                "train",
                "--stage",
                "uphill",
                "--method",
                "nominal",
            ],
            2,
            &["task.max_episode_s", "-5"],
        ),
        case(
            "negative sim value",
            &["--set", "sim.platform_length_m=-1", "rollout"],
            2,
            &["sim.platform_length_m", "-1", "positive"],
        ),
        case(
            "negative robustness frequency",
            &[
                "--set",
                "robustness.frequencies_hz=[0.1, -0.2]",
                "eval-robustness",
            ],
            2,
            &["robustness", "frequencies_hz", "-0.2"],
        ),
        case(
            "hgp size 0",
            &["--set", "hgp.representative_states=0", "fit-hgp"],
            2,
            &["hgp.representative_states", "at least 1"],
        ),
        case(
            "hgp offset limits not one per joint group",
            &["--set", "hgp.offset_limit_rad=[0.1]", "fit-hgp"],
            2,
            &[
                "hgp.offset_limit_rad",
                "1 values for",
                "collect.action_joints",
            ],
        ),
        case(
            "hgp offset limit out of range",
            &["--set", "hgp.offset_limit_rad=[0.1, -0.01]", "fit-hgp"],
            2,
            &["hgp.offset_limit_rad", "[0, 0.2]"],
        ),
        case(
            "hgp inducing points 0",
            &["--set", "hgp.inducing_points=0", "fit-hgp"],
            2,
            &["hgp.inducing_points", "max_exact_points"],
        ),
        case(
            "ddpg out of range",
            &[
                "--set",
                "ddpg.gamma=1.5",
                "train",
                "--stage",
                "uphill",
                "--method",
                "ddpg",
            ],
            2,
            &["ddpg.gamma", "1.5"],
        ),
        case(
            "NaN in the config",
            &["--set", "task.fall_reward=nan", "run"],
            2,
            &["task.fall_reward", "NaN", "finite"],
        ),
        case(
            "name not a directory name",
            &["--set", "name=../elsewhere", "run"],
            2,
            &["name", "\"../elsewhere\"", "letters, digits"],
        ),
        case(
            "negative count",
            &["--set", "train.trials=-1", "run"],
            2,
            &["train.trials=-1", "expected usize"],
        ),
        // ---- --set.
        case(
            "--set into a value",
            &["--set", "collect.episodes.x=3", "collect"],
            2,
            &[
                "collect.episodes.x=3",
                "episodes is a value, not a section",
                "section.key=value",
            ],
        ),
        case(
            "--set without '='",
            &["--set", "collect.episodes", "collect"],
            2,
            &["collect.episodes", "no '='", "section.key=value"],
        ),
        case(
            "--set unknown key",
            &[
                "--set",
                "collect.episodes=3",
                "--set",
                "ddpg.gamm=0.9",
                "pretrain",
            ],
            2,
            &["ddpg.gamm=0.9", "unknown field `gamm`", "`gamma`"],
        ),
        case(
            "--set wrong type",
            &["--set", "ddpg.actor_hidden=64", "pretrain"],
            2,
            &["ddpg.actor_hidden=64", "expected a sequence"],
        ),
        case(
            "--set unknown variant",
            &["--set", "collect.stage=sideways", "collect"],
            2,
            &["collect.stage=sideways", "`uphill`"],
        ),
        case(
            "--set bad platform spec",
            &["--set", "stages.uphill=pitch:abc", "rollout"],
            2,
            &["stages.uphill=pitch:abc", "pitch:DEG"],
        ),
        // ---- Missing artifacts: each downstream command names the command that makes it.
        case(
            "fit-hgp without dataset.mcap",
            &["fit-hgp"],
            2,
            &["run/dataset.mcap", "run `naohrl collect` first"],
        )
        .plant(|t| std::fs::remove_file(t.join("run/dataset.mcap")).unwrap()),
        case(
            "fit-hgp --dataset missing",
            &["fit-hgp", "--dataset", "elsewhere.mcap"],
            2,
            &["elsewhere.mcap", "naohrl collect"],
        ),
        case(
            "pretrain without hgp/",
            &["pretrain"],
            2,
            &["run/hgp/action_table.csv", "run `naohrl fit-hgp` first"],
        )
        .plant(|t| std::fs::remove_dir_all(t.join("run/hgp")).unwrap()),
        case(
            "train hrl without the pretrained actor",
            hrl_train,
            2,
            &[
                "run/actor_pretrained.safetensors",
                "run `naohrl pretrain` first",
            ],
        )
        .plant(|t| std::fs::remove_file(t.join("run/actor_pretrained.safetensors")).unwrap()),
        case(
            "train model-based without hgp/",
            &["train", "--stage", "uphill", "--method", "model-based"],
            2,
            &["run/hgp", "naohrl fit-hgp"],
        )
        .plant(|t| std::fs::remove_dir_all(t.join("run/hgp")).unwrap()),
        case(
            "eval-robustness without trained policies",
            &["eval-robustness"],
            2,
            &[
                "run/train/uphill/hrl/policy.safetensors",
                "run `naohrl train --stage uphill --method hrl` first",
            ],
        ),
        case(
            "rollout of a missing policy",
            &["rollout", "--controller", "policy:run/none.safetensors"],
            2,
            &["run/none.safetensors", "naohrl pretrain", "naohrl train"],
        ),
        // ---- Corrupt artifacts.
        case(
            "truncated dataset.mcap",
            &["fit-hgp"],
            2,
            &["run/dataset.mcap", "truncated", "naohrl collect"],
        )
        .plant(|t| truncate(&t.join("run/dataset.mcap"), 0.6)),
        case(
            "garbage dataset.mcap",
            &["pretrain"],
            2,
            &["run/dataset.mcap", "not an MCAP file", "naohrl collect"],
        )
        .plant(|t| write(&t.join("run/dataset.mcap"), b"garbage\n")),
        case(
            "garbage hgp/model.json",
            &["train", "--stage", "uphill", "--method", "model-based"],
            2,
            &["run/hgp", "model.json", "naohrl fit-hgp"],
        )
        .plant(|t| write(&t.join("run/hgp/model.json"), b"garbage\n")),
        case(
            "truncated hgp/arrays.safetensors",
            &["rollout", "--controller", "hgp:run/hgp"],
            2,
            &["run/hgp", "arrays.safetensors", "naohrl fit-hgp"],
        )
        .plant(|t| truncate(&t.join("run/hgp/arrays.safetensors"), 0.5)),
        case(
            "hgp/ without arrays.safetensors",
            &["eval-robustness", "--controller", "model-based"],
            2,
            &["run/hgp/arrays.safetensors", "naohrl fit-hgp"],
        )
        .plant(|t| std::fs::remove_file(t.join("run/hgp/arrays.safetensors")).unwrap()),
        case(
            "garbage action table",
            &["pretrain"],
            2,
            &["run/hgp/action_table.csv", "naohrl fit-hgp"],
        )
        .plant(|t| {
            let path = t.join("run/hgp/action_table.csv");
            let mut text = std::fs::read_to_string(&path).unwrap();
            text.push_str("1,2,three\n");
            write(&path, text.as_bytes());
        }),
        case(
            "garbage pretrained actor",
            hrl_train,
            2,
            &["run/actor_pretrained.safetensors", "naohrl pretrain"],
        )
        .plant(|t| write(&t.join("run/actor_pretrained.safetensors"), b"garbage\n")),
        case(
            "truncated pretrained actor",
            hrl_train,
            2,
            &["run/actor_pretrained.safetensors", "naohrl pretrain"],
        )
        .plant(|t| truncate(&t.join("run/actor_pretrained.safetensors"), 0.5)),
        case(
            "garbage policy for rollout",
            &[
                "rollout",
                "--controller",
                "policy:run/actor_pretrained.safetensors",
            ],
            2,
            &["run/actor_pretrained.safetensors", "naohrl pretrain"],
        )
        .plant(|t| {
            write(
                &t.join("run/actor_pretrained.safetensors"),
                b"\x08\0\0\0\0\0\0\0{}garbage",
            )
        }),
        // ---- Mismatched dimensions.
        case(
            "policy of another state dimension",
            &["eval-robustness", "--controller", "hrl"],
            2,
            &[
                "run/train/uphill/hrl/policy.safetensors",
                "12",
                "naohrl train --stage uphill --method hrl",
            ],
        )
        .plant(|t| {
            write_actor(
                &t.join("run/train/uphill/hrl/policy.safetensors"),
                STATE_DIM - 1,
                &[16, 16],
            )
        }),
        case(
            "pretrained actor of other hidden widths",
            hrl_train,
            2,
            &[
                "run/actor_pretrained.safetensors",
                "actor_hidden",
                "naohrl pretrain",
            ],
        )
        .plant(|t| write_actor(&t.join("run/actor_pretrained.safetensors"), STATE_DIM, &[8])),
        case(
            "hgp model of another state dimension",
            &["rollout", "--controller", "hgp:run/hgp"],
            2,
            &["run/hgp", "dimensions", "naohrl fit-hgp"],
        )
        .plant(|t| {
            let path = t.join("run/hgp/model.json");
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains("\"state_dim\": 12"));
            write(
                &path,
                text.replace("\"state_dim\": 12", "\"state_dim\": 11")
                    .as_bytes(),
            );
        }),
        case(
            "action table of another width",
            &["pretrain"],
            2,
            &["run/hgp/action_table.csv", "12-d state", "naohrl fit-hgp"],
        )
        .plant(|t| {
            write(
                &t.join("run/hgp/action_table.csv"),
                b"s0,mu0,sigma0,expected_cost\n1,2,3,4\n",
            )
        }),
        // ---- Unknown names and bad flags.
        case(
            "unknown method",
            &["train", "--stage", "uphill", "--method", "sac"],
            2,
            &[
                "unknown method \"sac\"",
                "hrl, model-based, ddpg, feedback or nominal",
            ],
        ),
        case(
            "unknown stage",
            &["train", "--stage", "sideways", "--method", "ddpg"],
            2,
            &[
                "'sideways'",
                "--stage",
                "possible values: uphill, downhill, rotating",
                "--help",
            ],
        ),
        case(
            "unknown grid",
            &["eval-robustness", "--grid", "sideways"],
            2,
            &["'sideways'", "--grid", "rotating-both"],
        ),
        case(
            "unknown controller",
            &["eval-robustness", "--controller", "sac"],
            2,
            &[
                "robustness.controllers",
                "\"sac\"",
                "robustness.controller_specs",
                "nominal",
            ],
        ),
        case(
            "unknown platform spec",
            &["rollout", "--platform", "tilt:3"],
            2,
            &["tilt:3", "unknown kind \"tilt\"", "pitch:DEG"],
        ),
        case(
            "NaN platform angle",
            &["rollout", "--platform", "pitch:nan"],
            2,
            &["pitch:nan", "not finite"],
        ),
        case(
            "unknown controller spec",
            &["rollout", "--controller", "foo:bar"],
            2,
            &["foo:bar", "hgp:DIR or feedback:GAINS"],
        ),
        case(
            "unknown bench",
            &["bench", "foo"],
            2,
            &["'foo'", "sim, gp, nn, hgp, train"],
        ),
        case(
            "an argument of another bench target",
            &["bench", "gp", "--run-model"],
            2,
            &["'--run-model'"],
        ),
        case(
            "the export of bench gp, removed",
            &["bench", "gp", "--export-dir", "x"],
            2,
            &["'--export-dir'"],
        ),
        case(
            "a research probe, removed from bench",
            &["bench", "held-effect"],
            2,
            &["'held-effect'", "sim, gp, nn, hgp, train"],
        ),
        case(
            "unknown command",
            &["fly"],
            2,
            &["'fly'", "--help", "collect, fit-hgp, pretrain"],
        ),
        case(
            "--threads 0",
            &["--threads", "0", "rollout"],
            2,
            &["--threads", "at least 1"],
        ),
        case(
            "--threads not a number",
            &["--threads", "two", "rollout"],
            2,
            &["'two'", "--threads"],
        ),
        case(
            "negative --seed",
            &["--seed=-1", "rollout"],
            2,
            &["'-1'", "--seed"],
        ),
        // Used to be accepted, then run for ever with no output (issue #18).
        case(
            "physics rate far too high",
            &[
                "--set",
                "sim.physics_hz=100000",
                "--set",
                "sim.control_hz=50",
                "rollout",
            ],
            2,
            &["sim.physics_hz", "100000", "[50, 5000]"],
        ),
        case(
            "physics rate 1e9",
            &["--set", "sim.physics_hz=1e9", "rollout"],
            2,
            &["sim.physics_hz", "[50, 5000]"],
        ),
        case(
            "control rate too high",
            &[
                "--set",
                "sim.physics_hz=5000",
                "--set",
                "sim.control_hz=2500",
                "rollout",
            ],
            2,
            &["sim.control_hz", "[1, 1000]"],
        ),
        // Used to exit 1 as a failure to write, after reading the config.
        case(
            "--run-dir naming a file",
            &["--run-dir", "run/dataset.mcap", "collect"],
            2,
            &["--run-dir run/dataset.mcap", "not a directory"],
        ),
        case(
            "rollout --speed 0",
            &["rollout", "--live", "127.0.0.1:0", "--speed", "0"],
            2,
            &["--speed", "positive"],
        ),
        case(
            "rollout --speed without --live",
            &["rollout", "--speed", "2"],
            2,
            &["--live"],
        ),
        case(
            "rollout --live with a bad address",
            &["rollout", "--live", "localhost"],
            2,
            &["--live", "localhost"],
        ),
        case(
            "rollout --episodes 0",
            &["rollout", "--episodes", "0"],
            2,
            &["--episodes", "at least 1"],
        ),
        case(
            "collect --episodes 0",
            &["collect", "--episodes", "0"],
            2,
            &["collect.episodes", "at least 1"],
        ),
        case(
            "train --trials 0",
            &[
                "train", "--stage", "uphill", "--method", "ddpg", "--trials", "0",
            ],
            2,
            &["--trials", "at least 1"],
        ),
        case(
            "eval-robustness --rounds 0",
            &["eval-robustness", "--rounds", "0"],
            2,
            &["robustness.rounds", "at least 1"],
        ),
        case(
            "train without --stage",
            &["train", "--method", "ddpg"],
            2,
            &["--stage is required", "uphill, downhill or rotating"],
        ),
        // ---- Outputs that cannot be written: status 1, nothing written or overwritten.
        case(
            "run directory under a file",
            &["--run-dir", "run/dataset.mcap/sub", "collect"],
            1,
            &["run/dataset.mcap/sub", "--run-dir"],
        ),
        case(
            "run: run directory under a file",
            &["--run-dir", "run/dataset.mcap/sub", "run"],
            1,
            &["run/dataset.mcap/sub", "--run-dir"],
        ),
        case(
            "pretrain/ blocked by a file",
            &["pretrain"],
            1,
            &["run/pretrain", "--run-dir"],
        )
        .plant(|t| block_with_file(&t.join("run/pretrain"))),
        case(
            "fit-hgp: hgp/ blocked by a file",
            &["fit-hgp"],
            1,
            &["run/hgp", "--run-dir"],
        )
        .plant(|t| block_with_file(&t.join("run/hgp"))),
        case(
            "train output blocked by a file",
            &["train", "--stage", "uphill", "--method", "nominal"],
            1,
            &["run/train/uphill/nominal", "--run-dir"],
        )
        .plant(|t| block_with_file(&t.join("run/train/uphill/nominal"))),
        case(
            "robustness/ blocked by a file",
            &["eval-robustness", "--controller", "nominal"],
            1,
            &["run/robustness", "--run-dir"],
        )
        .plant(|t| block_with_file(&t.join("run/robustness"))),
        case(
            "recording under a file",
            &["rollout", "--record", "run/dataset.mcap/episode.mcap"],
            1,
            &["run/dataset.mcap/episode.mcap", "--record"],
        ),
    ];
    if running_as_root() {
        eprintln!("badinput: running as root, which ignores permissions: read-only cases skipped");
    } else {
        use std::os::unix::fs::PermissionsExt;
        let read_only = |dir: PathBuf| {
            std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).unwrap()
        };
        cases.push(
            case(
                "read-only run directory",
                &["collect"],
                1,
                &["run", "writable"],
            )
            .plant(move |t| read_only(t.join("run"))),
        );
        cases.push(
            case("read-only hgp/", &["fit-hgp"], 1, &["run/hgp", "writable"])
                .plant(move |t| read_only(t.join("run/hgp"))),
        );
    }
    cases
}

#[test]
fn every_bad_input_exits_with_one_line_that_says_what_to_do_and_touches_nothing() {
    let base = base_run_dir();
    let mut failures = Vec::new();
    for case in corpus() {
        let t = TestDir::new();
        t.write("tiny.toml", TINY_TOML);
        copy_dir(&base.join("run"), &t.join("run"));
        (case.plant)(t.path());
        let before = snapshot(&t.join("run"));
        let out = naohrl(&t, &case.args);
        let after = snapshot(&t.join("run"));
        restore_permissions(&t.join("run"));

        let lines: Vec<&str> = out.stderr.lines().collect();
        let line = lines.first().copied().unwrap_or("");
        // The table of the corpus, shown with --nocapture.
        println!(
            "| {} | `{}` | {} | {} |",
            case.what,
            case.args.join(" "),
            out.status,
            line
        );
        let mut problems = Vec::new();
        if out.status != case.status {
            problems.push(format!(
                "exit status {} (expected {})",
                out.status, case.status
            ));
        }
        if lines.len() != 1 || !line.starts_with("error: ") {
            problems.push(format!(
                "{} stderr lines, not one `error: ` line",
                lines.len()
            ));
        }
        let missing: Vec<_> = case.needles.iter().filter(|n| !line.contains(*n)).collect();
        if !missing.is_empty() {
            problems.push(format!("message lacks {missing:?}"));
        }
        if !out.stdout.is_empty() {
            problems.push("wrote to stdout".into());
        }
        for (path, state) in &before {
            match after.get(path) {
                None => problems.push(format!("deleted {}", path.display())),
                Some(s) if s != state => problems.push(format!("rewrote {}", path.display())),
                Some(_) => {}
            }
        }
        for path in after.keys().filter(|p| !before.contains_key(*p)) {
            problems.push(format!("created {}", path.display()));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{} ({:?}): {}\n    stderr: {}",
                case.what,
                case.args,
                problems.join("; "),
                out.stderr.trim_end().replace('\n', "\n            ")
            ));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

fn restore_permissions(dir: &Path) {
    use std::os::unix::fs::PermissionsExt;
    for d in [dir.to_path_buf(), dir.join("hgp")] {
        if d.is_dir() {
            let _ = std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755));
        }
    }
}

/// Every key of the config (the embedded default, serialised whole) appears in the
/// configuration reference, `docs/config.md`, as `section.key`.
#[test]
fn docs_config_md_documents_every_config_key() {
    let reference = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/config.md"))
        .expect("docs/config.md");
    let config = naohrl::config::Config::embedded_default();
    let table: toml::Table = toml::from_str(&config.to_toml()).unwrap();
    let mut missing = Vec::new();
    for (section, value) in &table {
        let keys: Vec<String> = match value.as_table() {
            Some(t) => t.keys().map(|k| format!("{section}.{k}")).collect(),
            None => vec![section.clone()],
        };
        for key in keys {
            if !reference.contains(&format!("`{key}`")) {
                missing.push(key);
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/config.md does not document {missing:?}"
    );
    // And every key it documents exists (a removed key leaves no row behind).
    let known: Vec<String> = table
        .iter()
        .flat_map(|(section, value)| match value.as_table() {
            Some(t) => t.keys().map(|k| format!("{section}.{k}")).collect(),
            None => vec![section.clone()],
        })
        .collect();
    let stale: Vec<&str> = reference
        .lines()
        .filter_map(|l| l.strip_prefix("| `")?.split('`').next())
        .filter(|key| !key.starts_with('[')) // the sections' table
        .filter(|key| !known.iter().any(|k| k == key))
        .collect();
    assert!(
        stale.is_empty(),
        "docs/config.md documents no such key: {stale:?}"
    );
}
