//! Frontiers on a belief map, their clusters, and the 8 direction sectors of the action space.
//!
//! A *frontier cell* is a known-free cell with at least one `Unknown` 4-neighbour; cells
//! outside the grid do not count as unknown. Frontier cells are listed in row-major order and
//! clustered by 8-connectivity, both deterministically.
//!
//! # Sectors
//!
//! Action `k` of a policy means "go to a frontier in sector `k`". Sector `k` holds the cells
//! whose direction from the robot, as a mathematical angle (counter-clockwise from `+x`, with
//! screen *up*, i.e. decreasing row, at +90 degrees), lies in `[45k, 45(k + 1))` degrees:
//!
//! ```text
//!                      90 deg: row - 1
//!                \     2  |  1     /
//!                  \      |      /
//!               3    \    |    /    0
//!   180 deg  ------------ R ------------>  0 deg: column + 1
//!               4    /    |    \    7
//!                  /      |      \
//!                /     5  |  6     \
//!                     270 deg: row + 1
//! ```
//!
//! The assignment uses exact integer comparisons, so boundary cells are deterministic: a
//! cell exactly on a boundary belongs to the sector that *starts* there (counter-clockwise
//! side). Directly right is sector 0, the up-right diagonal 1, directly up (same column,
//! smaller row) 2, the up-left diagonal 3, directly left 4, the down-left diagonal 5,
//! directly down (same column, larger row) 6, the down-right diagonal 7. The robot's own cell
//! has no sector. (The reference code sent cells of the robot's own column below it to the
//! up-left sector; here the own column is split correctly between sectors 2 and 6.)

use crate::grid::{Belief, BeliefGrid, Cell, N8};

/// Number of direction sectors (and of policy actions).
pub const N_SECTORS: usize = 8;

/// True if `c` is a known-free cell of `belief` with an `Unknown` 4-neighbour inside the grid.
pub fn is_frontier(belief: &BeliefGrid, c: Cell) -> bool {
    belief.get(c) == Some(Belief::Free)
        && c.neighbors4()
            .into_iter()
            .any(|n| belief.get(n) == Some(Belief::Unknown))
}

/// Replaces the contents of `out` with every frontier cell of `belief`, in row-major order.
pub fn frontier_cells(belief: &BeliefGrid, out: &mut Vec<Cell>) {
    out.clear();
    let width = belief.width() as usize;
    let cells = belief.cells();
    if width == 0 {
        return;
    }
    let n_rows = cells.len() / width;
    for y in 0..n_rows {
        let row = &cells[y * width..(y + 1) * width];
        let above = y.checked_sub(1).map(|up| &cells[up * width..y * width]);
        let below = (y + 1 < n_rows).then(|| &cells[(y + 1) * width..(y + 2) * width]);
        for (x, &state) in row.iter().enumerate() {
            if state != Belief::Free {
                continue;
            }
            let unknown = |r: &[Belief], i: usize| r[i] == Belief::Unknown;
            let frontier = (x > 0 && unknown(row, x - 1))
                || (x + 1 < width && unknown(row, x + 1))
                || above.is_some_and(|r| unknown(r, x))
                || below.is_some_and(|r| unknown(r, x));
            if frontier {
                out.push(Cell::new(x as i32, y as i32));
            }
        }
    }
}

/// The frontier cells of one belief map, kept up to date from the cells that change instead
/// of being extracted from the whole map again.
///
/// Whether a cell is a frontier depends only on it and its 4-neighbours, so after a change
/// of cell `i` only `i` and its 4-neighbours can change status: [`FrontierSet::update`]
/// re-evaluates exactly those. The set is one bit per cell, so listing it in row-major order
/// ([`FrontierSet::cells_into`]) is a scan of `cells / 64` words, and membership is one bit
/// test. After any sequence of belief changes, each followed by an `update` of the changed
/// index (in any order, repeated or not), the set equals [`frontier_cells`] of the map.
#[derive(Debug, Clone, Default)]
pub struct FrontierSet {
    width: u32,
    height: u32,
    bits: Vec<u64>,
    count: usize,
    /// Scratch of [`FrontierSet::update_many`]: the cells to re-evaluate, one bit per cell
    /// (all zero between calls), and the words that hold any.
    dirty: Vec<u64>,
    touched: Vec<u32>,
}

