//! Replay buffer of whole episodes with bounded memory, sampled as joint transitions.
//!
//! The robot processes deliver one [`EpisodeRecord`] per episode: for every round
//! `t = 0..=T` and robot `i` a [`StepRecord`] (record `T` holds the final observation). The
//! buffer keeps episodes whole, so the `K`-frame history of any observation is rebuilt at
//! sampling time from the stored frames instead of being stored `K` times (the reference
//! stored a 6-frame history per record: about 1.4 MB each).
//!
//! Transition `t` (`0 <= t < T`) of robot `i` is
//! `(o_t, a_t, r_t = record[t+1][i].reward_prev, o_{t+1}, terminal = (t+1 == T) && record[T].done)`.
//! The history of `o_t` holds the frames of rounds `t-K+1 ..= t`, oldest first; rounds
//! before 0 are all-zero frames.
//!
//! Frames are quantised to `u8` (`round(v * 255)`, error at most 1/510); vectors and
//! rewards stay `f32`. When the number of transitions exceeds the capacity, the oldest
//! episodes are evicted; an episode longer than the whole capacity keeps only its last
//! `capacity` transitions (and the `K - 1` rounds before them that their histories need).
//!
//! Sampling draws transition indices uniformly with replacement from a caller-supplied
//! seeded RNG; every robot of a sampled joint transition comes from the same episode and
//! round (all robots use the same batch indices).

use bincode::{Decode, Encode};
use candle_core::{Device, Tensor};
use rand::Rng;
use robot_agent::actor::NetConfig;
use shared::frontier::N_SECTORS;
use std::collections::VecDeque;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

/// First bytes of a replay snapshot file.
const SNAPSHOT_MAGIC: [u8; 8] = *b"DMEREPLY";
/// Version of the snapshot layout.
const SNAPSHOT_VERSION: u32 = 1;
/// Quantisation scale of frame values.
const QUANT: f32 = 255.0;

/// One robot's record of one round, as produced by the robot processes.
#[derive(Debug, Clone, PartialEq, Encode, Decode)]
pub struct StepRecord {
    /// The observation frame `(C, H, W)`, values in `[0, 1]` (DME-DRL only; empty
    /// for the raw-MADDPG baseline).
    pub frame: Vec<f32>,
    /// The aux vector (DME-DRL) or the raw vector (MADDPG).
    pub vector: Vec<f32>,
    /// Bit `k` set when sector `k` holds a reachable frontier.
    pub mask: u8,
    /// The action taken this round, `0..8`, or 255 in the final record.
    pub action: u8,
    /// Reward earned by this robot's previous action `a_{t-1}` (0 in record 0).
    pub reward_prev: f32,
    /// Ticks the previous action `a_{t-1}` lasted (0 in record 0).
    pub ticks_prev: u32,
    /// Final record only: true if the episode ended because coverage was reached
    /// (terminal), false if it was truncated by the round limit.
    pub done: bool,
}

/// One episode: `rounds[t][i]` is robot `i`'s record of round `t`, `t = 0..=T`.
#[derive(Debug, Clone, PartialEq, Encode, Decode)]
pub struct EpisodeRecord {
    /// Episode number (for bookkeeping only).
    pub episode: u32,
    /// `[round][robot]` records; the last round is the final observation.
    pub rounds: Vec<Vec<StepRecord>>,
}

