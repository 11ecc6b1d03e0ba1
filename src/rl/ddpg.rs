//! DDPG (Lillicrap et al. 2016; Algorithm 2 of Xi & Chen): actor μ(s), critic Q(s, a),
//! target copies of both updated by Polyak averaging, a replay buffer, Gaussian
//! exploration noise and uniform random actions until learning starts.
//!
//! One update ([`Ddpg::update`]) on a minibatch of N transitions, one method per part:
//! 1. `bootstrap`: y = r + γ (1 − terminated) Q'(s', μ'(s')) (a time-limit cut
//!    bootstraps; an n-step transition discounts by γ^n);
//! 2. `critic_step`: one Adam step on (1/N) Σ (Q(s, a) − y)²;
//! 3. `actor_step`, on its turns (`is_actor_turn`: from the `actor_delay_updates`-th
//!    update on; before that the actor is not evaluated): one Adam step on
//!    −(1/N) Σ Q(s, μ(s)), the gradient reaching μ through ∂Q/∂a of the just-updated
//!    critic, plus the pull to the starting actor (`ddpg.prior_l2`, `add_prior_pull`);
//! 4. `update_targets`: θ' ← τ θ + (1 − τ) θ' for both targets.
//!
//! TD3's parts (Fujimoto et al. 2018), each off by default and then the update is the one
//! above, bit for bit: clipped double Q (`ddpg.twin_critics`: a second critic, both
//! regressed to y, y bootstrapped from the smaller target value, the actor following the
//! first), target policy smoothing (`ddpg.target_noise_std`: `smooth_target_actions`) and
//! the delayed policy update (`ddpg.actor_update_every`: the actor and all targets every
//! k-th update, `is_actor_turn`, `is_target_turn`).
//!
//! The agent's whole state (four networks, two Adam states, replay buffer, its random
//! generator and counters) is written to one safetensors checkpoint and restored bit for
//! bit: see [`Ddpg::write_into`].

use rand::RngExt;
use rand_distr::StandardNormal;

use super::ddpg_config::DdpgConfig;
use super::replay::{Batch, ReplayBuffer};
use crate::nn::io::{TensorReader, TensorWriter};
use crate::nn::{Actor, Adam, AdamConfig, Critic, NnError, Normalizer};
use crate::seeding::Rng;

