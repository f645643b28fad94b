//! Exploration policies: given the robot's own belief, its reachable frontier cells and what
//! it heard from teammates, pick the next target.
//!
//! Every policy is decentralized: it runs inside the robot's process and sees only that
//! robot's belief map and messages. The agent keeps the frontier set up to date from the
//! cells each scan and merge change; reachability, path costs and paths over the robot's
//! own map come from the context on demand, each computed at most once per decision and only
//! as far as needed, and only reachable frontiers are ever chosen.

mod classic;
mod learned;
mod utility;

pub use classic::{NearestFrontier, RandomFrontier, SectorGreedy};
pub use learned::LearnedPolicy;
pub use utility::CostUtility;

use rand_chacha::ChaCha8Rng;
use shared::frontier::{FrontierSet, N_SECTORS};
use shared::grid::{BeliefGrid, Cell};
use shared::plan::{DistanceField, Path, Planner, Reachable, Traversal};

/// What the agent knows about a teammate from its messages.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Teammate {
    /// Last known pose.
    pub pose: Option<Cell>,
    /// Last announced target.
    pub target: Option<Cell>,
    /// Tick of the last message heard.
    pub heard_at: Option<u64>,
}

/// What a decision looks at; a [`DecisionCtx`] derefs to it, so policies read
/// `ctx.belief`, `ctx.pose`, ... directly.
pub struct DecisionView<'a> {
    /// This robot.
    pub robot: shared::msg::RobotId,
    /// This robot's belief map.
    pub belief: &'a BeliefGrid,
    /// This robot's cell.
    pub pose: Cell,
    /// The frontier cells of `belief` (reachable or not; the robot's own cell is never a
    /// candidate even when it is a frontier cell).
    pub frontiers: &'a FrontierSet,
    /// Per robot index, what this robot heard (its own entry is empty).
    pub teammates: &'a [Teammate],
    /// Sensor range in cells.
    pub sensor_range: u32,
    /// The decision tick.
    pub tick: u64,
    /// This robot's policy RNG (seeded from the run seed).
    pub rng: &'a mut ChaCha8Rng,
    /// Planner traversal mode.
    pub traversal: Traversal,
}

/// The search buffers a decision context borrows (kept by the agent between decisions).
pub struct Scratch<'a> {
    /// A* and nearest-frontier searches.
    pub planner: &'a mut Planner,
    /// The distance field.
    pub field: &'a mut DistanceField,
    /// The cells reachable from the robot, kept by the agent across decisions.
    pub reach: &'a mut Reachable,
    /// True if `reach` is up to date with the belief (the agent grows it as cells become
    /// passable); otherwise the context fills it again when it needs it.
    pub reach_fresh: &'a mut bool,
    /// The reachable frontier cells.
    pub reachable: &'a mut Vec<Cell>,
}

/// Everything a policy may look at when it decides. Path costs are computed on demand:
/// [`DecisionCtx::nearest`] stops at the first frontier it reaches,
/// [`DecisionCtx::reachable_frontiers`] needs only a flood fill, and [`DecisionCtx::field`]
/// settles every reachable cell, once per decision.
pub struct DecisionCtx<'a> {
    view: DecisionView<'a>,
    scratch: Scratch<'a>,
    field_ready: bool,
    /// The field holds [`DecisionCtx::sector_field`]'s costs (not every reachable cell's).
    field_sectors: bool,
    reachable_ready: bool,
    /// A path found by [`DecisionCtx::nearest`], reused if that target is chosen.
    found: Option<Path>,
}

impl<'a> std::ops::Deref for DecisionCtx<'a> {
    type Target = DecisionView<'a>;
    fn deref(&self) -> &DecisionView<'a> {
        &self.view
    }
}

impl<'a> DecisionCtx<'a> {
    /// A context over `view`, using the agent's `scratch` buffers.
    pub fn new(view: DecisionView<'a>, scratch: Scratch<'a>) -> Self {
        Self {
            view,
            scratch,
            field_ready: false,
            field_sectors: false,
            reachable_ready: false,
            found: None,
        }
    }

