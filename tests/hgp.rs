//! The hierarchical GP pipeline on synthetic transitions (no simulator needed): a linear
//! system whose best action is known, and bad datasets.

use std::sync::OnceLock;

use naohrl::dataset::Transitions;
use naohrl::hgp::config::HgpConfig;
use naohrl::hgp::search::{level_value, LeastCost};
use naohrl::hgp::{artifact, fit_hgp, HgpFit, ModelBasedController};
use naohrl::seeding::rng_for;
use naohrl::task::layout::{Foot, ACTION_DIM, STATE_DIM};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

/// CoP change per rad of action 0 (x) and action 5 (y), in m/rad.
const GAIN: f64 = 0.1;

/// s' = s + B a + noise: the CoP moves by GAIN·a0 in x and GAIN·a5 in y, each joint angle
/// by its action; the other actions leave the CoP alone.
fn linear_system(n: usize, seed: u64) -> Transitions {
    let mut rng = rng_for(seed, &[99]);
    let mut t = Transitions {
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        ..Default::default()
    };
    for i in 0..n {
        let mut s = vec![0.0; STATE_DIM];
        s[0] = rng.random_range(-0.012..0.012);
        s[1] = rng.random_range(-0.012..0.012);
        for v in s.iter_mut().skip(2) {
            *v = rng.random_range(-0.3..0.3);
        }
        let a: Vec<f64> = (0..ACTION_DIM)
            .map(|_| level_value(rng.random_range(0..11), 11, 0.1))
            .collect();
        let mut next = s.clone();
        let e0: f64 = StandardNormal.sample(&mut rng);
        let e1: f64 = StandardNormal.sample(&mut rng);
        next[0] += GAIN * a[0] + 3e-4 * e0;
        next[1] += GAIN * a[5] + 3e-4 * e1;
        for j in 0..ACTION_DIM {
            next[2 + j] += a[j];
        }
        t.states.extend(&s);
        t.actions.extend(&a);
        t.next_states.extend(&next);
        t.rewards.push(0.0);
        t.terminated.push(false);
        t.truncated.push(false);
        t.episode.push(0);
        t.step.push(i as u32);
        t.time_s.push(0.02 * i as f64);
        t.platform_pitch_rad.push(0.0);
        t.support_foot.push(Foot::Left);
    }
    t
}

/// The desired-CoP offset that puts the target at the ankle, (0, 0), for either foot:
/// the linear system's CoP is spread around 0.
const AT_ANKLE: [f64; 2] = [-0.020_15, -0.0044];

fn small_config() -> HgpConfig {
    HgpConfig {
        max_transitions: 300,
        max_iters: 30,
        representative_states: 5,
        candidate_actions: 40,
        search_sweeps: 2,
        cem_iterations: 3,
        cem_population: 32,
        cem_elites: 4,
        refit_every: 5,
        ..Default::default()
    }
}

/// One fit of the linear system, shared by the tests below.
fn linear_fit() -> &'static HgpFit {
    static FIT: OnceLock<HgpFit> = OnceLock::new();
    FIT.get_or_init(|| fit_hgp(&linear_system(340, 1), &small_config(), AT_ANKLE, 7).expect("fit"))
}

#[test]
fn initial_control_input_of_a_linear_system_is_its_best_action() {
    let fit = linear_fit();
    assert_eq!(fit.holdout_points, 34);
    // Layer 1 beats "no change" on the CoP, whose change the actions drive.
    for acc in &fit.holdout[..2] {
        assert!(acc.rmse < 0.3 * acc.rmse_no_change, "{acc:?}");
        assert!(acc.msll < acc.msll_no_change, "{acc:?}");
    }
    let level = 0.02;
    for row in &fit.table.rows {
        // Best action: a0 = -cop_x / GAIN, a5 = -cop_y / GAIN, clamped to the range.
        let want0 = (-row.state[0] / GAIN).clamp(-0.1, 0.1);
        let want5 = (-row.state[1] / GAIN).clamp(-0.1, 0.1);
        assert!(
            (row.mean_rad[0] - want0).abs() <= level + 1e-9,
            "a0 {} vs {want0} at {:?}",
            row.mean_rad[0],
            &row.state[..2]
        );
        assert!(
            (row.mean_rad[5] - want5).abs() <= level + 1e-9,
            "a5 {} vs {want5} at {:?}",
            row.mean_rad[5],
            &row.state[..2]
        );
        assert!(row.expected_cost.is_finite() && row.expected_cost < 0.5);
        assert!(row.std_rad.iter().all(|s| s.is_finite() && *s >= 0.0));
    }
}

