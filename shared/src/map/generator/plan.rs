//! The floor-plan builder every family uses: rectangles of free space ("spaces": rooms and
//! corridors) separated by walls, then doors that connect them.
//!
//! A family's layout only places spaces; [`Plan::build`] carves them, opens corridors into
//! each other, gives every room a door (to a corridor where it touches one, otherwise to a
//! room that is already connected), and adds a few extra doors between neighbours.
//!
//! Geometry conventions: a [`Rect`] is half-open in cells. Two spaces are neighbours when
//! they face each other across a gap of 1..=`wall` cells; nothing else can lie in such a
//! gap, so carving a door through it never touches a third space.

use super::GenSpec;
use super::knobs::{KnobRngs, Realism};
use crate::grid::{Cell, Grid, Truth, TruthGrid};
use crate::map::Room;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Interior wall thickness (metres).
const INTERIOR_WALL_M: f64 = 0.12;
/// Outer wall thickness (metres).
const OUTER_WALL_M: f64 = 0.2;
/// Thinnest interior wall at any resolution (cells).
const MIN_INTERIOR_WALL_CELLS: i32 = 2;
/// Thinnest outer wall at any resolution (cells).
const MIN_OUTER_WALL_CELLS: i32 = 3;
/// Width range of a door (metres).
const DOOR_WIDTH_M: (f64, f64) = (0.8, 1.2);
/// Narrowest door at any resolution (cells).
pub(super) const MIN_DOOR_CELLS: i32 = 3;
/// Wall kept between a door and the corner of the rooms it joins (metres).
const DOOR_CORNER_CLEARANCE_M: f64 = 0.3;
/// Smallest corner clearance at any resolution (cells).
const MIN_DOOR_CORNER_CLEARANCE_CELLS: i32 = 2;

/// An axis of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Axis {
    /// Columns.
    X,
    /// Rows.
    Y,
}

impl Axis {
    /// The perpendicular axis.
    pub(super) fn other(self) -> Axis {
        match self {
            Axis::X => Axis::Y,
            Axis::Y => Axis::X,
        }
    }
}

/// A half-open rectangle of cells: `x0 <= x < x1`, `y0 <= y < y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Rect {
    pub(super) x0: i32,
    pub(super) y0: i32,
    pub(super) x1: i32,
    pub(super) y1: i32,
}

impl Rect {
    /// The first coordinate along `axis`.
    pub(super) fn lo(self, axis: Axis) -> i32 {
        match axis {
            Axis::X => self.x0,
            Axis::Y => self.y0,
        }
    }

    /// One past the last coordinate along `axis`.
    pub(super) fn hi(self, axis: Axis) -> i32 {
        match axis {
            Axis::X => self.x1,
            Axis::Y => self.y1,
        }
    }

    /// Extent along `axis`, in cells.
    pub(super) fn len(self, axis: Axis) -> i32 {
        self.hi(axis) - self.lo(axis)
    }

    /// The same rectangle with its span along `axis` replaced by `lo..hi`.
    pub(super) fn with_span(self, axis: Axis, lo: i32, hi: i32) -> Rect {
        match axis {
            Axis::X => Rect {
                x0: lo,
                x1: hi,
                ..self
            },
            Axis::Y => Rect {
                y0: lo,
                y1: hi,
                ..self
            },
        }
    }

    /// The longer axis (X on a tie).
    pub(super) fn long_axis(self) -> Axis {
        if self.len(Axis::X) >= self.len(Axis::Y) {
            Axis::X
        } else {
            Axis::Y
        }
    }