impl PartialEq for FrontierSet {
    fn eq(&self, other: &Self) -> bool {
        (self.width, self.height, self.count) == (other.width, other.height, other.count)
            && self.bits == other.bits
    }
}

impl Eq for FrontierSet {}

impl FrontierSet {
    /// An empty set for a map of `width` x `height` cells, all unknown (no frontiers).
    pub fn new(width: u32, height: u32) -> Self {
        let mut set = Self::default();
        set.reset(width, height);
        set
    }

    /// The frontier set of `belief`, extracted from scratch.
    pub fn from_belief(belief: &BeliefGrid) -> Self {
        let mut set = Self::new(belief.width(), belief.height());
        let mut cells = Vec::new();
        frontier_cells(belief, &mut cells);
        for c in cells {
            set.insert(belief.index_of(c));
        }
        set
    }

    /// Empties the set for a map of `width` x `height` cells (reusing its memory).
    pub fn reset(&mut self, width: u32, height: u32) {
        let n_cells = width as usize * height as usize;
        self.width = width;
        self.height = height;
        self.bits.clear();
        self.bits.resize(n_cells.div_ceil(64), 0);
        self.count = 0;
    }

    /// Number of frontier cells.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True if there is no frontier cell.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// True if the cell with row-major index `idx` is a frontier cell.
    pub fn contains_index(&self, idx: usize) -> bool {
        self.bits
            .get(idx / 64)
            .is_some_and(|w| w >> (idx % 64) & 1 == 1)
    }

    /// True if `c` is a frontier cell.
    pub fn contains(&self, c: Cell) -> bool {
        let inside =
            c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height;
        inside && self.contains_index(c.y as usize * self.width as usize + c.x as usize)
    }

    fn insert(&mut self, idx: usize) {
        let (word, bit) = (&mut self.bits[idx / 64], 1u64 << (idx % 64));
        if *word & bit == 0 {
            *word |= bit;
            self.count += 1;
        }
    }

    fn remove(&mut self, idx: usize) {
        let (word, bit) = (&mut self.bits[idx / 64], 1u64 << (idx % 64));
        if *word & bit != 0 {
            *word &= !bit;
            self.count -= 1;
        }
    }

    /// Re-evaluates the status of cell `idx` of `belief` (the map this set follows, of the
    /// same size) and of its 4-neighbours, after `idx` changed.
    pub fn update(&mut self, belief: &BeliefGrid, idx: usize) {
        if idx < belief.cells().len() {
            self.update_many(belief, &[idx as u32]);
        }
    }

    /// Re-evaluates, each once, the cells of `changed` (row-major indices of cells of
    /// `belief` that changed; out-of-grid ones are ignored) and their 4-neighbours: the same
    /// set as an [`FrontierSet::update`] per index, without re-evaluating a cell once for
    /// each changed neighbour.
    pub fn update_many(&mut self, belief: &BeliefGrid, changed: &[u32]) {
        debug_assert_eq!(
            (belief.width(), belief.height()),
            (self.width, self.height),
            "frontier set of another map size"
        );
        let w = self.width as usize;
        let cells = belief.cells();
        let n = cells.len();
        if self.dirty.len() != self.bits.len() {
            self.dirty.clear();
            self.dirty.resize(self.bits.len(), 0);
        }
        let (dirty, touched) = (&mut self.dirty, &mut self.touched);
        let mut mark = |i: usize| {
            let word = &mut dirty[i / 64];
            if *word == 0 {
                touched.push((i / 64) as u32);
            }
            *word |= 1 << (i % 64);
        };
        for &idx in changed {
            let idx = idx as usize;
            if idx >= n {
                continue;
            }
            let x = idx % w;
            mark(idx);
            if x > 0 {
                mark(idx - 1);
            }
            if x + 1 < w {
                mark(idx + 1);
            }
            if idx >= w {
                mark(idx - w);
            }
            if idx + w < n {
                mark(idx + w);
            }
        }
        let touched = std::mem::take(&mut self.touched);
        for &k in &touched {
            let k = k as usize;
            let mut rest = std::mem::take(&mut self.dirty[k]);
            while rest != 0 {
                let idx = k * 64 + rest.trailing_zeros() as usize;
                rest &= rest - 1;
                self.refresh(cells, idx);
            }
        }
        self.touched = touched;
        self.touched.clear();
    }

