//! The robot's mind: its belief map, its commitment (target and path), the decision rule
//! and the layered communication, as a pure state machine.
//!
//! [`Agent::handle_wake`] takes one wake-up from the world server plus the peer messages that
//! arrived, and returns the commitment to send back and the peer messages to send. It does no
//! I/O, so the same code runs in the robot process (over iceoryx2, see `ipc`) and in tests.
//!
//! Decision rule (the same whether the server wakes the agent every tick or only on events):
//! the robot decides at the episode start, at a round start (rounds schedule), after a
//! rejected step, and, in the async schedule, when its target is reached, stops being a
//! frontier, or its path becomes blocked, and when it is idle and its map changed. In the
//! rounds schedule the macro-action ends when the path is walked or blocked (the paper's
//! Algorithm 1 moves along the whole path), and the robot waits for the next round. A policy
//! that commits to its target (`rf` and `nf-sector`, as the reference's baselines) ignores
//! whether the target is still a frontier: when its path is blocked it plans a new path to the same
//! target, and only a reached or unreachable target ends the commitment. Each commitment
//! carries a watch list (the target and its 4-neighbours unless the policy commits to it,
//! and the path cells, with their current states), so the server knows when to call again.
//!
//! The frontier set is kept up to date from the cells each scan record and map merge
//! changes (see `shared::frontier::FrontierSet`), never extracted from the whole map.
//!
//! Communication: when the robot decides, it sends to each linked peer a map message (if the
//! link allows maps) or a position message (if it allows positions); on communication ticks
//! it sends too, but periodic sends go at most once per communication period and peer, so
//! the bytes sent do not grow with the tick rate (design section 5). Messages carry the sender's phase number and are consumed only by a later
//! phase, in (phase, sender) order, which keeps runs deterministic.

use crate::policy::{
    Choice, CostUtility, DecisionCtx, DecisionView, EpisodeStart, NearestFrontier, Policy,
    RandomFrontier, Scratch, SectorGreedy, StepOut, Teammate, shortest_path,
};
use rand_chacha::ChaCha8Rng;
use shared::config::{Fault, MapEncoding, Novelty, PlanMode, PolicyKind, RunConfig, Schedule};
use shared::frontier::FrontierSet;
use shared::grid::{Belief, BeliefGrid, Cell, Grid};
use shared::mapcodec::{
    MapDecodeError, decode_delta, encode_delta, encode_full, fill_unknown_full,
};
use shared::msg::{
    EpisodeMode, IntentFlags, IntentHeader, IntentKind, LinkFlags, MapCoding, PeerHeader, PeerKind,
    RobotId, StartInfo, StepEnd, WakeFlags, WakeHeader, WakeKind, WakeView, pack_cell,
};
use shared::plan::{DistanceField, Planner, Reachable, Traversal};
use shared::rng::{Stream, rng_for};
use std::collections::VecDeque;

/// A peer message as received (an owned copy of the iceoryx2 sample).
#[derive(Debug, Clone)]
pub struct PeerMsg {
    /// The header.
    pub header: PeerHeader,
    /// The encoded map (empty for position messages).
    pub payload: Vec<u8>,
}

/// A commitment to send to the server.
#[derive(Debug, Clone, Default)]
pub struct Commit {
    /// The header.
    pub header: IntentHeader,
    /// Path cell indices then packed watch words.
    pub words: Vec<u32>,
}

/// Cumulative statistics of one agent in one episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AgentStats {
    /// Decisions taken.
    pub decisions: u32,
    /// Bytes of map messages sent (headers included).
    pub bytes_map: u64,
    /// Bytes of position messages sent (headers included).
    pub bytes_position: u64,
    /// Map messages sent.
    pub msgs_map: u32,
    /// Position messages sent.
    pub msgs_position: u32,
    /// Messages detected lost (sequence gaps).
    pub msgs_lost: u32,
    /// Messages that could not be decoded.
    pub msgs_bad: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct PeerState {
    mate: Teammate,
    /// Cells changed at a phase `>= sent_upto` have not been sent to this peer yet.
    sent_upto: u64,
    /// Next message counter to use towards this peer.
    next_out: u32,
    /// Last message counter received from this peer.
    last_in: u32,
    /// Tick of the last message sent to this peer.
    last_sent_tick: Option<u64>,
}