    /// True if the two rectangles share a cell.
    pub(super) fn intersects(self, other: Rect) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }

    /// True if every cell of `other` lies in `self`.
    pub(super) fn contains_rect(self, other: Rect) -> bool {
        other.x0 >= self.x0 && other.x1 <= self.x1 && other.y0 >= self.y0 && other.y1 <= self.y1
    }

    /// The rectangle grown by `by` cells on every side (shrunk if `by` is negative).
    pub(super) fn expand(self, by: i32) -> Rect {
        Rect {
            x0: self.x0 - by,
            y0: self.y0 - by,
            x1: self.x1 + by,
            y1: self.y1 + by,
        }
    }

    /// The cells both rectangles share (possibly empty).
    pub(super) fn intersection(self, other: Rect) -> Rect {
        Rect {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        }
    }

    /// The length of the shorter side, in cells.
    pub(super) fn short_side(self) -> i32 {
        self.len(Axis::X).min(self.len(Axis::Y))
    }

    /// Number of cells.
    pub(super) fn area(self) -> i64 {
        i64::from(self.len(Axis::X).max(0)) * i64::from(self.len(Axis::Y).max(0))
    }

    /// True if the rectangle has no cell.
    pub(super) fn is_empty(self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }

    /// The two parts left when a band `at..at + band` across `axis` is taken out; the band
    /// itself is `self.with_span(axis, at, at + band)`.
    pub(super) fn split(self, axis: Axis, at: i32, band: i32) -> (Rect, Rect) {
        (
            self.with_span(axis, self.lo(axis), at),
            self.with_span(axis, at + band, self.hi(axis)),
        )
    }
}

/// A rectangle of free space with its kind.
#[derive(Debug, Clone, Copy)]
pub(super) struct Space {
    pub(super) rect: Rect,
    pub(super) kind: &'static str,
    /// Corridors (and lobbies) open fully into neighbouring corridors, and every room next
    /// to one gets its door there.
    pub(super) corridor: bool,
    /// A hall that gets a grid of pillars (the `pillars` knob's big hall).
    pub(super) pillared: bool,
}

impl Space {
    /// The space as a map room.
    pub(super) fn room(&self) -> Room {
        Room {
            name: self.kind.to_string(),
            min: Cell::new(self.rect.x0, self.rect.y0),
            max: Cell::new(self.rect.x1 - 1, self.rect.y1 - 1),
        }
    }
}

/// Where two spaces face each other across a wall.
#[derive(Debug, Clone, Copy)]
struct SharedWall {
    /// The axis along which the spaces are separated.
    normal: Axis,
    /// The wall's cells along `normal`, half-open.
    gap: (i32, i32),
    /// Where the spaces overlap along the other axis, half-open.
    overlap: (i32, i32),
}

impl SharedWall {
    /// The wall cells between `from..to` along the overlap axis.
    fn opening(&self, from: i32, to: i32) -> Rect {
        let band = Rect {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        }
        .with_span(self.normal, self.gap.0, self.gap.1);
        band.with_span(self.normal.other(), from, to)
    }
}

/// Door settings of a family.
#[derive(Debug, Clone, Copy)]
pub(super) struct DoorRules {
    /// Probability of an extra door between two neighbouring rooms that already are
    /// connected some other way (gives loops, as real buildings have).
    pub(super) extra_door_prob: f64,
}

/// A floor plan under construction.
#[derive(Debug)]
pub(super) struct Plan {
    /// Grid width in cells.
    pub(super) width: i32,
    /// Grid height in cells.
    pub(super) height: i32,
    /// Metres per cell.
    pub(super) resolution: f64,
    /// The only source of randomness, seeded from the spec.
    pub(super) rng: ChaCha8Rng,
    /// Interior wall thickness (cells).
    pub(super) wall: i32,
    /// Outer wall thickness (cells).
    pub(super) outer_wall: i32,
    /// The space every room connects to when the plan has no corridor; defaults to the
    /// largest space.
    pub(super) hub: Option<usize>,
    /// The area the building may use: the interior, unless the `corridors` knob made the
    /// building a narrower wing.
    pub(super) footprint: Rect,
    /// Realism knob intensities.
    pub(super) realism: Realism,
    /// The knobs' random streams (never the base layout's `rng`).
    pub(super) knobs: KnobRngs,
    /// Blocks a family filled with rooms (candidates for the `pillars` knob's big hall).
    pub(super) blocks: Vec<Rect>,
    spaces: Vec<Space>,
}

