//! Maps: one loader and one spec syntax for generated floor plans, ROS map_server maps and
//! HouseExpo JSON floor plans.
//!
//! A map spec is either a generator spec such as `gen:office:seed=7` (optional
//! `size=WxH`, `resolution=0.05` and realism knobs such as `clutter=0.3`, see [`Knob`]) or a
//! path to a ROS map yaml or a HouseExpo json, optionally
//! followed by `:resolution=R` / `:margin=M` options. [`load`] turns any spec into a
//! [`WorldMap`]; [`MapSpec`] parses and prints specs without loading them.
//!
//! Invariants of every map returned by [`load`]:
//! - the outer ring of cells is occupied, so rays and robots never leave the grid;
//! - [`WorldMap::reachable`] is the largest 4-connected component of free cells and has at
//!   least one cell. Because diagonal moves never cut corners (see
//!   [`crate::grid::step_allowed`]), 4-connectivity is exactly the connectivity robots have.
//!   Free cells outside that component stay [`Truth::Free`] in [`WorldMap::truth`] (a sensor
//!   ray passes through them) but are never reachable and are not counted in coverage.
//!   Generated maps have no such cells: the generator fills them.
//!
//! File maps are cropped to the bounding box of their reachable free space plus a margin of
//! wall cells, and can be resampled (conservatively: walls never vanish, see [`resample`]).

mod raster;
mod spec;

pub(crate) mod houseexpo;
pub(crate) mod ros;

pub mod generator;

#[cfg(test)]
mod tests;

pub use generator::{Family, FamilyInfo, Knob, Realism, families};
pub use raster::resample;
pub use spec::{
    DEFAULT_MARGIN_CELLS, DEFAULT_RESOLUTION_M, DEFAULT_SEED, FileFormat, FileSpec, GenSpec,
    MapSpec,
};

use crate::grid::{Cell, Grid, N4, Truth, TruthGrid};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// The map a run explores when no `--map` is given: an office of about 200x200 cells at 0.05 m.
pub const DEFAULT_MAP_SPEC: &str = "gen:office:seed=1";

/// The largest number of cells a loaded or resampled map may have (4096 x 4096); larger
/// requests fail with [`MapError::TooLarge`] before anything is allocated.
pub const MAX_MAP_CELLS: u64 = 4096 * 4096;

/// A named axis-aligned room, in cells (inclusive corners).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Room kind or name (for example `office`, `corridor`, `Bedroom`).
    pub name: String,
    /// Top-left cell (inclusive).
    pub min: Cell,
    /// Bottom-right cell (inclusive).
    pub max: Cell,
}

impl Room {
    /// True if `c` lies inside the room's rectangle.
    pub fn contains(&self, c: Cell) -> bool {
        c.x >= self.min.x && c.x <= self.max.x && c.y >= self.min.y && c.y <= self.max.y
    }

    /// Number of cells of the room's rectangle.
    pub fn area_cells(&self) -> u64 {
        let w = u64::try_from(self.max.x - self.min.x + 1).unwrap_or(0);
        let h = u64::try_from(self.max.y - self.min.y + 1).unwrap_or(0);
        w * h
    }
}

/// A loaded world: ground truth plus everything derived from it once.
#[derive(Debug, Clone)]
pub struct WorldMap {
    /// Human-readable name (the spec for generated maps, the file stem for files).
    pub name: String,
    /// Ground-truth occupancy.
    pub truth: TruthGrid,
    /// Metres per cell.
    pub resolution: f64,
    /// Rooms, if the source knows them (generator, HouseExpo); empty otherwise.
    pub rooms: Vec<Room>,
    /// Free cells of the explorable component (the largest 4-connected free component);
    /// robots start there and coverage counts only these.
    pub reachable: Grid<bool>,
    /// Number of `true` cells in `reachable`.
    pub n_reachable: usize,
}

impl WorldMap {
    /// Wraps a ground-truth grid, computing the reachable component.
    ///
    /// The grid is taken as is: unlike [`load`], this does not add a wall border, so callers
    /// building maps by hand (tests) keep exactly the grid they wrote.
    pub fn from_truth(
        name: impl Into<String>,
        truth: TruthGrid,
        resolution: f64,
        rooms: Vec<Room>,
    ) -> Result<WorldMap, MapError> {
        let name = name.into();
        let reachable = largest_free_component(&truth);
        let n_reachable = reachable.cells().iter().filter(|&&r| r).count();
        if n_reachable == 0 {
            return Err(MapError::NoFreeCell { name });
        }
        Ok(WorldMap {
            name,
            truth,
            resolution,
            rooms,
            reachable,
            n_reachable,
        })
    }

