//! Wire types and service names: everything two processes of a run must agree on.
//!
//! Every payload that crosses iceoryx2 is a `#[repr(C)]`, heap-free `ZeroCopySend` header
//! plus a slice of plain words or bytes written in place into a loaned sample. The slice
//! layouts are documented on each header and encoded by the small codecs at the bottom of
//! this file (no serde on the hot path).
//!
//! Services of a run (all names are prefixed with `dme/<run-id>/`):
//!
//! | service            | pattern              | direction            |
//! |--------------------|----------------------|----------------------|
//! | `wake/<i>`         | pub/sub `[u32]` + [`WakeHeader`]   | server -> agent i |
//! | `wake-evt/<i>`     | event                | server -> agent i    |
//! | `intent/<i>`       | pub/sub `[u32]` + [`IntentHeader`] | agent i -> server |
//! | `reply-evt`        | event                | agents -> server     |
//! | `peer/<j>`         | pub/sub `[u8]` + [`PeerHeader`]    | agent i -> agent j |
//! | `peer-evt/<j>`     | event (unused by the lockstep protocol, kept for tools) | |
//! | `traj`             | pub/sub `[f32]` + [`TrajHeader`]   | agents -> trainer |
//! | `weights`          | pub/sub `[f32]` + [`WeightsHeader`]| trainer -> agents |
//! | `train-evt`        | event                | both ways (trainer)  |

use crate::grid::{Belief, Cell};
pub use crate::robot_id::RobotId;
use iceoryx2::prelude::ZeroCopySend;

/// Declares a set of flag bits carried in one `u32` message field: a distinct type per
/// field, so that a flag of one field cannot be tested on or written into another, and
/// `#[repr(C)]` over the `u32` so that it sits in a zero-copy header unchanged.
macro_rules! flag_set {
    (
        $(#[$meta:meta])*
        pub struct $ty:ident {
            $(
                $(#[doc = $doc:literal])*
                const $flag:ident = $bit:expr;
            )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, ZeroCopySend)]
        #[repr(C)]
        pub struct $ty {
            bits: u32,
        }

        impl $ty {
            $(
                $(#[doc = $doc])*
                pub const $flag: Self = Self { bits: $bit };
            )+
            /// No flag set.
            pub const NONE: Self = Self { bits: 0 };
            /// Every flag this type defines.
            pub const ALL: Self = Self { bits: 0 $(| $bit)+ };

            /// The set with the bits of `bits` this type defines (others are dropped).
            pub const fn from_bits_truncate(bits: u32) -> Self {
                Self { bits: bits & Self::ALL.bits }
            }

            /// The bits, as on the wire.
            pub const fn bits(self) -> u32 {
                self.bits
            }

            /// True if every flag of `other` is set.
            pub const fn contains(self, other: Self) -> bool {
                self.bits & other.bits == other.bits
            }

            /// True if no flag is set.
            pub const fn is_empty(self) -> bool {
                self.bits == 0
            }

            /// Sets the flags of `other`.
            pub fn insert(&mut self, other: Self) {
                self.bits |= other.bits;
            }

        }

        impl std::ops::BitOr for $ty {
            type Output = Self;

            fn bitor(self, other: Self) -> Self {
                Self { bits: self.bits | other.bits }
            }
        }

        impl std::ops::BitOrAssign for $ty {
            fn bitor_assign(&mut self, other: Self) {
                self.insert(other);
            }
        }
    };
}

/// Version of the wire layout; bumped whenever a header or slice layout changes. It is part
/// of every `type_name`, so processes of different builds refuse to talk to each other.
pub const WIRE_VERSION: u32 = 1;

/// Most robots a run can hold (the peer bit masks are `u64`).
pub const MAX_ROBOTS: usize = 64;

/// Prefix of every service name of the run `run_id`.
pub fn service_name(run_id: &str, suffix: &str) -> String {
    format!("dme/{run_id}/{suffix}")
}

/// Service-name suffixes, combined with [`service_name`] (and a robot index where noted).
pub mod services {
    /// Server -> agent i wake-ups with batched scans: `wake/<i>`.
    pub const WAKE: &str = "wake";
    /// Event that tells agent i a wake-up is waiting: `wake-evt/<i>`.
    pub const WAKE_EVENT: &str = "wake-evt";
    /// Agent i -> server commitments: `intent/<i>`.
    pub const INTENT: &str = "intent";
    /// Event that tells the server an intent is waiting.
    pub const REPLY_EVENT: &str = "reply-evt";
    /// Inbox of agent j for peer messages: `peer/<j>`.
    pub const PEER: &str = "peer";
    /// Trajectory segments, agents -> trainer.
    pub const TRAJ: &str = "traj";
    /// Versioned actor weights, trainer -> agents.
    pub const WEIGHTS: &str = "weights";
    /// Event that wakes the trainer (a segment arrived) or the agents (weights arrived).
    pub const TRAIN_EVENT: &str = "train-evt";
    /// Trainer -> server: a weights version is published (see `TrainReady`).
    pub const TRAIN_READY: &str = "train-ready";
    /// Event that wakes the server when the trainer is ready.
    pub const TRAIN_READY_EVENT: &str = "train-ready-evt";
    /// Server -> trainer: one summary per finished episode (see `EpisodeSummary`).
    pub const SUMMARY: &str = "summary";
}

/// The iceoryx2 file prefix of a run: only the prefix separates runs in `/dev/shm`.
pub fn iox_prefix(run_id: &str) -> String {
    format!("dme{run_id}_")
}

/// The kind of a wake-up the server sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum WakeKind {
    /// First wake-up of the episode: the payload starts with [`StartInfo`] words.
    Start = 0,
    /// An ordinary wake-up: something the agent asked to be woken for happened.
    Step = 1,
    /// Rounds schedule: every robot decides now.
    RoundStart = 2,
    /// The episode is over: reply with a final intent and wait for the next `Start`.
    End = 3,
    /// The run is over: exit.
    Shutdown = 4,
}

impl WakeKind {
    /// Decodes the `kind` field; `None` for a value no server writes.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(WakeKind::Start),
            1 => Some(WakeKind::Step),
            2 => Some(WakeKind::RoundStart),
            3 => Some(WakeKind::End),
            4 => Some(WakeKind::Shutdown),
            _ => None,
        }
    }
}

