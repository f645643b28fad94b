//! HouseExpo floor plans: `verts` is one simple polygon of free space in metres (interior
//! walls are thin slits in it, doors are openings), `room_category` maps room names to
//! lists of `[x1, y1, x2, y2]` bounding boxes in metres.
//!
//! The polygon is rasterised at the requested resolution (default 0.05 m/cell): a cell is
//! free if its centre lies inside the polygon by the even-odd rule, found with a scanline
//! fill. JSON x is the column and JSON y the row, with no flip, as in the reference code.
//! Walls thinner than one cell can fall between cell centres and vanish, so keep the
//! resolution at or below the 0.1 m wall thickness of the data. The grid is then cropped to
//! the reachable free space plus the margin, which puts a wall border around it.

use super::raster::{self, check_size};
use super::spec::DEFAULT_RESOLUTION_M;
use super::{FileSpec, MapError, Room, WorldMap};
use crate::grid::{Cell, Grid, Truth, TruthGrid};
use serde_json::Value;
use std::path::Path;
use std::sync::Arc;

/// Cells of wall added around the polygon's bounding box before rasterising, so that the
/// crop never has to extend the grid.
const RASTER_PAD_CELLS: i64 = 1;

/// A polygon vertex or point in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    x: f64,
    y: f64,
}

/// Loads a HouseExpo json floor plan.
pub(super) fn load(spec: &FileSpec) -> Result<WorldMap, MapError> {
    let path = spec.path.as_path();
    let text = std::fs::read_to_string(path).map_err(|e| MapError::Read {
        path: path.to_path_buf(),
        source: Arc::new(e),
    })?;
    from_text(spec, &text)
}

/// Parses and rasterises the json `text` of the file `spec.path` names (the file is not
/// read again: the fuzz tests feed arbitrary text here).
pub(crate) fn from_text(spec: &FileSpec, text: &str) -> Result<WorldMap, MapError> {
    let path = spec.path.as_path();
    let json: Value = serde_json::from_str(text).map_err(|e| MapError::Json {
        path: path.to_path_buf(),
        source: Arc::new(e),
    })?;
    let verts = parse_polygon(path, &json)?;
    let boxes = parse_rooms(path, &json)?;
    let resolution = spec.resolution.unwrap_or(DEFAULT_RESOLUTION_M);
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    let frame = Frame::around(&verts, resolution);
    check_size(&path.display().to_string(), frame.width, frame.height)?;
    let truth = rasterise(&verts, &frame);
    let rooms = boxes
        .into_iter()
        .filter_map(|(room_name, lo, hi)| frame.room(room_name, lo, hi))
        .collect();
    raster::finish(&name, path, &truth, resolution, rooms, spec.margin)
}

