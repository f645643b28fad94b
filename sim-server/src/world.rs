//! The world: ground truth, true poses, the sensor model, the tick clock, the link table,
//! coverage and metrics.
//!
//! This module is pure: it talks to agents only through the [`Transport`] trait, so the same
//! tick loop runs over iceoryx2 (the `ipc` module) and in-process in tests.
//!
//! The tick protocol (design section 3). In tick `k` the world moves every live robot one
//! cell along the path it committed to, scans, computes the link table, and then calls on
//! the agents that have a reason to be woken (phase `seq = 2k`): their path ended, a cell
//! they watch changed, a peer sent them a message in the previous phase, the tick is a
//! communication tick and they have a link, or a step of theirs was rejected. With
//! [`WakeMode::EveryTick`] every live agent is woken every tick instead; the agents behave
//! identically either way because they only act on those same reasons. Rounds schedule: when
//! every live robot's macro-action has ended, a second phase `2k + 1` wakes everyone to
//! decide together.

use hdrhistogram::Histogram;
use rand_chacha::ChaCha8Rng;
use shared::config::{RunConfig, Schedule, WakeMode};
use shared::coverage::CoverageTracker;
use shared::grid::{Belief, BeliefGrid, Cell, Grid, Truth, step_allowed};
use shared::map::WorldMap;
use shared::metrics::{EndReason, EpisodeResult, MapInfo, Percentiles, RobotResult, Timing};
use shared::msg::{
    IntentFlags, IntentHeader, IntentKind, Link, LinkFlags, RobotId, StartInfo, WakeDecodeError,
    WakeFlags, WakeHeader, WakeKind, WakeReasons, WakeWriter, pack_cell, unpack_cell,
};
use shared::rng::{Stream, hash_unit, rng_for};
use shared::scan_skip::{Revealable, ScanSkip};
use shared::sensor::Sensor;
use std::collections::VecDeque;
use std::time::Instant;

/// A wake-up to deliver to one agent.
#[derive(Debug)]
pub struct Wake<'a> {
    /// Robot index.
    pub robot: usize,
    /// The header.
    pub header: WakeHeader,
    /// The slice (see [`WakeHeader`]).
    pub words: &'a [u32],
}

/// An agent's answer to a wake-up.
#[derive(Debug, Clone)]
pub struct Reply {
    /// The header.
    pub header: IntentHeader,
    /// The slice (see [`IntentHeader`]).
    pub words: Vec<u32>,
}

/// What came back from one woken agent.
#[derive(Debug, Clone)]
pub enum Answer {
    /// The agent answered.
    Reply(Reply),
    /// The agent did not answer in time or its process died.
    Failed,
}

/// How the world reaches its agents.
pub trait Transport {
    /// Delivers `wakes` and returns one answer per woken robot, in any order. A robot that
    /// does not answer is an [`Answer::Failed`]; an error means the transport itself broke.
    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError>;

    /// Robots whose process is known to have died since the last call (checked every
    /// tick, so a robot that dies while walking is not moved on after its death).
    fn failed(&mut self) -> Vec<usize> {
        Vec::new()
    }
}

/// Why an exchange with the robots failed (the transport broke; the run cannot go on).
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A wake-up could not be handed to a robot (`step` says which step of the hand-over).
    #[error("{step} robot {robot}: {reason}")]
    Deliver {
        /// What failed: loaning, sending or notifying.
        step: &'static str,
        /// The robot.
        robot: usize,
        /// The transport's own error, as text.
        reason: String,
    },
    /// The robots' answers could not be awaited or received.
    #[error("{step}: {reason}")]
    Receive {
        /// What failed: waiting or receiving.
        step: &'static str,
        /// The transport's own error, as text.
        reason: String,
    },
    /// A wake-up did not decode (transports that decode in process).
    #[error("decoding a wake-up: {0}")]
    Decode(#[from] WakeDecodeError),
}

/// Why the world could not be set up.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WorldSetupError {
    /// More robots than distinct reachable free cells.
    #[error("the map {map} has {cells} reachable free cells, too few to place {robots} robots")]
    TooManyRobots {
        /// Map name.
        map: String,
        /// Reachable free cells.
        cells: usize,
        /// Robots requested.
        robots: u32,
    },
}

// Reasons to wake an agent (bit set).

