//! Grids and cells: the occupancy types every process shares.
//!
//! Conventions used everywhere in the project:
//! - a [`Cell`] is `(x, y)` with `x` the column (grows to the right) and `y` the row (grows
//!   downwards), the image convention, so a grid renders to a PNG without flipping;
//! - cells are stored row-major, `index = y * width + x`;
//! - metric coordinates put the origin at the top-left corner of cell `(0, 0)`, `x` to the
//!   right and `y` downwards; a cell's metric position is its centre.

use serde::{Deserialize, Serialize};
use std::ops::{Index, IndexMut};

/// A cell coordinate: `x` is the column, `y` the row (row 0 at the top).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
pub struct Cell {
    /// Column, growing to the right.
    pub x: i32,
    /// Row, growing downwards.
    pub y: i32,
}

/// Offsets of the 4-neighbourhood, in the order right, down, left, up.
pub const N4: [(i32, i32); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];

/// Offsets of the 8-neighbourhood: the four orthogonal ones first, then the diagonals.
pub const N8: [(i32, i32); 8] = [
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];

impl Cell {
    /// A cell at column `x`, row `y`.
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }

    /// This cell moved by `(dx, dy)`.
    pub const fn offset(self, dx: i32, dy: i32) -> Self {
        Self::new(self.x + dx, self.y + dy)
    }

    /// Chebyshev (king-move) distance.
    pub fn chebyshev(self, other: Cell) -> i32 {
        let (dx, dy) = self.abs_deltas(other);
        i32::try_from(dx.max(dy)).unwrap_or(i32::MAX)
    }

    /// The coordinate differences `|dx|, |dy|` in 64 bits: any two cells, even ones far
    /// outside a grid (poses decoded from a message), without overflow.
    fn abs_deltas(self, other: Cell) -> (i64, i64) {
        (
            (i64::from(self.x) - i64::from(other.x)).abs(),
            (i64::from(self.y) - i64::from(other.y)).abs(),
        )
    }

    /// Squared Euclidean distance in cells.
    pub fn dist_sq(self, other: Cell) -> i64 {
        let (dx, dy) = self.abs_deltas(other);
        dx.saturating_mul(dx).saturating_add(dy.saturating_mul(dy))
    }

    /// Euclidean distance in cells.
    pub fn dist(self, other: Cell) -> f64 {
        (self.dist_sq(other) as f64).sqrt()
    }

    /// Octile distance: the length of the shortest 8-connected path on an empty grid, with
    /// orthogonal steps of 1 and diagonal steps of sqrt(2).
    pub fn octile(self, other: Cell) -> f64 {
        let (dx, dy) = self.abs_deltas(other);
        let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
        (hi - lo) as f64 + std::f64::consts::SQRT_2 * lo as f64
    }

    /// The four orthogonal neighbours (right, down, left, up); they may lie outside a grid.
    pub fn neighbors4(self) -> [Cell; 4] {
        N4.map(|(dx, dy)| self.offset(dx, dy))
    }

    /// The eight neighbours, orthogonal ones first; they may lie outside a grid.
    pub fn neighbors8(self) -> [Cell; 8] {
        N8.map(|(dx, dy)| self.offset(dx, dy))
    }

    /// The distance walked by one step from `self` to `next` (1 orthogonal, sqrt(2) diagonal,
    /// 0 for no move). Only meaningful for neighbouring cells.
    pub fn step_length(self, next: Cell) -> f64 {
        match self.abs_deltas(next) {
            (0, 0) => 0.0,
            (1, 1) => std::f64::consts::SQRT_2,
            _ => 1.0,
        }
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.x, self.y)
    }
}

/// Ground truth of one cell: what the world server knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[repr(u8)]
pub enum Truth {
    /// Traversable, counts for coverage if reachable.
    #[default]
    Free = 0,
    /// A wall or any other obstacle; also stops sensor rays.
    Occupied = 1,
}

/// A robot's belief about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[repr(u8)]
pub enum Belief {
    /// Never observed (by the robot or by a teammate it heard from).
    #[default]
    Unknown = 0,
    /// Observed free.
    Free = 1,
    /// Observed occupied.
    Occupied = 2,
}

impl Belief {
    /// True for `Free` and `Occupied`.
    pub const fn is_known(self) -> bool {
        !matches!(self, Belief::Unknown)
    }

