//! Which 8 x 8 blocks of the grid each beam template can touch, so that a noise-free scan
//! can pass over a beam whose every cell its robot has already been told about.
//!
//! A template's cells are fixed offsets from the robot's cell, so the blocks they fall in
//! depend only on where the robot stands inside its own block (one of 64 alignments). For
//! each alignment and template, [`BeamBlocks`] keeps a bit set over the blocks around the
//! robot's block (`-lo..=hi` blocks each way, `lo` and `hi` from the sensor's reach). A
//! scan builds one [`BeamBlocks::window`] of the blocks that may still hold news for the
//! robot; a beam whose set does not meet it can only visit known cells and is skipped. The
//! sets are built per alignment, the first time a scan from it needs them, and shared by
//! every sensor of the process with the same templates ([`BeamBlocks::shared`]): a world
//! server builds a sensor per episode, and the table costs about 100 000 instructions per
//! alignment to build, as much as a few scans.

use crate::grid::Cell;
use std::sync::{Arc, Mutex, OnceLock};

/// Side of a block, as a power of two: 8 cells (the blocks of `crate::scan_skip`).
pub const BLOCK_SHIFT: u32 = 3;

/// The table gives up (scans then walk every beam) beyond this many bytes of bit sets.
const MAX_TABLE_BYTES: usize = 32 << 20;

/// Number of alignments of a cell inside its block.
const ALIGNMENTS: usize = 1 << (2 * BLOCK_SHIFT);

/// What a sensor's templates depend on: their number (evenly spaced over the circle) and the
/// range they were traced to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct TableKey {
    pub(super) templates: usize,
    pub(super) range: u32,
}

/// The tables of the process, most recent last (a handful of configurations at most).
static TABLES: Mutex<Vec<(TableKey, Arc<BeamBlocks>)>> = Mutex::new(Vec::new());

/// Tables kept per process.
const KEPT_TABLES: usize = 4;

/// Per alignment and template, the blocks its cells fall in (see the module header).
#[derive(Debug, Default)]
pub(super) struct BeamBlocks {
    /// Blocks per side of the window around the robot's block, and the offset of its first.
    side: i32,
    lo: i32,
    /// `u64` words per bit set.
    words: usize,
    templates: usize,
    /// Per alignment, template `k`'s set at `[k * words..][..words]`, once built.
    masks: Vec<OnceLock<Box<[u64]>>>,
    /// False when the table would be too large: then nothing is skipped.
    usable: bool,
}

impl BeamBlocks {
    /// The process's table for templates traced as `key` says (reaching `reach` cells on
    /// each axis, which follows from the key), made (empty) if there is none yet. Built sets
    /// depend on the templates alone, so sharing them changes nothing.
    pub(super) fn shared(key: TableKey, reach: i32) -> Arc<Self> {
        let mut tables = TABLES
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((_, t)) = tables.iter().find(|(k, _)| *k == key) {
            return Arc::clone(t);
        }
        let table = Arc::new(Self::new(key.templates, reach));
        if tables.len() >= KEPT_TABLES {
            tables.remove(0);
        }
        tables.push((key, Arc::clone(&table)));
        table
    }

    /// An empty table for `templates` templates whose cells lie at most `reach` cells from
    /// the robot on each axis.
    pub(super) fn new(templates: usize, reach: i32) -> Self {
        let lo = (-reach) >> BLOCK_SHIFT;
        let hi = (((1 << BLOCK_SHIFT) - 1) + reach) >> BLOCK_SHIFT;
        let side = hi - lo + 1;
        let words = ((side * side) as usize).div_ceil(64);
        let bytes = ALIGNMENTS * templates * words * 8;
        Self {
            side,
            lo,
            words,
            templates,
            masks: (0..ALIGNMENTS).map(|_| OnceLock::new()).collect(),
            usable: bytes <= MAX_TABLE_BYTES,
        }
    }

    /// The bit of the block `(rx, ry)` blocks from the robot's.
    fn bit(&self, rx: i32, ry: i32) -> usize {
        ((ry - self.lo) * self.side + (rx - self.lo)) as usize
    }

    /// The alignment of `pose` inside its block.
    fn alignment(pose: Cell) -> usize {
        let mask = (1 << BLOCK_SHIFT) - 1;
        (((pose.y & mask) << BLOCK_SHIFT) | (pose.x & mask)) as usize
    }