    /// The policy RNG.
    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        self.view.rng
    }

    /// Path costs from the robot's cell to every reachable cell (computed once).
    pub fn field(&mut self) -> &DistanceField {
        if !self.field_ready {
            let v = &self.view;
            self.scratch.field.compute(v.belief, v.pose, v.traversal);
            self.field_ready = true;
        }
        self.scratch.field
    }

    /// Path costs from the robot's cell as far as the sector features need them: the field
    /// is settled in order of cost up to the end of the whole cell of cost in which every
    /// sector around the robot that holds a reachable frontier cell (other than the robot's
    /// own) has one, so each such sector's cheapest frontier cells, ties included, and their
    /// paths are in it with their exact costs; cells beyond answer `None`. The full
    /// [`DecisionCtx::field`], if computed, serves too.
    pub fn sector_field(&mut self) -> &DistanceField {
        if !self.field_ready && !self.field_sectors {
            let mut needed = 0u32;
            let pose = self.view.pose;
            for &c in self.reachable_frontiers() {
                if let Some(k) = shared::frontier::sector_of(pose, c) {
                    needed |= 1 << k;
                }
            }
            let v = &self.view;
            let (w, h) = (v.belief.width(), v.belief.height());
            let frontiers = v.frontiers;
            let mut found = 0u32;
            let done = |settled: &[u32]| {
                for &idx in settled {
                    let idx = idx as usize;
                    if frontiers.contains_index(idx) {
                        let c = Cell::new((idx % w as usize) as i32, (idx / w as usize) as i32);
                        if let Some(k) = shared::frontier::sector_of(pose, c) {
                            found |= 1 << k;
                        }
                    }
                }
                found & needed == needed
            };
            let field = &mut *self.scratch.field;
            shared::with_passable!(v.traversal, v.belief.cells(), |passable| {
                field.compute_until(w, h, passable, pose, done)
            });
            self.field_sectors = true;
        }
        self.scratch.field
    }

    /// The reachable frontier cells other than the robot's own, row-major: from the field if
    /// it is already computed, else from a flood fill (same set, without the costs).
    pub fn reachable_frontiers(&mut self) -> &[Cell] {
        if !self.reachable_ready {
            let v = &self.view;
            let pose = v.pose;
            self.scratch.reachable.clear();
            if self.field_ready {
                let field = &*self.scratch.field;
                self.scratch.reachable.extend(
                    v.frontiers
                        .iter()
                        .filter(|&c| c != pose && field.dist(c).is_some()),
                );
            } else {
                if !*self.scratch.reach_fresh || !self.scratch.reach.contains(pose) {
                    self.scratch.reach.compute(v.belief, pose, v.traversal);
                    *self.scratch.reach_fresh = true;
                }
                let reach = &*self.scratch.reach;
                self.scratch.reachable.extend(
                    v.frontiers
                        .iter()
                        .filter(|&c| c != pose && reach.contains(c)),
                );
            }
            self.reachable_ready = true;
        }
        self.scratch.reachable
    }

    /// The frontier cell other than the robot's own with the smallest path cost (ties:
    /// smallest row-major index), found by an A* search toward the frontier set that stops
    /// there.
    pub fn nearest(&mut self) -> Option<Cell> {
        let v = &self.view;
        let (belief, frontiers, traversal) = (v.belief, v.frontiers, v.traversal);
        let (w, h, pose) = (belief.width(), belief.height(), v.pose);
        let pose_idx = belief.contains(pose).then(|| belief.index_of(pose));
        let goals = frontiers.indices().filter(|&i| Some(i) != pose_idx);
        let planner = &mut *self.scratch.planner;
        let path = shared::with_passable!(traversal, belief.cells(), |passable| {
            planner.nearest_among_by(w, h, passable, pose, goals)
        })?;
        let target = *path.cells.last()?;
        self.found = Some(path);
        Some(target)
    }

    /// The path to `target`: from the search that found it, else from the field, else from a
    /// search toward `target` (the same path the field would give, see [`shortest_path`]).
    pub fn path_to(&mut self, target: Cell) -> Option<Path> {
        if let Some(p) = self.found.take()
            && p.cells.last() == Some(&target)
        {
            return Some(p);
        }
        if self.field_ready {
            return self.scratch.field.path_to(target);
        }
        if self.field_sectors
            && let Some(p) = self.scratch.field.path_to(target)
        {
            return Some(p);
        }
        let v = &self.view;
        shortest_path(self.scratch.planner, v.belief, v.pose, target, v.traversal)
    }
}

