//! Belief-map updates: applying a robot's own scans and merging maps heard from teammates.
//!
//! Two rules, one per source of information:
//! - **Own scans overwrite.** [`apply_scan`] writes every observed cell, so the latest own
//!   observation wins (this is how a robot corrects a stale or noisy reading).
//! - **Teammates only fill gaps.** [`merge`] and [`merge_cells`] copy a teammate's known cell
//!   only where the receiver's cell is still `Unknown`; cells the receiver knows keep their
//!   value. Merging never creates knowledge neither side had, is idempotent, and leaves the
//!   receiver knowing the union of both known sets.
//!
//! The two maps of a merge are distinct objects by construction: `merge` takes `&mut` to the
//! receiver and `&` to the sender, which the borrow checker forbids from aliasing. (The
//! reference implementation made both robots share one map object after their first
//! contact.)

use crate::grid::{Belief, BeliefGrid};

/// What one [`apply_scan`] changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScanUpdate {
    /// Cells that went from `Unknown` to known (the exploration gain of the scan).
    pub newly_known: usize,
    /// Cells whose value changed at all (newly known ones included).
    pub changed: usize,
}

/// Writes a robot's own scan (`(row-major index, observed state)` pairs, as produced by
/// [`crate::sensor::Sensor::scan`]) into its belief map; the latest observation of a cell
/// overwrites the earlier one. `Unknown` entries are ignored (a scan never erases knowledge).
/// Every index must lie inside the grid.
pub fn apply_scan(belief: &mut BeliefGrid, scan: &[(u32, Belief)]) -> ScanUpdate {
    let mut update = ScanUpdate::default();
    let cells = belief.cells_mut();
    for &(idx, observed) in scan {
        debug_assert!(
            (idx as usize) < cells.len(),
            "scan index {idx} outside the grid"
        );
        if observed == Belief::Unknown {
            continue;
        }
        let cell = &mut cells[idx as usize];
        if *cell != observed {
            update.changed += 1;
            update.newly_known += usize::from(*cell == Belief::Unknown);
            *cell = observed;
        }
    }
    update
}

/// Merges a teammate's whole map `from` into `into`: each cell of `into` that is `Unknown`
/// takes `from`'s value; known cells of `into` are kept. Returns the number of cells of
/// `into` that became known. Panics if the two grids differ in size (teammates always share
/// the map's dimensions, so a mismatch is a bug).
pub fn merge(into: &mut BeliefGrid, from: &BeliefGrid) -> usize {
    assert!(
        into.same_size(from),
        "merging a {}x{} map into a {}x{} one",
        from.width(),
        from.height(),
        into.width(),
        into.height()
    );
    // Chunks of at most 255 cells let the gain be counted in a `u8`, which keeps the whole
    // loop in byte-wide SIMD lanes (about 8x faster than a `usize` counter).
    const CHUNK: usize = u8::MAX as usize;
    let mut gained = 0usize;
    for (mine, theirs) in into
        .cells_mut()
        .chunks_mut(CHUNK)
        .zip(from.cells().chunks(CHUNK))
    {
        let mut chunk_gain = 0u8;
        for (m, &t) in mine.iter_mut().zip(theirs) {
            let unknown = *m as u8 == Belief::Unknown as u8;
            chunk_gain += u8::from(unknown & (t as u8 != Belief::Unknown as u8));
            *m = if unknown { t } else { *m };
        }
        gained += usize::from(chunk_gain);
    }
    gained
}

/// Merges a delta-coded list of a teammate's known cells (`(row-major index, state)`) with the
/// same rule as [`merge`]: a cell is written only if it is `Unknown` in `into`. Entries with
/// an index outside the grid or an `Unknown` state are ignored, so a malformed message cannot
/// corrupt the map. Returns the number of cells that became known.
pub fn merge_cells(into: &mut BeliefGrid, cells: impl IntoIterator<Item = (u32, Belief)>) -> usize {
    let grid = into.cells_mut();
    let mut gained = 0;
    for (idx, theirs) in cells {
        if let Some(mine) = grid.get_mut(idx as usize)
            && *mine == Belief::Unknown
            && theirs != Belief::Unknown
        {
            *mine = theirs;
            gained += 1;
        }
    }
    gained
}

/// Number of known (free or occupied) cells of `belief`.
pub fn known_count(belief: &BeliefGrid) -> usize {
    belief.cells().iter().filter(|b| b.is_known()).count()
}

/// Parses an ASCII belief map for tests: `?` unknown, `.` free, `#` occupied, one line per
/// row; blank lines and surrounding whitespace are skipped.
#[cfg(test)]
pub(crate) fn belief_from_ascii(text: &str) -> BeliefGrid {
    let rows: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let width = rows.first().map_or(0, |r| r.chars().count());
    let cells: Vec<Belief> = rows
        .iter()
        .flat_map(|r| {
            assert_eq!(r.chars().count(), width, "ragged ASCII map");
            r.chars().map(|ch| match ch {
                '?' => Belief::Unknown,
                '.' => Belief::Free,
                '#' => Belief::Occupied,
                other => panic!("unexpected map character {other:?}"),
            })
        })
        .collect();
    BeliefGrid::from_vec(width as u32, rows.len() as u32, cells).expect("rectangular map")
}

