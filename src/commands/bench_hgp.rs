//! naohrl bench hgp: the model-based controller's decision (its on-line action search) on
//! one core, the batched evaluation ([`crate::hgp::batch`]) against the reference path
//! (the generic GP prediction per batch, what the controller ran before), in the same
//! invocation, on the same states and model: decisions per second of each, their ratio,
//! and whether they chose the same actions (largest expected-cost difference beside it).
//! The same for `fit-hgp`'s full search (coordinate descent and cross-entropy) per state.
//!
//! The model: `fit_hgp` on synthetic transitions (a smooth nonlinear 12-d state, 10-d
//! action system) with the config's layer-2 sizes (`[hgp] representative_states` ×
//! (`candidate_actions` + 1) design points), then `max_online_points` on-line transitions
//! added as the controller adds them, so D2 has the size it has in a long trial. Layer 1 is
//! fitted on few transitions: only its normalisation and the action table enter a decision.
//! Times are thread CPU time (best of several rounds).

use std::time::Instant;

use anyhow::Context;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde_json::json;

use super::bench::time_rounds;

use crate::dataset::Transitions;
use crate::hgp::config::HgpConfig;
use crate::hgp::controller::EvalPath;
use crate::hgp::search::{level_value, rows_to_vecs, search_action, SearchResult, SearchSettings};
use crate::hgp::{fit_hgp, HierarchicalGp, ModelBasedController, StateEvaluator};
use crate::seeding::{rng_for, stream, Rng};
use crate::task::layout::{Foot, ACTION_DIM, STATE_DIM};

/// Half-width of the synthetic actions (rad), the range `fit-hgp` resolves on real data.
const RANGE_RAD: f64 = 0.03;
/// States a decision is timed on.
const STATES: usize = 40;
const ROUNDS: usize = 3;
const ROUND_S: f64 = 1.0;

/// A synthetic state near the gait's: CoP within ±1.5 cm, joints within ±0.3 rad.
fn random_state(rng: &mut Rng) -> Vec<f64> {
    let mut s = vec![0.0; STATE_DIM];
    s[0] = rng.random_range(-0.015..0.015);
    s[1] = rng.random_range(-0.015..0.015);
    for v in s.iter_mut().skip(2) {
        *v = rng.random_range(-0.3..0.3);
    }
    s
}

/// s' for (s, a): the CoP moves nonlinearly with two hip and ankle actions and relaxes
/// towards the joints' posture; joints move by their action; small noise.
fn step(s: &[f64], a: &[f64], rng: &mut Rng) -> Vec<f64> {
    let mut next = s.to_vec();
    let e0: f64 = StandardNormal.sample(rng);
    let e1: f64 = StandardNormal.sample(rng);
    next[0] += 0.3 * a[1] + 0.1 * (20.0 * a[3]).tanh() * 0.03 - 0.2 * s[0] * s[3].abs() + 3e-4 * e0;
    next[1] += 0.3 * a[5] - 0.2 * a[0] * (1.0 + s[2]) + 0.1 * s[1] * s[6] + 3e-4 * e1;
    for j in 0..ACTION_DIM {
        next[2 + j] += a[j];
    }
    next
}

fn synthetic(n: usize, rng: &mut Rng) -> Transitions {
    let mut t = Transitions {
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        ..Default::default()
    };
    for i in 0..n {
        let s = random_state(rng);
        let a: Vec<f64> = (0..ACTION_DIM)
            .map(|_| level_value(rng.random_range(0..11), 11, RANGE_RAD))
            .collect();
        let next = step(&s, &a, rng);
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
        t.support_foot
            .push(if i % 2 == 0 { Foot::Left } else { Foot::Right });
    }
    t
}

/// Best time (s) of one call of `f` (which runs `per_call` decisions): rounds of at least
/// `ROUND_S`.
fn time_per_call(f: impl FnMut()) -> f64 {
    time_rounds(ROUNDS, ROUND_S, 1, f)[0]
}

/// The model and the states the decisions are timed on, with what building them took.
struct Setup {
    config: HgpConfig,
    pool: rayon::ThreadPool,
    controller: ModelBasedController,
    states: Vec<(Vec<f64>, Foot)>,
    fit_s: f64,
    online_s: f64,
    refit_s: f64,
    hyper_s: f64,
}

