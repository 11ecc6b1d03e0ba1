//! Numerical tests of the network library: every backward pass against central
//! differences in f64, Adam against hand-computed steps, save/load round trips, bad input.

use super::*;
use crate::seeding::{rng_for, Rng};
use rand::RngExt;

fn rng(i: u64) -> Rng {
    rng_for(12345, &[i])
}

fn random_vec(rng: &mut Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// ‖a − b‖ / ‖b‖ (‖b‖ floored so an all-zero gradient compares absolutely).
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm.max(1e-12)
}

/// Central differences of `loss` with respect to each entry of `x`.
fn numeric_grad(x: &[f64], mut loss: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let h = 1e-6;
    let mut x = x.to_vec();
    (0..x.len())
        .map(|i| {
            let keep = x[i];
            x[i] = keep + h;
            let up = loss(&x);
            x[i] = keep - h;
            let down = loss(&x);
            x[i] = keep;
            (up - down) / (2.0 * h)
        })
        .collect()
}

/// L = Σ c ⊙ y, so ∂L/∂y = c.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Checks parameter and input gradients of an MLP against central differences.
fn check_mlp_gradients(spec: MlpSpec, batch: usize, seed: u64) {
    let mut r = rng(seed);
    let mut net = Mlp::<f64>::init_ddpg(spec.clone(), 0.5, &mut r).unwrap();
    let x = random_vec(&mut r, batch * spec.input_dim(), 1.5);
    let c = random_vec(&mut r, batch * spec.output_dim(), 1.0);
    net.forward(&x, batch).unwrap();
    net.backward(&c).unwrap();
    let analytic_params = net.grads().to_vec();
    let analytic_input = net.input_grad().to_vec();

    let params = net.params().to_vec();
    let mut probe = net.clone();
    let numeric_params = numeric_grad(&params, |p| {
        probe.set_params(p).unwrap();
        dot(probe.forward(&x, batch).unwrap(), &c)
    });
    let mut probe = net.clone();
    let numeric_input = numeric_grad(&x, |xi| dot(probe.forward(xi, batch).unwrap(), &c));
    let ep = rel_err(&analytic_params, &numeric_params);
    let ei = rel_err(&analytic_input, &numeric_input);
    assert!(
        ep < 1e-6,
        "{:?}: parameter gradient rel. error {ep:e}",
        spec.activations
    );
    assert!(
        ei < 1e-6,
        "{:?}: input gradient rel. error {ei:e}",
        spec.activations
    );
}

#[test]
fn dense_layer_backward_matches_central_differences_for_each_activation() {
    for (i, act) in [Activation::Identity, Activation::Relu, Activation::Tanh]
        .into_iter()
        .enumerate()
    {
        let spec = MlpSpec {
            sizes: vec![5, 4],
            activations: vec![act],
        };
        check_mlp_gradients(spec, 7, i as u64);
    }
}

#[test]
fn mlp_backward_matches_central_differences() {
    let spec = MlpSpec {
        sizes: vec![6, 9, 8, 7, 3],
        activations: vec![
            Activation::Relu,
            Activation::Tanh,
            Activation::Relu,
            Activation::Identity,
        ],
    };
    check_mlp_gradients(spec, 5, 10);
    check_mlp_gradients(
        MlpSpec::new(12, &[16, 16], 10, Activation::Relu, Activation::Tanh),
        3,
        11,
    );
}

