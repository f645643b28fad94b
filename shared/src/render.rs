//! Rendering maps to images: ground truth, belief maps, robot paths and markers.
//!
//! Everything here is a pure function on an [`RgbImage`] except [`save_png`]. A cell is a
//! `scale` x `scale` square of pixels with cell `(0, 0)` at the top-left, so the image is the
//! grid as it is stored (rows grow downwards). Callers that pass `scale = 0` to a renderer get
//! an automatic scale; they should call [`resolve_scale`] themselves to learn it and pass the
//! resolved value to the drawing helpers.

use crate::grid::{Belief, BeliefGrid, Cell, Truth};
use crate::map::WorldMap;
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// The image width [`resolve_scale`] aims for when asked to choose (pixels).
pub const TARGET_IMAGE_PX: u32 = 800;

/// Free (reachable) cells.
pub const FREE_COLOUR: Rgb<u8> = Rgb([255, 255, 255]);
/// Walls and other obstacles.
pub const WALL_COLOUR: Rgb<u8> = Rgb([0, 0, 0]);
/// Free cells that are not reachable from the explorable component.
pub const UNREACHABLE_COLOUR: Rgb<u8> = Rgb([205, 205, 205]);
/// Unknown cells of a belief map.
pub const UNKNOWN_COLOUR: Rgb<u8> = Rgb([128, 128, 128]);

/// Marker radius in cells; markers are at least [`MIN_MARKER_RADIUS_PX`] pixels wide.
const MARKER_RADIUS_CELLS: u32 = 2;
/// A path's half-width is the scale divided by this, so paths are about a third of a
/// cell wide.
const PATH_HALF_WIDTH_DIVISOR: u32 = 6;
/// Smallest marker radius (pixels).
const MIN_MARKER_RADIUS_PX: u32 = 3;

/// Distinct robot colours (a colour-blind-friendly qualitative palette); robot `i` gets
/// entry `i % len`.
const ROBOT_PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// Why an image could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// Encoding or writing the PNG failed.
    #[error("{path}: cannot write PNG")]
    Write {
        /// The output file.
        path: PathBuf,
        /// The encoder's or the file system's error.
        #[source]
        source: image::ImageError,
    },
}

/// The pixels per cell to use: `requested` if it is at least 1, otherwise the integer scale
/// that brings the longer side closest to [`TARGET_IMAGE_PX`] (at least 1), which keeps
/// images of maps up to 800 cells between about 530 and 1070 pixels.
pub fn resolve_scale(width: u32, height: u32, requested: u32) -> u32 {
    if requested >= 1 {
        return requested;
    }
    let longest = f64::from(width.max(height).max(1));
    (f64::from(TARGET_IMAGE_PX) / longest).round().max(1.0) as u32
}

/// The colour of robot `idx`.
pub fn robot_colour(idx: usize) -> Rgb<u8> {
    Rgb(ROBOT_PALETTE[idx % ROBOT_PALETTE.len()])
}

/// The ground truth: reachable free cells white, walls black, unreachable free cells light
/// grey. `scale` is pixels per cell, 0 for automatic.
pub fn render_truth(map: &WorldMap, scale: u32) -> RgbImage {
    let (w, h) = (map.truth.width(), map.truth.height());
    let scale = resolve_scale(w, h, scale);
    paint_cells(w, h, scale, |c| match map.truth[c] {
        Truth::Occupied => WALL_COLOUR,
        Truth::Free if map.reachable[c] => FREE_COLOUR,
        Truth::Free => UNREACHABLE_COLOUR,
    })
}

/// A belief map: free white, occupied black, unknown grey. `scale` is pixels per cell, 0 for
/// automatic.
pub fn render_belief(belief: &BeliefGrid, scale: u32) -> RgbImage {
    let (w, h) = (belief.width(), belief.height());
    let scale = resolve_scale(w, h, scale);
    paint_cells(w, h, scale, |c| match belief[c] {
        Belief::Free => FREE_COLOUR,
        Belief::Occupied => WALL_COLOUR,
        Belief::Unknown => UNKNOWN_COLOUR,
    })
}

