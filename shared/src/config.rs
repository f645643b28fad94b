//! The configuration of one run: what every process of the run reads at start-up.
//!
//! The launcher builds a [`RunConfig`] from the command line, validates it, writes it as
//! JSON into the run directory, and every role (world server, agents, trainer) reads the
//! same file, so the processes cannot disagree about a parameter.

use crate::sensor::SensorConfig;
use serde::{Deserialize, Serialize};

mod maps;

pub use maps::{EVAL_SEED_BASE, MapDistribution, MapDistributionParseError};

crate::choice_enum! {
    /// An exploration policy, selectable by name.
    pub enum PolicyKind {
        /// Random frontier: a uniformly random reachable frontier cell, kept until reached
        /// (as in the reference).
        Rf => "rf",
        /// Nearest frontier: the reachable frontier cell with the smallest path cost.
        Nf => "nf",
        /// The reference code's sector greedy: the sector whose frontier centroid is nearest,
        /// then the nearest frontier cell in it, kept until reached (as in the reference).
        NfSector => "nf-sector",
        /// Coordinated cost-utility (Burgard-style): information gain around a target,
        /// discounted near teammates' announced targets, minus path cost.
        Utility => "utility",
        /// Raw MADDPG baseline: an MLP over per-sector frontier distances and laser ranges.
        Maddpg => "maddpg",
        /// DME-DRL: CNN over the belief map, recurrent layer over the last frames, 8 sectors.
        DmeDrl => "dme-drl",
    }
}

impl PolicyKind {
    /// True for the policies that need a trained checkpoint.
    pub fn is_learned(self) -> bool {
        self.learned().is_some()
    }

    /// The learned policy this is, if it is one.
    pub fn learned(self) -> Option<LearnedKind> {
        match self {
            PolicyKind::Maddpg => Some(LearnedKind::Maddpg),
            PolicyKind::DmeDrl => Some(LearnedKind::DmeDrl),
            PolicyKind::Rf | PolicyKind::Nf | PolicyKind::NfSector | PolicyKind::Utility => None,
        }
    }
}

crate::choice_enum! {
    /// A learned policy: the subset of [`PolicyKind`] that has a network, a checkpoint and a
    /// trainer. One type for the command line (`dme train --policy`), the network
    /// configuration and the checkpoints, so the two can never disagree.
    pub enum LearnedKind {
        /// DME-DRL: CNN per frame, GRU over the last K frames, MLP head over 8 sectors.
        DmeDrl => "dme-drl",
        /// Raw MADDPG: an MLP over per-sector frontier distances and laser ranges.
        Maddpg => "maddpg",
    }
}

impl LearnedKind {
    /// The policy the robots run.
    pub fn policy(self) -> PolicyKind {
        match self {
            LearnedKind::DmeDrl => PolicyKind::DmeDrl,
            LearnedKind::Maddpg => PolicyKind::Maddpg,
        }
    }
}

crate::choice_enum! {
    /// Which newly sensed cells the area term (w1) of the training reward counts.
    pub enum Novelty {
        /// Cells new to the robot's own belief map, its own scans only (the paper's reward).
        Own => "own",
        /// Reachable free cells the robot sensed before any teammate did (ground truth from
        /// the world server, for the centralized training only; no policy observes it), so
        /// re-exploring what a teammate already covered earns nothing. Cells two robots
        /// sense in the same tick go to the lower-indexed one; walls and unreachable cells
        /// never count, so the same w1 weighs less than with `own`.
        Team => "team",
    }
}

// `choice_enum!` takes doc comments only on variants, so no `#[default]` there.
crate::choice_enum! {
    /// What carries a run's messages between its processes.
    pub enum TransportKind {
        /// Shared memory on one host (zero copy; the default).
        Iceoryx2 => "iceoryx2",
        /// Zenoh over TCP: processes on one host or on several (`--listen`, `dme agent
        /// --connect`).
        Zenoh => "zenoh",
    }
}

#[allow(clippy::derivable_impls)]
impl Default for TransportKind {
    fn default() -> Self {
        Self::Iceoryx2
    }
}