    /// The 2-bit wire code (0 unknown, 1 free, 2 occupied).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Decodes a 2-bit wire code; the unused code 3 is read as unknown.
    pub const fn from_code(code: u8) -> Self {
        match code & 3 {
            1 => Belief::Free,
            2 => Belief::Occupied,
            _ => Belief::Unknown,
        }
    }
}

impl From<Truth> for Belief {
    fn from(t: Truth) -> Self {
        match t {
            Truth::Free => Belief::Free,
            Truth::Occupied => Belief::Occupied,
        }
    }
}

/// A dense row-major 2D grid.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Grid<T> {
    width: u32,
    height: u32,
    cells: Vec<T>,
}

impl<T: Copy> Grid<T> {
    /// A `width` x `height` grid with every cell set to `fill`.
    pub fn new(width: u32, height: u32, fill: T) -> Self {
        Self {
            width,
            height,
            cells: vec![fill; width as usize * height as usize],
        }
    }

    /// Wraps row-major `cells`; `None` if the length is not `width * height`.
    pub fn from_vec(width: u32, height: u32, cells: Vec<T>) -> Option<Self> {
        (cells.len() == width as usize * height as usize).then_some(Self {
            width,
            height,
            cells,
        })
    }

    /// Number of columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True if the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// True if `c` lies inside the grid.
    pub fn contains(&self, c: Cell) -> bool {
        c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height
    }

    /// Row-major index of `c`, which must lie inside the grid.
    pub fn index_of(&self, c: Cell) -> usize {
        debug_assert!(
            self.contains(c),
            "cell {c} outside {}x{}",
            self.width,
            self.height
        );
        c.y as usize * self.width as usize + c.x as usize
    }

    /// The cell at row-major index `idx`.
    pub fn cell_of(&self, idx: usize) -> Cell {
        let w = self.width as usize;
        Cell::new((idx % w) as i32, (idx / w) as i32)
    }

    /// The value at `c`, or `None` outside the grid.
    pub fn get(&self, c: Cell) -> Option<T> {
        self.contains(c).then(|| self.cells[self.index_of(c)])
    }

    /// Sets the value at `c`; cells outside the grid are ignored.
    pub fn set(&mut self, c: Cell, value: T) {
        if self.contains(c) {
            let i = self.index_of(c);
            self.cells[i] = value;
        }
    }

    /// All values, row-major.
    pub fn cells(&self) -> &[T] {
        &self.cells
    }

    /// All values, row-major, mutable.
    pub fn cells_mut(&mut self) -> &mut [T] {
        &mut self.cells
    }

    /// Sets every cell to `value`.
    pub fn fill(&mut self, value: T) {
        self.cells.fill(value);
    }

    /// A grid of the same size with `f` applied to every value.
    pub fn map<U: Copy>(&self, f: impl Fn(T) -> U) -> Grid<U> {
        Grid {
            width: self.width,
            height: self.height,
            cells: self.cells.iter().map(|&v| f(v)).collect(),
        }
    }

    /// Every `(cell, value)` pair, row-major.
    pub fn iter(&self) -> impl Iterator<Item = (Cell, T)> + '_ {
        self.cells
            .iter()
            .enumerate()
            .map(|(i, &v)| (self.cell_of(i), v))
    }

    /// True if both grids have the same width and height.
    pub fn same_size<U>(&self, other: &Grid<U>) -> bool {
        self.width == other.width && self.height == other.height
    }
}

impl<T> Index<usize> for Grid<T> {
    type Output = T;
    fn index(&self, idx: usize) -> &T {
        &self.cells[idx]
    }
}

impl<T> IndexMut<usize> for Grid<T> {
    fn index_mut(&mut self, idx: usize) -> &mut T {
        &mut self.cells[idx]
    }
}

impl<T> Index<Cell> for Grid<T> {
    type Output = T;
    fn index(&self, c: Cell) -> &T {
        assert!(
            c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height,
            "cell {c} outside {}x{}",
            self.width,
            self.height
        );
        &self.cells[c.y as usize * self.width as usize + c.x as usize]
    }
}

impl<T> IndexMut<Cell> for Grid<T> {
    fn index_mut(&mut self, c: Cell) -> &mut T {
        assert!(
            c.x >= 0 && c.y >= 0 && (c.x as u32) < self.width && (c.y as u32) < self.height,
            "cell {c} outside {}x{}",
            self.width,
            self.height
        );
        &mut self.cells[c.y as usize * self.width as usize + c.x as usize]
    }
}

