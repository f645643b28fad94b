//! Grid path planning: A* between two cells, nearest-goal search (a search from the goal set
//! toward the start, `toward_start.rs`), and Dijkstra distance fields.
//!
//! All searches share one model:
//! - 8-connected moves, orthogonal steps cost 1 and diagonal steps sqrt(2);
//! - no corner cutting: a diagonal step needs both orthogonal cells it passes between to be
//!   passable (the rule of [`crate::grid::step_allowed`]);
//! - passability is an arbitrary predicate on row-major indices, with a [`Traversal`]
//!   convenience for belief maps; the start cell itself need not be passable (the robot is
//!   standing on it), every other cell of a path is;
//! - a [`Path`] excludes the start and includes the goal; start == goal gives an empty path
//!   of cost 0 (the reference implementation failed there).
//!
//! Costs are kept exactly while searching: a node stores the fixed-point key `orthogonal *
//! 2^32 + diagonal * round(sqrt(2) * 2^32)` of its path and its number of diagonal steps
//! (which together give the number of orthogonal ones), and the search orders nodes by the
//! key, an integer that is independent of summation order. This
//! makes the results bit-for-bit deterministic, makes equal-cost ties genuinely equal, and
//! lets ties be broken by rule: smallest `f`, then largest whole-cell part of `g` (deeper
//! first, which keeps A* from flooding plateaus of equal `f`), then smallest row-major index.
//! The octile heuristic in the same integer metric is consistent, so A* never reopens a node
//! and returns an optimal path. (The rounding of `sqrt(2) * 2^32` can only matter between two
//! paths whose true lengths differ by less than about `1e-10` cells per diagonal step.)
//! Reported costs are `orthogonal + diagonal * sqrt(2)` in `f64`.
//!
//! [`Planner`] and [`DistanceField`] keep their scratch (per-cell state and the open lists:
//! a binary heap, and a radix heap for the searches through every tie, `open.rs`) between
//! queries and reset it with generation stamps, so steady-state queries allocate only
//! the returned path.

use crate::grid::{Belief, BeliefGrid, Cell, Grid, N8};
use open::{Open, RadixHeap, TieHeap};
use steps::Steps;
use toward_start::Tight;

mod open;
mod steps;
mod toward_start;
use std::f64::consts::SQRT_2;

/// Fixed-point cost of an orthogonal step (`2^32`).
const ORTH: u64 = 1 << 32;
/// Fixed-point cost of a diagonal step, `round(sqrt(2) * 2^32)`.
const DIAG: u64 = 6_074_001_000;
/// Slack when comparing an `f64` cost with a user-given cutoff.
const COST_EPS: f64 = 1e-9;

/// Which belief-map cells a search may enter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Traversal {
    /// Only cells known to be free (the default: plan on what has been seen).
    #[default]
    KnownFree,
    /// Free and unknown cells (optimistic planning through unexplored space).
    Optimistic,
}

impl Traversal {
    /// True if a cell believed to be `state` may be entered.
    pub fn passable(self, state: Belief) -> bool {
        match self {
            Traversal::KnownFree => state == Belief::Free,
            Traversal::Optimistic => state != Belief::Occupied,
        }
    }
}

/// Evaluates `$body` with `$passable` bound to the passability test of `$traversal` over
/// the belief cells `$cells` (indexed by row-major index), one closure per traversal: a
/// search called with it is compiled once per traversal, and its inner loop tests a cell
/// with a single compare instead of matching on the traversal at every neighbour.
#[macro_export]
macro_rules! with_passable {
    ($traversal:expr, $cells:expr, |$passable:ident| $body:expr) => {{
        let cells: &[$crate::grid::Belief] = $cells;
        match $traversal {
            $crate::plan::Traversal::KnownFree => {
                let $passable = |i: usize| cells[i] == $crate::grid::Belief::Free;
                $body
            }
            $crate::plan::Traversal::Optimistic => {
                let $passable = |i: usize| cells[i] != $crate::grid::Belief::Occupied;
                $body
            }
        }
    }};
}

/// A planned path.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// The cells to walk through in order: excludes the start, includes the goal; empty when
    /// the start is the goal.
    pub cells: Vec<Cell>,
    /// Length in cells: orthogonal steps count 1, diagonal steps sqrt(2).
    pub cost: f64,
}

/// The `f64` cost of a path with these step counts.
fn cost_of(orth: u32, diag: u32) -> f64 {
    f64::from(orth) + f64::from(diag) * SQRT_2
}

/// The fixed-point octile distance between two cells (the A* heuristic).
fn octile_key(ax: i32, ay: i32, bx: i32, by: i32) -> u64 {
    let dx = u64::from(ax.abs_diff(bx));
    let dy = u64::from(ay.abs_diff(by));
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    (hi - lo) * ORTH + lo * DIAG
}

/// Per-cell search state; valid only when `stamp` is this search's open or closed stamp.
/// The parent is not kept here: the heap search keeps it in [`Search::parents`], and the
/// bucket search finds it again when a path is read (see [`Search::canonical_parent`]).
#[derive(Debug, Clone, Copy, Default)]
struct NodeState {
    /// The fixed-point key of its path: `orthogonal * ORTH + diagonal * DIAG`.
    key: u64,
    /// Number of diagonal steps.
    diag: u32,
    stamp: u32,
}

impl NodeState {
    /// Number of orthogonal steps.
    fn orth(self) -> u32 {
        ((self.key - u64::from(self.diag) * DIAG) / ORTH) as u32
    }

    /// The path's length in cells, `f64`.
    fn cost(self) -> f64 {
        cost_of(self.orth(), self.diag)
    }
}

/// Buckets in the ring of [`Search::dijkstra`]. While the bucket of whole-cell cost `k` is
/// settled, every key pushed lies in `[k + 1, k + 1 + sqrt(2))`, so only buckets `k + 1` and
/// `k + 2` can be non-empty besides `k` itself; four slots never alias.
const RING: usize = 4;

/// One settled node's relaxation of its neighbours in [`Search::dijkstra`].
struct Relax<'a> {
    nodes: &'a mut [NodeState],
    buckets: &'a mut [Vec<u32>; RING],
    pending: &'a mut usize,
    /// The settled node's key and diagonal steps.
    key: u64,
    diag: u32,
    open: u32,
    closed: u32,
}

impl Relax<'_> {
    /// Offers the passable neighbour `n` a path through the settled node, one orthogonal or
    /// diagonal step away; a strictly cheaper key replaces the old one. Which of two equally
    /// cheap parents a node has does not matter here: [`Search::canonical_parent`] picks the
    /// heap search's one when a path is read.
    #[inline(always)]
    fn step(&mut self, n: usize, diagonal: bool) {
        let state = self.nodes[n];
        if state.stamp == self.closed {
            return;
        }
        let (key, diag) = if diagonal {
            (self.key + DIAG, self.diag + 1)
        } else {
            (self.key + ORTH, self.diag)
        };
        let unseen = state.stamp != self.open;
        if unseen || key < state.key {
            let fresh = unseen || state.key >> 32 != key >> 32;
            self.nodes[n] = NodeState {
                key,
                diag,
                stamp: self.open,
            };
            if fresh {
                self.buckets[(key >> 32) as usize % RING].push(n as u32);
                *self.pending += 1;
            }
        }
    }
}

/// The best-first search engine behind [`Planner`] and [`DistanceField`].
#[derive(Debug, Clone, Default)]
struct Search {
    width: u32,
    height: u32,
    nodes: Vec<NodeState>,
    /// Parents of the heap search ([`Search::run`]), by cell.
    parents: Vec<u32>,
    /// True if the last search was [`Search::dijkstra`] or went through every tie
    /// ([`Search::exact_astar`]): parents are found again from the keys; false for a
    /// [`Search::run`] that stopped at its first goal (parents are in `parents`).
    canonical: bool,
    /// For [`Search::dijkstra`]: whether the start cell itself is passable (the start is
    /// always entered, so its stamp does not say).
    start_passable: bool,
    /// The open list of the searches that stop at the first goal (ties broken by rule).
    heap: TieHeap,
    /// The open list of the searches through every tie (see `open.rs`).
    radix: RadixHeap,
    /// The bucket ring of [`Search::dijkstra`] (cell indices).
    buckets: [Vec<u32>; RING],
    /// The bucket being settled (taken out of the ring while it is processed).
    batch: Vec<u32>,
    /// This search's open stamp; its closed stamp is `open + 1`.
    open: u32,
    start: Option<u32>,
}

