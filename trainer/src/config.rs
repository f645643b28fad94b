//! Training hyperparameters: one serde struct, every field documented with its source, and
//! the update schedule derived from it.
//!
//! Sources: "paper" is the DME-DRL paper's Table I, "openai/maddpg" the original MADDPG code,
//! "ours" a choice of this project (see `docs/maddpg.md` for the reasons).

use serde::{Deserialize, Serialize};

/// Why a [`TrainConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A field is outside its valid range.
    #[error("train config field `{field}` = {value} is out of range ({expected})")]
    OutOfRange {
        /// The field's name.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// The valid range, in words.
        expected: &'static str,
    },
}

/// MADDPG training hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Run seed: network initialisation, replay sampling and Gumbel noise all derive from it
    /// (ours).
    pub seed: u64,
    /// Discount factor gamma (paper, Table I: 0.95).
    pub gamma: f64,
    /// Soft-update weight tau: `target <- tau * online + (1 - tau) * target` after every
    /// update (paper, Table I: 0.01).
    pub tau: f64,
    /// Adam learning rate of the actor (ours: 3e-4; the reference uses 1e-3).
    pub lr_actor: f64,
    /// Adam learning rate of the critic (reference: 1e-3).
    pub lr_critic: f64,
    /// Adam first-moment decay (PyTorch default 0.9).
    pub adam_beta1: f64,
    /// Adam second-moment decay (PyTorch default 0.999).
    pub adam_beta2: f64,
    /// Adam epsilon (PyTorch default 1e-8).
    pub adam_eps: f64,
    /// L2 weight decay added to the gradients (PyTorch `Adam` semantics; ours: 0, candle's
    /// AdamW would silently use 0.01).
    pub weight_decay: f64,
    /// Joint transitions per minibatch (ours: 32; the reference uses 100).
    pub batch_size: usize,
    /// Global L2 gradient-norm clip, per network (openai/maddpg: 0.5).
    pub grad_clip: f64,
    /// Replay capacity in joint transitions; the oldest episodes are evicted first (ours:
    /// 10 000; the reference keeps 5 000).
    pub replay_capacity: usize,
    /// Joint transitions in the replay before the first update (ours: 500).
    pub warmup_transitions: usize,
    /// Gumbel-softmax temperature, for the actor's differentiable actions and the target
    /// actor's sampled actions (reference and openai/maddpg: 1.0).
    pub gumbel_temperature: f64,
    /// Weight of the actor's logit regulariser `mean(logits^2)` over unmasked sectors
    /// (openai/maddpg: 1e-3).
    pub actor_reg: f64,
    /// Updates per joint transition (round) collected after the warm-up (ours: 0.25, one
    /// update every 4 rounds). The paper updates at every step (1.0); on this CPU an update
    /// costs about as much as several rounds of simulation, so we default lower.
    pub updates_per_round: f64,
    /// Hidden width of the critic's two hidden layers (ours: 256).
    pub critic_hidden: usize,
    /// How the actor's loss differentiates the critic (see [`ActorGradient`]; ours:
    /// `expected-q`, the brief and openai/maddpg use a Gumbel-softmax sample).
    pub actor_gradient: ActorGradient,
    /// Ticks per discount step (ours; 0: one step per round, the paper's). When positive,
    /// a transition whose joint action lasted `tau` ticks is discounted by
    /// `gamma^(tau / discount_ticks)` (semi-MDP discounting of macro-actions): a round is
    /// not a fixed unit of time, and with one discount per round long trips look free.
    pub discount_ticks: f64,
    /// Decay of an exponential moving average of the actor's weights, updated after every
    /// update (`ema <- decay * ema + (1 - decay) * actor`); when positive, validation
    /// episodes and `best/` use the average instead of the online actor (ours: 0, off).
    pub ema_decay: f64,
    /// Start the weights that read the map branch at zero: the actor head's columns for the
    /// GRU output and the critic's first-layer columns for each robot's frame embedding
    /// (ours: off). DME-DRL then starts as the `no-cnn` network (the map branch contributes
    /// nothing) and the map's contribution grows from the gradient, so the map input can
    /// only be used where it helps; without it the randomly initialised map features are
    /// noise on top of the aux vector from the first update on.
    pub zero_map_init: bool,
    /// Whether the critic reads each robot's latest frame through its own encoder
    /// (DME-DRL; ours: on). Off: the critic reads the vectors and actions only, as in
    /// `no-cnn` and raw MADDPG, while the actor still reads the frames.
    pub critic_reads_map: bool,
}

