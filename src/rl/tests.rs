//! Tests of the RL core: the pendulum's dynamics, bootstrapping with (1 − terminated),
//! bit-exact checkpoint and resume, and the pendulum swing-up check of DDPG.

use super::ddpg::Ddpg;
use super::ddpg_config::DdpgConfig;
use super::pendulum::{Pendulum, EPISODE_STEPS};
use crate::env::Env;
use crate::nn::{Actor, Normalizer};
use crate::seeding::rng_for;

#[test]
fn pendulum_step_matches_the_closed_form_and_ends_by_truncation() {
    let mut env = Pendulum::new();
    env.set_state(0.3, 0.5);
    let step = env.step(&[1.0]).unwrap();
    let omega = 0.5 + (15.0 * 0.3f64.sin() + 3.0) * 0.05;
    let theta = 0.3 + omega * 0.05;
    assert!((step.observation[0] - theta.cos()).abs() < 1e-15);
    assert!((step.observation[1] - theta.sin()).abs() < 1e-15);
    assert!((step.observation[2] - omega).abs() < 1e-15);
    assert!((step.reward + (0.09 + 0.1 * 0.25 + 0.001)).abs() < 1e-15);
    // Torque is clipped to 2; the angle in the cost is wrapped (θ = 2π + 0.1 costs 0.01).
    env.set_state(2.0 * std::f64::consts::PI + 0.1, 0.0);
    let step = env.step(&[50.0]).unwrap();
    assert!((step.reward + (0.01 + 0.004)).abs() < 1e-12);
    // Hanging straight down at rest stays there.
    env.set_state(std::f64::consts::PI, 0.0);
    for _ in 1..EPISODE_STEPS {
        let s = env.step(&[0.0]).unwrap();
        assert!(!s.done());
    }
    let last = env.step(&[0.0]).unwrap();
    assert!(last.truncated && !last.terminated);
    assert!((last.observation[0] + 1.0).abs() < 1e-9);
    assert!(env.step(&[0.0]).is_err(), "step after the episode ended");
    env.reset(3);
    assert!(env.step(&[0.0, 1.0]).is_err());
    assert!(env.step(&[f64::NAN]).is_err());
}

fn tiny_config() -> DdpgConfig {
    DdpgConfig {
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        batch_size: 16,
        learning_starts: 32,
        random_steps: 32,
        replay_capacity: 500,
        tau: 0.05,
        ..Default::default()
    }
}

#[test]
fn critic_bootstraps_through_truncation_but_not_through_termination() {
    // A one-state task with reward 1 per step: Q = 1 if every step is terminal,
    // Q = 1/(1 − γ) = 5 if the episode only gets cut (γ = 0.8).
    for (terminated, expected) in [(true, 1.0), (false, 5.0)] {
        let config = DdpgConfig {
            gamma: 0.8,
            critic_lr: 3e-3,
            ..tiny_config()
        };
        let mut agent =
            Ddpg::new(config, Normalizer::identity(1), 1, 1.0, rng_for(5, &[])).unwrap();
        let obs = [0.5];
        for _ in 0..3000 {
            let a = agent.act(&obs).unwrap();
            agent.observe(&obs, &a, 1.0, &obs, terminated).unwrap();
        }
        let stats = agent.update().unwrap();
        assert!(
            (stats.mean_q - expected).abs() < 0.1 * expected,
            "terminated={terminated}: mean Q {} vs {expected}",
            stats.mean_q
        );
    }
}

/// Runs `steps` environment steps of training, episodes seeded by their index.
fn run(
    agent: &mut Ddpg,
    env: &mut Pendulum,
    steps: usize,
    start_step: usize,
    env_seed: u64,
) -> Vec<f64> {
    let mut returns = Vec::new();
    let mut episode_return = 0.0;
    let mut obs = env.observation();
    for t in start_step..start_step + steps {
        if t % EPISODE_STEPS == 0 {
            obs = env.reset(crate::seeding::derive_seed(
                env_seed,
                &[(t / EPISODE_STEPS) as u64],
            ));
            episode_return = 0.0;
        }
        let action = agent.act(&obs).unwrap();
        let step = env.step(&action).unwrap();
        agent
            .observe(
                &obs,
                &action,
                step.reward,
                &step.observation,
                step.terminated,
            )
            .unwrap();
        episode_return += step.reward;
        if step.done() {
            agent.end_episode();
            returns.push(episode_return);
        }
        obs = step.observation;
    }
    returns
}