/// Fits the bench model on one core, adds the on-line transitions and draws the states.
fn setup(ctx: &super::Ctx) -> anyhow::Result<Setup> {
    let seed = ctx.config.seed;
    let config = HgpConfig {
        max_transitions: 600,
        action_range_rad: RANGE_RAD,
        ..ctx.config.hgp.clone()
    };
    let pool = one_thread_pool()?;
    let mut rng = rng_for(seed, &[stream::BENCH, 0x4847]);
    let data = synthetic(700, &mut rng);
    let start = Instant::now();
    let fit = pool
        .install(|| fit_hgp(&data, &config, ctx.config.task.desired_cop_offset_m, seed))
        .context("fitting the bench model")?;
    let fit_s = start.elapsed().as_secs_f64();
    let mut controller = ModelBasedController::from_parts(
        fit.model.clone(),
        fit.table.clone(),
        config.clone(),
        seed,
    );
    // On-line transitions as a trial adds them, until D2 holds its cap.
    let online = synthetic(config.max_online_points, &mut rng);
    let (online_s, refit_s, hyper_s) = learn_online(&pool, &mut controller, &online, online.len())?;
    let states = (0..STATES)
        .map(|i| {
            let foot = if i % 2 == 0 { Foot::Left } else { Foot::Right };
            (random_state(&mut rng), foot)
        })
        .collect();
    Ok(Setup {
        config,
        pool,
        controller,
        states,
        fit_s,
        online_s,
        refit_s,
        hyper_s,
    })
}

/// The run directory's model and action table, with `max_online_points` of its dataset's
/// transitions added as on-line points (as a trial adds its own) and states drawn from the
/// rest of the dataset, on one core.
fn setup_from_run(ctx: &super::Ctx) -> anyhow::Result<Setup> {
    let seed = ctx.config.seed;
    let dir = ctx.require(crate::artifact::HGP_DIR, "naohrl fit-hgp")?;
    let data_path = ctx.require(crate::artifact::DATASET_FILE, "naohrl collect")?;
    let pool = one_thread_pool()?;
    let start = Instant::now();
    let loaded =
        crate::hgp::artifact::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
    let config = loaded.config.clone();
    let mut controller = ModelBasedController::new(loaded, seed);
    let fit_s = start.elapsed().as_secs_f64();
    let data = crate::dataset::read_transitions(&data_path)
        .with_context(|| format!("reading {}", data_path.display()))?;
    anyhow::ensure!(
        data.state_dim == STATE_DIM && data.action_dim == ACTION_DIM,
        "{}: {}-d states and {}-d actions, this build has {STATE_DIM} and {ACTION_DIM}",
        data_path.display(),
        data.state_dim,
        data.action_dim
    );
    let online = config.max_online_points.min(data.len() / 2);
    let (online_s, refit_s, hyper_s) = learn_online(&pool, &mut controller, &data, online)?;
    let rest = data.len() - online;
    anyhow::ensure!(
        rest >= 2 * STATES,
        "{}: too few transitions",
        data_path.display()
    );
    // A stretch of consecutive states, as a trial meets them.
    let states = (0..STATES)
        .map(|i| {
            let t = online + rest / 2 + i;
            (data.state(t).to_vec(), data.support_foot[t])
        })
        .collect();
    Ok(Setup {
        config,
        pool,
        controller,
        states,
        fit_s,
        online_s,
        refit_s,
        hyper_s,
    })
}

fn one_thread_pool() -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("one-thread pool")
}

/// Adds the first `count` transitions of `data` as on-line points and refits, as a trial
/// does, on `pool`: the time it took, then what a refactor and a hyperparameter refit take.
fn learn_online(
    pool: &rayon::ThreadPool,
    controller: &mut ModelBasedController,
    data: &Transitions,
    count: usize,
) -> anyhow::Result<(f64, f64, f64)> {
    let start = Instant::now();
    pool.install(|| -> anyhow::Result<()> {
        for i in 0..count {
            controller.observe(data.state(i), data.action(i), data.next_state(i))?;
        }
        controller.refit()?;
        Ok(())
    })?;
    let online_s = start.elapsed().as_secs_f64();
    let (refit_s, hyper_s) = pool.install(|| time_learning(controller))?;
    Ok((online_s, refit_s, hyper_s))
}

/// What learning adds per step (s): a refactor every `refit_every` transitions and a
/// hyperparameter refit every `refit_every_episodes` episodes.
fn time_learning(controller: &ModelBasedController) -> anyhow::Result<(f64, f64)> {
    let mut c = controller.clone();
    let start = Instant::now();
    c.refit()?;
    let refit_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    c.refit_hyperparameters()?;
    Ok((refit_s, start.elapsed().as_secs_f64()))
}