    /// Sets the bit of `idx` from the cells' current states.
    fn refresh(&mut self, cells: &[Belief], idx: usize) {
        let w = self.width as usize;
        let frontier = cells[idx] == Belief::Free && {
            let x = idx % w;
            let unknown = |i: usize| cells[i] == Belief::Unknown;
            (x > 0 && unknown(idx - 1))
                || (x + 1 < w && unknown(idx + 1))
                || (idx >= w && unknown(idx - w))
                || (idx + w < cells.len() && unknown(idx + w))
        };
        if frontier {
            self.insert(idx);
        } else {
            self.remove(idx);
        }
    }

    /// The frontier cells in row-major order.
    pub fn iter(&self) -> impl Iterator<Item = Cell> + '_ {
        let w = self.width as usize;
        self.indices()
            .map(move |idx| Cell::new((idx % w) as i32, (idx / w) as i32))
    }

    /// The frontier cells' row-major indices, in increasing order.
    pub fn indices(&self) -> impl Iterator<Item = usize> + '_ {
        let mut words = self.bits.iter().enumerate();
        let (mut base, mut rest) = (0usize, 0u64);
        std::iter::from_fn(move || {
            while rest == 0 {
                let (k, &word) = words.next()?;
                (base, rest) = (k * 64, word);
            }
            let idx = base + rest.trailing_zeros() as usize;
            rest &= rest - 1;
            Some(idx)
        })
    }

    /// Replaces the contents of `out` with the frontier cells in row-major order (the same
    /// list as [`frontier_cells`]).
    pub fn cells_into(&self, out: &mut Vec<Cell>) {
        out.clear();
        let w = self.width as usize;
        for (k, &word) in self.bits.iter().enumerate() {
            let mut rest = word;
            while rest != 0 {
                let idx = k * 64 + rest.trailing_zeros() as usize;
                rest &= rest - 1;
                out.push(Cell::new((idx % w) as i32, (idx / w) as i32));
            }
        }
    }
}

/// One 8-connected cluster of frontier cells.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frontier {
    /// The member cells, in row-major order.
    pub cells: Vec<Cell>,
    /// Mean `(x, y)` of the member cells, in cell coordinates (column, row); it need not be a
    /// member or even a free cell.
    pub centroid: (f64, f64),
}

impl Frontier {
    /// The member closest to the centroid (ties: first in row-major order); a reachable
    /// stand-in for the centroid. `None` only for an empty cluster.
    pub fn representative(&self) -> Option<Cell> {
        let (cx, cy) = self.centroid;
        let dist_sq = |c: &Cell| (f64::from(c.x) - cx).powi(2) + (f64::from(c.y) - cy).powi(2);
        self.cells.iter().copied().reduce(|best, c| {
            if dist_sq(&c) < dist_sq(&best) {
                c
            } else {
                best
            }
        })
    }
}

/// Clusters frontier cells by 8-connectivity, with reusable scratch so that repeated calls
/// on same-sized maps allocate only for clusters larger than before.
#[derive(Debug, Clone, Default)]
pub struct FrontierClusterer {
    /// Per-cell mark: `0` not an input cell, `PENDING` input cell not yet clustered, `DONE`.
    mark: Vec<u8>,
    queue: Vec<u32>,
}

const PENDING: u8 = 1;
const DONE: u8 = 2;