/// Why an episode, a sample or a snapshot was refused.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A round has the wrong number of robot records.
    #[error("round {round} has {got} robot records, expected {expected}")]
    RobotCount {
        /// Round index.
        round: usize,
        /// Records found.
        got: usize,
        /// Robots in the team.
        expected: usize,
    },
    /// A field of a record has the wrong length.
    #[error("round {round} robot {robot}: {field} has {got} values, expected {expected}")]
    Length {
        /// Round index.
        round: usize,
        /// Robot index.
        robot: usize,
        /// Which field (`frame` or `vector`).
        field: &'static str,
        /// Values found.
        got: usize,
        /// Values expected.
        expected: usize,
    },
    /// A non-final record's action is not a sector.
    #[error("round {round} robot {robot}: action {action} is not a sector 0..8")]
    Action {
        /// Round index.
        round: usize,
        /// Robot index.
        robot: usize,
        /// The action.
        action: u8,
    },
    /// A value is NaN or infinite.
    #[error("round {round} robot {robot}: {field} holds a non-finite value")]
    NonFinite {
        /// Round index.
        round: usize,
        /// Robot index.
        robot: usize,
        /// Which field.
        field: &'static str,
    },
    /// Sampling from an empty buffer.
    #[error("the replay buffer holds no transitions")]
    Empty,
    /// A [`TransitionRef`] that does not point at a stored transition.
    #[error("stale transition reference: {0}")]
    StaleReference(String),
    /// The snapshot is not a replay snapshot of this version or does not match its layout.
    #[error("bad replay snapshot: {0}")]
    Snapshot(String),
    /// File I/O failed.
    #[error("replay snapshot I/O: {0}")]
    Io(#[from] std::io::Error),
    /// Encoding the snapshot failed.
    #[error("replay snapshot encoding: {0}")]
    Encode(#[from] bincode::error::EncodeError),
    /// Decoding the snapshot failed.
    #[error("replay snapshot decoding: {0}")]
    Decode(#[from] bincode::error::DecodeError),
    /// Building the batch tensors failed.
    #[error("building the batch: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Shapes of what the buffer stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode)]
pub struct ReplaySpec {
    /// Robots per joint transition `N`.
    pub n_robots: usize,
    /// True if records carry frames (DME-DRL).
    pub uses_frames: bool,
    /// Frame `(channels, height, width)` (see `ObsSpec::frame_dims`).
    pub frame_dims: (usize, usize, usize),
    /// History length `K`.
    pub history: usize,
    /// Vector length `V`.
    pub vector_len: usize,
}

impl ReplaySpec {
    /// The spec for networks `net` and a team of `n_robots`.
    pub fn new(net: &NetConfig, n_robots: usize) -> Self {
        Self {
            n_robots,
            uses_frames: net.uses_frames(),
            frame_dims: net.obs.frame_dims(),
            history: net.obs.frames.max(1),
            vector_len: net.vector_len(),
        }
    }

    /// Values in one frame (0 without frames).
    pub fn frame_len(&self) -> usize {
        if self.uses_frames {
            let (c, h, w) = self.frame_dims;
            c * h * w
        } else {
            0
        }
    }

    /// Heap bytes one stored round of the whole team takes: per robot its frame, its
    /// vector (`f32`), its mask and action (one byte each), its reward (`f32`) and its
    /// ticks (`u32`).
    pub fn bytes_per_round(&self) -> usize {
        self.n_robots * (self.frame_len() + 4 * self.vector_len + 1 + 1 + 4 + 4)
    }
}

/// One stored episode; arrays are `[stored round][robot][..]`, stored round 0 being the
/// episode's round `round_offset`.
#[derive(Debug, Clone, PartialEq, Encode, Decode)]
struct StoredEpisode {
    episode: u32,
    /// Episode round of stored round 0.
    round_offset: u32,
    /// First transition kept (episode round index).
    first_t: u32,
    /// Number of transitions `T` of the full episode (the final record is round `T`).
    last_round: u32,
    /// The final record's `done`.
    done: bool,
    /// Quantised frames, `frame_len` per robot and round.
    frames: Vec<u8>,
    /// Vectors, `vector_len` per robot and round.
    vectors: Vec<f32>,
    /// Sector masks (bit sets).
    masks: Vec<u8>,
    /// Actions (255 in the final round).
    actions: Vec<u8>,
    /// `reward_prev` of each record.
    rewards: Vec<f32>,
    /// `ticks_prev` of each record.
    ticks: Vec<u32>,
}

impl StoredEpisode {
    /// Transitions kept.
    fn transitions(&self) -> usize {
        (self.last_round - self.first_t) as usize
    }

    /// Rounds stored.
    fn stored_rounds(&self) -> usize {
        (self.last_round - self.round_offset + 1) as usize
    }

    /// Heap bytes held by the arrays.
    fn heap_bytes(&self) -> usize {
        self.frames.capacity()
            + 4 * self.vectors.capacity()
            + self.masks.capacity()
            + self.actions.capacity()
            + 4 * self.rewards.capacity()
            + 4 * self.ticks.capacity()
    }
}

/// A handle on one sampled joint transition, valid until the next
/// [`push_episode`](ReplayBuffer::push_episode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransitionRef {
    /// Position of the episode in the buffer (0 = oldest).
    pub slot: usize,
    /// The episode's number.
    pub episode: u32,
    /// Round `t` of the transition within the episode.
    pub t: u32,
}

/// A minibatch of `B` joint transitions of `N` robots, as candle tensors (f32, CPU).
#[derive(Debug, Clone)]
pub struct Batch {
    /// `(B, N, K, C, S, S)` observation histories, oldest frame first (DME-DRL only).
    pub frames: Option<Tensor>,
    /// `(B, N, K, C, S, S)` next-observation histories (DME-DRL only).
    pub next_frames: Option<Tensor>,
    /// `(B, N, V)` aux or raw vectors.
    pub vector: Tensor,
    /// `(B, N, V)` next vectors.
    pub next_vector: Tensor,
    /// `(B, N, 8)` 1 where the sector holds a reachable frontier, else 0.
    pub mask: Tensor,
    /// `(B, N, 8)` next masks.
    pub next_mask: Tensor,
    /// `(B, N, 8)` one-hot actions taken.
    pub action: Tensor,
    /// `(B, N)` rewards `r_t`.
    pub reward: Tensor,
    /// `(B,)` 1 if the next observation is terminal (coverage reached), else 0.
    pub terminal: Tensor,
    /// `(B,)` ticks the transition's joint action lasted (the longest of the robots').
    pub duration: Tensor,
}

impl Batch {
    /// Joint transitions `B`.
    pub fn size(&self) -> candle_core::Result<usize> {
        self.vector.dim(0)
    }

    /// Robots `N`.
    pub fn n_robots(&self) -> candle_core::Result<usize> {
        self.vector.dim(1)
    }
}

/// The replay buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    spec: ReplaySpec,
    capacity: usize,
    episodes: VecDeque<StoredEpisode>,
    len: usize,
}

fn quantise(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * QUANT).round() as u8
}

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` (at least 1) joint transitions.
    pub fn new(spec: ReplaySpec, capacity: usize) -> Self {
        Self {
            spec,
            capacity: capacity.max(1),
            episodes: VecDeque::new(),
            len: 0,
        }
    }

    /// The stored shapes.
    pub fn spec(&self) -> &ReplaySpec {
        &self.spec
    }

    /// Capacity in joint transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Joint transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if no transition is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Episodes stored (some may be truncated).
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Heap bytes in use: the episodes' arrays plus the episode table.
    pub fn bytes(&self) -> usize {
        self.episodes
            .iter()
            .map(StoredEpisode::heap_bytes)
            .sum::<usize>()
            + self.episodes.capacity() * std::mem::size_of::<StoredEpisode>()
    }

    /// Average heap bytes per stored joint transition ([`bytes`](Self::bytes) over
    /// [`len`](Self::len)); 0 when empty.
    pub fn bytes_per_transition(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            self.bytes() as f64 / self.len as f64
        }
    }

    /// Checks one episode against the spec.
    fn validate(&self, ep: &EpisodeRecord) -> Result<(), ReplayError> {
        let spec = &self.spec;
        let last = ep.rounds.len().saturating_sub(1);
        for (round, records) in ep.rounds.iter().enumerate() {
            if records.len() != spec.n_robots {
                return Err(ReplayError::RobotCount {
                    round,
                    got: records.len(),
                    expected: spec.n_robots,
                });
            }
            for (robot, rec) in records.iter().enumerate() {
                for (field, got, expected) in [
                    ("frame", rec.frame.len(), spec.frame_len()),
                    ("vector", rec.vector.len(), spec.vector_len),
                ] {
                    if got != expected {
                        return Err(ReplayError::Length {
                            round,
                            robot,
                            field,
                            got,
                            expected,
                        });
                    }
                }
                for (field, values) in [
                    ("frame", rec.frame.as_slice()),
                    ("vector", rec.vector.as_slice()),
                    ("reward_prev", std::slice::from_ref(&rec.reward_prev)),
                ] {
                    if values.iter().any(|v| !v.is_finite()) {
                        return Err(ReplayError::NonFinite {
                            round,
                            robot,
                            field,
                        });
                    }
                }
                if round < last && usize::from(rec.action) >= N_SECTORS {
                    return Err(ReplayError::Action {
                        round,
                        robot,
                        action: rec.action,
                    });
                }
            }
        }
        Ok(())
    }

    /// Stores an episode (frames quantised), then evicts the oldest episodes while more
    /// than `capacity` transitions are stored. Episodes without a transition (a single
    /// record) are validated and dropped.
    pub fn push_episode(&mut self, ep: EpisodeRecord) -> Result<(), ReplayError> {
        self.validate(&ep)?;
        let Some(last_round) = ep.rounds.len().checked_sub(1) else {
            return Ok(());
        };
        if last_round == 0 {
            return Ok(());
        }
        let first_t = last_round.saturating_sub(self.capacity);
        let round_offset = first_t.saturating_sub(self.spec.history - 1);
        let stored = last_round - round_offset + 1;
        let n = self.spec.n_robots;
        let (flen, vlen) = (self.spec.frame_len(), self.spec.vector_len);
        let mut frames = Vec::with_capacity(stored * n * flen);
        let mut vectors = Vec::with_capacity(stored * n * vlen);
        let mut masks = Vec::with_capacity(stored * n);
        let mut actions = Vec::with_capacity(stored * n);
        let mut rewards = Vec::with_capacity(stored * n);
        let mut ticks = Vec::with_capacity(stored * n);
        for records in &ep.rounds[round_offset..] {
            for rec in records {
                frames.extend(rec.frame.iter().map(|&v| quantise(v)));
                vectors.extend_from_slice(&rec.vector);
                masks.push(rec.mask);
                actions.push(rec.action);
                rewards.push(rec.reward_prev);
                ticks.push(rec.ticks_prev);
            }
        }
        let done = ep.rounds[last_round].iter().any(|r| r.done);
        let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        let stored_ep = StoredEpisode {
            episode: ep.episode,
            round_offset: to_u32(round_offset),
            first_t: to_u32(first_t),
            last_round: to_u32(last_round),
            done,
            frames,
            vectors,
            masks,
            actions,
            rewards,
            ticks,
        };
        self.len += stored_ep.transitions();
        self.episodes.push_back(stored_ep);
        while self.len > self.capacity {
            match self.episodes.pop_front() {
                Some(old) => self.len -= old.transitions(),
                None => break,
            }
        }
        Ok(())
    }

    /// Draws `batch_size` joint transitions uniformly (with replacement) using `rng`.
    pub fn sample_refs<R: Rng + ?Sized>(
        &self,
        batch_size: usize,
        rng: &mut R,
    ) -> Result<Vec<TransitionRef>, ReplayError> {
        if self.len == 0 {
            return Err(ReplayError::Empty);
        }
        // Cumulative transition counts: ends[e] = transitions in episodes 0..=e.
        let mut ends = Vec::with_capacity(self.episodes.len());
        let mut total = 0usize;
        for ep in &self.episodes {
            total += ep.transitions();
            ends.push(total);
        }
        let mut out = Vec::with_capacity(batch_size);
        for _ in 0..batch_size {
            let idx = rng.random_range(0..self.len);
            let slot = ends.partition_point(|&end| end <= idx);
            let ep = &self.episodes[slot];
            let start = ends[slot] - ep.transitions();
            out.push(TransitionRef {
                slot,
                episode: ep.episode,
                t: ep.first_t + (idx - start) as u32,
            });
        }
        Ok(out)
    }

    /// Draws a minibatch of `batch_size` joint transitions (see [`Batch`] for shapes).
    pub fn sample<R: Rng + ?Sized>(
        &self,
        batch_size: usize,
        rng: &mut R,
    ) -> Result<Batch, ReplayError> {
        let refs = self.sample_refs(batch_size, rng)?;
        self.batch(&refs)
    }

    /// Builds the minibatch of the given transitions.
    pub fn batch(&self, refs: &[TransitionRef]) -> Result<Batch, ReplayError> {
        let spec = self.spec;
        let (n, k, vlen, flen) = (
            spec.n_robots,
            spec.history,
            spec.vector_len,
            spec.frame_len(),
        );
        let b = refs.len();
        let mut lut = [0f32; 256];
        for (q, v) in lut.iter_mut().enumerate() {
            *v = q as f32 / QUANT;
        }
        let mut frames: Vec<f32> = Vec::with_capacity(if spec.uses_frames {
            b * n * k * flen
        } else {
            0
        });
        let mut next_frames: Vec<f32> = Vec::with_capacity(frames.capacity());
        let mut vector: Vec<f32> = Vec::with_capacity(b * n * vlen);
        let mut next_vector: Vec<f32> = Vec::with_capacity(b * n * vlen);
        let mut mask: Vec<f32> = Vec::with_capacity(b * n * N_SECTORS);
        let mut next_mask: Vec<f32> = Vec::with_capacity(b * n * N_SECTORS);
        let mut action: Vec<f32> = Vec::with_capacity(b * n * N_SECTORS);
        let mut reward: Vec<f32> = Vec::with_capacity(b * n);
        let mut terminal: Vec<f32> = Vec::with_capacity(b);
        let mut duration: Vec<f32> = Vec::with_capacity(b);
        let bits = |m: u8, out: &mut Vec<f32>| {
            out.extend((0..N_SECTORS).map(|s| if m >> s & 1 == 1 { 1.0 } else { 0.0 }));
        };
        for r in refs {
            let ep = self.episodes.get(r.slot).ok_or_else(|| {
                ReplayError::StaleReference(format!("episode slot {} out of range", r.slot))
            })?;
            if r.t < ep.first_t || r.t >= ep.last_round || r.episode != ep.episode {
                return Err(ReplayError::StaleReference(format!(
                    "transition {} outside the stored range {}..{}",
                    r.t, ep.first_t, ep.last_round
                )));
            }
            let row = |round: u32, robot: usize| (round - ep.round_offset) as usize * n + robot;
            // History of round `round` for `robot`, oldest first, zero before round 0.
            let history = |round: u32, robot: usize, out: &mut Vec<f32>| {
                for slot in 0..k {
                    let back = (k - 1 - slot) as u32;
                    if back > round {
                        out.extend(std::iter::repeat_n(0.0, flen));
                    } else {
                        let at = row(round - back, robot) * flen;
                        out.extend(ep.frames[at..at + flen].iter().map(|&q| lut[q as usize]));
                    }
                }
            };
            for robot in 0..n {
                let (now, next) = (row(r.t, robot), row(r.t + 1, robot));
                if spec.uses_frames {
                    history(r.t, robot, &mut frames);
                    history(r.t + 1, robot, &mut next_frames);
                }
                vector.extend_from_slice(&ep.vectors[now * vlen..(now + 1) * vlen]);
                next_vector.extend_from_slice(&ep.vectors[next * vlen..(next + 1) * vlen]);
                bits(ep.masks[now], &mut mask);
                bits(ep.masks[next], &mut next_mask);
                let a = usize::from(ep.actions[now]);
                action.extend((0..N_SECTORS).map(|s| if s == a { 1.0 } else { 0.0 }));
                reward.push(ep.rewards[next]);
            }
            terminal.push(if r.t + 1 == ep.last_round && ep.done {
                1.0
            } else {
                0.0
            });
            duration.push(
                (0..n)
                    .map(|robot| ep.ticks[row(r.t + 1, robot)])
                    .max()
                    .unwrap_or(0) as f32,
            );
        }
        let dev = Device::Cpu;
        let (c, h, w) = spec.frame_dims;
        let frame_shape = vec![b, n, k, c, h, w];
        let (frames, next_frames) = if spec.uses_frames {
            (
                Some(Tensor::from_vec(frames, frame_shape.clone(), &dev)?),
                Some(Tensor::from_vec(next_frames, frame_shape, &dev)?),
            )
        } else {
            (None, None)
        };
        Ok(Batch {
            frames,
            next_frames,
            vector: Tensor::from_vec(vector, (b, n, vlen), &dev)?,
            next_vector: Tensor::from_vec(next_vector, (b, n, vlen), &dev)?,
            mask: Tensor::from_vec(mask, (b, n, N_SECTORS), &dev)?,
            next_mask: Tensor::from_vec(next_mask, (b, n, N_SECTORS), &dev)?,
            action: Tensor::from_vec(action, (b, n, N_SECTORS), &dev)?,
            reward: Tensor::from_vec(reward, (b, n), &dev)?,
            terminal: Tensor::from_vec(terminal, b, &dev)?,
            duration: Tensor::from_vec(duration, b, &dev)?,
        })
    }

    /// Writes a snapshot (bincode 2, standard config) that [`load`](Self::load) restores
    /// bit for bit. Writes to `path.tmp` first and renames, so a crash never leaves a
    /// half-written snapshot under `path`.
    pub fn save(&self, path: &Path) -> Result<(), ReplayError> {
        let tmp = path.with_extension("bin.tmp");
        {
            let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
            let header = (SNAPSHOT_MAGIC, SNAPSHOT_VERSION);
            let cfg = bincode::config::standard();
            bincode::encode_into_std_write(header, &mut w, cfg)?;
            bincode::encode_into_std_write(
                (&self.spec, self.capacity as u64, &self.episodes),
                &mut w,
                cfg,
            )?;
            w.flush()?;
        }
        std::fs::rename(&tmp, path)?;
        Ok(())
    }

    /// Reads a snapshot written by [`save`](Self::save), checking its layout. What the
    /// decoder may allocate is bounded by the file's size (see [`decode_bounded`]), so a
    /// corrupt length is an error, not an allocation of its size.
    pub fn load(path: &Path) -> Result<Self, ReplayError> {
        let file = std::fs::File::open(path)?;
        let file_len = file.metadata()?.len();
        let mut r = BufReader::new(file);
        let cfg = bincode::config::standard();
        let (magic, version): ([u8; 8], u32) = bincode::decode_from_std_read(&mut r, cfg)?;
        if magic != SNAPSHOT_MAGIC {
            return Err(ReplayError::Snapshot("not a replay snapshot".into()));
        }
        if version != SNAPSHOT_VERSION {
            return Err(ReplayError::Snapshot(format!(
                "snapshot version {version}, this build reads {SNAPSHOT_VERSION}"
            )));
        }
        let (spec, capacity, episodes): (ReplaySpec, u64, VecDeque<StoredEpisode>) =
            decode_bounded(&mut r, file_len)?;
        let mut len = 0;
        for ep in &episodes {
            let rounds = ep.stored_rounds();
            let n = spec.n_robots;
            let consistent = ep.round_offset <= ep.first_t
                && ep.first_t < ep.last_round
                && ep.frames.len() == rounds * n * spec.frame_len()
                && ep.vectors.len() == rounds * n * spec.vector_len
                && ep.masks.len() == rounds * n
                && ep.actions.len() == rounds * n
                && ep.rewards.len() == rounds * n
                && ep.ticks.len() == rounds * n;
            if !consistent {
                return Err(ReplayError::Snapshot(format!(
                    "episode {} does not match the snapshot's layout",
                    ep.episode
                )));
            }
            len += ep.transitions();
        }
        Ok(Self {
            spec,
            capacity: usize::try_from(capacity).unwrap_or(usize::MAX),
            episodes,
            len,
        })
    }
}

/// Decodes a `T` from `r` (bincode 2, standard config) with a limit on the bytes the
/// decoder may claim, read or allocate: the smallest power of 4 from 4 MiB up that is at
/// least 8 times `file_len` (integers take one to ten bytes in the file, eight in memory).
/// bincode takes its limit as a constant, hence the buckets.
fn decode_bounded<T: Decode<()>>(
    r: &mut impl std::io::Read,
    file_len: u64,
) -> Result<T, bincode::error::DecodeError> {
    let need = file_len.saturating_mul(8);
    let cfg = bincode::config::standard();
    macro_rules! bucket {
        ($($exp:literal),+) => {
            $(
                if need <= 1u64 << $exp {
                    return bincode::decode_from_std_read(r, cfg.with_limit::<{ 1usize << $exp }>());
                }
            )+
        };
    }
    bucket!(22, 24, 26, 28, 30, 32, 34, 36, 38, 40, 42);
    bincode::decode_from_std_read(r, cfg.with_limit::<{ 1usize << 44 }>())
}

#[cfg(test)]
mod tests;
