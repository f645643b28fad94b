//! Trainer throughput: MADDPG updates per second on seeded synthetic replay data, for
//! `dme bench train` and for sizing the networks.

use crate::config::TrainConfig;
use crate::maddpg::{Maddpg, PhaseTimes, param_count};
use crate::replay::{EpisodeRecord, ReplayBuffer, ReplaySpec, StepRecord};
use anyhow::Result;
use rand::Rng;
use robot_agent::actor::{LearnedKind, NetConfig};
use serde::Serialize;
use shared::frontier::N_SECTORS;
use std::time::Instant;

/// Rounds per synthetic episode (the paper's T = 50).
pub const SYNTHETIC_ROUNDS: usize = 50;

/// Update throughput of one network configuration.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Which policy.
    pub kind: LearnedKind,
    /// Robots `N`.
    pub n_robots: usize,
    /// Joint transitions per minibatch `B`.
    pub batch_size: usize,
    /// Timed updates.
    pub iters: usize,
    /// Untimed updates before them.
    pub warmup: usize,
    /// candle CPU threads (`RAYON_NUM_THREADS`, else the physical cores).
    pub threads: usize,
    /// Median milliseconds per update (without sampling).
    pub median_ms: f64,
    /// Mean milliseconds per update.
    pub mean_ms: f64,
    /// Fastest update, milliseconds.
    pub min_ms: f64,
    /// Slowest update, milliseconds.
    pub max_ms: f64,
    /// `1000 / median_ms`.
    pub updates_per_sec: f64,
    /// Median milliseconds to sample and build one minibatch.
    pub median_sample_ms: f64,
    /// Median time per update phase.
    pub phases: PhaseTimes,
    /// Parameters of one actor.
    pub actor_params: usize,
    /// Parameters of the critic.
    pub critic_params: usize,
    /// Replay heap bytes per joint transition with this configuration.
    pub replay_bytes_per_transition: f64,
}

/// A synthetic episode of `rounds` transitions with random frames, vectors, masks, actions
/// (among the unmasked sectors) and rewards; terminal when `done`.
pub fn synthetic_episode<R: Rng + ?Sized>(
    spec: &ReplaySpec,
    episode: u32,
    rounds: usize,
    done: bool,
    rng: &mut R,
) -> EpisodeRecord {
    let mut out = Vec::with_capacity(rounds + 1);
    for t in 0..=rounds {
        let records = (0..spec.n_robots)
            .map(|_| {
                let mask: u8 = rng.random_range(1..=u8::MAX);
                let choices: Vec<u8> = (0..N_SECTORS as u8)
                    .filter(|k| mask >> k & 1 == 1)
                    .collect();
                let action = if t == rounds {
                    u8::MAX
                } else {
                    choices[rng.random_range(0..choices.len())]
                };
                StepRecord {
                    frame: (0..spec.frame_len()).map(|_| rng.random::<f32>()).collect(),
                    vector: (0..spec.vector_len).map(|_| rng.random::<f32>()).collect(),
                    mask,
                    action,
                    reward_prev: if t == 0 {
                        0.0
                    } else {
                        rng.random_range(-0.05..0.1)
                    },
                    ticks_prev: if t == 0 { 0 } else { 20 },
                    done: t == rounds && done,
                }
            })
            .collect();
        out.push(records);
    }
    EpisodeRecord {
        episode,
        rounds: out,
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Times `iters` updates (after `warmup` untimed ones) of a default-configured trainer for
/// `net`, `n_robots` and `batch_size` on seeded synthetic data.
pub fn measure_updates(
    net: NetConfig,
    n_robots: usize,
    batch_size: usize,
    iters: usize,
    warmup: usize,
) -> Result<BenchReport> {
    let cfg = TrainConfig {
        batch_size,
        ..TrainConfig::default()
    };
    measure_updates_with(net, n_robots, cfg, iters, warmup)
}

/// [`measure_updates`] with explicit hyperparameters (`cfg.batch_size` is the batch).
pub fn measure_updates_with(
    net: NetConfig,
    n_robots: usize,
    cfg: TrainConfig,
    iters: usize,
    warmup: usize,
) -> Result<BenchReport> {
    let batch_size = cfg.batch_size;
    let mut rng = shared::rng::rng_for(cfg.seed, shared::rng::Stream::Trainer, 99);
    let spec = ReplaySpec::new(&net, n_robots);
    let mut replay = ReplayBuffer::new(spec, cfg.replay_capacity);
    let episodes = (4 * batch_size).div_ceil(SYNTHETIC_ROUNDS).max(2);
    for e in 0..episodes {
        let ep = synthetic_episode(&spec, e as u32, SYNTHETIC_ROUNDS, e % 2 == 0, &mut rng);
        replay.push_episode(ep)?;
    }
    let mut m = Maddpg::new(net, n_robots, cfg)?;
    let (mut update_ms, mut sample_ms) = (Vec::new(), Vec::new());
    let mut phases: [Vec<f64>; 4] = Default::default();
    for k in 0..warmup + iters {
        let t0 = Instant::now();
        let batch = m.sample_batch(&replay)?;
        let sampled = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let stats = m.update(&batch)?;
        let updated = t1.elapsed().as_secs_f64() * 1e3;
        if k >= warmup {
            sample_ms.push(sampled);
            update_ms.push(updated);
            let p = stats.phases;
            for (acc, v) in
                phases
                    .iter_mut()
                    .zip([p.target_ms, p.critic_ms, p.actor_ms, p.soft_update_ms])
            {
                acc.push(v);
            }
        }
    }
    let mean_ms = update_ms.iter().sum::<f64>() / update_ms.len().max(1) as f64;
    let min_ms = update_ms.iter().copied().fold(f64::INFINITY, f64::min);
    let max_ms = update_ms.iter().copied().fold(0.0, f64::max);
    let median_ms = median(&mut update_ms);
    let [mut target, mut critic, mut actor, mut soft] = phases;
    Ok(BenchReport {
        kind: net.kind,
        n_robots,
        batch_size,
        iters,
        warmup,
        threads: candle_core::utils::get_num_threads(),
        median_ms,
        mean_ms,
        min_ms: if min_ms.is_finite() { min_ms } else { 0.0 },
        max_ms,
        updates_per_sec: if median_ms > 0.0 {
            1e3 / median_ms
        } else {
            0.0
        },
        median_sample_ms: median(&mut sample_ms),
        phases: PhaseTimes {
            target_ms: median(&mut target),
            critic_ms: median(&mut critic),
            actor_ms: median(&mut actor),
            soft_update_ms: median(&mut soft),
        },
        actor_params: param_count(m.actor_var_map()),
        critic_params: param_count(m.critic_var_map()),
        replay_bytes_per_transition: replay.bytes_per_transition(),
    })
}

#[cfg(test)]
mod tests;
