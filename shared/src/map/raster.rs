//! Grid processing shared by the file loaders: conservative resampling, the size limit, and
//! cropping to the reachable free space plus a wall margin.

use super::{MAX_MAP_CELLS, MapError, Room, WorldMap, largest_free_component};
use crate::grid::{Cell, Grid, Truth, TruthGrid};
use std::path::Path;

/// Tolerance when mapping cell edges between resolutions, so that an exact ratio such as
/// 0.05 -> 0.1 is not spoiled by floating-point rounding.
const EDGE_EPSILON: f64 = 1e-9;

/// Resamples `truth` from `from_res` to `to_res` metres per cell, conservatively: an output
/// cell is occupied if any source cell overlapping its area is occupied, so walls never
/// vanish when downsampling (they may grow by up to one output cell, and narrow doors may
/// close). Upsampling by an integer factor is exact; by a fractional factor, cells that
/// straddle a source wall edge become walls. The output covers the whole source extent
/// (`ceil` of the metric size) and keeps the top-left corner fixed.
///
/// Both resolutions must be positive and finite. The output is allocated without a size
/// check; loaders check [`MAX_MAP_CELLS`] first.
pub fn resample(truth: &TruthGrid, from_res: f64, to_res: f64) -> TruthGrid {
    let factor = to_res / from_res;
    if (factor - 1.0).abs() < EDGE_EPSILON || truth.is_empty() {
        return truth.clone();
    }
    let (out_w, out_h) = resampled_size(truth.width(), truth.height(), factor);
    let cols = source_ranges(out_w, truth.width(), factor);
    let rows = source_ranges(out_h, truth.height(), factor);
    // First reduce each source row onto the output columns, then reduce rows.
    let mut row_reduced: Grid<bool> = Grid::new(out_w, truth.height(), false);
    for sy in 0..truth.height() as i32 {
        for (ox, &(lo, hi)) in cols.iter().enumerate() {
            let occupied = (lo..hi).any(|sx| truth[Cell::new(sx, sy)] == Truth::Occupied);
            row_reduced[Cell::new(ox as i32, sy)] = occupied;
        }
    }
    let mut out = Grid::new(out_w, out_h, Truth::Free);
    for (oy, &(lo, hi)) in rows.iter().enumerate() {
        for ox in 0..out_w as i32 {
            if (lo..hi).any(|sy| row_reduced[Cell::new(ox, sy)]) {
                out[Cell::new(ox, oy as i32)] = Truth::Occupied;
            }
        }
    }
    out
}

/// The output size of resampling a `width` x `height` grid by `factor` (source cells per
/// output cell).
pub(super) fn resampled_size(width: u32, height: u32, factor: f64) -> (u32, u32) {
    let scaled = |n: u32| {
        let cells = (f64::from(n) / factor - EDGE_EPSILON).ceil().max(1.0);
        // Saturate: callers compare the size against the limit before allocating.
        if cells >= f64::from(u32::MAX) {
            u32::MAX
        } else {
            cells as u32
        }
    };
    (scaled(width), scaled(height))
}

/// For each output index, the half-open range of source indices whose area overlaps it.
fn source_ranges(n_out: u32, n_src: u32, factor: f64) -> Vec<(i32, i32)> {
    (0..n_out)
        .map(|i| {
            let lo = (f64::from(i) * factor + EDGE_EPSILON).floor() as i64;
            let hi = (f64::from(i + 1) * factor - EDGE_EPSILON).ceil() as i64;
            let lo = lo.clamp(0, i64::from(n_src) - 1);
            let hi = hi.clamp(lo + 1, i64::from(n_src));
            (lo as i32, hi as i32)
        })
        .collect()
}

/// Fails with [`MapError::TooLarge`] if a `width` x `height` map exceeds [`MAX_MAP_CELLS`].
pub(super) fn check_size(name: &str, width: u64, height: u64) -> Result<(), MapError> {
    if width.saturating_mul(height) > MAX_MAP_CELLS {
        return Err(MapError::TooLarge {
            name: name.to_string(),
            width,
            height,
            max_cells: MAX_MAP_CELLS,
        });
    }
    Ok(())
}

/// The inclusive bounding box of the `true` cells, or `None` if there is none.
pub(super) fn bounding_box(mask: &Grid<bool>) -> Option<(Cell, Cell)> {
    let mut bounds: Option<(Cell, Cell)> = None;
    for (c, on) in mask.iter() {
        if !on {
            continue;
        }
        bounds = Some(match bounds {
            None => (c, c),
            Some((lo, hi)) => (
                Cell::new(lo.x.min(c.x), lo.y.min(c.y)),
                Cell::new(hi.x.max(c.x), hi.y.max(c.y)),
            ),
        });
    }
    bounds
}