impl Search {
    /// Sizes the scratch for a `width` x `height` grid and starts a new generation.
    fn begin(&mut self, width: u32, height: u32) {
        let n_cells = width as usize * height as usize;
        debug_assert!(
            n_cells < u32::MAX as usize,
            "grid too large for u32 indices"
        );
        self.width = width;
        self.height = height;
        if self.nodes.len() != n_cells {
            // Stale stamps are all below the next generation's, so they read as unseen.
            self.nodes.resize(n_cells, NodeState::default());
        }
        if self.open >= u32::MAX - 4 {
            self.nodes.fill(NodeState::default());
            self.open = 0;
        }
        self.open += 2;
        self.heap.clear();
        self.radix.clear();
        self.start = None;
    }

    fn closed(&self) -> u32 {
        self.open + 1
    }

    fn index(&self, c: Cell) -> Option<usize> {
        let inside =
            c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height;
        inside.then(|| c.y as usize * self.width as usize + c.x as usize)
    }

    fn cell(&self, idx: usize) -> Cell {
        let w = self.width as usize;
        Cell::new((idx % w) as i32, (idx / w) as i32)
    }

    /// True if `idx` was settled (closed) by the current search.
    fn settled(&self, idx: usize) -> bool {
        self.nodes
            .get(idx)
            .is_some_and(|n| n.stamp == self.closed())
    }

    /// Runs a best-first search from `start` (which must be inside the grid) and returns the
    /// first settled cell that satisfies `is_goal`, or `None` once the frontier is exhausted
    /// or the next cell would cost more than `max_cost`. `heuristic` must be consistent in
    /// the fixed-point metric (0 gives Dijkstra).
    ///
    /// With `all_ties`, the search goes on after the first goal until every node whose `f`
    /// is at most that goal's cost is settled, and returns the goal with the smallest `(key,
    /// index)`: every goal as cheap as the first (its `f` is its cost), and every node of
    /// every shortest path to them (its `f` is at most their cost), is then settled, so
    /// [`Search::canonical_parent`] reads the same paths as after [`Search::dijkstra`].
    fn run(
        &mut self,
        passable: impl Fn(usize) -> bool,
        start: usize,
        heuristic: impl FnMut(i32, i32) -> u64,
        is_goal: impl Fn(usize) -> bool,
        max_cost: f64,
        all_ties: bool,
    ) -> Option<usize> {
        // Through every tie the order among equal `f` changes nothing (see `open.rs`).
        if all_ties {
            let mut list = std::mem::take(&mut self.radix);
            let found = self.run_on(
                &mut list, passable, start, heuristic, is_goal, max_cost, true,
            );
            self.radix = list;
            found
        } else {
            let mut list = std::mem::take(&mut self.heap);
            let found = self.run_on(
                &mut list, passable, start, heuristic, is_goal, max_cost, false,
            );
            self.heap = list;
            found
        }
    }

    /// [`Search::run`] with the open list `list`.
    #[allow(clippy::too_many_arguments)]
    fn run_on(
        &mut self,
        list: &mut impl Open,
        passable: impl Fn(usize) -> bool,
        start: usize,
        mut heuristic: impl FnMut(i32, i32) -> u64,
        is_goal: impl Fn(usize) -> bool,
        max_cost: f64,
        all_ties: bool,
    ) -> Option<usize> {
        list.clear();
        let (open, closed) = (self.open, self.closed());
        let steps = Steps::new(self.width as usize, self.height as usize);
        self.start = Some(start as u32);
        self.canonical = false;
        if self.parents.len() != self.nodes.len() {
            self.parents.resize(self.nodes.len(), 0);
        }
        let s = self.cell(start);
        self.nodes[start] = NodeState {
            key: 0,
            diag: 0,
            stamp: open,
        };
        self.parents[start] = start as u32;
        list.push(heuristic(s.x, s.y), 0, start as u32);
        // With `all_ties`: the cheapest goal so far, as `(key, index)`.
        let mut best: Option<(u64, usize)> = None;
        while let Some((f, idx)) = list.pop() {
            let node = self.nodes[idx];
            if node.stamp == closed {
                // A stale entry: with a consistent heuristic a node's first pop carries its
                // best cost, so later entries of a closed node are outdated.
                continue;
            }
            if best.is_some_and(|(key, _)| f > key) {
                break;
            }
            if node.cost() > max_cost + COST_EPS {
                // (After a goal this cannot happen: a node's cost is at most its `f`.)
                break;
            }
            self.nodes[idx].stamp = closed;
            if is_goal(idx) {
                if !all_ties {
                    return Some(idx);
                }
                if best.is_none_or(|b| (node.key, idx) < b) {
                    best = Some((node.key, idx));
                }
            }
            let (nodes, parents) = (&mut self.nodes, &mut self.parents);
            steps.each(idx, &passable, |n, nx, ny, diagonal, open_n| {
                if !open_n {
                    return;
                }
                let state = &mut nodes[n];
                if state.stamp == closed {
                    return;
                }
                let (n_g, diag) = if diagonal {
                    (node.key + DIAG, node.diag + 1)
                } else {
                    (node.key + ORTH, node.diag)
                };
                if state.stamp != open || n_g < state.key {
                    *state = NodeState {
                        key: n_g,
                        diag,
                        stamp: open,
                    };
                    parents[n] = idx as u32;
                    list.push(n_g + heuristic(nx, ny), n_g, n as u32);
                }
            });
        }
        best.map(|(_, idx)| idx)
    }

    /// A* from `start` to the nearest cell where `is_goal` holds, with the consistent
    /// `heuristic`: the same goal, costs and paths as [`Search::dijkstra`] (see `all_ties` in
    /// [`Search::run`]).
    fn exact_astar(
        &mut self,
        passable: impl Fn(usize) -> bool,
        start: usize,
        heuristic: impl FnMut(i32, i32) -> u64,
        is_goal: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        self.start_passable = passable(start);
        let found = self.run(passable, start, heuristic, is_goal, f64::INFINITY, true);
        self.canonical = true;
        found
    }

    /// Dijkstra from `start` with a bucket queue: the same search as [`Search::run`] with a
    /// zero heuristic (the same costs, the same parents as read by
    /// [`Search::canonical_parent`], the same goal, the same cells settled by a full or
    /// cut-off search), without a binary heap and without sorting.
    ///
    /// Why the results are the same: the heap settles nodes in `(key, index)` order. Every
    /// step costs at least one whole cell (`ORTH`), so a node settled from the bucket of
    /// whole-cell cost `k` can only push keys of whole part `k + 1` or more: when the bucket
    /// of `k` comes up, its keys are final, and its nodes cannot change each other's. The
    /// order inside a bucket therefore changes nothing but which of two equally cheap
    /// parents a node would keep, and no parent is kept: [`Search::canonical_parent`]
    /// breaks that tie by `(key, index)`, the heap's choice. A goal search returns the goal with the smallest `(key, index)` of the
    /// first bucket that holds one, the first goal the heap would pop; the cutoff is applied
    /// per node as the heap applies it.
    fn dijkstra(
        &mut self,
        passable: impl Fn(usize) -> bool,
        start: usize,
        is_goal: Option<impl Fn(usize) -> bool>,
        max_cost: f64,
    ) -> Option<usize> {
        self.dijkstra_until(passable, start, is_goal, max_cost, |_| false)
    }

    /// [`Search::dijkstra`] that also stops after the first bucket of whole-cell cost once
    /// `done(cells settled from that bucket)` holds (an index may repeat; each is settled).
    /// Every cell cheaper than the next whole cell is then settled, with its final cost.
    fn dijkstra_until(
        &mut self,
        passable: impl Fn(usize) -> bool,
        start: usize,
        is_goal: Option<impl Fn(usize) -> bool>,
        max_cost: f64,
        mut done: impl FnMut(&[u32]) -> bool,
    ) -> Option<usize> {
        for bucket in &mut self.buckets {
            bucket.clear();
        }
        let mut batch = std::mem::take(&mut self.batch);
        let found = self.settle_buckets(
            &passable,
            start,
            is_goal.as_ref(),
            max_cost,
            &mut batch,
            &mut done,
        );
        batch.clear();
        self.batch = batch;
        found
    }