#[test]
fn checkpoint_and_resume_continue_bit_identically() {
    checkpoint_and_resume_with(tiny_config());
}

#[test]
fn td3_checkpoint_and_resume_continue_bit_identically() {
    checkpoint_and_resume_with(DdpgConfig {
        twin_critics: true,
        target_noise_std: 0.2,
        actor_update_every: 2,
        ..tiny_config()
    });
}

#[test]
fn n_step_checkpoint_and_resume_mid_episode_continue_bit_identically() {
    let config = DdpgConfig {
        n_step: 3,
        ..tiny_config()
    };
    // Step 151 is inside the first 200-step episode: steps are pending there.
    let bytes = checkpoint_and_resume_at(config.clone(), 151);
    let first = Ddpg::from_checkpoint_bytes(&bytes, "mem").unwrap();
    assert_eq!(first.pending_steps(), 2, "a checkpoint with steps pending");
    // A checkpoint claiming more pending steps than n − 1 is refused.
    let bad = DdpgConfig {
        n_step: 2,
        ..config
    };
    let mut w = crate::nn::io::TensorWriter::new();
    first.write_into(&mut w);
    w.put_meta("ddpg.config", serde_json::to_string(&bad).unwrap());
    let bytes = w.to_bytes().unwrap();
    assert!(Ddpg::from_checkpoint_bytes(&bytes, "bad").is_err());
}

/// A scripted episode for the n-step mechanism: observation = step index.
fn n_step_agent(n_step: usize, gamma: f64) -> Ddpg {
    Ddpg::new(
        DdpgConfig {
            n_step,
            gamma,
            learning_starts: 1000,
            ..tiny_config()
        },
        Normalizer::identity(1),
        1,
        1.0,
        rng_for(2, &[]),
    )
    .unwrap()
}

#[test]
fn n_step_transitions_sum_discounted_rewards_and_end_with_the_steps_left() {
    // γ = 0.5, n = 3, rewards 1, 2, 4, 8, 16 over observations 0..5, then a time limit.
    let mut agent = n_step_agent(3, 0.5);
    let rewards = [1.0, 2.0, 4.0, 8.0, 16.0];
    for (t, &r) in rewards.iter().enumerate() {
        agent
            .observe(&[t as f64], &[0.0], r, &[t as f64 + 1.0], false)
            .unwrap();
    }
    // Stored so far: from s0 (1 + 0.5·2 + 0.25·4 = 3, to s3) and s1 (2 + 2 + 2 = 6, to s4),
    // s2 (4 + 4 + 4 = 12, to s5).
    assert_eq!(agent.replay_len(), 3);
    assert_eq!(agent.pending_steps(), 2);
    agent.end_episode();
    // The cut leaves s3 (8 + 8 = 16, 2 steps to s5) and s4 (16, 1 step to s5).
    let replay = agent.replay();
    let expected = [
        (0.0, 3.0, 3.0, 3),
        (1.0, 6.0, 4.0, 3),
        (2.0, 12.0, 5.0, 3),
        (3.0, 16.0, 5.0, 2),
        (4.0, 16.0, 5.0, 1),
    ];
    assert_eq!(replay.len(), 5);
    for (i, &(obs, ret, next, horizon)) in expected.iter().enumerate() {
        let (o, n) = replay.observations(i).unwrap();
        let (r, terminated, h) = replay.outcome(i).unwrap();
        assert_eq!(
            (o[0], n[0], r, terminated, h),
            (obs, next, ret, false, horizon),
            "row {i}"
        );
    }
    // A terminal step stores every pending step as terminal, with its steps left.
    let mut agent = n_step_agent(3, 0.5);
    agent.observe(&[0.0], &[0.0], 1.0, &[1.0], false).unwrap();
    agent.observe(&[1.0], &[0.0], 2.0, &[2.0], true).unwrap();
    assert_eq!(agent.pending_steps(), 0);
    let replay = agent.replay();
    assert_eq!(replay.outcome(0).unwrap(), (2.0, true, 2)); // 1 + 0.5·2
    assert_eq!(replay.outcome(1).unwrap(), (2.0, true, 1));
    assert_eq!(replay.observations(0).unwrap().1, &[2.0]);
    // The targets: y = r + γ^h (1 − terminated) Q'.
    let mut out = Vec::new();
    super::ddpg::bootstrap_targets(
        &[3.0, 16.0, 2.0],
        &[0.0, 0.0, 1.0],
        Some(&[3.0, 2.0, 2.0]),
        &[8.0, 8.0, 8.0],
        None,
        0.5,
        &mut out,
    );
    assert_eq!(out, vec![3.0 + 0.125 * 8.0, 16.0 + 0.25 * 8.0, 2.0]);
}

