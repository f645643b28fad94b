//! Skipping scans that cannot tell a robot anything new.
//!
//! Without noise a report always equals the truth, so a cell, once reported, is never news to
//! the same robot again, and a scan only matters through the cells it reveals that the robot's
//! own earlier scans have not. Which cells can a scan reveal at all? The free cells of the
//! ground truth, and the occupied cells that share an edge with a free one (a beam steps from
//! cell to edge-adjacent cell, and it stops at the first occupied cell it enters, coming from a
//! free cell or the robot's own). Call those cells *revealable*. Every revealed cell also lies
//! within the sensor's range of the pose (the sensor module's range bound).
//!
//! So if every revealable cell within range of a pose is known to the robot, a scan from there
//! reports nothing. [`UnseenCounts`] keeps, per robot and per 8 x 8 block of the grid, how many
//! revealable cells its scans have not reported yet, and [`UnseenCounts::may_reveal`] checks the
//! blocks that reach into the range disc: about 120 counters for the default range of 40,
//! against the tens of thousands of instructions of a scan. The test is one-sided: a `true`
//! does not promise anything new (a wall may hide the unseen cells).
//!
//! A second scan from a cell the robot has scanned from reports nothing either (with a full
//! circle of beams the scan depends on the pose alone). [`ScanSkip`] holds both records of
//! one robot and makes the decision.

use crate::grid::{Belief, Cell, Truth, TruthGrid};
use crate::sensor::BlockNews;

/// Side of a block, as a power of two: 8 cells (the sensor's blocks, so that its scans can
/// pass over beams by [`ScanSkip::news`]).
pub const BLOCK_SHIFT: u32 = crate::sensor::BLOCK_SHIFT;

/// The revealable cells of one ground truth, counted per block.
#[derive(Debug, Clone)]
pub struct Revealable {
    /// Blocks are `1 << shift` cells on a side.
    shift: u32,
    width: i32,
    height: i32,
    blocks_w: i32,
    blocks_h: i32,
    /// Per cell, row-major: can a scan ever reveal it.
    revealable: Vec<bool>,
    /// Per block, row-major: how many of its cells are revealable.
    per_block: Vec<u8>,
}

impl Revealable {
    /// Finds the revealable cells of `truth`, counted in blocks of 8 x 8 cells.
    pub fn new(truth: &TruthGrid) -> Self {
        Self::with_blocks(truth, BLOCK_SHIFT)
    }

    /// The same with blocks of `1 << shift` cells on a side (`shift` at most 3, so that a
    /// block's count fits a byte).
    pub fn with_blocks(truth: &TruthGrid, shift: u32) -> Self {
        let shift = shift.min(BLOCK_SHIFT);
        let side = 1i32 << shift;
        let (width, height) = (truth.width() as i32, truth.height() as i32);
        let blocks_w = (width + side - 1) >> shift;
        let blocks_h = (height + side - 1) >> shift;
        let free = |x: i32, y: i32| truth.get(Cell::new(x, y)) == Some(Truth::Free);
        let mut revealable = vec![false; truth.len()];
        let mut per_block = vec![0u8; (blocks_w * blocks_h) as usize];
        for y in 0..height {
            for x in 0..width {
                let r = free(x, y)
                    || free(x - 1, y)
                    || free(x + 1, y)
                    || free(x, y - 1)
                    || free(x, y + 1);
                if r {
                    revealable[(y * width + x) as usize] = true;
                    per_block[((y >> shift) * blocks_w + (x >> shift)) as usize] += 1;
                }
            }
        }
        Self {
            shift,
            width,
            height,
            blocks_w,
            blocks_h,
            revealable,
            per_block,
        }
    }

    /// Whether a scan can ever reveal the cell at row-major index `idx`.
    pub fn contains(&self, idx: u32) -> bool {
        self.revealable.get(idx as usize).copied().unwrap_or(false)
    }

