//! The realism knobs that add obstacles to a built and sealed plan: pillar grids in halls
//! (`pillars`), furniture and clutter in rooms (`clutter`), and ragged wall faces with
//! speckles near walls (`ragged`), in that order.
//!
//! Obstacles only ever turn free cells into occupied ones, so they never open a hole in a
//! wall. Every obstacle keeps a clearance from the door cells (free cells outside every
//! space: doors and the openings between corridors), so no door is narrowed or closed, and
//! every obstacle is checked before it is placed: the free cells around it must stay
//! connected to each other inside a small window around it. That local check is enough for
//! the whole map to stay one connected component (a path through the obstacle can go round
//! it instead), and it is cheap; an obstacle that fails it is not placed.

use super::knobs::{Knob, KnobRngs, Realism};
use super::plan::{Axis, Rect, Space};
use crate::grid::{Cell, Grid, Truth, TruthGrid};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Pillar spacing range (metres).
const PILLAR_SPACING_M: (f64, f64) = (2.0, 5.0);
/// Pillar side range (metres).
const PILLAR_SIDE_M: (f64, f64) = (0.3, 0.6);
/// Rooms need at least this area to become pillared halls (square metres).
const PILLAR_HALL_MIN_AREA_M2: f64 = 40.0;
/// Rooms need both sides at least this long to become pillared halls (metres).
const PILLAR_HALL_MIN_SIDE_M: f64 = 5.0;
/// Pillars keep this far from door cells (metres).
const PILLAR_DOOR_KEEP_OUT_M: f64 = 0.6;

/// One clutter piece per this many square metres of room at `clutter=1`.
const CLUTTER_M2_PER_PIECE: f64 = 5.0;
/// One box per this many metres of corridor at `clutter=1`.
const CORRIDOR_M_PER_BOX: f64 = 12.0;
/// Clutter never covers more than this share of a room.
const MAX_CLUTTER_SHARE: f64 = 0.3;
/// Tries per clutter piece before giving up on it.
const CLUTTER_TRIES_PER_PIECE: usize = 4;
/// Clutter keeps this far from door cells (metres).
const CLUTTER_DOOR_KEEP_OUT_M: f64 = 0.8;
/// Clutter pieces keep this far from each other and from pillars (metres, at least 2
/// cells), and free-standing pieces keep it from the walls.
const CLUTTER_CLEARANCE_M: f64 = 0.5;
/// Size scale of clutter at `clutter=0` (grows linearly to 1 at `clutter=1`).
const CLUTTER_MIN_SCALE: f64 = 0.4;
/// Shelf or cabinet against a wall: depth and length ranges (metres).
const SHELF_DEPTH_M: (f64, f64) = (0.3, 0.5);
/// See [`SHELF_DEPTH_M`].
const SHELF_LENGTH_M: (f64, f64) = (0.6, 1.5);
/// Table or desk: side ranges (metres).
const TABLE_LENGTH_M: (f64, f64) = (0.6, 1.5);
/// See [`TABLE_LENGTH_M`].
const TABLE_WIDTH_M: (f64, f64) = (0.5, 1.0);
/// Small box: side range (metres).
const BOX_SIDE_M: (f64, f64) = (0.3, 0.6);
/// Probabilities of a shelf and of a table (the rest are boxes).
const SHELF_PROB: f64 = 0.4;
/// See [`SHELF_PROB`].
const TABLE_PROB: f64 = 0.35;
/// Probability that a table stands free rather than against a wall.
const TABLE_FREE_STANDING_PROB: f64 = 0.7;
/// Probability that a box against a wall is pushed into a corner of it.
const BOX_IN_CORNER_PROB: f64 = 0.5;
/// Boxes in corridors are at most this share of the corridor's width deep.
const CORRIDOR_BOX_MAX_SHARE: f64 = 0.25;