/// What the agent decided in one phase, for observers (the trainer hook, tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionRecord {
    /// The tick.
    pub tick: u64,
    /// The choice, or `None` when the robot went idle.
    pub choice: Option<Choice>,
}

/// One robot's agent state.
pub struct Agent {
    robot: RobotId,
    cfg: RunConfig,
    n_robots: usize,
    belief: BeliefGrid,
    /// Phase at which each cell last changed in this robot's belief.
    stamp: Vec<u64>,
    /// Who made each cell's last change: 0 this robot's own scan, `j + 1` a map from robot
    /// `j` (delta messages do not send a peer's own cells back to it).
    source: Vec<u8>,
    pose: Cell,
    path: VecDeque<Cell>,
    target: Option<Cell>,
    idle: bool,
    macro_done: bool,
    dirty: bool,
    policy: Box<dyn Policy>,
    rng: ChaCha8Rng,
    field: DistanceField,
    /// The cells reachable from the robot, grown as cells become passable.
    reach: Reachable,
    /// True if `reach` is up to date with `belief`.
    reach_fresh: bool,
    planner: Planner,
    /// The frontier cells of `belief`, kept up to date from `changed`.
    frontiers: FrontierSet,
    /// Cells of `belief` changed since the frontier set was last updated.
    changed: Vec<u32>,
    candidates: Vec<Cell>,
    peers: Vec<PeerState>,
    teammates: Vec<Teammate>,
    stash: Vec<PeerMsg>,
    stats: AgentStats,
    fault_pending: bool,
    tick: u64,
    /// Tick of the episode's latest decision (for the duration of an action).
    last_decision_tick: Option<u64>,
    pid: u32,
    last_decision: Option<DecisionRecord>,
    mode: EpisodeMode,
    episode: u32,
    weights_version: u32,
    /// Cells this robot's own scans revealed since its last decision.
    new_cells: u64,
    /// Reachable free cells this robot sensed first in the team since the last reward
    /// (the server's count; the reward's area term with `Novelty::Team`).
    team_new_cells: u64,
    /// Cells walked since the last decision.
    walked: f64,
    /// Decisions taken in this episode (the round index in the rounds schedule).
    round: u32,
    traj: Option<TrajStep>,
}

/// One trajectory segment for the trainer: what the robot saw and did at a decision, and
/// the reward its previous action earned.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajStep {
    /// Episode index.
    pub episode: u32,
    /// Decision index within the episode (the round in the rounds schedule).
    pub round: u32,
    /// The observation and action.
    pub step: StepOut,
    /// Reward earned by the previous action (w1 * new cells + w2 * cells walked).
    pub reward_prev: f32,
    /// Ticks the previous action lasted (since the previous decision; 0 at the first).
    pub ticks_prev: u32,
    /// Whether this is the episode's final observation, and how it ended.
    pub done: StepEnd,
    /// Weights version that acted.
    pub weights_version: u32,
}

/// The classic policy for `kind`; `None` for the learned ones, which the caller supplies.
pub fn classic_policy(kind: PolicyKind) -> Option<Box<dyn Policy>> {
    match kind {
        PolicyKind::Rf => Some(Box::new(RandomFrontier)),
        PolicyKind::Nf => Some(Box::new(NearestFrontier)),
        PolicyKind::NfSector => Some(Box::new(SectorGreedy)),
        PolicyKind::Utility => Some(Box::new(CostUtility::default())),
        PolicyKind::Maddpg | PolicyKind::DmeDrl => None,
    }
}

impl Agent {
    /// The robot this agent drives.
    pub fn robot(&self) -> RobotId {
        self.robot
    }

    /// The team size.
    pub fn n_robots(&self) -> usize {
        self.n_robots
    }