    /// The sets of `pose`'s alignment, built from each template's steps (`steps(k)` for
    /// template `k`) if no sensor of the process has built them yet; `None` if the table is
    /// not usable.
    pub(super) fn sets<'a>(
        &self,
        pose: Cell,
        steps: impl Fn(usize) -> Steps<'a>,
    ) -> Option<Sets<'_>> {
        if !self.usable {
            return None;
        }
        let masks = self.masks[Self::alignment(pose)].get_or_init(|| self.build(pose, steps));
        Some(Sets {
            masks,
            words: self.words,
        })
    }

    /// The sets of `pose`'s alignment.
    fn build<'a>(&self, pose: Cell, steps: impl Fn(usize) -> Steps<'a>) -> Box<[u64]> {
        let mut masks = vec![0u64; self.templates * self.words];
        let side = 1i32 << BLOCK_SHIFT;
        let (ax, ay) = (pose.x & (side - 1), pose.y & (side - 1));
        for k in 0..self.templates {
            let t = steps(k);
            // The positions at which the template's cells enter the next block column or
            // row: where `|dx|` reaches `side - ax`, `2 side - ax`, ... (or `ax + 1`, ...
            // going left), read off its exits. The two lists are merged as they are walked.
            let crossings = |exits: &'a [u32], neg: bool, a: i32| {
                let first = if neg { a } else { side - 1 - a } as usize;
                exits.iter().skip(first).step_by(side as usize).peekable()
            };
            let mut xs = crossings(t.x_exits, t.x_neg, ax);
            let mut ys = crossings(t.y_exits, t.y_neg, ay);
            let (sx, sy) = (if t.x_neg { -1 } else { 1 }, if t.y_neg { -1 } else { 1 });
            let at = k * self.words;
            let (mut rx, mut ry, mut from) = (0, 0, 0);
            loop {
                // The next crossing (x and y never cross at the same cell: each step moves
                // one of them), or the template's end.
                let (pos, is_x) = match (xs.peek(), ys.peek()) {
                    (Some(&&x), Some(&&y)) if x < y => (x, Some(true)),
                    (_, Some(&&y)) => (y, Some(false)),
                    (Some(&&x), None) => (x, Some(true)),
                    (None, None) => (t.len, None),
                };
                if pos > from {
                    // Cells `from..pos` lie in block `(rx, ry)`.
                    let bit = self.bit(rx, ry);
                    masks[at + bit / 64] |= 1 << (bit % 64);
                }
                match is_x {
                    Some(true) => {
                        xs.next();
                        rx += sx;
                    }
                    Some(false) => {
                        ys.next();
                        ry += sy;
                    }
                    None => break,
                }
                from = pos;
            }
        }
        masks.into_boxed_slice()
    }

    /// Fills `window` with the blocks around `pose`'s block that may hold news: those whose
    /// entry in `news` (row-major, `news.blocks_w` blocks a row) is not zero.
    pub(super) fn window(&self, pose: Cell, news: BlockNews<'_>, window: &mut Vec<u64>) {
        window.clear();
        window.resize(self.words, 0);
        let w = news.blocks_w as i32;
        if w == 0 {
            return;
        }
        let h = (news.counts.len() / news.blocks_w) as i32;
        let (px, py) = (pose.x >> BLOCK_SHIFT, pose.y >> BLOCK_SHIFT);
        // The window's columns that exist in the grid.
        let x0 = (px + self.lo).max(0);
        let x1 = (px + self.lo + self.side).min(w);
        for ry in self.lo..self.lo + self.side {
            let by = py + ry;
            if !(0..h).contains(&by) || x0 >= x1 {
                continue;
            }
            let row = &news.counts[(by * w) as usize..][..w as usize];
            let first = self.bit(x0 - px, ry);
            for (bit, &n) in (first..).zip(&row[x0 as usize..x1 as usize]) {
                window[bit / 64] |= u64::from(n != 0) << (bit % 64);
            }
        }
    }
}

/// Per block of the grid, row-major, whether it may hold news for the robot (not zero): the
/// blocks are `1 << BLOCK_SHIFT` cells on a side from the grid's corner, `blocks_w` a row.
#[derive(Debug, Clone, Copy)]
pub struct BlockNews<'a> {
    /// One entry per block.
    pub counts: &'a [u8],
    /// Blocks per row.
    pub blocks_w: usize,
}

/// One template's steps, as `Sensor` indexes them: its length, where `|dx|` grows by one
/// (the x exits: position of its first cell with `|dx| = m + 1` at entry `m`), the same for
/// `|dy|`, and its directions.
#[derive(Debug, Clone, Copy)]
pub(super) struct Steps<'a> {
    pub(super) len: u32,
    pub(super) x_exits: &'a [u32],
    pub(super) y_exits: &'a [u32],
    pub(super) x_neg: bool,
    pub(super) y_neg: bool,
}

/// The templates' block sets for one alignment.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sets<'a> {
    masks: &'a [u64],
    words: usize,
}