impl Plan {
    /// An empty plan for `spec`: all wall, no space.
    pub(super) fn new(spec: &GenSpec) -> Plan {
        let mut plan = Plan {
            width: spec.width as i32,
            height: spec.height as i32,
            resolution: spec.resolution,
            rng: ChaCha8Rng::seed_from_u64(spec.seed),
            wall: 0,
            outer_wall: 0,
            hub: None,
            footprint: Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            realism: spec.realism,
            knobs: KnobRngs::new(spec.seed),
            blocks: Vec::new(),
            spaces: Vec::new(),
        };
        plan.wall = plan.cells(INTERIOR_WALL_M).max(MIN_INTERIOR_WALL_CELLS);
        plan.outer_wall = plan.cells(OUTER_WALL_M).max(MIN_OUTER_WALL_CELLS);
        plan.footprint = plan.full_interior();
        plan
    }

    /// The area inside the outer walls of the whole grid.
    pub(super) fn full_interior(&self) -> Rect {
        Rect {
            x0: self.outer_wall,
            y0: self.outer_wall,
            x1: self.width - self.outer_wall,
            y1: self.height - self.outer_wall,
        }
    }

    /// The area the layout fills: the building's footprint inside its outer walls.
    pub(super) fn interior(&self) -> Rect {
        self.footprint
    }

    /// `metres` in whole cells (rounded, at least 1).
    pub(super) fn cells(&self, metres: f64) -> i32 {
        (metres / self.resolution).round().max(1.0) as i32
    }

    /// A length drawn uniformly from `range` metres, in cells.
    pub(super) fn random_cells(&mut self, range: (f64, f64)) -> i32 {
        let metres = self.uniform(range);
        self.cells(metres)
    }

    /// A number drawn uniformly from `range`.
    pub(super) fn uniform(&mut self, range: (f64, f64)) -> f64 {
        self.rng.random_range(range.0..=range.1)
    }

    /// True with probability `p`.
    pub(super) fn chance(&mut self, p: f64) -> bool {
        self.rng.random_bool(p.clamp(0.0, 1.0))
    }

    /// A uniformly drawn integer in `lo..=hi` (`lo` if the range is empty).
    pub(super) fn pick(&mut self, lo: i32, hi: i32) -> i32 {
        if hi <= lo {
            lo
        } else {
            self.rng.random_range(lo..=hi)
        }
    }

    /// Adds a space and returns its index; empty rectangles are ignored.
    pub(super) fn add(&mut self, rect: Rect, kind: &'static str, corridor: bool) -> Option<usize> {
        if rect.is_empty() {
            return None;
        }
        self.spaces.push(Space {
            rect,
            kind,
            corridor,
            pillared: false,
        });
        Some(self.spaces.len() - 1)
    }

    /// The spaces placed so far.
    pub(super) fn spaces(&self) -> &[Space] {
        &self.spaces
    }

    /// Replaces the spaces; `origin[k]` is the index of the old space new space `k` comes
    /// from (`None` for a new one), so that the hub follows its space (and is forgotten if
    /// the space is gone).
    pub(super) fn replace_spaces(&mut self, spaces: Vec<Space>, origin: &[Option<usize>]) {
        debug_assert_eq!(spaces.len(), origin.len());
        self.hub = self
            .hub
            .and_then(|hub| origin.iter().position(|&o| o == Some(hub)));
        self.spaces = spaces;
    }

    /// Puts back spaces and hub saved before a [`Plan::replace_spaces`].
    pub(super) fn restore_spaces(&mut self, spaces: Vec<Space>, hub: Option<usize>) {
        self.spaces = spaces;
        self.hub = hub;
    }