flag_set! {
    /// What a wake-up tells the agent besides its kind ([`WakeHeader::flags`]).
    pub struct WakeFlags {
        /// The server rejected the last step of the committed path (through a wall or a
        /// jump of more than one cell); the robot stopped and its path was dropped.
        const REJECTED = 1;
        /// This tick is a communication tick (`tick % comm_period == 0`).
        const COMM_DUE = 2;
        /// (On `End`) the episode ended in a terminal state (coverage target reached, or
        /// no robot has anything left to explore).
        const TERMINAL = 4;
    }
}

flag_set! {
    /// Why the server calls on an agent in the event wake mode (kept by the server for
    /// each robot between wake-ups; an agent is woken when any is set).
    pub struct WakeReasons {
        /// The robot reached the end of its committed path (or committed none).
        const ARRIVED = 1;
        /// The robot's own observation changed a cell it watches.
        const WATCH = 2;
        /// A peer sent it a message.
        const MESSAGE = 4;
        /// A communication tick with a link to a peer.
        const COMM = 8;
        /// The server rejected its step.
        const REJECTED = 16;
        /// Idle robot: its own observation changed its map.
        const CHANGED = 32;
    }
}

/// Header of a server -> agent wake-up.
///
/// Slice layout (`[u32]`): for `Start`, first the [`StartInfo`] words; then `n_records` tick
/// records, each `[tick, x, y, team_new, n_cells, cells...]` where a cell word is
/// `index << 2 | belief code` (the cells of the robot's own scan at that tick that differ from
/// what its own earlier scans reported) and `team_new` counts the reachable free cells of
/// that scan no robot of the team had sensed before (ground truth, for a training reward
/// only; no policy sees it); then `n_links` link records `[peer, dist_bits,
/// link_flags]` for the links at `tick` (see [`LinkFlags`]).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::WakeHeader.v4")]
#[repr(C)]
pub struct WakeHeader {
    /// Phase sequence number, strictly increasing over the episode (`2 * tick + phase`).
    pub seq: u64,
    /// The tick this wake-up belongs to.
    pub tick: u64,
    /// A [`WakeKind`] as `u32`.
    pub kind: u32,
    /// What else the wake-up says.
    pub flags: WakeFlags,
    /// Number of tick records in the slice.
    pub n_records: u32,
    /// Number of link records in the slice.
    pub n_links: u32,
}

