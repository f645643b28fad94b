//! The realism knobs that change a plan's structure before it is built: the `corridors`
//! knob's long thin wing, the `pillars` knob's big hall, and the `outline` knob's L, T or U
//! outlines and cut corners.
//!
//! They work on spaces only (rectangles of free space, see [`super::plan`]), so every
//! structural invariant of a plan holds after them: spaces stay rectangles separated by
//! walls, a cut part of the building is solid wall at least an outer wall away from the
//! nearest space, and sealing still keeps only what is reachable. Each draws from its own
//! knob's stream and does nothing at intensity 0.

use super::Family;
use super::knobs::Knob;
use super::plan::{Axis, Plan, Rect, Space};
use rand::Rng;

/// Depth range of the `corridors` knob's wing (metres): a corridor with a row of rooms on
/// each side.
const WING_DEPTH_M: (f64, f64) = (9.0, 13.0);
/// A wing is made only where the building is this much deeper than the wing.
const WING_MIN_DEPTH_RATIO: f64 = 1.25;
/// A wing is made only where it is at least this many times longer than deep.
const WING_MIN_ASPECT: f64 = 2.5;
/// A wing keeps at least this share of the building's depth, so that a big floor does not
/// shrink to a sliver of its grid...
const WING_MIN_DEPTH_SHARE: f64 = 0.4;
/// ...and where that share would be deeper than this (metres), there is no wing: the floor
/// only gets the longer corridors.
const WING_MAX_DEPTH_M: f64 = 24.0;
/// How much longer (times) a region may get before a cross corridor cuts it, at
/// `corridors=1` (linear in the knob).
pub(super) const CORRIDOR_STRETCH: f64 = 3.0;

/// Smallest block that can become the big hall (square metres).
const BIG_HALL_MIN_AREA_M2: f64 = 30.0;
/// Narrowest block that can become the big hall (metres).
const BIG_HALL_MIN_SIDE_M: f64 = 3.5;
/// The big hall is drawn among the blocks at least this fraction of the largest one.
const BIG_HALL_SIZE_SHARE: f64 = 0.5;

/// Tries at drawing an outline that keeps the building connected.
const OUTLINE_ATTEMPTS: usize = 6;
/// An outline is kept only if this share of the spaces' area stays connected...
const OUTLINE_MIN_CONNECTED: f64 = 0.9;
/// ...and at least this share of the area before the cut remains...
const OUTLINE_MIN_KEPT: f64 = 0.5;
/// ...and at least this share of the corridors' area (a cut through the spine is redrawn).
const OUTLINE_MIN_CORRIDOR_KEPT: f64 = 0.6;
/// A room trimmed by an outline is kept only if both sides are at least this long
/// (metres; and at least 3 cells)...
const OUTLINE_MIN_ROOM_PIECE_M: f64 = 2.0;
/// ...and a corridor only if both sides are at least this long.
const OUTLINE_MIN_CORRIDOR_PIECE_M: f64 = 1.2;
/// Cuts shorter than this on either side are not worth making (metres).
const OUTLINE_MIN_CUT_M: f64 = 1.5;
/// Fractions of the building cut away by an L (per side).
const L_CUT: (f64, f64) = (0.3, 0.55);
/// Fractions of the side each of a T's two corner cuts takes along it...
const T_CUT_ALONG: (f64, f64) = (0.25, 0.38);
/// ...and of the depth they take across it.
const T_CUT_ACROSS: (f64, f64) = (0.3, 0.55);
/// Fractions of the side a U's notch takes along it...
const U_CUT_ALONG: (f64, f64) = (0.25, 0.45);
/// ...and of the depth it takes across it.
const U_CUT_ACROSS: (f64, f64) = (0.3, 0.55);
/// Where a U's notch lies along its side, as a fraction of the room left beside it.
const U_NOTCH_POSITION: (f64, f64) = (0.25, 0.75);
/// Fractions of the building a cut corner takes (per side).
const CORNER_CUT: (f64, f64) = (0.12, 0.25);
/// Relative weights of the L, T, U and cut-corner outlines.
const OUTLINE_WEIGHTS: [f64; 4] = [0.35, 0.2, 0.25, 0.2];