#[derive(Debug, thiserror::Error)]
pub enum RlError {
    #[error(transparent)]
    Nn(#[from] NnError),
    #[error(transparent)]
    Env(#[from] crate::env::EnvError),
    #[error("invalid DDPG setup: {0}")]
    Setup(String),
    #[error("{what} is not finite (entry {index})")]
    NonFinite { what: &'static str, index: usize },
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// Losses of one update (means over the minibatch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// (1/N) Σ (Q − y)².
    pub critic_loss: f64,
    /// −(1/N) Σ Q(s, μ(s)) (plus the prior pull); `None` during the critic-only
    /// warm-up (`actor_delay_updates`), when the actor is not evaluated.
    pub actor_loss: Option<f64>,
    /// Mean Q(s, a) over the minibatch.
    pub mean_q: f64,
}

/// The checkpoint's `format` metadata.
pub const CHECKPOINT_FORMAT: &str = "naohrl-ddpg-v1";

/// A DDPG agent with everything it needs to continue training.
#[derive(Debug, Clone)]
pub struct Ddpg {
    config: DdpgConfig,
    obs_dim: usize,
    action_dim: usize,
    action_bound: f64,
    actor: Actor<f32>,
    actor_target: Actor<f32>,
    critic: Critic<f32>,
    critic_target: Critic<f32>,
    actor_opt: Adam<f32>,
    critic_opt: Adam<f32>,
    /// The second critic, its target and optimiser (`ddpg.twin_critics`).
    twin: Option<Box<TwinCritic>>,
    /// The actor the agent started from, μ₀ of `ddpg.prior_l2` (kept only when it is on).
    prior: Option<Box<Actor<f32>>>,
    /// Steps waiting to complete an n-step transition.
    pending: PendingSteps,
    replay: ReplayBuffer,
    rng: Rng,
    /// Environment steps observed.
    env_steps: u64,
    /// Gradient updates done.
    updates: u64,
    scratch: Scratch,
}

/// TD3's second critic.
#[derive(Debug, Clone)]
struct TwinCritic {
    critic: Critic<f32>,
    target: Critic<f32>,
    opt: Adam<f32>,
}

/// Buffers every update reuses (not part of the agent's state).
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// The minibatch.
    batch: Batch,
    /// y, the critics' regression targets.
    target: Vec<f32>,
    /// ∂L/∂(network output) for the backward pass under way.
    grad: Vec<f32>,
    /// Actions over the minibatch: the target actor's at s', then μ(s) in the actor step.
    actions: Vec<f32>,
    /// ∂L/∂a of the actor step.
    action_grad: Vec<f32>,
}

/// One Adam step of `critic` on (1/N) Σ (Q(s, a) − y)²; returns that loss and the mean
/// Q(s, a) (`grad`: scratch).
fn regress(
    critic: &mut Critic<f32>,
    opt: &mut Adam<f32>,
    batch: &Batch,
    target: &[f32],
    grad: &mut Vec<f32>,
) -> Result<(f64, f64), RlError> {
    let n = batch.len;
    let inv_n = 1.0 / n as f32;
    let q = critic.forward(&batch.obs, &batch.action, n)?;
    let (mut loss, mut sum_q) = (0.0f64, 0.0f64);
    grad.clear();
    for k in 0..n {
        let e = q[k] - target[k];
        loss += (e * e) as f64;
        sum_q += q[k] as f64;
        grad.push(2.0 * e * inv_n);
    }
    critic.backward(grad)?;
    let (p, g) = critic.net.params_and_grads_mut();
    opt.step(p, g)?;
    Ok((loss / n as f64, sum_q / n as f64))
}

/// y_k = r_k + γ^h_k (1 − terminated_k) min(q1_k, q2_k) (q2 absent: q1; h_k the
/// transition's horizon, 1 when `horizon` is absent): the bootstrapped targets of one
/// minibatch.
pub fn bootstrap_targets(
    reward: &[f32],
    terminated: &[f32],
    horizon: Option<&[f32]>,
    next_q1: &[f32],
    next_q2: Option<&[f32]>,
    gamma: f32,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.extend((0..reward.len()).map(|k| {
        let q = next_q2.map_or(next_q1[k], |q2| next_q1[k].min(q2[k]));
        // powi(1) is γ itself, so one-step targets are the bits they always were.
        let discount = horizon.map_or(gamma, |h| gamma.powi(h[k] as i32));
        reward[k] + discount * (1.0 - terminated[k]) * q
    }));
}

/// (observation, action, reward) of one step.
type StepRecord = (Vec<f64>, Vec<f64>, f64);

/// The steps of an n-step transition not yet stored (`ddpg.n_step` > 1).
#[derive(Debug, Clone, Default, PartialEq)]
struct PendingSteps {
    /// Each step, oldest first.
    steps: std::collections::VecDeque<StepRecord>,
    /// The observation after the newest step.
    next_obs: Vec<f64>,
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), RlError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(RlError::NonFinite { what, index }),
        None => Ok(()),
    }
}

fn check_len(what: &'static str, values: &[f64], expected: usize) -> Result<(), RlError> {
    if values.len() != expected {
        return Err(RlError::Dimension {
            what,
            expected,
            got: values.len(),
        });
    }
    Ok(())
}

