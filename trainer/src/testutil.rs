//! Helpers shared by the unit tests: tiny networks, filled replay buffers, scratch folders.

use crate::adam::sorted_vars;
use crate::bench::synthetic_episode;
use crate::config::TrainConfig;
use crate::maddpg::Maddpg;
use crate::replay::{ReplayBuffer, ReplaySpec};
use candle_nn::VarMap;
use robot_agent::actor::{LearnedKind, NetConfig};
use robot_agent::obs::ObsSpec;
use std::path::{Path, PathBuf};

/// Small networks of `kind` (S = 8 with a 16-cell local view, K = 3) so that tests run
/// fast.
pub fn tiny_net(kind: LearnedKind) -> NetConfig {
    NetConfig {
        obs: ObsSpec {
            size: 8,
            frames: 3,
            local_window: 16,
            mates_channel: true,
        },
        enc1: 4,
        enc2: 8,
        embed: 16,
        hidden: 16,
        ..NetConfig::new(kind)
    }
}

/// Hyperparameters for tiny tests: small critic and batch, no warm-up.
pub fn tiny_cfg(seed: u64) -> TrainConfig {
    TrainConfig {
        seed,
        batch_size: 8,
        critic_hidden: 32,
        warmup_transitions: 0,
        ..TrainConfig::default()
    }
}

/// A replay holding `episodes` synthetic episodes of 6 rounds, seeded.
pub fn filled_replay(net: &NetConfig, n_robots: usize, episodes: u32, seed: u64) -> ReplayBuffer {
    let spec = ReplaySpec::new(net, n_robots);
    let mut replay = ReplayBuffer::new(spec, 1000);
    let mut rng = shared::rng::rng_for(seed, shared::rng::Stream::Eval, 77);
    for e in 0..episodes {
        let ep = synthetic_episode(&spec, e, 6, e % 2 == 1, &mut rng);
        replay.push_episode(ep).expect("valid synthetic episode");
    }
    replay
}

/// Every value of `vm`, sorted by name.
pub fn values(vm: &VarMap) -> Vec<f32> {
    robot_agent::actor::flat_params(vm).expect("flat params")
}

/// Every parameter of the four networks of `m`.
pub fn all_params(m: &Maddpg) -> Vec<Vec<f32>> {
    vec![
        values(m.actor_var_map()),
        values(m.target_actor_var_map()),
        values(m.critic_var_map()),
        values(m.target_critic_var_map()),
    ]
}

/// Sorted variable names of `vm`.
pub fn names(vm: &VarMap) -> Vec<String> {
    sorted_vars(vm)
        .expect("vars")
        .into_iter()
        .map(|(n, _)| n)
        .collect()
}

/// A fresh scratch folder, removed when dropped.
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    /// Creates `$TMPDIR/dme-trainer-<name>-<pid>`.
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("dme-trainer-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Self(dir)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
