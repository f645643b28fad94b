//! The A* heuristic of a nearest-goal search: the exact obstacle-free (octile) distance from
//! a cell to the nearest cell of a goal set, in the planner's fixed-point metric.
//!
//! A distance to a set is consistent (it changes by at most one step's cost between
//! neighbours) and never exceeds a path's cost, so A* with it returns the same nearest goal
//! and the same costs as Dijkstra while settling far fewer cells: in the `nf` episodes of
//! `dme bench sim` about 130 cells per search instead of about 2 400.
//!
//! A query scans only the goals that can be nearest for some cell of its 8 x 8 block. For a
//! block `Q`, let `U` be the smallest, over the goals, of the largest distance from a cell
//! of `Q` to that goal: every cell of `Q` has a goal within `U`, so only goals whose
//! distance to the rectangle `Q` is at most `U` can be nearest. That candidate list is
//! built the first time a cell of `Q` is asked about and reused for the block's other
//! cells.

use super::{DIAG, ORTH};

/// Side of the query blocks and of the goal groups, in cells (a power of two).
const BLOCK_SHIFT: u32 = 3;

/// The fixed-point octile length of a displacement `(dx, dy)`, both non-negative.
#[inline(always)]
fn octile(dx: u32, dy: u32) -> u64 {
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    u64::from(hi) * ORTH + u64::from(lo) * (DIAG - ORTH)
}

/// The distance along one axis from the coordinate `v` to the interval `[lo, hi]`.
#[inline(always)]
fn gap(v: i32, lo: i32, hi: i32) -> u32 {
    (lo - v).max(v - hi).max(0).unsigned_abs()
}

/// The farthest distance along one axis from the coordinate `v` to a point of `[lo, hi]`.
#[inline(always)]
fn reach(v: i32, lo: i32, hi: i32) -> u32 {
    v.abs_diff(lo).max(v.abs_diff(hi))
}

/// An inclusive rectangle of cells.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    /// The smallest distance from a cell of the rectangle to `(x, y)`.
    fn gap_to(self, (x, y): (i32, i32)) -> u64 {
        octile(gap(x, self.x0, self.x1), gap(y, self.y0, self.y1))
    }

    /// The largest distance from a cell of the rectangle to `(x, y)`.
    fn reach_to(self, (x, y): (i32, i32)) -> u64 {
        octile(reach(x, self.x0, self.x1), reach(y, self.y0, self.y1))
    }

    /// The smallest distance between a cell of each rectangle.
    fn gap_to_rect(self, o: Rect) -> u64 {
        let dx = (o.x0 - self.x1).max(self.x0 - o.x1).max(0).unsigned_abs();
        let dy = (o.y0 - self.y1).max(self.y0 - o.y1).max(0).unsigned_abs();
        octile(dx, dy)
    }
}

/// The goals of one 8 x 8 block: their bounding rectangle and their range in
/// [`GoalDistance::members`].
#[derive(Debug, Clone, Copy)]
struct Group {
    rect: Rect,
    start: u32,
    end: u32,
}

/// Distances to the nearest of a set of goal cells, with per-block candidate lists.
#[derive(Debug, Clone, Default)]
pub(super) struct GoalDistance {
    /// Grid size, and blocks per row.
    width: u32,
    height: u32,
    blocks_x: u32,
    /// The goals as pushed, with their block.
    pushed: Vec<(u32, (i32, i32))>,
    /// True once `pushed` is grouped (at the first query).
    sealed: bool,
    /// Goals per block while grouping; all zero between searches.
    counts: Vec<u32>,
    /// The goals grouped by block, and the groups.
    members: Vec<(i32, i32)>,
    groups: Vec<Group>,
    /// For each query block: the epoch its candidate list was built in, and the list's
    /// range in `pool`.
    built: Vec<u32>,
    range: Vec<(u32, u32)>,
    /// Candidates with their distance to their block's centre.
    pool: Vec<(u64, (i32, i32))>,
    /// Each cell's distance, valid when its stamp is the epoch (a search asks for a cell's
    /// distance again whenever it finds a cheaper way to it).
    memo_stamp: Vec<u32>,
    memo: Vec<u64>,
    epoch: u32,
}