    /// An agent for robot `robot` of a run configured by `cfg`, deciding with `policy`.
    pub fn new(robot: RobotId, cfg: RunConfig, policy: Box<dyn Policy>) -> Self {
        let n_robots = cfg.robots as usize;
        Self {
            robot,
            rng: rng_for(cfg.seed, Stream::Policy, u64::from(robot.get())),
            fault_pending: cfg.fault.is_some_and(|f| f.robot == robot),
            n_robots,
            belief: Grid::new(0, 0, Belief::Unknown),
            stamp: Vec::new(),
            source: Vec::new(),
            pose: Cell::default(),
            path: VecDeque::new(),
            target: None,
            idle: false,
            macro_done: false,
            dirty: false,
            policy,
            field: DistanceField::default(),
            reach: Reachable::new(),
            reach_fresh: false,
            planner: Planner::new(),
            frontiers: FrontierSet::default(),
            changed: Vec::new(),
            candidates: Vec::new(),
            peers: vec![PeerState::default(); n_robots],
            teammates: vec![Teammate::default(); n_robots],
            stash: Vec::new(),
            stats: AgentStats::default(),
            tick: 0,
            last_decision_tick: None,
            pid: std::process::id(),
            last_decision: None,
            mode: EpisodeMode::Explore,
            episode: 0,
            weights_version: 0,
            new_cells: 0,
            team_new_cells: 0,
            walked: 0.0,
            round: 0,
            traj: None,
            cfg,
        }
    }

    /// This robot's belief map.
    pub fn belief(&self) -> &BeliefGrid {
        &self.belief
    }

    /// This robot's cell.
    pub fn pose(&self) -> Cell {
        self.pose
    }

    /// Statistics so far.
    pub fn stats(&self) -> AgentStats {
        self.stats
    }

    /// What the robot heard of each teammate.
    pub fn teammates(&self) -> &[Teammate] {
        &self.teammates
    }

    /// The decision taken in the last phase, if any.
    pub fn last_decision(&self) -> Option<DecisionRecord> {
        self.last_decision
    }

    /// The remaining committed path.
    pub fn path(&self) -> impl Iterator<Item = &Cell> {
        self.path.iter()
    }