flag_set! {
    /// What a link between two robots carries at a tick ([`Link::flags`]).
    pub struct LinkFlags {
        /// Maps may be exchanged over this link.
        const MAP = 1;
        /// Positions may be exchanged over this link.
        const POSITION = 2;
    }
}

/// Episode facts an agent may know: sent once, at the start of the slice of a `Start` wake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartInfo {
    /// Map width in cells.
    pub width: u32,
    /// Map height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution: f32,
    /// Number of robots in the team.
    pub n_robots: u32,
    /// Episode index (training runs many).
    pub episode: u32,
    /// What the episode is for.
    pub mode: EpisodeMode,
    /// Learned policies: the actor weights version to act with (0: the checkpoint).
    pub weights_version: u32,
    /// Training episodes: probability of a uniformly random valid action.
    pub epsilon: f32,
}

/// What an episode is for; learned policies act differently in each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EpisodeMode {
    /// Plain exploration: greedy actions, no trajectory segments.
    Explore = 0,
    /// Training: exploration noise, trajectory segments to the trainer.
    Train = 1,
    /// Evaluation during training: greedy actions, no trajectory segments.
    Eval = 2,
}

impl EpisodeMode {
    /// Decodes the `mode` word; `None` for a value no server writes.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(EpisodeMode::Explore),
            1 => Some(EpisodeMode::Train),
            2 => Some(EpisodeMode::Eval),
            _ => None,
        }
    }
}

impl StartInfo {
    /// Number of `u32` words this occupies in a slice.
    pub const WORDS: usize = 8;

    /// Appends the words.
    pub fn write(&self, out: &mut Vec<u32>) {
        out.extend_from_slice(&[
            self.width,
            self.height,
            self.resolution.to_bits(),
            self.n_robots,
            self.episode,
            self.mode as u32,
            self.weights_version,
            self.epsilon.to_bits(),
        ]);
    }

    /// Reads the words written by [`StartInfo::write`].
    pub fn read(words: &[u32]) -> Result<Self, WakeDecodeError> {
        let w = words.get(..Self::WORDS).ok_or(WakeDecodeError::Truncated)?;
        Ok(Self {
            width: w[0],
            height: w[1],
            resolution: f32::from_bits(w[2]),
            n_robots: w[3],
            episode: w[4],
            mode: EpisodeMode::from_u32(w[5]).ok_or(WakeDecodeError::UnknownMode(w[5]))?,
            weights_version: w[6],
            epsilon: f32::from_bits(w[7]),
        })
    }
}

/// Packs a scan cell for the wire.
pub const fn pack_cell(index: u32, state: Belief) -> u32 {
    (index << 2) | state.code() as u32
}

/// Unpacks a word written by [`pack_cell`].
pub const fn unpack_cell(word: u32) -> (u32, Belief) {
    (word >> 2, Belief::from_code((word & 3) as u8))
}

/// Words before a tick record's cells: tick, x, y, team_new, n_cells.
pub const RECORD_HEAD: usize = 5;

/// Most cells a packed cell word can address (30 bits).
pub const MAX_CELLS: usize = 1 << 30;

/// One tick of a robot's own observation, as decoded from a wake-up.
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord<'a> {
    /// The tick.
    pub tick: u32,
    /// The robot's pose at that tick (after moving).
    pub pose: Cell,
    /// Reachable free cells of this scan that no robot of the team had sensed before
    /// (ground truth from the server; only a training reward may use it).
    pub team_new: u32,
    /// Packed cell words (see [`unpack_cell`]).
    pub cells: &'a [u32],
}

/// A link from this robot to a peer at the wake-up's tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// The peer.
    pub peer: RobotId,
    /// Euclidean distance in cells.
    pub dist: f32,
    /// What the link carries.
    pub flags: LinkFlags,
}