impl Sets<'_> {
    /// True if template `k` touches a block of `window`.
    #[inline]
    pub(super) fn meets(&self, k: usize, window: &[u64]) -> bool {
        let set = &self.masks[k * self.words..][..self.words];
        set.iter().zip(window).fold(0, |hit, (m, w)| hit | (m & w)) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The steps of a template given by its cells (each one step from the one before it).
    fn steps_of(cells: &[(i32, i32)]) -> (Vec<u32>, Vec<u32>, bool, bool) {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let mut prev = (0, 0);
        for (p, &(dx, dy)) in cells.iter().enumerate() {
            if dx != prev.0 {
                xs.push(p as u32);
            }
            if dy != prev.1 {
                ys.push(p as u32);
            }
            prev = (dx, dy);
        }
        let last = cells.last().copied().unwrap_or((0, 0));
        (xs, ys, last.0 < 0, last.1 < 0)
    }

    /// Every template cell's block is in its set, and no other block is, for every alignment.
    #[test]
    fn each_set_holds_exactly_the_blocks_of_its_cells() {
        let mut templates: Vec<Vec<(i32, i32)>> = vec![
            (1..=20).map(|i| (i, 0)).collect(),
            (1..=20).map(|i| (0, -i)).collect(),
            vec![(0, 1), (0, 2), (-1, 2), (-1, 3)],
        ];
        // Staircases in the four diagonal directions, with runs of 1 to 3 steps.
        for (sx, sy) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (mut x, mut y) = (0, 0);
            let mut cells = Vec::new();
            for i in 0..30 {
                if i % 3 == 0 {
                    y += sy;
                } else {
                    x += sx;
                }
                cells.push((x, y));
            }
            templates.push(cells);
        }
        let steps: Vec<_> = templates.iter().map(|c| steps_of(c)).collect();
        let t = BeamBlocks::new(templates.len(), 20);
        for ay in 0..8 {
            for ax in 0..8 {
                let pose = Cell::new(16 + ax, 24 + ay);
                let sets = t
                    .sets(pose, |k| Steps {
                        len: templates[k].len() as u32,
                        x_exits: &steps[k].0,
                        y_exits: &steps[k].1,
                        x_neg: steps[k].2,
                        y_neg: steps[k].3,
                    })
                    .expect("a usable table");
                for (k, cells) in templates.iter().enumerate() {
                    let want: std::collections::BTreeSet<(i32, i32)> = cells
                        .iter()
                        .map(|&(dx, dy)| (((pose.x + dx) >> 3) - 2, ((pose.y + dy) >> 3) - 3))
                        .collect();
                    for ry in t.lo..t.lo + t.side {
                        for rx in t.lo..t.lo + t.side {
                            let mut w = vec![0; t.words];
                            let bit = t.bit(rx, ry);
                            w[bit / 64] |= 1 << (bit % 64);
                            assert_eq!(
                                sets.meets(k, &w),
                                want.contains(&(rx, ry)),
                                "template {k}, alignment ({ax}, {ay}), block ({rx}, {ry})"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_window_keeps_the_blocks_that_exist_and_may_hold_news() {
        let t = BeamBlocks::new(1, 10);
        let mut w = Vec::new();
        let set = |blocks: &[(i32, i32)]| {
            let mut want = vec![0; t.words];
            for &(rx, ry) in blocks {
                let bit = t.bit(rx, ry);
                want[bit / 64] |= 1 << (bit % 64);
            }
            want
        };
        // Robot in block (0, 1) of a 3 x 2 grid of blocks; news only in block (2, 0).
        let counts = [0, 0, 5, 0, 0, 0];
        t.window(
            Cell::new(3, 9),
            BlockNews {
                counts: &counts,
                blocks_w: 3,
            },
            &mut w,
        );
        assert_eq!(w, set(&[(2, -1)]));
        // Every block of a 1 x 2 grid has news; the window holds those two only.
        let counts = [1, 1];
        t.window(
            Cell::new(3, 9),
            BlockNews {
                counts: &counts,
                blocks_w: 1,
            },
            &mut w,
        );
        assert_eq!(w, set(&[(0, -1), (0, 0)]));
        // A robot in the middle of a wide grid: the window is cut to its own side.
        let counts = vec![1u8; 40 * 40];
        t.window(
            Cell::new(160, 160),
            BlockNews {
                counts: &counts,
                blocks_w: 40,
            },
            &mut w,
        );
        let all: Vec<(i32, i32)> = (t.lo..t.lo + t.side)
            .flat_map(|ry| (t.lo..t.lo + t.side).map(move |rx| (rx, ry)))
            .collect();
        assert_eq!(w, set(&all));
    }

    #[test]
    fn a_table_too_large_is_not_used() {
        let t = BeamBlocks::new(1 << 16, 30_000);
        let steps = |_| Steps {
            len: 0,
            x_exits: &[],
            y_exits: &[],
            x_neg: false,
            y_neg: false,
        };
        assert!(t.sets(Cell::new(0, 0), steps).is_none());
    }
}