/// Capture a GIF frame every this many ticks (doubled when there are too many frames).
const GIF_FIRST_INTERVAL: u64 = 4;
/// Most GIF frames kept.
const GIF_MAX_FRAMES: usize = 240;

/// The cells an agent asked to be woken for, with the states it believes they have: one
/// byte per map cell, so a scan checks each changed cell in constant time.
#[derive(Debug)]
struct WatchList {
    /// Per cell, [`WatchList::NONE`] or the belief code the agent holds.
    state: Vec<u8>,
    /// The watched cells (to clear them).
    cells: Vec<u32>,
}

impl WatchList {
    const NONE: u8 = u8::MAX;

    fn new(n_cells: usize) -> Self {
        Self {
            state: vec![Self::NONE; n_cells],
            cells: Vec::new(),
        }
    }

    fn clear(&mut self) {
        for &idx in &self.cells {
            self.state[idx as usize] = Self::NONE;
        }
        self.cells.clear();
    }

    /// Watches `idx`, believed to be `b` (indices outside the map are ignored).
    fn insert(&mut self, idx: u32, b: Belief) {
        if let Some(slot) = self.state.get_mut(idx as usize) {
            if *slot == Self::NONE {
                self.cells.push(idx);
            }
            *slot = b.code();
        }
    }

    /// Records that `idx` is now `b`; true if it is watched and the agent believed
    /// otherwise.
    fn observe(&mut self, idx: u32, b: Belief) -> bool {
        match self.state.get_mut(idx as usize) {
            Some(slot) if *slot != Self::NONE && *slot != b.code() => {
                *slot = b.code();
                true
            }
            _ => false,
        }
    }
}

#[derive(Debug)]
struct Robot {
    pose: Cell,
    start: Cell,
    heading: f64,
    path: VecDeque<Cell>,
    watch: WatchList,
    idle: bool,
    macro_done: bool,
    /// What this robot's own scans have reported, cell by cell.
    own: BeliefGrid,
    /// What its scans have covered, to skip those that would report nothing (with a sensor
    /// that [repeats exactly](Sensor::repeats_exactly) only).
    skip: Option<ScanSkip>,
    batch: WakeWriter,
    reasons: WakeReasons,
    distance: f64,
    /// Steps taken (each counts 1).
    moves: u64,
    alive: bool,
    failed_at: Option<u64>,
    rejected: u64,
    last: IntentHeader,
    noise_rng: ChaCha8Rng,
    trail: Vec<Cell>,
}

/// One animation frame: the team's known map and the robots' poses at a tick.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The tick.
    pub tick: u64,
    /// Team belief at that tick.
    pub team: BeliefGrid,
    /// Robot poses.
    pub poses: Vec<Cell>,
}

/// Everything the outputs need after an episode.
#[derive(Debug)]
pub struct EpisodeOutputs {
    /// The metrics.
    pub result: EpisodeResult,
    /// Per robot, the cell at every tick from 0 to the end.
    pub trails: Vec<Vec<Cell>>,
    /// Team coverage after every tick.
    pub coverage: Vec<f64>,
    /// What the team knows at the end.
    pub team: BeliefGrid,
    /// Animation frames (empty unless asked for).
    pub frames: Vec<Frame>,
    /// Scans skipped because they could not report anything (a sensor that repeats
    /// exactly; see `shared::scan_skip`).
    pub scans_skipped: u64,
}

/// The world of one episode.
pub struct World {
    map: WorldMap,
    cfg: RunConfig,
    sensor: Sensor,
    /// The revealable cells of the map (with a sensor that repeats exactly).
    revealable: Option<Revealable>,
    robots: Vec<Robot>,
    coverage: CoverageTracker,
    team: BeliefGrid,
    tick: u64,
    round: u32,
    scan_buf: Vec<(u32, Belief)>,
    changed_buf: Vec<u32>,
    links: Vec<Vec<Link>>,
    writers: Vec<WakeWriter>,
    answers: Vec<(usize, Answer)>,
    rtt: Histogram<u64>,
    phases: u64,
    /// Scans skipped because they could not report anything.
    scans_skipped: u64,
    coverage_log: Vec<f64>,
    frames: Vec<Frame>,
    gif_interval: u64,
    idle_ticks: u64,
    /// A robot decided or sent a message in this tick's phases.
    activity: bool,
    /// The episode ended in a terminal state (set before the End phase).
    terminal: bool,
    /// This process's share of the episode's Rerun recording, if it is logged.
    recorder: Option<viz::Recorder>,
}