/// Builds the slice of a wake-up; reused between wake-ups to avoid allocations.
#[derive(Debug, Default, Clone)]
pub struct WakeWriter {
    /// The words so far.
    pub words: Vec<u32>,
    /// Number of tick records written.
    pub n_records: u32,
    /// Number of links written.
    pub n_links: u32,
}

impl WakeWriter {
    /// Forgets everything written.
    pub fn clear(&mut self) {
        self.words.clear();
        self.n_records = 0;
        self.n_links = 0;
    }

    /// Appends one tick record (`team_new`: see [`TickRecord::team_new`]). Records must all
    /// come before the links.
    pub fn push_record(&mut self, tick: u32, pose: Cell, team_new: u32, cells: &[u32]) {
        debug_assert_eq!(self.n_links, 0, "records after links");
        self.words.extend_from_slice(&[
            tick,
            pose.x as u32,
            pose.y as u32,
            team_new,
            cells.len() as u32,
        ]);
        self.words.extend_from_slice(cells);
        self.n_records += 1;
    }

    /// Appends one link.
    pub fn push_link(&mut self, link: Link) {
        self.words
            .extend_from_slice(&[link.peer.get(), link.dist.to_bits(), link.flags.bits()]);
        self.n_links += 1;
    }
}

/// Why a wake-up slice could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WakeDecodeError {
    /// The slice ended before the header's counts were satisfied.
    #[error("wake-up slice truncated")]
    Truncated,
    /// The header's `kind` is no [`WakeKind`].
    #[error("unknown wake-up kind {0}")]
    UnknownKind(u32),
    /// The start information's episode mode is no [`EpisodeMode`].
    #[error("unknown episode mode {0}")]
    UnknownMode(u32),
}

/// A decoded wake-up slice, borrowing the words.
#[derive(Debug, Clone)]
pub struct WakeView<'a> {
    /// The wake-up's kind.
    pub kind: WakeKind,
    /// Episode facts (only in `Start` wake-ups).
    pub start: Option<StartInfo>,
    /// The tick records, in tick order.
    pub records: Vec<TickRecord<'a>>,
    /// The links at the wake-up's tick.
    pub links: Vec<Link>,
}

impl<'a> WakeView<'a> {
    /// Decodes `words` according to `header`.
    pub fn decode(header: &WakeHeader, words: &'a [u32]) -> Result<Self, WakeDecodeError> {
        let mut pos = 0usize;
        let kind =
            WakeKind::from_u32(header.kind).ok_or(WakeDecodeError::UnknownKind(header.kind))?;
        let start = if kind == WakeKind::Start {
            let info = StartInfo::read(words)?;
            pos += StartInfo::WORDS;
            Some(info)
        } else {
            None
        };
        // Capacities are bounded by what the words can hold (a record takes at least
        // RECORD_HEAD words, a link 3), not by the counts the header claims.
        let mut records =
            Vec::with_capacity((header.n_records as usize).min(words.len() / RECORD_HEAD));
        for _ in 0..header.n_records {
            let head = words
                .get(pos..pos + RECORD_HEAD)
                .ok_or(WakeDecodeError::Truncated)?;
            let n = head[4] as usize;
            let cells = words
                .get(pos + RECORD_HEAD..pos + RECORD_HEAD + n)
                .ok_or(WakeDecodeError::Truncated)?;
            records.push(TickRecord {
                tick: head[0],
                pose: Cell::new(head[1] as i32, head[2] as i32),
                team_new: head[3],
                cells,
            });
            pos += RECORD_HEAD + n;
        }
        let mut links = Vec::with_capacity((header.n_links as usize).min(words.len() / 3));
        for _ in 0..header.n_links {
            let l = words.get(pos..pos + 3).ok_or(WakeDecodeError::Truncated)?;
            links.push(Link {
                peer: RobotId::new(l[0]),
                dist: f32::from_bits(l[1]),
                flags: LinkFlags::from_bits_truncate(l[2]),
            });
            pos += 3;
        }
        Ok(Self {
            kind,
            start,
            records,
            links,
        })
    }
}

/// The kind of an agent -> server intent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum IntentKind {
    /// The agent's ports are up; sent once before the first wake-up.
    Hello = 0,
    /// The agent's commitment for the coming ticks.
    Commit = 1,
    /// Final statistics after an `End` wake-up.
    Bye = 2,
}