#[allow(clippy::derivable_impls)]
impl Default for Novelty {
    fn default() -> Self {
        Self::Own
    }
}

crate::choice_enum! {
    /// Communication model (design section 5).
    pub enum CommModel {
        /// No communication at all.
        Nc => "nc",
        /// Complete communication: maps within D2.
        Cc => "cc",
        /// Layered communication: maps within D1, positions within D2.
        Lc => "lc",
    }
}

crate::choice_enum! {
    /// How map messages are encoded.
    pub enum MapEncoding {
        /// The whole map, one byte per cell, every time (the paper's accounting).
        Full => "full",
        /// Only the cells changed since the last exchange with that peer, 2 bits per cell.
        Delta => "delta",
    }
}

crate::choice_enum! {
    /// When robots decide (design section 3).
    pub enum Schedule {
        /// Each robot decides whenever its own macro-action ends; the others keep moving.
        Async => "async",
        /// The paper's Algorithm 1: all robots decide together, then move until every robot's
        /// macro-action has ended; one round is one RL timestep.
        Rounds => "rounds",
    }
}

crate::choice_enum! {
    /// When the server calls on an agent.
    pub enum WakeMode {
        /// Only when something the agent committed to watch happens (its path ends, a watched
        /// cell changes, a peer message or a communication tick arrives). Results are
        /// identical to `every-tick`, only faster.
        Event => "event",
        /// Every tick, the plain lockstep protocol (for checking and benchmarking).
        EveryTick => "every-tick",
    }
}

crate::choice_enum! {
    /// Which cells a robot's planner may cross.
    pub enum PlanMode {
        /// Only cells known to be free.
        Known => "known",
        /// Unknown cells too (optimistic).
        Optimistic => "optimistic",
    }
}

/// What an episode is for (mirrors `msg::EpisodeMode` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunMode {
    /// Plain exploration: learned policies act greedily; nothing is recorded.
    Explore,
    /// Training: learned policies add exploration noise and publish trajectory segments.
    Train,
    /// Evaluation inside a training run: greedy, nothing recorded.
    Eval,
}

impl RunMode {
    /// The episode mode on the wire.
    pub fn episode_mode(self) -> crate::msg::EpisodeMode {
        match self {
            RunMode::Explore => crate::msg::EpisodeMode::Explore,
            RunMode::Train => crate::msg::EpisodeMode::Train,
            RunMode::Eval => crate::msg::EpisodeMode::Eval,
        }
    }
}

/// Reward weight per newly sensed cell, w1 (paper Table I; the reference code used 2e-5).
pub const DEFAULT_REWARD_AREA: f64 = 2e-4;
/// Reward weight per cell walked, w2 (paper Table I).
pub const DEFAULT_REWARD_DISTANCE: f64 = -1e-3;

/// A fault to inject, for tests of the failure handling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fault {
    /// The robot's first committed path jumps two cells.
    PathJump,
    /// The robot's first committed path steps into a wall.
    PathWall,
    /// The robot's process sends itself SIGKILL when woken at or after this tick.
    Crash(u64),
}

/// A fault injected into one robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultSpec {
    /// The robot that misbehaves.
    pub robot: crate::robot_id::RobotId,
    /// What it does.
    pub fault: Fault,
}