#[test]
fn bad_datasets_give_clear_errors() {
    let config = small_config();
    let empty = Transitions {
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        ..Default::default()
    };
    let err = fit_hgp(&empty, &config, AT_ANKLE, 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no transitions"), "{err}");
    let mut t = linear_system(30, 2);
    t.next_states[5 * STATE_DIM + 3] = f64::NAN;
    let err = fit_hgp(&t, &config, AT_ANKLE, 1).unwrap_err().to_string();
    assert!(err.contains("transition 5"), "{err}");
}

#[test]
fn artifact_round_trips_and_the_controller_acts_and_learns() {
    let fit = linear_fit();
    let dir = tempfile::tempdir().unwrap();
    let hgp_dir = dir.path().join("hgp");
    artifact::save(&hgp_dir, fit, &small_config(), false).unwrap();
    let loaded = artifact::load(&hgp_dir).unwrap();
    assert_eq!(loaded.table, fit.table);
    // The reloaded layers predict exactly what the fitted ones do.
    let state = vec![
        0.005, -0.004, 0.1, 0.0, -0.1, 0.2, 0.0, 0.1, 0.0, -0.2, 0.1, 0.0,
    ];
    let actions: Vec<Vec<f64>> = (0..5)
        .map(|k| {
            (0..ACTION_DIM)
                .map(|j| level_value((k + j) % 11, 11, 0.1))
                .collect()
        })
        .collect();
    let x = fit.model.inputs(&state, &actions);
    for (a, b) in [
        (&fit.model.layer1, &loaded.model.layer1),
        (&fit.model.layer2, &loaded.model.layer2),
    ] {
        let (pa, pb) = (a.predict_all(x.as_ref()), b.predict_all(x.as_ref()));
        assert_eq!(pa, pb);
    }

    let mut controller = ModelBasedController::new(loaded, 3);
    let action = controller.act(&state, Foot::Left);
    assert!((action[0] - (-0.05)).abs() <= 0.02 + 1e-9, "{action:?}");
    assert!((action[5] - 0.04).abs() <= 0.02 + 1e-9, "{action:?}");
    assert_eq!(
        controller.act(&[f64::NAN; 12], Foot::Left),
        vec![0.0; ACTION_DIM]
    );
    // Feed transitions of the true system: layer 2 is refitted every 5.
    let before = controller.design_points();
    let mut s = state.clone();
    for _ in 0..10 {
        let a = controller.act(&s, Foot::Left);
        let mut next = s.clone();
        next[0] += GAIN * a[0];
        next[1] += GAIN * a[5];
        controller.observe(&s, &a, &next).unwrap();
        s = next;
    }
    assert_eq!(controller.refits(), 2);
    assert_eq!(controller.design_points(), before + 10);
    // The controller drove the CoP to the desired point.
    assert!(s[0].abs() < 0.0025 && s[1].abs() < 0.0025, "{:?}", &s[..2]);

    // With decide_every = 3 a searched action is held for three steps, and a new episode
    // searches afresh.
    let mut config = small_config();
    config.decide_every = 3;
    artifact::save(&hgp_dir, fit, &config, false).unwrap();
    let mut holding = ModelBasedController::new(artifact::load(&hgp_dir).unwrap(), 3);
    let first = holding.act(&state, Foot::Left);
    let far = vec![0.0; 12];
    assert_eq!(holding.act(&far, Foot::Left), first);
    assert_eq!(holding.act(&far, Foot::Left), first);
    let fresh =
        ModelBasedController::new(artifact::load(&hgp_dir).unwrap(), 3).act(&far, Foot::Left);
    assert_ne!(
        first, fresh,
        "the test needs states with different best actions"
    );
    assert_eq!(holding.act(&far, Foot::Left), fresh);
    holding.act(&far, Foot::Left);
    holding.end_episode();
    assert_eq!(holding.act(&state, Foot::Left), first);

    // A damaged array file is refused.
    std::fs::write(hgp_dir.join(artifact::ARRAYS_FILE), b"garbage").unwrap();
    assert!(artifact::load(&hgp_dir).is_err());
}

#[test]
fn the_artifact_records_the_cost_horizon_and_one_without_it_has_one_step() {
    let mut fit = linear_fit().clone();
    fit.model.cost.horizon_steps = 3;
    let config = HgpConfig {
        cost_horizon_steps: 3,
        ..small_config()
    };
    let dir = tempfile::tempdir().unwrap();
    let hgp_dir = dir.path().join("hgp");
    artifact::save(&hgp_dir, &fit, &config, false).unwrap();
    let loaded = artifact::load(&hgp_dir).unwrap();
    assert_eq!(loaded.model.cost.horizon_steps, 3);
    assert_eq!(loaded.config.cost_horizon_steps, 3);
    // A model.json written before the key existed: the one-step cost.
    let path = hgp_dir.join(artifact::MODEL_FILE);
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json["cost"]
        .as_object_mut()
        .unwrap()
        .remove("horizon_steps")
        .unwrap();
    json["config"]
        .as_object_mut()
        .unwrap()
        .remove("cost_horizon_steps")
        .unwrap();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let old = artifact::load(&hgp_dir).unwrap();
    assert_eq!(old.model.cost.horizon_steps, 1);
    assert_eq!(old.config.cost_horizon_steps, 1);
    // A horizon out of range is refused by name.
    json["cost"]["horizon_steps"] = serde_json::json!(0);
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let err = artifact::load(&hgp_dir).unwrap_err().to_string();
    assert!(err.contains("horizon"), "{err}");
}

#[test]
fn fit_hgp_without_a_dataset_names_the_command_to_run() {
    let t = crate::util::TestDir::new();
    let out = t.naohrl(&["fit-hgp", "--run-dir", "run"]);
    assert_eq!(out.status, 2, "{}", out.stderr);
    assert!(out.stderr.contains("naohrl collect"), "{}", out.stderr);
}

#[test]
fn fit_is_bit_identical_whatever_the_thread_count() {
    let t = linear_system(120, 4);
    let config = HgpConfig {
        representative_states: 3,
        candidate_actions: 10,
        // Layer 1 sparse, to cover its grouped sums too.
        max_exact_points: 60,
        inducing_points: 40,
        ..small_config()
    };
    let fit_with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| fit_hgp(&t, &config, AT_ANKLE, 5).unwrap())
    };
    let (one, three) = (fit_with(1), fit_with(3));
    assert_eq!(
        one.model.layer1.outputs[0].kind(),
        naohrl::gp::ModelKind::Sparse
    );
    assert_eq!(one.table, three.table);
    assert_eq!(one.holdout, three.holdout);
}

