//! naohrl bench nn: the cost of one DDPG update (actor and critic forward and backward,
//! Adam, Polyak) with hidden layers 400-300, a 12-d state and a 10-d action, at batch 64
//! and 256, on one core (all products run sequentially). To show what limits it, the same
//! matrix products are timed alone (their shapes replayed with the same faer calls), and
//! so are the element-wise optimiser and target updates; the rest (sampling, gathering,
//! activations, bias adds) is the difference.
//!
//! The three parts are timed separately, so their shares can add up to slightly more than
//! the whole (the products run a little faster inside the update, where their weights are
//! already in cache). Each figure is thread CPU time (so other processes on a shared machine do not count),
//! the best of several rounds of at least `ROUND_S` each, with the median beside it.

use rand::RngExt;

use super::bench::time_rounds;

use crate::nn::{Adam, AdamConfig, Mlp, MlpSpec, Normalizer, Real};
use crate::rl::ddpg::Ddpg;
use crate::rl::ddpg_config::DdpgConfig;
use crate::seeding::{rng_for, stream, Rng};
use crate::task::layout::{ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};

const HIDDEN: [usize; 2] = [400, 300];
const ROUNDS: usize = 5;
const ROUND_S: f64 = 0.4;

/// Best and median time per call of `f` in µs: thread CPU time where the system reports
/// it, otherwise wall time.
fn time_us(f: impl FnMut()) -> (f64, f64) {
    let per_call = time_rounds(ROUNDS, ROUND_S, 3, f);
    (per_call[0] * 1e6, per_call[ROUNDS / 2] * 1e6)
}

/// One matrix product of an update: `m × k` times `k × n`, with transposition flags.
#[derive(Debug, Clone, Copy)]
struct Product {
    m: usize,
    k: usize,
    n: usize,
    trans_a: bool,
    trans_b: bool,
}

/// The products of an MLP's forward (`backward = false`) or backward pass at `batch`.
fn products(sizes: &[usize], batch: usize, backward: bool, out: &mut Vec<Product>) {
    for w in sizes.windows(2) {
        let (fan_in, fan_out) = (w[0], w[1]);
        if backward {
            // ∂W = ∂Yᵀ X, ∂X = ∂Y W
            out.push(Product {
                m: fan_out,
                k: batch,
                n: fan_in,
                trans_a: true,
                trans_b: false,
            });
            out.push(Product {
                m: batch,
                k: fan_out,
                n: fan_in,
                trans_a: false,
                trans_b: false,
            });
        } else {
            out.push(Product {
                m: batch,
                k: fan_in,
                n: fan_out,
                trans_a: false,
                trans_b: true,
            });
        }
    }
}

/// Every product of one DDPG update, in the order [`Ddpg::update`] runs them.
fn update_products(batch: usize) -> Vec<Product> {
    let actor = [STATE_DIM, HIDDEN[0], HIDDEN[1], ACTION_DIM];
    let critic = [STATE_DIM + ACTION_DIM, HIDDEN[0], HIDDEN[1], 1];
    let mut p = Vec::new();
    products(&actor, batch, false, &mut p); // μ'(s')
    products(&critic, batch, false, &mut p); // Q'(s', μ'(s'))
    products(&critic, batch, false, &mut p); // Q(s, a)
    products(&critic, batch, true, &mut p); // critic loss backward
    products(&actor, batch, false, &mut p); // μ(s)
    products(&critic, batch, false, &mut p); // Q(s, μ(s))
    products(&critic, batch, true, &mut p); // ∂Q/∂a
    products(&actor, batch, true, &mut p); // actor backward
    p
}

/// A network, its target copy, its optimiser and a gradient to apply.
type OptimisedNet = (Mlp<f32>, Mlp<f32>, Adam<f32>, Vec<f32>);

struct Figures {
    batch: usize,
    update_us: (f64, f64),
    products_us: (f64, f64),
    elementwise_us: (f64, f64),
    gflop: f64,
}

fn measure(batch: usize) -> anyhow::Result<Figures> {
    let mut rng = rng_for(0, &[stream::BENCH, batch as u64]);
    let mut agent = filled_agent(batch, &mut rng)?;
    let update_us = time_updates(&mut agent)?;
    let (products_us, gflop) = time_products(batch, &mut rng);
    let elementwise_us = time_elementwise(&mut rng);
    Ok(Figures {
        batch,
        update_us,
        products_us,
        elementwise_us,
        gflop,
    })
}

/// A DDPG agent at `batch` whose replay buffer holds 10,000 random transitions.
fn filled_agent(batch: usize, rng: &mut Rng) -> anyhow::Result<Ddpg> {
    let config = DdpgConfig {
        batch_size: batch,
        // Never reached: `observe` below only stores, the updates are timed directly.
        learning_starts: usize::MAX,
        random_steps: 0,
        replay_capacity: 20_000,
        ..DdpgConfig::default()
    };
    let mut agent = Ddpg::new(
        config,
        Normalizer::identity(STATE_DIM),
        ACTION_DIM,
        ACTION_BOUND_RAD,
        rng_for(1, &[stream::BENCH]),
    )?;
    let b = ACTION_BOUND_RAD;
    for _ in 0..10_000 {
        let s: Vec<f64> = (0..STATE_DIM)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let a: Vec<f64> = (0..ACTION_DIM).map(|_| rng.random_range(-b..b)).collect();
        let s2: Vec<f64> = (0..STATE_DIM)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let r = rng.random_range(-1.0..1.0);
        agent.observe(&s, &a, r, &s2, false)?;
    }
    Ok(agent)
}