/// Everything one exploration run needs; the same object for every process of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Map spec (see `shared::map`).
    pub map: String,
    /// Number of robots.
    pub robots: u32,
    /// Exploration policy.
    pub policy: PolicyKind,
    /// Communication model.
    pub comm: CommModel,
    /// Map-exchange radius D1 in cells (LC).
    pub d1: f64,
    /// Position radius D2 in cells (LC), and map radius for CC.
    pub d2: f64,
    /// Map message encoding.
    pub map_encoding: MapEncoding,
    /// Decision schedule.
    pub schedule: Schedule,
    /// The run's seed: every random choice derives from it.
    pub seed: u64,
    /// Tick limit of the episode.
    pub max_ticks: u64,
    /// Round limit of the episode (rounds schedule only).
    pub max_rounds: u32,
    /// Sensor model.
    pub sensor: SensorConfig,
    /// Radio links are blocked by walls (line of sight).
    pub los: bool,
    /// Probability that a link is down at a tick (seeded).
    pub dropout: f64,
    /// Ticks between periodic exchanges (a robot also sends when it decides).
    pub comm_period: u32,
    /// Team coverage at which the episode ends.
    pub coverage_target: f64,
    /// When the server calls on agents.
    pub wake: WakeMode,
    /// Planner traversal mode.
    pub plan: PlanMode,
    /// Milliseconds the server waits for an agent before declaring it failed.
    pub agent_timeout_ms: u64,
    /// Microseconds a process polls for the next message before it blocks on the event (0:
    /// block at once). Polling spares the wake-up of an idle CPU, which costs about 40 us
    /// per hop on a VM, at the price of CPU time spent polling. Results are unchanged.
    #[serde(default)]
    pub spin_us: u32,
    /// What carries the run's messages (configurations written before it existed read as
    /// iceoryx2).
    #[serde(default)]
    pub transport: TransportKind,
    /// Zenoh only: the endpoint the world server listens on and robots connect to
    /// (`tcp/ADDR:PORT`).
    #[serde(default)]
    pub listen: Option<String>,
    /// Zenoh only: robots the launcher does not start; each joins from its own host with
    /// `dme agent --connect ENDPOINT --run-id ID --robot I`.
    #[serde(default)]
    pub remote_robots: Vec<u32>,
    /// Actor checkpoint for learned policies (a `.safetensors` file or a checkpoint dir).
    pub checkpoint: Option<String>,
    /// Where outputs go (`result.json`, `trajectory.csv`, `final.png`).
    pub out_dir: Option<String>,
    /// Write an animated GIF of the episode.
    pub gif: bool,
    /// Write only `result.json` (no trajectory CSV, no pictures): for batch evaluation.
    pub result_only: bool,
    /// Fault injection for tests.
    pub fault: Option<FaultSpec>,
    /// Episode index (training and evaluation run many episodes).
    pub episode: u32,
    /// What the episode is for.
    pub mode: RunMode,
    /// Learned policies: actor weights version to act with (0: the checkpoint file).
    pub weights_version: u32,
    /// Reward weight w1 per cell newly sensed (which cells count: `reward_novelty`).
    pub reward_area: f64,
    /// Which newly sensed cells the area term counts (configurations written before it
    /// existed read as the paper's `own`).
    #[serde(default)]
    pub reward_novelty: Novelty,
    /// Reward weight w2 per cell walked (negative).
    pub reward_distance: f64,
    /// Training: probability of acting with a uniformly random valid sector.
    pub epsilon: f64,
}

/// Default map radius D1 (cells), as the reference.
pub const DEFAULT_D1: f64 = 20.0;
/// Default position radius D2 (cells), as the reference.
pub const DEFAULT_D2: f64 = 60.0;
/// Shortest agent timeout accepted, milliseconds.
pub const MIN_AGENT_TIMEOUT_MS: u64 = 100;
/// Longest poll before blocking accepted, microseconds.
pub const MAX_SPIN_US: u32 = 100_000;
/// Default ticks between periodic exchanges.
pub const DEFAULT_COMM_PERIOD: u32 = 20;

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            map: crate::map::DEFAULT_MAP_SPEC.to_string(),
            robots: 3,
            policy: PolicyKind::Nf,
            comm: CommModel::Lc,
            d1: DEFAULT_D1,
            d2: DEFAULT_D2,
            map_encoding: MapEncoding::Full,
            schedule: Schedule::Async,
            seed: 1,
            max_ticks: 20_000,
            max_rounds: 100,
            sensor: SensorConfig::default(),
            los: false,
            dropout: 0.0,
            comm_period: DEFAULT_COMM_PERIOD,
            coverage_target: 0.95,
            wake: WakeMode::Event,
            plan: PlanMode::Known,
            agent_timeout_ms: 10_000,
            spin_us: 0,
            transport: TransportKind::Iceoryx2,
            listen: None,
            remote_robots: Vec::new(),
            checkpoint: None,
            out_dir: None,
            gif: false,
            result_only: false,
            fault: None,
            episode: 0,
            mode: RunMode::Explore,
            weights_version: 0,
            reward_area: DEFAULT_REWARD_AREA,
            reward_novelty: Novelty::Own,
            reward_distance: DEFAULT_REWARD_DISTANCE,
            epsilon: 0.0,
        }
    }
}

