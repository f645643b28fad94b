//! The MADDPG update for the DME-DRL actor (or the raw-MADDPG baseline actor) with one
//! centralized critic shared by all robots.
//!
//! One update trains every robot at once: a minibatch of `B` joint transitions gives
//! `B * N` critic rows (row `b * N + i` is robot `i`'s `Q_i`, inputs ordered self-first).
//!
//! - Critic: `y = r_i + gamma * (1 - terminal) * Q'(o', a')`, with `a'_k` a one-hot
//!   Gumbel-softmax sample of the **target** actor on `o'_k` under the next mask (detached);
//!   loss `MSE(Q(o, a_buffer), y)` over all rows; clip; Adam step.
//! - Actor, with the other robots' actions from the buffer and the critic's observation
//!   features detached (see [`ActorGradient`]):
//!   - `expected-q` (default): loss `-mean sum_k pi(k | o_i) Q(o, a_i = e_k, a_-i)`, the
//!     exact gradient of the expected Q under the masked softmax policy;
//!   - `gumbel-st`: `a_i` = straight-through Gumbel-softmax of the online actor on `o_i`
//!     (forward one-hot, gradient of the soft sample), loss `-mean Q(o, a)`;
//!
//!   plus `actor_reg * mean(logits^2 over unmasked sectors)` (of the learned part of the
//!   logits when the actor has a nearest-frontier prior); clip; Adam step of the
//!   actor's variables only.
//! - Soft update of both targets with `tau` after every update.
//!
//! Every random number (initialisation, Gumbel noise, minibatch sampling) comes from ChaCha
//! RNGs derived from the run seed, so two runs with the same seed are bit-identical.
//! Structure adapted from openai/maddpg `maddpg/trainer/maddpg.py` (q_train / p_train /
//! make_update_exp) and candle's `ddpg.rs` example (separate target VarMaps).

use crate::adam::{Adam, AdamParams, clip_grad_norm};
use crate::config::{ActorGradient, TrainConfig};
use crate::critic::{Critic, latest_frames, self_first};
use crate::replay::{Batch, ReplayBuffer, ReplayError};
use candle_core::{D, DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use robot_agent::actor::{Actor, ActorInput, NetConfig, flat_params, reseed, sorted_vars};
use shared::frontier::N_SECTORS;
use shared::rng::{Stream, derive_seed, rng_for};
use std::time::Instant;

/// `rng_for(seed, Stream::Trainer, _)` index of the Gumbel-noise RNG.
pub const NOISE_RNG_INDEX: u64 = 0;
/// `rng_for(seed, Stream::Trainer, _)` index of the minibatch-sampling RNG.
pub const SAMPLE_RNG_INDEX: u64 = 1;
/// `derive_seed(seed, Stream::NetInit, _)` index of the actor's initialisation.
const ACTOR_INIT_INDEX: u64 = 1000;
/// `derive_seed(seed, Stream::NetInit, _)` index of the critic's initialisation.
const CRITIC_INIT_INDEX: u64 = 1001;
/// Lower bound of the uniform draws behind the Gumbel noise (keeps `-ln(-ln u)` finite).
const GUMBEL_U_MIN: f64 = 1e-10;

/// Wall-clock milliseconds spent in the phases of one update.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Target actor and target critic (the TD target).
    pub target_ms: f64,
    /// Critic forward, backward, clip and step.
    pub critic_ms: f64,
    /// Actor forward, backward (through the critic), clip and step.
    pub actor_ms: f64,
    /// Both soft updates.
    pub soft_update_ms: f64,
}

/// What one update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct UpdateStats {
    /// Critic MSE loss.
    pub critic_loss: f64,
    /// Actor loss: the policy term (`-mean Q`, or `-mean E_pi[Q]` with
    /// [`ActorGradient::ExpectedQ`]) plus `actor_reg` times the logit regulariser.
    pub actor_loss: f64,
    /// Mean `Q(o, a_buffer)` over the batch rows, before the critic step.
    pub q_mean: f64,
    /// Critic gradient L2 norm before clipping.
    pub critic_grad_norm: f64,
    /// Actor gradient L2 norm before clipping.
    pub actor_grad_norm: f64,
    /// Time per phase.
    pub phases: PhaseTimes,
}

