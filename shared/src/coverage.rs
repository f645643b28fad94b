//! Exploration coverage: which reachable free cells each robot and the team have sensed.
//!
//! Coverage counts only cells of the map's *reachable* mask (the explorable free component,
//! `WorldMap::reachable`): free space the robots cannot get to does not count, and neither do
//! obstacles. A cell counts for a robot once one of the robot's own scans has reported it
//! `Free`; it stays counted (a later noisy `Occupied` reading does not uncount it). The team
//! has sensed the union of what its robots sensed. What a robot merely heard from teammates
//! is not "sensed" here; the per-robot belief maps carry that (see [`known_free_fraction`]).
//!
//! [`CoverageTracker`] keeps one bitset per robot and one for the team and updates them in
//! `O(cells in the scan)`, so the world server can track coverage every tick for free.

use crate::grid::{Belief, BeliefGrid, Grid};

const WORD_BITS: usize = 64;

/// A fixed-size bitset over row-major cell indices.
#[derive(Debug, Clone, PartialEq, Eq)]
struct BitSet {
    words: Vec<u64>,
}

impl BitSet {
    fn new(n_bits: usize) -> Self {
        Self {
            words: vec![0; n_bits.div_ceil(WORD_BITS)],
        }
    }

    fn contains(&self, i: usize) -> bool {
        self.words[i / WORD_BITS] >> (i % WORD_BITS) & 1 == 1
    }

    /// Sets bit `i`; returns true if it was clear before.
    fn insert(&mut self, i: usize) -> bool {
        let word = &mut self.words[i / WORD_BITS];
        let bit = 1u64 << (i % WORD_BITS);
        let was_clear = *word & bit == 0;
        *word |= bit;
        was_clear
    }

    fn clear(&mut self) {
        self.words.fill(0);
    }
}

/// Cells newly counted by one [`CoverageTracker::observe`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoverageGain {
    /// Reachable free cells this robot had not sensed before.
    pub robot: usize,
    /// Reachable free cells no robot of the team had sensed before.
    pub team: usize,
}

/// Incremental per-robot and team coverage of one map's reachable free cells.
#[derive(Debug, Clone)]
pub struct CoverageTracker {
    reachable: BitSet,
    n_cells: usize,
    n_reachable: usize,
    robots: Vec<BitSet>,
    robot_counts: Vec<usize>,
    team: BitSet,
    team_count: usize,
    /// Sum of `robot_counts`, for the overlap metric.
    robot_sum: usize,
}

impl CoverageTracker {
    /// A tracker for `n_robots` robots over the `true` cells of `reachable`, with nothing
    /// sensed yet.
    pub fn new(reachable: &Grid<bool>, n_robots: usize) -> Self {
        let n_cells = reachable.len();
        let mut mask = BitSet::new(n_cells);
        let mut n_reachable = 0;
        for (i, _) in reachable.cells().iter().enumerate().filter(|(_, r)| **r) {
            mask.insert(i);
            n_reachable += 1;
        }
        Self {
            reachable: mask,
            n_cells,
            n_reachable,
            robots: vec![BitSet::new(n_cells); n_robots],
            robot_counts: vec![0; n_robots],
            team: BitSet::new(n_cells),
            team_count: 0,
            robot_sum: 0,
        }
    }

    /// Forgets everything sensed (for a new episode on the same map) without reallocating.
    pub fn reset(&mut self) {
        for bits in &mut self.robots {
            bits.clear();
        }
        self.robot_counts.fill(0);
        self.team.clear();
        self.team_count = 0;
        self.robot_sum = 0;
    }

    /// Records one scan of `robot` (`(row-major index, observed state)` pairs, as from
    /// [`crate::sensor::Sensor::scan`]): every reachable cell reported `Free` counts as
    /// sensed. Indices outside the map are ignored. Panics if `robot >= n_robots()`.
    pub fn observe(&mut self, robot: usize, scan: &[(u32, Belief)]) -> CoverageGain {
        debug_assert!(robot < self.robots.len(), "robot {robot} out of range");
        let mut gain = CoverageGain::default();
        let bits = &mut self.robots[robot];
        for &(idx, state) in scan {
            let idx = idx as usize;
            if state != Belief::Free || idx >= self.n_cells || !self.reachable.contains(idx) {
                continue;
            }
            if bits.insert(idx) {
                gain.robot += 1;
                if self.team.insert(idx) {
                    gain.team += 1;
                }
            }
        }
        self.robot_counts[robot] += gain.robot;
        self.robot_sum += gain.robot;
        self.team_count += gain.team;
        gain
    }