impl FrontierClusterer {
    /// An empty clusterer; the scratch grows to the first map it sees.
    pub fn new() -> Self {
        Self::default()
    }

    /// Replaces `out` with the 8-connected clusters of `cells` (cells of a `width` x `height`
    /// grid; duplicates are fine). Clusters come in the order of their first cell in `cells`,
    /// so for row-major input (as from [`frontier_cells`]) in the row-major order of their
    /// first member; each cluster's cells are row-major. `out`'s existing clusters are reused.
    pub fn cluster(&mut self, width: u32, height: u32, cells: &[Cell], out: &mut Vec<Frontier>) {
        let (w, h) = (width as i32, height as i32);
        let n_cells = width as usize * height as usize;
        if self.mark.len() != n_cells {
            self.mark.clear();
            self.mark.resize(n_cells, 0);
        }
        let index = |c: Cell| c.y as usize * width as usize + c.x as usize;
        for &c in cells {
            debug_assert!(
                c.x >= 0 && c.y >= 0 && c.x < w && c.y < h,
                "{c} outside grid"
            );
            self.mark[index(c)] = PENDING;
        }
        let mut n_clusters = 0;
        for &seed in cells {
            if self.mark[index(seed)] != PENDING {
                continue;
            }
            self.mark[index(seed)] = DONE;
            self.queue.clear();
            self.queue.push(index(seed) as u32);
            let mut head = 0;
            while head < self.queue.len() {
                let idx = self.queue[head] as usize;
                head += 1;
                let c = Cell::new((idx % width as usize) as i32, (idx / width as usize) as i32);
                for (dx, dy) in N8 {
                    let n = c.offset(dx, dy);
                    if n.x < 0 || n.y < 0 || n.x >= w || n.y >= h {
                        continue;
                    }
                    let n_idx = index(n);
                    if self.mark[n_idx] == PENDING {
                        self.mark[n_idx] = DONE;
                        self.queue.push(n_idx as u32);
                    }
                }
            }
            self.queue.sort_unstable();
            if n_clusters == out.len() {
                out.push(Frontier::default());
            }
            let frontier = &mut out[n_clusters];
            n_clusters += 1;
            frontier.cells.clear();
            let (mut sum_x, mut sum_y) = (0.0, 0.0);
            for &idx in &self.queue {
                let idx = idx as usize;
                let c = Cell::new((idx % width as usize) as i32, (idx / width as usize) as i32);
                sum_x += f64::from(c.x);
                sum_y += f64::from(c.y);
                frontier.cells.push(c);
            }
            let n = self.queue.len() as f64;
            frontier.centroid = (sum_x / n, sum_y / n);
        }
        out.truncate(n_clusters);
        // Leave the marks clean for the next call: touch only what this call set.
        for &c in cells {
            self.mark[index(c)] = 0;
        }
    }
}

/// The 8-connected clusters of frontier `cells` of `belief`; see
/// [`FrontierClusterer::cluster`] for the order. Allocates scratch: prefer a reused
/// [`FrontierClusterer`] in loops.
pub fn cluster_frontiers(belief: &BeliefGrid, cells: &[Cell]) -> Vec<Frontier> {
    let mut out = Vec::new();
    FrontierClusterer::new().cluster(belief.width(), belief.height(), cells, &mut out);
    out
}

/// The sector of `c` seen from `origin` (see the module docs), or `None` if `c == origin`.
pub fn sector_of(origin: Cell, c: Cell) -> Option<usize> {
    let dx = i64::from(c.x) - i64::from(origin.x);
    // Rows grow downwards, so "up" is the negated row difference.
    let up = i64::from(origin.y) - i64::from(c.y);
    if dx == 0 && up == 0 {
        None
    } else if up > 0 || (up == 0 && dx > 0) {
        Some(upper_half_sector(dx, up))
    } else {
        // Rotating by 180 degrees maps [180, 360) onto [0, 180).
        Some(4 + upper_half_sector(-dx, -up))
    }
}

