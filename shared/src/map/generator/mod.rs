//! Procedural indoor floor plans, seeded and deterministic: the same spec always gives the
//! bit-identical grid (the only randomness is a `ChaCha8Rng` seeded with the spec's seed).
//!
//! Families (see [`families`]): `office` (corridor spine and branches, offices, meeting
//! rooms, open plan), `house` (rooms packed by recursive subdivision, doors between
//! neighbours) and `hospital` (double-loaded corridor wings, identical patient rooms, halls,
//! a lobby).
//!
//! Every plan is rectangles of free space separated by walls: interior walls 0.12 m (at
//! least 2 cells), outer walls 0.2 m (at least 3 cells), doors 0.8-1.2 m (at least 3 cells).
//! After the doors are cut, free cells outside the largest 4-connected component are filled
//! (and their rooms dropped), so every free cell of a generated map is reachable.
//!
//! Realism knobs (see [`Knob`]; each an intensity in [0, 1], default 0) make plans look more
//! like real SLAM maps. Three change the structure before the plan is built
//! (`corridors`: longer corridors and long thin wings; `outline`: L, T or U outlines and cut
//! corners; the big hall of `pillars`), and all invariants above hold for them. Three add
//! obstacles after sealing (pillar grids, clutter, ragged walls): these only turn free cells
//! occupied, may be one cell thin (speckles), keep clear of every door and opening, and never
//! disconnect anything, so every free cell stays reachable, but a room's rectangle may then
//! contain occupied cells. Knobs draw from their own random streams: with every knob at 0 the
//! grid is bit-identical to the knob-free generator's.
//!
//! What `resolution` means here: `size` is always in cells, and the layout is built in
//! metres. Rooms, corridors, walls and doors keep their metric sizes, so at a finer
//! resolution the same number of cells holds a smaller building (fewer rooms), and at a
//! coarser one a bigger building; the cell minimums above hold at every resolution.

mod corridors;
mod hospital;
mod house;
mod knobs;
mod obstacles;
mod office;
mod plan;
mod shape;

#[cfg(test)]
mod tests;

pub use knobs::{Knob, Realism};

use super::{MapError, WorldMap, largest_free_component};
use crate::grid::{Truth, TruthGrid};
use plan::{Plan, Space};

/// Smallest generated side, in cells.
pub const MIN_SIZE_CELLS: u32 = 100;
/// Largest generated side, in cells.
pub const MAX_SIZE_CELLS: u32 = 1000;
/// Finest supported generator resolution, metres per cell.
pub const MIN_RESOLUTION_M: f64 = 0.02;
/// Coarsest supported generator resolution, metres per cell.
pub const MAX_RESOLUTION_M: f64 = 0.2;

/// Default generator seed.
pub const DEFAULT_SEED: u64 = 1;

/// Default resolution of generated and HouseExpo maps, metres per cell.
pub const DEFAULT_RESOLUTION_M: f64 = 0.05;

/// A generator spec with every option resolved to its value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GenSpec {
    /// The floor-plan family.
    pub family: Family,
    /// RNG seed; the same spec always gives the same grid.
    pub seed: u64,
    /// Width in cells (100..=1000).
    pub width: u32,
    /// Height in cells (100..=1000).
    pub height: u32,
    /// Metres per cell (see the module docs for how it shapes the layout).
    pub resolution: f64,
    /// Realism knobs, all 0 unless the spec sets them.
    pub realism: Realism,
}

impl GenSpec {
    /// The spec of `family` with every option at its default.
    pub fn new(family: Family) -> GenSpec {
        let info = family.info();
        GenSpec {
            family,
            seed: DEFAULT_SEED,
            width: info.default_width,
            height: info.default_height,
            resolution: DEFAULT_RESOLUTION_M,
            realism: Realism::default(),
        }
    }
}

/// A floor-plan family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// Office floor: corridors, offices, meeting rooms, open plan.
    Office,
    /// House: living room, kitchen, bedrooms, bathrooms, halls.
    House,
    /// Hospital: corridor wings lined with patient rooms, halls, lobby.
    Hospital,
}