    /// The block of the cell at row-major index `idx`.
    fn block_of(&self, idx: u32) -> usize {
        let (x, y) = (idx as i32 % self.width, idx as i32 / self.width);
        ((y >> self.shift) * self.blocks_w + (x >> self.shift)) as usize
    }

    /// The counts of a robot that has not scanned yet.
    pub fn unseen(&self) -> UnseenCounts {
        UnseenCounts {
            per_block: self.per_block.clone(),
        }
    }

    /// The records of a robot that has not scanned yet.
    pub fn robot(&self) -> ScanSkip {
        ScanSkip {
            scanned_from: vec![false; self.revealable.len()],
            unseen: self.unseen(),
        }
    }
}

/// What one robot's scans have covered: the cells it has scanned from and its
/// [`UnseenCounts`]. For noise-free scans with a full circle of beams only.
#[derive(Debug, Clone)]
pub struct ScanSkip {
    /// Per cell, row-major: has the robot scanned from it.
    scanned_from: Vec<bool>,
    unseen: UnseenCounts,
}

impl ScanSkip {
    /// True if a scan from `pose` with sensor range `range` would report nothing: the robot
    /// has scanned from `pose` before, or no revealable cell within range is unseen. Marks
    /// `pose` as scanned from. A pose outside the grid is never skipped.
    pub fn skip(&mut self, rev: &Revealable, pose: Cell, range: u32) -> bool {
        if !(0..rev.width).contains(&pose.x) || !(0..rev.height).contains(&pose.y) {
            return false;
        }
        let seen = &mut self.scanned_from[(pose.y * rev.width + pose.x) as usize];
        std::mem::replace(seen, true) || !self.unseen.may_reveal(rev, pose, range)
    }

    /// Counts a noise-free scan's news as seen (see [`UnseenCounts::observe`]).
    pub fn observe(&mut self, rev: &Revealable, news: &[(u32, Belief)]) {
        self.unseen.observe(rev, news);
    }

    /// Per block, whether the robot's scans have left a revealable cell in it unreported:
    /// where not, a noise-free scan can tell the robot nothing (the news of
    /// `Sensor::scan_changes_skipping`). `None` for a [`Revealable`] with other blocks than
    /// the sensor's.
    pub fn news<'a>(&'a self, rev: &Revealable) -> Option<BlockNews<'a>> {
        (rev.shift == BLOCK_SHIFT).then_some(BlockNews {
            counts: &self.unseen.per_block,
            blocks_w: rev.blocks_w as usize,
        })
    }
}

/// One robot's revealable cells not yet reported by its scans, per block.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnseenCounts {
    per_block: Vec<u8>,
}

impl UnseenCounts {
    /// Counts the cells of a noise-free scan's news (`scan_changes` output: each cell is
    /// reported once, when it stops being unknown to the robot) as seen.
    pub fn observe(&mut self, rev: &Revealable, news: &[(u32, Belief)]) {
        for &(idx, _) in news {
            if rev.contains(idx)
                && let Some(n) = self.per_block.get_mut(rev.block_of(idx))
            {
                *n = n.saturating_sub(1);
            }
        }
    }