    /// True if two corridors face each other along fewer than [`MIN_DOOR_CELLS`] cells:
    /// the builder would open a passage narrower than a door between them (trimmed spaces
    /// can do that; a family's layout never does).
    pub(super) fn has_narrow_corridor_opening(&self) -> bool {
        self.shared_walls().iter().any(|&(i, j, wall)| {
            self.spaces[i].corridor
                && self.spaces[j].corridor
                && wall.overlap.1 - wall.overlap.0 < MIN_DOOR_CELLS
        })
    }

    /// The share of the spaces' area that [`Plan::build`] and sealing are expected to keep:
    /// the largest group of spaces joined the way the builder joins them (corridors open
    /// into corridors they face; a room joins the corridor it shares its longest wall with if
    /// a door fits there, otherwise a joined room a door fits to; rooms never join two
    /// corridor networks, since each gets one door). The builder's random extra doors can
    /// only join more. 1 for a plan without spaces.
    pub(super) fn connected_area_fraction(&self) -> f64 {
        let n = self.spaces.len();
        if n == 0 {
            return 1.0;
        }
        let walls = self.shared_walls();
        let mut group: Vec<Option<usize>> = vec![None; n];
        // Corridor networks, labelled by their first corridor.
        for start in 0..n {
            if !self.spaces[start].corridor || group[start].is_some() {
                continue;
            }
            group[start] = Some(start);
            let mut stack = vec![start];
            while let Some(i) = stack.pop() {
                for &(a, b, _) in &walls {
                    let other = if a == i {
                        b
                    } else if b == i {
                        a
                    } else {
                        continue;
                    };
                    if self.spaces[other].corridor && group[other].is_none() {
                        group[other] = Some(start);
                        stack.push(other);
                    }
                }
            }
        }
        if group.iter().all(Option::is_none) {
            let hub = self.hub.filter(|&h| h < n).or_else(|| self.largest_space());
            if let Some(hub) = hub {
                group[hub] = Some(hub);
            }
        }
        for room in 0..n {
            if group[room].is_some() {
                continue;
            }
            let best = walls
                .iter()
                .filter_map(|&(a, b, wall)| {
                    let other = if a == room {
                        b
                    } else if b == room {
                        a
                    } else {
                        return None;
                    };
                    self.spaces[other].corridor.then_some((other, wall))
                })
                .max_by_key(|(_, wall)| wall.overlap.1 - wall.overlap.0);
            if let Some((corridor, wall)) = best
                && self.door_fits(wall)
            {
                group[room] = group[corridor];
            }
        }
        let mut changed = true;
        while changed {
            changed = false;
            for &(a, b, wall) in &walls {
                if group[a].is_some() != group[b].is_some() && self.door_fits(wall) {
                    let joined = group[a].or(group[b]);
                    group[a] = joined;
                    group[b] = joined;
                    changed = true;
                }
            }
        }
        let mut area = vec![0i64; n];
        for (space, g) in self.spaces.iter().zip(&group) {
            if let Some(g) = g {
                area[*g] += space.rect.area();
            }
        }
        let total: i64 = self.spaces.iter().map(|s| s.rect.area()).sum();
        let largest = area.iter().copied().max().unwrap_or(0);
        if total == 0 {
            1.0
        } else {
            largest as f64 / total as f64
        }
    }

    /// Splits the span `lo..hi` into pieces separated by `self.wall`, each close to the
    /// `(min, max)` length range (cells) where the span allows; `jitter` (0..1) varies the
    /// piece lengths around their mean by up to that fraction.
    pub(super) fn split_span(
        &mut self,
        lo: i32,
        hi: i32,
        (min_len, max_len): (i32, i32),
        jitter: f64,
    ) -> Vec<(i32, i32)> {
        let total = hi - lo;
        let wall = self.wall;
        let n_min = (total + wall + max_len + wall - 1) / (max_len + wall);
        let n_max = (total + wall) / (min_len + wall);
        let n = if n_max >= n_min {
            self.pick(n_min, n_max)
        } else {
            n_max
        }
        .max(1);
        let usable = f64::from(total - (n - 1) * wall);
        let weights: Vec<f64> = (0..n)
            .map(|_| 1.0 + jitter * self.rng.random_range(-1.0..=1.0))
            .collect();
        let weight_sum: f64 = weights.iter().sum();
        let mut pieces = Vec::with_capacity(n as usize);
        let mut start = lo;
        let mut cumulative = 0.0;
        for (idx, w) in weights.iter().enumerate() {
            cumulative += w;
            let end = if idx + 1 == weights.len() {
                hi
            } else {
                lo + (usable * cumulative / weight_sum).round() as i32 + idx as i32 * wall
            };
            pieces.push((start, end));
            start = end + wall;
        }
        pieces
    }