impl IntentKind {
    /// Decodes the `kind` field; `None` for a value no agent writes.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(IntentKind::Hello),
            1 => Some(IntentKind::Commit),
            2 => Some(IntentKind::Bye),
            _ => None,
        }
    }
}

flag_set! {
    /// The state an intent reports ([`IntentHeader::flags`]).
    pub struct IntentFlags {
        /// The robot has nothing to do (no reachable frontier); wake it when any of its
        /// own observations changes its map.
        const IDLE = 1;
        /// (Rounds schedule) this robot's macro-action has ended.
        const MACRO_DONE = 2;
        /// The robot took a new decision in this phase.
        const DECIDED = 4;
    }
}

/// Header of an agent -> server intent.
///
/// Slice layout (`[u32]`): `n_path` cell indices (the path still to walk, starting with the
/// next cell; the server moves the robot one cell per tick along it), then `n_watch` packed
/// cell words (see [`pack_cell`]): cells and the state the agent believes they have; the
/// server wakes the agent when one of its own observations changes one of them.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::IntentHeader.v1")]
#[repr(C)]
pub struct IntentHeader {
    /// The `seq` of the wake-up this answers (0 for `Hello`).
    pub seq: u64,
    /// The robot.
    pub robot: RobotId,
    /// An [`IntentKind`] as `u32`.
    pub kind: u32,
    /// The state the intent reports.
    pub flags: IntentFlags,
    /// Number of path cells in the slice.
    pub n_path: u32,
    /// Number of watch words in the slice.
    pub n_watch: u32,
    /// Process id of the agent (reported in the result).
    pub pid: u32,
    /// Bit j set: the agent sent a peer message to robot j in this phase.
    pub sent_mask: u64,
    /// Cumulative bytes of map messages sent (headers included).
    pub bytes_map: u64,
    /// Cumulative bytes of position messages sent (headers included).
    pub bytes_position: u64,
    /// Cumulative number of map messages sent.
    pub msgs_map: u32,
    /// Cumulative number of position messages sent.
    pub msgs_position: u32,
    /// Cumulative number of decisions taken.
    pub decisions: u32,
    /// Cumulative number of peer messages detected lost (sequence gaps).
    pub msgs_lost: u32,
    /// Current target, `x` (or -1 without target).
    pub target_x: i32,
    /// Current target, `y` (or -1 without target).
    pub target_y: i32,
}

/// The kind of a peer message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PeerKind {
    /// Pose and target only (the header); no slice.
    Position = 1,
    /// Pose, target and map cells in the slice.
    Map = 2,
}

/// How a map message's slice is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum MapCoding {
    /// One byte per cell, the whole map, row-major (the paper's accounting).
    Full = 0,
    /// Only the cells changed since the last exchange with that peer; see
    /// [`crate::mapcodec`].
    Delta = 1,
}

/// Header of a peer message (robot -> robot). Its size counts in the bytes sent.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::PeerHeader.v2")]
#[repr(C)]
pub struct PeerHeader {
    /// The sender's phase `seq` when it sent; receivers consume only messages with a `seq`
    /// smaller than the wake-up they are processing, which keeps runs deterministic.
    pub seq: u64,
    /// The sender.
    pub from: RobotId,
    /// The receiver.
    pub to: RobotId,
    /// A [`PeerKind`] as `u32`.
    pub kind: u32,
    /// A [`MapCoding`] as `u32` (map messages only).
    pub coding: u32,
    /// Per (sender, receiver) message counter, starting at 1; gaps reveal loss.
    pub msg_seq: u32,
    /// Sender pose `x`.
    pub pose_x: i32,
    /// Sender pose `y`.
    pub pose_y: i32,
    /// Sender's current target `x` (-1 without target).
    pub target_x: i32,
    /// Sender's current target `y` (-1 without target).
    pub target_y: i32,
    /// Sender's map width (map messages), so receivers can check it.
    pub width: u32,
    /// Sender's map height (map messages).
    pub height: u32,
    /// Episode the message belongs to (receivers drop messages of other episodes).
    pub episode: u32,
}