impl World {
    /// Sets up an episode: places the robots (seeded) and takes the first scans.
    pub fn new(map: WorldMap, cfg: RunConfig) -> Result<Self, WorldSetupError> {
        let n = cfg.robots as usize;
        if map.n_reachable < n {
            return Err(WorldSetupError::TooManyRobots {
                map: map.name.clone(),
                cells: map.n_reachable,
                robots: cfg.robots,
            });
        }
        let starts = start_poses(&map, &cfg);
        let (w, h) = (map.truth.width(), map.truth.height());
        let sensor = Sensor::new(cfg.sensor);
        let revealable = sensor
            .repeats_exactly()
            .then(|| Revealable::new(&map.truth));
        let robots = starts
            .iter()
            .enumerate()
            .map(|(i, &start)| Robot {
                pose: start,
                start,
                heading: 0.0,
                path: VecDeque::new(),
                watch: WatchList::new(w as usize * h as usize),
                idle: false,
                macro_done: false,
                own: Grid::new(w, h, Belief::Unknown),
                skip: revealable.as_ref().map(Revealable::robot),
                batch: WakeWriter::default(),
                reasons: WakeReasons::NONE,
                distance: 0.0,
                moves: 0,
                alive: true,
                failed_at: None,
                rejected: 0,
                last: IntentHeader::default(),
                noise_rng: rng_for(cfg.seed, Stream::SensorNoise, i as u64),
                trail: vec![start],
            })
            .collect();
        let rtt = Histogram::new_with_bounds(1, 60_000_000_000, 3)
            .expect("static histogram bounds are valid");
        let coverage = CoverageTracker::new(&map.reachable, n);
        Ok(Self {
            sensor,
            revealable,
            team: Grid::new(w, h, Belief::Unknown),
            coverage,
            robots,
            tick: 0,
            round: 0,
            scan_buf: Vec::new(),
            changed_buf: Vec::new(),
            links: vec![Vec::new(); n],
            writers: vec![WakeWriter::default(); n],
            answers: Vec::new(),
            rtt,
            phases: 0,
            scans_skipped: 0,
            coverage_log: Vec::new(),
            frames: Vec::new(),
            gif_interval: GIF_FIRST_INTERVAL,
            idle_ticks: 0,
            activity: false,
            terminal: false,
            recorder: None,
            map,
            cfg,
        })
    }

    /// The robots' start cells.
    pub fn starts(&self) -> Vec<Cell> {
        self.robots.iter().map(|r| r.start).collect()
    }

    /// Runs the episode to its end over `transport`.
    pub fn run(mut self, transport: &mut dyn Transport) -> anyhow::Result<EpisodeOutputs> {
        let started = Instant::now();
        for i in 0..self.robots.len() {
            self.sense(i, true);
        }
        self.coverage_log.push(self.coverage.team_fraction());
        self.compute_links();
        self.capture_frame();
        self.record_start();
        let all: Vec<usize> = (0..self.robots.len()).collect();
        self.phase(transport, &all, 0, WakeKind::Start)?;
        let end = loop {
            if let Some(reason) = self.end_reason() {
                break reason;
            }
            self.tick += 1;
            for i in transport.failed() {
                self.fail(i);
            }
            for i in 0..self.robots.len() {
                if self.robots[i].alive {
                    self.advance(i);
                }
            }
            self.coverage_log.push(self.coverage.team_fraction());
            self.compute_links();
            self.capture_frame();
            self.record_tick();
            // The moves of this tick may have finished the episode: end before anyone
            // decides or talks again.
            if let Some(reason) = self.end_reason() {
                break reason;
            }
            self.activity = false;
            let woken: Vec<usize> = (0..self.robots.len())
                .filter(|&i| self.should_wake(i))
                .collect();
            if !woken.is_empty() {
                self.phase(transport, &woken, 0, WakeKind::Step)?;
            }
            if self.cfg.schedule == Schedule::Rounds && self.round_over() {
                self.round += 1;
                if self.round >= self.cfg.max_rounds {
                    break EndReason::RoundLimit;
                }
                let live: Vec<usize> = self.live();
                self.phase(transport, &live, 1, WakeKind::RoundStart)?;
                if self.robots.iter().filter(|r| r.alive).all(|r| r.idle) {
                    // Everyone decided with everything merged and nobody has a frontier.
                    break EndReason::Stalled;
                }
            }
            let busy = self.activity || self.robots.iter().any(|r| r.alive && !r.idle);
            self.idle_ticks = if busy { 0 } else { self.idle_ticks + 1 };
        };
        // Reaching the coverage target, or a state in which no robot can ever gain anything
        // again, is terminal for learning; a tick or round limit only truncates.
        self.terminal = matches!(end, EndReason::Coverage | EndReason::Stalled);
        let live = self.live();
        // The End phase gets the next tick's first sequence number, above every earlier one.
        self.phase(transport, &live, 2, WakeKind::End)?;
        let wall = started.elapsed().as_secs_f64();
        self.record_end();
        Ok(self.finish(end, wall))
    }