    /// Number of robots tracked.
    pub fn n_robots(&self) -> usize {
        self.robots.len()
    }

    /// Number of reachable free cells (the denominator of every fraction).
    pub fn n_reachable(&self) -> usize {
        self.n_reachable
    }

    /// Reachable free cells sensed by `robot`.
    pub fn robot_known_free(&self, robot: usize) -> usize {
        self.robot_counts[robot]
    }

    /// Fraction of the reachable free cells sensed by `robot`.
    pub fn robot_fraction(&self, robot: usize) -> f64 {
        fraction(self.robot_counts[robot], self.n_reachable)
    }

    /// Reachable free cells sensed by at least one robot.
    pub fn team_known_free(&self) -> usize {
        self.team_count
    }

    /// Fraction of the reachable free cells sensed by the team (the `explored_fraction`
    /// metric). A map without reachable cells counts as fully explored (1.0).
    pub fn team_fraction(&self) -> f64 {
        fraction(self.team_count, self.n_reachable)
    }

    /// True if some robot has sensed the cell at row-major index `idx` free.
    pub fn team_sensed(&self, idx: usize) -> bool {
        idx < self.n_cells && self.team.contains(idx)
    }

    /// The `overlap` metric: sum over robots of their sensed cells divided by the team's
    /// sensed cells, minus 1 (0 when nothing is sensed yet, `n_robots - 1` when all robots
    /// sensed the same cells).
    pub fn overlap(&self) -> f64 {
        if self.team_count == 0 {
            0.0
        } else {
            self.robot_sum as f64 / self.team_count as f64 - 1.0
        }
    }
}

/// `count / total`, with an empty total counting as complete.
fn fraction(count: usize, total: usize) -> f64 {
    if total == 0 {
        1.0
    } else {
        count as f64 / total as f64
    }
}