    /// False if no block that reaches within `range` cells (Euclidean, centre to centre) of
    /// `pose` holds an unseen revealable cell: then a noise-free scan from `pose` with that
    /// range reports nothing new.
    pub fn may_reveal(&self, rev: &Revealable, pose: Cell, range: u32) -> bool {
        if !(0..rev.width).contains(&pose.x) || !(0..rev.height).contains(&pose.y) {
            // Robots stand inside the grid; anything else is not ruled out.
            return true;
        }
        let (shift, side) = (rev.shift, 1i32 << rev.shift);
        let r = range as i32;
        let r2 = i64::from(r) * i64::from(r);
        let bx0 = (pose.x - r).max(0) >> shift;
        let bx1 = (pose.x + r).min(rev.width - 1) >> shift;
        let by0 = (pose.y - r).max(0) >> shift;
        let by1 = (pose.y + r).min(rev.height - 1) >> shift;
        for by in by0..=by1.min(rev.blocks_h - 1) {
            let (y0, y1) = (by << shift, (by << shift) + side - 1);
            let dy = i64::from((y0 - pose.y).max(pose.y - y1).max(0));
            let row = &self.per_block[(by * rev.blocks_w) as usize..][..rev.blocks_w as usize];
            for (bx, &n) in row
                .iter()
                .enumerate()
                .take(bx1.min(rev.blocks_w - 1) as usize + 1)
                .skip(bx0 as usize)
            {
                if n == 0 {
                    continue;
                }
                let x0 = (bx as i32) << shift;
                let dx = i64::from((x0 - pose.x).max(pose.x - (x0 + side - 1)).max(0));
                if dx * dx + dy * dy <= r2 {
                    return true;
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::sensor::{Sensor, SensorConfig};
    use proptest::prelude::*;
    use rand::SeedableRng;

    /// The counts recomputed from a robot's known map.
    fn recount(rev: &Revealable, known: &[Belief]) -> UnseenCounts {
        let mut per_block = vec![0u8; rev.per_block.len()];
        for (idx, &k) in known.iter().enumerate() {
            if rev.contains(idx as u32) && k == Belief::Unknown {
                per_block[rev.block_of(idx as u32)] += 1;
            }
        }
        UnseenCounts { per_block }
    }

    #[test]
    fn an_enclosed_wall_cell_is_not_revealable_but_its_shell_is() {
        let mut truth = Grid::new(5, 5, Truth::Occupied);
        truth.set(Cell::new(1, 2), Truth::Free);
        let rev = Revealable::new(&truth);
        assert!(rev.contains(2 * 5 + 1));
        assert!(rev.contains(2 * 5 + 2));
        assert!(rev.contains(5 + 1));
        assert!(!rev.contains(5 + 2), "diagonal neighbours cannot be hit");
        assert!(!rev.contains(2 * 5 + 3));
    }

    #[test]
    fn a_room_seen_whole_rules_out_every_scan_in_it_and_only_then() {
        // A 10 x 6 room inside walls, in a 40 x 20 grid of rock.
        let truth = room(40, 20, 5..15, 5..11);
        let mut sensor = Sensor::new(full_circle(30));
        let rev = Revealable::new(&truth);
        let mut unseen = rev.unseen();
        let mut known = vec![Belief::Unknown; truth.len()];
        let mut news = Vec::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert!(unseen.may_reveal(&rev, Cell::new(5, 5), 30));
        // From one corner a corner cell of the walls is hidden; from two it is not.
        for pose in [Cell::new(5, 5), Cell::new(14, 10)] {
            sensor.scan_changes(&truth, pose, 0.0, &mut rng, &mut known, &mut news);
            unseen.observe(&rev, &news);
        }
        assert_eq!(unseen, recount(&rev, &known));
        for y in 5..11 {
            for x in 5..15 {
                assert!(!unseen.may_reveal(&rev, Cell::new(x, y), 30), "({x}, {y})");
            }
        }
        // Forget one wall cell, (4, 8): a pose within range of it may reveal it again, a pose
        // whose range disc reaches no block of it may not.
        let mut partial = rev.unseen();
        let wall = (8 * 40 + 4) as u32;
        let seen: Vec<_> = news_of(&known)
            .into_iter()
            .filter(|&(i, _)| i != wall)
            .collect();
        partial.observe(&rev, &seen);
        assert!(partial.may_reveal(&rev, Cell::new(5, 8), 1));
        assert!(!partial.may_reveal(&rev, Cell::new(14, 5), 3));
        // A pose outside the grid is never ruled out.
        assert!(unseen.may_reveal(&rev, Cell::new(-1, 5), 30));
        assert!(unseen.may_reveal(&rev, Cell::new(5, 20), 30));
    }

    /// A `w` x `h` grid of rock with the free room `xs` x `ys`.
    fn room(w: u32, h: u32, xs: std::ops::Range<i32>, ys: std::ops::Range<i32>) -> TruthGrid {
        let mut truth = Grid::new(w, h, Truth::Occupied);
        for y in ys {
            for x in xs.clone() {
                truth.set(Cell::new(x, y), Truth::Free);
            }
        }
        truth
    }

    /// A noise-free sensor of 360 beams over the full circle.
    fn full_circle(range: u32) -> SensorConfig {
        SensorConfig {
            range,
            beams: 360,
            fov_deg: 360.0,
            noise_std: 0.0,
        }
    }

    /// A `w` x `h` grid whose cells are occupied with probability `density`, and its free
    /// cells.
    fn random_world(
        w: i32,
        h: i32,
        density: f64,
        rng: &mut impl rand::Rng,
    ) -> (TruthGrid, Vec<Cell>) {
        let mut truth = Grid::new(w as u32, h as u32, Truth::Free);
        for y in 0..h {
            for x in 0..w {
                if rng.random_bool(density) {
                    truth.set(Cell::new(x, y), Truth::Occupied);
                }
            }
        }
        let free = truth
            .iter()
            .filter(|&(_, t)| t == Truth::Free)
            .map(|(c, _)| c)
            .collect();
        (truth, free)
    }

    /// The next pose of a random walk: mostly a step to a free neighbour (or staying, which
    /// revisits), sometimes a jump to any free cell.
    fn walk_on(truth: &TruthGrid, free: &[Cell], pose: Cell, rng: &mut impl rand::Rng) -> Cell {
        if rng.random_bool(0.2) {
            free[rng.random_range(0..free.len())]
        } else {
            let n = pose.neighbors8()[rng.random_range(0..8)];
            if truth.get(n) == Some(Truth::Free) {
                n
            } else {
                pose
            }
        }
    }

    /// Every known cell of `known` as a scan's news.
    fn news_of(known: &[Belief]) -> Vec<(u32, Belief)> {
        known
            .iter()
            .enumerate()
            .filter(|&(_, &k)| k != Belief::Unknown)
            .map(|(i, &k)| (i as u32, k))
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Along random walks on random grids, whenever the counts say a pose cannot reveal
        /// anything, a scan from it reports nothing; and the counts kept from the scans' news
        /// always equal a recount from the known map.
        #[test]
        fn a_scan_the_counts_rule_out_reports_nothing(
            w in 1i32..60,
            h in 1i32..60,
            density in 0.0f64..0.5,
            range in 1u32..30,
            beams in prop::sample::select(vec![8u32, 90, 360, 720]),
            seed in any::<u64>(),
            steps in 1usize..120,
            shift in 0u32..=3,
        ) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let (truth, free) = random_world(w, h, density, &mut rng);
            prop_assume!(!free.is_empty());
            let mut sensor = Sensor::new(SensorConfig { range, beams, fov_deg: 360.0, noise_std: 0.0 });
            prop_assert!(sensor.repeats_exactly());
            let rev = Revealable::with_blocks(&truth, shift);
            let mut unseen = rev.unseen();
            let mut known = vec![Belief::Unknown; truth.len()];
            let mut news = Vec::new();
            let mut pose = free[rand::Rng::random_range(&mut rng, 0..free.len())];
            for _ in 0..steps {
                let may = unseen.may_reveal(&rev, pose, range);
                news.clear();
                sensor.scan_changes(&truth, pose, 0.0, &mut rng, &mut known, &mut news);
                if !may {
                    prop_assert!(news.is_empty(), "ruled out at {pose:?}, reported {}", news.len());
                }
                unseen.observe(&rev, &news);
                prop_assert_eq!(&unseen, &recount(&rev, &known));
                pose = walk_on(&truth, &free, pose, &mut rng);
            }
        }

        /// Along random walks on random grids, a scan that passes over the beams whose
        /// blocks hold no news (`Sensor::scan_changes_skipping` with [`ScanSkip::news`])
        /// reports exactly what a scan of every beam reports, in the same order, and leaves
        /// the same known map: for full and partial fields of view, grids smaller and larger
        /// than the sensor's window, and ranges up to past the default.
        #[test]
        fn scans_passing_over_blocks_without_news_report_what_full_scans_report(
            w in 1i32..110,
            h in 1i32..110,
            density in 0.0f64..0.4,
            range in 1u32..50,
            beams in prop::sample::select(vec![8u32, 90, 360, 720]),
            fov_deg in prop_oneof![Just(360.0f64), 30.0f64..330.0],
            seed in any::<u64>(),
            steps in 1usize..80,
        ) {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let (truth, free) = random_world(w, h, density, &mut rng);
            prop_assume!(!free.is_empty());
            let cfg = SensorConfig { range, beams, fov_deg, noise_std: 0.0 };
            let (mut full, mut skipping) = (Sensor::new(cfg), Sensor::new(cfg));
            let rev = Revealable::new(&truth);
            let mut skip = rev.robot();
            prop_assert!(skip.news(&rev).is_some());
            let (mut known_full, mut known_skip) = (vec![Belief::Unknown; truth.len()], vec![Belief::Unknown; truth.len()]);
            let (mut want, mut got) = (Vec::new(), Vec::new());
            let mut pose = free[rand::Rng::random_range(&mut rng, 0..free.len())];
            for step in 0..steps {
                let heading = step as f64 * 0.7;
                want.clear();
                got.clear();
                full.scan_changes(&truth, pose, heading, &mut rng, &mut known_full, &mut want);
                let news = skip.news(&rev).expect("blocks of the sensor's size");
                skipping.scan_changes_skipping(&truth, pose, heading, &mut rng, &mut known_skip, &mut got, Some(news));
                prop_assert_eq!(&got, &want, "step {} at {:?}", step, pose);
                prop_assert_eq!(&known_skip, &known_full);
                skip.observe(&rev, &got);
                pose = walk_on(&truth, &free, pose, &mut rng);
            }
        }
    }

    /// In a room seen whole but for one far corner, a scan from the room's other end passes
    /// over the beams that point away from that corner, and reports what a full scan does.
    #[test]
    fn a_scan_near_seen_blocks_passes_over_their_beams() {
        let truth = room(64, 16, 1..63, 1..15);
        let cfg = full_circle(40);
        let rev = Revealable::new(&truth);
        let mut skip = rev.robot();
        let mut known = vec![Belief::Unknown; truth.len()];
        // Everything is known but the 8 x 8 block at the far right end.
        for (idx, k) in known.iter_mut().enumerate() {
            if (idx as i32 % 64) < 56 {
                *k = Belief::from(truth[idx]);
            }
        }
        skip.observe(&rev, &news_of(&known));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut sensor, mut full) = (Sensor::new(cfg), Sensor::new(cfg));
        let mut known_full = known.clone();
        let (mut got, mut want) = (Vec::new(), Vec::new());
        let pose = Cell::new(30, 8);
        let news = skip.news(&rev).expect("the sensor's blocks");
        sensor.scan_changes_skipping(
            &truth,
            pose,
            0.0,
            &mut rng,
            &mut known,
            &mut got,
            Some(news),
        );
        full.scan_changes(&truth, pose, 0.0, &mut rng, &mut known_full, &mut want);
        assert_eq!(got, want);
        assert!(!got.is_empty(), "the unknown end is in range");
        let passed = sensor.beams_passed_over();
        assert!(passed > 180, "only {passed} of 360 beams passed over");
        assert!(passed < 360, "the beams toward the unknown end were cast");
        assert_eq!(full.beams_passed_over(), 0);
    }

    #[test]
    fn counts_in_other_blocks_give_no_news_to_skip_by() {
        let truth = Grid::new(20, 20, Truth::Free);
        let rev = Revealable::with_blocks(&truth, 2);
        assert!(rev.robot().news(&rev).is_none());
    }
}