/// First map seed of the validation maps `dme train` selects checkpoints on: above every
/// training seed and disjoint from the held-out maps (`EVAL_SEED_BASE + k` for small `k`),
/// so picking the best checkpoint by them does not bias the evaluation.
pub const VALIDATION_SEED_BASE: u64 = 1_900_000;
/// The map distribution of the training recipe since round 5 (`dme train --maps`): three
/// families, sides of 100-500 cells, 0.05-0.2 m per cell, every realism knob. `dme eval
/// --suite validation` draws its maps from it.
pub const RECIPE_MAPS: &str =
    "office,house,hospital:1-100000:size=100-500:resolution=0.05-0.2:realism=1";
/// First map seed of `dme eval --suite validation`: validation seeds (above every training
/// seed, disjoint from the held-out maps) that no training run's own validation draws
/// (those start at [`VALIDATION_SEED_BASE`] and number `--eval-maps`).
pub const SELECTION_SEED_BASE: u64 = VALIDATION_SEED_BASE + MAX_EVAL_MAPS as u64;
/// Most validation maps a training run may have (`dme train --eval-maps`): its seeds stay
/// below [`SELECTION_SEED_BASE`].
pub const MAX_EVAL_MAPS: u32 = 10_000;
/// Generator families of the held-out maps, alternating with the map index.
pub const HELD_OUT_FAMILIES: [&str; 2] = ["office", "house"];

/// The spec of held-out generated map `k`: seeds from [`EVAL_SEED_BASE`] (never drawn in
/// training or validation), families alternating office, house.
pub fn held_out_spec(k: usize) -> String {
    let family = HELD_OUT_FAMILIES[k % HELD_OUT_FAMILIES.len()];
    format!("gen:{family}:seed={}", EVAL_SEED_BASE + k as u64)
}

/// Episode index base of evaluation episodes: evaluation map `k` always uses episode
/// `EVAL_EPISODE_BASE + k`, hence the same start poses in every evaluation and for the
/// baseline it is compared with.
pub const EVAL_EPISODE_BASE: u32 = 1 << 30;

/// What a `dme train` run does, read by the world server and the trainer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainPlan {
    /// Total training episodes (M).
    pub episodes: u32,
    /// First episode to play (> 0 when resuming).
    pub start_episode: u32,
    /// Training maps.
    pub train_maps: MapDistribution,
    /// Evaluate every this many training episodes (0: never).
    pub eval_every: u32,
    /// Held-out evaluation map specs (disjoint from the training distribution).
    pub eval_maps: Vec<String>,
    /// Start configurations per evaluation map: validation episode `j` plays map
    /// `eval_maps[j / eval_starts]` as episode `EVAL_EPISODE_BASE + j`.
    #[serde(default = "one_start")]
    pub eval_starts: u32,
    /// Round limit of the validation episodes (0: the run's); training episodes keep the
    /// paper's `T`, but a validation episode must be allowed to finish.
    #[serde(default)]
    pub eval_max_rounds: u32,
    /// The nearest-frontier baseline on each validation episode `j`: (distance in cells,
    /// ticks, reached 95 %), computed once by the launcher with the same start poses.
    pub eval_reference: Vec<(f64, u64, bool)>,
    /// Exploration probability at episode 0.
    pub epsilon_start: f64,
    /// Exploration probability after the decay.
    pub epsilon_end: f64,
    /// Episodes over which epsilon decays linearly.
    pub epsilon_decay_episodes: u32,
    /// Output directory (metrics, evaluations, checkpoints).
    pub out_dir: String,
    /// Write a checkpoint every this many episodes (and at the end).
    pub checkpoint_every: u32,
    /// Checkpoint to resume from.
    pub resume: Option<String>,
    /// The command line that started the run (recorded in checkpoints).
    pub command: String,
    /// The trainer joins from another host (`dme train --remote-trainer`): the launcher
    /// starts none, and only then does the server's plan accept a `dme trainer --connect`.
    #[serde(default)]
    pub remote_trainer: bool,
}

