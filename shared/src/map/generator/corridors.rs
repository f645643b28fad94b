//! Corridor networks: cut a region by corridors until the blocks between them are small
//! enough to be filled with rooms.
//!
//! A region is cut by a corridor running parallel to its long side while it is too deep,
//! and by a cross corridor while it is too long. Every corridor spans its whole region, so
//! it ends at the outer wall or at the wall of the corridor that bounded the region; the
//! plan's builder opens such walls, which joins the corridors into a network. (A corridor
//! parallel to the one bounding its region meets it only through a later cross corridor;
//! with the default rules long blocks get one. The `corridors` knob's stretched rules make
//! fewer cross corridors, so they also link any corridors left apart, see [`link`].)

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
    /// After cutting, join corridors left apart by cross corridors through blocks that
    /// lie between them.
    pub(super) link_apart: bool,
}

impl CorridorRules {
    /// The rules with cross corridors further apart as the `corridors` knob grows
    /// (`intensity` 0 leaves them as they are).
    pub(super) fn stretched(self, intensity: f64) -> CorridorRules {
        CorridorRules {
            max_length_m: self.max_length_m * (1.0 + super::shape::CORRIDOR_STRETCH * intensity),
            link_apart: self.link_apart || intensity > 0.0,
            ..self
        }
    }
}

/// Cuts `region` by corridors (added to the plan) and returns the blocks left between them.
pub(super) fn subdivide(plan: &mut Plan, region: Rect, rules: &CorridorRules) -> Vec<Rect> {
    let first_space = plan.spaces().len();
    let mut blocks = Vec::new();
    cut(plan, region, rules, rules.spine, &mut blocks);
    if rules.link_apart {
        link(plan, rules, first_space, &mut blocks);
    }
    blocks
}

/// Joins the corridors added since space `first_space` into one network where blocks
/// allow: while some block lies between corridors of two different networks (facing them
/// across its long sides), it is cut by a cross corridor, which opens into both.
fn link(plan: &mut Plan, rules: &CorridorRules, first_space: usize, blocks: &mut Vec<Rect>) {
    let wall = plan.wall;
    let mut tried: Vec<Rect> = Vec::new();
    loop {
        let corridors: Vec<Rect> = plan.spaces()[first_space..]
            .iter()
            .filter(|s| s.corridor)
            .map(|s| s.rect)
            .collect();
        let network = networks(&corridors, wall);
        // The network a block faces on one long side, if any.
        let faced = |block: Rect, high: bool| {
            let across = block.long_axis().other();
            corridors.iter().zip(&network).find_map(|(c, &net)| {
                let (near, far) = if high { (block, *c) } else { (*c, block) };
                let gap = far.lo(across) - near.hi(across);
                let along = across.other();
                let overlap = c.lo(along) < block.hi(along) && block.lo(along) < c.hi(along);
                ((1..=wall).contains(&gap) && overlap).then_some(net)
            })
        };
        let between = blocks.iter().position(|&b| {
            let (lo, hi) = (faced(b, false), faced(b, true));
            !tried.contains(&b) && matches!((lo, hi), (Some(a), Some(b)) if a != b)
        });
        let Some(idx) = between else {
            return;
        };
        let block = blocks[idx];
        tried.push(block);
        let long = block.long_axis();
        if let Some((lo, hi)) = corridor_position(plan, block, long, rules) {
            plan.add(block.with_span(long, lo, hi), rules.kind, true);
            blocks.remove(idx);
            blocks.push(block.with_span(long, block.lo(long), lo - wall));
            blocks.push(block.with_span(long, hi + wall, block.hi(long)));
        }
    }
}

/// For each corridor, the label of its network: corridors facing each other across at most
/// `wall` cells (which the builder opens into each other) share a label.
fn networks(corridors: &[Rect], wall: i32) -> Vec<usize> {
    let faces = |a: Rect, b: Rect| {
        [Axis::X, Axis::Y].into_iter().any(|axis| {
            let along = axis.other();
            let gap = (b.lo(axis) - a.hi(axis)).max(a.lo(axis) - b.hi(axis));
            let overlap = a.lo(along) < b.hi(along) && b.lo(along) < a.hi(along);
            (1..=wall).contains(&gap) && overlap
        })
    };
    let mut label: Vec<usize> = (0..corridors.len()).collect();
    let mut changed = true;
    while changed {
        changed = false;
        for i in 0..corridors.len() {
            for j in 0..corridors.len() {
                if label[j] < label[i] && faces(corridors[i], corridors[j]) {
                    label[i] = label[j];
                    changed = true;
                }
            }
        }
    }
    label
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