    fn settle_buckets(
        &mut self,
        passable: &impl Fn(usize) -> bool,
        start: usize,
        is_goal: Option<&impl Fn(usize) -> bool>,
        max_cost: f64,
        batch: &mut Vec<u32>,
        done: &mut impl FnMut(&[u32]) -> bool,
    ) -> Option<usize> {
        let (open, closed) = (self.open, self.closed());
        let steps = Steps::new(self.width as usize, self.height as usize);
        self.start = Some(start as u32);
        self.canonical = true;
        self.start_passable = passable(start);
        self.nodes[start] = NodeState {
            key: 0,
            diag: 0,
            stamp: open,
        };
        self.buckets[0].push(start as u32);
        let mut pending = 1usize;
        let mut whole = 0usize;
        while pending > 0 {
            std::mem::swap(batch, &mut self.buckets[whole % RING]);
            pending -= batch.len();
            // Every key in this bucket is final (see above). The heap search would settle
            // the bucket in `(key, index)` order and stop at the first goal or at the first
            // cost beyond the cutoff: find that goal first, and settle only what it would.
            let below_cutoff = (whole + 1) as f64 <= max_cost + COST_EPS;
            if let Some(is_goal) = is_goal {
                let mut best: Option<(u64, usize)> = None;
                for &entry in batch.iter() {
                    let idx = entry as usize;
                    let node = self.nodes[idx];
                    if node.stamp == closed || !is_goal(idx) {
                        continue;
                    }
                    let key = (node.key, idx);
                    if best.is_none_or(|b| key < b) {
                        best = Some(key);
                    }
                }
                if let Some((_, idx)) = best {
                    let node = self.nodes[idx];
                    if node.cost() > max_cost + COST_EPS {
                        // Cheaper cells beyond the cutoff come first in the heap's order.
                        return None;
                    }
                    self.nodes[idx].stamp = closed;
                    return Some(idx);
                }
            }
            let mut beyond_cutoff = false;
            for &entry in batch.iter() {
                let idx = entry as usize;
                let node = self.nodes[idx];
                if node.stamp == closed {
                    continue;
                }
                if !below_cutoff && node.cost() > max_cost + COST_EPS {
                    beyond_cutoff = true;
                    continue;
                }
                self.nodes[idx].stamp = closed;
                let mut relax = Relax {
                    nodes: &mut self.nodes,
                    buckets: &mut self.buckets,
                    pending: &mut pending,
                    key: node.key,
                    diag: node.diag,
                    open,
                    closed,
                };
                steps.each(idx, passable, |n, _, _, diagonal, open_n| {
                    if open_n {
                        relax.step(n, diagonal);
                    }
                });
            }
            let stop = done(batch);
            batch.clear();
            if beyond_cutoff || stop {
                return None;
            }
            whole += 1;
        }
        None
    }

    /// The path from the search's start to the settled cell `goal`.
    fn path_to(&self, goal: usize) -> Option<Path> {
        let start = self.start? as usize;
        if !self.settled(goal) {
            return None;
        }
        let node = self.nodes[goal];
        let n_steps = (node.orth() + node.diag) as usize;
        let mut cells = Vec::with_capacity(n_steps);
        let mut idx = goal;
        while idx != start {
            cells.push(self.cell(idx));
            idx = self.parent(idx)?;
        }
        cells.reverse();
        debug_assert_eq!(cells.len(), n_steps);
        Some(Path {
            cells,
            cost: node.cost(),
        })
    }

    /// The parent of the reached cell `idx` (not the start) in the last search.
    fn parent(&self, idx: usize) -> Option<usize> {
        if self.canonical {
            self.canonical_parent(idx)
        } else {
            self.parents.get(idx).map(|&p| p as usize)
        }
    }

    /// True if the last search entered cell `idx` (open or settled).
    fn seen(&self, idx: usize) -> bool {
        let stamp = self.nodes[idx].stamp;
        stamp == self.open || stamp == self.closed()
    }

    /// The parent the heap search would give the cell `idx` (not the start), settled by
    /// [`Search::dijkstra`]: of the neighbours one allowed step away whose key plus that step
    /// is `idx`'s key, the one with the smallest `(key, index)`.
    ///
    /// Why these are exactly the heap search's candidates: such a neighbour `m` has a smaller
    /// key than `idx`, hence a smaller whole-cell bucket, so it was settled and relaxed its
    /// passable neighbours; an open node whose key is not final lies in a later bucket than
    /// `idx` and cannot match. The step from `m` is allowed when, for a diagonal, both
    /// orthogonal cells between them are passable: each of them is a neighbour of the
    /// settled `m`, so it was entered if and only if it is passable (the start excepted,
    /// which is always entered: its passability is kept aside).
    fn canonical_parent(&self, idx: usize) -> Option<usize> {
        let (w, h) = (self.width as i32, self.height as i32);
        let c = self.cell(idx);
        let key = self.nodes[idx].key;
        let start = self.start.map(|s| s as usize);
        let passable = |x: i32, y: i32| {
            let i = y as usize * w as usize + x as usize;
            if Some(i) == start {
                self.start_passable
            } else {
                self.seen(i)
            }
        };
        let mut best: Option<(u64, usize)> = None;
        for (k, &(dx, dy)) in N8.iter().enumerate() {
            let (mx, my) = (c.x - dx, c.y - dy);
            if mx < 0 || my < 0 || mx >= w || my >= h {
                continue;
            }
            let m = my as usize * w as usize + mx as usize;
            if !self.seen(m) {
                continue;
            }
            let diagonal = k >= 4;
            let step = if diagonal { DIAG } else { ORTH };
            if self.nodes[m].key + step != key {
                continue;
            }
            if diagonal && !(passable(c.x, my) && passable(mx, c.y)) {
                continue;
            }
            let candidate = (self.nodes[m].key, m);
            if best.is_none_or(|b| candidate < b) {
                best = Some(candidate);
            }
        }
        best.map(|(_, m)| m)
    }
}

/// A reusable A* planner; keep one per robot and query it as often as needed.
#[derive(Debug, Clone, Default)]
pub struct Planner {
    search: Search,
    /// The tight walk of [`Planner::nearest_among_by`] (`toward_start.rs`).
    tight: Tight,
}

impl Planner {
    /// A planner with empty scratch; it grows to the first grid it plans on.
    pub fn new() -> Self {
        Self::default()
    }

    /// The shortest path on `belief` from `start` to `goal` through cells passable under
    /// `traversal`; `None` if the goal is outside the grid, not passable, or unreachable.
    pub fn astar(
        &mut self,
        belief: &BeliefGrid,
        start: Cell,
        goal: Cell,
        traversal: Traversal,
    ) -> Option<Path> {
        let (w, h) = (belief.width(), belief.height());
        crate::with_passable!(traversal, belief.cells(), |passable| {
            self.astar_by(w, h, passable, start, goal)
        })
    }