/// The controller's decision on both paths: their times (s per decision), and whether
/// they choose the same actions.
struct Decision {
    reference_s: f64,
    batched_s: f64,
    same: usize,
    /// Largest |batched - reference| least cost where the batched one is exact.
    max_diff: f64,
    /// Decisions whose batched least cost is an upper bound, and those of them below the
    /// exact cost (a broken bound; 0).
    bounded: usize,
    broken_bounds: usize,
    exact_solves: usize,
    evaluations: usize,
}

fn bench_decision(b: &Setup) -> Decision {
    let (controller, states) = (&b.controller, &b.states);
    let (mut same, mut max_diff, mut evaluations) = (0, 0.0f64, 0);
    let (mut bounded, mut broken_bounds, mut exact_solves) = (0, 0, 0);
    b.pool.install(|| {
        for (s, foot) in states {
            let a = controller.clone().decide(s, *foot, EvalPath::Reference);
            let r = controller.clone().decide(s, *foot, EvalPath::Batched);
            same += usize::from(a.best_rad == r.best_rad);
            exact_solves += r.exact_solves;
            if r.best_cost_is_bound && r.exact_solves == 0 {
                bounded += 1;
                broken_bounds += usize::from(r.best_cost < a.best_cost - 1e-12);
            } else {
                max_diff = max_diff.max((a.best_cost - r.best_cost).abs());
            }
            evaluations = r.evaluations;
        }
    });
    let time_path = |path: EvalPath| {
        let mut c = controller.clone();
        b.pool.install(|| {
            time_per_call(|| {
                for (s, foot) in states {
                    std::hint::black_box(c.decide(s, *foot, path));
                }
            })
        }) / STATES as f64
    };
    let reference_s = time_path(EvalPath::Reference);
    let batched_s = time_path(EvalPath::Batched);
    Decision {
        reference_s,
        batched_s,
        same,
        max_diff,
        bounded,
        broken_bounds,
        exact_solves,
        evaluations,
    }
}

fn report_decision(ctx: &super::Ctx, b: &Setup, d: &Decision) -> serde_json::Value {
    let n = b.controller.design_points();
    let (reference_s, batched_s) = (d.reference_s, d.batched_s);
    let (same, max_diff, evaluations) = (d.same, d.max_diff, d.evaluations);
    let ratio = reference_s / batched_s;
    let line = json!({
        "bench": "hgp_decision", "design_points": n, "candidates_per_decision": evaluations,
        "online_sweeps": b.config.online_sweeps,
        "reference_decisions_per_s": 1.0 / reference_s,
        "batched_decisions_per_s": 1.0 / batched_s,
        "reference_ms": reference_s * 1e3, "batched_ms": batched_s * 1e3,
        "ratio": ratio, "same_actions": same, "states": STATES,
        "max_cost_diff": max_diff, "least_cost_bounded": d.bounded,
        "broken_bounds": d.broken_bounds,
        "exact_solves_per_decision": d.exact_solves as f64 / STATES as f64, "fit_s": b.fit_s, "online_s": b.online_s,
        "refit_s": b.refit_s, "hyper_refit_s": b.hyper_s,
    });
    ctx.emit(&line, || {
        format!(
            "model-based decision (one core, D2 = {n} points, {evaluations} candidates, \
             online_sweeps {}): reference {:.1} decisions/s ({:.2} ms), batched {:.1} \
             decisions/s ({:.3} ms): {ratio:.1}x; same action on {same}/{STATES} states, \
             largest expected-cost difference {max_diff:.1e} where exact ({} chosen by \
             bounds alone, {} below the exact cost), {:.1} exact solves per decision; a \
             layer-2 refactor {:.0} ms, a hyperparameter refit {:.2} s",
            b.config.online_sweeps,
            1.0 / reference_s,
            reference_s * 1e3,
            1.0 / batched_s,
            batched_s * 1e3,
            d.bounded,
            d.broken_bounds,
            d.exact_solves as f64 / STATES as f64,
            b.refit_s * 1e3,
            b.hyper_s,
        )
    });
    line
}