/// `y = reward + gamma * (1 - terminal) * q_next`, detached (a regression target). All
/// inputs have the same shape (here `(B * N, 1)`); `terminal` is 0/1.
///
/// Easy to overlook: the `(1 - terminal)` mask; the reference bootstraps through reaching
/// coverage and stops only at the round limit, which is backwards.
pub fn td_target(
    reward: &Tensor,
    terminal: &Tensor,
    q_next: &Tensor,
    gamma: f64,
) -> Result<Tensor> {
    let live = (terminal.ones_like()? - terminal)?;
    Ok((reward + ((live * q_next)? * gamma)?)?.detach())
}

/// The semi-MDP target of macro-actions: `y = reward + gamma^(duration / ticks_per_step) *
/// (1 - terminal) * q_next`, detached; `duration` in ticks, same shape as the others.
pub fn td_target_smdp(
    reward: &Tensor,
    terminal: &Tensor,
    q_next: &Tensor,
    duration: &Tensor,
    gamma: f64,
    ticks_per_step: f64,
) -> Result<Tensor> {
    let discount = ((duration / ticks_per_step)? * gamma.ln())?.exp()?;
    let live = (terminal.ones_like()? - terminal)?;
    Ok((reward + ((live * q_next)? * discount)?)?.detach())
}

/// `target <- tau * online + (1 - tau) * target` for every variable (matched by name);
/// `tau = 1` copies. Both maps must be built by the same code; passing the same map twice
/// is refused (it would deadlock on the map's lock).
pub fn soft_update(target: &VarMap, online: &VarMap, tau: f64) -> Result<()> {
    if std::ptr::eq(target.data(), online.data()) {
        candle_core::bail!("soft update of a var map into itself");
    }
    let poisoned = |_| candle_core::Error::Msg("var map lock poisoned".into());
    let src = online.data().lock().map_err(poisoned)?;
    let dst = target.data().lock().map_err(poisoned)?;
    if src.len() != dst.len() {
        candle_core::bail!(
            "soft update between maps of {} and {} variables",
            src.len(),
            dst.len()
        );
    }
    for (name, t) in dst.iter() {
        let s = src
            .get(name)
            .ok_or_else(|| candle_core::Error::Msg(format!("online map lacks {name}")))?;
        if tau >= 1.0 {
            t.set(s.as_tensor())?;
        } else {
            t.set(&((s.as_tensor() * tau)? + (t.as_tensor() * (1.0 - tau))?)?)?;
        }
    }
    Ok(())
}

/// Straight-through Gumbel-softmax over the last dimension of `logits` `(R, 8)`: the value
/// is the one-hot of `argmax(logits + g)` (an exact sample of `softmax(logits)` at
/// temperature 1), the gradient that of the soft sample `softmax((logits + g) / temperature)`,
/// with `g = -ln(-ln u)`, `u` uniform from `rng`. Masked logits (`-1e9`) are never chosen
/// unless the whole row is masked.
pub fn gumbel_softmax_st<R: Rng + ?Sized>(
    logits: &Tensor,
    temperature: f64,
    rng: &mut R,
) -> Result<Tensor> {
    let noise: Vec<f32> = (0..logits.elem_count())
        .map(|_| {
            let u: f64 = rng.random_range(GUMBEL_U_MIN..1.0);
            (-(-u.ln()).ln()) as f32
        })
        .collect();
    let g = Tensor::from_vec(noise, logits.shape(), logits.device())?;
    // Not ops::softmax_last_dim: it has no backward and the gradient would vanish silently.
    let soft = candle_nn::ops::softmax(&((logits + g)? / temperature)?, D::Minus1)?;
    let n = logits.dim(D::Minus1)?;
    let idx = soft.argmax_keepdim(D::Minus1)?; // (R, 1) u32, first maximum on ties
    let hard = Tensor::arange(0u32, n as u32, logits.device())?
        .broadcast_as(soft.shape())?
        .broadcast_eq(&idx)?
        .to_dtype(soft.dtype())?;
    (hard - soft.detach())? + soft
}

