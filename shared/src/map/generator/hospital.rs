//! Hospital wings: long double-loaded corridors along the building's long side with rows of
//! identical patient rooms on both sides, a few larger halls (two or three rooms' width) in
//! each row, and a lobby at one end. Buildings deeper than one wing get several parallel
//! wings joined by a cross corridor (at one end or in the middle).

use super::plan::{Axis, DoorRules, Plan, Rect};

/// Corridor width range (metres); hospital corridors take beds.
const CORRIDOR_WIDTH_M: (f64, f64) = (2.0, 2.4);
/// Target depth of one wing: two rows of rooms and the corridor (metres).
const WING_DEPTH_M: f64 = 10.0;
/// Shallowest room (metres, away from the corridor).
const MIN_ROOM_DEPTH_M: f64 = 2.5;
/// Width range of a patient room along the corridor (metres); one width per wing.
const PATIENT_ROOM_WIDTH_M: (f64, f64) = (3.0, 3.6);
/// One hall per this many rooms of a row.
const ROOMS_PER_HALL: usize = 5;
/// A hall spans this many room widths.
const HALL_SPAN_ROOMS: (i32, i32) = (2, 3);
/// Rows with at least this many rooms get a hall even if shorter than `ROOMS_PER_HALL`.
const MIN_ROOMS_FOR_HALL: usize = 4;
/// Lobby length along the wing (metres).
const LOBBY_LENGTH_M: (f64, f64) = (4.0, 6.0);
/// Probability that the lobby is at the low-coordinate end of the wing.
const LOBBY_AT_START_PROB: f64 = 0.5;
/// Wings shorter than this get no lobby (metres).
const MIN_LENGTH_FOR_LOBBY_M: f64 = 12.0;
/// Probability that the cross corridor of a multi-wing building lies at one end rather
/// than in the middle.
const CROSS_CORRIDOR_AT_END_PROB: f64 = 0.5;
/// Doors: patient rooms open onto the corridor; almost never into each other.
pub(super) const DOORS: DoorRules = DoorRules {
    extra_door_prob: 0.05,
};

/// Lays out a hospital.
pub(super) fn lay_out(plan: &mut Plan) {
    let interior = plan.interior();
    let long = interior.long_axis();
    let depth_m = f64::from(interior.len(long.other())) * plan.resolution;
    let n_wings = (depth_m / WING_DEPTH_M).round().max(1.0) as i32;
    if n_wings == 1 {
        single_wing(plan, interior, long);
    } else {
        several_wings(plan, interior, long, n_wings);
    }
}

/// One wing with a lobby at one end.
fn single_wing(plan: &mut Plan, region: Rect, long: Axis) {
    if region.len(long) < plan.cells(MIN_LENGTH_FOR_LOBBY_M) {
        wing(plan, region, long);
        return;
    }
    let lobby_len = plan.random_cells(LOBBY_LENGTH_M);
    let wall = plan.wall;
    let (lobby, rest) = if plan.chance(LOBBY_AT_START_PROB) {
        region.split(long, region.lo(long) + lobby_len, wall)
    } else {
        let (rest, lobby) = region.split(long, region.hi(long) - lobby_len - wall, wall);
        (lobby, rest)
    };
    plan.add(lobby, "lobby", true);
    wing(plan, rest, long);
}

/// `n_wings` parallel wings joined by a cross corridor.
fn several_wings(plan: &mut Plan, region: Rect, long: Axis, n_wings: i32) {
    let width = plan.random_cells(CORRIDOR_WIDTH_M);
    let wall = plan.wall;
    let at_end = plan.chance(CROSS_CORRIDOR_AT_END_PROB);
    let at = if at_end {
        region.lo(long)
    } else {
        region.lo(long) + (region.len(long) - width) / 2
    };
    plan.add(region.with_span(long, at, at + width), "corridor", true);
    let before = region.with_span(long, region.lo(long), at - wall);
    let after = region.with_span(long, at + width + wall, region.hi(long));
    for part in [before, after] {
        if part.is_empty() {
            continue;
        }
        for strip in strips(part, long.other(), n_wings, wall) {
            wing(plan, strip, long);
        }
    }
}

/// `n` equal strips of `region` across `axis`, separated by `wall`.
fn strips(region: Rect, axis: Axis, n: i32, wall: i32) -> Vec<Rect> {
    let usable = region.len(axis) - (n - 1) * wall;
    (0..n)
        .map(|k| {
            let lo = region.lo(axis) + k * usable / n + k * wall;
            let hi = if k + 1 == n {
                region.hi(axis)
            } else {
                region.lo(axis) + (k + 1) * usable / n + k * wall
            };
            region.with_span(axis, lo, hi)
        })
        .collect()
}

/// A corridor along `long` with rows of rooms on both sides (one side if the strip is too
/// shallow for two, none if it is too shallow for one).
fn wing(plan: &mut Plan, strip: Rect, long: Axis) {
    let short = long.other();
    let depth = strip.len(short);
    let corridor_width = plan.random_cells(CORRIDOR_WIDTH_M);
    let min_depth = plan.cells(MIN_ROOM_DEPTH_M);
    let wall = plan.wall;
    let lo = strip.lo(short);
    let (corridor, rows) = if depth >= corridor_width + 2 * (wall + min_depth) {
        let at = lo + (depth - corridor_width) / 2;
        let corridor = strip.with_span(short, at, at + corridor_width);
        let rows = vec![
            strip.with_span(short, lo, at - wall),
            strip.with_span(short, at + corridor_width + wall, strip.hi(short)),
        ];
        (corridor, rows)
    } else if depth >= corridor_width + wall + min_depth {
        let corridor = strip.with_span(short, lo, lo + corridor_width);
        let rows = vec![strip.with_span(short, lo + corridor_width + wall, strip.hi(short))];
        (corridor, rows)
    } else {
        (strip, Vec::new())
    };
    plan.add(corridor, "corridor", true);
    let room_width = plan.random_cells(PATIENT_ROOM_WIDTH_M);
    for row in rows {
        fill_row(plan, row, long, room_width);
    }
}

/// Identical patient rooms along `along`, with a few halls of two or three rooms' width.
fn fill_row(plan: &mut Plan, row: Rect, along: Axis, room_width: i32) {
    plan.blocks.push(row);
    let pieces = plan.split_span(row.lo(along), row.hi(along), (room_width, room_width), 0.0);
    let n = pieces.len();
    let n_halls = if n >= MIN_ROOMS_FOR_HALL {
        (n / ROOMS_PER_HALL).max(1)
    } else {
        0
    };
    // Each hall starts somewhere inside its own share of the row, so halls never overlap.
    let mut hall_spans: Vec<(usize, usize)> = Vec::new();
    for k in 0..n_halls {
        let share_lo = k * n / n_halls;
        let share_hi = (k + 1) * n / n_halls;
        let share = (share_hi - share_lo) as i32;
        let span = plan.pick(HALL_SPAN_ROOMS.0, HALL_SPAN_ROOMS.1).min(share);
        let start = plan.pick(share_lo as i32, share_hi as i32 - span) as usize;
        hall_spans.push((start, start + span as usize));
    }
    let mut idx = 0;
    while idx < n {
        match hall_spans.iter().find(|(start, _)| *start == idx) {
            Some(&(start, end)) if end > start + 1 => {
                let rect = row.with_span(along, pieces[start].0, pieces[end - 1].1);
                plan.add(rect, "hall", false);
                idx = end;
            }
            _ => {
                let (lo, hi) = pieces[idx];
                plan.add(row.with_span(along, lo, hi), "patient_room", false);
                idx += 1;
            }
        }
    }
}