impl GoalDistance {
    /// Starts a new goal set on a `width` x `height` grid (the goals follow with
    /// [`GoalDistance::push`]).
    pub(super) fn begin(&mut self, width: u32, height: u32) {
        self.pushed.clear();
        self.sealed = false;
        self.pool.clear();
        self.width = width;
        self.height = height;
        self.blocks_x = width.div_ceil(1 << BLOCK_SHIFT);
        let n_blocks = self.blocks_x as usize * height.div_ceil(1 << BLOCK_SHIFT) as usize;
        let n_cells = width as usize * height as usize;
        if self.built.len() != n_blocks || self.memo.len() != n_cells {
            self.built.clear();
            self.built.resize(n_blocks, 0);
            self.range.resize(n_blocks, (0, 0));
            self.counts.clear();
            self.counts.resize(n_blocks, 0);
            self.memo_stamp.clear();
            self.memo_stamp.resize(n_cells, 0);
            self.memo.resize(n_cells, 0);
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.built.fill(0);
            self.memo_stamp.fill(0);
            self.epoch = 1;
        }
    }

    /// The block of the cell `(x, y)` (inside the grid).
    fn block_of(&self, x: i32, y: i32) -> usize {
        (y as u32 >> BLOCK_SHIFT) as usize * self.blocks_x as usize
            + (x as u32 >> BLOCK_SHIFT) as usize
    }

    /// Adds a goal cell (inside the grid); every goal comes before the first query.
    pub(super) fn push(&mut self, x: i32, y: i32) {
        debug_assert!(!self.sealed, "a goal pushed after a query");
        let block = self.block_of(x, y) as u32;
        self.pushed.push((block, (x, y)));
    }

    /// True if no goal was added.
    pub(super) fn is_empty(&self) -> bool {
        self.pushed.is_empty()
    }

    /// The fixed-point octile distance from `(x, y)` (inside the grid) to the nearest goal;
    /// 0 when there is none.
    pub(super) fn distance(&mut self, x: i32, y: i32) -> u64 {
        let cell = y as usize * self.width as usize + x as usize;
        if self.memo_stamp[cell] == self.epoch {
            return self.memo[cell];
        }
        let block = self.block_of(x, y);
        if self.built[block] != self.epoch {
            self.build(block);
        }
        let (lo, hi) = self.range[block];
        let mut best = if lo == hi { 0 } else { u64::MAX };
        // Candidates in order of their distance `d` to the block's centre `c`, `r` away from
        // this cell: by the triangle inequality a candidate is at least `d - r` away, so none
        // after one with `d - r` at least the best so far can be nearer.
        let (cx, cy) = self.centre(block);
        let r = octile(cx.abs_diff(x), cy.abs_diff(y));
        for &(d, (gx, gy)) in &self.pool[lo as usize..hi as usize] {
            if d >= best.saturating_add(r) {
                break;
            }
            best = best.min(octile(gx.abs_diff(x), gy.abs_diff(y)));
        }
        self.memo_stamp[cell] = self.epoch;
        self.memo[cell] = best;
        best
    }

    /// Groups the goals by block (a counting sort), once per goal set.
    fn seal(&mut self) {
        /// Marks a block's entry of `counts` as holding its group's index.
        const TAG: u32 = 1 << 31;
        self.sealed = true;
        self.members.clear();
        self.members.resize(self.pushed.len(), (0, 0));
        self.groups.clear();
        for &(block, _) in &self.pushed {
            self.counts[block as usize] += 1;
        }
        let mut next = 0u32;
        for &(block, (x, y)) in &self.pushed {
            let entry = &mut self.counts[block as usize];
            if *entry & TAG == 0 {
                // The block's first goal: its group takes the next `count` slots.
                self.groups.push(Group {
                    rect: Rect {
                        x0: x,
                        y0: y,
                        x1: x,
                        y1: y,
                    },
                    start: next,
                    end: next,
                });
                next += *entry;
                *entry = TAG | (self.groups.len() as u32 - 1);
            }
            let g = &mut self.groups[(*entry & !TAG) as usize];
            self.members[g.end as usize] = (x, y);
            g.end += 1;
            let r = &mut g.rect;
            r.x0 = r.x0.min(x);
            r.y0 = r.y0.min(y);
            r.x1 = r.x1.max(x);
            r.y1 = r.y1.max(y);
        }
        for &(block, _) in &self.pushed {
            self.counts[block as usize] = 0;
        }
    }