    /// The shortest path on a `width` x `height` grid whose passable cells are those where
    /// `passable(row-major index)` holds. Start == goal gives an empty path; `None` if either
    /// end is outside the grid, or the goal is not passable or unreachable.
    pub fn astar_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        goal: Cell,
    ) -> Option<Path> {
        self.octile_astar(width, height, passable, start, goal, false)
    }

    /// A* from `start` to `goal` with the octile distance to `goal` as heuristic; with
    /// `exact`, through every tie (the path [`Planner::nearest_by`] gives), else the first
    /// path found. An impassable goal is refused before any search.
    fn octile_astar(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        goal: Cell,
        exact: bool,
    ) -> Option<Path> {
        self.search.begin(width, height);
        let start_idx = self.search.index(start)?;
        let goal_idx = self.search.index(goal)?;
        if start_idx == goal_idx {
            return Some(Path::default());
        }
        if !passable(goal_idx) {
            return None;
        }
        let (gx, gy) = (goal.x, goal.y);
        let heuristic = |x, y| octile_key(x, y, gx, gy);
        let is_goal = |i| i == goal_idx;
        let reached = if exact {
            self.search
                .exact_astar(passable, start_idx, heuristic, is_goal)
        } else {
            let search = &mut self.search;
            search.run(
                passable,
                start_idx,
                heuristic,
                is_goal,
                f64::INFINITY,
                false,
            )
        }?;
        self.search.path_to(reached)
    }

    /// The cheapest path from `start` to any cell of `candidates` (for example the frontier
    /// cells) on `belief` under `traversal`. Ties in cost go to the candidate with the
    /// smallest row-major index; `start` itself counts if it is a candidate (empty path).
    /// Candidates outside the grid are ignored. Stops as soon as the nearest is found.
    pub fn nearest(
        &mut self,
        belief: &BeliefGrid,
        start: Cell,
        traversal: Traversal,
        candidates: &[Cell],
    ) -> Option<Path> {
        let (w, h) = (belief.width(), belief.height());
        let goals = candidates
            .iter()
            .filter(|&&c| belief.contains(c))
            .map(|&c| belief.index_of(c));
        crate::with_passable!(traversal, belief.cells(), |passable| {
            self.nearest_among_by(w, h, passable, start, goals)
        })
    }

    /// The cheapest path from `start` to any of the cells `goals` (row-major indices) on a
    /// `width` x `height` grid with passability `passable`: the same path as
    /// [`Planner::nearest_by`] with the predicate "is one of `goals`" (ties go to the smallest
    /// row-major index; goals other than `start` must be passable to be reached; indices
    /// beyond the grid are ignored), found by a search from every goal toward `start` with
    /// the octile distance to `start` as heuristic (`toward_start.rs`), which settles only
    /// the cells around the ways between `start` and the goals nearest it instead of every
    /// cell nearer than the nearest goal.
    pub fn nearest_among_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        goals: impl IntoIterator<Item = usize>,
    ) -> Option<Path> {
        self.search.begin(width, height);
        let start_idx = self.search.index(start)?;
        self.search
            .nearest_toward_start(passable, start_idx, goals, &mut self.tight)
    }

    /// The cheapest path from `start` to any cell where `is_goal(row-major index)` holds, on
    /// a `width` x `height` grid with passability `passable`; ties go to the smallest
    /// row-major index. Goal cells other than `start` must also be passable to be reached.
    pub fn nearest_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        is_goal: impl Fn(usize) -> bool,
    ) -> Option<Path> {
        Self::nearest_in(&mut self.search, width, height, passable, start, is_goal)
    }

    /// The shortest path from `start` to `goal` on a `width` x `height` grid with passability
    /// `passable`: the same path as [`Planner::nearest_by`] with the predicate "is `goal`"
    /// (the one a [`DistanceField`] from `start` gives), found by A* with the octile distance
    /// to `goal` as heuristic, so it settles the cells around the way to the goal instead of
    /// every cell nearer than it. `None` if either end is outside the grid or the goal is
    /// unreachable; start == goal gives an empty path.
    pub fn toward_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        goal: Cell,
    ) -> Option<Path> {
        self.octile_astar(width, height, passable, start, goal, true)
    }

    fn nearest_in(
        search: &mut Search,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        is_goal: impl Fn(usize) -> bool,
    ) -> Option<Path> {
        search.begin(width, height);
        let start_idx = search.index(start)?;
        let reached = search.dijkstra(passable, start_idx, Some(is_goal), f64::INFINITY)?;
        search.path_to(reached)
    }
}

/// The cells reachable from one start, without their costs: a flood fill, several times
/// cheaper than a [`DistanceField`] when only reachability matters.
///
/// A diagonal step needs both orthogonal cells it passes between to be passable (no corner
/// cutting), so it can always be replaced by two orthogonal steps: the cells reachable
/// under the planner's 8-connected model are exactly the 4-connected component of passable
/// cells around the start, which is what the fill visits. The start itself always counts,
/// passable or not, as in [`DistanceField`].
#[derive(Debug, Clone, Default)]
pub struct Reachable {
    width: u32,
    height: u32,
    stamp: Vec<u32>,
    epoch: u32,
    stack: Vec<u32>,
}

impl Reachable {
    /// An empty set; it grows to the first grid it fills.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fills from `start` over `belief` cells passable under `traversal`.
    pub fn compute(&mut self, belief: &BeliefGrid, start: Cell, traversal: Traversal) {
        let (w, h) = (belief.width(), belief.height());
        crate::with_passable!(traversal, belief.cells(), |passable| {
            self.compute_by(w, h, passable, start)
        });
    }

    /// Fills from `start` on a `width` x `height` grid with passability `passable`. A start
    /// outside the grid leaves the set empty.
    pub fn compute_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
    ) {
        let n_cells = width as usize * height as usize;
        self.width = width;
        self.height = height;
        if self.stamp.len() != n_cells {
            self.stamp.resize(n_cells, 0);
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
        let inside =
            start.x >= 0 && start.y >= 0 && (start.x as u32) < width && (start.y as u32) < height;
        if !inside {
            return;
        }
        let start_idx = start.y as usize * width as usize + start.x as usize;
        self.stamp[start_idx] = self.epoch;
        self.stack.clear();
        self.stack.push(start_idx as u32);
        self.fill(&passable);
    }

    /// Extends the set after the cell with row-major index `idx` became passable: if it
    /// touches the set, it joins, with everything passable it connects to. As long as
    /// cells only ever become passable (never the other way), the set then equals a fresh
    /// [`Reachable::compute_by`] from any cell of it.
    pub fn grow_by(&mut self, passable: impl Fn(usize) -> bool, idx: usize) {
        let (w, n_cells) = (self.width as usize, self.stamp.len());
        if self.epoch == 0 || idx >= n_cells || self.contains_index(idx) || !passable(idx) {
            return;
        }
        let x = idx % w;
        let touches = (x + 1 < w && self.contains_index(idx + 1))
            || (idx + w < n_cells && self.contains_index(idx + w))
            || (x > 0 && self.contains_index(idx - 1))
            || (idx >= w && self.contains_index(idx - w));
        if touches {
            self.stamp[idx] = self.epoch;
            self.stack.clear();
            self.stack.push(idx as u32);
            self.fill(&passable);
        }
    }

    /// Floods from the cells on the stack (already in the set) over passable cells.
    fn fill(&mut self, passable: &impl Fn(usize) -> bool) {
        let (w, epoch, n_cells) = (self.width as usize, self.epoch, self.stamp.len());
        while let Some(idx) = self.stack.pop() {
            let idx = idx as usize;
            let x = idx % w;
            let visit = |n: usize, stamp: &mut [u32], stack: &mut Vec<u32>| {
                if stamp[n] != epoch && passable(n) {
                    stamp[n] = epoch;
                    stack.push(n as u32);
                }
            };
            if x + 1 < w {
                visit(idx + 1, &mut self.stamp, &mut self.stack);
            }
            if idx + w < n_cells {
                visit(idx + w, &mut self.stamp, &mut self.stack);
            }
            if x > 0 {
                visit(idx - 1, &mut self.stamp, &mut self.stack);
            }
            if idx >= w {
                visit(idx - w, &mut self.stamp, &mut self.stack);
            }
        }
    }

    /// True if the cell with row-major index `idx` is reachable.
    pub fn contains_index(&self, idx: usize) -> bool {
        self.epoch != 0 && self.stamp.get(idx) == Some(&self.epoch)
    }

    /// True if `c` is reachable.
    pub fn contains(&self, c: Cell) -> bool {
        let inside =
            c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height;
        inside && self.contains_index(c.y as usize * self.width as usize + c.x as usize)
    }
}

/// Shortest-path costs from one start to every reachable cell (Dijkstra), reusable across
/// computations.
#[derive(Debug, Clone, Default)]
pub struct DistanceField {
    search: Search,
}

impl DistanceField {
    /// An empty field (every query answers `None` until [`DistanceField::compute`] runs).
    pub fn new() -> Self {
        Self::default()
    }

    /// Computes the costs from `start` over `belief` cells passable under `traversal`.
    pub fn compute(&mut self, belief: &BeliefGrid, start: Cell, traversal: Traversal) {
        let (w, h) = (belief.width(), belief.height());
        crate::with_passable!(traversal, belief.cells(), |passable| {
            self.compute_by(w, h, passable, start, f64::INFINITY)
        });
    }