/// With probability `corridors`, narrows the footprint of an office or hospital to one long
/// wing (a corridor with rooms on both sides, or a little deeper on deep floors), where the
/// building is deep and long enough.
pub(super) fn narrow_to_wing(plan: &mut Plan, family: Family) {
    if family == Family::House {
        return;
    }
    if !plan.knobs.chance(Knob::Corridors, plan.realism.corridors) {
        return;
    }
    let rng = plan.knobs.get(Knob::Corridors);
    let depth_m = rng.random_range(WING_DEPTH_M.0..=WING_DEPTH_M.1);
    let along_draw: f64 = rng.random();
    let footprint = plan.footprint;
    let long = footprint.long_axis();
    let short = long.other();
    let share_m = WING_MIN_DEPTH_SHARE * f64::from(footprint.len(short)) * plan.resolution;
    if share_m > WING_MAX_DEPTH_M {
        return;
    }
    let depth = plan.cells(depth_m.max(share_m));
    let deep_enough = f64::from(footprint.len(short)) >= WING_MIN_DEPTH_RATIO * f64::from(depth);
    let long_enough = f64::from(footprint.len(long)) >= WING_MIN_ASPECT * f64::from(depth);
    if !(deep_enough && long_enough) {
        return;
    }
    let slack = footprint.len(short) - depth;
    let at = footprint.lo(short) + (along_draw * f64::from(slack)).round() as i32;
    plan.footprint = footprint.with_span(short, at, at + depth);
}

/// With probability `pillars`, merges the rooms of one large block (recorded by the family
/// in `plan.blocks`) into a single hall that gets a grid of pillars.
pub(super) fn big_hall(plan: &mut Plan) {
    if !plan.knobs.chance(Knob::Pillars, plan.realism.pillars) {
        return;
    }
    let cell_m2 = plan.resolution * plan.resolution;
    let min_side = plan.cells(BIG_HALL_MIN_SIDE_M);
    let big =
        |b: &Rect| b.area() as f64 * cell_m2 >= BIG_HALL_MIN_AREA_M2 && b.short_side() >= min_side;
    let largest = plan
        .blocks
        .iter()
        .filter(|b| big(b))
        .map(|b| b.area())
        .max();
    let Some(largest) = largest else {
        return;
    };
    let candidates: Vec<Rect> = plan
        .blocks
        .iter()
        .copied()
        .filter(|b| big(b) && b.area() as f64 >= BIG_HALL_SIZE_SHARE * largest as f64)
        .collect();
    let pick = plan
        .knobs
        .get(Knob::Pillars)
        .random_range(0..candidates.len());
    let block = candidates[pick];
    let mut spaces = Vec::new();
    let mut origin = Vec::new();
    for (idx, space) in plan.spaces().iter().enumerate() {
        if space.corridor || !block.contains_rect(space.rect) {
            spaces.push(*space);
            origin.push(Some(idx));
        }
    }
    spaces.push(Space {
        rect: block,
        kind: "hall",
        corridor: false,
        pillared: true,
    });
    origin.push(None);
    plan.replace_spaces(spaces, &origin);
}

/// The outline shapes.
#[derive(Debug, Clone, Copy)]
enum Outline {
    /// One corner cut away.
    L,
    /// Both corners of one side cut away.
    T,
    /// A notch in the middle of one side.
    U,
    /// A small corner cut away.
    CutCorner,
}