/// The linear system with its CoP spread around the sensor centre of the support foot
/// (the desired point with no offset), half the samples on each foot.
fn linear_system_at_sensor_centre(n: usize, seed: u64) -> Transitions {
    let mut t = linear_system(n, seed);
    for i in 0..n {
        let foot = if i % 2 == 0 { Foot::Left } else { Foot::Right };
        let centre = naohrl::task::target::desired_cop_m(foot, [0.0; 2]);
        for (k, c) in centre.iter().enumerate() {
            t.states[i * STATE_DIM + k] += c;
            t.next_states[i * STATE_DIM + k] += c;
        }
        t.support_foot[i] = foot;
    }
    t
}

#[test]
fn the_cost_aims_at_each_support_foots_desired_point_and_the_controller_moves_toward_it() {
    use naohrl::task::target::desired_cop_m;
    let fit = fit_hgp(
        &linear_system_at_sensor_centre(340, 3),
        &small_config(),
        [0.0; 2],
        7,
    )
    .unwrap();
    let model = &fit.model;
    for foot in [Foot::Left, Foot::Right] {
        let target = desired_cop_m(foot, [0.0; 2]);
        let cost = model.cost.for_foot(foot);
        assert_eq!(cost.cost(target), 0.0, "{foot:?}");
        // The other foot's point is 8.8 mm away in y: not free.
        let other = desired_cop_m(
            if foot == Foot::Left {
                Foot::Right
            } else {
                Foot::Left
            },
            [0.0; 2],
        );
        assert!(cost.cost(other) > 0.1, "{foot:?}");
    }
    // The action table names each representative state's foot.
    assert!(fit.table.rows.iter().any(|r| r.support_foot == Foot::Left));
    assert!(fit.table.rows.iter().any(|r| r.support_foot == Foot::Right));
    // A state whose CoP lies 8 mm behind and 4 mm outside the target: the chosen action
    // moves the predicted CoP toward the target, on either foot.
    let dir = tempfile::tempdir().unwrap();
    artifact::save(&dir.path().join("hgp"), &fit, &small_config(), false).unwrap();
    for foot in [Foot::Left, Foot::Right] {
        let target = desired_cop_m(foot, [0.0; 2]);
        let outward = if foot == Foot::Left { 0.004 } else { -0.004 };
        let mut state = vec![0.0; STATE_DIM];
        state[0] = target[0] - 0.008;
        state[1] = target[1] + outward;
        let mut controller =
            ModelBasedController::new(artifact::load(&dir.path().join("hgp")).unwrap(), 1);
        let action = controller.act(&state, foot);
        let predicted = |a: &[f64]| model.predict_next_cop(&state, &[a.to_vec()])[0].0;
        let distance = |p: [f64; 2]| (p[0] - target[0]).hypot(p[1] - target[1]);
        let (moved, idle) = (predicted(&action), predicted(&[0.0; ACTION_DIM]));
        assert!(
            distance(moved) < distance(idle) - 0.004,
            "{foot:?}: {moved:?} is not nearer {target:?} than {idle:?}"
        );
        assert!(action[0] > 0.0, "x is behind: action 0 pushes it forward");
    }
}