/// Probability per cell of wall face that a bump starts there at `ragged=1`.
const BUMP_PROB_PER_CELL: f64 = 0.12;
/// Probability that a bump is a long, one-cell-deep unevenness of the wall line.
const LONG_BUMP_PROB: f64 = 0.3;
/// Length range of short bumps (cells); their depth is 1 or 2 cells.
const SHORT_BUMP_CELLS: (i32, i32) = (1, 3);
/// Longest uneven stretch of a wall line (metres; at least 5 cells).
const LONG_BUMP_MAX_M: f64 = 1.5;
/// Speckles per cell of wall face at `ragged=1`.
const SPECKLES_PER_CELL: f64 = 0.015;
/// Distance range of speckles from the wall face (cells).
const SPECKLE_DISTANCE_CELLS: (i32, i32) = (2, 4);
/// Ragged bumps and speckles keep this many cells from door cells.
const RAGGED_DOOR_KEEP_OUT_CELLS: i32 = 2;

/// Window margin of the local connectivity check (cells).
const LOCAL_CHECK_MARGIN: i32 = 4;

/// Adds the obstacles of every non-zero obstacle knob to `truth`, whose free cells must be
/// exactly the `spaces` plus the door cells between them, all connected.
pub(super) fn add(
    truth: &mut TruthGrid,
    spaces: &[Space],
    realism: &Realism,
    knobs: &mut KnobRngs,
    resolution: f64,
) {
    if realism.pillars == 0.0 && realism.clutter == 0.0 && realism.ragged == 0.0 {
        return;
    }
    let mut canvas = Canvas::new(truth, spaces, resolution);
    if realism.pillars > 0.0 {
        let rng = knobs.get(Knob::Pillars);
        for space in spaces {
            pillars(&mut canvas, space, realism.pillars, rng);
        }
    }
    if realism.clutter > 0.0 {
        let rng = knobs.get(Knob::Clutter);
        for space in spaces {
            clutter(&mut canvas, space, realism.clutter, rng);
        }
    }
    if realism.ragged > 0.0 {
        let rng = knobs.get(Knob::Ragged);
        for space in spaces {
            ragged(&mut canvas, space, realism.ragged, rng);
        }
    }
}

/// How an obstacle may be placed.
#[derive(Debug, Clone, Copy)]
struct Placement {
    /// Cells kept free between the obstacle and any door cell (Chebyshev distance).
    door_keep_out: i32,
    /// Cells kept between the obstacle and obstacles placed earlier.
    clearance: i32,
    /// The obstacle may not touch any occupied cell, not even diagonally.
    isolated: bool,
}

/// The grid being furnished, with what the checks need.
struct Canvas<'a> {
    truth: &'a mut TruthGrid,
    /// Summed-area table of the door cells, `(width + 1) * (height + 1)`.
    doors: Vec<u32>,
    /// Cells occupied by obstacles placed so far.
    placed: Grid<bool>,
    /// Scratch space of the local connectivity check.
    window: Vec<u8>,
    stack: Vec<(i32, i32)>,
    resolution: f64,
}

impl<'a> Canvas<'a> {
    fn new(truth: &'a mut TruthGrid, spaces: &[Space], resolution: f64) -> Canvas<'a> {
        let (w, h) = (truth.width() as usize, truth.height() as usize);
        let mut in_space = Grid::new(truth.width(), truth.height(), false);
        for space in spaces {
            for y in space.rect.y0..space.rect.y1 {
                for x in space.rect.x0..space.rect.x1 {
                    in_space.set(Cell::new(x, y), true);
                }
            }
        }
        let mut doors = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0u32;
            for x in 0..w {
                let c = Cell::new(x as i32, y as i32);
                row += u32::from(truth[c] == Truth::Free && !in_space[c]);
                doors[(y + 1) * (w + 1) + x + 1] = doors[y * (w + 1) + x + 1] + row;
            }
        }
        Canvas {
            placed: Grid::new(truth.width(), truth.height(), false),
            truth,
            doors,
            window: Vec::new(),
            stack: Vec::new(),
            resolution,
        }
    }