#[test]
fn prior_regularised_checkpoint_and_resume_continue_bit_identically() {
    checkpoint_and_resume_with(DdpgConfig {
        prior_l2: 0.5,
        ..tiny_config()
    });
}

#[test]
fn the_prior_pull_holds_the_actor_between_its_start_and_the_critics_optimum() {
    // With Q = −a² the actor minimises a² + λ₀·(a − a₀)² (bound 1), whose minimum is
    // a = λ₀·a₀ / (1 + λ₀): with λ₀ = 1, half way from a₀ ≈ 0.6 to 0.
    let base = pull_config();
    let (start, pulled) = actor_output_after(base.clone(), 4000, quadratic);
    let with_prior = DdpgConfig {
        prior_l2: 1.0,
        ..base
    };
    let (_, held) = actor_output_after(with_prior.clone(), 4000, quadratic);
    let expected = 0.5 * start;
    assert!(pulled.abs() < 0.05, "without the prior: {pulled}");
    assert!(
        (held - expected).abs() < 0.05,
        "with the prior: {held}, expected {expected}"
    );
    // On an action-blind Q only the prior acts: the actor stays at its start.
    let (start, kept) = actor_output_after(with_prior, 4000, action_blind);
    assert!((kept - start).abs() < 0.05, "{kept} vs {start}");
}

#[test]
fn twin_critic_targets_take_the_minimum_and_stop_at_a_terminal_state() {
    let mut out = Vec::new();
    let (reward, terminated) = ([1.0f32, -2.0, 0.5], [0.0f32, 0.0, 1.0]);
    let (q1, q2) = ([10.0f32, -3.0, 7.0], [4.0f32, 5.0, -1.0]);
    super::ddpg::bootstrap_targets(&reward, &terminated, None, &q1, Some(&q2), 0.5, &mut out);
    assert_eq!(out, vec![1.0 + 0.5 * 4.0, -2.0 + 0.5 * -3.0, 0.5]);
    super::ddpg::bootstrap_targets(&reward, &terminated, None, &q1, None, 0.5, &mut out);
    assert_eq!(out, vec![1.0 + 0.5 * 10.0, -2.0 + 0.5 * -3.0, 0.5]);
}

fn checkpoint_and_resume_with(config: DdpgConfig) {
    checkpoint_and_resume_at(config, 200);
}

/// Trains 400 pendulum steps straight, and again checkpointed and resumed after `split`
/// steps; both end in the same state. Returns the checkpoint.
fn checkpoint_and_resume_at(config: DdpgConfig, split: usize) -> Vec<u8> {
    let make = || {
        Ddpg::new(
            config.clone(),
            Normalizer::identity(3),
            1,
            2.0,
            rng_for(9, &[1]),
        )
        .unwrap()
    };
    let (mut straight, mut env_a) = (make(), Pendulum::new());
    run(&mut straight, &mut env_a, 400, 0, 7);

    let (mut first, mut env_b) = (make(), Pendulum::new());
    run(&mut first, &mut env_b, split, 0, 7);
    let bytes = first.to_checkpoint_bytes().unwrap();
    let mut resumed = Ddpg::from_checkpoint_bytes(&bytes, "mem").unwrap();
    assert!(resumed.same_state_as(&first));
    assert_eq!(resumed.to_checkpoint_bytes().unwrap(), bytes);
    drop(first);
    // Episodes are 200 steps and reseeded from their index; within one the environment
    // continues from where it stopped.
    run(&mut resumed, &mut env_b, 400 - split, split, 7);
    assert!(resumed.same_state_as(&straight));
    assert_eq!(
        resumed.to_checkpoint_bytes().unwrap(),
        straight.to_checkpoint_bytes().unwrap()
    );

    // A truncated or foreign checkpoint is an error, not a panic.
    assert!(Ddpg::from_checkpoint_bytes(&bytes[..bytes.len() / 3], "cut").is_err());
    let actor_file = straight.actor().to_bytes(&[]).unwrap();
    assert!(Ddpg::from_checkpoint_bytes(&actor_file, "actor").is_err());
    bytes
}