/// The actor's gradient estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ActorGradient {
    /// `-mean Q(o, a_i = ST-Gumbel-softmax(logits_i), a_-i)`: the critic is differentiated
    /// at a sampled one-hot action (straight-through; MADDPG's discrete-action recipe). The
    /// critic's slope off the one-hot actions it was trained on is unconstrained by data,
    /// and on our synthetic one-step task this estimator does not learn (docs/maddpg.md).
    GumbelSt,
    /// `-mean sum_k pi(k | o_i) Q(o, a_i = e_k, a_-i)`: the exact gradient of the expected Q
    /// under the policy, evaluating the critic only at the 8 one-hot actions (one batched
    /// critic pass of 8 x B x N rows, no backward through the critic).
    ExpectedQ,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            gamma: 0.95,
            tau: 0.01,
            lr_actor: 3e-4,
            lr_critic: 1e-3,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            weight_decay: 0.0,
            batch_size: 32,
            grad_clip: 0.5,
            replay_capacity: 10_000,
            warmup_transitions: 500,
            gumbel_temperature: 1.0,
            actor_reg: 1e-3,
            updates_per_round: 0.25,
            critic_hidden: 256,
            actor_gradient: ActorGradient::ExpectedQ,
            ema_decay: 0.0,
            discount_ticks: 0.0,
            zero_map_init: false,
            critic_reads_map: true,
        }
    }
}

/// `Ok` if `ok` holds and `value` is finite, else the out-of-range error for `field`.
fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            expected,
        })
    }
}

impl TrainConfig {
    /// Refuses values that cannot train (negative rates, gamma outside `[0, 1]`, ...).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            "gamma",
            self.gamma,
            (0.0..=1.0).contains(&self.gamma),
            "0 <= gamma <= 1",
        )?;
        check(
            "tau",
            self.tau,
            self.tau > 0.0 && self.tau <= 1.0,
            "0 < tau <= 1",
        )?;
        check("lr_actor", self.lr_actor, self.lr_actor > 0.0, "> 0")?;
        check("lr_critic", self.lr_critic, self.lr_critic > 0.0, "> 0")?;
        for (field, value) in [
            ("adam_beta1", self.adam_beta1),
            ("adam_beta2", self.adam_beta2),
        ] {
            check(field, value, (0.0..1.0).contains(&value), "0 <= beta < 1")?;
        }
        check("adam_eps", self.adam_eps, self.adam_eps > 0.0, "> 0")?;
        check(
            "weight_decay",
            self.weight_decay,
            self.weight_decay >= 0.0,
            ">= 0",
        )?;
        check(
            "batch_size",
            self.batch_size as f64,
            self.batch_size > 0,
            ">= 1",
        )?;
        check("grad_clip", self.grad_clip, self.grad_clip > 0.0, "> 0")?;
        check(
            "replay_capacity",
            self.replay_capacity as f64,
            self.replay_capacity > 0,
            ">= 1",
        )?;
        check(
            "gumbel_temperature",
            self.gumbel_temperature,
            self.gumbel_temperature > 0.0,
            "> 0",
        )?;
        check("actor_reg", self.actor_reg, self.actor_reg >= 0.0, ">= 0")?;
        check(
            "updates_per_round",
            self.updates_per_round,
            self.updates_per_round >= 0.0,
            ">= 0",
        )?;
        check(
            "discount_ticks",
            self.discount_ticks,
            self.discount_ticks >= 0.0,
            ">= 0 (0: one discount per round)",
        )?;
        check(
            "ema_decay",
            self.ema_decay,
            (0.0..1.0).contains(&self.ema_decay),
            "0 <= ema_decay < 1 (0: off)",
        )?;
        check(
            "critic_hidden",
            self.critic_hidden as f64,
            self.critic_hidden > 0,
            ">= 1",
        )?;
        Ok(())
    }

    /// Total number of updates that should have been done once `transitions_seen` joint
    /// transitions have been collected: none before the replay holds
    /// [`warmup_transitions`](Self::warmup_transitions) (and at least one batch), then
    /// `floor((transitions_seen - warmup) * updates_per_round)`. The run loop does
    /// `updates_due(seen) - updates_done` updates after each episode it stores.
    pub fn updates_due(&self, transitions_seen: u64) -> u64 {
        let warmup = self.warmup_transitions as u64;
        if transitions_seen < warmup.max(self.batch_size as u64) {
            return 0;
        }
        let after = transitions_seen - warmup;
        // Easy to overlook: f64 has 53 bits, plenty for any realistic count.
        (after as f64 * self.updates_per_round).floor() as u64
    }
}

#[cfg(test)]
mod tests;