    /// Builds a map from ASCII art, one row per line: `#` is a wall, `.` (or a space) is
    /// free. Leading and trailing blank lines are ignored; rows shorter than the longest
    /// row are padded with walls. Meant for tests.
    pub fn from_ascii(text: &str, resolution: f64) -> Result<WorldMap, MapError> {
        let rows: Vec<&str> = text
            .lines()
            .map(str::trim_end)
            .skip_while(|l| l.is_empty())
            .collect();
        let n_rows = rows
            .iter()
            .rposition(|l| !l.is_empty())
            .map_or(0, |i| i + 1);
        let rows = &rows[..n_rows];
        let width = rows.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let mut truth = Grid::new(
            u32::try_from(width).unwrap_or(u32::MAX),
            u32::try_from(rows.len()).unwrap_or(u32::MAX),
            Truth::Occupied,
        );
        for (y, line) in rows.iter().enumerate() {
            for (x, ch) in line.chars().enumerate() {
                if ch == '.' || ch == ' ' {
                    truth.set(Cell::new(x as i32, y as i32), Truth::Free);
                }
            }
        }
        WorldMap::from_truth("ascii", truth, resolution, Vec::new())
    }

    /// Width in cells.
    pub fn width(&self) -> u32 {
        self.truth.width()
    }

    /// Height in cells.
    pub fn height(&self) -> u32 {
        self.truth.height()
    }

    /// Width and height in metres.
    pub fn size_metres(&self) -> (f64, f64) {
        (
            f64::from(self.width()) * self.resolution,
            f64::from(self.height()) * self.resolution,
        )
    }

    /// Number of free cells in the ground truth, reachable or not.
    pub fn n_free(&self) -> usize {
        self.truth
            .cells()
            .iter()
            .filter(|&&t| t == Truth::Free)
            .count()
    }

    /// True if `c` is inside the grid and in the reachable component.
    pub fn is_reachable(&self, c: Cell) -> bool {
        self.reachable.get(c).unwrap_or(false)
    }
}

/// Why a map spec could not be parsed or a map could not be loaded.
///
/// Messages name the spec or the file and the problem; the underlying I/O, yaml, json or
/// image error, where there is one, is the error's `source`.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum MapError {
    /// The spec string is malformed (empty, empty family, an option without `=`, a
    /// repeated option).
    #[error("map spec `{spec}`: {reason}")]
    InvalidSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A `gen:` spec names a generator family that does not exist.
    #[error("map spec `{spec}`: unknown generator family `{family}` (known: {known})")]
    UnknownFamily {
        /// The spec as given.
        spec: String,
        /// The family name found in the spec.
        family: String,
        /// The known family names, comma-separated.
        known: String,
    },
    /// An option key is not valid for this kind of spec.
    #[error("map spec `{spec}`: unknown option `{key}` (valid here: {valid})")]
    UnknownOption {
        /// The spec as given.
        spec: String,
        /// The unknown key.
        key: String,
        /// The keys valid for this kind of spec, comma-separated.
        valid: String,
    },
    /// An option value is not a number or is out of range.
    #[error("map spec `{spec}`: bad value `{value}` for `{key}`: {reason}")]
    BadOption {
        /// The spec as given.
        spec: String,
        /// The option key.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong with the value.
        reason: String,
    },
    /// The path does not end in a supported extension (`.yaml`/`.yml` or `.json`).
    #[error(
        "{path}: unsupported map format (expected a ROS map `.yaml` or a HouseExpo `.json`, \
         or a `gen:FAMILY` spec)"
    )]
    UnsupportedFormat {
        /// The map path.
        path: PathBuf,
    },
    /// A map file could not be read (missing, a directory, no permission).
    #[error("{path}: cannot read map file")]
    Read {
        /// The file that could not be read.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: Arc<std::io::Error>,
    },
    /// A ROS map yaml is not valid yaml or a key has the wrong type.
    #[error("{path}: malformed map yaml")]
    Yaml {
        /// The yaml file.
        path: PathBuf,
        /// The yaml parser's error.
        #[source]
        source: Arc<serde_yaml_ng::Error>,
    },
    /// A HouseExpo file is not valid json.
    #[error("{path}: malformed HouseExpo json")]
    Json {
        /// The json file.
        path: PathBuf,
        /// The json parser's error.
        #[source]
        source: Arc<serde_json::Error>,
    },
    /// A required key is missing from a map file.
    #[error("{path}: missing required key `{key}`")]
    MissingKey {
        /// The map file.
        path: PathBuf,
        /// The missing key.
        key: &'static str,
    },
    /// A key of a map file has a value that is out of range or of the wrong shape.
    #[error("{path}: invalid `{key}`: {reason}")]
    InvalidValue {
        /// The map file.
        path: PathBuf,
        /// The offending key.
        key: &'static str,
        /// What is wrong with the value.
        reason: String,
    },
    /// The image a ROS map yaml refers to does not exist.
    #[error("{path}: map image {image} not found")]
    ImageNotFound {
        /// The yaml file.
        path: PathBuf,
        /// The image path, resolved against the yaml's folder.
        image: PathBuf,
    },
    /// The image a ROS map yaml refers to cannot be decoded.
    #[error("{image}: cannot decode map image (referenced by {path})")]
    ImageDecode {
        /// The yaml file.
        path: PathBuf,
        /// The image file.
        image: PathBuf,
        /// The decoder's error.
        #[source]
        source: Arc<image::ImageError>,
    },
    /// A HouseExpo polygon is unusable (fewer than 3 vertices, a vertex that is not a pair
    /// of finite numbers).
    #[error("{path}: invalid free-space polygon `verts`: {reason}")]
    InvalidPolygon {
        /// The json file.
        path: PathBuf,
        /// What is wrong with the polygon.
        reason: String,
    },
    /// The map has no free cell at all (after thresholds, rasterisation or resampling).
    #[error("{name}: map has no free cell")]
    NoFreeCell {
        /// The map's file or spec.
        name: String,
    },
    /// The map would have more than [`MAX_MAP_CELLS`] cells.
    #[error("{name}: map of {width}x{height} cells exceeds the limit of {max_cells} cells")]
    TooLarge {
        /// The map's file or spec.
        name: String,
        /// Requested width in cells.
        width: u64,
        /// Requested height in cells.
        height: u64,
        /// The limit, [`MAX_MAP_CELLS`].
        max_cells: u64,
    },
}