fn one_start() -> u32 {
    1
}

impl TrainPlan {
    /// Number of validation episodes in one evaluation round (maps x starts).
    pub fn eval_episodes(&self) -> usize {
        self.eval_maps.len() * self.eval_starts.max(1) as usize
    }

    /// The map spec of validation episode `j`.
    pub fn eval_spec(&self, j: usize) -> Option<&str> {
        self.eval_maps
            .get(j / self.eval_starts.max(1) as usize)
            .map(String::as_str)
    }

    /// The exploration probability of episode `episode`.
    pub fn epsilon(&self, episode: u32) -> f64 {
        if self.epsilon_decay_episodes == 0 {
            return self.epsilon_end;
        }
        let f = (f64::from(episode) / f64::from(self.epsilon_decay_episodes)).min(1.0);
        self.epsilon_start + f * (self.epsilon_end - self.epsilon_start)
    }

    /// The plan file of run `run_id`.
    pub fn path(run_id: &str) -> String {
        format!(
            "{}{}",
            crate::rundir::run_dir(run_id),
            crate::rundir::PLAN_FILE
        )
    }

    /// Reads a plan file.
    pub fn read(path: &str) -> Result<Self, ConfigFileError> {
        read_json(path)
    }

    /// Writes a plan file.
    pub fn write(&self, path: &str) -> Result<(), ConfigFileError> {
        write_json(self, path)
    }
}

/// The episodes one persistent episode service plays in a row on one set of processes
/// (world server plus one process per robot), in order.
///
/// The robot processes read the run's configuration once, at start-up, so every episode of a
/// service must have the same [`RunConfig::process_config`]: what may change from one
/// episode to the next is what only the world server uses (the map, the start configuration,
/// the limits, the link model, the outputs). The world server resets the world for each
/// episode and the robots reset their state at its first wake-up, so an episode played in a
/// service gives exactly the result it gives alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServicePlan {
    /// Every episode's full configuration.
    pub episodes: Vec<RunConfig>,
}

impl ServicePlan {
    /// The plan file of run `run_id`.
    pub fn path(run_id: &str) -> String {
        format!("{}episodes.json", crate::rundir::run_dir(run_id))
    }

    /// Reads a plan file.
    pub fn read(path: &str) -> Result<Self, ConfigFileError> {
        read_json(path)
    }

    /// Writes a plan file.
    pub fn write(&self, path: &str) -> Result<(), ConfigFileError> {
        write_json(self, path)
    }

    /// The directory of run `run_id` where the server reports each finished episode.
    pub fn done_dir(run_id: &str) -> String {
        format!("{}done/", crate::rundir::run_dir(run_id))
    }

    /// The report file of the episode at position `index` of the plan of run `run_id`.
    pub fn done_path(run_id: &str, index: usize) -> String {
        format!("{}{index}.json", Self::done_dir(run_id))
    }
}

/// What the world server reports about one episode of a [`ServicePlan`] once it is over (its
/// outputs, `result.json` included, are written before this report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeReport {
    /// Position in the plan.
    pub index: usize,
    /// Why the episode could not be played (bad map, no room for the robots, a transport
    /// failure), or `None` when it was played and its outputs were written.
    pub error: Option<String>,
    /// True if the service stops after this episode (a robot failed or the transport
    /// broke): the processes cannot be trusted with another episode.
    pub last: bool,
    /// When the server started preparing the episode, nanoseconds since the Unix epoch.
    pub started_unix_ns: u64,
    /// When its outputs were written, nanoseconds since the Unix epoch.
    pub finished_unix_ns: u64,
}

