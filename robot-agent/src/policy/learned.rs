//! The learned policies, `dme-drl` and `maddpg`: the actor picks one of the 8 sectors and
//! the robot goes to the nearest (by path cost) reachable frontier cell in it.
//!
//! The policy keeps the last `K` frames (one per decision) for the recurrent layer. In
//! training episodes it explores (with probability `epsilon` a uniformly random valid
//! sector, otherwise the argmax of the logits plus Gumbel noise, all from a seeded RNG) and
//! records what it saw and did, for the trainer; otherwise it acts greedily.

use super::{Choice, DecisionCtx, EpisodeStart, Policy, StepOut, WeightsError};
use crate::actor::{ActorRuntime, NetConfig, load_flat};
use crate::obs::{
    AUX_DIM, CostedFrontier, FeatureScratch, LASER_BEAMS, MateView, PooledMap, SectorFeatures,
    encode_aux, encode_frame_with, encode_laser,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use shared::frontier::N_SECTORS;
use shared::msg::EpisodeMode;
use shared::rng::{Stream, rng_for};
use std::collections::VecDeque;

/// One encoded observation.
struct Observation {
    /// `K` frames, oldest first (empty without frames).
    frames: Vec<f32>,
    /// The aux (or raw) vector.
    vector: Vec<f32>,
    /// Per-sector frontier summary (mask, nearest cells).
    sectors: SectorFeatures,
}

/// A learned sector policy around an actor network.
pub struct LearnedPolicy {
    actor: ActorRuntime,
    net: NetConfig,
    history: VecDeque<Vec<f32>>,
    mode: EpisodeMode,
    epsilon: f64,
    rng: ChaCha8Rng,
    record: Option<StepOut>,
    scratch: FeatureScratch,
    /// The global view's counts, kept from one frame to the next.
    pooled: PooledMap,
    /// The sector probabilities of the last decision.
    probs: Option<[f32; N_SECTORS]>,
}

impl LearnedPolicy {
    /// A policy acting with `actor`.
    pub fn new(actor: ActorRuntime) -> Self {
        let net = *actor.actor().config();
        Self {
            actor,
            net,
            history: VecDeque::new(),
            mode: EpisodeMode::Explore,
            epsilon: 0.0,
            rng: rng_for(0, Stream::Exploration, 0),
            record: None,
            scratch: FeatureScratch::default(),
            pooled: PooledMap::default(),
            probs: None,
        }
    }

    /// The actor (its weights can be replaced between episodes).
    pub fn actor(&self) -> &ActorRuntime {
        &self.actor
    }

    /// Encodes the current observation: gathers the reachable frontier cells with their
    /// path costs and what the robot heard of its teammates, then the obs encoders.
    fn observe(&mut self, ctx: &mut DecisionCtx<'_>) -> Observation {
        let cells = ctx.reachable_frontiers().to_vec();
        // Only each sector's cheapest cells need their cost (the sector features keep the
        // cheapest per sector): the others are reachable at a cost the field did not reach.
        let field = ctx.sector_field();
        let costed: Vec<CostedFrontier> = cells
            .iter()
            .map(|&cell| CostedFrontier {
                cell,
                cost: field.dist(cell).unwrap_or(f64::INFINITY),
            })
            .collect();
        let mates: Vec<MateView> = ctx
            .teammates
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != ctx.robot.index())
            .map(|(_, m)| MateView {
                pose: m.pose,
                target: m.target,
            })
            .collect();
        let range = ctx.sensor_range;
        let sectors = SectorFeatures::compute(
            ctx.belief,
            ctx.pose,
            &costed,
            &mates,
            range,
            &mut self.scratch,
        );
        let mut vector = vec![0.0; self.net.vector_len()];
        encode_aux(&sectors, range, &mut vector[..AUX_DIM]);
        if self.net.laser {
            encode_laser(
                ctx.belief,
                ctx.pose,
                range,
                &mut vector[AUX_DIM..AUX_DIM + LASER_BEAMS],
            );
        }
        if !self.net.uses_frames() {
            return Observation {
                frames: Vec::new(),
                vector,
                sectors,
            };
        }
        let len = self.net.obs.frame_len();
        let mut frame = vec![0.0; len];
        encode_frame_with(
            ctx.belief,
            ctx.pose,
            &mates,
            &self.net.obs,
            &mut self.pooled,
            &mut frame,
        );
        self.history.push_back(frame);
        while self.history.len() > self.net.obs.frames {
            self.history.pop_front();
        }
        // Oldest first; frames before the episode's first decision are all-zero.
        let k = self.net.obs.frames;
        let mut frames = vec![0.0; k * len];
        let missing = k - self.history.len();
        for (i, f) in self.history.iter().enumerate() {
            frames[(missing + i) * len..(missing + i + 1) * len].copy_from_slice(f);
        }
        Observation {
            frames,
            vector,
            sectors,
        }
    }

    fn pick(&mut self, logits: &[f32], mask: &[bool; N_SECTORS]) -> Option<usize> {
        let valid: Vec<usize> = (0..N_SECTORS).filter(|&k| mask[k]).collect();
        if valid.is_empty() {
            return None;
        }
        let explore = self.mode == EpisodeMode::Train;
        if explore && self.epsilon > 0.0 && self.rng.random::<f64>() < self.epsilon {
            return Some(valid[self.rng.random_range(0..valid.len())]);
        }
        let mut best: Option<(f64, usize)> = None;
        for &k in &valid {
            let mut v = f64::from(logits[k]);
            if explore {
                // Gumbel(0, 1) noise: sampling from the softmax of the logits.
                let u: f64 = self.rng.random_range(1e-12..1.0);
                v -= (-u.ln()).ln();
            }
            if best.is_none_or(|(b, _)| v > b) {
                best = Some((v, k));
            }
        }
        best.map(|(_, k)| k)
    }
}