/// Ground-truth occupancy of a whole map.
pub type TruthGrid = Grid<Truth>;

/// A robot's belief map.
pub type BeliefGrid = Grid<Belief>;

/// The metric position (metres) of a cell's centre at `resolution` metres per cell.
pub fn cell_to_metres(c: Cell, resolution: f64) -> (f64, f64) {
    (
        (f64::from(c.x) + 0.5) * resolution,
        (f64::from(c.y) + 0.5) * resolution,
    )
}

/// The cell containing the metric point `(x, y)` at `resolution` metres per cell.
pub fn metres_to_cell(x: f64, y: f64, resolution: f64) -> Cell {
    Cell::new(
        (x / resolution).floor() as i32,
        (y / resolution).floor() as i32,
    )
}

/// True if a robot may step from `from` to `to` on `passable` cells: `to` is one of the
/// 8 neighbours (or `from` itself), `to` is passable, and a diagonal step does not cut a
/// corner (both orthogonal cells it passes between are passable).
pub fn step_allowed(from: Cell, to: Cell, passable: impl Fn(Cell) -> bool) -> bool {
    let dx = to.x - from.x;
    let dy = to.y - from.y;
    if dx.abs() > 1 || dy.abs() > 1 || !passable(to) {
        return false;
    }
    if dx != 0 && dy != 0 {
        return passable(from.offset(dx, 0)) && passable(from.offset(0, dy));
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_between_any_two_cells_do_not_overflow() {
        let (a, b) = (Cell::new(i32::MIN, i32::MAX), Cell::new(i32::MAX, i32::MIN));
        assert_eq!(a.step_length(b), 1.0, "not neighbours: counted as one step");
        assert_eq!(a.chebyshev(b), i32::MAX);
        assert_eq!(a.dist_sq(b), i64::MAX);
        let span = (i64::from(i32::MAX) - i64::from(i32::MIN)) as f64;
        assert!((a.octile(b) - span * std::f64::consts::SQRT_2).abs() < 1e-3 * span);
        assert_eq!(
            Cell::new(2, 3).step_length(Cell::new(3, 4)),
            std::f64::consts::SQRT_2
        );
        assert_eq!(Cell::new(2, 3).dist_sq(Cell::new(5, 7)), 25);
        assert_eq!(Cell::new(2, 3).chebyshev(Cell::new(5, 7)), 4);
    }

    #[test]
    fn index_and_cell_round_trip() {
        let g = Grid::new(7, 5, 0u8);
        for i in 0..g.len() {
            assert_eq!(g.index_of(g.cell_of(i)), i);
        }
        assert_eq!(g.cell_of(8), Cell::new(1, 1));
    }

    #[test]
    fn get_outside_is_none_and_set_outside_is_ignored() {
        let mut g = Grid::new(3, 3, Belief::Unknown);
        assert_eq!(g.get(Cell::new(-1, 0)), None);
        assert_eq!(g.get(Cell::new(3, 0)), None);
        g.set(Cell::new(5, 5), Belief::Free);
        assert!(g.cells().iter().all(|&b| b == Belief::Unknown));
    }

    #[test]
    fn octile_matches_hand_values() {
        let a = Cell::new(0, 0);
        assert_eq!(a.octile(Cell::new(3, 0)), 3.0);
        assert!((a.octile(Cell::new(2, 2)) - 2.0 * std::f64::consts::SQRT_2).abs() < 1e-12);
        assert!((a.octile(Cell::new(3, 1)) - (2.0 + std::f64::consts::SQRT_2)).abs() < 1e-12);
    }

    #[test]
    fn metres_round_trip_through_cell_centres() {
        let c = Cell::new(12, 40);
        let (x, y) = cell_to_metres(c, 0.05);
        assert_eq!(metres_to_cell(x, y, 0.05), c);
    }

    #[test]
    fn diagonal_step_cannot_cut_corners() {
        let wall = Cell::new(1, 0);
        let passable = |c: Cell| c != wall;
        assert!(!step_allowed(Cell::new(0, 0), Cell::new(1, 1), passable));
        assert!(step_allowed(Cell::new(0, 0), Cell::new(0, 1), passable));
        assert!(!step_allowed(Cell::new(0, 0), Cell::new(2, 0), |_| true));
    }

    #[test]
    fn belief_codes_round_trip() {
        for b in [Belief::Unknown, Belief::Free, Belief::Occupied] {
            assert_eq!(Belief::from_code(b.code()), b);
        }
    }
}