#[test]
fn actor_and_critic_gradients_match_central_differences() {
    let mut r = rng(20);
    let (od, ad, batch, bound) = (4, 3, 6, 0.1);
    let norm = Normalizer::<f64>::new(&[0.5, -1.0, 0.0, 2.0], &[2.0, 0.5, 1.0, 3.0]).unwrap();
    let mut actor = Actor::new(norm.clone(), &[8, 7], ad, bound, &mut r).unwrap();
    // A non-trivial output layer, so tanh is not in its linear regime.
    for p in actor.net.params_mut() {
        *p *= 3.0;
    }
    let obs = random_vec(&mut r, batch * od, 2.0);
    let c = random_vec(&mut r, batch * ad, 1.0);
    let a = actor.forward(&obs, batch).unwrap().to_vec();
    assert!(a.iter().all(|v| v.abs() <= bound));
    actor.backward(&c).unwrap();
    let analytic = actor.net.grads().to_vec();
    let analytic_obs = actor.obs_grad();
    let params = actor.net.params().to_vec();
    let mut probe = actor.clone();
    let numeric = numeric_grad(&params, |p| {
        probe.net.set_params(p).unwrap();
        dot(probe.forward(&obs, batch).unwrap(), &c)
    });
    let mut probe = actor.clone();
    let numeric_obs = numeric_grad(&obs, |o| dot(probe.forward(o, batch).unwrap(), &c));
    assert!(rel_err(&analytic, &numeric) < 1e-6);
    assert!(rel_err(&analytic_obs, &numeric_obs) < 1e-6);

    let mut critic = Critic::new(norm, &[9, 8], ad, bound, &mut r).unwrap();
    for p in critic.net.params_mut() {
        *p *= 3.0;
    }
    let cq = random_vec(&mut r, batch, 1.0);
    critic.forward(&obs, &a, batch).unwrap();
    critic.backward(&cq).unwrap();
    let analytic_action = critic.action_grad().to_vec();
    let analytic_params = critic.net.grads().to_vec();
    let mut probe = critic.clone();
    let numeric_action = numeric_grad(&a, |ai| dot(probe.forward(&obs, ai, batch).unwrap(), &cq));
    let params = critic.net.params().to_vec();
    let mut probe = critic.clone();
    let numeric_params = numeric_grad(&params, |p| {
        probe.net.set_params(p).unwrap();
        dot(probe.forward(&obs, &a, batch).unwrap(), &cq)
    });
    assert!(rel_err(&analytic_action, &numeric_action) < 1e-6);
    assert!(rel_err(&analytic_params, &numeric_params) < 1e-6);
}

#[test]
fn ddpg_initialisation_respects_the_papers_ranges() {
    let mut r = rng(30);
    let net = Mlp::<f32>::init_ddpg(
        MlpSpec::new(12, &[400, 300], 10, Activation::Relu, Activation::Tanh),
        3e-3,
        &mut r,
    )
    .unwrap();
    let layers = net.layers();
    let p = net.params();
    let max_abs = |l: &dense::DenseLayout| {
        p[l.weight_offset..l.end()]
            .iter()
            .fold(0.0f32, |m, v| m.max(v.abs()))
    };
    assert!(max_abs(&layers[0]) <= 1.0 / 12f32.sqrt());
    assert!(max_abs(&layers[0]) > 0.9 / 12f32.sqrt());
    assert!(max_abs(&layers[1]) <= 1.0 / 20.0);
    assert!(max_abs(&layers[2]) <= 3e-3 && max_abs(&layers[2]) > 2.5e-3);
}

#[test]
fn adam_steps_on_a_quadratic_equal_hand_computed_values() {
    // f(x) = ½ (2 x₀² − 0.5 x₁²), ∇f = (2 x₀, −0.5 x₁), x = (1, 3), lr 0.1, β = (0.9, 0.999).
    // Step 1: m̂ = g, v̂ = g², so x₀ = 1 − 0.1·2/(2 + 1e-8) = 0.9000000005.
    // Steps 2 and 3 worked out the same way (m, v recursions, bias corrections 1 − βᵗ).
    let expected = [
        [0.9000000005, 3.0999999993333334],
        [0.8004122286917927, 3.2000720133731426],
        [0.7015862729460302, 3.300261331482557],
    ];
    let mut adam = Adam::<f64>::new(AdamConfig::with_lr(0.1), 2).unwrap();
    let mut x = vec![1.0, 3.0];
    for want in expected {
        let g = vec![2.0 * x[0], -0.5 * x[1]];
        adam.step(&mut x, &g).unwrap();
        assert!((x[0] - want[0]).abs() < 1e-14, "{} vs {}", x[0], want[0]);
        assert!((x[1] - want[1]).abs() < 1e-14, "{} vs {}", x[1], want[1]);
    }
    assert_eq!(adam.steps(), 3);
}