/// The trainer's networks, optimisers and RNGs.
pub struct Maddpg {
    pub(crate) net: NetConfig,
    pub(crate) n_robots: usize,
    pub(crate) cfg: TrainConfig,
    pub(crate) actor_vm: VarMap,
    pub(crate) actor: Actor,
    pub(crate) target_actor_vm: VarMap,
    pub(crate) target_actor: Actor,
    pub(crate) critic_vm: VarMap,
    pub(crate) critic: Critic,
    pub(crate) target_critic_vm: VarMap,
    pub(crate) target_critic: Critic,
    /// The moving average of the actor's weights (`ema_decay > 0` only).
    pub(crate) ema_actor_vm: Option<VarMap>,
    pub(crate) actor_opt: Adam,
    pub(crate) critic_opt: Adam,
    /// Gumbel noise of the updates.
    pub(crate) rng: ChaCha8Rng,
    /// Minibatch sampling.
    pub(crate) sample_rng: ChaCha8Rng,
    pub(crate) updates: u64,
}

/// Builds an actor in a fresh var map under prefix `actor` (the names `ActorRuntime` uses).
fn build_actor(net: &NetConfig) -> Result<(VarMap, Actor)> {
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let actor = Actor::new(net, vb.pp("actor"))?;
    Ok((vm, actor))
}

/// Builds a critic in a fresh var map under prefix `critic`.
fn build_critic(net: &NetConfig, n_robots: usize, hidden: usize) -> Result<(VarMap, Critic)> {
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let critic = Critic::with_hidden(net, n_robots, hidden, vb.pp("critic"))?;
    Ok((vm, critic))
}

/// Sets to zero the weights that read the map branch (see
/// [`TrainConfig::zero_map_init`]): the columns of `actor.h1.weight` that read the GRU
/// output (the first `hidden` inputs) and, if the critic reads frames, the columns of
/// `critic.fc1.weight` that read each robot's frame embedding (the first `embed` inputs of
/// every robot's block of `F + 8`). A no-op for networks without a map branch.
pub fn zero_map_inputs(
    actor_vm: &VarMap,
    critic_vm: &VarMap,
    net: &NetConfig,
    critic_net: &NetConfig,
    n_robots: usize,
) -> Result<()> {
    let zero_columns = |vm: &VarMap, name: &str, blocks: &[(usize, usize)]| -> Result<()> {
        let vars = sorted_vars(vm)?;
        let Some((_, var)) = vars.iter().find(|(n, _)| n == name) else {
            candle_core::bail!("no variable {name} to zero");
        };
        let (rows, cols) = var.as_tensor().dims2()?;
        let mut keep = vec![1f32; cols];
        for &(start, len) in blocks {
            for k in keep.iter_mut().skip(start).take(len) {
                *k = 0.0;
            }
        }
        let keep = Tensor::from_vec(keep, (1, cols), &Device::Cpu)?.broadcast_as((rows, cols))?;
        var.set(&(var.as_tensor() * keep)?)
    };
    if net.uses_frames() {
        zero_columns(actor_vm, "actor.h1.weight", &[(0, net.hidden)])?;
    }
    if critic_net.uses_frames() {
        let block = critic_net.embed + critic_net.vector_len() + N_SECTORS;
        let blocks: Vec<(usize, usize)> = (0..n_robots)
            .map(|j| (j * block, critic_net.embed))
            .collect();
        zero_columns(critic_vm, "critic.fc1.weight", &blocks)?;
    }
    Ok(())
}