impl Ddpg {
    /// A fresh agent with random networks; `norm` normalises observations for both
    /// networks; `rng` drives initialisation, exploration and minibatch sampling.
    pub fn new(
        config: DdpgConfig,
        norm: Normalizer<f32>,
        action_dim: usize,
        action_bound: f64,
        mut rng: Rng,
    ) -> Result<Self, RlError> {
        config
            .validate()
            .map_err(|e| RlError::Setup(e.to_string()))?;
        let actor = Actor::new(
            norm,
            &config.actor_hidden,
            action_dim,
            action_bound,
            &mut rng,
        )?;
        Self::with_actor(config, actor, rng)
    }

    /// An agent whose actor (and target actor) start from `actor` (e.g. the pretrained
    /// one); its normalisation is shared with the critic. The actor's hidden widths must
    /// match `config.actor_hidden`. With a pretrained actor, set `random_steps = 0` so that
    /// it acts (plus noise) from the first step; `learning_starts` still delays updates
    /// until the critic has data.
    pub fn with_actor(
        config: DdpgConfig,
        actor: Actor<f32>,
        mut rng: Rng,
    ) -> Result<Self, RlError> {
        config
            .validate()
            .map_err(|e| RlError::Setup(e.to_string()))?;
        let sizes = &actor.net.spec().sizes;
        if sizes[1..sizes.len() - 1] != config.actor_hidden[..] {
            return Err(RlError::Setup(format!(
                "actor hidden layers {:?} differ from ddpg.actor_hidden {:?}",
                &sizes[1..sizes.len() - 1],
                config.actor_hidden
            )));
        }
        let (obs_dim, action_dim, bound) =
            (actor.obs_dim(), actor.action_dim(), actor.action_bound());
        let critic = Critic::new(
            actor.norm.clone(),
            &config.critic_hidden,
            action_dim,
            bound,
            &mut rng,
        )?;
        let adam = AdamConfig::with_lr;
        let actor_opt = Adam::new(adam(config.actor_lr), actor.net.num_params())?;
        let critic_opt = Adam::new(adam(config.critic_lr), critic.net.num_params())?;
        let twin = if config.twin_critics {
            let critic = Critic::new(
                actor.norm.clone(),
                &config.critic_hidden,
                action_dim,
                bound,
                &mut rng,
            )?;
            let opt = Adam::new(adam(config.critic_lr), critic.net.num_params())?;
            Some(Box::new(TwinCritic {
                target: critic.clone(),
                critic,
                opt,
            }))
        } else {
            None
        };
        let replay = ReplayBuffer::new(config.replay_capacity, obs_dim, action_dim);
        let prior = (config.prior_l2 > 0.0).then(|| Box::new(actor.clone()));
        Ok(Ddpg {
            prior,
            pending: PendingSteps::default(),
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            actor,
            critic,
            actor_opt,
            critic_opt,
            twin,
            replay,
            rng,
            obs_dim,
            action_dim,
            action_bound: bound,
            config,
            env_steps: 0,
            updates: 0,
            scratch: Scratch::default(),
        })
    }

    pub fn config(&self) -> &DdpgConfig {
        &self.config
    }

    pub fn actor(&self) -> &Actor<f32> {
        &self.actor
    }

    pub fn critic(&self) -> &Critic<f32> {
        &self.critic
    }

    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// The exploratory action for training: uniform in ±bound for the first
    /// `random_steps` steps, then clip(μ(s) + σ·bound·N(0, I), ±bound).
    pub fn act(&mut self, obs: &[f64]) -> Result<Vec<f64>, RlError> {
        check_len("observation", obs, self.obs_dim)?;
        check_finite("observation", obs)?;
        let b = self.action_bound;
        if (self.env_steps as usize) < self.config.random_steps {
            return Ok((0..self.action_dim)
                .map(|_| self.rng.random_range(-b..b))
                .collect());
        }
        let sigma = self.config.noise_std * b;
        let mut action = self.actor.act(obs)?;
        for a in &mut action {
            let z: f64 = self.rng.sample(StandardNormal);
            *a = (*a + sigma * z).clamp(-b, b);
        }
        Ok(action)
    }