#[test]
fn adam_reports_the_gradient_norm_and_rejects_nan() {
    let mut adam = Adam::<f64>::new(AdamConfig::with_lr(0.1), 2).unwrap();
    let mut x = vec![0.0, 0.0];
    assert_eq!(adam.step(&mut x, &[3.0, 4.0]).unwrap(), 5.0);
    let before = x.clone();
    assert!(matches!(
        adam.step(&mut x, &[f64::NAN, 0.0]),
        Err(NnError::NonFinite { .. })
    ));
    assert_eq!(x, before);
    assert_eq!(adam.steps(), 1, "the rejected step is not counted");
    assert!(Adam::<f64>::new(AdamConfig::with_lr(-1.0), 2).is_err());
}

#[test]
fn polyak_averaging_and_hard_copy() {
    let mut r = rng(40);
    let spec = MlpSpec::new(3, &[4], 2, Activation::Relu, Activation::Identity);
    let source = Mlp::<f64>::init_ddpg(spec.clone(), 0.1, &mut r).unwrap();
    let mut target = Mlp::<f64>::init_ddpg(spec, 0.1, &mut r).unwrap();
    let before = target.params().to_vec();
    target.soft_update_from(&source, 0.25).unwrap();
    for ((t, b), s) in target.params().iter().zip(&before).zip(source.params()) {
        assert!((t - (0.25 * s + 0.75 * b)).abs() < 1e-15);
    }
    target.copy_params_from(&source).unwrap();
    assert_eq!(target.params(), source.params());
    let other = Mlp::<f64>::zeros(MlpSpec::new(
        3,
        &[5],
        2,
        Activation::Relu,
        Activation::Identity,
    ))
    .unwrap();
    assert!(target.soft_update_from(&other, 0.5).is_err());
}

fn trained_pair() -> (Actor<f32>, Adam<f32>, Vec<f32>, Vec<f32>) {
    let mut r = rng(50);
    let norm = Normalizer::new(&[0.1; 12], &[2.0; 12]).unwrap();
    let actor = Actor::<f32>::new(norm, &[32, 16], 10, 0.1, &mut r).unwrap();
    let adam = Adam::new(AdamConfig::with_lr(1e-3), actor.net.num_params()).unwrap();
    let x: Vec<f32> = (0..8 * 12).map(|_| r.random_range(-1.0..1.0)).collect();
    let t: Vec<f32> = (0..8 * 10).map(|_| r.random_range(-0.1..0.1)).collect();
    (actor, adam, x, t)
}

/// A few MSE steps, the same for both runs of the round-trip test.
fn train_steps(actor: &mut Actor<f32>, adam: &mut Adam<f32>, x: &[f32], t: &[f32], steps: usize) {
    for _ in 0..steps {
        let y = actor.forward(x, 8).unwrap().to_vec();
        let g: Vec<f32> = y.iter().zip(t).map(|(a, b)| 2.0 * (a - b) / 8.0).collect();
        actor.backward(&g).unwrap();
        let (p, g) = actor.net.params_and_grads_mut();
        adam.step(p, g).unwrap();
    }
}

