//! Houses: the floor is packed with rooms by recursive subdivision (each cut splits the
//! longer side at 35-65 %), rooms are named by size and shape (the largest is the living
//! room, the largest room next to it the kitchen, the smallest ones bathrooms, long narrow
//! ones halls, the rest bedrooms), and doors join neighbouring rooms, starting from the
//! living room. Large houses first get hallways (and, with the `corridors` knob, a hallway
//! along the house's long side). Sometimes a corner room is left out, which
//! gives an L-shaped footprint.

use super::corridors::{self, CorridorRules};
use super::knobs::Knob;
use super::plan::{Axis, DoorRules, Plan, Rect};

/// Hallways, only in houses too big to be one cluster of rooms.
const HALLWAYS: CorridorRules = CorridorRules {
    kind: "hall",
    width_m: (1.1, 1.4),
    spine: false,
    max_depth_m: 12.0,
    max_length_m: 16.0,
    min_block_m: 3.0,
    position_jitter: 0.2,
    link_apart: false,
};
/// Narrowest room side (metres).
const ROOM_MIN_M: f64 = 2.4;
/// A piece whose sides are both at most this is not split further (metres).
const ROOM_MAX_M: f64 = 4.6;
/// The living room may be this big on each side (metres).
const LIVING_MAX_M: f64 = 6.5;
/// Probability that a piece small enough for the living room stays whole.
const LIVING_STOP_PROB: f64 = 0.6;
/// Where a piece is cut, as a fraction of its longer side.
const SPLIT_RATIO: (f64, f64) = (0.35, 0.65);
/// A room at least this elongated (long / short side) is a hall.
const HALL_ASPECT: f64 = 2.2;
/// One bathroom per this many rooms (at least one).
const ROOMS_PER_BATHROOM: usize = 5;
/// Probability of leaving out a corner room (L-shaped house).
const CUT_CORNER_PROB: f64 = 0.4;
/// Only houses with at least this many rooms lose a corner.
const MIN_ROOMS_FOR_CORNER_CUT: usize = 6;
/// Doors: houses have many doors between neighbouring rooms.
pub(super) const DOORS: DoorRules = DoorRules {
    extra_door_prob: 0.2,
};

/// Lays out a house.
pub(super) fn lay_out(plan: &mut Plan) {
    let interior = plan.interior();
    let corridors_knob = plan.realism.corridors;
    let rules = CorridorRules {
        spine: plan.knobs.chance(Knob::Corridors, corridors_knob),
        ..HALLWAYS.stretched(corridors_knob)
    };
    let blocks = corridors::subdivide(plan, interior, &rules);
    let has_hallways = blocks.len() > 1;
    let mut pieces = Vec::new();
    let mut living_available = true;
    for block in blocks {
        subdivide(plan, block, &mut living_available, &mut pieces);
    }
    if !has_hallways && pieces.len() >= MIN_ROOMS_FOR_CORNER_CUT && plan.chance(CUT_CORNER_PROB) {
        cut_corner(plan, interior, &mut pieces);
    }
    let kinds = name_rooms(plan, &pieces);
    for (piece, kind) in pieces.iter().zip(kinds) {
        let idx = plan.add(*piece, kind, false);
        if kind == "living_room" {
            plan.hub = idx;
        }
    }
}

/// Recursive subdivision of `rect` into room-sized pieces.
fn subdivide(plan: &mut Plan, rect: Rect, living_available: &mut bool, out: &mut Vec<Rect>) {
    let min = plan.cells(ROOM_MIN_M);
    let max = plan.cells(ROOM_MAX_M);
    let living = plan.cells(LIVING_MAX_M);
    let wall = plan.wall;
    let (w, h) = (rect.len(Axis::X), rect.len(Axis::Y));
    let splittable = |len: i32| len >= 2 * min + wall;
    let fits_room = w <= max && h <= max;
    if fits_room || (!splittable(w) && !splittable(h)) {
        out.push(rect);
        return;
    }
    if *living_available && w <= living && h <= living && plan.chance(LIVING_STOP_PROB) {
        *living_available = false;
        out.push(rect);
        return;
    }
    let mut axis = rect.long_axis();
    if !splittable(rect.len(axis)) {
        axis = axis.other();
    }
    let len = rect.len(axis);
    let ratio = plan.uniform(SPLIT_RATIO);
    let at = rect.lo(axis) + ((f64::from(len) * ratio).round() as i32).clamp(min, len - min - wall);
    let (first, second) = rect.split(axis, at, wall);
    subdivide(plan, first, living_available, out);
    subdivide(plan, second, living_available, out);
}

/// Leaves out one room in a corner of the house (not the largest two), if there is one.
fn cut_corner(plan: &mut Plan, interior: Rect, pieces: &mut Vec<Rect>) {
    let touches = |r: &Rect, axis: Axis| {
        (r.lo(axis) == interior.lo(axis)) as u8 + (r.hi(axis) == interior.hi(axis)) as u8
    };
    let mut by_area: Vec<usize> = (0..pieces.len()).collect();
    by_area.sort_by_key(|&i| std::cmp::Reverse(pieces[i].area()));
    let corners: Vec<usize> = by_area
        .iter()
        .skip(2)
        .copied()
        .filter(|&i| touches(&pieces[i], Axis::X) == 1 && touches(&pieces[i], Axis::Y) == 1)
        .collect();
    if corners.is_empty() {
        return;
    }
    let pick = plan.pick(0, corners.len() as i32 - 1) as usize;
    pieces.remove(corners[pick]);
}

/// Names every piece by size and shape; see the module docs.
fn name_rooms(plan: &Plan, pieces: &[Rect]) -> Vec<&'static str> {
    let mut kinds = vec!["bedroom"; pieces.len()];
    let mut by_area: Vec<usize> = (0..pieces.len()).collect();
    by_area.sort_by_key(|&i| (std::cmp::Reverse(pieces[i].area()), i));
    let Some(&living) = by_area.first() else {
        return kinds;
    };
    kinds[living] = "living_room";
    let next_to_living = by_area
        .iter()
        .skip(1)
        .copied()
        .find(|&i| faces(pieces[living], pieces[i], plan.wall));
    if let Some(kitchen) = next_to_living.or_else(|| by_area.get(1).copied()) {
        kinds[kitchen] = "kitchen";
    }
    for (idx, piece) in pieces.iter().enumerate() {
        let long = f64::from(piece.len(piece.long_axis()));
        let short = f64::from(piece.len(piece.long_axis().other()));
        if kinds[idx] == "bedroom" && long >= HALL_ASPECT * short {
            kinds[idx] = "hall";
        }
    }
    let n_bathrooms = (pieces.len() / ROOMS_PER_BATHROOM).max(1);
    let smallest_bedrooms = by_area.iter().rev().filter(|&&i| kinds[i] == "bedroom");
    let chosen: Vec<usize> = smallest_bedrooms.take(n_bathrooms).copied().collect();
    for idx in chosen {
        kinds[idx] = "bathroom";
    }
    kinds
}

/// True if two pieces face each other across a wall of at most `wall` cells.
fn faces(a: Rect, b: Rect, wall: i32) -> bool {
    let overlaps = |axis: Axis| a.lo(axis) < b.hi(axis) && b.lo(axis) < a.hi(axis);
    let gap = |axis: Axis| {
        let g = (b.lo(axis) - a.hi(axis)).max(a.lo(axis) - b.hi(axis));
        (1..=wall).contains(&g)
    };
    (gap(Axis::X) && overlaps(Axis::Y)) || (gap(Axis::Y) && overlaps(Axis::X))
}