/// The fast path of the action search used to be the generic GP prediction per batch
/// (`HierarchicalGp::expected_costs`): the batched evaluator must give the same costs, the
/// screened one the same least cost at the same index, and the controller's search the
/// same action, on a fitted model with on-line points and random states and candidates.
#[test]
fn batched_evaluation_equals_one_at_a_time_and_the_search_chooses_the_same_action() {
    for (fit, horizon) in [(linear_fit(), 1), (linear_fit(), 3), (coupled_fit(), 3)] {
        batched_equals_reference(fit, horizon);
    }
}

fn batched_equals_reference(fit: &HgpFit, horizon: usize) {
    use naohrl::hgp::{EvalPath, StateEvaluator};
    let config = HgpConfig {
        cost_horizon_steps: horizon,
        ..small_config()
    };
    let mut controller = ModelBasedController::from_parts(
        with_horizon(&fit.model, horizon),
        fit.table.clone(),
        config,
        3,
    );
    let extra = linear_system(40, 11);
    for i in 0..extra.len() {
        controller
            .observe(extra.state(i), extra.action(i), extra.next_state(i))
            .unwrap();
    }
    let model = controller.model();
    assert!(model.layer2_x.nrows() > naohrl::hgp::batch::SCREEN_POINTS);
    let mut rng = rng_for(21, &[1]);
    for trial in 0..6 {
        let state = linear_system(1, 100 + trial).states;
        let foot = if trial % 2 == 0 {
            Foot::Left
        } else {
            Foot::Right
        };
        let m = 37;
        // Random candidates, half on the search grid and half anywhere in range.
        let actions = faer::Mat::from_fn(m, ACTION_DIM, |i, _| {
            if i % 2 == 0 {
                level_value(rng.random_range(0..11), 11, 0.1)
            } else {
                rng.random_range(-0.1..0.1)
            }
        });
        let evaluator = StateEvaluator::new(model, &state, foot);
        let batched = evaluator.expected_costs(actions.as_ref());
        let screened = evaluator.screened_costs(actions.as_ref(), f64::INFINITY, LeastCost::Exact);
        let single: Vec<f64> = (0..m)
            .map(|i| {
                let a: Vec<f64> = (0..ACTION_DIM).map(|j| actions[(i, j)]).collect();
                model.expected_costs(&state, foot, &[a])[0]
            })
            .collect();
        for i in 0..m {
            assert!(
                (batched[i] - single[i]).abs() < 1e-12,
                "H = {horizon}, candidate {i}: batched {} vs one at a time {}",
                batched[i],
                single[i]
            );
            // A screened cost is exact or a lower bound.
            assert!(
                screened[i] <= single[i] + 1e-12,
                "H = {horizon}, candidate {i}"
            );
        }
        let argmin = |c: &[f64]| (0..c.len()).min_by(|&a, &b| c[a].total_cmp(&c[b])).unwrap();
        let (best, best_screened) = (argmin(&single), argmin(&screened));
        assert_eq!(best, best_screened, "H = {horizon}");
        assert!((screened[best] - single[best]).abs() < 1e-12);
        // Against an incumbent no candidate beats, nothing need be exact but nothing beats it.
        let incumbent = single[best] - 1e-6;
        let pruned = evaluator.screened_costs(actions.as_ref(), incumbent, LeastCost::Exact);
        assert!(pruned.iter().all(|&c| c > incumbent));
        // Where only the choice matters, the least may answer an upper bound: still the
        // least answer, at the same index, above its exact cost, below every other answer.
        let bounded =
            evaluator.screened_costs(actions.as_ref(), f64::INFINITY, LeastCost::BoundSuffices);
        assert_eq!(argmin(&bounded), best, "H = {horizon}");
        assert!(bounded[best] >= single[best] - 1e-12);
        for i in (0..m).filter(|&i| i != best) {
            assert!(bounded[i] <= single[i] + 1e-12 && bounded[i] > bounded[best]);
        }
        single_moves_equal_reference(model, &state, foot, &mut rng, horizon);
        // Screening subsets handed on from another state's evaluator (a near one, whose
        // subset is kept, and a far one) change no exact cost and not the choice.
        let near: Vec<f64> = state.iter().map(|v| v + 1e-9).collect();
        let far = linear_system(1, 300 + trial).states;
        for other in [near, far] {
            let handed = StateEvaluator::new(model, &other, foot).into_screens();
            let reused = StateEvaluator::reusing(model, &state, foot, None, Some(handed));
            let again = reused.screened_costs(actions.as_ref(), f64::INFINITY, LeastCost::Exact);
            assert_eq!(argmin(&again), best, "H = {horizon}");
            assert!((again[best] - single[best]).abs() < 1e-12);
            assert!((0..m).all(|i| again[i] <= single[i] + 1e-12));
        }
        // The controller's search: same action; same cost where it is exact, else a bound.
        let r = controller.clone().decide(&state, foot, EvalPath::Reference);
        let b = controller.clone().decide(&state, foot, EvalPath::Batched);
        assert_eq!(r.best_rad, b.best_rad, "H = {horizon}");
        if b.best_cost_is_bound && b.exact_solves == 0 {
            assert!(b.best_cost >= r.best_cost - 1e-12, "H = {horizon}");
        } else {
            assert!((r.best_cost - b.best_cost).abs() < 1e-12, "H = {horizon}");
        }
    }
}