    /// `metres` in whole cells (rounded, at least 1).
    fn cells(&self, metres: f64) -> i32 {
        (metres / self.resolution).round().max(1.0) as i32
    }

    /// A length drawn from `range` metres, scaled into its range by `scale` (0: always the
    /// minimum, 1: uniform over the whole range), in cells.
    fn draw_cells(&self, rng: &mut ChaCha8Rng, range: (f64, f64), scale: f64) -> i32 {
        let u: f64 = rng.random();
        self.cells(range.0 + (range.1 - range.0) * u * scale)
    }

    fn bounds(&self) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: self.truth.width() as i32,
            y1: self.truth.height() as i32,
        }
    }

    /// Door cells inside `rect` (clipped to the grid).
    fn door_cells(&self, rect: Rect) -> u32 {
        let r = rect.intersection(self.bounds());
        if r.is_empty() {
            return 0;
        }
        let stride = self.truth.width() as usize + 1;
        let at = |x: i32, y: i32| self.doors[y as usize * stride + x as usize];
        at(r.x1, r.y1) + at(r.x0, r.y0) - at(r.x0, r.y1) - at(r.x1, r.y0)
    }

    fn is_free(&self, x: i32, y: i32) -> bool {
        self.truth.get(Cell::new(x, y)) == Some(Truth::Free)
    }

    /// True if every cell of `rect` (clipped to the grid) satisfies `test`.
    fn all(&self, rect: Rect, test: impl Fn(Cell) -> bool) -> bool {
        let r = rect.intersection(self.bounds());
        (r.y0..r.y1).all(|y| (r.x0..r.x1).all(|x| test(Cell::new(x, y))))
    }

    /// Places `rect` as an obstacle if the rules and the connectivity check allow it.
    fn try_place(&mut self, rect: Rect, rules: Placement) -> bool {
        if rect.is_empty() || !self.bounds().contains_rect(rect) {
            return false;
        }
        if !self.all(rect, |c| self.truth[c] == Truth::Free) {
            return false;
        }
        if self.door_cells(rect.expand(rules.door_keep_out)) > 0 {
            return false;
        }
        if rules.clearance > 0 && !self.all(rect.expand(rules.clearance), |c| !self.placed[c]) {
            return false;
        }
        if rules.isolated && !self.all(rect.expand(1), |c| self.truth[c] == Truth::Free) {
            return false;
        }
        if !self.stays_connected(rect) {
            return false;
        }
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                let c = Cell::new(x, y);
                self.truth.set(c, Truth::Occupied);
                self.placed.set(c, true);
            }
        }
        true
    }

    /// True if the free cells 4-adjacent to `rect` are connected to each other through
    /// free cells outside `rect` within a window of [`LOCAL_CHECK_MARGIN`] cells around it.
    fn stays_connected(&mut self, rect: Rect) -> bool {
        const BLOCKED: u8 = 0;
        const OPEN: u8 = 1;
        const SEEN: u8 = 2;
        let win = rect.expand(LOCAL_CHECK_MARGIN).intersection(self.bounds());
        let (ww, wh) = (win.len(Axis::X), win.len(Axis::Y));
        let idx = |x: i32, y: i32| ((y - win.y0) * ww + (x - win.x0)) as usize;
        self.window.clear();
        self.window.resize((ww * wh) as usize, BLOCKED);
        for y in win.y0..win.y1 {
            for x in win.x0..win.x1 {
                let inside = x >= rect.x0 && x < rect.x1 && y >= rect.y0 && y < rect.y1;
                if !inside && self.is_free(x, y) {
                    self.window[idx(x, y)] = OPEN;
                }
            }
        }
        let ring: Vec<(i32, i32)> = ring_cells(rect)
            .filter(|&(x, y)| x >= win.x0 && x < win.x1 && y >= win.y0 && y < win.y1)
            .filter(|&(x, y)| self.window[idx(x, y)] == OPEN)
            .collect();
        let Some(&start) = ring.first() else {
            return false;
        };
        self.stack.clear();
        self.stack.push(start);
        self.window[idx(start.0, start.1)] = SEEN;
        while let Some((x, y)) = self.stack.pop() {
            for (nx, ny) in [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)] {
                let inside = nx >= win.x0 && nx < win.x1 && ny >= win.y0 && ny < win.y1;
                if inside && self.window[idx(nx, ny)] == OPEN {
                    self.window[idx(nx, ny)] = SEEN;
                    self.stack.push((nx, ny));
                }
            }
        }
        ring.iter().all(|&(x, y)| self.window[idx(x, y)] == SEEN)
    }
}