    /// Computes the costs from `start` on a `width` x `height` grid with passability
    /// `passable`, settling only cells whose cost is at most `max_cost` (use
    /// `f64::INFINITY` for no cutoff). A start outside the grid leaves the field empty.
    pub fn compute_by(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        max_cost: f64,
    ) {
        self.search.begin(width, height);
        if let Some(start_idx) = self.search.index(start) {
            self.search
                .dijkstra(passable, start_idx, None::<fn(usize) -> bool>, max_cost);
        }
    }

    /// Computes the costs from `start` on a `width` x `height` grid with passability
    /// `passable` in order of whole-cell cost, and stops after the first whole cell of cost
    /// at whose end `done` holds, given the row-major indices of that cost's bucket (each
    /// settled; one settled at a lower cost may come again): every cell whose cost is below
    /// the next whole cell then has its cost and path, every other one answers `None`.
    /// `done` sees every settled cell, in order of whole-cell cost.
    pub fn compute_until(
        &mut self,
        width: u32,
        height: u32,
        passable: impl Fn(usize) -> bool,
        start: Cell,
        done: impl FnMut(&[u32]) -> bool,
    ) {
        self.search.begin(width, height);
        if let Some(start_idx) = self.search.index(start) {
            self.search.dijkstra_until(
                passable,
                start_idx,
                None::<fn(usize) -> bool>,
                f64::INFINITY,
                done,
            );
        }
    }

    /// The start of the last computation, if any.
    pub fn start(&self) -> Option<Cell> {
        self.search.start.map(|s| self.search.cell(s as usize))
    }

    /// The shortest-path cost from the start to `c`, or `None` if `c` is outside the grid,
    /// unreachable, or beyond the cutoff.
    pub fn dist(&self, c: Cell) -> Option<f64> {
        let idx = self.search.index(c)?;
        self.search
            .settled(idx)
            .then(|| self.search.nodes[idx].cost())
    }

    /// A shortest path from the start to `c` (same cost as [`DistanceField::dist`]).
    pub fn path_to(&self, c: Cell) -> Option<Path> {
        self.search.path_to(self.search.index(c)?)
    }

    /// The reachable candidate with the smallest cost, with that cost; ties go to the
    /// smallest row-major index. `None` if no candidate is reachable.
    pub fn nearest_of(&self, candidates: &[Cell]) -> Option<(Cell, f64)> {
        let mut best: Option<(u64, usize)> = None;
        for &c in candidates {
            let Some(idx) = self.search.index(c) else {
                continue;
            };
            if !self.search.settled(idx) {
                continue;
            }
            let key = (self.search.nodes[idx].key, idx);
            if best.is_none_or(|b| key < b) {
                best = Some(key);
            }
        }
        best.map(|(_, idx)| (self.search.cell(idx), self.search.nodes[idx].cost()))
    }