/// Reads `verts` as a list of at least three `[x, y]` pairs of finite numbers.
fn parse_polygon(path: &Path, json: &Value) -> Result<Vec<Point>, MapError> {
    let verts = json.get("verts").ok_or_else(|| MapError::MissingKey {
        path: path.to_path_buf(),
        key: "verts",
    })?;
    let polygon_error = |reason: String| MapError::InvalidPolygon {
        path: path.to_path_buf(),
        reason,
    };
    let list = verts
        .as_array()
        .ok_or_else(|| polygon_error("expected a list of [x, y] pairs".to_string()))?;
    let points = list
        .iter()
        .enumerate()
        .map(|(idx, v)| {
            numbers::<2>(v).map(|[x, y]| Point { x, y }).ok_or_else(|| {
                polygon_error(format!("vertex {idx} is not a pair of finite numbers"))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    if points.len() < 3 {
        return Err(polygon_error(format!(
            "{} vertices, a polygon needs at least 3",
            points.len()
        )));
    }
    Ok(points)
}

/// Reads the optional `room_category` object into (name, min corner, max corner) boxes.
fn parse_rooms(path: &Path, json: &Value) -> Result<Vec<(String, Point, Point)>, MapError> {
    let Some(categories) = json.get("room_category") else {
        return Ok(Vec::new());
    };
    let invalid = |reason: String| MapError::InvalidValue {
        path: path.to_path_buf(),
        key: "room_category",
        reason,
    };
    let categories = categories
        .as_object()
        .ok_or_else(|| invalid("expected an object of room name -> boxes".to_string()))?;
    let mut rooms = Vec::new();
    for (room_name, boxes) in categories {
        let boxes = boxes
            .as_array()
            .ok_or_else(|| invalid(format!("`{room_name}` is not a list of boxes")))?;
        for b in boxes {
            let [x1, y1, x2, y2] = numbers::<4>(b)
                .ok_or_else(|| invalid(format!("a `{room_name}` box is not 4 finite numbers")))?;
            let lo = Point {
                x: x1.min(x2),
                y: y1.min(y2),
            };
            let hi = Point {
                x: x1.max(x2),
                y: y1.max(y2),
            };
            rooms.push((room_name.clone(), lo, hi));
        }
    }
    Ok(rooms)
}

/// `N` finite numbers from a json array of exactly `N` elements.
fn numbers<const N: usize>(value: &Value) -> Option<[f64; N]> {
    let list = value.as_array().filter(|l| l.len() == N)?;
    let mut out = [0.0; N];
    for (slot, v) in out.iter_mut().zip(list) {
        *slot = v.as_f64().filter(|n| n.is_finite())?;
    }
    Some(out)
}

/// The raster frame: cell `(0, 0)` has its top-left corner at `origin` (metres).
#[derive(Debug, Clone, Copy)]
struct Frame {
    origin: Point,
    resolution: f64,
    width: u64,
    height: u64,
}

impl Frame {
    /// The polygon's bounding box plus [`RASTER_PAD_CELLS`] on every side.
    fn around(verts: &[Point], resolution: f64) -> Frame {
        let min_x = verts.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        let min_y = verts.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let max_x = verts.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
        let max_y = verts.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let pad = RASTER_PAD_CELLS as f64 * resolution;
        let cells = |extent: f64| {
            // Saturating float-to-int conversion; the size check rejects huge frames.
            ((extent / resolution).ceil() as u64).saturating_add(2 * RASTER_PAD_CELLS as u64)
        };
        Frame {
            origin: Point {
                x: min_x - pad,
                y: min_y - pad,
            },
            resolution,
            width: cells(max_x - min_x).max(1),
            height: cells(max_y - min_y).max(1),
        }
    }

    /// The continuous cell coordinate of a metric x (cell i spans [i, i + 1)).
    fn col(&self, x: f64) -> f64 {
        (x - self.origin.x) / self.resolution
    }

    /// The continuous cell coordinate of a metric y.
    fn row(&self, y: f64) -> f64 {
        (y - self.origin.y) / self.resolution
    }

    /// A room from a metric box, clipped to the frame; `None` if it misses the frame.
    fn room(&self, name: String, lo: Point, hi: Point) -> Option<Room> {
        let clip = |v: f64, n: u64| v.floor().clamp(0.0, n.saturating_sub(1) as f64) as i32;
        let inside_x = self.col(hi.x) >= 0.0 && self.col(lo.x) < self.width as f64;
        let inside_y = self.row(hi.y) >= 0.0 && self.row(lo.y) < self.height as f64;
        (inside_x && inside_y).then(|| Room {
            name,
            min: Cell::new(
                clip(self.col(lo.x), self.width),
                clip(self.row(lo.y), self.height),
            ),
            max: Cell::new(
                clip(self.col(hi.x), self.width),
                clip(self.row(hi.y), self.height),
            ),
        })
    }
}

/// Even-odd scanline fill of the polygon at the frame's cell centres.
fn rasterise(verts: &[Point], frame: &Frame) -> TruthGrid {
    // The size was checked against the cell limit, so it fits in u32.
    let width = u32::try_from(frame.width).unwrap_or(u32::MAX);
    let height = u32::try_from(frame.height).unwrap_or(u32::MAX);
    let mut truth = Grid::new(width, height, Truth::Occupied);
    let mut crossings: Vec<f64> = Vec::new();
    for row in 0..height {
        let yc = frame.origin.y + (f64::from(row) + 0.5) * frame.resolution;
        crossings.clear();
        for (idx, a) in verts.iter().enumerate() {
            let b = verts[(idx + 1) % verts.len()];
            // Half-open rule: an edge counts if it straddles the line, so shared vertices
            // are counted once and horizontal edges never.
            if (a.y > yc) != (b.y > yc) {
                crossings.push(a.x + (yc - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        crossings.sort_by(f64::total_cmp);
        for pair in crossings.chunks_exact(2) {
            // Cells whose centre x lies in [pair[0], pair[1]).
            let first = (frame.col(pair[0]) - 0.5).ceil().max(0.0) as u32;
            let end = ((frame.col(pair[1]) - 0.5).ceil().max(0.0) as u32).min(width);
            for col in first..end {
                truth[Cell::new(col as i32, row as i32)] = Truth::Free;
            }
        }
    }
    truth
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(side: f64) -> Vec<Point> {
        [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)]
            .iter()
            .map(|&(x, y)| Point { x, y })
            .collect()
    }

    #[test]
    fn a_square_fills_exactly_its_cells() {
        let verts = square(1.0);
        let frame = Frame::around(&verts, 0.1);
        assert_eq!((frame.width, frame.height), (12, 12));
        let truth = rasterise(&verts, &frame);
        let n_free = truth.cells().iter().filter(|&&t| t == Truth::Free).count();
        assert_eq!(n_free, 100);
        assert_eq!(truth[Cell::new(0, 0)], Truth::Occupied);
        assert_eq!(truth[Cell::new(1, 1)], Truth::Free);
        assert_eq!(truth[Cell::new(10, 10)], Truth::Free);
        assert_eq!(truth[Cell::new(11, 11)], Truth::Occupied);
    }

    #[test]
    fn a_slit_in_the_polygon_becomes_a_wall() {
        // A 2 m x 1 m rectangle with a 0.2 m wide slit cut from the top down to y = 0.8.
        let verts: Vec<Point> = [
            (0.0, 0.0),
            (0.9, 0.0),
            (0.9, 0.8),
            (1.1, 0.8),
            (1.1, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (0.0, 1.0),
        ]
        .iter()
        .map(|&(x, y)| Point { x, y })
        .collect();
        let frame = Frame::around(&verts, 0.1);
        let truth = rasterise(&verts, &frame);
        // Column 10 has its centre at x = 0.95 m (after the 1-cell pad), inside the slit.
        assert_eq!(truth[Cell::new(10, 3)], Truth::Occupied);
        assert_eq!(truth[Cell::new(10, 10)], Truth::Free);
        assert_eq!(truth[Cell::new(8, 3)], Truth::Free);
    }

    #[test]
    fn room_boxes_are_clipped_to_the_frame() {
        let verts = square(1.0);
        let frame = Frame::around(&verts, 0.1);
        let room = frame
            .room(
                "Bedroom".into(),
                Point { x: -5.0, y: 0.0 },
                Point { x: 0.45, y: 0.45 },
            )
            .expect("overlaps the frame");
        assert_eq!(room.min, Cell::new(0, 1));
        assert_eq!(room.max, Cell::new(5, 5));
        assert!(
            frame
                .room(
                    "x".into(),
                    Point { x: 9.0, y: 9.0 },
                    Point { x: 10.0, y: 10.0 }
                )
                .is_none()
        );
    }
}