/// A batch as the search makes it (a base on the level grid, each level of every dimension
/// moved alone, one candidate moved in several): the level tables' shared products give
/// the costs of the generic prediction.
fn single_moves_equal_reference(
    model: &naohrl::hgp::HierarchicalGp,
    state: &[f64],
    foot: Foot,
    rng: &mut naohrl::seeding::Rng,
    horizon: usize,
) {
    use naohrl::hgp::batch::LevelTables;
    use naohrl::hgp::StateEvaluator;
    let (levels, range) = (11, 0.1);
    let tables = LevelTables::new(model, levels, range).expect("exact layer 2");
    let base: Vec<usize> = (0..ACTION_DIM)
        .map(|_| rng.random_range(0..levels))
        .collect();
    let mut cands = vec![base.clone()];
    for d in 0..ACTION_DIM {
        for k in (0..levels).filter(|&k| k != base[d]) {
            let mut c = base.clone();
            c[d] = k;
            cands.push(c);
        }
    }
    cands.push(
        (0..ACTION_DIM)
            .map(|_| rng.random_range(0..levels))
            .collect(),
    );
    let actions = faer::Mat::from_fn(cands.len(), ACTION_DIM, |i, j| {
        level_value(cands[i][j], levels, range)
    });
    let evaluator = StateEvaluator::with_tables(model, state, foot, Some(&tables));
    let batched = evaluator.expected_costs(actions.as_ref());
    let rows: Vec<Vec<f64>> = (0..cands.len())
        .map(|i| (0..ACTION_DIM).map(|j| actions[(i, j)]).collect())
        .collect();
    let reference = model.expected_costs(state, foot, &rows);
    for (i, (b, r)) in batched.iter().zip(&reference).enumerate() {
        assert!(
            (b - r).abs() < 1e-12,
            "H = {horizon}, candidate {i}: {b} vs {r}"
        );
    }
}

