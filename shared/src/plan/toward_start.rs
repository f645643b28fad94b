//! The nearest of many goals by a search that starts at every goal and runs toward the
//! robot, with the octile distance to the robot's cell as heuristic (one subtraction per
//! node instead of a query of the distance to a whole goal set).
//!
//! The answer is the forward search's, cell for cell: the goal with the smallest `(key,
//! index)` among the nearest and the path [`Search::canonical_parent`] reads after a
//! Dijkstra from the start. Steps are symmetric (a diagonal needs both orthogonal cells it
//! passes between, whichever way it is taken), so the backward search's key `D(c)` is the
//! distance from `c` to the nearest goal, and `D(start) = D*` is the forward answer's cost.
//! Going on through every tie of `f` settles every cell `c` with `D(c) + octile(c, start) <=
//! D*`, which includes every cell on a shortest path from the start to a nearest goal: on
//! such a path `dist(start, c) + D(c) = D*`, and the octile distance never exceeds
//! `dist(start, c)`. Those cells are exactly the ones reached from the start by *tight*
//! steps, from `c` to a neighbour `n` with `D(n) + step = D(c)` (a tight walk from the start
//! cannot leave them: `dist(start, n) <= D* - D(n)` along it, and the triangle inequality
//! gives the other side), and on them `dist(start, c) = D* - D(c)`. So:
//! - the nearest goals are the cells with `D = 0` the tight walk reaches, and the forward
//!   answer is the one with the smallest index (all have the key `D*`);
//! - the forward parent of a path cell `c` is, of its neighbours `m` the walk reached with
//!   `D(m) = D(c) + step(m, c)` over an allowed step, the one with the smallest `(D* - D(m),
//!   m)`: exactly the candidates and the order of [`Search::canonical_parent`].
//!
//! The start is the backward search's target: it is entered whether or not it is passable
//! (the robot stands on it), never expanded, and counts with its own passability in the
//! corner rule of the steps around it, as in the forward search. A cell whose way to the
//! goals would pass through the start then gets a key above its true distance; no such cell
//! lies on a shortest path from the start, and a key above the true distance can never make
//! a step look tight, so nothing read from the search changes.

use super::open::Open;
use super::steps::Steps;
use super::{DIAG, NodeState, ORTH, Path, Search, octile_key};

/// The cells the tight walk reached (stamped with the current epoch), and its stack.
#[derive(Debug, Clone, Default)]
pub(super) struct Tight {
    stamp: Vec<u32>,
    epoch: u32,
    stack: Vec<u32>,
}

impl Tight {
    fn begin(&mut self, n_cells: usize) {
        if self.stamp.len() != n_cells {
            self.stamp.clear();
            self.stamp.resize(n_cells, 0);
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
        self.stack.clear();
    }

    /// Marks `idx`; true if it was not marked yet.
    fn mark(&mut self, idx: usize) -> bool {
        let fresh = self.stamp[idx] != self.epoch;
        self.stamp[idx] = self.epoch;
        fresh
    }

    fn has(&self, idx: usize) -> bool {
        self.stamp[idx] == self.epoch
    }
}

fn step_key(diagonal: bool) -> u64 {
    if diagonal { DIAG } else { ORTH }
}

impl Search {
    /// The cheapest path from `start` to any of `goals` (row-major indices; repeats and
    /// indices beyond the grid ignored, goals other than `start` must be passable), ties to
    /// the smallest index, with the forward search's path (see the module header). `begin`
    /// must have sized the search for the grid.
    pub(super) fn nearest_toward_start(
        &mut self,
        passable: impl Fn(usize) -> bool,
        start: usize,
        goals: impl IntoIterator<Item = usize>,
        tight: &mut Tight,
    ) -> Option<Path> {
        let (w, h) = (self.width as usize, self.height as usize);
        let n_cells = w * h;
        let steps = Steps::new(w, h);
        let (open, closed) = (self.open, self.closed());
        let s = self.cell(start);
        let mut list = std::mem::take(&mut self.radix);
        list.clear();
        for g in goals {
            if g == start {
                self.radix = list;
                return Some(Path::default());
            }
            if g >= n_cells || self.nodes[g].stamp == open || !passable(g) {
                continue;
            }
            self.nodes[g] = NodeState {
                key: 0,
                diag: 0,
                stamp: open,
            };
            let c = self.cell(g);
            list.push(octile_key(c.x, c.y, s.x, s.y), 0, g as u32);
        }
        // Every node with `f` at most the start's key is settled (the loop ends at the first
        // `f` beyond it).
        let mut best: Option<u64> = None;
        while let Some((f, idx)) = list.pop() {
            let node = self.nodes[idx];
            if node.stamp == closed {
                continue;
            }
            if best.is_some_and(|key| f > key) {
                break;
            }
            self.nodes[idx].stamp = closed;
            if idx == start {
                best = Some(node.key);
                continue;
            }
            let nodes = &mut self.nodes;
            steps.each(idx, &passable, |n, nx, ny, diagonal, open_n| {
                if !open_n && n != start {
                    return;
                }
                let state = &mut nodes[n];
                if state.stamp == closed {
                    return;
                }
                let key = node.key + step_key(diagonal);
                if state.stamp != open || key < state.key {
                    *state = NodeState {
                        key,
                        diag: node.diag + u32::from(diagonal),
                        stamp: open,
                    };
                    list.push(key + octile_key(nx, ny, s.x, s.y), key, n as u32);
                }
            });
        }
        self.radix = list;
        let d_star = best?;

        // The tight walk from the start, and the nearest goal with the smallest index.
        tight.begin(n_cells);
        tight.mark(start);
        tight.stack.push(start as u32);
        let mut goal: Option<usize> = None;
        while let Some(c) = tight.stack.pop() {
            let c = c as usize;
            let key = self.nodes[c].key;
            if key == 0 {
                goal = Some(goal.map_or(c, |g| g.min(c)));
                continue;
            }
            let nodes = &self.nodes;
            let Tight {
                stamp,
                epoch,
                stack,
            } = &mut *tight;
            steps.each(c, &passable, |n, _, _, diagonal, open_n| {
                let state = nodes[n];
                if open_n
                    && state.stamp == closed
                    && state.key + step_key(diagonal) == key
                    && stamp[n] != *epoch
                {
                    stamp[n] = *epoch;
                    stack.push(n as u32);
                }
            });
        }

        // The forward parents, from the goal back to the start.
        let mut idx = goal?;
        let end = self.nodes[start];
        let mut cells = Vec::with_capacity((end.orth() + end.diag) as usize);
        while idx != start {
            cells.push(self.cell(idx));
            let key = self.nodes[idx].key;
            let nodes = &self.nodes;
            let mut parent: Option<(u64, usize)> = None;
            steps.each(idx, &passable, |m, _, _, diagonal, _| {
                if tight.has(m) && nodes[m].key == key + step_key(diagonal) {
                    let candidate = (d_star - nodes[m].key, m);
                    if parent.is_none_or(|p| candidate < p) {
                        parent = Some(candidate);
                    }
                }
            });
            idx = parent?.1;
        }
        cells.reverse();
        debug_assert_eq!(cells.len(), (end.orth() + end.diag) as usize);
        Some(Path {
            cells,
            cost: end.cost(),
        })
    }
}