    /// The frontier cells of the belief map, as of the last wake-up.
    pub fn frontier_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.frontiers.iter()
    }

    /// The policy.
    pub fn policy(&self) -> &dyn Policy {
        self.policy.as_ref()
    }

    /// Replaces the decision policy.
    pub fn set_policy(&mut self, policy: Box<dyn Policy>) {
        self.policy = policy;
    }

    /// The policy (learned policies get new weights between episodes).
    pub fn policy_mut(&mut self) -> &mut dyn Policy {
        self.policy.as_mut()
    }

    /// The weights version the current episode must act with (0: whatever is loaded).
    pub fn weights_version(&self) -> u32 {
        self.weights_version
    }

    /// The run configuration.
    pub fn config(&self) -> &RunConfig {
        &self.cfg
    }

    fn reset(&mut self, start: &StartInfo) {
        let (width, height, episode) = (start.width, start.height, start.episode);
        self.mode = start.mode;
        self.episode = episode;
        self.weights_version = start.weights_version;
        self.new_cells = 0;
        self.team_new_cells = 0;
        self.walked = 0.0;
        self.round = 0;
        self.last_decision_tick = None;
        self.traj = None;
        self.policy.start_episode(&EpisodeStart {
            episode,
            mode: self.mode,
            robot: self.robot,
            seed: self.cfg.seed,
            epsilon: f64::from(start.epsilon),
        });
        self.belief = Grid::new(width, height, Belief::Unknown);
        self.frontiers.reset(width, height);
        self.changed.clear();
        self.reach_fresh = false;
        self.fault_pending = self.cfg.fault.is_some_and(|f| f.robot == self.robot);
        self.stamp = vec![0; self.belief.len()];
        self.source = vec![0; self.belief.len()];
        self.path.clear();
        self.target = None;
        self.idle = false;
        self.macro_done = false;
        self.dirty = false;
        self.peers = vec![PeerState::default(); self.n_robots];
        self.teammates = vec![Teammate::default(); self.n_robots];
        self.stash.clear();
        self.stats = AgentStats::default();
        self.last_decision = None;
        self.cfg.episode = episode;
        self.rng = rng_for(
            self.cfg.seed,
            Stream::Policy,
            u64::from(self.robot.get()) | u64::from(episode) << 32,
        );
    }

    /// Handles one wake-up: updates the belief from the scans and `inbox`, decides if a
    /// decision is due, appends the peer messages to send to `out`, and returns the
    /// commitment for the server.
    pub fn handle_wake(
        &mut self,
        header: &WakeHeader,
        view: &WakeView<'_>,
        inbox: &mut Vec<PeerMsg>,
        out: &mut Vec<PeerMsg>,
    ) -> Commit {
        let kind = view.kind;
        self.tick = header.tick;
        self.last_decision = None;
        if let Some(start) = view.start {
            self.reset(&start);
        }
        let seq = header.seq;
        for (k, rec) in view.records.iter().enumerate() {
            if self.path.front() == Some(&rec.pose) {
                self.path.pop_front();
            }
            if k > 0 || view.start.is_none() {
                self.walked += self.pose.step_length(rec.pose);
            }
            self.pose = rec.pose;
            self.team_new_cells += u64::from(rec.team_new);
            for &word in rec.cells {
                let (idx, b) = shared::msg::unpack_cell(word);
                let idx = idx as usize;
                if idx < self.belief.len() && self.belief[idx] != b {
                    if self.belief[idx] == Belief::Unknown {
                        self.new_cells += 1;
                    }
                    self.belief[idx] = b;
                    self.stamp[idx] = seq;
                    self.source[idx] = 0;
                    self.changed.push(idx as u32);
                    self.dirty = true;
                }
            }
        }
        if matches!(kind, WakeKind::End | WakeKind::Shutdown) {
            // Messages still waiting were sent in this episode's last phases and will never
            // be consumed; dropping them keeps them out of the next episode (whose index may
            // be the same in a batch of episodes on other maps).
            inbox.clear();
            self.stash.clear();
            if kind == WakeKind::End && self.mode == EpisodeMode::Train {
                let done = if header.flags.contains(WakeFlags::TERMINAL) {
                    StepEnd::Terminal
                } else {
                    StepEnd::Truncated
                };
                self.record_final(done);
            }
            return self.commit(header.seq, IntentKind::Bye, IntentFlags::NONE, 0);
        }
        let rejected = header.flags.contains(WakeFlags::REJECTED);
        if rejected {
            self.path.clear();
            self.fault_pending = false;
        }
        self.consume_messages(seq, inbox);
        self.sync_frontiers();

        let round_start = matches!(kind, WakeKind::Start | WakeKind::RoundStart);
        let committed = self.policy.commits_to_target();
        if committed && !round_start && !rejected && !self.idle && !self.macro_done {
            self.replan_if_blocked();
        }
        let mut decide = false;
        match self.cfg.schedule {
            Schedule::Async => {
                decide = round_start
                    || rejected
                    || (self.idle && self.dirty)
                    || (!self.idle && self.commitment_over());
            }
            Schedule::Rounds => {
                if round_start {
                    decide = true;
                } else if !self.macro_done && !self.idle && (rejected || self.path_over()) {
                    self.macro_done = true;
                    self.path.clear();
                }
            }
        }
        let mut flags = IntentFlags::NONE;
        if decide {
            self.decide();
            flags |= IntentFlags::DECIDED;
        }
        let mut sent_mask = 0u64;
        if decide || header.flags.contains(WakeFlags::COMM_DUE) {
            for link in &view.links {
                if let Some(bit) = self.send(seq, link.peer, link.flags, decide, out) {
                    sent_mask |= bit;
                }
            }
        }
        if self.idle {
            flags |= IntentFlags::IDLE;
        }
        if self.macro_done {
            flags |= IntentFlags::MACRO_DONE;
        }
        let mut c = self.commit(seq, IntentKind::Commit, flags, sent_mask);
        self.inject_fault(&mut c);
        c
    }

    /// Brings the frontier set, and the reachable set if it is kept, up to date with the
    /// belief changes since the last call. A cell that became passable can only grow the
    /// reachable set; a reachable cell that stopped being passable (sensor noise, or an
    /// unknown cell found occupied when planning optimistically) makes it stale.
    fn sync_frontiers(&mut self) {
        let traversal = self.traversal();
        let cells = self.belief.cells();
        self.frontiers.update_many(&self.belief, &self.changed);
        for &idx in &self.changed {
            let idx = idx as usize;
            if self.reach_fresh {
                if traversal.passable(cells[idx]) {
                    self.reach.grow_by(|i| traversal.passable(cells[i]), idx);
                } else if self.reach.contains_index(idx) {
                    self.reach_fresh = false;
                }
            }
        }
        self.changed.clear();
    }

    /// True when the current commitment has ended: path walked, target no longer a
    /// frontier (unless the policy commits to its target), or path blocked.
    fn commitment_over(&self) -> bool {
        match self.target {
            Some(_) if self.policy.commits_to_target() => self.path_over(),
            Some(target) => !self.frontiers.contains(target) || self.path_over(),
            None => true,
        }
    }

    /// For a policy that commits to its target: when a cell of the path turned out not to be
    /// passable, plans a new path to the same target; if there is none (the target is
    /// unreachable, or no longer passable itself), drops the path so that the robot decides
    /// again.
    fn replan_if_blocked(&mut self) {
        let Some(target) = self.target else {
            return;
        };
        if self.path.is_empty() || !self.path_blocked() {
            return;
        }
        let traversal = self.traversal();
        let path = shortest_path(
            &mut self.planner,
            &self.belief,
            self.pose,
            target,
            traversal,
        );
        self.path.clear();
        if let Some(p) = path {
            self.path.extend(p.cells);
        }
    }

    /// True if a cell of the remaining path is not passable in the current belief.
    fn path_blocked(&self) -> bool {
        let passable = |b: Belief| match self.cfg.plan {
            PlanMode::Known => b == Belief::Free,
            PlanMode::Optimistic => b != Belief::Occupied,
        };
        !self
            .path
            .iter()
            .all(|&c| self.belief.get(c).is_some_and(passable))
    }

    /// True when the path is walked or blocked (the end of a macro-action in the rounds
    /// schedule, as in the paper's Algorithm 1: the robot walks its whole path).
    fn path_over(&self) -> bool {
        self.path.is_empty() || self.path_blocked()
    }

    fn traversal(&self) -> Traversal {
        match self.cfg.plan {
            PlanMode::Known => Traversal::KnownFree,
            PlanMode::Optimistic => Traversal::Optimistic,
        }
    }

    /// The cells the reward's area term counts since the last decision (see `Novelty`).
    fn novel_cells(&self) -> u64 {
        match self.cfg.reward_novelty {
            Novelty::Own => self.new_cells,
            Novelty::Team => self.team_new_cells,
        }
    }

    /// The reward earned since the last decision; resets the counters.
    fn take_reward(&mut self) -> f32 {
        let r = self.cfg.reward_area * self.novel_cells() as f64
            + self.cfg.reward_distance * self.walked;
        self.new_cells = 0;
        self.team_new_cells = 0;
        self.walked = 0.0;
        r as f32
    }

    /// Runs `f` with the policy and a decision context over the current belief.
    fn with_policy<R>(&mut self, f: impl FnOnce(&mut dyn Policy, &mut DecisionCtx<'_>) -> R) -> R {
        self.sync_frontiers();
        let pose = self.pose;
        let traversal = self.traversal();
        let Self {
            robot,
            belief,
            frontiers,
            teammates,
            cfg,
            tick,
            rng,
            planner,
            field,
            reach,
            reach_fresh,
            candidates,
            policy,
            ..
        } = self;
        let mut ctx = DecisionCtx::new(
            DecisionView {
                robot: *robot,
                belief,
                pose,
                frontiers,
                teammates,
                sensor_range: cfg.sensor.range,
                tick: *tick,
                rng,
                traversal,
            },
            Scratch {
                planner,
                field,
                reach,
                reach_fresh,
                reachable: candidates,
            },
        );
        f(policy.as_mut(), &mut ctx)
    }

    /// Ticks since the previous decision (0 before the first), and restarts the count.
    fn take_action_ticks(&mut self) -> u32 {
        let ticks = self.last_decision_tick.map_or(0, |t| {
            u32::try_from(self.tick.saturating_sub(t)).unwrap_or(u32::MAX)
        });
        self.last_decision_tick = Some(self.tick);
        ticks
    }

    fn record_final(&mut self, done: StepEnd) {
        let reward_prev = self.take_reward();
        let ticks_prev = self.take_action_ticks();
        if let Some(step) = self.with_policy(|p, ctx| p.final_observation(ctx)) {
            self.traj = Some(TrajStep {
                episode: self.episode,
                round: self.round,
                step,
                reward_prev,
                ticks_prev,
                done,
                weights_version: self.weights_version,
            });
        }
    }

    /// The trajectory segment produced by the last wake-up, if any (training episodes).
    pub fn take_traj(&mut self) -> Option<TrajStep> {
        self.traj.take()
    }

    fn decide(&mut self) {
        self.stats.decisions += 1;
        self.dirty = false;
        self.macro_done = false;
        let reward_prev = self.take_reward();
        let ticks_prev = self.take_action_ticks();
        let (choice, planned, record) = self.with_policy(|policy, ctx| {
            let choice = policy.choose(ctx);
            let planned = choice.and_then(|c| ctx.path_to(c.target).map(|p| (c, p)));
            (choice, planned, policy.take_record())
        });
        if let Some(step) = record.filter(|_| self.mode == EpisodeMode::Train) {
            self.traj = Some(TrajStep {
                episode: self.episode,
                round: self.round,
                step,
                reward_prev,
                ticks_prev,
                done: StepEnd::Ongoing,
                weights_version: self.weights_version,
            });
        }
        self.round += 1;
        self.path.clear();
        self.target = None;
        match planned {
            Some((c, p)) if !p.cells.is_empty() => {
                self.target = Some(c.target);
                self.path.extend(p.cells);
                self.idle = false;
            }
            _ => {
                self.idle = true;
                if self.cfg.schedule == Schedule::Rounds {
                    self.macro_done = true;
                }
            }
        }
        self.last_decision = Some(DecisionRecord {
            tick: self.tick,
            choice: choice.filter(|_| !self.idle),
        });
    }

    fn consume_messages(&mut self, seq: u64, inbox: &mut Vec<PeerMsg>) {
        // Messages of an earlier episode (sent just before it ended) are stale.
        let episode = self.episode;
        self.stash
            .extend(inbox.drain(..).filter(|m| m.header.episode == episode));
        if self.stash.is_empty() {
            return;
        }
        self.stash
            .sort_by_key(|m| (m.header.seq, m.header.from, m.header.msg_seq));
        let ready = self.stash.partition_point(|m| m.header.seq < seq);
        let msgs: Vec<PeerMsg> = self.stash.drain(..ready).collect();
        for m in &msgs {
            self.receive(seq, m);
        }
    }

    fn receive(&mut self, seq: u64, m: &PeerMsg) {
        let h = &m.header;

        if h.to != self.robot || h.from.index() >= self.n_robots || h.from == self.robot {
            self.stats.msgs_bad += 1;
            return;
        }
        let from = h.from.index();
        let peer = &mut self.peers[from];
        // Any sequence number may arrive (a peer's counter, or garbage): no overflow.
        let gap = h.msg_seq.saturating_sub(peer.last_in.saturating_add(1));
        self.stats.msgs_lost = self.stats.msgs_lost.saturating_add(gap);
        peer.last_in = peer.last_in.max(h.msg_seq);
        let mate = Teammate {
            pose: Some(Cell::new(h.pose_x, h.pose_y)),
            target: (h.target_x >= 0).then_some(Cell::new(h.target_x, h.target_y)),
            heard_at: Some(self.tick),
        };
        self.peers[from].mate = mate;
        self.teammates[from] = mate;
        if h.kind == PeerKind::Map as u32 && self.merge_map(seq, m).is_err() {
            self.stats.msgs_bad += 1;
        }
    }

    /// Known beats unknown: a cell known to the peer fills an unknown cell; known cells
    /// keep this robot's own value.
    fn merge_map(&mut self, seq: u64, m: &PeerMsg) -> Result<(), MapDecodeError> {
        let h = &m.header;
        let n = self.belief.len();
        if h.width != self.belief.width() || h.height != self.belief.height() {
            return Err(MapDecodeError::WrongSize(m.payload.len(), n));
        }
        let stamp = &mut self.stamp;
        let source = &mut self.source;
        let changed_cells = &mut self.changed;
        let from = source_tag(h.from);
        let mut changed = false;
        let mut filled = |idx: usize| {
            stamp[idx] = seq;
            source[idx] = from;
            changed_cells.push(idx as u32);
            changed = true;
        };
        if h.coding == MapCoding::Delta as u32 {
            let belief = &mut self.belief;
            decode_delta(&m.payload, n, |idx, b| {
                if b.is_known() && belief[idx] == Belief::Unknown {
                    belief[idx] = b;
                    filled(idx);
                }
            })?;
        } else {
            fill_unknown_full(&m.payload, self.belief.cells_mut(), |idx, _| filled(idx))?;
        }
        if changed {
            self.dirty = true;
        }
        Ok(())
    }

    /// Sends to `peer` what the link allows; returns the peer's bit if anything was sent.
    /// A robot always sends when it has just decided; periodic sends go at most once per
    /// communication period and peer (design section 5).
    fn send(
        &mut self,
        seq: u64,
        peer: RobotId,
        link: LinkFlags,
        decided: bool,
        out: &mut Vec<PeerMsg>,
    ) -> Option<u64> {
        if peer.index() >= self.n_robots || peer == self.robot {
            return None;
        }
        let kind = if link.contains(LinkFlags::MAP) {
            PeerKind::Map
        } else if link.contains(LinkFlags::POSITION) {
            PeerKind::Position
        } else {
            return None;
        };
        let state = &mut self.peers[peer.index()];
        let period = u64::from(self.cfg.comm_period);
        if !decided && state.last_sent_tick.is_some_and(|t| self.tick < t + period) {
            // Periodic sends: at most one message per peer per communication period.
            return None;
        }
        state.last_sent_tick = Some(self.tick);
        state.next_out += 1;
        let (tx, ty) = self.target.map_or((-1, -1), |t| (t.x, t.y));
        let mut header = PeerHeader {
            seq,
            from: self.robot,
            to: peer,
            kind: kind as u32,
            coding: MapCoding::Full as u32,
            msg_seq: state.next_out,
            pose_x: self.pose.x,
            pose_y: self.pose.y,
            target_x: tx,
            target_y: ty,
            width: self.belief.width(),
            height: self.belief.height(),
            episode: self.episode,
        };
        let mut payload = Vec::new();
        if kind == PeerKind::Map {
            match self.cfg.map_encoding {
                MapEncoding::Full => encode_full(&self.belief, &mut payload),
                MapEncoding::Delta => {
                    header.coding = MapCoding::Delta as u32;
                    let since = state.sent_upto;
                    let belief = &self.belief;
                    let stamp = &self.stamp;
                    let source = &self.source;
                    let peer_tag = source_tag(peer);
                    encode_delta(
                        belief,
                        |i| stamp[i] >= since && belief[i].is_known() && source[i] != peer_tag,
                        &mut payload,
                    );
                }
            }
            state.sent_upto = seq + 1;
        }
        let bytes = (std::mem::size_of::<PeerHeader>() + payload.len()) as u64;
        if kind == PeerKind::Map {
            self.stats.bytes_map += bytes;
            self.stats.msgs_map += 1;
        } else {
            self.stats.bytes_position += bytes;
            self.stats.msgs_position += 1;
        }
        out.push(PeerMsg { header, payload });
        peer.bit()
    }

    fn commit(&self, seq: u64, kind: IntentKind, flags: IntentFlags, sent_mask: u64) -> Commit {
        let mut words = Vec::new();
        let mut n_watch = 0;
        if kind == IntentKind::Commit {
            words.extend(self.path.iter().map(|&c| self.belief.index_of(c) as u32));
            if let Some(t) = self.target.filter(|_| !self.idle && !self.macro_done) {
                // The rounds schedule, and a policy that commits to its target, ignore
                // whether the target is still a frontier.
                let around = match self.cfg.schedule {
                    Schedule::Async if !self.policy.commits_to_target() => {
                        Some(std::iter::once(t).chain(t.neighbors4()))
                    }
                    _ => None,
                };
                for c in around
                    .into_iter()
                    .flatten()
                    .chain(self.path.iter().copied())
                {
                    if let Some(b) = self.belief.get(c) {
                        words.push(pack_cell(self.belief.index_of(c) as u32, b));
                        n_watch += 1;
                    }
                }
            }
        }
        let (tx, ty) = self.target.map_or((-1, -1), |t| (t.x, t.y));
        Commit {
            header: IntentHeader {
                seq,
                robot: self.robot,
                kind: kind as u32,
                flags,
                n_path: self.path.len() as u32,
                n_watch,
                pid: self.pid,
                sent_mask,
                bytes_map: self.stats.bytes_map,
                bytes_position: self.stats.bytes_position,
                msgs_map: self.stats.msgs_map,
                msgs_position: self.stats.msgs_position,
                decisions: self.stats.decisions,
                msgs_lost: self.stats.msgs_lost,
                target_x: tx,
                target_y: ty,
            },
            words,
        }
    }

    /// Test hook: corrupt commitments as the configured fault says, until the server
    /// rejects one.
    fn inject_fault(&mut self, c: &mut Commit) {
        if !self.fault_pending || c.header.n_path == 0 {
            return;
        }
        let Some(spec) = self.cfg.fault else {
            return;
        };
        let n_path = c.header.n_path as usize;
        let width = self.belief.width() as i32;
        let index = move |p: Cell| (p.y * width + p.x) as u32;
        match spec.fault {
            Fault::PathJump => {
                // Two cells away from the robot: a jump the server must refuse.
                let far = self.pose.offset(2, 0);
                if self.belief.contains(far) {
                    c.words[0] = index(far);
                    self.fault_pending = false;
                }
            }
            Fault::PathWall => {
                // Walk to a free cell next to a known wall, then step into the wall.
                if let Some(path) = self.path_into_wall() {
                    let watch: Vec<u32> = c.words[n_path..].to_vec();
                    c.words.clear();
                    c.words.extend(path.iter().map(|&p| index(p)));
                    c.header.n_path = path.len() as u32;
                    c.words.extend(watch);
                    // Stays pending (the path is re-sent from wherever the robot is) until
                    // the server rejects the step into the wall.
                }
            }
            Fault::Crash(_) => {}
        }
    }

    /// A path to a known-free cell next to the nearest known wall, then into the wall.
    fn path_into_wall(&mut self) -> Option<Vec<Cell>> {
        let mut walls: Vec<Cell> = self
            .belief
            .iter()
            .filter(|&(_, b)| b == Belief::Occupied)
            .map(|(c, _)| c)
            .collect();
        walls.sort_by_key(|w| w.dist_sq(self.pose));
        let traversal = self.traversal();
        for wall in walls {
            for (dx, dy) in shared::grid::N4 {
                let free = wall.offset(dx, dy);
                if self.belief.get(free) != Some(Belief::Free) {
                    continue;
                }
                if let Some(p) = self.planner.astar(&self.belief, self.pose, free, traversal) {
                    let mut cells = p.cells;
                    cells.push(wall);
                    return Some(cells);
                }
            }
        }
        None
    }

    /// True if this robot should crash itself now (fault injection).
    pub fn crash_due(&self, tick: u64) -> bool {
        matches!(self.cfg.fault, Some(spec) if spec.robot == self.robot
            && matches!(spec.fault, Fault::Crash(at) if tick >= at))
    }
}

/// The `source` tag of cells that a map from `robot` changed: `robot + 1` (robot indices
/// are below `MAX_ROBOTS`, 64, so it fits a byte; 0 is this robot's own scan).
fn source_tag(robot: RobotId) -> u8 {
    u8::try_from(robot.get()).map_or(u8::MAX, |r| r.saturating_add(1))
}

#[cfg(test)]
pub(crate) mod tests;

#[cfg(test)]
mod fuzz_tests;

#[cfg(test)]
mod rule_tests;