/// A system whose CoP responds to a held action with the other sign after a few steps:
/// action 0 moves the CoP forward by COUPLED_GAIN·a0 at once, and moves joint 0 (state 2)
/// by a0, whose angle pulls the CoP back by COUPLED_PULL per rad each step.
const COUPLED_GAIN: f64 = 0.1;
const COUPLED_PULL: f64 = 0.05;

fn coupled_system(n: usize, seed: u64, range_rad: f64) -> Transitions {
    let mut t = linear_system(n, seed);
    let mut rng = rng_for(seed, &[98]);
    for i in 0..n {
        let a: Vec<f64> = (0..ACTION_DIM)
            .map(|_| level_value(rng.random_range(0..11), 11, range_rad))
            .collect();
        let s = t.state(i).to_vec();
        let e: f64 = StandardNormal.sample(&mut rng);
        let mut next = s.clone();
        next[0] += COUPLED_GAIN * a[0] - COUPLED_PULL * s[2] + 1e-4 * e;
        next[1] += COUPLED_GAIN * a[5];
        for j in 0..ACTION_DIM {
            next[2 + j] += a[j];
        }
        t.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].copy_from_slice(&a);
        t.next_states[i * STATE_DIM..(i + 1) * STATE_DIM].copy_from_slice(&next);
    }
    t
}

/// The coupled system fitted once, at H = 1 (the horizon lives in the model's cost).
fn coupled_fit() -> &'static HgpFit {
    static FIT: OnceLock<HgpFit> = OnceLock::new();
    FIT.get_or_init(|| {
        fit_hgp(&coupled_system(340, 5, 0.1), &small_config(), AT_ANKLE, 7).expect("fit")
    })
}

/// The model of `fit` with a cost horizon of `h` steps.
fn with_horizon(model: &naohrl::hgp::HierarchicalGp, h: usize) -> naohrl::hgp::HierarchicalGp {
    let mut m = model.clone();
    m.cost.horizon_steps = h;
    m
}

/// The expected cost of `action` over `h` steps, written out: layer 2's mean moves the
/// CoP, layer 1's mean the joints, the latent variances of layer 2 add up, the
/// observation noise is added once per step's term, the target is that of `foot`.
fn hand_rollout(
    model: &naohrl::hgp::HierarchicalGp,
    state: &[f64],
    foot: Foot,
    action: &[f64],
    h: usize,
) -> f64 {
    let cost = model.cost.for_foot(foot);
    let mut s = state.to_vec();
    let mut latent = [0.0; 2];
    let mut total = 0.0;
    for _ in 0..h {
        let x = model.inputs(&s, &[action.to_vec()]);
        let p2 = model.layer2.predict_all(x.as_ref());
        let p1 = model.layer1.predict_all(x.as_ref());
        let cop = [s[0] + p2[0].mean[0], s[1] + p2[1].mean[0]];
        let mut var = [0.0; 2];
        for c in 0..2 {
            latent[c] += p2[c].var[0];
            var[c] = latent[c] + model.obs_noise_var[c];
        }
        total += cost.expected_diag(cop, var);
        for (d, v) in s.iter_mut().enumerate().skip(2) {
            *v += p1[d].mean[0];
        }
        s[0] = cop[0];
        s[1] = cop[1];
    }
    total / h as f64
}

fn random_actions(n: usize, rng: &mut naohrl::seeding::Rng) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            (0..ACTION_DIM)
                .map(|_| level_value(rng.random_range(0..11), 11, 0.1))
                .collect()
        })
        .collect()
}