/// Fraction of the `true` cells of `reachable` that `belief` knows as `Free` (a robot's own
/// view of the coverage, including what it heard from teammates). Panics if the sizes differ.
pub fn known_free_fraction(belief: &BeliefGrid, reachable: &Grid<bool>) -> f64 {
    assert!(belief.same_size(reachable), "belief and mask sizes differ");
    let mut total = 0;
    let mut known = 0;
    for (&state, &r) in belief.cells().iter().zip(reachable.cells()) {
        total += usize::from(r);
        known += usize::from(r && state == Belief::Free);
    }
    fraction(known, total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn mask(text: &str) -> Grid<bool> {
        let rows: Vec<&str> = text.split_whitespace().collect();
        let cells = rows
            .iter()
            .flat_map(|r| r.chars().map(|c| c == 'r'))
            .collect();
        Grid::from_vec(rows[0].len() as u32, rows.len() as u32, cells).expect("rectangular")
    }

    #[test]
    fn coverage_counts_only_reachable_cells_reported_free() {
        // `r` reachable, `x` not (wall or unreachable pocket).
        let reachable = mask("rrx rrx xxr");
        let mut tracker = CoverageTracker::new(&reachable, 2);
        assert_eq!(tracker.n_reachable(), 5);
        let gain = tracker.observe(
            0,
            &[
                (0, Belief::Free),
                (1, Belief::Occupied), // A false obstacle: not sensed free.
                (2, Belief::Free),     // Not reachable.
                (8, Belief::Free),
                (99, Belief::Free), // Outside the map.
            ],
        );
        assert_eq!(gain, CoverageGain { robot: 2, team: 2 });
        assert_eq!(tracker.team_fraction(), 2.0 / 5.0);
        assert!(tracker.team_sensed(8) && !tracker.team_sensed(1));
    }

    #[test]
    fn overlap_is_summed_robot_coverage_over_team_coverage_minus_one() {
        let reachable = mask("rrrr");
        let mut tracker = CoverageTracker::new(&reachable, 2);
        assert_eq!(tracker.overlap(), 0.0);
        tracker.observe(0, &[(0, Belief::Free), (1, Belief::Free)]);
        let gain = tracker.observe(1, &[(1, Belief::Free), (2, Belief::Free)]);
        assert_eq!(gain, CoverageGain { robot: 2, team: 1 });
        assert_eq!(tracker.team_known_free(), 3);
        assert_eq!(tracker.robot_known_free(1), 2);
        assert!((tracker.overlap() - (4.0 / 3.0 - 1.0)).abs() < 1e-12);
        // Re-sensing known cells changes nothing.
        assert_eq!(
            tracker.observe(0, &[(0, Belief::Free)]),
            CoverageGain::default()
        );
        tracker.reset();
        assert_eq!((tracker.team_known_free(), tracker.overlap()), (0, 0.0));
    }

    #[test]
    fn per_robot_fractions_reset_and_the_map_edge() {
        // 64 cells: one whole bitset word, so the index just past the map is past the word.
        let reachable = mask(&"r".repeat(64));
        let mut tracker = CoverageTracker::new(&reachable, 3);
        assert_eq!(tracker.n_robots(), 3);
        tracker.observe(1, &[(0, Belief::Free), (63, Belief::Free)]);
        assert_eq!(tracker.robot_fraction(1), 2.0 / 64.0);
        assert_eq!(tracker.robot_fraction(0), 0.0);
        assert!(tracker.team_sensed(63) && !tracker.team_sensed(64) && !tracker.team_sensed(1));
        // After a reset the same cells count again: the bits were cleared, not only the counts.
        tracker.reset();
        assert!(!tracker.team_sensed(0));
        let gain = tracker.observe(1, &[(0, Belief::Free), (63, Belief::Free)]);
        assert_eq!(gain, CoverageGain { robot: 2, team: 2 });
    }

    #[test]
    fn known_free_fraction_reads_a_belief_map() {
        let reachable = mask("rrx");
        let belief =
            Grid::from_vec(3, 1, vec![Belief::Free, Belief::Unknown, Belief::Free]).expect("sized");
        assert_eq!(known_free_fraction(&belief, &reachable), 0.5);
        // Asymmetric, so that counting the cells that are not free gives another answer.
        let belief = Grid::from_vec(3, 1, vec![Belief::Free, Belief::Free, Belief::Occupied])
            .expect("sized");
        assert_eq!(known_free_fraction(&belief, &mask("rrr")), 2.0 / 3.0);
    }

    proptest! {
        #[test]
        fn tracker_matches_recounting_from_scratch(
            reach in proptest::collection::vec(any::<bool>(), 1..200),
            scans in proptest::collection::vec(
                (0usize..3, proptest::collection::vec((0u32..220, 0u8..3), 0..40)),
                0..10,
            ),
        ) {
            let n = reach.len();
            let reachable = Grid::from_vec(n as u32, 1, reach.clone()).expect("sized");
            let mut tracker = CoverageTracker::new(&reachable, 3);
            let mut sensed = vec![std::collections::HashSet::new(); 3];
            for (robot, cells) in &scans {
                let scan: Vec<(u32, Belief)> =
                    cells.iter().map(|&(i, code)| (i, Belief::from_code(code))).collect();
                tracker.observe(*robot, &scan);
                for &(i, b) in &scan {
                    if b == Belief::Free && (i as usize) < n && reach[i as usize] {
                        sensed[*robot].insert(i);
                    }
                }
            }
            let team: std::collections::HashSet<u32> = sensed.iter().flatten().copied().collect();
            let n_reachable = reach.iter().filter(|r| **r).count();
            prop_assert_eq!(tracker.team_known_free(), team.len());
            let expected = if n_reachable == 0 { 1.0 } else { team.len() as f64 / n_reachable as f64 };
            prop_assert_eq!(tracker.team_fraction(), expected);
            let sum: usize = sensed.iter().map(|s| s.len()).sum();
            for (robot, cells) in sensed.iter().enumerate() {
                prop_assert_eq!(tracker.robot_known_free(robot), cells.len());
            }
            if !team.is_empty() {
                prop_assert!((tracker.overlap() - (sum as f64 / team.len() as f64 - 1.0)).abs() < 1e-12);
            }
        }
    }
}