    /// The centre of `block` (a cell of its full square, which may lie beyond the grid).
    fn centre(&self, block: usize) -> (i32, i32) {
        let half = 1i32 << (BLOCK_SHIFT - 1);
        let bx = (block % self.blocks_x as usize) as i32;
        let by = (block / self.blocks_x as usize) as i32;
        ((bx << BLOCK_SHIFT) + half, (by << BLOCK_SHIFT) + half)
    }

    /// Builds the candidate list of `block` (see the module header).
    fn build(&mut self, block: usize) {
        if !self.sealed {
            self.seal();
        }
        let side = 1i32 << BLOCK_SHIFT;
        let (x0, y0) = (
            (block % self.blocks_x as usize) as i32 * side,
            (block / self.blocks_x as usize) as i32 * side,
        );
        let q = Rect {
            x0,
            y0,
            x1: (x0 + side - 1).min(self.width as i32 - 1),
            y1: (y0 + side - 1).min(self.height as i32 - 1),
        };
        // An upper bound on every cell's distance from one goal of each group, then the
        // exact bound `U` over the goals of the groups that can hold a goal within it.
        let members = &self.members;
        let loose = self
            .groups
            .iter()
            .map(|g| q.reach_to(members[g.start as usize]))
            .min()
            .unwrap_or(0);
        let near = |g: &&Group, bound: u64| q.gap_to_rect(g.rect) <= bound;
        let bound = self
            .groups
            .iter()
            .filter(|g| near(g, loose))
            .flat_map(|g| &members[g.start as usize..g.end as usize])
            .map(|&m| q.reach_to(m))
            .min()
            .unwrap_or(0);
        let start = self.pool.len();
        let (cx, cy) = self.centre(block);
        for g in self.groups.iter().filter(|g| near(g, bound)) {
            for &(gx, gy) in &members[g.start as usize..g.end as usize] {
                if q.gap_to((gx, gy)) <= bound {
                    let d = octile(gx.abs_diff(cx), gy.abs_diff(cy));
                    self.pool.push((d, (gx, gy)));
                }
            }
        }
        self.pool[start..].sort_unstable_by_key(|&(d, _)| d);
        let start = start as u32;
        self.range[block] = (start, self.pool.len() as u32);
        self.built[block] = self.epoch;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(goals: &[(i32, i32)], x: i32, y: i32) -> u64 {
        goals
            .iter()
            .map(|&(gx, gy)| octile(gx.abs_diff(x), gy.abs_diff(y)))
            .min()
            .unwrap_or(0)
    }

    /// The goals `picks` folded into a `width` x `height` grid, and a `GoalDistance` of them.
    fn goals_on(width: u32, height: u32, picks: &[(u32, u32)]) -> (Vec<(i32, i32)>, GoalDistance) {
        let goals: Vec<(i32, i32)> = picks
            .iter()
            .map(|&(a, b)| ((a % width) as i32, (b % height) as i32))
            .collect();
        let mut d = GoalDistance::default();
        d.begin(width, height);
        for &(x, y) in &goals {
            d.push(x, y);
        }
        (goals, d)
    }

    #[test]
    fn the_distance_is_the_octile_length_to_the_nearest_goal() {
        let mut d = GoalDistance::default();
        d.begin(20, 12);
        assert!(d.is_empty());
        assert_eq!(d.distance(3, 4), 0, "no goal: 0");
        d.begin(20, 12);
        d.push(19, 11);
        d.push(2, 0);
        assert!(!d.is_empty());
        assert_eq!(d.distance(2, 0), 0);
        assert_eq!(d.distance(5, 0), 3 * ORTH);
        assert_eq!(d.distance(4, 2), 2 * DIAG);
        assert_eq!(d.distance(18, 8), 2 * ORTH + DIAG);
        // A new goal set forgets the old one and its candidate lists.
        d.begin(20, 12);
        d.push(0, 11);
        assert_eq!(d.distance(2, 0), 9 * ORTH + 2 * DIAG);
        assert_eq!(d.distance(5, 0), 6 * ORTH + 5 * DIAG);
    }

    /// One `GoalDistance` reused on grids of other sizes (as one planner is): the same
    /// number of cells with more blocks, the same number of blocks with more cells.
    #[test]
    fn reuse_on_grids_of_other_sizes_gives_the_scanned_distances() {
        let mut d = GoalDistance::default();
        for (w, h) in [(7u32, 7u32), (8, 8), (24, 8), (16, 12), (3, 40)] {
            d.begin(w, h);
            let (right, bottom) = (w as i32 - 1, h as i32 - 1);
            let goals = [(0, 0), (right, bottom), (right / 2, 0)];
            for &(x, y) in &goals {
                d.push(x, y);
            }
            for y in 0..=bottom {
                for x in 0..=right {
                    assert_eq!(
                        d.distance(x, y),
                        brute(&goals, x, y),
                        "{w} x {h}: ({x}, {y})"
                    );
                }
            }
        }
    }

    proptest! {

        /// Each block's candidate list is exactly the goals within `U` of the block (`U` the
        /// smallest, over the goals, of the farthest distance from a cell of the block),
        /// sorted by their distance to the block's centre: the list the module header
        /// describes, no longer (which would only cost time) and in the order the early stop
        /// relies on.
        #[test]
        fn candidate_lists_hold_exactly_the_goals_that_can_be_nearest(
            width in 1u32..30,
            height in 1u32..30,
            picks in prop::collection::vec((0u32..900, 0u32..900), 1..25),
        ) {
            let (goals, mut d) = goals_on(width, height, &picks);
            let (bw, bh) = (width.div_ceil(8) as i32, height.div_ceil(8) as i32);
            for by in 0..bh {
                for bx in 0..bw {
                    let (x0, y0) = (bx * 8, by * 8);
                    let (x1, y1) = ((x0 + 7).min(width as i32 - 1), (y0 + 7).min(height as i32 - 1));
                    d.distance(x0, y0);
                    // Brute force over the block's cells.
                    let far = |g: (i32, i32)| {
                        (y0..=y1).flat_map(|y| (x0..=x1).map(move |x| (x, y)))
                            .map(|(x, y)| octile(g.0.abs_diff(x), g.1.abs_diff(y)))
                            .max()
                            .unwrap_or(0)
                    };
                    let near = |g: (i32, i32)| {
                        (y0..=y1).flat_map(|y| (x0..=x1).map(move |x| (x, y)))
                            .map(|(x, y)| octile(g.0.abs_diff(x), g.1.abs_diff(y)))
                            .min()
                            .unwrap_or(0)
                    };
                    let u = goals.iter().map(|&g| far(g)).min().unwrap_or(0);
                    let mut want: Vec<(i32, i32)> = goals.iter().copied().filter(|&g| near(g) <= u).collect();
                    let (lo, hi) = d.range[(by * bw + bx) as usize];
                    let list = &d.pool[lo as usize..hi as usize];
                    let mut got: Vec<(i32, i32)> = list.iter().map(|&(_, g)| g).collect();
                    let (cx, cy) = (x0 + 4, y0 + 4);
                    for &(key, (gx, gy)) in list {
                        prop_assert_eq!(key, octile(gx.abs_diff(cx), gy.abs_diff(cy)));
                    }
                    prop_assert!(list.windows(2).all(|p| p[0].0 <= p[1].0), "sorted");
                    want.sort_unstable();
                    got.sort_unstable();
                    prop_assert_eq!(got, want, "block ({}, {})", bx, by);
                }
            }
        }

        /// Every cell's distance equals a scan over all goals, on grids whose sides are and
        /// are not multiples of the block side, asked in any order.
        #[test]
        fn distances_equal_a_scan_over_every_goal(
            width in 1u32..40,
            height in 1u32..40,
            picks in prop::collection::vec((0u32..1600, 0u32..1600), 1..30),
            order in any::<u64>(),
        ) {
            let (goals, mut d) = goals_on(width, height, &picks);
            // Visit every cell once, in an order that jumps between blocks.
            let mut cells: Vec<u32> = (0..width * height).collect();
            cells.sort_by_key(|&i| (u64::from(i) ^ order).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            for idx in cells {
                let (x, y) = ((idx % width) as i32, (idx / width) as i32);
                prop_assert_eq!(d.distance(x, y), brute(&goals, x, y), "cell ({}, {})", x, y);
            }
        }
    }
}