/// The shortest path from `start` to `goal` on `belief`, the one a [`DistanceField`] from
/// `start` gives (a search that stops when it settles `goal`); `None` if unreachable.
pub fn shortest_path(
    planner: &mut Planner,
    belief: &BeliefGrid,
    start: Cell,
    goal: Cell,
    traversal: Traversal,
) -> Option<Path> {
    if !belief.contains(goal) {
        return None;
    }
    let (w, h) = (belief.width(), belief.height());
    shared::with_passable!(traversal, belief.cells(), |passable| {
        planner.toward_by(w, h, passable, start, goal)
    })
}

/// A policy's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Choice {
    /// The target cell, one of the candidates.
    pub target: Cell,
    /// The sector action (0..8) for sector-based policies.
    pub action: Option<usize>,
}

/// Facts about a starting episode that a policy may need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeStart {
    /// Episode index.
    pub episode: u32,
    /// What the episode is for.
    pub mode: shared::msg::EpisodeMode,
    /// This robot.
    pub robot: shared::msg::RobotId,
    /// The run seed.
    pub seed: u64,
    /// Probability of a random valid action in training episodes.
    pub epsilon: f64,
}

/// What a learned policy saw and did at one decision, for the trainer.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepOut {
    /// The newest frame (`CHANNELS * S * S`; empty for policies without frames).
    pub frame: Vec<f32>,
    /// The aux (or raw) vector.
    pub vector: Vec<f32>,
    /// Bit k: sector k held a reachable frontier.
    pub mask: u8,
    /// The sector chosen (0..8; 0 when no sector was valid; 255 in a final observation).
    pub action: u8,
}

/// An exploration policy.
pub trait Policy {
    /// Picks a target among the reachable frontier cells; `None` when there is none.
    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice>;

    /// Called when an episode starts.
    fn start_episode(&mut self, _start: &EpisodeStart) {}

    /// True if the robot keeps its target until it reaches it or finds it unreachable (the
    /// reference's baselines, random and sector greedy, walk their whole path), rather than
    /// deciding again as soon as the target stops being a frontier (the async schedule's
    /// default). Under the rounds schedule every policy keeps its target for the round; a
    /// committed one also plans a new path to it when its path is blocked.
    fn commits_to_target(&self) -> bool {
        false
    }

    /// The observation at the end of an episode (learned policies, for the trainer).
    fn final_observation(&mut self, _ctx: &mut DecisionCtx<'_>) -> Option<StepOut> {
        None
    }

    /// What the last [`Policy::choose`] saw and did (learned policies only).
    fn take_record(&mut self) -> Option<StepOut> {
        None
    }

    /// The probability of each sector at the last [`Policy::choose`] (the softmax of a
    /// learned actor's logits over the sectors that held a reachable frontier, 0 for the
    /// others); `None` for policies without an actor, or before the first decision.
    fn sector_probabilities(&self) -> Option<[f32; N_SECTORS]> {
        None
    }

    /// Loads actor weights published by the trainer (flat, in sorted-name order, for an
    /// actor whose layout hash is `layout_hash`); policies without an actor ignore them.
    fn load_weights(&mut self, _layout_hash: u64, _weights: &[f32]) -> Result<(), WeightsError> {
        Ok(())
    }
}

/// Why a policy refused new weights.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    /// The weights were made for another network layout.
    #[error("the weights are for another network layout (hash {got:#x}, this actor {want:#x})")]
    Layout {
        /// Layout hash of the weights.
        got: u64,
        /// Layout hash of this policy's actor.
        want: u64,
    },
    /// The weights hold a NaN or an infinity (at `index` of the flat vector).
    #[error("weight {index} is not a finite number")]
    NotFinite {
        /// Position in the flat vector.
        index: usize,
    },
    /// candle refused the values (wrong count).
    #[error("loading the weights: {0}")]
    Load(String),
}

#[cfg(test)]
mod tests;