#[test]
fn agent_rejects_bad_transitions() {
    let mut agent = Ddpg::new(
        tiny_config(),
        Normalizer::identity(3),
        1,
        2.0,
        rng_for(1, &[]),
    )
    .unwrap();
    assert!(agent.act(&[0.0, 1.0]).is_err());
    assert!(agent.act(&[0.0, f64::NAN, 1.0]).is_err());
    assert!(agent
        .observe(&[0.0; 3], &[0.0], f64::NAN, &[0.0; 3], false)
        .is_err());
    assert!(agent
        .observe(&[0.0; 3], &[0.0, 0.0], 1.0, &[0.0; 3], false)
        .is_err());
    assert!(agent.update().is_err(), "update with an empty buffer");
    let bad = DdpgConfig {
        tau: 0.0,
        ..tiny_config()
    };
    assert!(Ddpg::new(bad, Normalizer::identity(3), 1, 2.0, rng_for(1, &[])).is_err());
}

/// The pendulum settings of the swing-up check.
pub fn pendulum_config() -> DdpgConfig {
    DdpgConfig {
        gamma: 0.98,
        tau: 0.005,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        batch_size: 128,
        replay_capacity: 20_000,
        random_steps: 1000,
        learning_starts: 1000,
        updates_per_step: 1,
        noise_std: 0.1,
        actor_delay_updates: 0,
        action_bound_rad: 0.1,
        ..DdpgConfig::default()
    }
}

/// A one-state task of terminal steps (so Q(s, a) = reward(a)), from an actor pushed to
/// +0.6·bound: the actor's output after `steps` environment steps.
fn actor_output_after(config: DdpgConfig, steps: usize, reward: fn(f64) -> f64) -> (f64, f64) {
    let mut rng = rng_for(3, &[]);
    let mut actor = Actor::new(
        Normalizer::identity(1),
        &config.actor_hidden,
        1,
        1.0,
        &mut rng,
    )
    .unwrap();
    // Push the actor's output bias so that μ(s) ≈ tanh(0.7) ≈ 0.6.
    let n = actor.net.num_params();
    actor.net.params_mut()[n - 1] = 0.7;
    let mut agent = Ddpg::with_actor(config, actor, rng).unwrap();
    let obs = [0.5];
    let before = agent.act_greedy(&obs).unwrap()[0];
    for _ in 0..steps {
        let a = agent.act(&obs).unwrap();
        agent.observe(&obs, &a, reward(a[0]), &obs, true).unwrap();
    }
    (before, agent.act_greedy(&obs).unwrap()[0])
}

/// Q(s, a) = −a²: the critic's ∂Q/∂a pulls the actor to 0.
fn quadratic(a: f64) -> f64 {
    -a * a
}

/// Q(s, a) = 0: the critic's ∂Q/∂a carries no signal.
fn action_blind(_: f64) -> f64 {
    0.0
}

/// Uniform random actions over the whole range first, so that the critic knows Q(s, ·)
/// everywhere before the actor follows its gradient.
fn pull_config() -> DdpgConfig {
    DdpgConfig {
        noise_std: 0.3,
        random_steps: 1000,
        learning_starts: 1000,
        critic_hidden: vec![32],
        batch_size: 64,
        replay_capacity: 5000,
        ..tiny_config()
    }
}

#[test]
fn actor_waits_for_the_critic_then_the_critics_gradient_pulls_it() {
    let base = pull_config();
    // Delayed: 300 updates (the first 1000 steps only fill the buffer) change nothing.
    let delayed = DdpgConfig {
        actor_delay_updates: 1000,
        ..base.clone()
    };
    let (before, after) = actor_output_after(delayed, 1300, quadratic);
    assert_eq!(before, after, "the actor moved before actor_delay_updates");
    // Then the critic's gradient moves it to the optimum; an action-blind one does not.
    let (before, pulled) = actor_output_after(base.clone(), 2500, quadratic);
    let (_, free) = actor_output_after(base, 2500, action_blind);
    assert!(before > 0.55, "{before}");
    assert!(pulled.abs() < 0.1, "actor output on Q = -a²: {pulled}");
    assert!(
        free.abs() > 0.3,
        "actor output on an action-blind Q: {free}"
    );
}