    fn live(&self) -> Vec<usize> {
        (0..self.robots.len())
            .filter(|&i| self.robots[i].alive)
            .collect()
    }

    fn end_reason(&self) -> Option<EndReason> {
        if self.robots.iter().all(|r| !r.alive) {
            return Some(EndReason::AllFailed);
        }
        if self.coverage.team_fraction() >= self.cfg.coverage_target {
            return Some(EndReason::Coverage);
        }
        if self.tick >= self.cfg.max_ticks {
            return Some(EndReason::TickLimit);
        }
        // For two communication periods no robot had a path, decided or sent anything:
        // nothing can change any more.
        if self.idle_ticks > 2 * u64::from(self.cfg.comm_period) {
            return Some(EndReason::Stalled);
        }
        None
    }

    fn round_over(&self) -> bool {
        self.robots
            .iter()
            .filter(|r| r.alive)
            .all(|r| r.macro_done || r.idle)
    }

    /// Moves robot `i` one cell along its path and scans.
    fn advance(&mut self, i: usize) {
        let truth = &self.map.truth;
        let r = &mut self.robots[i];
        let mut moved = false;
        if let Some(next) = r.path.pop_front() {
            let free = |c: Cell| truth.get(c) == Some(Truth::Free);
            if step_allowed(r.pose, next, free) {
                if next != r.pose {
                    r.distance += r.pose.step_length(next);
                    r.moves += 1;
                    r.heading = f64::from(-(next.y - r.pose.y)).atan2(f64::from(next.x - r.pose.x));
                    r.pose = next;
                    moved = true;
                }
                if r.path.is_empty() && !r.idle {
                    r.reasons |= WakeReasons::ARRIVED;
                }
            } else {
                r.rejected += 1;
                r.path.clear();
                r.reasons |= WakeReasons::REJECTED;
            }
        }
        r.trail.push(r.pose);
        let rescan = moved || self.cfg.sensor.noise_std > 0.0;
        self.sense(i, rescan);
    }

    /// Scans robot `i` (if `scan`) and appends its tick record when anything is new.
    fn sense(&mut self, i: usize, scan: bool) {
        self.changed_buf.clear();
        let mut team_new = 0;
        let range = self.sensor.config().range;
        let r = &mut self.robots[i];
        let skip = scan
            && match (&mut r.skip, &self.revealable) {
                (Some(s), Some(rev)) => s.skip(rev, r.pose, range),
                _ => false,
            };
        self.scans_skipped += u64::from(skip);
        if scan && !skip {
            self.scan_buf.clear();
            // Only what differs from the robot's own earlier reports matters: the record
            // for the agent, the team map, the watch list and coverage (a cell reported
            // free before was counted then). Beams that can only cross blocks whose
            // revealable cells the robot has all been told pass over them.
            let news = match (&r.skip, &self.revealable) {
                (Some(s), Some(rev)) => s.news(rev),
                _ => None,
            };
            self.sensor.scan_changes_skipping(
                &self.map.truth,
                r.pose,
                r.heading,
                &mut r.noise_rng,
                r.own.cells_mut(),
                &mut self.scan_buf,
                news,
            );
            for &(idx, b) in &self.scan_buf {
                self.changed_buf.push(pack_cell(idx, b));
                self.team[idx as usize] = b;
                if r.watch.observe(idx, b) {
                    r.reasons |= WakeReasons::WATCH;
                }
            }
            team_new = self.coverage.observe(i, &self.scan_buf).team;
            if let (Some(s), Some(rev)) = (&mut r.skip, &self.revealable) {
                s.observe(rev, &self.scan_buf);
            }
            if r.idle && !self.changed_buf.is_empty() {
                r.reasons |= WakeReasons::CHANGED;
            }
        }
        let r = &mut self.robots[i];
        let moved = r.trail.len() < 2 || r.trail[r.trail.len() - 2] != r.pose;
        if moved || !self.changed_buf.is_empty() {
            r.batch
                .push_record(self.tick as u32, r.pose, team_new as u32, &self.changed_buf);
        }
    }