impl RunConfig {
    /// The part of this configuration the robot processes depend on. The fields only the
    /// world server reads per episode (map, episode index, limits, link model, sensor noise
    /// and outputs) are reset to their defaults, so two configurations with equal process
    /// configurations can share one set of processes ([`ServicePlan`]).
    pub fn process_config(&self) -> RunConfig {
        let defaults = RunConfig::default();
        RunConfig {
            map: defaults.map,
            comm: defaults.comm,
            d1: defaults.d1,
            d2: defaults.d2,
            max_ticks: defaults.max_ticks,
            max_rounds: defaults.max_rounds,
            los: defaults.los,
            dropout: defaults.dropout,
            coverage_target: defaults.coverage_target,
            out_dir: defaults.out_dir,
            gif: defaults.gif,
            result_only: defaults.result_only,
            episode: defaults.episode,
            weights_version: defaults.weights_version,
            epsilon: defaults.epsilon,
            ..self.clone()
        }
    }
}

/// A configuration that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// Robot count outside 1..=64.
    #[error("--robots {0} is out of range: a run holds 1 to {max} robots", max = crate::msg::MAX_ROBOTS)]
    Robots(u32),
    /// D1 larger than D2.
    #[error(
        "--d1 {d1} is larger than --d2 {d2}: maps are exchanged within D1 and positions within D2, so D1 <= D2"
    )]
    RadiiOrder {
        /// D1 in cells.
        d1: f64,
        /// D2 in cells.
        d2: f64,
    },
    /// A negative or non-finite radius.
    #[error("communication radii must be finite and >= 0 (got d1 {0}, d2 {1})")]
    Radius(f64, f64),
    /// Dropout outside [0, 1].
    #[error("--dropout {0} is not a probability in [0, 1]")]
    Dropout(f64),
    /// Zero communication period.
    #[error("--comm-period must be at least 1 tick")]
    CommPeriod,
    /// Zero sensor range.
    #[error("--sensor-range must be at least 1 cell")]
    SensorRange,
    /// Coverage target outside (0, 1].
    #[error("coverage target {0} is not in (0, 1]")]
    CoverageTarget(f64),
    /// Zero tick limit.
    #[error("--max-ticks must be at least 1")]
    MaxTicks,
    /// Zero round limit.
    #[error("--max-rounds must be at least 1")]
    MaxRounds,
    /// Agent timeout too short to ever get an answer.
    #[error("--agent-timeout-ms {0} is too short (at least {MIN_AGENT_TIMEOUT_MS} ms)")]
    AgentTimeout(u64),
    /// A poll before blocking longer than [`MAX_SPIN_US`].
    #[error("--spin-us {0}: at most {MAX_SPIN_US} microseconds")]
    Spin(u32),
    /// A fault for a robot that does not exist.
    #[error("fault injected into robot {0}, but the run has {1} robots")]
    FaultRobot(u32, u32),
    /// Zenoh options of a run over iceoryx2, a bad endpoint, or a remote robot the team
    /// does not have.
    #[error("{0}")]
    Transport(String),
}

/// Why a run configuration file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigFileError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a valid run configuration.
    #[error("{path}: not a valid run configuration: {source}")]
    Parse {
        /// The file.
        path: String,
        /// The parse error.
        source: serde_json::Error,
    },
}

/// Reads a JSON file into `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &str) -> Result<T, ConfigFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Io {
        path: path.to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ConfigFileError::Parse {
        path: path.to_string(),
        source,
    })
}

/// Writes `value` as pretty JSON.
pub fn write_json<T: Serialize>(value: &T, path: &str) -> Result<(), ConfigFileError> {
    let text = serde_json::to_string_pretty(value).map_err(|source| ConfigFileError::Parse {
        path: path.to_string(),
        source,
    })?;
    std::fs::write(path, text).map_err(|source| ConfigFileError::Io {
        path: path.to_string(),
        source,
    })
}

/// The configuration file of run `run_id`.
pub fn config_path(run_id: &str) -> String {
    format!("{}config.json", crate::rundir::run_dir(run_id))
}

impl RunConfig {
    /// Reads a configuration written by [`RunConfig::write`].
    pub fn read(path: &str) -> Result<Self, ConfigFileError> {
        read_json(path)
    }

    /// Writes this configuration as pretty JSON.
    pub fn write(&self, path: &str) -> Result<(), ConfigFileError> {
        write_json(self, path)
    }

    /// How long a process polls for its next message before it blocks (`spin_us`).
    pub fn spin(&self) -> std::time::Duration {
        std::time::Duration::from_micros(u64::from(self.spin_us))
    }