/// The softmax of `logits` over the sectors of `mask` (0 elsewhere; all 0 if none is set).
fn masked_softmax(logits: &[f32], mask: &[bool; N_SECTORS]) -> [f32; N_SECTORS] {
    let mut out = [0.0f32; N_SECTORS];
    let max = (0..N_SECTORS)
        .filter(|&k| mask[k])
        .map(|k| f64::from(logits.get(k).copied().unwrap_or(f32::NEG_INFINITY)))
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return out;
    }
    let mut sum = 0.0;
    let mut e = [0.0f64; N_SECTORS];
    for k in (0..N_SECTORS).filter(|&k| mask[k]) {
        e[k] = (f64::from(logits[k]) - max).exp();
        sum += e[k];
    }
    for k in 0..N_SECTORS {
        out[k] = (e[k] / sum) as f32;
    }
    out
}

impl Policy for LearnedPolicy {
    fn start_episode(&mut self, start: &EpisodeStart) {
        self.history.clear();
        self.record = None;
        self.probs = None;
        self.mode = start.mode;
        self.epsilon = start.epsilon;
        self.rng = rng_for(
            start.seed,
            Stream::Exploration,
            u64::from(start.robot.get()) | u64::from(start.episode) << 32,
        );
    }

    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice> {
        let Observation {
            frames,
            vector,
            sectors,
        } = self.observe(ctx);
        let action = match self.actor.logits(&frames, &vector, &sectors.mask) {
            Ok(logits) => {
                self.probs = Some(masked_softmax(&logits, &sectors.mask));
                self.pick(&logits, &sectors.mask)
            }
            // An actor that cannot run (it should not happen with a validated checkpoint)
            // falls back to the nearest sector, so the robot keeps exploring.
            Err(_) => (0..N_SECTORS)
                .filter(|&k| sectors.mask[k])
                .min_by(|&a, &b| sectors.cost[a].total_cmp(&sectors.cost[b])),
        };
        let frame = if self.net.uses_frames() {
            self.history.back().cloned().unwrap_or_default()
        } else {
            Vec::new()
        };
        self.record = Some(StepOut {
            frame,
            vector,
            mask: sectors.mask_bits() as u8,
            action: action.map_or(0, |a| a as u8),
        });
        let k = action?;
        Some(Choice {
            target: sectors.nearest[k]?,
            action: Some(k),
        })
    }