/// How a trajectory segment ends its episode (the `done` field of [`TrajHeader`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum StepEnd {
    /// An ordinary step: the episode goes on.
    Ongoing = 0,
    /// The final observation of an episode that reached its coverage target: terminal,
    /// no bootstrap after it.
    Terminal = 1,
    /// The final observation of an episode cut short by its round or tick limit:
    /// truncated, the value after it is bootstrapped.
    Truncated = 2,
}

impl StepEnd {
    /// Decodes the `done` field; `None` for a value no sender writes.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(StepEnd::Ongoing),
            1 => Some(StepEnd::Terminal),
            2 => Some(StepEnd::Truncated),
            _ => None,
        }
    }

    /// True for the final segment of an episode (terminal or truncated).
    pub fn is_final(self) -> bool {
        self != StepEnd::Ongoing
    }
}

/// Header of a trajectory segment (agent -> trainer); the `[f32]` slice holds the newest
/// frame (`frame_len` values, possibly 0) followed by the aux or raw vector (see the
/// robot-agent's observation module for both layouts).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::TrajHeader.v3")]
#[repr(C)]
pub struct TrajHeader {
    /// Episode index.
    pub episode: u32,
    /// Round index within the episode (one RL timestep).
    pub round: u32,
    /// The robot.
    pub robot: RobotId,
    /// Number of robots.
    pub n_robots: u32,
    /// The action taken (sector 0..8).
    pub action: u32,
    /// Bit k set: sector k had a reachable frontier when the action was taken.
    pub action_mask: u32,
    /// Reward earned by the previous action (reported with this observation).
    pub reward: f32,
    /// A [`StepEnd`] as `u32`: ongoing, terminal or truncated.
    pub done: u32,
    /// Version of the actor weights that chose the action.
    pub weights_version: u32,
    /// Number of `f32` in the slice.
    pub len: u32,
    /// Number of leading `f32` that are the frame.
    pub frame_len: u32,
    /// Ticks since the robot's previous decision (the duration of the previous action).
    pub ticks_prev: u32,
}

/// Header of a weights broadcast (trainer -> agents); the `[f32]` slice holds `sets`
/// copies of the actor's parameters flattened in sorted-name order: the online actor, then
/// (with `sets == 2`) the moving average that evaluation episodes use.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::WeightsHeader.v2")]
#[repr(C)]
pub struct WeightsHeader {
    /// Monotonic version, starting at 1.
    pub version: u32,
    /// Number of `f32` in one set.
    pub len: u32,
    /// Checksum of the parameter names and shapes, so a mismatched actor is refused.
    pub layout_hash: u64,
    /// Parameter sets in the slice: 1 (online) or 2 (online, then the moving average).
    pub sets: u32,
    /// Zero.
    pub reserved: u32,
}

/// Trainer -> server: weights `version` are published for episodes from `episode` on.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::TrainReady.v1")]
#[repr(C)]
pub struct TrainReady {
    /// Weights version now published.
    pub version: u32,
    /// First episode that may use it.
    pub episode: u32,
    /// 1 if the trainer is stopping (error or end).
    pub stopping: u32,
    /// Process id of the trainer.
    pub pid: u32,
}

/// Server -> trainer: what happened in one episode.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dme::EpisodeSummary.v1")]
#[repr(C)]
pub struct EpisodeSummary {
    /// Episode index (training) or evaluation index.
    pub episode: u32,
    /// An `EpisodeMode` as `u32`.
    pub mode: u32,
    /// Evaluation map index (eval episodes).
    pub eval_map: u32,
    /// Rounds played.
    pub rounds: u32,
    /// Ticks played.
    pub ticks: u64,
    /// Team coverage at the end.
    pub explored: f64,
    /// Total cells walked.
    pub distance_cells: f64,
    /// Total bytes sent peer to peer.
    pub bytes_total: u64,
    /// 1 if the coverage target was reached.
    pub reached: u32,
    /// Robots that failed.
    pub failed: u32,
    /// Weights version that acted.
    pub weights_version: u32,
    /// Seed of the map generator (training maps) or the eval map index.
    pub map_seed: u32,
}