#[test]
fn save_load_gives_bit_identical_outputs_and_training_continues_identically() {
    let (mut actor, mut adam, x, t) = trained_pair();
    train_steps(&mut actor, &mut adam, &x, &t, 5);

    let bytes = actor.to_bytes(&[("note", "test".into())]).unwrap();
    let mut loaded = Actor::<f32>::from_bytes(&bytes, "mem").unwrap();
    let a: Vec<u32> = actor
        .forward(&x, 8)
        .unwrap()
        .iter()
        .map(|v| v.to_bits())
        .collect();
    let b: Vec<u32> = loaded
        .forward(&x, 8)
        .unwrap()
        .iter()
        .map(|v| v.to_bits())
        .collect();
    assert_eq!(a, b);

    let mut w = io::TensorWriter::new();
    adam.write_into(&mut w, "opt.");
    let opt_bytes = w.to_bytes().unwrap();
    let r = io::TensorReader::parse(&opt_bytes, "mem").unwrap();
    let mut adam_loaded = Adam::<f32>::read_from(&r, "opt.", loaded.net.num_params()).unwrap();
    assert_eq!(adam_loaded, adam);

    train_steps(&mut actor, &mut adam, &x, &t, 7);
    train_steps(&mut loaded, &mut adam_loaded, &x, &t, 7);
    let pa: Vec<u32> = actor.net.params().iter().map(|v| v.to_bits()).collect();
    let pb: Vec<u32> = loaded.net.params().iter().map(|v| v.to_bits()).collect();
    assert_eq!(pa, pb);

    // The file on disk is the same bytes and loads with a dimension check.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("actor.safetensors");
    actor.save(&path, &[]).unwrap();
    assert!(Actor::load(&path, 12, 10, 0.1).is_ok());
    let err = Actor::load(&path, 13, 10, 0.1).unwrap_err().to_string();
    assert!(err.contains("observation"), "{err}");
    assert!(Actor::load(&path, 12, 9, 0.1).is_err());
    // A policy bounded tighter than the environment loads; a wider one does not.
    assert!(Actor::load(&path, 12, 10, 0.2).is_ok());
    let err = Actor::load(&path, 12, 10, 0.05).unwrap_err().to_string();
    assert!(err.contains("exceeds"), "{err}");
}

#[test]
fn bad_inputs_and_bad_files_give_errors_not_panics() {
    let (mut actor, _, x, _) = trained_pair();
    let mut bad = x.clone();
    bad[5] = f32::NAN;
    assert!(matches!(
        actor.forward(&bad, 8),
        Err(NnError::NonFinite { .. })
    ));
    assert!(matches!(
        actor.forward(&x[..50], 8),
        Err(NnError::Dimension { .. })
    ));
    assert!(actor.forward(&x, 0).is_err());
    assert!(actor.backward(&[0.0; 3]).is_err());
    assert!(actor.act(&[0.0; 11]).is_err());
    let mut fresh =
        Mlp::<f32>::zeros(MlpSpec::new(2, &[], 1, Activation::Relu, Activation::Relu)).unwrap();
    assert!(fresh.backward(&[1.0]).is_err(), "backward before forward");
    assert!(
        Mlp::<f32>::zeros(MlpSpec::new(2, &[0], 1, Activation::Relu, Activation::Relu)).is_err()
    );

    let bytes = actor.to_bytes(&[]).unwrap();
    // Truncated at every length class: header, tensor data.
    for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
        let err = Actor::<f32>::from_bytes(&bytes[..cut], "cut").unwrap_err();
        assert!(matches!(err, NnError::Format { .. }), "{err}");
    }
    // A file whose layout metadata disagrees with its tensors (wrong shape).
    let mut w = io::TensorWriter::new();
    actor.write_into(&mut w, "");
    w.put_meta("format", policy::ACTOR_FORMAT);
    w.put_meta("sizes", "12,33,16,10");
    let err = Actor::<f32>::from_bytes(&w.to_bytes().unwrap(), "shape")
        .unwrap_err()
        .to_string();
    assert!(err.contains("shape"), "{err}");
    // Another safetensors file that is not an actor.
    let mut w = io::TensorWriter::new();
    w.put::<f32>("x", &[2], &[1.0, 2.0]);
    assert!(Actor::<f32>::from_bytes(&w.to_bytes().unwrap(), "other").is_err());
    // NaN weights in a file.
    let mut nan_actor = actor.clone();
    nan_actor.net.params_mut()[0] = f32::NAN;
    assert!(Actor::<f32>::from_bytes(&nan_actor.to_bytes(&[]).unwrap(), "nan").is_err());
    // f64 weights where f32 is expected.
    let wide = actor.net.cast::<f64>();
    let mut w = io::TensorWriter::new();
    wide.write_into(&mut w, "");
    assert!(Mlp::<f32>::read_from(
        &io::TensorReader::parse(&w.to_bytes().unwrap(), "f64").unwrap(),
        ""
    )
    .is_err());
    // Bad normalisation statistics.
    assert!(Normalizer::<f32>::new(&[0.0, f64::NAN], &[1.0, 1.0]).is_err());
    assert!(Normalizer::<f32>::new(&[0.0], &[1.0, 1.0]).is_err());
}

