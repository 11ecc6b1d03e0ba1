//! naohrl pretrain end to end on a synthetic action table, and its bad-input paths.

use crate::util::TestDir;
use naohrl::hgp::action_table::{ActionTable, ActionTableRow};

/// A table of these states whose μ_A is a smooth function of the state (within ±0.1 rad).
fn write_table(t: &TestDir, states: Vec<Vec<f64>>) {
    let table = ActionTable {
        state_dim: 12,
        action_dim: 10,
        rows: states
            .into_iter()
            .map(|state| {
                let mean_rad = (0..10)
                    .map(|j| 0.06 * (state[j + 2] * 2.0 + state[0] * 30.0 + j as f64).sin())
                    .collect();
                ActionTableRow {
                    state,
                    mean_rad,
                    std_rad: vec![0.01; 10],
                    expected_cost: 0.5,
                    support_foot: naohrl::task::Foot::Left,
                    platform_pitch_rad: None,
                }
            })
            .collect(),
    };
    std::fs::create_dir_all(t.join("run/hgp")).unwrap();
    table
        .write_csv(&t.join("run/hgp/action_table.csv"))
        .unwrap();
}

/// `rows` synthetic states near the gait's scale.
fn synthetic_states(rows: usize) -> Vec<Vec<f64>> {
    (0..rows)
        .map(|i| {
            (0..12)
                .map(|k| ((i * 7 + k * 13) as f64 * 0.37).sin() * if k < 2 { 0.02 } else { 0.5 })
                .collect()
        })
        .collect()
}

/// A tiny dataset in `run/` (the actor's normalisation comes from its states) and `rows`
/// of its states, spread over it.
fn collect_states(t: &TestDir, rows: usize) -> Vec<Vec<f64>> {
    let out = t.naohrl(&[
        "collect",
        "--run-dir",
        "run",
        "--set",
        "collect.episodes=3",
        "--set",
        "collect.steps_per_episode=150",
    ]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let data = naohrl::dataset::read_transitions(&t.join("run/dataset.mcap")).unwrap();
    assert!(data.len() >= rows, "{} transitions", data.len());
    (0..rows)
        .map(|i| {
            let k = i * data.len() / rows;
            data.states[k * 12..(k + 1) * 12].to_vec()
        })
        .collect()
}

const QUICK: [&str; 8] = [
    "--run-dir",
    "run",
    "--set",
    "ddpg.actor_hidden=[32,32]",
    "--set",
    "pretrain.max_epochs=150",
    "--set",
    "pretrain.patience=30",
];

#[test]
fn pretrain_fits_the_table_and_writes_a_readable_actor() {
    let t = TestDir::new();
    let states = collect_states(&t, 200);
    write_table(&t, states);
    let mut args = vec!["pretrain", "--json"];
    args.extend(QUICK);
    let out = t.naohrl(&args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(out.stdout.lines().last().unwrap()).unwrap();
    let rmse = summary["val_rmse_rad"].as_f64().unwrap();
    // The targets' spread is about 0.04 rad; a fit must do far better than predicting 0.
    assert!(rmse < 0.005, "validation RMSE {rmse} rad");
    assert_eq!(summary["val_rows"], 40);

    let path = t.join("run/actor_pretrained.safetensors");
    let mut actor = naohrl::nn::Actor::load(&path, 12, 10, 0.1).unwrap();
    let a = actor.act(&[0.0; 12]).unwrap();
    assert!(a.iter().all(|v| v.abs() <= 0.1));

    // The file is plain safetensors: u64 header length, JSON header, f32 data.
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    assert_eq!(
        header["layers.0.weight"]["shape"],
        serde_json::json!([32, 12])
    );
    assert_eq!(header["layers.2.bias"]["dtype"], "F32");
    assert_eq!(header["obs_mean"]["shape"], serde_json::json!([12]));
    assert_eq!(header["__metadata__"]["format"], "naohrl-actor-v1");
    assert_eq!(header["__metadata__"]["normalisation"], "dataset");

    let csv = std::fs::read_to_string(t.join("run/pretrain/loss_curve.csv")).unwrap();
    assert!(csv.starts_with("epoch,train_mse_rad2,val_mse_rad2"));
    assert_eq!(
        csv.lines().count(),
        summary["epochs"].as_u64().unwrap() as usize + 1
    );
    let svg = std::fs::read_to_string(t.join("run/pretrain/loss_curve.svg")).unwrap();
    assert!(svg.contains("<svg"));

    // Same seed and config: the same weights, byte for byte.
    let first = bytes.clone();
    let out = t.naohrl(&args);
    assert_eq!(out.status, 0, "{}", out.stderr);
    assert_eq!(std::fs::read(&path).unwrap(), first);
}

#[test]
fn pretrain_names_the_command_that_makes_a_missing_input() {
    let t = TestDir::new();
    let out = t.naohrl(&["pretrain", "--run-dir", "run"]);
    assert_eq!(out.status, 2);
    assert!(out.stderr.contains("naohrl fit-hgp"), "{}", out.stderr);

    write_table(&t, synthetic_states(20));
    let out = t.naohrl(&["pretrain", "--run-dir", "run"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("naohrl collect"), "{}", out.stderr);

    let out = t.naohrl(&[
        "pretrain",
        "--run-dir",
        "run",
        "--set",
        "pretrain.validation_fraction=1.5",
    ]);
    assert_eq!(out.status, 2);
    assert!(
        out.stderr.contains("pretrain.validation_fraction"),
        "{}",
        out.stderr
    );

    // A table of the wrong width.
    std::fs::write(
        t.join("run/hgp/action_table.csv"),
        "s0,mu0,sigma0,expected_cost\n1,2,3,4\n",
    )
    .unwrap();
    let out = t.naohrl(&["pretrain", "--run-dir", "run"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("action_table.csv"), "{}", out.stderr);
}