/// Draws the polyline through the centres of `cells` (a robot path), one pixel wide at
/// scale 1 and about a third of a cell wide above. `scale` must be the resolved scale the
/// image was rendered with. Pixels outside the image are skipped.
pub fn draw_path(img: &mut RgbImage, cells: &[Cell], scale: u32, colour: Rgb<u8>) {
    let scale = scale.max(1);
    let half_width = i64::from(scale / PATH_HALF_WIDTH_DIVISOR);
    let centre = |c: Cell| {
        let s = i64::from(scale);
        (i64::from(c.x) * s + s / 2, i64::from(c.y) * s + s / 2)
    };
    match cells {
        [] => {}
        [only] => {
            let (x, y) = centre(*only);
            put_square(img, x, y, half_width, colour);
        }
        _ => {
            for pair in cells.windows(2) {
                let (from, to) = (centre(pair[0]), centre(pair[1]));
                for (x, y) in line_pixels(from, to) {
                    put_square(img, x, y, half_width, colour);
                }
            }
        }
    }
}

/// Draws a filled disc centred on `cell` (a robot or a target). `scale` must be the
/// resolved scale the image was rendered with.
pub fn draw_marker(img: &mut RgbImage, cell: Cell, scale: u32, colour: Rgb<u8>) {
    let scale = scale.max(1);
    let radius = i64::from((MARKER_RADIUS_CELLS * scale).max(MIN_MARKER_RADIUS_PX));
    let s = i64::from(scale);
    let (cx, cy) = (i64::from(cell.x) * s + s / 2, i64::from(cell.y) * s + s / 2);
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            if dx * dx + dy * dy <= radius * radius {
                put_pixel(img, cx + dx, cy + dy, colour);
            }
        }
    }
}

/// Draws a hollow square centred on `cell` (a robot's start). `scale` must be the
/// resolved scale the image was rendered with.
pub fn draw_start(img: &mut RgbImage, cell: Cell, scale: u32, colour: Rgb<u8>) {
    let scale = scale.max(1);
    let half = i64::from((MARKER_RADIUS_CELLS * scale).max(MIN_MARKER_RADIUS_PX));
    let s = i64::from(scale);
    let (cx, cy) = (i64::from(cell.x) * s + s / 2, i64::from(cell.y) * s + s / 2);
    for d in -half..=half {
        for t in [-half, -half + 1, half - 1, half] {
            put_pixel(img, cx + d, cy + t, colour);
            put_pixel(img, cx + t, cy + d, colour);
        }
    }
}