#[test]
fn an_actor_with_extra_inputs_acts_as_before_whatever_the_extras_and_learns_on_them() {
    let mut r = rng(40);
    let norm = Normalizer::<f32>::new(&[0.1, -0.2, 0.3], &[0.5, 1.0, 2.0]).unwrap();
    let mut actor = Actor::<f32>::new(norm, &[8, 6], 2, 0.1, &mut r).unwrap();
    let mut wide = actor.with_extra_inputs(&[0.0, 1.0], &[0.5, 2.0]).unwrap();
    assert_eq!((wide.obs_dim(), wide.action_dim()), (5, 2));
    assert_eq!(wide.norm.mean[3..], [0.0, 1.0]);
    assert_eq!(wide.norm.std[3..], [0.5, 2.0]);
    for _ in 0..20 {
        let s = random_vec(&mut r, 3, 1.0);
        let extras = random_vec(&mut r, 2, 5.0);
        let a = actor.act(&s).unwrap();
        let b = wide.act(&[s.clone(), extras].concat()).unwrap();
        assert!(rel_err(&b, &a) < 1e-6, "{a:?} vs {b:?}");
    }
    // The new inputs have gradients (zero weights, not cut off): the first layer's
    // gradient w.r.t. them is non-zero after a backward pass.
    let obs: Vec<f32> = [0.2f32, 0.1, -0.3, 0.7, -0.4].to_vec();
    wide.forward(&obs, 1).unwrap();
    wide.backward(&[1.0, -1.0]).unwrap();
    let first = wide.net.layers()[0];
    let g = &wide.net.grads()[first.weight_offset..first.bias_offset];
    let extra_grads: f32 = (0..first.fan_out)
        .map(|row| g[row * first.fan_in + 3].abs() + g[row * first.fan_in + 4].abs())
        .sum();
    assert!(extra_grads > 0.0);
    // Mismatched statistics are refused.
    assert!(actor.with_extra_inputs(&[0.0], &[1.0, 1.0]).is_err());
}

#[test]
fn an_actor_with_a_constant_output_gives_it_in_every_state_and_can_still_learn() {
    let mut r = rng(41);
    let norm = Normalizer::<f32>::new(&[0.1, -0.2, 0.3], &[0.5, 1.0, 2.0]).unwrap();
    let actor = Actor::<f32>::new(norm, &[8, 6], 2, 0.1, &mut r).unwrap();
    let mut constant = actor.with_constant_output(&[-0.05, 0.09]).unwrap();
    for _ in 0..20 {
        let s = random_vec(&mut r, 3, 3.0);
        let a = constant.act(&s).unwrap();
        assert!(
            (a[0] + 0.05).abs() < 1e-6 && (a[1] - 0.09).abs() < 1e-6,
            "{a:?}"
        );
    }
    // The output layer's weights have gradients: learning moves it off the constant.
    constant.forward(&[0.2f32, 0.1, -0.3], 1).unwrap();
    constant.backward(&[1.0, -1.0]).unwrap();
    let last = *constant.net.layers().last().unwrap();
    let g = &constant.net.grads()[last.weight_offset..last.bias_offset];
    assert!(g.iter().any(|v| *v != 0.0));
    // At or beyond the bound, or of the wrong length: refused.
    assert!(actor.with_constant_output(&[0.1, 0.0]).is_err());
    assert!(actor.with_constant_output(&[0.0]).is_err());
    assert!(actor.with_constant_output(&[f64::NAN, 0.0]).is_err());
}