    /// The deterministic action μ(s) (evaluation).
    pub fn act_greedy(&mut self, obs: &[f64]) -> Result<Vec<f64>, RlError> {
        check_len("observation", obs, self.obs_dim)?;
        Ok(self.actor.act(obs)?)
    }

    /// An episode ended without a terminal state (a time limit): the steps still waiting
    /// for their n-step transition are stored with the steps they have (a no-op for
    /// one-step DDPG). Call it before the next episode's first `observe`.
    pub fn end_episode(&mut self) {
        self.store_pending(false);
    }

    /// Steps waiting for their n-step transition.
    pub fn pending_steps(&self) -> usize {
        self.pending.steps.len()
    }

    fn store_pending(&mut self, terminated: bool) {
        while !self.pending.steps.is_empty() {
            self.store_oldest_pending(terminated);
        }
    }

    /// The oldest pending step's transition over every pending step, to the newest next
    /// observation.
    fn store_oldest_pending(&mut self, terminated: bool) {
        let gamma = self.config.gamma;
        let horizon = self.pending.steps.len();
        let mut ret = 0.0;
        for (k, (_, _, r)) in self.pending.steps.iter().enumerate() {
            ret += gamma.powi(k as i32) * r;
        }
        let (obs, action, _) = self.pending.steps.pop_front().expect("not empty");
        self.replay.push_spanning(
            &obs,
            &action,
            ret,
            &self.pending.next_obs,
            terminated,
            horizon,
        );
    }

    fn check_transition(
        &self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
    ) -> Result<(), RlError> {
        check_len("observation", obs, self.obs_dim)?;
        check_len("next observation", next_obs, self.obs_dim)?;
        check_len("action", action, self.action_dim)?;
        check_finite("observation", obs)?;
        check_finite("next observation", next_obs)?;
        check_finite("action", action)?;
        check_finite("reward", &[reward])
    }

    /// Stores a transition collected elsewhere (e.g. an off-line dataset) in the replay
    /// buffer, without counting it as an environment step or updating: learning then
    /// starts from what is known.
    pub fn store(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) -> Result<(), RlError> {
        self.check_transition(obs, action, reward, next_obs)?;
        self.replay.push(obs, action, reward, next_obs, terminated);
        Ok(())
    }

    /// Stores one step of an episode collected elsewhere as [`Self::observe`] stores it
    /// (into `ddpg.n_step` transitions), without counting it as an environment step or
    /// updating. Call [`Self::end_episode`] where the collected episode ends without a
    /// terminal state.
    pub fn store_step(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) -> Result<(), RlError> {
        if self.config.n_step == 1 {
            return self.store(obs, action, reward, next_obs, terminated);
        }
        self.check_transition(obs, action, reward, next_obs)?;
        self.pending
            .steps
            .push_back((obs.to_vec(), action.to_vec(), reward));
        self.pending.next_obs.clear();
        self.pending.next_obs.extend_from_slice(next_obs);
        if terminated {
            self.store_pending(true);
        } else if self.pending.steps.len() == self.config.n_step {
            self.store_oldest_pending(false);
        }
        Ok(())
    }

    /// Stores a transition and runs `updates_per_step` updates once `learning_starts`
    /// transitions are stored. Returns the last update's losses, if any ran.
    pub fn observe(
        &mut self,
        obs: &[f64],
        action: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminated: bool,
    ) -> Result<Option<UpdateStats>, RlError> {
        self.store_step(obs, action, reward, next_obs, terminated)?;
        self.env_steps += 1;
        if self.replay.len() < self.config.learning_starts {
            return Ok(None);
        }
        let mut stats = None;
        for _ in 0..self.config.updates_per_step {
            stats = Some(self.update()?);
        }
        Ok(stats)
    }