    fn final_observation(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<StepOut> {
        let Observation {
            vector, sectors, ..
        } = self.observe(ctx);
        let frame = if self.net.uses_frames() {
            self.history.back().cloned().unwrap_or_default()
        } else {
            Vec::new()
        };
        Some(StepOut {
            frame,
            vector,
            mask: sectors.mask_bits() as u8,
            action: u8::MAX,
        })
    }

    fn take_record(&mut self) -> Option<StepOut> {
        self.record.take()
    }

    fn sector_probabilities(&self) -> Option<[f32; N_SECTORS]> {
        self.probs
    }

    fn load_weights(&mut self, layout_hash: u64, weights: &[f32]) -> Result<(), WeightsError> {
        if layout_hash != self.actor.layout_hash() {
            return Err(WeightsError::Layout {
                got: layout_hash,
                want: self.actor.layout_hash(),
            });
        }
        // Weights arrive over a transport: a NaN or an infinity would make every later
        // decision of the robot meaningless, so the message is refused instead.
        if let Some(index) = weights.iter().position(|w| !w.is_finite()) {
            return Err(WeightsError::NotFinite { index });
        }
        load_flat(self.actor.var_map(), weights).map_err(|e| WeightsError::Load(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor::{LearnedKind, NetConfig};

    #[test]
    fn sector_probabilities_are_a_softmax_over_the_valid_sectors() {
        let mut mask = [false; N_SECTORS];
        mask[1] = true;
        mask[4] = true;
        let mut logits = [9.0f32; N_SECTORS];
        logits[1] = 0.0;
        logits[4] = 2.0_f32.ln();
        let p = masked_softmax(&logits, &mask);
        assert!((p[1] - 1.0 / 3.0).abs() < 1e-6, "{p:?}");
        assert!((p[4] - 2.0 / 3.0).abs() < 1e-6, "{p:?}");
        assert!(p.iter().enumerate().all(|(k, &v)| mask[k] || v == 0.0));
        assert_eq!(
            masked_softmax(&logits, &[false; N_SECTORS]),
            [0.0; N_SECTORS]
        );
    }

    fn policy(mode: EpisodeMode, epsilon: f64) -> LearnedPolicy {
        let actor = ActorRuntime::new(&NetConfig::new(LearnedKind::Maddpg), 1).expect("actor");
        let mut p = LearnedPolicy::new(actor);
        p.start_episode(&EpisodeStart {
            episode: 0,
            mode,
            robot: shared::msg::RobotId::new(0),
            seed: 9,
            epsilon,
        });
        p
    }

    fn picks(p: &mut LearnedPolicy) -> Vec<usize> {
        let mut logits = [0.0f32; N_SECTORS];
        logits[3] = 50.0;
        let mut mask = [true; N_SECTORS];
        mask[0] = false;
        (0..400).filter_map(|_| p.pick(&logits, &mask)).collect()
    }

    #[test]
    fn weights_with_a_nan_or_an_infinity_are_refused_and_the_actor_kept() {
        let mut p = policy(EpisodeMode::Eval, 0.0);
        let hash = p.actor.layout_hash();
        let good = crate::actor::flat_params(p.actor.var_map()).expect("flat");
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut w = good.clone();
            let at = w.len() / 2;
            w[at] = bad;
            assert_eq!(
                p.load_weights(hash, &w),
                Err(WeightsError::NotFinite { index: at })
            );
        }
        let kept = crate::actor::flat_params(p.actor.var_map()).expect("flat");
        assert_eq!(kept, good, "a refused message changed nothing");
        assert_eq!(p.load_weights(hash, &good), Ok(()));
    }

    #[test]
    fn greedy_modes_take_the_best_valid_sector() {
        for mode in [EpisodeMode::Explore, EpisodeMode::Eval] {
            assert!(picks(&mut policy(mode, 1.0)).iter().all(|&k| k == 3));
        }
    }

    #[test]
    fn training_with_epsilon_explores_uniformly_over_valid_sectors() {
        let got = picks(&mut policy(EpisodeMode::Train, 1.0));
        assert!(got.iter().all(|&k| k != 0), "a masked sector was chosen");
        for k in 1..N_SECTORS {
            let n = got.iter().filter(|&&g| g == k).count();
            assert!(n > 20, "sector {k} chosen {n} times of 400");
        }
        // Without epsilon, Gumbel noise cannot beat a 50-logit margin.
        assert!(
            picks(&mut policy(EpisodeMode::Train, 0.0))
                .iter()
                .all(|&k| k == 3)
        );
    }
}