/// Issue 6's check: mean return over the last 10 episodes ≥ −200 within 20,000 steps,
/// 3 of 3 seeds (Stable-Baselines3's DDPG: about −152 ± 94). Seeds run in parallel threads.
#[test]
fn ddpg_swings_up_the_pendulum_for_three_of_three_seeds() {
    let results: Vec<(u64, f64)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..3u64)
            .map(|seed| {
                scope.spawn(move || {
                    let mut agent = Ddpg::new(
                        pendulum_config(),
                        Normalizer::identity(3),
                        1,
                        2.0,
                        rng_for(seed, &[100]),
                    )
                    .unwrap();
                    let mut env = Pendulum::new();
                    let returns = run(&mut agent, &mut env, 20_000, 0, 1000 + seed);
                    assert_eq!(returns.len(), 100);
                    let last10 = returns[90..].iter().sum::<f64>() / 10.0;
                    (seed, last10)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (seed, last10) in &results {
        eprintln!("pendulum seed {seed}: mean return of the last 10 episodes {last10:.1}");
    }
    for (seed, last10) in results {
        assert!(
            last10 >= -200.0,
            "seed {seed}: mean return {last10:.1} < -200"
        );
    }
}

#[test]
fn actor_loss_is_reported_only_once_the_actor_learns() {
    // During the critic-only warm-up the actor is not evaluated, so there is no actor loss.
    let config = DdpgConfig {
        learning_starts: 1000, // updates only by hand below
        actor_delay_updates: 3,
        ..tiny_config()
    };
    let mut agent = Ddpg::new(config, Normalizer::identity(1), 1, 1.0, rng_for(9, &[])).unwrap();
    let obs = [0.5];
    for _ in 0..20 {
        let a = agent.act(&obs).unwrap();
        agent.observe(&obs, &a, 1.0, &obs, false).unwrap();
    }
    for update in 0..3 {
        let stats = agent.update().unwrap();
        assert_eq!(stats.actor_loss, None, "update {update} is in the warm-up");
        assert!(stats.critic_loss.is_finite());
    }
    let loss = agent.update().unwrap().actor_loss;
    assert!(
        loss.is_some_and(f64::is_finite),
        "actor loss after the warm-up: {loss:?}"
    );
}

#[test]
fn a_prefilled_buffer_holds_the_stored_transitions_and_counts_no_step() {
    let config = DdpgConfig {
        actor_hidden: vec![8],
        critic_hidden: vec![8],
        learning_starts: 4,
        batch_size: 4,
        ..DdpgConfig::default()
    };
    let mut agent = Ddpg::new(config, Normalizer::identity(3), 1, 2.0, rng_for(1, &[])).unwrap();
    for i in 0..20 {
        let v = i as f64;
        agent
            .store(
                &[v, -v, 0.5],
                &[0.01 * v],
                100.0 + v,
                &[v + 1.0, 0.0, 0.0],
                i == 7,
            )
            .unwrap();
    }
    assert!(agent
        .store(&[0.0; 2], &[0.0], 0.0, &[0.0; 3], false)
        .is_err());
    assert!(agent
        .store(&[0.0; 3], &[0.0], f64::NAN, &[0.0; 3], false)
        .is_err());
    assert_eq!(
        (agent.replay_len(), agent.env_steps(), agent.updates()),
        (20, 0, 0)
    );
    // Every sampled row is one of the stored transitions, whole.
    let mut batch = super::replay::Batch::default();
    agent.replay().sample(16, &mut rng_for(2, &[]), &mut batch);
    for k in 0..batch.len {
        let v = batch.obs[3 * k];
        assert_eq!(batch.obs[3 * k + 1], -v);
        assert_eq!(batch.reward[k], 100.0 + v);
        assert_eq!(batch.action[k], (0.01 * f64::from(v)) as f32);
        assert_eq!(batch.next_obs[3 * k], v + 1.0);
        assert_eq!(batch.terminated[k], if v == 7.0 { 1.0 } else { 0.0 });
    }
}