    /// One update on a fresh minibatch (see the module doc): the critic step towards the
    /// bootstrapped targets, the actor step on its turns, then the target networks.
    pub fn update(&mut self) -> Result<UpdateStats, RlError> {
        if self.replay.is_empty() {
            return Err(RlError::Setup("update with an empty replay buffer".into()));
        }
        // The batch leaves the scratch while the steps read it beside the other buffers.
        let mut batch = std::mem::take(&mut self.scratch.batch);
        self.replay
            .sample(self.config.batch_size, &mut self.rng, &mut batch);
        let stats = self.update_on(&batch);
        self.scratch.batch = batch;
        stats
    }

    fn update_on(&mut self, batch: &Batch) -> Result<UpdateStats, RlError> {
        self.bootstrap(batch)?;
        let (critic_loss, mean_q) = self.critic_step(batch)?;
        let actor_loss = if self.is_actor_turn() {
            Some(self.actor_step(batch)?)
        } else {
            None
        };
        if self.is_target_turn() {
            self.update_targets()?;
        }
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
            mean_q,
        })
    }

    /// The regression targets y = r + γ^h (1 − terminated) Q'(s', a') into
    /// `scratch.target`, a' = μ'(s') (TD3: smoothed), Q' the target critic (TD3: the
    /// smaller of the two).
    fn bootstrap(&mut self, batch: &Batch) -> Result<(), RlError> {
        let n = batch.len;
        let s = &mut self.scratch;
        let next_action = self.actor_target.forward(&batch.next_obs, n)?;
        s.actions.clear();
        s.actions.extend_from_slice(next_action);
        if self.config.target_noise_std > 0.0 {
            self.smooth_target_actions();
        }
        let s = &mut self.scratch;
        let next_q = self
            .critic_target
            .forward(&batch.next_obs, &s.actions, n)?
            .to_vec();
        let next_q2 = match &mut self.twin {
            Some(t) => Some(t.target.forward(&batch.next_obs, &s.actions, n)?.to_vec()),
            None => None,
        };
        bootstrap_targets(
            &batch.reward,
            &batch.terminated,
            (self.config.n_step > 1).then_some(&batch.horizon[..]),
            &next_q,
            next_q2.as_deref(),
            self.config.gamma as f32,
            &mut s.target,
        );
        Ok(())
    }

    /// TD3's target policy smoothing: a' ← clip(a' + clip(σ·b·ε, ±c·b), ±b) on the target
    /// actions in `scratch.actions`, ε ~ N(0, 1) per component.
    fn smooth_target_actions(&mut self) {
        let b = self.action_bound;
        let (sigma, clip) = (
            self.config.target_noise_std * b,
            self.config.target_noise_clip * b,
        );
        for a in self.scratch.actions.iter_mut() {
            let e: f64 = self.rng.sample(StandardNormal);
            *a = (f64::from(*a) + (sigma * e).clamp(-clip, clip)).clamp(-b, b) as f32;
        }
    }

    /// One Adam step of the critic on (1/N) Σ (Q(s, a) − y)² (TD3: of the twin critic
    /// too, on the same y). Returns that loss and the mean Q(s, a), the first critic's.
    fn critic_step(&mut self, batch: &Batch) -> Result<(f64, f64), RlError> {
        let s = &mut self.scratch;
        let stats = regress(
            &mut self.critic,
            &mut self.critic_opt,
            batch,
            &s.target,
            &mut s.grad,
        )?;
        if let Some(t) = &mut self.twin {
            regress(&mut t.critic, &mut t.opt, batch, &s.target, &mut s.grad)?;
        }
        Ok(stats)
    }

    /// Whether the actor steps in this update: not during the critic's head start
    /// (`actor_delay_updates`), then every `actor_update_every`-th update (TD3's delayed
    /// policy update; every update when it is 1).
    fn is_actor_turn(&self) -> bool {
        let (delay, every) = (
            self.config.actor_delay_updates,
            self.config.actor_update_every as u64,
        );
        self.updates >= delay && (self.updates - delay) % every == 0
    }

    /// Whether the targets follow in this update: with TD3's delayed policy, on every
    /// `actor_update_every`-th update only.
    fn is_target_turn(&self) -> bool {
        let every = self.config.actor_update_every as u64;
        every == 1 || self.updates % every == 0
    }

    /// One Adam step of the actor on −(1/N) Σ Q(s, μ(s)) plus the prior pull, the
    /// gradient reaching μ through ∂Q/∂a of the just-updated critic (TD3: the first).
    /// Returns that loss.
    fn actor_step(&mut self, batch: &Batch) -> Result<f64, RlError> {
        let n = batch.len;
        let inv_n = 1.0 / n as f32;
        let s = &mut self.scratch;
        let action = self.actor.forward(&batch.obs, n)?;
        s.actions.clear();
        s.actions.extend_from_slice(action);
        let q_pi = self.critic.forward(&batch.obs, &s.actions, n)?;
        let mut loss = -q_pi.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        s.grad.clear();
        s.grad.resize(n, -inv_n);
        self.critic.backward(&s.grad)?;
        s.action_grad.clear();
        s.action_grad.extend_from_slice(self.critic.action_grad());
        self.add_prior_pull(batch, &mut loss)?;
        self.actor.backward(&self.scratch.action_grad)?;
        let (p, g) = self.actor.net.params_and_grads_mut();
        self.actor_opt.step(p, g)?;
        Ok(loss)
    }

    /// `ddpg.prior_l2`'s pull to the starting actor μ₀ on a = μ(s) (`scratch.actions`), b
    /// the bound: λ₀ · mean ((a − μ₀(s))/b)² added to `loss`, its gradient to
    /// `scratch.action_grad`.
    fn add_prior_pull(&mut self, batch: &Batch, loss: &mut f64) -> Result<(), RlError> {
        let Some(prior) = &mut self.prior else {
            return Ok(());
        };
        let n = batch.len;
        let b = self.action_bound as f32;
        let lambda = self.config.prior_l2 as f32;
        // ∂/∂a of λ₀ · mean (x/b)² is 2λ₀x / (N·d·b²).
        let scale = 2.0 * lambda * (1.0 / n as f32) / (self.action_dim as f32 * b * b);
        let s = &mut self.scratch;
        let start = prior.forward(&batch.obs, n)?;
        let mut distance = 0.0f64;
        for ((g, &a), &a0) in s.action_grad.iter_mut().zip(&s.actions).zip(start) {
            *g += scale * (a - a0);
            distance += ((a - a0) / b).powi(2) as f64;
        }
        *loss += self.config.prior_l2 * distance / (n * self.action_dim) as f64;
        Ok(())
    }

    /// θ' ← τ θ + (1 − τ) θ' for every target network.
    fn update_targets(&mut self) -> Result<(), RlError> {
        let tau = self.config.tau as f32;
        self.actor_target.soft_update_from(&self.actor, tau)?;
        self.critic_target.soft_update_from(&self.critic, tau)?;
        if let Some(t) = &mut self.twin {
            t.target.soft_update_from(&t.critic, tau)?;
        }
        Ok(())
    }

    /// Writes the whole state. Tensors: `actor.*`, `actor_target.*`, `critic.*`,
    /// `critic_target.*` (each network as in [`crate::nn::Mlp::write_into`] plus
    /// `obs_mean`, `obs_std`), `actor_opt.m/v`, `critic_opt.m/v`, `replay.*`. Metadata:
    /// `format`, `ddpg.config` (JSON), `env_steps`, `updates`, `rng.seed` (hex),
    /// `rng.stream`, `rng.word_pos`, and the optimiser and replay counters. The caller may
    /// add its own entries (episode counters, ...) to the same writer.
    pub fn write_into(&self, w: &mut TensorWriter) {
        w.put_meta("format", CHECKPOINT_FORMAT);
        w.put_meta(
            "ddpg.config",
            serde_json::to_string(&self.config).expect("config serialises"),
        );
        self.actor.write_into(w, "actor.");
        self.actor_target.write_into(w, "actor_target.");
        self.critic.write_into(w, "critic.");
        self.critic_target.write_into(w, "critic_target.");
        self.actor_opt.write_into(w, "actor_opt.");
        self.critic_opt.write_into(w, "critic_opt.");
        if let Some(t) = &self.twin {
            t.critic.write_into(w, "critic2.");
            t.target.write_into(w, "critic2_target.");
            t.opt.write_into(w, "critic2_opt.");
        }
        if let Some(prior) = &self.prior {
            prior.write_into(w, "actor_prior.");
        }
        self.replay.write_into(w);
        if !self.pending.steps.is_empty() {
            let p = &self.pending;
            let k = p.steps.len();
            let (mut obs, mut action, mut reward) = (Vec::new(), Vec::new(), Vec::new());
            for (o, a, r) in &p.steps {
                obs.extend_from_slice(o);
                action.extend_from_slice(a);
                reward.push(*r);
            }
            w.put("pending.obs", &[k, self.obs_dim], &obs);
            w.put("pending.action", &[k, self.action_dim], &action);
            w.put("pending.reward", &[k], &reward);
            w.put("pending.next_obs", &[self.obs_dim], &p.next_obs);
        }
        w.put_meta("env_steps", self.env_steps.to_string());
        w.put_meta("updates", self.updates.to_string());
        w.put_meta("rng.seed", crate::stamp::hex(&self.rng.get_seed()));
        w.put_meta("rng.stream", self.rng.get_stream().to_string());
        w.put_meta("rng.word_pos", self.rng.get_word_pos().to_string());
    }

    /// Restores an agent written by [`Ddpg::write_into`], bit for bit.
    pub fn read_from(r: &TensorReader) -> Result<Self, RlError> {
        if r.meta_opt("format") != Some(CHECKPOINT_FORMAT) {
            return Err(NnError::format(r.source(), "not a DDPG checkpoint").into());
        }
        let config: DdpgConfig = r.meta_json("ddpg.config")?;
        config
            .validate()
            .map_err(|e| RlError::Setup(format!("{}: {e}", r.source())))?;
        let actor = Actor::read_from(r, "actor.")?;
        let actor_target = Actor::read_from(r, "actor_target.")?;
        let (obs_dim, action_dim) = (actor.obs_dim(), actor.action_dim());
        let critic = Critic::read_from(r, "critic.", obs_dim)?;
        let critic_target = Critic::read_from(r, "critic_target.", obs_dim)?;
        let shapes_ok = actor_target.net.spec() == actor.net.spec()
            && critic_target.net.spec() == critic.net.spec()
            && critic.action_dim() == action_dim;
        if !shapes_ok {
            return Err(NnError::format(r.source(), "networks and targets differ in shape").into());
        }
        let actor_opt = Adam::read_from(r, "actor_opt.", actor.net.num_params())?;
        let critic_opt = Adam::read_from(r, "critic_opt.", critic.net.num_params())?;
        let twin = if config.twin_critics {
            let c2 = Critic::read_from(r, "critic2.", obs_dim)?;
            let t2 = Critic::read_from(r, "critic2_target.", obs_dim)?;
            if c2.net.spec() != critic.net.spec() || t2.net.spec() != critic.net.spec() {
                return Err(NnError::format(r.source(), "the twin critics differ in shape").into());
            }
            let opt = Adam::read_from(r, "critic2_opt.", c2.net.num_params())?;
            Some(Box::new(TwinCritic {
                critic: c2,
                target: t2,
                opt,
            }))
        } else {
            None
        };
        let prior = if config.prior_l2 > 0.0 {
            let prior = Actor::read_from(r, "actor_prior.")?;
            if prior.net.spec() != actor.net.spec() {
                return Err(NnError::format(r.source(), "the prior actor differs in shape").into());
            }
            Some(Box::new(prior))
        } else {
            None
        };
        let replay = ReplayBuffer::read_from(r, obs_dim, action_dim)?;
        let mut pending = PendingSteps::default();
        if r.has("pending.reward") {
            let k = match r.shape("pending.reward")?[..] {
                [k] if k < config.n_step => k,
                _ => return Err(NnError::format(r.source(), "pending steps are malformed").into()),
            };
            let reward = r.get::<f64>("pending.reward", &[k])?;
            let obs = r.get::<f64>("pending.obs", &[k, obs_dim])?;
            let action = r.get::<f64>("pending.action", &[k, action_dim])?;
            for i in 0..k {
                pending.steps.push_back((
                    obs[i * obs_dim..(i + 1) * obs_dim].to_vec(),
                    action[i * action_dim..(i + 1) * action_dim].to_vec(),
                    reward[i],
                ));
            }
            pending.next_obs = r.get::<f64>("pending.next_obs", &[obs_dim])?;
        }
        let bad = |what: &str| NnError::format(r.source(), format!("metadata {what} is malformed"));
        let seed: [u8; 32] =
            crate::stamp::parse_hex(r.meta("rng.seed")?).ok_or_else(|| bad("rng.seed"))?;
        let mut rng = <Rng as rand::SeedableRng>::from_seed(seed);
        rng.set_stream(r.meta_parse("rng.stream")?);
        rng.set_word_pos(r.meta_parse("rng.word_pos")?);
        let action_bound = actor.action_bound();
        Ok(Ddpg {
            config,
            obs_dim,
            action_dim,
            action_bound,
            actor,
            actor_target,
            critic,
            critic_target,
            actor_opt,
            critic_opt,
            twin,
            prior,
            pending,
            replay,
            rng,
            env_steps: r.meta_parse("env_steps")?,
            updates: r.meta_parse("updates")?,
            scratch: Scratch::default(),
        })
    }

    /// The checkpoint as bytes (write it with `artifact::write_bytes_atomic`).
    pub fn to_checkpoint_bytes(&self) -> Result<Vec<u8>, RlError> {
        let mut w = TensorWriter::new();
        self.write_into(&mut w);
        Ok(w.to_bytes()?)
    }

    pub fn from_checkpoint_bytes(bytes: &[u8], source: &str) -> Result<Self, RlError> {
        let r = TensorReader::parse(bytes, source)?;
        Self::read_from(&r)
    }

    /// True if every network, optimiser, buffer, counter and the random generator are
    /// identical (bitwise for floats).
    pub fn same_state_as(&self, other: &Ddpg) -> bool {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        bits(self.actor.net.params()) == bits(other.actor.net.params())
            && bits(self.actor_target.net.params()) == bits(other.actor_target.net.params())
            && bits(self.critic.net.params()) == bits(other.critic.net.params())
            && bits(self.critic_target.net.params()) == bits(other.critic_target.net.params())
            && self.actor_opt == other.actor_opt
            && self.critic_opt == other.critic_opt
            && match (&self.twin, &other.twin) {
                (Some(a), Some(b)) => {
                    bits(a.critic.net.params()) == bits(b.critic.net.params())
                        && bits(a.target.net.params()) == bits(b.target.net.params())
                        && a.opt == b.opt
                }
                (None, None) => true,
                _ => false,
            }
            && match (&self.prior, &other.prior) {
                (Some(a), Some(b)) => {
                    bits(a.net.params()) == bits(b.net.params()) && a.norm == b.norm
                }
                (None, None) => true,
                _ => false,
            }
            && self.pending == other.pending
            && self.replay == other.replay
            && self.rng == other.rng
            && self.env_steps == other.env_steps
            && self.updates == other.updates
            && self.config == other.config
    }
}