/// The sector of a direction with angle in `[0, 180)`, i.e. `up > 0`, or `up == 0 && dx > 0`.
fn upper_half_sector(dx: i64, up: i64) -> usize {
    if dx > 0 {
        // [0, 45) below the diagonal, [45, 90) on or above it.
        if up < dx { 0 } else { 1 }
    } else if up > -dx {
        // [90, 135): from straight up (dx == 0) to just short of the anti-diagonal.
        2
    } else {
        // [135, 180): on or below the anti-diagonal.
        3
    }
}

/// Replaces the contents of `out[k]` with the cells of `cells` in sector `k` around
/// `origin`, keeping their input order; cells equal to `origin` are dropped.
pub fn bin_sectors_into(origin: Cell, cells: &[Cell], out: &mut [Vec<Cell>; N_SECTORS]) {
    for sector in out.iter_mut() {
        sector.clear();
    }
    for &c in cells {
        if let Some(k) = sector_of(origin, c) {
            out[k].push(c);
        }
    }
}

/// The cells of `cells` in each sector around `origin`; see [`bin_sectors_into`].
pub fn bin_sectors(origin: Cell, cells: &[Cell]) -> [Vec<Cell>; N_SECTORS] {
    let mut out: [Vec<Cell>; N_SECTORS] = Default::default();
    bin_sectors_into(origin, cells, &mut out);
    out
}