/// `fit-hgp`'s full search for the action of state `s` on `path`.
fn full_search(
    model: &HierarchicalGp,
    search: &SearchSettings,
    seed: u64,
    path: EvalPath,
    s: &[f64],
    foot: Foot,
) -> SearchResult {
    let mut r = rng_for(seed, &[stream::BENCH, 0x5345]);
    match path {
        EvalPath::Batched => {
            let e = StateEvaluator::new(model, s, foot);
            search_action(
                |a, _, _| e.expected_costs(a),
                ACTION_DIM,
                search,
                None,
                &mut r,
            )
        }
        EvalPath::Reference => search_action(
            |a, _, _| model.expected_costs(s, foot, &rows_to_vecs(a)),
            ACTION_DIM,
            search,
            None,
            &mut r,
        ),
    }
}

/// fit-hgp's full search per representative state, both paths: emits its line.
fn bench_full_search(ctx: &super::Ctx, b: &Setup) -> serde_json::Value {
    let search = SearchSettings::from_config(&b.config);
    let model = &b.controller.model().clone();
    let full = |path, s: &[f64], foot| full_search(model, &search, ctx.config.seed, path, s, foot);
    let few = &b.states[..8];
    let (mut full_same, mut full_evals) = (0, 0);
    b.pool.install(|| {
        for (s, foot) in few {
            let a = full(EvalPath::Reference, s, *foot);
            let r = full(EvalPath::Batched, s, *foot);
            full_same += usize::from(a.best_rad == r.best_rad && a.mean_rad == r.mean_rad);
            full_evals = r.evaluations;
        }
    });
    let time_full = |path: EvalPath| {
        b.pool.install(|| {
            time_per_call(|| {
                for (s, foot) in few {
                    std::hint::black_box(full(path, s, *foot));
                }
            })
        }) / few.len() as f64
    };
    let full_ref = time_full(EvalPath::Reference);
    let full_batched = time_full(EvalPath::Batched);
    let full_line = json!({
        "bench": "hgp_full_search", "design_points": b.controller.design_points(),
        "candidates_per_search": full_evals,
        "reference_ms": full_ref * 1e3, "batched_ms": full_batched * 1e3,
        "ratio": full_ref / full_batched, "same_result": full_same, "states": few.len(),
    });
    ctx.emit(&full_line, || {
        format!(
            "fit-hgp search per state ({full_evals} candidates): reference {:.1} ms, batched \
             {:.1} ms: {:.1}x; same result on {full_same}/{}",
            full_ref * 1e3,
            full_batched * 1e3,
            full_ref / full_batched,
            few.len()
        )
    });
    full_line
}