    /// The costs as a grid (`None` where unreachable), for rendering and debugging.
    pub fn to_grid(&self) -> Grid<Option<f64>> {
        let mut grid = Grid::new(self.search.width, self.search.height, None);
        for idx in 0..grid.len() {
            if self.search.settled(idx) {
                grid[idx] = Some(self.search.nodes[idx].cost());
            }
        }
        grid
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::{belief_from_ascii, belief_to_ascii};
    use crate::grid::step_allowed;
    use expect_test::{Expect, expect};
    use proptest::prelude::*;

    #[test]
    fn diagonal_cost_constant_is_rounded_sqrt2_in_fixed_point() {
        assert_eq!(DIAG, (SQRT_2 * ORTH as f64).round() as u64);
    }

    /// Which cells each traversal may enter, and the same answer from the compiled test
    /// of [`with_passable!`].
    #[test]
    fn each_traversal_enters_the_cells_it_names() {
        let cells = [Belief::Unknown, Belief::Free, Belief::Occupied];
        let want = [
            (Traversal::KnownFree, [false, true, false]),
            (Traversal::Optimistic, [true, true, false]),
        ];
        for (traversal, expected) in want {
            let direct: Vec<bool> = cells.iter().map(|&b| traversal.passable(b)).collect();
            assert_eq!(direct, expected, "{traversal:?}");
            let compiled: Vec<bool> =
                crate::with_passable!(traversal, &cells, |passable| (0..3).map(passable).collect());
            assert_eq!(compiled, expected, "{traversal:?}");
        }
    }

    /// Searches from or to a cell just outside the grid (whose row-major index would land
    /// inside it) find nothing, and a cutoff equal to a path's cost keeps that path, in the
    /// heap search and in the bucket search alike.
    #[test]
    fn searches_respect_the_grid_edges_and_an_exact_cutoff() {
        let row = belief_from_ascii(
            "
            .........
            .........
            ",
        );
        let mut planner = Planner::new();
        let k = Traversal::KnownFree;
        assert!(
            planner
                .astar(&row, Cell::new(0, 0), Cell::new(9, 0), k)
                .is_none()
        );
        assert!(
            planner
                .astar(&row, Cell::new(9, 0), Cell::new(0, 1), k)
                .is_none()
        );
        assert!(
            planner
                .astar(&row, Cell::new(0, 0), Cell::new(0, 2), k)
                .is_none()
        );
        let far = |i: usize| i == 3;
        let passable = |_: usize| true;
        for (cutoff, want) in [(3.0, Some(3)), (3.0 - 1e-6, None)] {
            let mut heap = Search::default();
            heap.begin(9, 2);
            assert_eq!(
                heap.run(passable, 0, |_, _| 0, far, cutoff, false),
                want,
                "heap, {cutoff}"
            );
            let mut bucket = Search::default();
            bucket.begin(9, 2);
            assert_eq!(
                bucket.dijkstra(passable, 0, Some(far), cutoff),
                want,
                "bucket, {cutoff}"
            );
        }
    }

    /// The reachable set at the grid's edges: a start just outside it, a cell at the east
    /// edge whose next index is the following row's first cell, calls before any fill or
    /// beyond the grid, and a blocked cell beside the set.
    #[test]
    fn reachable_sets_stop_at_the_grid_edges() {
        let (w, h) = (3u32, 2u32);
        let mut open = [false; 6];
        open[3] = true; // (0, 1)
        let mut reach = Reachable::new();
        reach.grow_by(|i| open[i], 3);
        assert!(!reach.contains_index(3), "grown before any fill");
        for start in [Cell::new(3, 0), Cell::new(0, 2)] {
            reach.compute_by(w, h, |i| open[i], start);
            assert!((0..6).all(|i| !reach.contains_index(i)), "from {start}");
        }
        reach.compute_by(w, h, |i| open[i], Cell::new(0, 1));
        assert!(reach.contains_index(3));
        assert!(reach.contains(Cell::new(0, 1)));
        assert!(
            !reach.contains(Cell::new(3, 0)),
            "a cell beyond the east edge"
        );
        assert!(!reach.contains(Cell::new(0, 2)), "a cell below the grid");
        // (2, 0) is at the east edge: index 3 follows it but is not its neighbour.
        open[2] = true;
        reach.grow_by(|i| open[i], 2);
        assert!(!reach.contains_index(2), "joined across the edge");
        reach.grow_by(|i| open[i], 6);
        // (0, 0) touches the set but is not passable: it stays out.
        reach.grow_by(|i| open[i], 0);
        assert_eq!((0..6).filter(|&i| reach.contains_index(i)).count(), 1);
    }

    /// `Reachable::compute` over a belief map: known-free cells only, or through unknown
    /// ones when planning optimistically.
    #[test]
    fn the_reachable_set_of_a_belief_follows_the_traversal() {
        let belief = belief_from_ascii(
            "
            ..?..
            ###.#
            ",
        );
        let mut reach = Reachable::new();
        let count = |r: &Reachable| (0..belief.len()).filter(|&i| r.contains_index(i)).count();
        reach.compute(&belief, Cell::new(0, 0), Traversal::KnownFree);
        assert_eq!(count(&reach), 2);
        reach.compute(&belief, Cell::new(0, 0), Traversal::Optimistic);
        assert_eq!(count(&reach), 6);
        assert!(reach.contains(Cell::new(3, 1)));
    }

    #[test]
    fn nearest_by_finds_the_nearest_goal_of_a_predicate() {
        let cells = [true, true, true, true, false, true];
        let mut planner = Planner::new();
        let path = planner
            .nearest_by(6, 1, |i| cells[i], Cell::new(0, 0), |i| i >= 2)
            .expect("a goal is reachable");
        assert_eq!(path.cells, [Cell::new(1, 0), Cell::new(2, 0)]);
        assert_eq!(path.cost, 2.0);
        let none = planner.nearest_by(6, 1, |i| cells[i], Cell::new(0, 0), |i| i == 5);
        assert_eq!(none, None, "behind the wall");
    }

    /// Draws `path` on the map: `S` start, `*` path cells, `G` goal.
    fn draw(belief: &BeliefGrid, start: Cell, path: &Path) -> String {
        let mut rows: Vec<Vec<char>> = belief_to_ascii(belief)
            .lines()
            .map(|l| l.chars().collect())
            .collect();
        for c in &path.cells {
            rows[c.y as usize][c.x as usize] = '*';
        }
        if let Some(g) = path.cells.last() {
            rows[g.y as usize][g.x as usize] = 'G';
        }
        rows[start.y as usize][start.x as usize] = 'S';
        let mut text: String = rows
            .into_iter()
            .map(|r| r.into_iter().collect::<String>() + "\n")
            .collect();
        text.push_str(&format!("cost {:.4}\n", path.cost));
        text
    }

    #[track_caller]
    fn check_path(map: &str, start: Cell, goal: Cell, traversal: Traversal, expect: Expect) {
        let belief = belief_from_ascii(map);
        let path = Planner::new().astar(&belief, start, goal, traversal);
        match path {
            Some(p) => expect.assert_eq(&draw(&belief, start, &p)),
            None => expect.assert_eq("none\n"),
        }
    }

    #[test]
    fn astar_goes_around_walls_without_cutting_corners() {
        check_path(
            "
            .......
            .####..
            ....#..
            .#..#..
            .#.....
            ",
            Cell::new(0, 4),
            Cell::new(6, 0),
            Traversal::KnownFree,
            expect![[r#"
                ******G
                *####..
                *...#..
                *#..#..
                S#.....
                cost 10.0000
            "#]],
        );
    }

    /// In an open room many paths are equally short; which one A* returns follows from its
    /// heuristic and its tie-breaking (deeper nodes first, then lower indices), and the
    /// robots walk it, so it is pinned here.
    #[test]
    fn astar_picks_one_of_many_equally_short_paths_in_an_open_room() {
        check_path(
            "
            ........
            ........
            ........
            ........
            ........
            ",
            Cell::new(0, 0),
            Cell::new(7, 3),
            Traversal::KnownFree,
            expect![[r#"
                S****...
                .....*..
                ......*.
                .......G
                ........
                cost 8.2426
            "#]],
        );
    }

    /// Among heap entries of equal f, A* expands the deeper one first (`open_entry`): in an
    /// open room, where the heuristic is exact, it then walks straight down one shortest
    /// path and settles little more than that path's cells.
    #[test]
    fn astar_expands_deeper_nodes_first_among_equal_estimates() {
        let belief = belief_from_ascii(
            "
            ..........
            ..........
            ..........
            ..........
            ..........
            ..........
            ",
        );
        let mut planner = Planner::new();
        let path = planner
            .astar(
                &belief,
                Cell::new(0, 0),
                Cell::new(9, 4),
                Traversal::KnownFree,
            )
            .expect("open room");
        let settled = (0..belief.len())
            .filter(|&i| planner.search.settled(i))
            .count();
        assert!(settled <= path.cells.len() + 1, "settled {settled} cells");
    }

    /// The A* heuristic is the exact path length where nothing is in the way: the keys a
    /// full search settles on an open grid.
    #[test]
    fn the_heuristic_is_the_obstacle_free_path_length() {
        let (w, h) = (7u32, 5u32);
        for start in [Cell::new(0, 0), Cell::new(3, 2), Cell::new(6, 1)] {
            let mut search = Search::default();
            search.begin(w, h);
            let start_idx = search.index(start).expect("inside");
            let no_goal: Option<fn(usize) -> bool> = None;
            search.dijkstra(|_| true, start_idx, no_goal, f64::INFINITY);
            for y in 0..h as i32 {
                for x in 0..w as i32 {
                    let idx = search.index(Cell::new(x, y)).expect("inside");
                    assert_eq!(
                        search.nodes[idx].key,
                        octile_key(start.x, start.y, x, y),
                        "from {start} to ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn astar_refuses_a_diagonal_squeeze_between_two_obstacles() {
        check_path(
            "
            .#
            #.
            ",
            Cell::new(0, 0),
            Cell::new(1, 1),
            Traversal::KnownFree,
            expect![[r#"
                none
            "#]],
        );
    }

    #[test]
    fn known_free_planning_avoids_unknown_but_optimistic_crosses_it() {
        let map = "
            ..???..
            ..???..
            .......
            ";
        check_path(
            map,
            Cell::new(0, 0),
            Cell::new(6, 0),
            Traversal::KnownFree,
            expect![[r#"
                S.???.G
                .*???*.
                .*****.
                cost 8.8284
            "#]],
        );
        check_path(
            map,
            Cell::new(0, 0),
            Cell::new(6, 0),
            Traversal::Optimistic,
            expect![[r#"
                S*****G
                ..???..
                .......
                cost 6.0000
            "#]],
        );
    }

    #[test]
    fn start_equal_to_goal_is_an_empty_path_and_blocked_goals_are_none() {
        let belief = belief_from_ascii(
            "
            ..#
            ###
            ..?
            ",
        );
        let mut planner = Planner::new();
        let here = Cell::new(0, 0);
        assert_eq!(
            planner.astar(&belief, here, here, Traversal::KnownFree),
            Some(Path::default())
        );
        // Occupied goal, unknown goal, unreachable goal, goal outside the grid.
        for goal in [
            Cell::new(2, 0),
            Cell::new(2, 2),
            Cell::new(0, 2),
            Cell::new(5, 0),
        ] {
            assert_eq!(
                planner.astar(&belief, here, goal, Traversal::KnownFree),
                None
            );
        }
        assert!(
            planner
                .astar(&belief, here, Cell::new(1, 0), Traversal::KnownFree)
                .is_some()
        );
    }

    /// On an open grid many shortest paths tie and several goals are equally near: A*
    /// toward the goals returns the goal with the smallest index, by the path Dijkstra
    /// returns, and settles far fewer cells.
    #[test]
    fn astar_toward_goals_breaks_ties_as_dijkstra_does_and_settles_less() {
        let (w, h) = (40u32, 40u32);
        let passable = |_: usize| true;
        let start = Cell::new(20, 20);
        // Four goals 9 steps away (two diagonal-rich, two straight), and a far one.
        let goals = [
            Cell::new(29, 23),
            Cell::new(11, 17),
            Cell::new(23, 11),
            Cell::new(17, 29),
            Cell::new(0, 0),
        ];
        let idx: Vec<usize> = goals
            .iter()
            .map(|c| (c.y as u32 * w + c.x as u32) as usize)
            .collect();
        let mut astar = Planner::new();
        let a = astar.nearest_among_by(w, h, passable, start, idx.iter().copied());
        let mut dijkstra = Planner::new();
        let b = dijkstra.nearest_by(w, h, passable, start, |i| idx.contains(&i));
        assert_eq!(a, b);
        let path = a.expect("reachable");
        assert_eq!(
            path.cells.last(),
            Some(&Cell::new(23, 11)),
            "the smallest index of the tie"
        );
        let settled = |p: &Planner| {
            (0..(w * h) as usize)
                .filter(|&i| p.search.settled(i))
                .count()
        };
        let (sa, sb) = (settled(&astar), settled(&dijkstra));
        assert!(sa * 2 < sb, "A* settled {sa} cells, Dijkstra {sb}");
    }

    #[test]
    fn nearest_prefers_lower_cost_then_lower_row_major_index() {
        let belief = belief_from_ascii(
            "
            .....
            .....
            .....
            ",
        );
        let start = Cell::new(2, 1);
        let mut planner = Planner::new();
        // (2, 0) and (2, 2) cost 1 each: the smaller row-major index wins.
        let candidates = [Cell::new(2, 2), Cell::new(0, 0), Cell::new(2, 0)];
        let path = planner
            .nearest(&belief, start, Traversal::KnownFree, &candidates)
            .expect("reachable");
        assert_eq!(path.cells, vec![Cell::new(2, 0)]);
        let mut field = DistanceField::new();
        field.compute(&belief, start, Traversal::KnownFree);
        assert_eq!(field.nearest_of(&candidates), Some((Cell::new(2, 0), 1.0)));
        assert_eq!(
            planner.nearest(&belief, start, Traversal::KnownFree, &[]),
            None
        );
    }

    #[test]
    fn distance_field_cutoff_settles_only_nearby_cells() {
        let belief = belief_from_ascii(".........");
        let mut field = DistanceField::new();
        let cells = belief.cells();
        field.compute_by(9, 1, |i| cells[i] == Belief::Free, Cell::new(0, 0), 3.0);
        assert_eq!(field.dist(Cell::new(3, 0)), Some(3.0));
        assert_eq!(field.dist(Cell::new(4, 0)), None);
        assert_eq!(field.start(), Some(Cell::new(0, 0)));
        field.compute_by(9, 1, |i| cells[i] == Belief::Free, Cell::new(5, 0), 3.0);
        assert_eq!(field.start(), Some(Cell::new(5, 0)));
        assert_eq!(field.dist(Cell::new(2, 0)), Some(3.0));
        assert_eq!(field.dist(Cell::new(1, 0)), None);
        let diagonal = belief_from_ascii(
            "
            ...
            ...
            ...
            ",
        );
        let cells = diagonal.cells();
        field.compute_by(
            3,
            3,
            |i| cells[i] == Belief::Free,
            Cell::new(0, 0),
            2.0 * SQRT_2,
        );
        assert_eq!(field.dist(Cell::new(2, 2)), Some(2.0 * SQRT_2));
    }

    /// A random grid of passable flags with a start and a goal.
    fn arb_grid(max: u32) -> impl Strategy<Value = (Grid<bool>, Cell, Cell)> {
        (1u32..max, 1u32..max, 0u32..60).prop_flat_map(|(w, h, density)| {
            (
                proptest::collection::vec(0u32..100, (w * h) as usize),
                0..w as i32,
                0..h as i32,
                0..w as i32,
                0..h as i32,
            )
                .prop_map(move |(rolls, sx, sy, gx, gy)| {
                    let cells = rolls.into_iter().map(|r| r >= density).collect();
                    let grid = Grid::from_vec(w, h, cells).expect("sized");
                    (grid, Cell::new(sx, sy), Cell::new(gx, gy))
                })
        })
    }

    /// Independent reference: Bellman-Ford relaxation of every allowed step until nothing
    /// changes, in plain `f64`.
    fn bellman_ford(grid: &Grid<bool>, start: Cell) -> Grid<f64> {
        let mut dist = Grid::new(grid.width(), grid.height(), f64::INFINITY);
        dist[start] = 0.0;
        let passable = |c: Cell| grid.get(c) == Some(true);
        loop {
            let mut changed = false;
            for (c, _) in grid.iter() {
                if dist[c].is_infinite() {
                    continue;
                }
                for n in c.neighbors8() {
                    if step_allowed(c, n, passable) {
                        let d = dist[c] + c.step_length(n);
                        if d < dist[n] - 1e-12 {
                            dist[n] = d;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                return dist;
            }
        }
    }

    /// Checks that `path` is a valid walk from `start` on `grid` and returns its length.
    fn walk_length(grid: &Grid<bool>, start: Cell, path: &Path) -> Result<f64, TestCaseError> {
        let passable = |c: Cell| grid.get(c) == Some(true);
        let mut at = start;
        let mut length = 0.0;
        for &next in &path.cells {
            prop_assert!(step_allowed(at, next, passable), "step {} -> {}", at, next);
            prop_assert_ne!(at, next);
            length += at.step_length(next);
            at = next;
        }
        Ok(length)
    }

    proptest! {
        #[test]
        fn astar_matches_dijkstra_and_returns_valid_paths((grid, start, goal) in arb_grid(24)) {
            let cells = grid.cells();
            let passable = |i: usize| cells[i];
            let (w, h) = (grid.width(), grid.height());
            let path = Planner::new().astar_by(w, h, passable, start, goal);
            let mut field = DistanceField::new();
            field.compute_by(w, h, passable, start, f64::INFINITY);
            let expected = if start == goal { Some(0.0) } else if grid[goal] {
                field.dist(goal)
            } else {
                None
            };
            prop_assert_eq!(path.as_ref().map(|p| p.cost), expected);
            if let Some(path) = &path {
                let length = walk_length(&grid, start, path)?;
                prop_assert!((length - path.cost).abs() < 1e-9);
                prop_assert_eq!(path.cells.last().copied().unwrap_or(start), goal);
                let via_field = field.path_to(goal).expect("reachable in the field");
                prop_assert_eq!(via_field.cost, path.cost);
                prop_assert!((walk_length(&grid, start, &via_field)? - path.cost).abs() < 1e-9);
            }
        }

        #[test]
        fn distance_field_matches_bellman_ford((grid, start, _goal) in arb_grid(9)) {
            let cells = grid.cells();
            let mut field = DistanceField::new();
            field.compute_by(grid.width(), grid.height(), |i| cells[i], start, f64::INFINITY);
            let reference = bellman_ford(&grid, start);
            for (c, _) in grid.iter() {
                match field.dist(c) {
                    Some(d) => prop_assert!((d - reference[c]).abs() < 1e-9, "{}: {} vs {}", c, d, reference[c]),
                    None => prop_assert!(reference[c].is_infinite(), "{} unreachable", c),
                }
            }
        }

        #[test]
        fn nearest_search_agrees_with_the_distance_field(
            (grid, start, _goal) in arb_grid(20),
            picks in proptest::collection::vec(any::<proptest::sample::Index>(), 0..12),
        ) {
            let belief = grid.map(|free| if free { Belief::Free } else { Belief::Occupied });
            let candidates: Vec<Cell> = picks.iter().map(|p| belief.cell_of(p.index(belief.len()))).collect();
            let mut field = DistanceField::new();
            field.compute(&belief, start, Traversal::KnownFree);
            // Brute force over the candidates: minimum (cost, row-major index).
            let brute = candidates.iter()
                .filter_map(|&c| field.dist(c).map(|d| (d, belief.index_of(c), c)))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .map(|(d, _, c)| (c, d));
            prop_assert_eq!(field.nearest_of(&candidates), brute);
            let found = Planner::new().nearest(&belief, start, Traversal::KnownFree, &candidates);
            prop_assert_eq!(
                found.map(|p| (p.cells.last().copied().unwrap_or(start), p.cost)),
                brute
            );
        }

        /// The search from the goals toward the start finds what Dijkstra from the start
        /// finds, the same goal by the same path (cells and cost), on open and cluttered
        /// grids, from passable and blocked starts, with goals that are blocked, repeated,
        /// outside the grid, the start itself or none at all, and with scratch left over
        /// from an earlier search.
        #[test]
        fn the_search_from_the_goals_finds_the_path_dijkstra_finds(
            (grid, start, _goal) in arb_grid(40),
            picks in proptest::collection::vec(any::<proptest::sample::Index>(), 0..40),
            (other, other_start, _) in arb_grid(12),
            earlier in proptest::collection::vec(any::<proptest::sample::Index>(), 0..5),
            outside in any::<bool>(),
            start_state in 0u8..3,
            goal_at_start in prop::bool::weighted(0.15),
        ) {
            // The start as drawn, blocked, or free (a blocked start changes the corner rule of
            // the steps around it).
            let mut grid = grid;
            match start_state {
                1 => grid[start] = false,
                2 => grid[start] = true,
                _ => {}
            }
            let cells = grid.cells();
            let passable = |i: usize| cells[i];
            let (w, h) = (grid.width(), grid.height());
            let mut goals: Vec<Cell> = picks.iter().map(|p| grid.cell_of(p.index(grid.len()))).collect();
            if outside {
                goals.push(Cell::new(w as i32, 0));
                goals.push(Cell::new(-1, -1));
            }
            if goal_at_start {
                goals.push(start);
            }
            let goal_idx: Vec<usize> = goals.iter().filter(|&&c| grid.contains(c)).map(|&c| grid.index_of(c)).collect();
            // Scratch left by searches on a grid of another size and on this one.
            let mut planner = Planner::new();
            let other_cells = other.cells();
            let old = earlier.iter().map(|p| p.index(other.len()));
            planner.nearest_among_by(other.width(), other.height(), |i| other_cells[i], other_start, old);
            let old = earlier.iter().map(|p| p.index(grid.len()));
            planner.nearest_among_by(w, h, passable, start, old);
            let beyond = outside.then_some([grid.len(), grid.len() + 3]).into_iter().flatten();
            let a = planner.nearest_among_by(w, h, passable, start, goal_idx.iter().copied().chain(beyond));
            let b = Planner::new().nearest_by(w, h, passable, start, |i| goal_idx.contains(&i));
            prop_assert_eq!(&a, &b);
        }

        /// A* toward one goal returns the path the bucket Dijkstra stopped at that goal
        /// returns (the same cells, not only the same cost), for goals that are blocked,
        /// unreachable, the start itself or outside the grid, with scratch left over from an
        /// earlier search.
        #[test]
        fn astar_toward_one_goal_finds_the_path_dijkstra_finds(
            (grid, start, goal) in arb_grid(40),
            earlier in any::<proptest::sample::Index>(),
            at_start in any::<bool>(),
            outside in any::<bool>(),
        ) {
            let cells = grid.cells();
            let passable = |i: usize| cells[i];
            let (w, h) = (grid.width(), grid.height());
            let goal = match (at_start, outside) {
                (true, _) => start,
                (false, true) => Cell::new(w as i32, 0),
                (false, false) => goal,
            };
            let mut planner = Planner::new();
            planner.toward_by(w, h, passable, start, grid.cell_of(earlier.index(grid.len())));
            let a = planner.toward_by(w, h, passable, start, goal);
            let b = grid.contains(goal).then(|| grid.index_of(goal)).and_then(|g| {
                Planner::new().nearest_by(w, h, passable, start, |i| i == g)
            });
            prop_assert_eq!(&a, &b);
        }

        /// A field stopped after the bucket of whole-cell cost `j - 1` (the `j`-th call of
        /// `done`) holds exactly the cells cheaper than `j`, with the full field's costs and
        /// paths, and `done` saw each of them.
        #[test]
        fn a_field_stopped_after_a_whole_cell_equals_the_full_field_below_it(
            (grid, start, _goal) in arb_grid(40),
            j in 1usize..30,
        ) {
            let cells = grid.cells();
            let passable = |i: usize| cells[i];
            let (w, h) = (grid.width(), grid.height());
            let mut full = DistanceField::new();
            full.compute_by(w, h, passable, start, f64::INFINITY);
            let mut partial = DistanceField::new();
            let (mut calls, mut seen) = (0usize, std::collections::HashSet::new());
            partial.compute_until(w, h, passable, start, |batch: &[u32]| {
                calls += 1;
                seen.extend(batch.iter().copied());
                calls == j
            });
            for (c, _) in grid.iter() {
                let want = full.dist(c).filter(|&d| d < j as f64 - 1e-9);
                prop_assert_eq!(partial.dist(c), want, "cell {:?}", c);
                if want.is_some() {
                    prop_assert_eq!(partial.path_to(c), full.path_to(c));
                    prop_assert!(seen.contains(&(grid.index_of(c) as u32)));
                }
            }
        }

        #[test]
        fn bucket_dijkstra_settles_like_the_heap_search(
            (grid, start, _goal) in arb_grid(40),
            picks in proptest::collection::vec(any::<proptest::sample::Index>(), 0..6),
            cutoff in prop_oneof![Just(f64::INFINITY), 0.0f64..30.0],
        ) {
            let cells = grid.cells();
            let passable = |i: usize| cells[i];
            let (w, h) = (grid.width(), grid.height());
            let start_idx = grid.index_of(start);
            let goals: Vec<usize> = picks.iter().map(|p| p.index(grid.len())).collect();
            let is_goal = |i: usize| goals.contains(&i);
            // The heap search with a zero heuristic is the reference (the code before the
            // bucket queue). A field settles the same cells with the same costs and parents;
            // a goal search finds the same goal with the same path.
            let mut heap = Search::default();
            let mut bucket = Search::default();
            heap.begin(w, h);
            bucket.begin(w, h);
            let a = heap.run(passable, start_idx, |_, _| 0, |_| false, cutoff, false);
            let b = bucket.dijkstra(passable, start_idx, None::<fn(usize) -> bool>, cutoff);
            prop_assert_eq!(a, b);
            for idx in 0..grid.len() {
                prop_assert_eq!(heap.settled(idx), bucket.settled(idx), "cell {}", idx);
                if heap.settled(idx) {
                    let (p, q) = (heap.nodes[idx], bucket.nodes[idx]);
                    prop_assert_eq!((p.key, p.diag), (q.key, q.diag));
                    if idx != start_idx {
                        prop_assert_eq!(heap.parent(idx), bucket.parent(idx), "cell {}", idx);
                    }
                }
            }
            heap.begin(w, h);
            bucket.begin(w, h);
            let a = heap.run(passable, start_idx, |_, _| 0, is_goal, cutoff, false);
            let b = bucket.dijkstra(passable, start_idx, Some(is_goal), cutoff);
            prop_assert_eq!(a, b);
            if let Some(goal) = a {
                prop_assert_eq!(heap.path_to(goal), bucket.path_to(goal));
            }
        }

        #[test]
        fn flood_fill_reaches_exactly_the_cells_the_distance_field_reaches(
            (grid, start, _goal) in arb_grid(30),
        ) {
            let cells = grid.cells();
            let (w, h) = (grid.width(), grid.height());
            let mut field = DistanceField::new();
            field.compute_by(w, h, |i| cells[i], start, f64::INFINITY);
            let mut reach = Reachable::new();
            reach.compute_by(w, h, |i| cells[i], start);
            for (c, _) in grid.iter() {
                prop_assert_eq!(reach.contains(c), field.dist(c).is_some(), "{}", c);
            }
        }

        #[test]
        fn growing_the_reachable_set_equals_filling_again(
            (grid, start, _goal) in arb_grid(24),
            opened in proptest::collection::vec(any::<proptest::sample::Index>(), 0..40),
        ) {
            let mut grid = grid;
            let (w, h) = (grid.width(), grid.height());
            let mut grown = Reachable::new();
            {
                let cells = grid.cells();
                grown.compute_by(w, h, |i| cells[i], start);
            }
            for pick in opened {
                let idx = pick.index(grid.len());
                grid[idx] = true;
                let cells = grid.cells();
                grown.grow_by(|i| cells[i], idx);
                let mut fresh = Reachable::new();
                fresh.compute_by(w, h, |i| cells[i], start);
                for i in 0..grid.len() {
                    prop_assert_eq!(grown.contains_index(i), fresh.contains_index(i), "cell {}", i);
                }
            }
        }

        #[test]
        fn reused_planner_gives_identical_answers(
            (grid_a, start_a, goal_a) in arb_grid(16),
            (grid_b, start_b, goal_b) in arb_grid(16),
        ) {
            let (cells_a, cells_b) = (grid_a.cells(), grid_b.cells());
            let mut planner = Planner::new();
            let first = planner.astar_by(grid_a.width(), grid_a.height(), |i| cells_a[i], start_a, goal_a);
            let other = planner.astar_by(grid_b.width(), grid_b.height(), |i| cells_b[i], start_b, goal_b);
            let again = planner.astar_by(grid_a.width(), grid_a.height(), |i| cells_a[i], start_a, goal_a);
            prop_assert_eq!(&first, &again);
            let fresh = Planner::new().astar_by(grid_b.width(), grid_b.height(), |i| cells_b[i], start_b, goal_b);
            prop_assert_eq!(other, fresh);
        }
    }
}