const _: () = assert!(std::mem::size_of::<WakeHeader>() == 32);
const _: () = assert!(std::mem::size_of::<TrainReady>() == 16);
const _: () = assert!(std::mem::size_of::<EpisodeSummary>() == 64);
const _: () = assert!(std::mem::size_of::<IntentHeader>() == 80);
const _: () = assert!(std::mem::size_of::<PeerHeader>() == 56);
const _: () = assert!(std::mem::size_of::<TrajHeader>() == 48);
const _: () = assert!(std::mem::size_of::<WeightsHeader>() == 24);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_ends_decode_what_they_encode_and_nothing_else() {
        for e in [StepEnd::Ongoing, StepEnd::Terminal, StepEnd::Truncated] {
            assert_eq!(StepEnd::from_u32(e as u32), Some(e));
            assert_eq!(e.is_final(), e != StepEnd::Ongoing);
        }
        assert_eq!(StepEnd::from_u32(3), None);
        assert_eq!(StepEnd::from_u32(u32::MAX), None);
    }

    #[test]
    fn every_kind_and_mode_decodes_what_it_encodes() {
        for k in [
            WakeKind::Start,
            WakeKind::Step,
            WakeKind::RoundStart,
            WakeKind::End,
            WakeKind::Shutdown,
        ] {
            assert_eq!(WakeKind::from_u32(k as u32), Some(k));
        }
        for k in [IntentKind::Hello, IntentKind::Commit, IntentKind::Bye] {
            assert_eq!(IntentKind::from_u32(k as u32), Some(k));
        }
        for m in [EpisodeMode::Explore, EpisodeMode::Train, EpisodeMode::Eval] {
            assert_eq!(EpisodeMode::from_u32(m as u32), Some(m));
        }
    }

    #[test]
    fn names_separate_runs_and_services() {
        // Every service of a run is its own, and no run's prefix starts another's.
        assert_eq!(service_name("r1", services::WAKE), "dme/r1/wake");
        assert_ne!(service_name("r1", "a"), service_name("r1", "b"));
        assert_ne!(service_name("r1", "a"), service_name("r2", "a"));
        let (p1, p12) = (iox_prefix("r1"), iox_prefix("r12"));
        assert!(p1.contains("r1") && !p12.starts_with(&p1) && !p1.starts_with(&p12));
    }

    #[test]
    fn the_largest_cell_index_round_trips_through_a_cell_word() {
        let last = u32::try_from(MAX_CELLS - 1).expect("cell indices fit 30 bits");
        for b in [Belief::Unknown, Belief::Free, Belief::Occupied] {
            assert_eq!(unpack_cell(pack_cell(last, b)), (last, b));
        }
    }

    #[test]
    fn a_cleared_writer_starts_over_and_links_decode_in_order() {
        let mut w = WakeWriter::default();
        w.push_record(1, Cell::new(1, 1), 0, &[9]);
        w.clear();
        w.push_record(2, Cell::new(3, 4), 1, &[pack_cell(5, Belief::Free)]);
        for (peer, dist) in [(1, 2.5), (2, 7.0)] {
            w.push_link(Link {
                peer: RobotId::new(peer),
                dist,
                flags: LinkFlags::POSITION,
            });
        }
        let header = WakeHeader {
            kind: WakeKind::Step as u32,
            n_records: w.n_records,
            n_links: w.n_links,
            ..WakeHeader::default()
        };
        let view = WakeView::decode(&header, &w.words).expect("valid");
        assert_eq!(view.records.len(), 1);
        assert_eq!(
            (view.records[0].tick, view.records[0].pose),
            (2, Cell::new(3, 4))
        );
        let links: Vec<(u32, f32)> = view.links.iter().map(|l| (l.peer.get(), l.dist)).collect();
        assert_eq!(links, vec![(1, 2.5), (2, 7.0)]);
    }

    #[test]
    fn unknown_kinds_and_modes_are_refused_not_read_as_a_default() {
        let mut words = Vec::new();
        StartInfo {
            width: 4,
            height: 4,
            resolution: 0.1,
            n_robots: 1,
            episode: 0,
            mode: EpisodeMode::Eval,
            weights_version: 0,
            epsilon: 0.0,
        }
        .write(&mut words);
        let header = |kind| WakeHeader {
            kind,
            ..WakeHeader::default()
        };
        let view = WakeView::decode(&header(WakeKind::Start as u32), &words).expect("valid");
        assert_eq!(view.kind, WakeKind::Start);
        assert_eq!(view.start.map(|s| s.mode), Some(EpisodeMode::Eval));
        assert_eq!(
            WakeView::decode(&header(5), &words).map(|v| v.kind),
            Err(WakeDecodeError::UnknownKind(5))
        );
        words[5] = 3;
        assert_eq!(
            WakeView::decode(&header(WakeKind::Start as u32), &words).map(|v| v.kind),
            Err(WakeDecodeError::UnknownMode(3))
        );
        assert_eq!(IntentKind::from_u32(3), None);
        assert_eq!(
            IntentKind::from_u32(IntentKind::Bye as u32),
            Some(IntentKind::Bye)
        );
    }

    #[test]
    fn flag_sets_keep_their_own_bits() {
        let mut f = WakeFlags::NONE;
        assert!(f.is_empty());
        f |= WakeFlags::COMM_DUE;
        assert!(f.contains(WakeFlags::COMM_DUE) && !f.contains(WakeFlags::REJECTED));
        assert!(!f.contains(WakeFlags::COMM_DUE | WakeFlags::TERMINAL));
        assert_eq!(f.bits(), 2);
        assert_eq!(LinkFlags::from_bits_truncate(0xff), LinkFlags::ALL);
        assert_eq!(LinkFlags::ALL, LinkFlags::MAP | LinkFlags::POSITION);
        assert_eq!(WakeReasons::ALL.bits(), 63);
        assert_eq!(IntentFlags::ALL.bits(), 7);
    }

    #[test]
    fn wake_slice_round_trips() {
        let mut w = WakeWriter::default();
        let start = StartInfo {
            width: 200,
            height: 180,
            resolution: 0.05,
            n_robots: 3,
            episode: 7,
            mode: EpisodeMode::Train,
            weights_version: 2,
            epsilon: 0.25,
        };
        start.write(&mut w.words);
        w.push_record(1, Cell::new(5, 6), 7, &[pack_cell(10, Belief::Free)]);
        w.push_record(2, Cell::new(6, 6), 0, &[]);
        w.push_link(Link {
            peer: RobotId::new(2),
            dist: 12.5,
            flags: LinkFlags::MAP | LinkFlags::POSITION,
        });
        let header = WakeHeader {
            seq: 4,
            tick: 2,
            kind: WakeKind::Start as u32,
            flags: WakeFlags::COMM_DUE,
            n_records: w.n_records,
            n_links: w.n_links,
        };
        let view = WakeView::decode(&header, &w.words).expect("decodes");
        assert_eq!(view.start, Some(start));
        assert_eq!(view.records.len(), 2);
        assert_eq!(view.records[0].pose, Cell::new(5, 6));
        assert_eq!((view.records[0].team_new, view.records[1].team_new), (7, 0));
        assert_eq!(unpack_cell(view.records[0].cells[0]), (10, Belief::Free));
        assert_eq!(view.records[1].cells.len(), 0);
        assert_eq!(view.links[0].peer, RobotId::new(2));
        assert_eq!(view.links[0].dist, 12.5);
    }

    #[test]
    fn truncated_wake_slice_is_an_error() {
        let header = WakeHeader {
            n_records: 1,
            kind: WakeKind::Step as u32,
            ..Default::default()
        };
        assert_eq!(
            WakeView::decode(&header, &[1, 2]).err(),
            Some(WakeDecodeError::Truncated)
        );
        // A record head is five words (tick, x, y, team_new, n_cells).
        assert_eq!(
            WakeView::decode(&header, &[1, 2, 3, 0]).err(),
            Some(WakeDecodeError::Truncated)
        );
        assert!(WakeView::decode(&header, &[1, 2, 3, 0, 0]).is_ok());
    }

    #[test]
    fn packed_cells_round_trip() {
        for (i, b) in [
            (0, Belief::Unknown),
            (999_999, Belief::Occupied),
            (7, Belief::Free),
        ] {
            assert_eq!(unpack_cell(pack_cell(i, b)), (i, b));
        }
    }
}