/// Crops a file map to the bounding box of its largest free component plus `margin` cells
/// (at least 1) of wall, forces the outer ring to be occupied, moves the rooms into the new
/// frame (dropping those left outside), and wraps the result named `name`. Errors name
/// `source`, the file the map came from.
pub(super) fn finish(
    name: &str,
    source: &Path,
    truth: &TruthGrid,
    resolution: f64,
    rooms: Vec<Room>,
    margin: u32,
) -> Result<WorldMap, MapError> {
    let component = largest_free_component(truth);
    let (lo, hi) = bounding_box(&component).ok_or_else(|| MapError::NoFreeCell {
        name: source.display().to_string(),
    })?;
    let margin = i32::try_from(margin.max(1)).unwrap_or(i32::MAX / 4);
    let origin = lo.offset(-margin, -margin);
    let width = (hi.x - lo.x + 1 + 2 * margin) as u32;
    let height = (hi.y - lo.y + 1 + 2 * margin) as u32;
    let mut out = Grid::new(width, height, Truth::Occupied);
    for y in 1..height as i32 - 1 {
        for x in 1..width as i32 - 1 {
            if truth.get(origin.offset(x, y)) == Some(Truth::Free) {
                out[Cell::new(x, y)] = Truth::Free;
            }
        }
    }
    let rooms = rooms
        .into_iter()
        .filter_map(|room| shift_room(room, origin, width, height))
        .collect();
    WorldMap::from_truth(name, out, resolution, rooms)
}

/// Moves a room into a frame whose top-left is `origin`, clipped to `width` x `height`;
/// `None` if nothing of it is left.
fn shift_room(room: Room, origin: Cell, width: u32, height: u32) -> Option<Room> {
    let min = Cell::new(
        (room.min.x - origin.x).max(0),
        (room.min.y - origin.y).max(0),
    );
    let max = Cell::new(
        (room.max.x - origin.x).min(width as i32 - 1),
        (room.max.y - origin.y).min(height as i32 - 1),
    );
    (min.x <= max.x && min.y <= max.y).then_some(Room {
        name: room.name,
        min,
        max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::border_is_occupied;

    fn ascii(text: &str) -> TruthGrid {
        WorldMap::from_ascii(text, 0.05).expect("test map").truth
    }

    fn to_ascii(truth: &TruthGrid) -> String {
        let mut s = String::new();
        for y in 0..truth.height() as i32 {
            for x in 0..truth.width() as i32 {
                s.push(match truth[Cell::new(x, y)] {
                    Truth::Free => '.',
                    Truth::Occupied => '#',
                });
            }
            s.push('\n');
        }
        s
    }

    #[test]
    fn downsampling_keeps_a_one_cell_wall() {
        let truth = ascii(
            "
......
......
...#..
...#..
......
......",
        );
        let half = resample(&truth, 0.05, 0.1);
        expect_test::expect![[r#"
            ...
            .#.
            ...
        "#]]
        .assert_eq(&to_ascii(&half));
    }

    #[test]
    fn downsampling_by_a_fraction_covers_the_whole_extent() {
        let truth = Grid::new(10, 7, Truth::Free);
        let out = resample(&truth, 0.05, 0.15);
        assert_eq!((out.width(), out.height()), (4, 3));
    }

    #[test]
    fn integer_upsampling_is_exact() {
        let truth = ascii(
            "
#.
.#",
        );
        let up = resample(&truth, 0.1, 0.05);
        expect_test::expect![[r#"
            ##..
            ##..
            ..##
            ..##
        "#]]
        .assert_eq(&to_ascii(&up));
    }

    #[test]
    fn same_resolution_is_identity() {
        let truth = ascii("#.#\n...\n#.#");
        assert_eq!(resample(&truth, 0.05, 0.05), truth);
    }

    #[test]
    fn finish_crops_to_the_free_space_with_a_margin() {
        let mut truth = Grid::new(20, 10, Truth::Occupied);
        for (x, y) in [(5, 4), (6, 4), (7, 4), (6, 5)] {
            truth[Cell::new(x, y)] = Truth::Free;
        }
        let room = Room {
            name: "r".into(),
            min: Cell::new(5, 4),
            max: Cell::new(7, 5),
        };
        let map = finish("t", Path::new("t"), &truth, 0.05, vec![room], 2).expect("has free cells");
        assert_eq!((map.width(), map.height()), (7, 6));
        assert_eq!(map.n_reachable, 4);
        assert!(border_is_occupied(&map.truth));
        assert_eq!(map.rooms[0].min, Cell::new(2, 2));
        assert_eq!(map.rooms[0].max, Cell::new(4, 3));
    }

    #[test]
    fn finish_with_zero_margin_still_walls_the_border() {
        let truth = Grid::new(4, 4, Truth::Free);
        let map = finish("t", Path::new("t"), &truth, 0.05, Vec::new(), 0).expect("has free cells");
        assert_eq!((map.width(), map.height()), (6, 6));
        assert!(border_is_occupied(&map.truth));
        assert_eq!(map.n_reachable, 16);
    }

    #[test]
    fn finish_without_free_cells_fails() {
        let truth = Grid::new(4, 4, Truth::Occupied);
        let err = finish(
            "nothing",
            Path::new("nothing.yaml"),
            &truth,
            0.05,
            Vec::new(),
            2,
        )
        .expect_err("no free");
        assert!(matches!(err, MapError::NoFreeCell { .. }));
        assert!(err.to_string().contains("nothing.yaml"));
    }
}