#[test]
fn one_step_horizon_is_the_next_cops_expected_cost_exactly() {
    let model = &coupled_fit().model;
    assert_eq!(model.cost.horizon_steps, 1);
    let mut rng = rng_for(3, &[7]);
    for trial in 0..4 {
        let state = coupled_system(1, 200 + trial, 0.1).states;
        let foot = if trial % 2 == 0 {
            Foot::Left
        } else {
            Foot::Right
        };
        let actions = random_actions(15, &mut rng);
        let cost = model.cost.for_foot(foot);
        let one_step: Vec<f64> = model
            .predict_next_cop(&state, &actions)
            .into_iter()
            .map(|(m, v)| cost.expected_diag(m, v))
            .collect();
        assert_eq!(model.expected_costs(&state, foot, &actions), one_step);
        // One action alone (another batch size may round differently).
        assert_eq!(
            hand_rollout(model, &state, foot, &actions[0], 1),
            model.expected_costs(&state, foot, &actions[..1])[0]
        );
    }
}

#[test]
fn three_step_cost_is_the_mean_over_a_hand_written_rollout_of_the_layers() {
    use naohrl::hgp::StateEvaluator;
    let fit = coupled_fit();
    let model = with_horizon(&fit.model, 3);
    let mut rng = rng_for(4, &[7]);
    let mut largest_change = 0.0f64;
    for trial in 0..4 {
        let state = coupled_system(1, 300 + trial, 0.1).states;
        let foot = if trial % 2 == 0 {
            Foot::Left
        } else {
            Foot::Right
        };
        let actions = random_actions(15, &mut rng);
        let reference = model.expected_costs(&state, foot, &actions);
        let rows = faer::Mat::from_fn(actions.len(), ACTION_DIM, |i, j| actions[i][j]);
        let batched = StateEvaluator::new(&model, &state, foot).expected_costs(rows.as_ref());
        let one_step = fit.model.expected_costs(&state, foot, &actions);
        for (i, a) in actions.iter().enumerate() {
            let want = hand_rollout(&model, &state, foot, a, 3);
            assert!(
                (reference[i] - want).abs() < 1e-13,
                "candidate {i}: reference {} vs hand-written {want}",
                reference[i]
            );
            assert!(
                (batched[i] - want).abs() < 1e-12,
                "candidate {i}: batched {} vs hand-written {want}",
                batched[i]
            );
            largest_change = largest_change.max((reference[i] - one_step[i]).abs());
        }
    }
    // The horizon matters on this system: the test is not one-step in disguise.
    assert!(largest_change > 1e-3, "{largest_change}");
}

/// The changed system of the on-line tests: the CoP now moves half as far per rad of
/// action 0 and drifts 2 mm forward per step (a tilted platform pushing it).
fn changed_system(n: usize, seed: u64) -> Transitions {
    let mut t = linear_system(n, seed);
    for i in 0..n {
        let a0 = t.actions[i * ACTION_DIM];
        t.next_states[i * STATE_DIM] += -0.5 * GAIN * a0 + 0.002;
    }
    t
}

/// Root-mean-square error of the predicted next CoP x on transitions.
fn cop_rmse(model: &naohrl::hgp::HierarchicalGp, t: &Transitions) -> f64 {
    let se: f64 = (0..t.len())
        .map(|i| {
            let p = model.predict_next_cop(t.state(i), &[t.action(i).to_vec()])[0].0;
            (p[0] - t.next_state(i)[0]).powi(2)
        })
        .sum();
    (se / t.len() as f64).sqrt()
}

/// The controller used to keep the newest 500 transitions and never refit its
/// hyperparameters, so it did not learn across episodes: a refit on transitions of a
/// changed environment must lower the model's error there.
#[test]
fn a_refit_on_a_changed_environment_lowers_the_error_there() {
    let fit = linear_fit();
    let config = HgpConfig {
        refit_every_episodes: 2,
        ..small_config()
    };
    let mut c = ModelBasedController::from_parts(fit.model.clone(), fit.table.clone(), config, 3);
    let holdout = changed_system(80, 31);
    let before = cop_rmse(c.model(), &holdout);
    let new = changed_system(160, 32);
    for episode in 0..2 {
        c.begin_episode().unwrap();
        for i in episode * 80..(episode + 1) * 80 {
            c.observe(new.state(i), new.action(i), new.next_state(i))
                .unwrap();
        }
    }
    assert_eq!(c.hyper_refits(), 0, "the refit waits for the next episode");
    let fixed = cop_rmse(c.model(), &holdout);
    c.begin_episode().unwrap();
    assert_eq!(c.hyper_refits(), 1);
    let after = cop_rmse(c.model(), &holdout);
    assert!(
        after < 0.5 * before && after <= fixed * 1.05,
        "hold-out RMSE before {before:.2e}, after the fixed refits {fixed:.2e}, after the \
         hyperparameter refit {after:.2e}"
    );
}