/// With probability `outline`, cuts the building to an L, T or U outline or cuts a corner:
/// spaces in the cut part are dropped or trimmed. An outline that would disconnect much of
/// the building, cut away most of it or of its corridors, or leave two corridors facing
/// each other along less than a door's width is drawn again (a few times, then the plan
/// stays rectangular).
pub(super) fn cut_outline(plan: &mut Plan) {
    if !plan.knobs.chance(Knob::Outline, plan.realism.outline) {
        return;
    }
    let before = Areas::of(plan.spaces());
    let min_piece = MinPiece {
        room: plan.cells(OUTLINE_MIN_ROOM_PIECE_M).max(3),
        corridor: plan.cells(OUTLINE_MIN_CORRIDOR_PIECE_M).max(3),
    };
    for _ in 0..OUTLINE_ATTEMPTS {
        let cuts = draw_outline(plan);
        if cuts.is_empty() {
            continue;
        }
        // Spaces keep an outer wall's thickness away from the cut part.
        let zones: Vec<Rect> = cuts.iter().map(|c| c.expand(plan.outer_wall)).collect();
        let (spaces, origin) = trim_spaces(plan.spaces(), &zones, min_piece);
        let after = Areas::of(&spaces);
        let saved = (plan.spaces().to_vec(), plan.hub);
        plan.replace_spaces(spaces, &origin);
        let kept = after.all > 0
            && after.all as f64 >= OUTLINE_MIN_KEPT * before.all as f64
            && after.corridors as f64 >= OUTLINE_MIN_CORRIDOR_KEPT * before.corridors as f64;
        let connected = plan.connected_area_fraction() >= OUTLINE_MIN_CONNECTED;
        if kept && connected && !plan.has_narrow_corridor_opening() {
            return;
        }
        plan.restore_spaces(saved.0, saved.1);
    }
}

/// Draws an outline: the rectangles of the grid to cut away, each reaching the grid's edge;
/// empty if the drawn cut is too small to matter.
fn draw_outline(plan: &mut Plan) -> Vec<Rect> {
    let fp = plan.footprint;
    let grid = Rect {
        x0: 0,
        y0: 0,
        x1: plan.width,
        y1: plan.height,
    };
    let min_cut = plan.cells(OUTLINE_MIN_CUT_M);
    let rng = plan.knobs.get(Knob::Outline);
    let shape = pick_outline(rng.random_range(0.0..OUTLINE_WEIGHTS.iter().sum::<f64>()));
    // The side the cuts come from: the cut reaches from it across `across`, and its
    // extent along the side runs along `along`.
    let along = if rng.random() { Axis::X } else { Axis::Y };
    let across = along.other();
    let (along_range, across_range) = match shape {
        Outline::L => (L_CUT, L_CUT),
        Outline::CutCorner => (CORNER_CUT, CORNER_CUT),
        Outline::T => (T_CUT_ALONG, T_CUT_ACROSS),
        Outline::U => (U_CUT_ALONG, U_CUT_ACROSS),
    };
    let cut_along =
        (rng.random_range(along_range.0..=along_range.1) * f64::from(fp.len(along))) as i32;
    let cut_across =
        (rng.random_range(across_range.0..=across_range.1) * f64::from(fp.len(across))) as i32;
    let high_side: bool = rng.random();
    let high_end: bool = rng.random();
    let centre_draw: f64 = rng.random_range(U_NOTCH_POSITION.0..=U_NOTCH_POSITION.1);
    if cut_along < min_cut || cut_across < min_cut {
        return Vec::new();
    }
    let across_span = if high_side {
        (fp.hi(across) - cut_across, grid.hi(across))
    } else {
        (grid.lo(across), fp.lo(across) + cut_across)
    };
    let low_end = (grid.lo(along), fp.lo(along) + cut_along);
    let high_end_span = (fp.hi(along) - cut_along, grid.hi(along));
    let spans_along = match shape {
        Outline::L | Outline::CutCorner => vec![if high_end { high_end_span } else { low_end }],
        Outline::T => vec![low_end, high_end_span],
        Outline::U => {
            let slack = fp.len(along) - cut_along;
            let start = fp.lo(along) + (centre_draw * f64::from(slack)) as i32;
            vec![(start, start + cut_along)]
        }
    };
    let band = grid.with_span(across, across_span.0, across_span.1);
    spans_along
        .into_iter()
        .map(|(lo, hi)| band.with_span(along, lo, hi))
        .collect()
}

/// The outline for a draw in `0..sum(OUTLINE_WEIGHTS)`.
fn pick_outline(mut draw: f64) -> Outline {
    let shapes = [Outline::L, Outline::T, Outline::U, Outline::CutCorner];
    for (weight, shape) in OUTLINE_WEIGHTS.iter().zip(shapes) {
        if draw < *weight {
            return shape;
        }
        draw -= weight;
    }
    Outline::CutCorner
}