/// Number of scalar parameters in `vm`.
pub fn param_count(vm: &VarMap) -> usize {
    vm.all_vars().iter().map(|v| v.elem_count()).sum()
}

/// The actor inputs of all `B * N` rows: frames `(B*N, K, C, S, S)`, vector `(B*N, V)`,
/// mask `(B*N, 8)`.
fn actor_rows(
    frames: Option<&Tensor>,
    vector: &Tensor,
    mask: &Tensor,
    net: &NetConfig,
) -> Result<ActorInput> {
    let (b, n, v) = vector.dims3()?;
    let rows = b * n;
    let frames = match frames {
        Some(f) => {
            let (c, h, w) = net.obs.frame_dims();
            Some(f.reshape(vec![rows, net.obs.frames, c, h, w])?)
        }
        None => None,
    };
    Ok(ActorInput {
        frames,
        vector: vector.reshape((rows, v))?,
        mask: mask.reshape((rows, N_SECTORS))?,
    })
}

/// Why a MADDPG update (or the minibatch it needs) failed.
#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    /// The replay buffer could not give a minibatch.
    #[error("sampling a minibatch: {0}")]
    Sample(#[from] ReplayError),
    /// A tensor operation failed (shapes, allocation).
    #[error("tensor operation: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A gradient norm was not finite: the update is refused before it corrupts the weights.
    #[error("non-finite {network} gradient norm at update {update}")]
    NonFinite {
        /// `critic` or `actor`.
        network: &'static str,
        /// The update's index.
        update: u64,
    },
    /// The thread that builds the next minibatch panicked.
    #[error("the minibatch thread panicked")]
    MinibatchThread,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Maddpg {
    /// Online and target actor and critic (targets exact copies of the online networks),
    /// two Adams and the RNGs, all seeded from `cfg.seed`.
    pub fn new(net: NetConfig, n_robots: usize, cfg: TrainConfig) -> anyhow::Result<Self> {
        cfg.validate()?;
        if n_robots == 0 {
            anyhow::bail!("MADDPG needs at least one robot");
        }
        let (actor_vm, actor) = build_actor(&net)?;
        let (target_actor_vm, target_actor) = build_actor(&net)?;
        let critic_net = NetConfig {
            map: net.map && cfg.critic_reads_map,
            ..net
        };
        let (critic_vm, critic) = build_critic(&critic_net, n_robots, cfg.critic_hidden)?;
        let (target_critic_vm, target_critic) =
            build_critic(&critic_net, n_robots, cfg.critic_hidden)?;
        reseed(
            &actor_vm,
            derive_seed(cfg.seed, Stream::NetInit, ACTOR_INIT_INDEX),
        )?;
        reseed(
            &critic_vm,
            derive_seed(cfg.seed, Stream::NetInit, CRITIC_INIT_INDEX),
        )?;
        if cfg.zero_map_init {
            zero_map_inputs(&actor_vm, &critic_vm, &net, &critic_net, n_robots)?;
        }
        soft_update(&target_actor_vm, &actor_vm, 1.0)?;
        soft_update(&target_critic_vm, &critic_vm, 1.0)?;
        let ema_actor_vm = if cfg.ema_decay > 0.0 {
            let (vm, _) = build_actor(&net)?;
            soft_update(&vm, &actor_vm, 1.0)?;
            Some(vm)
        } else {
            None
        };
        let adam = |lr| AdamParams {
            lr,
            beta1: cfg.adam_beta1,
            beta2: cfg.adam_beta2,
            eps: cfg.adam_eps,
            weight_decay: cfg.weight_decay,
        };
        let actor_opt = Adam::new(&actor_vm, adam(cfg.lr_actor))?;
        let critic_opt = Adam::new(&critic_vm, adam(cfg.lr_critic))?;
        Ok(Self {
            rng: rng_for(cfg.seed, Stream::Trainer, NOISE_RNG_INDEX),
            sample_rng: rng_for(cfg.seed, Stream::Trainer, SAMPLE_RNG_INDEX),
            net,
            n_robots,
            cfg,
            actor_vm,
            actor,
            target_actor_vm,
            target_actor,
            critic_vm,
            critic,
            target_critic_vm,
            target_critic,
            ema_actor_vm,
            actor_opt,
            critic_opt,
            updates: 0,
        })
    }

    /// The network sizes.
    pub fn net(&self) -> &NetConfig {
        &self.net
    }

    /// The hyperparameters.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Robots in the team.
    pub fn n_robots(&self) -> usize {
        self.n_robots
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The online actor.
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// The online critic.
    pub fn critic(&self) -> &Critic {
        &self.critic
    }

    /// The online actor's variables (names `actor.*`, as in `ActorRuntime`).
    pub fn actor_var_map(&self) -> &VarMap {
        &self.actor_vm
    }

    /// The target actor's variables.
    pub fn target_actor_var_map(&self) -> &VarMap {
        &self.target_actor_vm
    }

    /// The online critic's variables (names `critic.*`).
    pub fn critic_var_map(&self) -> &VarMap {
        &self.critic_vm
    }

    /// The target critic's variables.
    pub fn target_critic_var_map(&self) -> &VarMap {
        &self.target_critic_vm
    }

    /// The online actor's parameters flattened in sorted-name order: what agents load with
    /// `robot_agent::actor::load_flat`.
    pub fn actor_weights(&self) -> Result<Vec<f32>> {
        flat_params(&self.actor_vm)
    }

    /// The moving average of the actor's weights, flattened like
    /// [`actor_weights`](Self::actor_weights) (`ema_decay > 0` only).
    pub fn ema_weights(&self) -> Result<Option<Vec<f32>>> {
        self.ema_actor_vm.as_ref().map(flat_params).transpose()
    }

    /// The actor that validation evaluates: the moving average if there is one, else the
    /// online actor.
    pub fn evaluated_actor_var_map(&self) -> &VarMap {
        self.ema_actor_vm.as_ref().unwrap_or(&self.actor_vm)
    }

    /// Draws a minibatch of `batch_size` from `replay` with the trainer's sampling RNG
    /// (part of the checkpointed state).
    pub fn sample_batch(
        &mut self,
        replay: &ReplayBuffer,
    ) -> std::result::Result<Batch, UpdateError> {
        Ok(replay.sample(self.cfg.batch_size, &mut self.sample_rng)?)
    }

    /// Runs `count` updates with minibatches drawn from `replay`, building each next
    /// minibatch (dequantising its frames) on a second thread while the current update
    /// runs. The sampling RNG is drawn in the same order as `count` calls of
    /// [`sample_batch`](Self::sample_batch) + [`update`](Self::update), so the result is
    /// bit-identical to that loop.
    pub fn run_updates(
        &mut self,
        replay: &ReplayBuffer,
        count: u64,
    ) -> std::result::Result<Vec<UpdateStats>, UpdateError> {
        let mut out = Vec::with_capacity(count as usize);
        if count == 0 {
            return Ok(out);
        }
        let batch_size = self.cfg.batch_size;
        std::thread::scope(|scope| -> std::result::Result<(), UpdateError> {
            let refs = replay.sample_refs(batch_size, &mut self.sample_rng)?;
            let mut pending = Some(scope.spawn(move || replay.batch(&refs)));
            for u in 0..count {
                // A minibatch is under way for every update (the last one spawns none).
                let Some(handle) = pending.take() else { break };
                let batch = handle.join().map_err(|_| UpdateError::MinibatchThread)??;
                if u + 1 < count {
                    let refs = replay.sample_refs(batch_size, &mut self.sample_rng)?;
                    pending = Some(scope.spawn(move || replay.batch(&refs)));
                }
                out.push(self.update(&batch)?);
            }
            Ok(())
        })?;
        Ok(out)
    }

    /// The TD targets `y` `(B * N, 1)` of `batch` from the target networks.
    fn targets(&mut self, batch: &Batch) -> Result<Tensor> {
        let (b, n, _) = batch.vector.dims3()?;
        let rows = b * n;
        let next_in = actor_rows(
            batch.next_frames.as_ref(),
            &batch.next_vector,
            &batch.next_mask,
            &self.net,
        )?;
        let next_logits = self.target_actor.forward_no_grad(&next_in)?;
        let next_act = gumbel_softmax_st(&next_logits, self.cfg.gumbel_temperature, &mut self.rng)?
            .detach()
            .reshape((b, n, N_SECTORS))?;
        let next_latest = batch.next_frames.as_ref().map(latest_frames).transpose()?;
        let q_next = self.target_critic.q_all_no_grad(
            next_latest.as_ref(),
            &batch.next_vector,
            &next_act,
        )?;
        let reward = batch.reward.reshape((rows, 1))?;
        let terminal = batch
            .terminal
            .reshape((b, 1))?
            .broadcast_as((b, n))?
            .reshape((rows, 1))?;
        if self.cfg.discount_ticks > 0.0 {
            let duration = batch
                .duration
                .reshape((b, 1))?
                .broadcast_as((b, n))?
                .reshape((rows, 1))?;
            return td_target_smdp(
                &reward,
                &terminal,
                &q_next,
                &duration,
                self.cfg.gamma,
                self.cfg.discount_ticks,
            );
        }
        td_target(&reward, &terminal, &q_next, self.cfg.gamma)
    }

    /// The critic loss of `batch` against targets `y` and the mean Q, before any step.
    fn critic_loss(&self, batch: &Batch, y: &Tensor) -> Result<(Tensor, f64)> {
        let latest = batch.frames.as_ref().map(latest_frames).transpose()?;
        let q = self
            .critic
            .q_all(latest.as_ref(), &batch.vector, &batch.action)?;
        let q_mean = f64::from(q.mean_all()?.to_scalar::<f32>()?);
        Ok((candle_nn::loss::mse(&q, y)?, q_mean))
    }

    /// The actor loss of `batch` (the Gumbel-softmax estimator draws noise from the update
    /// RNG).
    fn actor_loss(&mut self, batch: &Batch) -> Result<Tensor> {
        let (b, n, _) = batch.vector.dims3()?;
        let input = actor_rows(batch.frames.as_ref(), &batch.vector, &batch.mask, &self.net)?;
        let logits = self.actor.forward(&input)?; // (B*N, 8), masked
        // The critic's observation features carry no actor gradient: compute them detached.
        let latest = batch.frames.as_ref().map(latest_frames).transpose()?;
        let features = self_first(
            &self
                .critic
                .features_no_grad(latest.as_ref(), &batch.vector)?,
        )?; // (B, N, N, F)
        let buffer = self_first(&batch.action)?; // (B, N, N, 8), slot 0 = self
        // Self-first actions with `own` (B, N, 1, 8) in slot 0, the buffer's elsewhere.
        let with_own = |own: &Tensor| -> Result<Tensor> {
            if n > 1 {
                Tensor::cat(&[own, &buffer.narrow(2, 1, n - 1)?], 2)
            } else {
                Ok(own.clone())
            }
        };
        let pg_loss = match self.cfg.actor_gradient {
            ActorGradient::GumbelSt => {
                let own = gumbel_softmax_st(&logits, self.cfg.gumbel_temperature, &mut self.rng)?
                    .reshape((b, n, 1, N_SECTORS))?;
                let q = self.critic.q_rows(&features, &with_own(&own)?)?;
                q.mean_all()?.neg()?
            }
            ActorGradient::ExpectedQ => {
                // Q_i with a_i = e_k for every k, constants for the actor: (B*N, 8).
                let q = self.critic.q_every_own_action(&features, &buffer)?;
                let probs =
                    candle_nn::ops::softmax(&(&logits / self.cfg.gumbel_temperature)?, D::Minus1)?;
                (probs * q)?.sum(D::Minus1)?.mean_all()?.neg()?
            }
        };
        // Logit regulariser over unmasked sectors (openai/maddpg p_reg; masked logits are
        // -1e9 and zeroed here).
        // With a nearest-frontier prior, only the learned part is regularised (towards the
        // prior), not the prior itself.
        let mask = &input.mask;
        let unmasked = f64::from(mask.sum_all()?.to_scalar::<f32>()?).max(1.0);
        let learned = match self.actor.prior_logits(&input.vector)? {
            Some(prior) => (&logits - prior)?,
            None => logits.clone(),
        };
        let reg = ((learned * mask)?.sqr()?.sum_all()? / unmasked)?;
        pg_loss + (reg * self.cfg.actor_reg)?
    }

    /// One MADDPG update of every robot with `batch` (see the module docs), then the soft
    /// update of both targets.
    pub fn update(&mut self, batch: &Batch) -> std::result::Result<UpdateStats, UpdateError> {
        let mut stats = UpdateStats::default();
        let t0 = Instant::now();
        let y = self.targets(batch)?;
        stats.phases.target_ms = ms_since(t0);

        let t1 = Instant::now();
        let (critic_loss, q_mean) = self.critic_loss(batch, &y)?;
        let mut grads = critic_loss.backward()?;
        let critic_vars = self.critic_opt.var_list();
        stats.critic_grad_norm = clip_grad_norm(&critic_vars, &mut grads, self.cfg.grad_clip)?;
        if !stats.critic_grad_norm.is_finite() {
            return Err(UpdateError::NonFinite {
                network: "critic",
                update: self.updates,
            });
        }
        self.critic_opt.step(&grads)?;
        stats.critic_loss = f64::from(critic_loss.to_scalar::<f32>()?);
        stats.q_mean = q_mean;
        stats.phases.critic_ms = ms_since(t1);

        let t2 = Instant::now();
        let actor_loss = self.actor_loss(batch)?;
        let mut grads = actor_loss.backward()?;
        let actor_vars = self.actor_opt.var_list();
        stats.actor_grad_norm = clip_grad_norm(&actor_vars, &mut grads, self.cfg.grad_clip)?;
        if !stats.actor_grad_norm.is_finite() {
            return Err(UpdateError::NonFinite {
                network: "actor",
                update: self.updates,
            });
        }
        self.actor_opt.step(&grads)?;
        stats.actor_loss = f64::from(actor_loss.to_scalar::<f32>()?);
        stats.phases.actor_ms = ms_since(t2);

        let t3 = Instant::now();
        self.update_targets()?;
        stats.phases.soft_update_ms = ms_since(t3);
        self.updates += 1;
        Ok(stats)
    }

    /// Soft-updates both target networks with `tau`, and the actor's moving average.
    pub fn update_targets(&self) -> Result<()> {
        soft_update(&self.target_actor_vm, &self.actor_vm, self.cfg.tau)?;
        soft_update(&self.target_critic_vm, &self.critic_vm, self.cfg.tau)?;
        if let Some(ema) = &self.ema_actor_vm {
            soft_update(ema, &self.actor_vm, 1.0 - self.cfg.ema_decay)?;
        }
        Ok(())
    }

    /// Greedy actions `(B * N)` of the online actor for the observations of `batch`
    /// (row `b * N + i`), for evaluation and tests.
    pub fn greedy_actions(&self, batch: &Batch) -> Result<Vec<u32>> {
        let input = actor_rows(batch.frames.as_ref(), &batch.vector, &batch.mask, &self.net)?;
        self.actor
            .forward(&input)?
            .argmax(D::Minus1)?
            .to_vec1::<u32>()
    }
}

#[cfg(test)]
mod tests;