    /// Checks everything that can be checked without loading the map.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.robots == 0 || self.robots as usize > crate::msg::MAX_ROBOTS {
            return Err(ConfigError::Robots(self.robots));
        }
        if !(self.d1.is_finite() && self.d2.is_finite() && self.d1 >= 0.0 && self.d2 >= 0.0) {
            return Err(ConfigError::Radius(self.d1, self.d2));
        }
        if self.d1 > self.d2 {
            return Err(ConfigError::RadiiOrder {
                d1: self.d1,
                d2: self.d2,
            });
        }
        if !(0.0..=1.0).contains(&self.dropout) {
            return Err(ConfigError::Dropout(self.dropout));
        }
        if self.comm_period == 0 {
            return Err(ConfigError::CommPeriod);
        }
        if self.sensor.range == 0 {
            return Err(ConfigError::SensorRange);
        }
        if !(self.coverage_target > 0.0 && self.coverage_target <= 1.0) {
            return Err(ConfigError::CoverageTarget(self.coverage_target));
        }
        if self.max_ticks == 0 {
            return Err(ConfigError::MaxTicks);
        }
        if self.max_rounds == 0 {
            return Err(ConfigError::MaxRounds);
        }
        if self.agent_timeout_ms < MIN_AGENT_TIMEOUT_MS {
            return Err(ConfigError::AgentTimeout(self.agent_timeout_ms));
        }
        if self.spin_us > MAX_SPIN_US {
            return Err(ConfigError::Spin(self.spin_us));
        }
        if let Some(f) = self.fault
            && f.robot.get() >= self.robots
        {
            return Err(ConfigError::FaultRobot(f.robot.get(), self.robots));
        }
        self.validate_transport()
    }

    /// The transport options agree with each other and with the team.
    fn validate_transport(&self) -> Result<(), ConfigError> {
        let bad = |s: String| Err(ConfigError::Transport(s));
        if self.transport == TransportKind::Iceoryx2 {
            if self.listen.is_some() || !self.remote_robots.is_empty() {
                return bad("--listen and --remote-robots need --transport zenoh".into());
            }
            return Ok(());
        }
        if let Some(e) = &self.listen {
            crate::zlink::check_endpoint(e).or_else(|e| bad(format!("--listen: {e}")))?;
        } else if !self.remote_robots.is_empty() {
            return bad("--remote-robots needs --listen tcp/ADDR:PORT, an endpoint the remote robots can reach".into());
        }
        if self.agent_timeout_ms < crate::zlink::MIN_AGENT_TIMEOUT_MS {
            return bad(format!(
                "--agent-timeout-ms {}: a run over zenoh needs at least {} ms (a link takes {} ms to give up on a host that went away)",
                self.agent_timeout_ms,
                crate::zlink::MIN_AGENT_TIMEOUT_MS,
                crate::zlink::MIN_AGENT_TIMEOUT_MS - 1000,
            ));
        }
        if let Some(&r) = self.remote_robots.iter().find(|&&r| r >= self.robots) {
            return bad(format!(
                "--remote-robots {r}: the team has robots 0..{}",
                self.robots
            ));
        }
        Ok(())
    }

    /// The radius within which robots exchange maps under this config's model.
    pub fn map_radius(&self) -> Option<f64> {
        match self.comm {
            CommModel::Nc => None,
            CommModel::Cc => Some(self.d2),
            CommModel::Lc => Some(self.d1),
        }
    }

    /// The radius within which robots exchange positions only (LC).
    pub fn position_radius(&self) -> Option<f64> {
        match self.comm {
            CommModel::Lc => Some(self.d2),
            CommModel::Nc | CommModel::Cc => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::choice::Choice;

    /// The learned policies are exactly the policies with a `LearnedKind`, under the same
    /// names on the command line and in JSON.
    #[test]
    fn learned_kinds_are_the_learned_policies_under_the_same_names() {
        let mut learned = Vec::new();
        for &p in PolicyKind::ALL {
            if let Some(k) = p.learned() {
                assert_eq!(k.policy(), p);
                assert_eq!(k.name(), p.name());
                assert_eq!(
                    serde_json::to_string(&k).expect("json"),
                    serde_json::to_string(&p).expect("json")
                );
                learned.push(k);
            }
        }
        let mut all = LearnedKind::ALL.to_vec();
        all.sort_by_key(|k| k.name());
        learned.sort_by_key(|k| k.name());
        assert_eq!(learned, all);
        assert!(!PolicyKind::Nf.is_learned() && PolicyKind::DmeDrl.is_learned());
    }

    /// Every choice's JSON name is its command-line name, and each has a description.
    fn check_choice<
        T: Choice + serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    >() {
        for &c in T::ALL {
            let json = serde_json::to_string(&c).expect("json");
            assert_eq!(json, format!("\"{}\"", c.name()));
            let back: T = serde_json::from_str(&json).expect("parse");
            assert_eq!(back, c);
            assert_eq!(T::from_name(c.name()), Some(c));
            assert!(!c.about().is_empty(), "{} has no description", c.name());
        }
    }

    #[test]
    fn every_choice_has_one_name_in_json_and_on_the_command_line() {
        check_choice::<PolicyKind>();
        check_choice::<LearnedKind>();
        check_choice::<CommModel>();
        check_choice::<MapEncoding>();
        check_choice::<Schedule>();
        check_choice::<WakeMode>();
        check_choice::<PlanMode>();
        assert_eq!(PolicyKind::NfSector.name(), "nf-sector");
        assert_eq!(WakeMode::EveryTick.name(), "every-tick");
    }

    #[test]
    fn default_config_is_valid_and_round_trips_through_json() {
        let cfg = RunConfig::default();
        cfg.validate().expect("valid");
        let json = serde_json::to_string(&cfg).expect("serialises");
        let back: RunConfig = serde_json::from_str(&json).expect("parses");
        assert_eq!(back, cfg);
    }

    #[test]
    fn d1_larger_than_d2_is_rejected() {
        let cfg = RunConfig {
            d1: 70.0,
            ..RunConfig::default()
        };
        assert!(matches!(
            cfg.validate(),
            Err(ConfigError::RadiiOrder { .. })
        ));
    }

    #[test]
    fn robot_count_out_of_range_is_rejected() {
        for robots in [0, 65] {
            let cfg = RunConfig {
                robots,
                ..RunConfig::default()
            };
            assert_eq!(cfg.validate(), Err(ConfigError::Robots(robots)));
        }
    }

    #[test]
    fn spin_is_bounded_and_absent_from_older_configs_means_none() {
        let at_max = RunConfig {
            spin_us: MAX_SPIN_US,
            ..RunConfig::default()
        };
        assert_eq!(at_max.validate(), Ok(()));
        let over = RunConfig {
            spin_us: MAX_SPIN_US + 1,
            ..RunConfig::default()
        };
        assert_eq!(over.validate(), Err(ConfigError::Spin(MAX_SPIN_US + 1)));
        let mut json = serde_json::to_value(&at_max).expect("serialises");
        json.as_object_mut().expect("object").remove("spin_us");
        let back: RunConfig = serde_json::from_value(json).expect("parses");
        assert_eq!(back.spin_us, 0);
    }

    #[test]
    fn held_out_maps_alternate_families_from_the_evaluation_seed_base() {
        assert_eq!(held_out_spec(0), "gen:office:seed=1000000");
        assert_eq!(held_out_spec(1), "gen:house:seed=1000001");
        assert_eq!(held_out_spec(22), "gen:office:seed=1000022");
    }

    #[test]
    fn radii_follow_the_comm_model() {
        let mut cfg = RunConfig {
            comm: CommModel::Lc,
            ..RunConfig::default()
        };
        assert_eq!(
            (cfg.map_radius(), cfg.position_radius()),
            (Some(20.0), Some(60.0))
        );
        cfg.comm = CommModel::Cc;
        assert_eq!(
            (cfg.map_radius(), cfg.position_radius()),
            (Some(60.0), None)
        );
        cfg.comm = CommModel::Nc;
        assert_eq!((cfg.map_radius(), cfg.position_radius()), (None, None));
    }
}