/// The cells 4-adjacent to `rect` outside it.
fn ring_cells(rect: Rect) -> impl Iterator<Item = (i32, i32)> {
    let top = (rect.x0..rect.x1).map(move |x| (x, rect.y0 - 1));
    let bottom = (rect.x0..rect.x1).map(move |x| (x, rect.y1));
    let left = (rect.y0..rect.y1).map(move |y| (rect.x0 - 1, y));
    let right = (rect.y0..rect.y1).map(move |y| (rect.x1, y));
    top.chain(bottom).chain(left).chain(right)
}

/// One side of a space: cells along `along` from `lo` to `hi`, the face row or column at
/// `face`, and `inward` the direction (+1 or -1) away from the wall.
#[derive(Debug, Clone, Copy)]
struct Side {
    along: Axis,
    lo: i32,
    hi: i32,
    face: i32,
    inward: i32,
}

impl Side {
    /// The four sides of `rect`.
    fn all(rect: Rect) -> [Side; 4] {
        let side = |along: Axis, face: i32, inward: i32| Side {
            along,
            lo: rect.lo(along),
            hi: rect.hi(along),
            face,
            inward,
        };
        [
            side(Axis::X, rect.y0, 1),
            side(Axis::X, rect.y1 - 1, -1),
            side(Axis::Y, rect.x0, 1),
            side(Axis::Y, rect.x1 - 1, -1),
        ]
    }

    /// The rectangle `from..from + len` along the side, `offset..offset + depth` cells away
    /// from the face.
    fn rect(self, from: i32, len: i32, offset: i32, depth: i32) -> Rect {
        let (a, b) = if self.inward > 0 {
            (self.face + offset, self.face + offset + depth)
        } else {
            (self.face + 1 - offset - depth, self.face + 1 - offset)
        };
        let band = Rect {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        }
        .with_span(self.along.other(), a, b);
        band.with_span(self.along, from, from + len)
    }
}

/// With probability `intensity` (always for the big hall), a regular grid of pillars in a
/// large room.
fn pillars(canvas: &mut Canvas, space: &Space, intensity: f64, rng: &mut ChaCha8Rng) {
    if space.corridor {
        return;
    }
    let res = canvas.resolution;
    let rect = space.rect;
    let large = rect.area() as f64 * res * res >= PILLAR_HALL_MIN_AREA_M2
        && rect.short_side() >= canvas.cells(PILLAR_HALL_MIN_SIDE_M);
    let becomes_hall = space.pillared || (large && rng.random_bool(intensity.min(1.0)));
    if !becomes_hall {
        return;
    }
    // At least two pillars along the hall's long side: a single pillar is no grid.
    let long_m = f64::from(rect.len(rect.long_axis())) * res;
    let spacing_m = rng
        .random_range(PILLAR_SPACING_M.0..=PILLAR_SPACING_M.1)
        .min(long_m / 2.0);
    let side = canvas.cells(rng.random_range(PILLAR_SIDE_M.0..=PILLAR_SIDE_M.1));
    let centres = |axis: Axis| -> Vec<i32> {
        let len = rect.len(axis);
        let n = ((f64::from(len) * res / spacing_m).floor() as i32).max(1);
        (0..n)
            .map(|i| rect.lo(axis) + ((2 * i + 1) * len) / (2 * n))
            .collect()
    };
    let rules = Placement {
        door_keep_out: canvas.cells(PILLAR_DOOR_KEEP_OUT_M),
        clearance: 0,
        isolated: true,
    };
    for &cy in &centres(Axis::Y) {
        for &cx in &centres(Axis::X) {
            let x0 = cx - side / 2;
            let y0 = cy - side / 2;
            let pillar = Rect {
                x0,
                y0,
                x1: x0 + side,
                y1: y0 + side,
            };
            canvas.try_place(pillar, rules);
        }
    }
}