/// Which sectors around `origin` hold at least one of `cells` (the policy's action mask).
pub fn sector_mask(origin: Cell, cells: &[Cell]) -> [bool; N_SECTORS] {
    let mut mask = [false; N_SECTORS];
    for &c in cells {
        if let Some(k) = sector_of(origin, c) {
            mask[k] = true;
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::{belief_from_ascii, belief_to_ascii};
    use crate::grid::Grid;
    use expect_test::{Expect, expect};
    use proptest::prelude::*;

    /// Renders `belief` with frontier cells drawn as `F`.
    fn frontier_overlay(belief: &BeliefGrid) -> String {
        let mut cells = Vec::new();
        frontier_cells(belief, &mut cells);
        let mut rows: Vec<Vec<char>> = belief_to_ascii(belief)
            .lines()
            .map(|l| l.chars().collect())
            .collect();
        for c in cells {
            rows[c.y as usize][c.x as usize] = 'F';
        }
        rows.into_iter()
            .map(|r| r.into_iter().collect::<String>() + "\n")
            .collect()
    }

    #[track_caller]
    fn check_frontiers(map: &str, expect: Expect) {
        expect.assert_eq(&frontier_overlay(&belief_from_ascii(map)));
    }

    #[test]
    fn frontier_cells_are_free_cells_touching_unknown_orthogonally() {
        check_frontiers(
            "
            ????????
            ?......?
            ?.####.?
            ?.#..#..
            ?......#
            ",
            expect![[r#"
                ????????
                ?FFFFFF?
                ?F####F?
                ?F#..#.F
                ?F.....#
            "#]],
        );
    }

    #[test]
    fn a_set_is_empty_until_a_free_cell_touches_unknown() {
        let known = belief_from_ascii(
            "
            ....
            .#..
            ",
        );
        assert!(FrontierSet::new(4, 2).is_empty());
        assert!(FrontierSet::from_belief(&known).is_empty());
        let open = belief_from_ascii(
            "
            ...?
            .#..
            ",
        );
        let set = FrontierSet::from_belief(&open);
        assert!(!set.is_empty());
        assert_eq!(set.len(), 2);
    }

    #[test]
    fn cells_outside_the_grid_are_never_frontier_cells() {
        // Frontier cells at (0, 1), (0, 2) and (3, 0): where a cell just outside the grid
        // would land if its coordinates were folded into a row-major index.
        let set = FrontierSet::from_belief(&belief_from_ascii(
            "
            ....
            .???
            .??.
            ....
            ",
        ));
        for c in [Cell::new(0, 1), Cell::new(0, 2), Cell::new(3, 0)] {
            assert!(set.contains(c), "{c}");
        }
        for c in [
            Cell::new(4, 0),
            Cell::new(4, 1),
            Cell::new(-1, 1),
            Cell::new(1, -1),
            Cell::new(0, 4),
            Cell::new(-1, -1),
        ] {
            assert!(!set.contains(c), "{c}");
        }
    }

    #[test]
    fn diagonal_unknown_and_grid_border_do_not_make_frontiers() {
        check_frontiers(
            "
            ?#..
            #...
            ....
            ",
            expect![[r#"
                ?#..
                #...
                ....
            "#]],
        );
    }

    #[test]
    fn clusters_are_eight_connected_and_row_major() {
        let belief = belief_from_ascii(
            "
            ?...?....
            #...#...?
            ?...#...#
            #########
            ",
        );
        let mut cells = Vec::new();
        frontier_cells(&belief, &mut cells);
        let clusters = cluster_frontiers(&belief, &cells);
        let summary: Vec<String> = clusters
            .iter()
            .map(|f| {
                let cells: Vec<String> = f.cells.iter().map(Cell::to_string).collect();
                format!(
                    "{} @ ({:.2}, {:.2})",
                    cells.join(" "),
                    f.centroid.0,
                    f.centroid.1
                )
            })
            .collect();
        expect![[r#"
            [
                "(1, 0) @ (1.00, 0.00)",
                "(3, 0) @ (3.00, 0.00)",
                "(5, 0) @ (5.00, 0.00)",
                "(8, 0) (7, 1) @ (7.50, 0.50)",
                "(1, 2) @ (1.00, 2.00)",
            ]
        "#]]
        .assert_debug_eq(&summary);
    }

    #[test]
    fn clusterer_reuse_gives_the_same_result_as_a_fresh_one() {
        let belief = belief_from_ascii(
            "
            ?.?.?
            .....
            ?...?
            ",
        );
        let mut cells = Vec::new();
        frontier_cells(&belief, &mut cells);
        let mut clusterer = FrontierClusterer::new();
        let mut out = vec![Frontier::default(); 5];
        clusterer.cluster(belief.width(), belief.height(), &cells, &mut out);
        assert_eq!(out, cluster_frontiers(&belief, &cells));
        clusterer.cluster(belief.width(), belief.height(), &cells, &mut out);
        assert_eq!(out, cluster_frontiers(&belief, &cells));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].representative(), Some(Cell::new(2, 1)));
    }

    #[test]
    fn the_representative_is_the_member_nearest_the_centroid_first_in_row_major_order() {
        let row = |xs: &[i32], y: i32| Frontier {
            cells: xs.iter().map(|&x| Cell::new(x, y)).collect(),
            centroid: (
                f64::from(xs.iter().sum::<i32>()) / xs.len() as f64,
                f64::from(y),
            ),
        };
        // (0, 3) and (2, 3) are equally near the centroid (1, 3): the first one wins.
        assert_eq!(row(&[0, 2], 3).representative(), Some(Cell::new(0, 3)));
        assert_eq!(row(&[0, 2, 7], 3).representative(), Some(Cell::new(2, 3)));
        assert_eq!(Frontier::default().representative(), None);
    }

    /// Draws the sector digit of every cell of a `size` x `size` patch around its centre `R`.
    fn sector_picture(size: i32) -> String {
        let origin = Cell::new(size / 2, size / 2);
        let mut text = String::new();
        for y in 0..size {
            for x in 0..size {
                text.push(match sector_of(origin, Cell::new(x, y)) {
                    None => 'R',
                    Some(k) => char::from(b'0' + k as u8),
                });
            }
            text.push('\n');
        }
        text
    }

    #[test]
    fn sectors_split_the_plane_counter_clockwise_from_the_right() {
        expect![[r#"
            322221111
            332221110
            333221100
            333321000
            4444R0000
            444567777
            445566777
            455566677
            555566667
        "#]]
        .assert_eq(&sector_picture(9));
    }

    #[test]
    fn own_column_and_row_fall_in_the_right_sectors() {
        let r = Cell::new(5, 5);
        assert_eq!(sector_of(r, r), None);
        assert_eq!(sector_of(r, Cell::new(9, 5)), Some(0), "right");
        assert_eq!(sector_of(r, Cell::new(8, 2)), Some(1), "up-right diagonal");
        assert_eq!(sector_of(r, Cell::new(5, 0)), Some(2), "directly above");
        assert_eq!(sector_of(r, Cell::new(2, 2)), Some(3), "up-left diagonal");
        assert_eq!(sector_of(r, Cell::new(0, 5)), Some(4), "left");
        assert_eq!(sector_of(r, Cell::new(2, 8)), Some(5), "down-left diagonal");
        assert_eq!(sector_of(r, Cell::new(5, 9)), Some(6), "directly below");
        assert_eq!(
            sector_of(r, Cell::new(8, 8)),
            Some(7),
            "down-right diagonal"
        );
    }

    #[test]
    fn frontiers_around_a_robot_bin_into_sectors() {
        let belief = belief_from_ascii(
            "
            ???.???
            ?.....?
            ?.....?
            ?.....?
            ???.???
            ",
        );
        let mut cells = Vec::new();
        frontier_cells(&belief, &mut cells);
        let robot = Cell::new(3, 2);
        let sectors = bin_sectors(robot, &cells);
        let listing: Vec<String> = sectors
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let cells: Vec<String> = s.iter().map(Cell::to_string).collect();
                format!("{k}: {}", cells.join(" "))
            })
            .collect();
        expect![[r#"
            [
                "0: (5, 1) (5, 2)",
                "1: (4, 1)",
                "2: (3, 0)",
                "3: (1, 1) (2, 1)",
                "4: (1, 2) (1, 3)",
                "5: (2, 3)",
                "6: (3, 4)",
                "7: (4, 3) (5, 3)",
            ]
        "#]]
        .assert_debug_eq(&listing);
        assert_eq!(sector_mask(robot, &cells), [true; N_SECTORS]);
        assert_eq!(sector_mask(robot, &[]), [false; N_SECTORS]);
    }

    fn arb_belief() -> impl Strategy<Value = BeliefGrid> {
        (1u32..24, 1u32..24).prop_flat_map(|(w, h)| {
            proptest::collection::vec(0u8..3, (w * h) as usize).prop_map(move |codes| {
                let cells = codes.into_iter().map(Belief::from_code).collect();
                Grid::from_vec(w, h, cells).expect("sized")
            })
        })
    }

    proptest! {
        #[test]
        fn frontier_cells_equals_filtering_is_frontier(belief in arb_belief()) {
            let mut cells = Vec::new();
            frontier_cells(&belief, &mut cells);
            let expected: Vec<Cell> = belief
                .iter()
                .map(|(c, _)| c)
                .filter(|&c| is_frontier(&belief, c))
                .collect();
            prop_assert_eq!(cells, expected);
        }

        /// Changes applied in batches, each followed by one `update_many` of the batch's
        /// indices (repeats, out-of-grid ones and a set reused on another map size
        /// included), leave the set equal to the extraction after every batch.
        #[test]
        fn updating_a_batch_of_changes_at_once_equals_extraction(
            belief in arb_belief(),
            batches in proptest::collection::vec(
                proptest::collection::vec((any::<proptest::sample::Index>(), 0u8..3), 0..40),
                0..6,
            ),
            other in arb_belief(),
        ) {
            let mut set = FrontierSet::from_belief(&other);
            set.update_many(&other, &[0, other.len() as u32 + 5]);
            let mut belief = belief;
            set.reset(belief.width(), belief.height());
            set.update_many(&belief, &(0..belief.len() as u32).collect::<Vec<_>>());
            prop_assert_eq!(&set, &FrontierSet::from_belief(&belief));
            for batch in batches {
                let mut changed: Vec<u32> = Vec::new();
                for (at, code) in batch {
                    let idx = at.index(belief.len());
                    belief[idx] = Belief::from_code(code);
                    changed.push(idx as u32);
                }
                changed.push(belief.len() as u32);
                set.update_many(&belief, &changed);
                let mut expected = Vec::new();
                frontier_cells(&belief, &mut expected);
                prop_assert_eq!(&set.iter().collect::<Vec<_>>(), &expected);
                prop_assert_eq!(set.len(), expected.len());
            }
        }

        #[test]
        fn incremental_frontier_set_equals_extraction_after_every_change(
            belief in arb_belief(),
            changes in proptest::collection::vec((any::<proptest::sample::Index>(), 0u8..3), 0..80),
        ) {
            let mut belief = belief;
            let mut set = FrontierSet::from_belief(&belief);
            let mut scratch = Vec::new();
            for (at, code) in changes {
                let idx = at.index(belief.len());
                belief[idx] = Belief::from_code(code);
                set.update(&belief, idx);
                let mut expected = Vec::new();
                frontier_cells(&belief, &mut expected);
                set.cells_into(&mut scratch);
                prop_assert_eq!(&scratch, &expected);
                prop_assert_eq!(&set.iter().collect::<Vec<_>>(), &expected);
                prop_assert_eq!(set.len(), expected.len());
                prop_assert_eq!(set.is_empty(), expected.is_empty());
                for (c, _) in belief.iter() {
                    prop_assert_eq!(set.contains(c), is_frontier(&belief, c));
                }
            }
            // A set built by updates from an all-unknown map equals one built from scratch.
            let mut grown = FrontierSet::new(belief.width(), belief.height());
            let mut replay = Grid::new(belief.width(), belief.height(), Belief::Unknown);
            for idx in 0..belief.len() {
                replay[idx] = belief[idx];
                grown.update(&replay, idx);
            }
            prop_assert_eq!(grown, FrontierSet::from_belief(&belief));
        }

        #[test]
        fn clusters_partition_frontiers_into_maximal_connected_sets(belief in arb_belief()) {
            let mut cells = Vec::new();
            frontier_cells(&belief, &mut cells);
            let clusters = cluster_frontiers(&belief, &cells);
            let mut all: Vec<Cell> = clusters.iter().flat_map(|f| f.cells.clone()).collect();
            all.sort_by_key(|c| (c.y, c.x));
            prop_assert_eq!(&all, &cells);
            for (i, a) in clusters.iter().enumerate() {
                prop_assert!(!a.cells.is_empty());
                // No member of one cluster touches a member of another.
                for b in &clusters[i + 1..] {
                    for p in &a.cells {
                        prop_assert!(b.cells.iter().all(|q| p.chebyshev(*q) > 1));
                    }
                }
                // Each cluster is connected: a flood fill from its first cell reaches all.
                let mut reached = vec![a.cells[0]];
                let mut head = 0;
                while head < reached.len() {
                    let c = reached[head];
                    head += 1;
                    for n in &a.cells {
                        if c.chebyshev(*n) == 1 && !reached.contains(n) {
                            reached.push(*n);
                        }
                    }
                }
                prop_assert_eq!(reached.len(), a.cells.len());
            }
        }

        #[test]
        fn sector_matches_atan2_away_from_boundaries(
            ox in -50i32..50, oy in -50i32..50, dx in -60i32..60, dy in -60i32..60,
        ) {
            let origin = Cell::new(ox, oy);
            let c = origin.offset(dx, dy);
            let sector = sector_of(origin, c);
            if dx == 0 && dy == 0 {
                prop_assert_eq!(sector, None);
            } else {
                let on_boundary = dx == 0 || dy == 0 || dx.abs() == dy.abs();
                let angle = f64::from(-dy).atan2(f64::from(dx)).to_degrees().rem_euclid(360.0);
                let expected = (angle / 45.0).floor() as usize;
                let k = sector.expect("not the origin");
                if on_boundary {
                    // Exactly on a boundary ray at 45 * m degrees: the sector starting there.
                    prop_assert_eq!(k, (angle / 45.0).round() as usize % N_SECTORS);
                } else {
                    prop_assert_eq!(k, expected);
                }
            }
        }
    }
}