/// The gait-step planner of the run's model (`hgp.planner = "gait-step"`): a decision by
/// the controller's coordinate descent against the exhaustive search over every level
/// combination, on the held-back gait steps of the run's dataset, with the pool filled as
/// a long trial fills it; and the on-line refits, amortised over the steps between them.
fn bench_gait_step(ctx: &super::Ctx, dir: &std::path::Path) -> anyhow::Result<()> {
    use crate::hgp::gait_step::{self, Search, MAX_EXHAUSTIVE};
    use crate::hgp::gait_step_controller::GaitStepController;
    let data_path = ctx.require(crate::artifact::DATASET_FILE, "naohrl collect")?;
    let loaded = crate::hgp::gait_step_artifact::load(dir)
        .with_context(|| format!("loading {}", dir.display()))?;
    let config = loaded.config.clone();
    let data = crate::dataset::read_transitions(&data_path)
        .with_context(|| format!("reading {}", data_path.display()))?;
    let groups = gait_step::action_groups(&data);
    let offset = ctx.config.task.desired_cop_offset_m;
    let steps = gait_step::extract_steps(&data, &groups, loaded.model.tilt_input, |foot| {
        crate::task::target::desired_cop_m(foot, offset)
    })
    .with_context(|| format!("reading the gait steps of {}", data_path.display()))?;
    anyhow::ensure!(
        steps.len() >= 2 * STATES,
        "{}: {} gait steps, the bench needs {}",
        data_path.display(),
        steps.len(),
        2 * STATES
    );
    let online = config.max_online_points.min(steps.len() - STATES);
    let mut controller = GaitStepController::new(loaded);
    let pool = one_thread_pool()?;
    pool.install(|| -> anyhow::Result<()> {
        for s in &steps[..online] {
            controller.add_walked_step(s.clone())?;
        }
        Ok(())
    })?;
    let mut refit_error = None;
    let refit_s = pool.install(|| {
        time_per_call(|| {
            if let Err(e) = controller.refit() {
                refit_error = Some(e);
            }
        })
    });
    if let Some(e) = refit_error {
        return Err(e).context("refitting the gait-step model");
    }
    let hyper_s = pool.install(|| -> anyhow::Result<f64> {
        let watch = super::bench::Stopwatch::start();
        controller.clone().refit_hyperparameters()?;
        Ok(watch.cpu_or_wall_s())
    })?;
    let model = controller.model();
    let probe = &steps[steps.len() - STATES..];
    let decide_all = |search: Search| -> Vec<gait_step::Decision> {
        probe
            .iter()
            .map(|s| model.decide(s.prev_error_m, s.context, &s.prev_offset_rad, search))
            .collect()
    };
    let descent = Search::CoordinateDescent {
        sweeps: config.search_sweeps,
        max_change_rad: config.max_offset_change_rad,
    };
    let descent_s = pool.install(|| {
        time_per_call(|| {
            std::hint::black_box(decide_all(descent));
        })
    }) / STATES as f64;
    let chosen = decide_all(descent);
    let evaluations = chosen.iter().map(|d| d.evaluations).sum::<usize>() / STATES;
    let combinations = model.grid.levels.pow(model.groups_len() as u32);
    let exhaustive = (combinations <= MAX_EXHAUSTIVE).then(|| {
        let s = pool.install(|| {
            time_per_call(|| {
                std::hint::black_box(decide_all(Search::Exhaustive));
            })
        }) / STATES as f64;
        // The search's own quality: descent without the step bound against every combination.
        let unbounded = decide_all(Search::CoordinateDescent {
            sweeps: config.search_sweeps,
            max_change_rad: 0.0,
        });
        let best = decide_all(Search::Exhaustive);
        let gap = unbounded
            .iter()
            .zip(&best)
            .map(|(c, b)| c.expected_cost - b.expected_cost)
            .fold(0.0, f64::max);
        (s, gap)
    });
    let amortised_s = descent_s + refit_s / config.refit_every.max(1) as f64;
    let line = json!({
        "bench": "hgp_gait_step", "design_points": controller.model().layer2_x.nrows(),
        "online_points": online, "decision_ms": descent_s * 1e3,
        "evaluations_per_decision": evaluations,
        "exhaustive_ms": exhaustive.map(|e| e.0 * 1e3), "exhaustive_combinations": combinations,
        "largest_cost_gap_unbounded_descent_to_exhaustive": exhaustive.map(|e| e.1),
        "refit_ms": refit_s * 1e3, "refit_every_steps": config.refit_every,
        "hyper_refit_ms": hyper_s * 1e3, "decision_with_refits_ms": amortised_s * 1e3,
    });
    ctx.emit(&line, || {
        let mut text = format!(
            "gait-step decision (coordinate descent, {evaluations} candidates, {} design \
             points): {:.3} ms",
            controller.model().layer2_x.nrows(),
            descent_s * 1e3
        );
        if let Some((s, gap)) = exhaustive {
            text.push_str(&format!(
                "; exhaustive ({combinations} candidates) {:.3} ms: {:.1}x; largest cost gap \
                 {gap:.4}",
                s * 1e3,
                s / descent_s
            ));
        }
        text.push_str(&format!(
            "\nrefit {:.2} ms every {} gait steps: {:.3} ms a decision with its share; \
             hyperparameter refit {:.0} ms every {} episodes",
            refit_s * 1e3,
            config.refit_every,
            amortised_s * 1e3,
            hyper_s * 1e3,
            config.refit_every_episodes
        ));
        text
    });
    Ok(())
}

pub fn execute(ctx: &super::Ctx, run_model: bool) -> anyhow::Result<()> {
    if run_model {
        let dir = ctx.require(crate::artifact::HGP_DIR, "naohrl fit-hgp")?;
        if crate::hgp::gait_step_artifact::is_gait_step(&dir) {
            return bench_gait_step(ctx, &dir);
        }
    }
    let bench = if run_model {
        setup_from_run(ctx)?
    } else {
        setup(ctx)?
    };
    let decision = bench_decision(&bench);
    let line = report_decision(ctx, &bench, &decision);
    let full_line = bench_full_search(ctx, &bench);
    let summary = json!({ "summary": "bench hgp", "decision": line, "full_search": full_line });
    ctx.emit(&summary, || {
        format!(
            "bench hgp: decision {:.0} -> {:.0} per s ({:.1}x)",
            1.0 / decision.reference_s,
            1.0 / decision.batched_s,
            decision.reference_s / decision.batched_s
        )
    });
    Ok(())
}