impl MapSpec {
    /// Loads the map this spec describes (the loaders sit beside the spec syntax, not
    /// under it: `spec` knows no file format's reader).
    pub fn load(&self) -> Result<WorldMap, MapError> {
        match self {
            MapSpec::Generated(g) => generator::generate(g),
            MapSpec::File(f) => match f.format {
                FileFormat::RosYaml => ros::load(f),
                FileFormat::HouseExpoJson => houseexpo::load(f),
            },
        }
    }
}

/// Loads the map described by `spec` (see the module docs for the syntax).
pub fn load(spec: &str) -> Result<WorldMap, MapError> {
    MapSpec::parse(spec)?.load()
}

/// The free cells 4-connected to `start` (including `start`); all `false` if `start` is
/// outside the grid or not free.
pub fn reachable_from(truth: &TruthGrid, start: Cell) -> Grid<bool> {
    let mut seen = Grid::new(truth.width(), truth.height(), false);
    if truth.get(start) == Some(Truth::Free) {
        flood_fill(truth, start, &mut seen);
    }
    seen
}

/// The largest 4-connected component of free cells; ties go to the component whose first
/// cell comes first in row-major order. All `false` if there is no free cell.
pub fn largest_free_component(truth: &TruthGrid) -> Grid<bool> {
    let (w, cells) = (truth.width() as usize, truth.cells());
    let mut labels = vec![0u32; cells.len()];
    let (mut best_label, mut best_size, mut next_label) = (0, 0, 1);
    let mut stack: Vec<usize> = Vec::new();
    for first in 0..cells.len() {
        if cells[first] != Truth::Free || labels[first] != 0 {
            continue;
        }
        let label = next_label;
        next_label += 1;
        labels[first] = label;
        stack.push(first);
        let mut size = 0usize;
        while let Some(idx) = stack.pop() {
            size += 1;
            let x = idx % w;
            let left = (x > 0).then(|| idx - 1);
            let right = (x + 1 < w).then_some(idx + 1);
            let up = idx.checked_sub(w);
            let down = Some(idx + w).filter(|&n| n < cells.len());
            for n in [left, right, up, down].into_iter().flatten() {
                if cells[n] == Truth::Free && labels[n] == 0 {
                    labels[n] = label;
                    stack.push(n);
                }
            }
        }
        if size > best_size {
            best_size = size;
            best_label = label;
        }
    }
    let reachable = labels
        .iter()
        .map(|&l| best_label != 0 && l == best_label)
        .collect();
    Grid::from_vec(truth.width(), truth.height(), reachable)
        .unwrap_or_else(|| Grid::new(truth.width(), truth.height(), false))
}

/// Marks every free cell 4-connected to `start` in `seen`; `start` must be free.
fn flood_fill(truth: &TruthGrid, start: Cell, seen: &mut Grid<bool>) {
    let mut stack = vec![start];
    seen[start] = true;
    while let Some(c) = stack.pop() {
        for (dx, dy) in N4 {
            let n = c.offset(dx, dy);
            if truth.get(n) == Some(Truth::Free) && !seen[n] {
                seen[n] = true;
                stack.push(n);
            }
        }
    }
}

/// True if every cell of the outermost ring of `truth` is occupied.
pub fn border_is_occupied(truth: &TruthGrid) -> bool {
    let (w, h) = (truth.width() as i32, truth.height() as i32);
    let top_bottom = (0..w).all(|x| {
        truth.get(Cell::new(x, 0)) != Some(Truth::Free)
            && truth.get(Cell::new(x, h - 1)) != Some(Truth::Free)
    });
    let left_right = (0..h).all(|y| {
        truth.get(Cell::new(0, y)) != Some(Truth::Free)
            && truth.get(Cell::new(w - 1, y)) != Some(Truth::Free)
    });
    top_bottom && left_right
}