    fn compute_links(&mut self) {
        for l in &mut self.links {
            l.clear();
        }
        let map_r = self.cfg.map_radius();
        let pos_r = self.cfg.position_radius();
        if map_r.is_none() && pos_r.is_none() {
            return;
        }
        let n = self.robots.len();
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (&self.robots[i], &self.robots[j]);
                if !a.alive || !b.alive {
                    continue;
                }
                let d = a.pose.dist(b.pose);
                let mut flags = LinkFlags::NONE;
                if map_r.is_some_and(|r| d <= r) {
                    flags |= LinkFlags::MAP | LinkFlags::POSITION;
                } else if pos_r.is_some_and(|r| d <= r) {
                    flags |= LinkFlags::POSITION;
                }
                if flags.is_empty() {
                    continue;
                }
                if self.cfg.los && !line_of_sight(&self.map.truth, a.pose, b.pose) {
                    continue;
                }
                if self.cfg.dropout > 0.0
                    && hash_unit(
                        self.cfg.seed,
                        Stream::Dropout,
                        self.tick,
                        i as u64,
                        j as u64,
                    ) < self.cfg.dropout
                {
                    continue;
                }
                let dist = d as f32;
                self.links[i].push(Link {
                    peer: RobotId::from_index(j),
                    dist,
                    flags,
                });
                self.links[j].push(Link {
                    peer: RobotId::from_index(i),
                    dist,
                    flags,
                });
            }
        }
        for l in &mut self.links {
            l.sort_by_key(|l| l.peer);
        }
    }

    fn comm_due(&self) -> bool {
        self.tick.is_multiple_of(u64::from(self.cfg.comm_period))
    }

    fn should_wake(&mut self, i: usize) -> bool {
        let comm = self.comm_due() && !self.links[i].is_empty();
        let r = &mut self.robots[i];
        if !r.alive {
            return false;
        }
        if comm {
            r.reasons |= WakeReasons::COMM;
        }
        !r.reasons.is_empty() || self.cfg.wake == WakeMode::EveryTick
    }

    /// One phase: wake `robots`, collect their answers, apply them.
    fn phase(
        &mut self,
        transport: &mut dyn Transport,
        robots: &[usize],
        sub: u64,
        kind: WakeKind,
    ) -> anyhow::Result<()> {
        let seq = 2 * self.tick + sub;
        let comm_due = self.comm_due();
        let mut headers = Vec::with_capacity(robots.len());
        for &i in robots {
            let w = &mut self.writers[i];
            w.clear();
            if kind == WakeKind::Start {
                StartInfo {
                    width: self.map.truth.width(),
                    height: self.map.truth.height(),
                    resolution: self.map.resolution as f32,
                    n_robots: self.cfg.robots,
                    episode: self.cfg.episode,
                    mode: self.cfg.mode.episode_mode(),
                    weights_version: self.cfg.weights_version,
                    epsilon: self.cfg.epsilon as f32,
                }
                .write(&mut w.words);
            }
            let r = &mut self.robots[i];
            w.words.extend_from_slice(&r.batch.words);
            w.n_records = r.batch.n_records;
            r.batch.clear();
            for &l in &self.links[i] {
                w.push_link(l);
            }
            let mut flags = WakeFlags::NONE;
            if r.reasons.contains(WakeReasons::REJECTED) {
                flags |= WakeFlags::REJECTED;
            }
            if comm_due {
                flags |= WakeFlags::COMM_DUE;
            }
            if kind == WakeKind::End && self.terminal {
                flags |= WakeFlags::TERMINAL;
            }
            r.reasons = WakeReasons::NONE;
            headers.push(WakeHeader {
                seq,
                tick: self.tick,
                kind: kind as u32,
                flags,
                n_records: w.n_records,
                n_links: w.n_links,
            });
        }
        let wakes: Vec<Wake<'_>> = robots
            .iter()
            .zip(headers)
            .map(|(&robot, header)| Wake {
                robot,
                header,
                words: &self.writers[robot].words,
            })
            .collect();
        let t0 = Instant::now();
        self.answers.clear();
        transport.exchange(&wakes, &mut self.answers)?;
        self.rtt
            .saturating_record(t0.elapsed().as_nanos().max(1) as u64);
        self.phases += 1;
        let answers = std::mem::take(&mut self.answers);
        for (i, answer) in &answers {
            match answer {
                Answer::Reply(reply) => {
                    let prev = self.robots[*i].last;
                    self.apply(*i, reply);
                    self.record_reply(*i, &prev, reply);
                }
                Answer::Failed => self.fail(*i),
            }
        }
        self.answers = answers;
        Ok(())
    }

    fn fail(&mut self, i: usize) {
        let r = &mut self.robots[i];
        if r.alive {
            r.alive = false;
            r.failed_at = Some(self.tick);
            r.path.clear();
            r.watch.clear();
        }
    }

    fn apply(&mut self, i: usize, reply: &Reply) {
        let h = reply.header;
        let n_cells = self.map.truth.len();
        {
            let r = &mut self.robots[i];
            r.last = h;
            if IntentKind::from_u32(h.kind) != Some(IntentKind::Commit) {
                return;
            }
            let n_path = h.n_path as usize;
            let n_watch = h.n_watch as usize;
            let words = &reply.words;
            r.path.clear();
            r.watch.clear();
            let w = self.map.truth.width() as usize;
            for &idx in words.iter().take(n_path) {
                // Out-of-grid indices become an impossible jump, rejected when stepped on.
                let idx = idx as usize;
                let cell = if idx < n_cells {
                    Cell::new((idx % w) as i32, (idx / w) as i32)
                } else {
                    Cell::new(-1, -1)
                };
                r.path.push_back(cell);
            }
            for &word in words.iter().skip(n_path).take(n_watch) {
                let (idx, b) = unpack_cell(word);
                r.watch.insert(idx, b);
            }
            r.idle = h.flags.contains(IntentFlags::IDLE);
            r.macro_done = h.flags.contains(IntentFlags::MACRO_DONE);
            if r.path.is_empty() && !r.idle && !r.macro_done {
                // A commitment without a path that is neither idle nor done would never be
                // woken again; call on the agent next tick.
                r.reasons |= WakeReasons::ARRIVED;
            }
        }
        if h.sent_mask != 0 || h.flags.contains(IntentFlags::DECIDED) {
            self.activity = true;
        }
        let mut mask = h.sent_mask;
        while mask != 0 {
            let j = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if let Some(peer) = self.robots.get_mut(j) {
                peer.reasons |= WakeReasons::MESSAGE;
            }
        }
    }

    fn capture_frame(&mut self) {
        if !self.cfg.gif || !self.tick.is_multiple_of(self.gif_interval) {
            return;
        }
        self.frames.push(Frame {
            tick: self.tick,
            team: self.team.clone(),
            poses: self.robots.iter().map(|r| r.pose).collect(),
        });
        if self.frames.len() > GIF_MAX_FRAMES {
            let mut k = 0;
            self.frames.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.gif_interval *= 2;
        }
    }

    fn finish(mut self, end: EndReason, wall: f64) -> EpisodeOutputs {
        if self.cfg.gif {
            self.gif_interval = 1;
            self.capture_frame();
        }
        let res = self.map.resolution;
        let per_robot: Vec<RobotResult> = self
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| RobotResult {
                robot: RobotId::from_index(i),
                start: [r.start.x, r.start.y],
                distance_cells: r.distance,
                moves: r.moves,
                decisions: u64::from(r.last.decisions),
                bytes_map: r.last.bytes_map,
                bytes_position: r.last.bytes_position,
                sensed_free: self.coverage.robot_known_free(i),
                rejected_steps: r.rejected,
                msgs_lost: u64::from(r.last.msgs_lost),
                failed: !r.alive,
                failed_at_tick: r.failed_at,
            })
            .collect();
        let distance_cells: f64 = per_robot.iter().map(|r| r.distance_cells).sum();
        let bytes_map: u64 = per_robot.iter().map(|r| r.bytes_map).sum();
        let bytes_position: u64 = per_robot.iter().map(|r| r.bytes_position).sum();
        let rtt = percentiles(&self.rtt);
        let explored = self.coverage.team_fraction();
        let result = EpisodeResult {
            explored_fraction: explored,
            ticks: self.tick,
            reached_95: explored >= self.cfg.coverage_target,
            end_reason: end,
            distance_cells,
            distance_m: distance_cells * res,
            per_robot_distance: per_robot.iter().map(|r| r.distance_cells).collect(),
            moves: per_robot.iter().map(|r| r.moves).sum(),
            bytes_map,
            bytes_position,
            bytes_total: bytes_map + bytes_position,
            messages_map: self.robots.iter().map(|r| u64::from(r.last.msgs_map)).sum(),
            messages_position: self
                .robots
                .iter()
                .map(|r| u64::from(r.last.msgs_position))
                .sum(),
            overlap: self.coverage.overlap(),
            decisions: per_robot.iter().map(|r| r.decisions).sum(),
            rounds: self.round,
            failed_robots: per_robot
                .iter()
                .filter(|r| r.failed)
                .map(|r| r.robot)
                .collect(),
            rejected_intents: per_robot.iter().map(|r| r.rejected_steps).sum(),
            wake_phases: self.phases,
            map: MapInfo {
                name: self.map.name.clone(),
                width: self.map.truth.width(),
                height: self.map.truth.height(),
                resolution: res,
                reachable_cells: self.map.n_reachable,
            },
            config: self.cfg.clone(),
            timing: Timing {
                wall_time_s: wall,
                launcher_wall_time_s: 0.0,
                rtt_us: rtt,
                ticks_per_second: if wall > 0.0 {
                    self.tick as f64 / wall
                } else {
                    0.0
                },
                batch: None,
            },
            pids: shared::metrics::Pids {
                launcher: 0,
                server: std::process::id(),
                agents: self.robots.iter().map(|r| r.last.pid).collect(),
                trainer: None,
            },
            per_robot,
        };
        EpisodeOutputs {
            result,
            trails: self.robots.into_iter().map(|r| r.trail).collect(),
            coverage: self.coverage_log,
            team: self.team,
            frames: self.frames,
            scans_skipped: self.scans_skipped,
        }
    }

    /// Whether this world keeps any state for skipping scans.
    #[cfg(test)]
    fn may_skip_scans(&self) -> bool {
        self.revealable.is_some() || self.robots.iter().any(|r| r.skip.is_some())
    }

    /// Scans every time a robot moves, as if the sensor never repeated exactly (tests
    /// compare this against the skipping world).
    #[cfg(test)]
    fn without_scan_skip(mut self) -> Self {
        self.revealable = None;
        for r in &mut self.robots {
            r.skip = None;
        }
        self
    }

    /// Records the pid an agent announced in its `Hello`.
    pub fn set_pid(&mut self, robot: usize, pid: u32) {
        if let Some(r) = self.robots.get_mut(robot) {
            r.last.pid = pid;
        }
    }
}