/// What `dme maps list` shows about a family.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FamilyInfo {
    /// The family.
    pub family: Family,
    /// Name used in specs (`gen:NAME`).
    pub name: &'static str,
    /// One-line description.
    pub description: &'static str,
    /// Default width in cells.
    pub default_width: u32,
    /// Default height in cells.
    pub default_height: u32,
}

impl FamilyInfo {
    /// An example spec with the default size and seed 1.
    pub fn example_spec(&self) -> String {
        format!("gen:{}:seed=1", self.name)
    }
}

/// All families, in the order `dme maps list` shows them.
static FAMILIES: [FamilyInfo; 3] = [
    FamilyInfo {
        family: Family::Office,
        name: "office",
        description: "office floor: corridor spine and branches, offices of several widths, \
                      meeting rooms, some open plan",
        default_width: 200,
        default_height: 200,
    },
    FamilyInfo {
        family: Family::House,
        name: "house",
        description: "house: living room, kitchen, bedrooms, bathroom and halls packed by \
                      recursive subdivision, doors between neighbouring rooms",
        default_width: 200,
        default_height: 200,
    },
    FamilyInfo {
        family: Family::Hospital,
        name: "hospital",
        description: "hospital wing: long double-loaded corridor lined with identical patient \
                      rooms, a few larger halls, a lobby",
        default_width: 480,
        default_height: 200,
    },
];

/// Every generator family with its description and default size.
pub fn families() -> &'static [FamilyInfo] {
    &FAMILIES
}

impl Family {
    /// The name used in specs.
    pub fn name(self) -> &'static str {
        self.info().name
    }

    /// The family's description and default size.
    pub fn info(self) -> &'static FamilyInfo {
        match self {
            Family::Office => &FAMILIES[0],
            Family::House => &FAMILIES[1],
            Family::Hospital => &FAMILIES[2],
        }
    }

    /// The family called `name` (case-sensitive), if any.
    pub fn from_name(name: &str) -> Option<Family> {
        FAMILIES.iter().find(|f| f.name == name).map(|f| f.family)
    }
}

/// Generates the floor plan of `spec`.
pub fn generate(spec: &GenSpec) -> Result<WorldMap, MapError> {
    let (mut truth, spaces, mut knobs) = lay_out(spec);
    obstacles::add(
        &mut truth,
        &spaces,
        &spec.realism,
        &mut knobs,
        spec.resolution,
    );
    let rooms = spaces.iter().map(Space::room).collect();
    WorldMap::from_truth(spec.to_string(), truth, spec.resolution, rooms)
}

/// The built and sealed plan of `spec` before any obstacle knob: the grid, the spaces left
/// after sealing, and the knobs' random streams.
fn lay_out(spec: &GenSpec) -> (TruthGrid, Vec<Space>, knobs::KnobRngs) {
    let (plan, doors) = plan_for(spec);
    let (mut truth, mut spaces, knobs) = plan.build(doors);
    seal_unreachable(&mut truth, &mut spaces);
    (truth, spaces, knobs)
}

/// The plan of `spec` with every structural knob applied, ready to build, and its family's
/// door rules.
fn plan_for(spec: &GenSpec) -> (Plan, plan::DoorRules) {
    let mut plan = Plan::new(spec);
    shape::narrow_to_wing(&mut plan, spec.family);
    let doors = match spec.family {
        Family::Office => {
            office::lay_out(&mut plan);
            office::DOORS
        }
        Family::House => {
            house::lay_out(&mut plan);
            house::DOORS
        }
        Family::Hospital => {
            hospital::lay_out(&mut plan);
            hospital::DOORS
        }
    };
    shape::big_hall(&mut plan);
    shape::cut_outline(&mut plan);
    (plan, doors)
}

/// Fills free cells outside the largest free component and drops spaces left without free
/// cells, so that every free cell is reachable.
fn seal_unreachable(truth: &mut TruthGrid, spaces: &mut Vec<Space>) {
    let reachable = largest_free_component(truth);
    for (idx, cell) in truth.cells_mut().iter_mut().enumerate() {
        if !reachable[idx] {
            *cell = Truth::Occupied;
        }
    }
    // Spaces are solid rectangles of free space, so checking one corner suffices.
    spaces.retain(|space| reachable.get(space.room().min).unwrap_or(false));
}
