//! Result types: one JSON object per episode, with the metric names of design section 7.
//!
//! Everything that depends on the machine's timing (wall time, round-trip percentiles,
//! ticks per second) lives under [`EpisodeResult::timing`] and the process ids under
//! [`EpisodeResult::pids`]; the rest is a pure function of (map, config, seed).

use crate::config::RunConfig;
use serde::{Deserialize, Serialize};

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndReason {
    /// The team reached the coverage target.
    Coverage,
    /// The tick limit was hit.
    TickLimit,
    /// The round limit was hit (rounds schedule).
    RoundLimit,
    /// No robot had anything left to do (no reachable frontier) and nothing changed.
    Stalled,
    /// Every robot failed.
    AllFailed,
}

/// Latency percentiles in microseconds, from an hdrhistogram.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Number of samples.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// Machine-dependent measurements of a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the episode (server side, first wake-up to end), seconds.
    pub wall_time_s: f64,
    /// Wall time of the whole launcher run (process start to exit), seconds.
    pub launcher_wall_time_s: f64,
    /// Server-side round trip of each wake-up phase (wake-ups published to last intent
    /// received), microseconds.
    pub rtt_us: Percentiles,
    /// Ticks simulated per second of episode wall time.
    pub ticks_per_second: f64,
    /// For an episode played in a batch by a persistent episode service: where it stood in
    /// the batch. `None` for a run of its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<BatchTiming>,
}

/// The timing of one episode of a batch played by a persistent episode service (one world
/// server and one process per robot for many episodes).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BatchTiming {
    /// Position of the episode in the batch (0-based).
    pub index: usize,
    /// Episodes in the batch.
    pub episodes: usize,
    /// Seconds from the launcher starting the batch's processes to this episode's end.
    pub since_start_s: f64,
    /// Seconds from the previous episode's end (for the first: from the launcher starting
    /// the processes, so start-up is included) to this episode's end: the episode's share
    /// of the batch's wall time.
    pub share_s: f64,
    /// Times the processes were started for this batch so far (more than once after a
    /// robot failure ended a service early).
    pub starts: u32,
}

/// Process ids of the run's roles.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Pids {
    /// The launcher (`dme`).
    pub launcher: u32,
    /// The world server.
    pub server: u32,
    /// One per robot, by robot index.
    pub agents: Vec<u32>,
    /// The trainer, when training.
    pub trainer: Option<u32>,
}

/// Facts about the map explored.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MapInfo {
    /// Map name or spec.
    pub name: String,
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution: f64,
    /// Free cells reachable from the start area (the coverage denominator).
    pub reachable_cells: usize,
}

/// Per-robot results.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotResult {
    /// The robot.
    pub robot: crate::robot_id::RobotId,
    /// Start cell `[x, y]`.
    pub start: [i32; 2],
    /// Cells walked (diagonal steps count sqrt(2)).
    pub distance_cells: f64,
    /// Steps taken, each counting 1 whether orthogonal or diagonal: the reference code's
    /// distance (`len(path)` summed over its A* paths).
    #[serde(default)]
    pub moves: u64,
    /// Decisions taken.
    pub decisions: u64,
    /// Bytes of map messages sent.
    pub bytes_map: u64,
    /// Bytes of position messages sent.
    pub bytes_position: u64,
    /// Reachable free cells this robot sensed itself.
    pub sensed_free: usize,
    /// Steps the server rejected (through a wall or a jump).
    pub rejected_steps: u64,
    /// Peer messages to this robot detected lost.
    pub msgs_lost: u64,
    /// True if the robot failed (crashed or stopped answering).
    pub failed: bool,
    /// Tick at which it was declared failed.
    pub failed_at_tick: Option<u64>,
}

/// The result of one episode (design section 7 names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Fraction of reachable free cells the team sensed.
    pub explored_fraction: f64,
    /// Ticks until the coverage target or the limit.
    pub ticks: u64,
    /// True if the coverage target (95 % by default) was reached.
    pub reached_95: bool,
    /// Why the episode ended.
    pub end_reason: EndReason,
    /// Sum over robots of cells walked.
    pub distance_cells: f64,
    /// Sum over robots of metres walked.
    pub distance_m: f64,
    /// Per-robot cells walked, by robot index.
    pub per_robot_distance: Vec<f64>,
    /// Sum over robots of steps taken, diagonal or not (see [`RobotResult::moves`]).
    #[serde(default)]
    pub moves: u64,
    /// Bytes of map messages sent (headers included).
    pub bytes_map: u64,
    /// Bytes of position messages sent (headers included).
    pub bytes_position: u64,
    /// All bytes sent peer to peer.
    pub bytes_total: u64,
    /// Number of map messages sent.
    pub messages_map: u64,
    /// Number of position messages sent.
    pub messages_position: u64,
    /// Sum of per-robot sensed free cells / team sensed free cells - 1.
    pub overlap: f64,
    /// Decisions taken by all robots.
    pub decisions: u64,
    /// Rounds played (rounds schedule; 0 otherwise).
    pub rounds: u32,
    /// Robots that failed, by index.
    pub failed_robots: Vec<crate::robot_id::RobotId>,
    /// Steps the server rejected.
    pub rejected_intents: u64,
    /// Wake-up phases (server round trips).
    pub wake_phases: u64,
    /// Per-robot details.
    pub per_robot: Vec<RobotResult>,
    /// The map.
    pub map: MapInfo,
    /// The configuration of the run.
    pub config: RunConfig,
    /// Machine-dependent measurements.
    pub timing: Timing,
    /// Process ids.
    pub pids: Pids,
}

impl EpisodeResult {
    /// Megabytes (1e6 bytes) sent in total.
    pub fn mb_total(&self) -> f64 {
        self.bytes_total as f64 / 1e6
    }
}