fn percentiles(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    let us = |ns: u64| ns as f64 / 1e3;
    Percentiles {
        count: h.len(),
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        mean: h.mean() / 1e3,
    }
}

/// Distinct start cells for the robots, drawn uniformly from the reachable free cells.
fn start_poses(map: &WorldMap, cfg: &RunConfig) -> Vec<Cell> {
    use rand::seq::index::sample;
    let candidates: Vec<Cell> = map
        .reachable
        .iter()
        .filter(|&(_, r)| r)
        .map(|(c, _)| c)
        .collect();
    let mut rng = rng_for(cfg.seed, Stream::StartPoses, u64::from(cfg.episode));
    sample(&mut rng, candidates.len(), cfg.robots as usize)
        .into_iter()
        .map(|k| candidates[k])
        .collect()
}

/// True if the straight segment between the two cell centres crosses no occupied cell, as
/// sampled at half-cell steps along it (a segment grazing the shared corner of two walls
/// can slip through).
pub fn line_of_sight(truth: &Grid<Truth>, a: Cell, b: Cell) -> bool {
    let steps = (a.x - b.x).abs().max((a.y - b.y).abs()) * 2;
    if steps == 0 {
        return true;
    }
    (0..=steps).all(|s| {
        let t = f64::from(s) / f64::from(steps);
        let x = f64::from(a.x) + t * f64::from(b.x - a.x);
        let y = f64::from(a.y) + t * f64::from(b.y - a.y);
        let c = Cell::new(x.round() as i32, y.round() as i32);
        truth.get(c) == Some(Truth::Free)
    })
}

mod record;

#[cfg(test)]
mod tests;

#[cfg(test)]
mod fuzz_tests;