/// The on-line data span the trial but stay within `max_online_points`; the state
/// checkpointed mid-trial resumes to the same controller bit for bit.
#[test]
fn online_memory_stays_bounded_over_a_long_trial_and_a_checkpoint_resumes_it() {
    let fit = linear_fit();
    let config = HgpConfig {
        max_online_points: 30,
        refit_every: 7,
        refit_every_episodes: 10,
        ..small_config()
    };
    let base = fit.model.layer2_x.nrows();
    let mut c =
        ModelBasedController::from_parts(fit.model.clone(), fit.table.clone(), config.clone(), 3);
    let data = linear_system(100 * 8, 41);
    let mut resumed: Option<ModelBasedController> = None;
    for episode in 0..100 {
        c.begin_episode().unwrap();
        if let Some(r) = resumed.as_mut() {
            r.begin_episode().unwrap();
        }
        for i in episode * 8..(episode + 1) * 8 {
            let (s, a, n) = (data.state(i), data.action(i), data.next_state(i));
            let act = c.act(s, Foot::Left);
            c.observe(s, a, n).unwrap();
            if let Some(r) = resumed.as_mut() {
                assert_eq!(r.act(s, Foot::Left), act, "episode {episode}");
                r.observe(s, a, n).unwrap();
            }
            assert!(c.online().len() <= 30);
            assert!(c.design_points() <= base + 30);
        }
        if episode == 54 {
            // What a trial checkpoint holds, through JSON, into a controller made afresh.
            let json = serde_json::to_string(&c.checkpoint()).unwrap();
            let mut r = ModelBasedController::from_parts(
                fit.model.clone(),
                fit.table.clone(),
                config.clone(),
                3,
            );
            r.restore(&serde_json::from_str(&json).unwrap()).unwrap();
            assert_eq!(r.checkpoint(), c.checkpoint());
            resumed = Some(r);
        }
    }
    c.begin_episode().unwrap();
    assert_eq!(c.online().len(), 30);
    assert_eq!(c.online().seen(), 800);
    assert_eq!(c.hyper_refits(), 10);
    let mut r = resumed.unwrap();
    r.begin_episode().unwrap();
    assert_eq!(r.checkpoint(), c.checkpoint());
}

/// A model of residual actions (collected on the feedback baseline) is refused by the
/// model-based controller, which acts alone on the gait; older files have plain actions.
#[test]
fn the_model_based_controller_refuses_a_model_of_residual_actions() {
    use naohrl::control::{feedback::FeedbackConfig, ControllerSpec, LoadedController};
    use naohrl::task::config::TaskConfig;
    let (fb, task) = (FeedbackConfig::default(), TaskConfig::default());
    let dir = tempfile::tempdir().unwrap();
    let hgp_dir = dir.path().join("hgp");
    let spec = ControllerSpec::Hgp {
        dir: hgp_dir.clone(),
        state: None,
    };
    artifact::save(&hgp_dir, linear_fit(), &small_config(), true).unwrap();
    assert!(artifact::load(&hgp_dir).unwrap().meta.residual_actions);
    let err = LoadedController::load(&spec, 1, &fb, &task)
        .err()
        .expect("a model of residual actions is refused")
        .to_string();
    assert!(err.contains("collect.residual_on_feedback"), "{err}");
    // Without the key (a file written before it existed): plain actions, accepted.
    let path = hgp_dir.join(artifact::MODEL_FILE);
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json.as_object_mut()
        .unwrap()
        .remove("residual_actions")
        .unwrap();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    assert!(!artifact::load(&hgp_dir).unwrap().meta.residual_actions);
    assert!(LoadedController::load(&spec, 1, &fb, &task).is_ok());
}
