//! Checkpoints that resume training bit for bit, and the actor file the robots load.
//!
//! A checkpoint directory holds
//! - `trainer.safetensors`: online and target actor and critic, the actor's moving average
//!   if there is one, and both Adam states, with prefixed names (`online.actor.*`,
//!   `target.actor.*`, `online.critic.*`, `target.critic.*`, `ema.actor.*`,
//!   `adam_actor.{m,v}.actor.*`, `adam_critic.{m,v}.critic.*`);
//! - `actor.safetensors`: the actor that validation evaluates (the moving average when
//!   `ema_decay > 0`, else the online actor; never the target network, which the reference
//!   saved), names `actor.*`, loadable with `robot_agent::actor::ActorRuntime::load`;
//! - `meta.json`: [`CheckpointMeta`] (network and training config, team size, episode,
//!   updates, Adam step counts, RNG states, the command line and the creation time);
//! - `replay.bin`: the replay snapshot, when one was given.
//!
//! Every file is written to a temporary name and renamed, so an interrupted save leaves the
//! previous file of that name intact.

use crate::adam::sorted_vars;
use crate::config::TrainConfig;
use crate::maddpg::Maddpg;
use crate::replay::ReplayBuffer;
use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand_chacha::ChaCha8Rng;
use robot_agent::actor::{NetConfig, layout_hash};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Version of the checkpoint layout.
pub const CHECKPOINT_FORMAT: u32 = 2;
/// File with every tensor of the trainer.
pub const TRAINER_FILE: &str = "trainer.safetensors";
/// File with the online actor (what agents load).
pub const ACTOR_FILE: &str = "actor.safetensors";
/// File with the metadata.
pub const META_FILE: &str = "meta.json";
/// File with the replay snapshot.
pub const REPLAY_FILE: &str = "replay.bin";

/// The position of a ChaCha8 RNG, enough to continue its stream exactly.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte key, hex.
    pub seed_hex: String,
    /// The stream id.
    pub stream: u64,
    /// The word position (a `u128`, decimal, as JSON numbers cannot hold it).
    pub word_pos: String,
}

impl RngState {
    /// Captures `rng`'s position.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            seed_hex: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// An RNG at the captured position.
    pub fn restore(&self) -> Result<ChaCha8Rng> {
        use rand::SeedableRng;
        if self.seed_hex.len() != 64 || !self.seed_hex.is_ascii() {
            anyhow::bail!("RNG seed must be 64 hex digits");
        }
        let mut seed = [0u8; 32];
        for (k, byte) in seed.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&self.seed_hex[2 * k..2 * k + 2], 16)
                .context("RNG seed is not hex")?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos.parse().context("RNG word position")?);
        Ok(rng)
    }
}

/// What `meta.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`CHECKPOINT_FORMAT`] of the writer.
    pub format: u32,
    /// Network sizes (actor and critic encoder).
    pub net: NetConfig,
    /// Training hyperparameters.
    pub train: TrainConfig,
    /// Robots in the team the critic was built for.
    pub n_robots: usize,
    /// Episodes completed when the checkpoint was taken.
    pub episode: u64,
    /// Updates done.
    pub updates: u64,
    /// Steps of the actor's Adam.
    pub actor_adam_steps: u64,
    /// Steps of the critic's Adam.
    pub critic_adam_steps: u64,
    /// The Gumbel-noise RNG.
    pub noise_rng: RngState,
    /// The minibatch-sampling RNG.
    pub sample_rng: RngState,
    /// `layout_hash` of the online actor's variables (agents refuse other layouts).
    pub actor_layout_hash: u64,
    /// True if `replay.bin` was written with this checkpoint.
    pub has_replay: bool,
    /// The command line that produced the run (free form).
    pub command: String,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix: u64,
}

/// What the caller adds to a checkpoint.
#[derive(Debug, Clone, Copy, Default)]
pub struct CheckpointExtra<'a> {
    /// Episodes completed.
    pub episode: u64,
    /// The command line of the run.
    pub command: &'a str,
    /// The replay buffer to snapshot, if resuming should keep it.
    pub replay: Option<&'a ReplayBuffer>,
}

/// A loaded checkpoint.
pub struct Resumed {
    /// The trainer, in exactly the saved state.
    pub maddpg: Maddpg,
    /// Its metadata.
    pub meta: CheckpointMeta,
    /// The replay buffer, if the checkpoint holds one.
    pub replay: Option<ReplayBuffer>,
}