/// Renders a belief map as ASCII (the inverse of [`belief_from_ascii`]), one line per row.
#[cfg(test)]
pub(crate) fn belief_to_ascii(belief: &BeliefGrid) -> String {
    let mut text = String::new();
    for (i, b) in belief.cells().iter().enumerate() {
        text.push(match b {
            Belief::Unknown => '?',
            Belief::Free => '.',
            Belief::Occupied => '#',
        });
        if (i + 1) % belief.width() as usize == 0 {
            text.push('\n');
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use expect_test::expect;
    use proptest::prelude::*;

    #[test]
    fn own_scan_overwrites_and_counts_new_and_changed_cells() {
        let mut belief = belief_from_ascii(
            "
            ??..
            ##..
            ",
        );
        let scan = [
            (0, Belief::Free),     // unknown -> free: new
            (1, Belief::Occupied), // unknown -> occupied: new
            (2, Belief::Free),     // unchanged
            (3, Belief::Occupied), // free -> occupied: changed only
            (4, Belief::Unknown),  // ignored
        ];
        let update = apply_scan(&mut belief, &scan);
        assert_eq!(
            update,
            ScanUpdate {
                newly_known: 2,
                changed: 3
            }
        );
        expect![[r#"
            .#.#
            ##..
        "#]]
        .assert_eq(&belief_to_ascii(&belief));
    }

    #[test]
    fn merge_fills_only_unknown_cells_and_keeps_maps_separate() {
        let mut mine = belief_from_ascii(
            "
            ..??
            #.??
            ",
        );
        let theirs = belief_from_ascii(
            "
            ##..
            ??#?
            ",
        );
        assert_eq!(merge(&mut mine, &theirs), 3);
        expect![[r#"
            ....
            #.#?
        "#]]
        .assert_eq(&belief_to_ascii(&mine));
        // The sender's map is untouched, and later changes to either map stay local.
        expect![[r#"
            ##..
            ??#?
        "#]]
        .assert_eq(&belief_to_ascii(&theirs));
        assert_eq!(merge(&mut mine, &theirs), 0);
    }

    #[test]
    fn merge_cells_ignores_out_of_range_and_unknown_entries() {
        let mut mine = belief_from_ascii("?.?");
        let gained = merge_cells(
            &mut mine,
            [
                (0, Belief::Occupied),
                (1, Belief::Occupied),
                (2, Belief::Unknown),
                (99, Belief::Free),
            ],
        );
        assert_eq!(gained, 1);
        assert_eq!(belief_to_ascii(&mine), "#.?\n");
    }

    fn arb_belief(n: usize) -> impl Strategy<Value = Vec<Belief>> {
        proptest::collection::vec(
            prop_oneof![
                Just(Belief::Unknown),
                Just(Belief::Free),
                Just(Belief::Occupied)
            ],
            n,
        )
    }

    fn arb_pair() -> impl Strategy<Value = (BeliefGrid, BeliefGrid)> {
        (1u32..20, 1u32..20).prop_flat_map(|(w, h)| {
            let n = (w * h) as usize;
            (arb_belief(n), arb_belief(n)).prop_map(move |(a, b)| {
                (
                    Grid::from_vec(w, h, a).expect("sized"),
                    Grid::from_vec(w, h, b).expect("sized"),
                )
            })
        })
    }

    proptest! {
        #[test]
        fn merge_knows_exactly_the_union_and_keeps_own_values((a, b) in arb_pair()) {
            let mut merged = a.clone();
            let gained = merge(&mut merged, &b);
            let mut expected_gain = 0;
            for i in 0..a.len() {
                prop_assert_eq!(merged[i].is_known(), a[i].is_known() || b[i].is_known());
                if a[i].is_known() {
                    prop_assert_eq!(merged[i], a[i]);
                } else {
                    prop_assert_eq!(merged[i], b[i]);
                    expected_gain += usize::from(b[i].is_known());
                }
            }
            prop_assert_eq!(gained, expected_gain);
            prop_assert_eq!(known_count(&merged), known_count(&a) + gained);
        }

        #[test]
        fn merge_is_idempotent((a, b) in arb_pair()) {
            let mut once = a.clone();
            merge(&mut once, &b);
            let mut twice = once.clone();
            prop_assert_eq!(merge(&mut twice, &b), 0);
            prop_assert_eq!(&twice, &once);
            let mut self_merge = a.clone();
            prop_assert_eq!(merge(&mut self_merge, &a), 0);
            prop_assert_eq!(self_merge, a);
        }

        #[test]
        fn merge_cells_matches_whole_map_merge((a, b) in arb_pair()) {
            let mut whole = a.clone();
            let mut delta = a.clone();
            let gained_whole = merge(&mut whole, &b);
            let known = b.cells().iter().enumerate()
                .filter(|(_, s)| s.is_known())
                .map(|(i, &s)| (i as u32, s));
            prop_assert_eq!(merge_cells(&mut delta, known), gained_whole);
            prop_assert_eq!(delta, whole);
        }

        #[test]
        fn apply_scan_counts_match_a_before_after_diff(
            (a, b) in arb_pair(),
            picks in proptest::collection::vec(any::<proptest::sample::Index>(), 0..50),
        ) {
            // A scan of distinct cells with known states, taken from `b`.
            let mut seen = std::collections::HashSet::new();
            let scan: Vec<(u32, Belief)> = picks.iter()
                .map(|p| p.index(a.len()))
                .filter(|&i| seen.insert(i))
                .map(|i| (i as u32, if b[i].is_known() { b[i] } else { Belief::Free }))
                .collect();
            let mut after = a.clone();
            let update = apply_scan(&mut after, &scan);
            let changed = (0..a.len()).filter(|&i| a[i] != after[i]).count();
            let newly = (0..a.len()).filter(|&i| !a[i].is_known() && after[i].is_known()).count();
            prop_assert_eq!(update, ScanUpdate { newly_known: newly, changed });
            for &(i, s) in &scan {
                prop_assert_eq!(after[i as usize], s);
            }
        }
    }
}