    /// Carves every space, connects them with doors, and returns the grid, the spaces and
    /// the knobs' random streams (the obstacle knobs continue with them).
    pub(super) fn build(mut self, rules: DoorRules) -> (TruthGrid, Vec<Space>, KnobRngs) {
        let mut grid = Grid::new(self.width as u32, self.height as u32, Truth::Occupied);
        for space in &self.spaces {
            carve(&mut grid, space.rect);
        }
        self.connect(&mut grid, rules);
        (grid, self.spaces, self.knobs)
    }

    /// Opens corridors into each other and gives rooms doors; see the module docs.
    fn connect(&mut self, grid: &mut TruthGrid, rules: DoorRules) {
        let n = self.spaces.len();
        let walls = self.shared_walls();
        let mut connected: Vec<bool> = self.spaces.iter().map(|s| s.corridor).collect();
        let mut doored: Vec<(usize, usize)> = Vec::new();
        for &(i, j, wall) in &walls {
            if self.spaces[i].corridor && self.spaces[j].corridor {
                carve(grid, wall.opening(wall.overlap.0, wall.overlap.1));
            }
        }
        if !connected.iter().any(|&c| c) {
            let hub = self.hub.filter(|&h| h < n).or_else(|| self.largest_space());
            if let Some(hub) = hub {
                connected[hub] = true;
            }
        }
        // Rooms next to a corridor open onto the corridor they share the longest wall with.
        for (room, is_connected) in connected.iter_mut().enumerate() {
            if *is_connected {
                continue;
            }
            let best = walls
                .iter()
                .filter_map(|&(i, j, wall)| {
                    let other = if i == room {
                        j
                    } else if j == room {
                        i
                    } else {
                        return None;
                    };
                    self.spaces[other].corridor.then_some((other, wall))
                })
                .max_by_key(|(_, wall)| wall.overlap.1 - wall.overlap.0);
            if let Some((corridor, wall)) = best
                && self.door(grid, wall)
            {
                *is_connected = true;
                doored.push((room.min(corridor), room.max(corridor)));
            }
        }
        // The rest joins through rooms that are already connected, one door at a time.
        loop {
            let candidates: Vec<(usize, usize, SharedWall)> = walls
                .iter()
                .filter(|(i, j, _)| connected[*i] != connected[*j])
                .filter(|(_, _, wall)| self.door_fits(*wall))
                .copied()
                .collect();
            if candidates.is_empty() {
                break;
            }
            let pick = self.rng.random_range(0..candidates.len());
            let (i, j, wall) = candidates[pick];
            if self.door(grid, wall) {
                connected[i] = true;
                connected[j] = true;
                doored.push((i, j));
            }
        }
        // A few extra doors between rooms give the plan loops.
        for &(i, j, wall) in &walls {
            let both_rooms = !self.spaces[i].corridor && !self.spaces[j].corridor;
            if both_rooms && !doored.contains(&(i, j)) && self.chance(rules.extra_door_prob) {
                self.door(grid, wall);
            }
        }
    }

    /// Every pair of spaces facing each other across a wall, as `(i, j, wall)` with `i < j`.
    fn shared_walls(&self) -> Vec<(usize, usize, SharedWall)> {
        let mut out = Vec::new();
        for i in 0..self.spaces.len() {
            for j in i + 1..self.spaces.len() {
                if let Some(wall) = shared_wall(self.spaces[i].rect, self.spaces[j].rect, self.wall)
                {
                    out.push((i, j, wall));
                }
            }
        }
        out
    }