/// Named tensors of the four networks and both Adam states.
fn trainer_tensors(m: &Maddpg) -> Result<HashMap<String, Tensor>> {
    let mut out = HashMap::new();
    for (prefix, vm) in [
        ("online", &m.actor_vm),
        ("target", &m.target_actor_vm),
        ("online", &m.critic_vm),
        ("target", &m.target_critic_vm),
    ] {
        for (name, var) in sorted_vars(vm)? {
            out.insert(format!("{prefix}.{name}"), var.as_tensor().detach());
        }
    }
    if let Some(ema) = &m.ema_actor_vm {
        for (name, var) in sorted_vars(ema)? {
            out.insert(format!("ema.{name}"), var.as_tensor().detach());
        }
    }
    for (name, t) in m
        .actor_opt
        .state_tensors("adam_actor")
        .into_iter()
        .chain(m.critic_opt.state_tensors("adam_critic"))
    {
        out.insert(name, t);
    }
    Ok(out)
}

/// Sets every variable of `vm` from `tensors[prefix.name]`.
fn restore_vars(vm: &VarMap, tensors: &HashMap<String, Tensor>, prefix: &str) -> Result<()> {
    for (name, var) in sorted_vars(vm)? {
        let key = format!("{prefix}.{name}");
        let t = tensors
            .get(&key)
            .with_context(|| format!("checkpoint lacks {key}"))?;
        var.set(t).with_context(|| format!("restoring {key}"))?;
    }
    Ok(())
}

/// Writes `write(tmp)` then renames `tmp` to `path`.
fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp_name);
    write(&tmp)?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

/// Reads `meta.json` of the checkpoint in `dir`.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    let path = dir.join(META_FILE);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

impl Maddpg {
    /// Saves everything needed to resume bit for bit into `dir` (created if needed) and
    /// returns the metadata written.
    pub fn save(&self, dir: &Path, extra: &CheckpointExtra<'_>) -> Result<CheckpointMeta> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let tensors = trainer_tensors(self)?;
        write_atomic(&dir.join(TRAINER_FILE), |p| {
            candle_core::safetensors::save(&tensors, p).context("writing trainer tensors")
        })?;
        write_atomic(&dir.join(ACTOR_FILE), |p| {
            self.evaluated_actor_var_map()
                .save(p)
                .context("writing the actor")
        })?;
        if let Some(replay) = extra.replay {
            // Atomic on its own (temporary file and rename).
            replay
                .save(&dir.join(REPLAY_FILE))
                .context("writing the replay snapshot")?;
        }
        let created_unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let meta = CheckpointMeta {
            format: CHECKPOINT_FORMAT,
            net: self.net,
            train: self.cfg.clone(),
            n_robots: self.n_robots,
            episode: extra.episode,
            updates: self.updates,
            actor_adam_steps: self.actor_opt.step_count(),
            critic_adam_steps: self.critic_opt.step_count(),
            noise_rng: RngState::of(&self.rng),
            sample_rng: RngState::of(&self.sample_rng),
            actor_layout_hash: layout_hash(&self.actor_vm)?,
            has_replay: extra.replay.is_some(),
            command: extra.command.to_owned(),
            created_unix,
        };
        let json = serde_json::to_string_pretty(&meta)?;
        write_atomic(&dir.join(META_FILE), |p| {
            std::fs::write(p, json).with_context(|| format!("writing {}", p.display()))
        })?;
        Ok(meta)
    }

    /// Loads a checkpoint written by [`save`](Self::save): the trainer continues exactly as
    /// the saved one would have.
    pub fn load(dir: &Path) -> Result<Resumed> {
        let meta = read_meta(dir)?;
        if meta.format != CHECKPOINT_FORMAT {
            anyhow::bail!(
                "checkpoint format {} (this build reads {CHECKPOINT_FORMAT})",
                meta.format
            );
        }
        let mut m = Maddpg::new(meta.net, meta.n_robots, meta.train.clone())?;
        if layout_hash(&m.actor_vm)? != meta.actor_layout_hash {
            anyhow::bail!("the checkpoint's actor layout differs from this build's");
        }
        let path = dir.join(TRAINER_FILE);
        let tensors = candle_core::safetensors::load(&path, &Device::Cpu)
            .with_context(|| format!("reading {}", path.display()))?;
        restore_vars(&m.actor_vm, &tensors, "online")?;
        restore_vars(&m.target_actor_vm, &tensors, "target")?;
        restore_vars(&m.critic_vm, &tensors, "online")?;
        restore_vars(&m.target_critic_vm, &tensors, "target")?;
        if let Some(ema) = &m.ema_actor_vm {
            restore_vars(ema, &tensors, "ema")?;
        }
        m.actor_opt
            .load_state(&tensors, "adam_actor", meta.actor_adam_steps)?;
        m.critic_opt
            .load_state(&tensors, "adam_critic", meta.critic_adam_steps)?;
        m.rng = meta.noise_rng.restore()?;
        m.sample_rng = meta.sample_rng.restore()?;
        m.updates = meta.updates;
        let replay = if meta.has_replay {
            let path = dir.join(REPLAY_FILE);
            Some(ReplayBuffer::load(&path).with_context(|| format!("reading {}", path.display()))?)
        } else {
            None
        };
        Ok(Resumed {
            maddpg: m,
            meta,
            replay,
        })
    }
}

#[cfg(test)]
mod tests;