/// One whole update (best and median µs).
fn time_updates(agent: &mut Ddpg) -> anyhow::Result<(f64, f64)> {
    let mut failure = None;
    let update_us = time_us(|| {
        if let Err(e) = agent.update() {
            failure = Some(e);
        }
    });
    match failure {
        Some(e) => Err(e.into()),
        None => Ok(update_us),
    }
}

/// The products of one update alone, on buffers of the right sizes (best and median µs),
/// and their GFLOP.
fn time_products(batch: usize, rng: &mut Rng) -> ((f64, f64), f64) {
    let list = update_products(batch);
    let gflop = list
        .iter()
        .map(|p| 2.0 * (p.m * p.k * p.n) as f64)
        .sum::<f64>()
        / 1e9;
    let mut buffers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = list
        .iter()
        .map(|p| {
            let a: Vec<f32> = (0..p.m * p.k)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let bm: Vec<f32> = (0..p.k * p.n)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            (a, bm, vec![0.0; p.m * p.n])
        })
        .collect();
    let products_us = time_us(|| {
        for (p, (a, bm, c)) in list.iter().zip(buffers.iter_mut()) {
            f32::gemm(c, a, p.trans_a, bm, p.trans_b, p.m, p.k, p.n, false);
        }
    });
    (products_us, gflop)
}

/// Adam on both networks and Polyak on both targets (best and median µs).
fn time_elementwise(rng: &mut Rng) -> (f64, f64) {
    let spec_a = MlpSpec::new(
        STATE_DIM,
        &HIDDEN,
        ACTION_DIM,
        crate::nn::Activation::Relu,
        crate::nn::Activation::Tanh,
    );
    let spec_c = MlpSpec::new(
        STATE_DIM + ACTION_DIM,
        &HIDDEN,
        1,
        crate::nn::Activation::Relu,
        crate::nn::Activation::Identity,
    );
    let mut nets: Vec<OptimisedNet> = [spec_a, spec_c]
        .into_iter()
        .map(|spec| {
            let net = Mlp::<f32>::init_ddpg(spec, 3e-3, rng).expect("valid spec");
            let target = net.clone();
            let adam = Adam::new(AdamConfig::with_lr(1e-4), net.num_params()).expect("valid");
            let grads = (0..net.num_params())
                .map(|_| rng.random_range(-1e-3..1e-3))
                .collect();
            (net, target, adam, grads)
        })
        .collect();
    time_us(|| {
        for (net, target, adam, grads) in nets.iter_mut() {
            adam.step(net.params_mut(), grads).ok();
            target.soft_update_from(net, 0.001).ok();
        }
    })
}

/// The JSON line and text of one batch size's figures.
fn batch_line(f: &Figures) -> (serde_json::Value, String) {
    let (u, p, e) = (f.update_us.0, f.products_us.0, f.elementwise_us.0);
    let other = (u - p - e).max(0.0);
    let value = serde_json::json!({
        "bench": "nn",
        "batch": f.batch,
        "update_us": u,
        "update_us_median": f.update_us.1,
        "updates_per_s": 1e6 / u,
        "matrix_products_us": p,
        "matrix_products_share": p / u,
        "matrix_products_gflop_per_update": f.gflop,
        "matrix_products_gflop_s": f.gflop * 1e6 / p,
        "adam_polyak_us": e,
        "other_us": other,
    });
    let text = format!(
        "bench nn: batch {:>3}: update {u:.0} µs (median {:.0}), {:.0} updates/s; matrix products {p:.0} µs ({:.0}%, {:.2} GFLOP at {:.1} GFLOP/s), Adam+Polyak {e:.0} µs ({:.0}%), rest {other:.0} µs",
        f.batch,
        f.update_us.1,
        1e6 / u,
        100.0 * p / u,
        f.gflop,
        f.gflop * 1e6 / p,
        100.0 * e / u,
    );
    (value, text)
}

pub fn execute(ctx: &super::Ctx) -> anyhow::Result<()> {
    ctx.log(format!(
        "bench nn: one DDPG update, actor {STATE_DIM}-400-300-{ACTION_DIM}, critic {}-400-300-1, f32, one core, thread CPU time; best of {ROUNDS} rounds of >= {ROUND_S} s",
        STATE_DIM + ACTION_DIM
    ));
    // Batch-1 actor forward: the per-step cost of acting.
    let mut rng = rng_for(2, &[stream::BENCH]);
    let mut actor = crate::nn::Actor::<f32>::new(
        Normalizer::identity(STATE_DIM),
        &HIDDEN,
        ACTION_DIM,
        ACTION_BOUND_RAD,
        &mut rng,
    )?;
    let obs = vec![0.1; STATE_DIM];
    let act_us = time_us(|| {
        actor.act(&obs).ok();
    });
    let mut lines = Vec::new();
    for batch in [64, 256] {
        lines.push(batch_line(&measure(batch)?));
    }
    for (value, text) in &lines {
        ctx.emit(value, || text.clone());
    }
    let summary = serde_json::json!({
        "bench": "nn",
        "summary": true,
        "act_batch1_us": act_us.0,
        "update_us_batch64": lines[0].0["update_us"],
        "update_us_batch256": lines[1].0["update_us"],
    });
    ctx.emit(&summary, || {
        format!(
            "bench nn: acting (batch 1 actor forward) {:.1} µs; update {:.0} µs at batch 64, {:.0} µs at batch 256",
            act_us.0,
            lines[0].0["update_us"].as_f64().unwrap_or(0.0),
            lines[1].0["update_us"].as_f64().unwrap_or(0.0)
        )
    });
    Ok(())
}