/// Cells of a plan's spaces.
#[derive(Debug, Clone, Copy)]
struct Areas {
    /// In all spaces.
    all: i64,
    /// In corridors.
    corridors: i64,
}

impl Areas {
    fn of(spaces: &[Space]) -> Areas {
        let area = |corridor_only: bool| {
            spaces
                .iter()
                .filter(|s| s.corridor || !corridor_only)
                .map(|s| s.rect.area())
                .sum()
        };
        Areas {
            all: area(false),
            corridors: area(true),
        }
    }
}

/// The shortest side (cells) a trimmed room or corridor keeps.
#[derive(Debug, Clone, Copy)]
struct MinPiece {
    room: i32,
    corridor: i32,
}

/// The spaces with every cell of `zones` taken out: a space that meets a zone keeps the
/// largest rectangle (or pair of rectangles on both sides of the zone) left of it, and
/// pieces with a side shorter than `min_piece` are dropped. Returns the new spaces and, for
/// each, the index of the space it comes from.
fn trim_spaces(
    spaces: &[Space],
    zones: &[Rect],
    min_piece: MinPiece,
) -> (Vec<Space>, Vec<Option<usize>>) {
    let mut pieces: Vec<(Space, usize)> = spaces.iter().copied().zip(0..).collect();
    for zone in zones {
        let mut next = Vec::with_capacity(pieces.len());
        for (space, origin) in pieces {
            for rect in subtract(space.rect, *zone) {
                let min = if space.corridor {
                    min_piece.corridor
                } else {
                    min_piece.room
                };
                if rect.short_side() >= min {
                    next.push((Space { rect, ..space }, origin));
                }
            }
        }
        pieces = next;
    }
    pieces
        .into_iter()
        .map(|(space, origin)| (space, Some(origin)))
        .unzip()
}

/// What is left of `rect` outside `zone`: `rect` itself if they do not meet, otherwise the
/// option with the most cells among the four largest rectangles beside the zone (left,
/// right, above, below) and the two pairs on opposite sides of it.
fn subtract(rect: Rect, zone: Rect) -> Vec<Rect> {
    if !rect.intersects(zone) {
        return vec![rect];
    }
    let side = |keep: bool, r: Rect| if keep && !r.is_empty() { Some(r) } else { None };
    let left = side(
        zone.x0 > rect.x0,
        Rect {
            x1: zone.x0,
            ..rect
        },
    );
    let right = side(
        zone.x1 < rect.x1,
        Rect {
            x0: zone.x1,
            ..rect
        },
    );
    let above = side(
        zone.y0 > rect.y0,
        Rect {
            y1: zone.y0,
            ..rect
        },
    );
    let below = side(
        zone.y1 < rect.y1,
        Rect {
            y0: zone.y1,
            ..rect
        },
    );
    let options: [Vec<Rect>; 6] = [
        left.into_iter().collect(),
        right.into_iter().collect(),
        above.into_iter().collect(),
        below.into_iter().collect(),
        left.into_iter().chain(right).collect(),
        above.into_iter().chain(below).collect(),
    ];
    let area = |o: &Vec<Rect>| o.iter().map(|r| r.area()).sum::<i64>();
    options
        .into_iter()
        .max_by_key(|o| area(o))
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: i32, y0: i32, x1: i32, y1: i32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn subtract_keeps_the_largest_remainder() {
        let space = rect(0, 0, 100, 20);
        // A corner cut: the part beside it along the long side is the largest.
        assert_eq!(
            subtract(space, rect(80, 10, 120, 40)),
            vec![rect(0, 0, 80, 20)]
        );
        // A notch through the middle: both ends stay.
        assert_eq!(
            subtract(space, rect(40, -5, 60, 40)),
            vec![rect(0, 0, 40, 20), rect(60, 0, 100, 20)]
        );
        // No overlap: unchanged; full cover: nothing.
        assert_eq!(subtract(space, rect(0, 30, 10, 40)), vec![space]);
        assert_eq!(subtract(space, rect(-1, -1, 101, 21)), Vec::<Rect>::new());
    }
}
