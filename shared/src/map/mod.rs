//! Maps: one loader and one spec syntax for generated floor plans, ROS map_server maps and
//! HouseExpo JSON floor plans.
//!
//! A map spec is either a generator spec such as `gen:office:seed=7` (optional
//! `size=WxH`, `resolution=0.05`) or a path to a ROS map yaml or a HouseExpo json, optionally
//! followed by `:resolution=R` / `:margin=M` options.

use crate::grid::{Cell, Grid, TruthGrid};
use serde::{Deserialize, Serialize};

/// The map a run explores when no `--map` is given: an office of about 200x200 cells at 0.05 m.
pub const DEFAULT_MAP_SPEC: &str = "gen:office:seed=1";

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