/// Furniture in a room (shelves, tables, boxes), or a few boxes along a corridor.
fn clutter(canvas: &mut Canvas, space: &Space, intensity: f64, rng: &mut ChaCha8Rng) {
    let res = canvas.resolution;
    let rect = space.rect;
    let rules = Placement {
        door_keep_out: canvas.cells(CLUTTER_DOOR_KEEP_OUT_M),
        clearance: canvas.cells(CLUTTER_CLEARANCE_M).max(2),
        isolated: false,
    };
    let scale = CLUTTER_MIN_SCALE + (1.0 - CLUTTER_MIN_SCALE) * intensity;
    if space.corridor {
        let long = rect.long_axis();
        let expected = intensity * f64::from(rect.len(long)) * res / CORRIDOR_M_PER_BOX;
        let max_depth = (f64::from(rect.short_side()) * CORRIDOR_BOX_MAX_SHARE) as i32;
        for _ in 0..random_count(rng, expected) {
            let side =
                Side::all(rect)[if long == Axis::X { 0 } else { 2 } + rng.random_range(0..2)];
            let size = canvas.draw_cells(rng, BOX_SIDE_M, scale).min(max_depth);
            if size < 1 {
                continue;
            }
            let from = rng.random_range(side.lo..=(side.hi - size).max(side.lo));
            canvas.try_place(side.rect(from, size, 0, size), rules);
        }
        return;
    }
    let area_m2 = rect.area() as f64 * res * res;
    let n_pieces = random_count(rng, intensity * area_m2 / CLUTTER_M2_PER_PIECE);
    let budget = (rect.area() as f64 * MAX_CLUTTER_SHARE) as i64;
    let mut used = 0i64;
    let mut placed = 0;
    for _ in 0..n_pieces * CLUTTER_TRIES_PER_PIECE {
        if placed == n_pieces {
            break;
        }
        let piece = draw_piece(canvas, rect, rng, scale, rules.clearance);
        if let Some(piece) = piece
            && used + piece.area() <= budget
            && canvas.try_place(piece, rules)
        {
            used += piece.area();
            placed += 1;
        }
    }
}

/// A whole number of pieces with mean `expected` (the fraction decides one more).
fn random_count(rng: &mut ChaCha8Rng, expected: f64) -> usize {
    let whole = expected.floor();
    let extra = rng.random_bool((expected - whole).clamp(0.0, 1.0));
    whole as usize + usize::from(extra)
}

