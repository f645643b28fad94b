//! Office floors: a corridor spine along the building's long side, branch corridors where
//! the floor is deep or long, and offices of several widths lined up along the corridors,
//! one row deep where the block between corridors is shallow and two rows (back to back)
//! where it is deep. Some pairs of offices merge into meeting rooms, and some blocks stay
//! one open-plan area.

use super::corridors::{self, CorridorRules};
use super::plan::{Axis, DoorRules, Plan, Rect};

/// The corridor network: a spine always, more corridors in deep or long floors.
const CORRIDORS: CorridorRules = CorridorRules {
    kind: "corridor",
    width_m: (1.5, 2.0),
    spine: true,
    max_depth_m: 11.0,
    max_length_m: 20.0,
    min_block_m: MIN_ROOM_DEPTH_M,
    position_jitter: 0.1,
    link_apart: false,
};
/// Shallowest office (metres, measured away from the corridor).
const MIN_ROOM_DEPTH_M: f64 = 2.5;
/// Blocks deeper than this hold two rows of offices (metres).
const MAX_ROOM_DEPTH_M: f64 = 6.0;
/// Width range of one office along the corridor (metres).
const ROOM_WIDTH_M: (f64, f64) = (2.6, 4.6);
/// Variation of office widths within a row (fraction of the mean).
const ROOM_WIDTH_JITTER: f64 = 0.25;
/// Variation of where a deep block is split into two rows (fraction of its depth).
const ROW_SPLIT_JITTER: f64 = 0.15;
/// Probability that a block is one open-plan area.
const OPEN_PLAN_PROB: f64 = 0.2;
/// Only floors with at least this many blocks get open-plan areas, so that small floors
/// are always offices.
const MIN_BLOCKS_FOR_OPEN_PLAN: usize = 3;
/// Largest block that may become open plan (square metres).
const OPEN_PLAN_MAX_AREA_M2: f64 = 60.0;
/// Probability that an office and its neighbour in the row merge into a meeting room.
const MEETING_ROOM_PROB: f64 = 0.15;
/// Doors: a few offices also open into their neighbours.
pub(super) const DOORS: DoorRules = DoorRules {
    extra_door_prob: 0.15,
};

/// Lays out an office floor.
pub(super) fn lay_out(plan: &mut Plan) {
    let rules = CORRIDORS.stretched(plan.realism.corridors);
    let blocks = corridors::subdivide(plan, plan.interior(), &rules);
    let open_plan_allowed = blocks.len() >= MIN_BLOCKS_FOR_OPEN_PLAN;
    for block in blocks {
        furnish(plan, block, open_plan_allowed);
    }
}

/// Fills one block between corridors with offices, or leaves it open plan.
fn furnish(plan: &mut Plan, block: Rect, open_plan_allowed: bool) {
    plan.blocks.push(block);
    let area_m2 = block.area() as f64 * plan.resolution * plan.resolution;
    if open_plan_allowed && area_m2 <= OPEN_PLAN_MAX_AREA_M2 && plan.chance(OPEN_PLAN_PROB) {
        plan.add(block, "open_plan", false);
        return;
    }
    let along = block.long_axis();
    for row in rows(plan, block, along.other()) {
        fill_row(plan, row, along);
    }
}

/// One row if the block is shallow, two back-to-back rows if it is deep.
fn rows(plan: &mut Plan, block: Rect, depth_axis: Axis) -> Vec<Rect> {
    let depth = block.len(depth_axis);
    let min_depth = plan.cells(MIN_ROOM_DEPTH_M);
    let wall = plan.wall;
    if depth <= plan.cells(MAX_ROOM_DEPTH_M) || depth < 2 * min_depth + wall {
        return vec![block];
    }
    let middle = block.lo(depth_axis) + (depth - wall) / 2;
    let jitter = (f64::from(depth) * ROW_SPLIT_JITTER) as i32;
    let lowest = block.lo(depth_axis) + min_depth;
    let highest = block.hi(depth_axis) - min_depth - wall;
    let at = plan
        .pick(middle - jitter, middle + jitter)
        .clamp(lowest, highest);
    vec![
        block.with_span(depth_axis, block.lo(depth_axis), at),
        block.with_span(depth_axis, at + wall, block.hi(depth_axis)),
    ]
}

/// Splits a row into offices along `along`, merging some neighbours into meeting rooms.
fn fill_row(plan: &mut Plan, row: Rect, along: Axis) {
    let widths = (plan.cells(ROOM_WIDTH_M.0), plan.cells(ROOM_WIDTH_M.1));
    let pieces = plan.split_span(row.lo(along), row.hi(along), widths, ROOM_WIDTH_JITTER);
    let mut idx = 0;
    while idx < pieces.len() {
        let (lo, hi) = pieces[idx];
        if idx + 1 < pieces.len() && plan.chance(MEETING_ROOM_PROB) {
            let merged_hi = pieces[idx + 1].1;
            plan.add(row.with_span(along, lo, merged_hi), "meeting_room", false);
            idx += 2;
        } else {
            plan.add(row.with_span(along, lo, hi), "office", false);
            idx += 1;
        }
    }
}
