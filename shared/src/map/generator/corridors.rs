//! Corridor networks: cut a region by corridors until the blocks between them are small
//! enough to be filled with rooms.
//!
//! A region is cut by a corridor running parallel to its long side while it is too deep,
//! and by a cross corridor while it is too long. Every corridor spans its whole region, so
//! it ends at the outer wall or at the wall of the corridor that bounded the region; the
//! plan's builder opens such walls, which joins all corridors into one network.

use super::plan::{Axis, Plan, Rect};

/// How a family lays out corridors.
#[derive(Debug, Clone, Copy)]
pub(super) struct CorridorRules {
    /// Room kind recorded for the corridors.
    pub(super) kind: &'static str,
    /// Corridor width range (metres).
    pub(super) width_m: (f64, f64),
    /// Always cut the first region with a spine along its long side.
    pub(super) spine: bool,
    /// Regions deeper than this (short side, metres) get a corridor along their long side.
    pub(super) max_depth_m: f64,
    /// Regions longer than this (long side, metres) get a cross corridor.
    pub(super) max_length_m: f64,
    /// Each side of a corridor keeps at least this much room depth (metres).
    pub(super) min_block_m: f64,
    /// How far a corridor may move from the middle of its region, as a fraction of it.
    pub(super) position_jitter: f64,
}

impl CorridorRules {
    /// The rules with cross corridors further apart as the `corridors` knob grows
    /// (`intensity` 0 leaves them as they are).
    pub(super) fn stretched(self, intensity: f64) -> CorridorRules {
        CorridorRules {
            max_length_m: self.max_length_m * (1.0 + super::shape::CORRIDOR_STRETCH * intensity),
            ..self
        }
    }
}

/// Cuts `region` by corridors (added to the plan) and returns the blocks left between them.
pub(super) fn subdivide(plan: &mut Plan, region: Rect, rules: &CorridorRules) -> Vec<Rect> {
    let mut blocks = Vec::new();
    cut(plan, region, rules, rules.spine, &mut blocks);
    blocks
}

fn cut(plan: &mut Plan, region: Rect, rules: &CorridorRules, force: bool, out: &mut Vec<Rect>) {
    let long = region.long_axis();
    let short = long.other();
    // The axis a cut runs across: cutting across `short` gives a corridor along `long`.
    let across = if force || region.len(short) > plan.cells(rules.max_depth_m) {
        short
    } else if region.len(long) > plan.cells(rules.max_length_m) {
        long
    } else {
        out.push(region);
        return;
    };
    let Some(at) = corridor_position(plan, region, across, rules) else {
        out.push(region);
        return;
    };
    let (corridor_lo, corridor_hi) = at;
    let wall = plan.wall;
    let corridor = region.with_span(across, corridor_lo, corridor_hi);
    plan.add(corridor, rules.kind, true);
    let before = region.with_span(across, region.lo(across), corridor_lo - wall);
    let after = region.with_span(across, corridor_hi + wall, region.hi(across));
    cut(plan, before, rules, false, out);
    cut(plan, after, rules, false, out);
}

/// The span of a corridor cutting `region` across `axis`, or `None` if the blocks on both
/// sides would be shallower than the rules allow.
fn corridor_position(
    plan: &mut Plan,
    region: Rect,
    axis: Axis,
    rules: &CorridorRules,
) -> Option<(i32, i32)> {
    let width = plan.random_cells(rules.width_m);
    let min_block = plan.cells(rules.min_block_m);
    let wall = plan.wall;
    let lowest = region.lo(axis) + min_block + wall;
    let highest = region.hi(axis) - min_block - wall - width;
    if highest < lowest {
        return None;
    }
    let middle = region.lo(axis) + (region.len(axis) - width) / 2;
    let jitter = (f64::from(region.len(axis)) * rules.position_jitter) as i32;
    let at = plan
        .pick(middle - jitter, middle + jitter)
        .clamp(lowest, highest);
    Some((at, at + width))
}