/// Writes `img` as a PNG file.
pub fn save_png(img: &RgbImage, path: &Path) -> Result<(), RenderError> {
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| RenderError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// An image of `w` x `h` cells of `scale` pixels, each painted `colour_of(cell)`. Each row
/// of cells is painted into its first pixel row, which is then copied `scale - 1` times.
fn paint_cells(w: u32, h: u32, scale: u32, colour_of: impl Fn(Cell) -> Rgb<u8>) -> RgbImage {
    let mut img = RgbImage::new(w * scale, h * scale);
    let cell_bytes = 3 * scale as usize;
    let row_bytes = w as usize * cell_bytes;
    if row_bytes == 0 {
        return img;
    }
    let pixels: &mut [u8] = &mut img;
    for (y, band) in pixels
        .chunks_exact_mut(row_bytes * scale as usize)
        .enumerate()
    {
        let (first, rest) = band.split_at_mut(row_bytes);
        for (x, cell) in first.chunks_exact_mut(cell_bytes).enumerate() {
            let Rgb(colour) = colour_of(Cell::new(x as i32, y as i32));
            for px in cell.chunks_exact_mut(3) {
                px.copy_from_slice(&colour);
            }
        }
        for row in rest.chunks_exact_mut(row_bytes) {
            row.copy_from_slice(first);
        }
    }
    img
}

/// The pixels of the segment `from`-`to` (Bresenham, both ends included).
fn line_pixels(from: (i64, i64), to: (i64, i64)) -> Vec<(i64, i64)> {
    let (mut x, mut y) = from;
    let dx = (to.0 - x).abs();
    let dy = -(to.1 - y).abs();
    let step_x = if x < to.0 { 1 } else { -1 };
    let step_y = if y < to.1 { 1 } else { -1 };
    let mut err = dx + dy;
    let mut out = Vec::with_capacity((dx - dy + 1) as usize);
    loop {
        out.push((x, y));
        if (x, y) == to {
            return out;
        }
        let doubled = 2 * err;
        if doubled >= dy {
            err += dy;
            x += step_x;
        }
        if doubled <= dx {
            err += dx;
            y += step_y;
        }
    }
}

/// Paints the square of half-width `half` around `(x, y)`.
fn put_square(img: &mut RgbImage, x: i64, y: i64, half: i64, colour: Rgb<u8>) {
    for dy in -half..=half {
        for dx in -half..=half {
            put_pixel(img, x + dx, y + dy, colour);
        }
    }
}

/// Paints one pixel if it lies inside the image.
fn put_pixel(img: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    fn small_map() -> WorldMap {
        WorldMap::from_ascii(
            "
######
#..#.#
#..###
######",
            0.05,
        )
        .expect("free cells")
    }

    #[test]
    fn truth_colours_walls_free_and_unreachable() {
        let img = render_truth(&small_map(), 2);
        assert_eq!((img.width(), img.height()), (12, 8));
        assert_eq!(*img.get_pixel(0, 0), WALL_COLOUR);
        assert_eq!(*img.get_pixel(3, 3), FREE_COLOUR);
        assert_eq!(*img.get_pixel(9, 3), UNREACHABLE_COLOUR);
    }

    #[test]
    fn belief_colours_the_three_states() {
        let mut belief = Grid::new(3, 1, Belief::Unknown);
        belief[Cell::new(1, 0)] = Belief::Free;
        belief[Cell::new(2, 0)] = Belief::Occupied;
        let img = render_belief(&belief, 1);
        assert_eq!(*img.get_pixel(0, 0), UNKNOWN_COLOUR);
        assert_eq!(*img.get_pixel(1, 0), FREE_COLOUR);
        assert_eq!(*img.get_pixel(2, 0), WALL_COLOUR);
    }

    proptest::proptest! {
        /// Every pixel of a rendered belief has the colour of the cell it lies in, whatever
        /// the grid's sides and the scale (each cell row is painted once and copied).
        #[test]
        fn every_pixel_has_the_colour_of_its_cell(
            width in 1u32..12,
            height in 1u32..12,
            scale in 1u32..6,
            states in proptest::collection::vec(0u8..3, 144),
        ) {
            let mut belief = Grid::new(width, height, Belief::Unknown);
            for y in 0..height {
                for x in 0..width {
                    belief[Cell::new(x as i32, y as i32)] = match states[(y * 12 + x) as usize] {
                        0 => Belief::Unknown,
                        1 => Belief::Free,
                        _ => Belief::Occupied,
                    };
                }
            }
            let img = render_belief(&belief, scale);
            proptest::prop_assert_eq!((img.width(), img.height()), (width * scale, height * scale));
            for (px, py, &pixel) in img.enumerate_pixels() {
                let expected = match belief[Cell::new((px / scale) as i32, (py / scale) as i32)] {
                    Belief::Unknown => UNKNOWN_COLOUR,
                    Belief::Free => FREE_COLOUR,
                    Belief::Occupied => WALL_COLOUR,
                };
                proptest::prop_assert_eq!(pixel, expected, "pixel ({}, {})", px, py);
            }
        }
    }

    #[test]
    fn automatic_scale_aims_for_about_800_pixels() {
        assert_eq!(resolve_scale(200, 200, 0), 4);
        assert_eq!(resolve_scale(480, 200, 0), 2);
        assert_eq!(resolve_scale(100, 60, 0), 8);
        assert_eq!(resolve_scale(1113, 972, 0), 1);
        assert_eq!(resolve_scale(200, 200, 3), 3);
    }

    #[test]
    fn paths_and_markers_paint_their_colour() {
        let mut img = RgbImage::new(40, 40);
        let red = robot_colour(3);
        draw_path(&mut img, &[Cell::new(0, 0), Cell::new(9, 0)], 4, red);
        assert_eq!(*img.get_pixel(2, 2), red);
        assert_eq!(*img.get_pixel(38, 2), red);
        assert_eq!(*img.get_pixel(20, 20), Rgb([0, 0, 0]));
        let blue = robot_colour(0);
        draw_marker(&mut img, Cell::new(5, 5), 4, blue);
        assert_eq!(*img.get_pixel(22, 22), blue);
        // Off-image parts are clipped rather than panicking.
        draw_marker(&mut img, Cell::new(-1, 12), 4, blue);
        draw_path(&mut img, &[Cell::new(-5, -5), Cell::new(20, 20)], 4, red);
    }

    #[test]
    fn line_pixels_include_both_ends() {
        let px = line_pixels((0, 0), (3, 1));
        assert_eq!(px.first(), Some(&(0, 0)));
        assert_eq!(px.last(), Some(&(3, 1)));
        assert_eq!(px.len(), 4);
    }

    #[test]
    fn robot_colours_are_distinct_and_cycle() {
        let colours: Vec<_> = (0..ROBOT_PALETTE.len()).map(robot_colour).collect();
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(robot_colour(ROBOT_PALETTE.len()), robot_colour(0));
    }
}