    fn largest_space(&self) -> Option<usize> {
        (0..self.spaces.len()).max_by_key(|&i| (self.spaces[i].rect.area(), usize::MAX - i))
    }

    /// The corner clearance in cells.
    fn clearance(&self) -> i32 {
        self.cells(DOOR_CORNER_CLEARANCE_M)
            .max(MIN_DOOR_CORNER_CLEARANCE_CELLS)
    }

    /// True if a door of at least [`MIN_DOOR_CELLS`] fits in the wall with clearance.
    fn door_fits(&self, wall: SharedWall) -> bool {
        wall.overlap.1 - wall.overlap.0 - 2 * self.clearance() >= MIN_DOOR_CELLS
    }

    /// Carves a door of random width at a random place in the wall; false if none fits.
    fn door(&mut self, grid: &mut TruthGrid, wall: SharedWall) -> bool {
        if !self.door_fits(wall) {
            return false;
        }
        let clearance = self.clearance();
        let room_for_door = wall.overlap.1 - wall.overlap.0 - 2 * clearance;
        let width = self
            .random_cells(DOOR_WIDTH_M)
            .max(MIN_DOOR_CELLS)
            .min(room_for_door);
        let first = wall.overlap.0 + clearance;
        let start = self.pick(first, first + room_for_door - width);
        carve(grid, wall.opening(start, start + width));
        true
    }
}

/// Where `a` and `b` face each other across a gap of `1..=max_gap` cells, if they do.
fn shared_wall(a: Rect, b: Rect, max_gap: i32) -> Option<SharedWall> {
    [Axis::X, Axis::Y].into_iter().find_map(|normal| {
        let (first, second) = if a.hi(normal) <= b.lo(normal) {
            (a, b)
        } else if b.hi(normal) <= a.lo(normal) {
            (b, a)
        } else {
            return None;
        };
        let gap = (first.hi(normal), second.lo(normal));
        let along = normal.other();
        let overlap = (a.lo(along).max(b.lo(along)), a.hi(along).min(b.hi(along)));
        let gap_ok = (1..=max_gap).contains(&(gap.1 - gap.0));
        (gap_ok && overlap.1 > overlap.0).then_some(SharedWall {
            normal,
            gap,
            overlap,
        })
    })
}

/// Sets every cell of `rect` free.
fn carve(grid: &mut TruthGrid, rect: Rect) {
    for y in rect.y0..rect.y1 {
        for x in rect.x0..rect.x1 {
            grid.set(Cell::new(x, y), Truth::Free);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: i32, y0: i32, x1: i32, y1: i32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn shared_wall_needs_a_thin_gap_and_an_overlap() {
        let a = rect(0, 0, 10, 10);
        let wall = shared_wall(a, rect(12, 4, 20, 30), 2).expect("faces across 2 cells");
        assert_eq!(wall.normal, Axis::X);
        assert_eq!(wall.gap, (10, 12));
        assert_eq!(wall.overlap, (4, 10));
        assert!(shared_wall(a, rect(13, 0, 20, 10), 2).is_none());
        assert!(shared_wall(a, rect(12, 10, 20, 20), 2).is_none());
    }

    #[test]
    fn split_span_covers_the_span_with_walls_between() {
        let spec = GenSpec {
            seed: 3,
            ..GenSpec::new(super::super::Family::Office)
        };
        let mut plan = Plan::new(&spec);
        let pieces = plan.split_span(10, 190, (50, 90), 0.2);
        assert_eq!(pieces.first().map(|p| p.0), Some(10));
        assert_eq!(pieces.last().map(|p| p.1), Some(190));
        for pair in pieces.windows(2) {
            assert_eq!(pair[1].0 - pair[0].1, plan.wall);
        }
        assert!(pieces.iter().all(|(a, b)| b - a >= 40), "{pieces:?}");
    }
}