/// A shelf against a wall, a table (free-standing or against a wall) or a box (against a
/// wall, often in a corner), inside `room`; `None` if it does not fit.
fn draw_piece(
    canvas: &Canvas,
    room: Rect,
    rng: &mut ChaCha8Rng,
    scale: f64,
    clearance: i32,
) -> Option<Rect> {
    let kind: f64 = rng.random();
    let (length, depth, free_standing) = if kind < SHELF_PROB {
        let length = canvas.draw_cells(rng, SHELF_LENGTH_M, scale);
        (length, canvas.draw_cells(rng, SHELF_DEPTH_M, scale), false)
    } else if kind < SHELF_PROB + TABLE_PROB {
        let length = canvas.draw_cells(rng, TABLE_LENGTH_M, scale);
        let width = canvas.draw_cells(rng, TABLE_WIDTH_M, scale);
        (length, width, rng.random_bool(TABLE_FREE_STANDING_PROB))
    } else {
        let side = canvas.draw_cells(rng, BOX_SIDE_M, scale);
        (side, side, false)
    };
    // Nothing takes more than half of the room either way.
    let fits = |len: i32, max: i32| len <= max / 2;
    if free_standing {
        let horizontal: bool = rng.random();
        let (w, h) = if horizontal {
            (length, depth)
        } else {
            (depth, length)
        };
        let inner = room.expand(-clearance);
        if !fits(w, room.len(Axis::X)) || !fits(h, room.len(Axis::Y)) || inner.is_empty() {
            return None;
        }
        if inner.len(Axis::X) < w || inner.len(Axis::Y) < h {
            return None;
        }
        let x0 = rng.random_range(inner.x0..=inner.x1 - w);
        let y0 = rng.random_range(inner.y0..=inner.y1 - h);
        return Some(Rect {
            x0,
            y0,
            x1: x0 + w,
            y1: y0 + h,
        });
    }
    let side = Side::all(room)[rng.random_range(0..4)];
    let span = side.hi - side.lo;
    let across = room.len(side.along.other());
    if !fits(length, span) || !fits(depth, across) {
        return None;
    }
    let from = if kind >= SHELF_PROB + TABLE_PROB && rng.random_bool(BOX_IN_CORNER_PROB) {
        if rng.random() {
            side.lo
        } else {
            side.hi - length
        }
    } else {
        rng.random_range(side.lo..=side.hi - length)
    };
    Some(side.rect(from, length, 0, depth))
}

/// Bumps and uneven stretches on every wall face of a space, and speckles near them.
fn ragged(canvas: &mut Canvas, space: &Space, intensity: f64, rng: &mut ChaCha8Rng) {
    let rules = Placement {
        door_keep_out: RAGGED_DOOR_KEEP_OUT_CELLS,
        clearance: 0,
        isolated: false,
    };
    let long_max = canvas.cells(LONG_BUMP_MAX_M).max(5);
    let bump_prob = (BUMP_PROB_PER_CELL * intensity).min(1.0);
    let sides = Side::all(space.rect);
    for side in sides {
        let mut at = side.lo;
        while at < side.hi {
            if !rng.random_bool(bump_prob) {
                at += 1;
                continue;
            }
            let (len, depth) = if rng.random_bool(LONG_BUMP_PROB) {
                (rng.random_range(SHORT_BUMP_CELLS.1 + 1..=long_max), 1)
            } else {
                let len = rng.random_range(SHORT_BUMP_CELLS.0..=SHORT_BUMP_CELLS.1);
                (len, rng.random_range(1..=2))
            };
            let len = len.min(side.hi - at);
            canvas.try_place(side.rect(at, len, 0, depth), rules);
            at += len + 1;
        }
    }
    let perimeter: i32 = sides.iter().map(|s| s.hi - s.lo).sum();
    let speckle_rules = Placement {
        isolated: true,
        ..rules
    };
    let n_speckles = random_count(rng, intensity * SPECKLES_PER_CELL * f64::from(perimeter));
    let depth_limit = space.rect.short_side() / 2;
    for _ in 0..n_speckles {
        let side = sides[rng.random_range(0..4)];
        let at = rng.random_range(side.lo..side.hi);
        let offset = rng.random_range(SPECKLE_DISTANCE_CELLS.0..=SPECKLE_DISTANCE_CELLS.1);
        if offset < depth_limit {
            canvas.try_place(side.rect(at, 1, offset, 1), speckle_rules);
        }
    }
}
