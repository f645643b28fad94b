//! Observation encoding for the learned policies: what a robot's actor sees, computed from
//! the robot's own belief map, its reachable frontier cells with their path costs, and what
//! it heard from teammates (never ground truth). This module takes plain data; the learned
//! policy gathers it from the decision context.
//!
//! Every feature but the global view means the same at every map size: distances are in
//! sensor ranges `R` (cells, like the sensor), counts are of cells within a fixed number of
//! sensor ranges, and nothing is divided by the map side (see docs/maddpg.md, "Observation").
//!
//! **Frame** (DME-DRL), shape `(C, S, V * S)`: `V` views side by side, `f32` in `[0, 1]`:
//! - view 0, **global**: the belief map padded to a square of side `L = max(width,
//!   height)` (padding counts as occupied), divided into `S x S` blocks;
//! - view 1, **local** (when `local_window > 0`): the `local_window x local_window` cells
//!   centred on the robot (cells off the map count as occupied), pooled into `S x S`
//!   blocks of `local_window / S` cells: native resolution around the robot at every map
//!   size.
//!
//! Channels, per block: 0 fraction known free, 1 known occupied, 2 unknown, 3 1 in the
//! block holding the robot, 4 (if `mates_channel`) 1 in blocks holding a teammate's last
//! known position.
//!
//! The actor reads the last `K` frames (one per decision, oldest first; missing frames at
//! the start of an episode are all-zero).
//!
//! **Aux vector** (both learned policies), [`AUX_DIM`] values: [`GLOBAL_FEATURES`] team
//! features, then [`SECTOR_FEATURES`] per sector k = 0..8 (see `shared::frontier::sector_of`),
//! each documented at its index constant (`AUX_*`).
//!
//! **Raw vector** (the raw-MADDPG baseline), [`RAW_DIM`] values: the aux vector followed by
//! [`LASER_BEAMS`] ranges: along evenly spaced directions, the distance from the robot to
//! the first cell that is not known free, divided by the sensor range (capped at 1).

use serde::{Deserialize, Serialize};
use shared::frontier::{Frontier, FrontierClusterer, N_SECTORS, sector_of};
use shared::grid::{Belief, BeliefGrid, Cell};

/// Channels of a frame with the teammate channel.
pub const MAX_CHANNELS: usize = 5;
/// Channel: known free fraction.
pub const CH_FREE: usize = 0;
/// Channel: known occupied fraction.
pub const CH_OCCUPIED: usize = 1;
/// Channel: unknown fraction.
pub const CH_UNKNOWN: usize = 2;
/// Channel: the robot itself.
pub const CH_SELF: usize = 3;
/// Channel: teammates' last known positions (absent without `mates_channel`).
pub const CH_MATES: usize = 4;

/// Team features at the start of the aux vector.
pub const GLOBAL_FEATURES: usize = 3;
/// Aux index: `exp(-d / R)` for the Euclidean distance `d` to the nearest teammate's last
/// known position (0 if none is known).
pub const AUX_NEAREST_MATE: usize = 0;
/// Aux index: number of sectors holding a reachable frontier, over 8.
pub const AUX_VALID_SECTORS: usize = 1;
/// Aux index: 1 if any teammate's position is known.
pub const AUX_MATES_KNOWN: usize = 2;

/// Per-sector features in the aux vector.
pub const SECTOR_FEATURES: usize = 11;
/// Sector feature: 1 if the sector holds a reachable frontier cell.
pub const SF_MASK: usize = 0;
/// Sector feature: path cost `c` to its nearest reachable frontier cell (the target),
/// `ln(1 + c / R) / ln(1 + COST_SCALE_RANGES)` capped at 1; 1 without a target.
pub const SF_COST: usize = 1;
/// Sector feature: 1 if the target is the nearest reachable frontier cell of all sectors
/// (nearest frontier's choice).
pub const SF_IS_NEAREST: usize = 2;
/// Sector feature: `1 - exp(-(c - c_min) / R)`, the extra cost over the nearest target;
/// 1 without a target.
pub const SF_EXTRA_COST: usize = 3;
/// Sector feature: `1 - exp(-n / R)` for the `n` cells of the target's frontier cluster.
pub const SF_CLUSTER: usize = 4;
/// Sector feature: `1 - exp(-n / (2 R))` for the `n` reachable frontier cells of the sector
/// within [`GAIN_RADIUS_FACTOR`] sensor ranges of the robot.
pub const SF_LOCAL_FRONTIER: usize = 5;
/// Sector feature: fraction of unknown cells among the sector's cells within
/// [`GAIN_RADIUS_FACTOR`] sensor ranges of the robot (cells off the map count as known).
pub const SF_UNKNOWN_NEAR: usize = 6;
/// Sector feature: fraction of unknown cells within one sensor range of the target (the
/// information gain of going there).
pub const SF_TARGET_GAIN: usize = 7;
/// Sector feature: 1 if a teammate's last known position lies in the sector.
pub const SF_MATES: usize = 8;
/// Sector feature: `exp(-d / R)` for the Euclidean distance `d` from the nearest teammate's
/// last known position to the target (0 if none is known).
pub const SF_MATE_NEAR_TARGET: usize = 9;
/// Sector feature: `exp(-d / R)` for the distance `d` from the target to the nearest
/// target a teammate announced (0 if none).
pub const SF_MATE_TARGET_NEAR: usize = 10;

/// The window of the near-robot sector features reaches this many sensor ranges.
pub const GAIN_RADIUS_FACTOR: u32 = 2;
/// Path costs saturate at this many sensor ranges.
pub const COST_SCALE_RANGES: f64 = 16.0;
/// Length of the aux vector.
pub const AUX_DIM: usize = GLOBAL_FEATURES + SECTOR_FEATURES * N_SECTORS;
/// Number of laser ranges in the raw vector.
pub const LASER_BEAMS: usize = 16;
/// Length of the raw vector.
pub const RAW_DIM: usize = AUX_DIM + LASER_BEAMS;

fn default_true() -> bool {
    true
}

/// Shape of the map observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObsSpec {
    /// Side `S` of each view (a multiple of 8).
    pub size: usize,
    /// Number of frames `K` the recurrent layer reads.
    pub frames: usize,
    /// Side of the egocentric window in cells (a multiple of `size`; 0: global view only).
    #[serde(default)]
    pub local_window: usize,
    /// Whether frames carry the teammate channel.
    #[serde(default = "default_true")]
    pub mates_channel: bool,
}

impl Default for ObsSpec {
    fn default() -> Self {
        Self {
            size: 32,
            frames: 4,
            local_window: 128,
            mates_channel: true,
        }
    }
}

/// Why an [`ObsSpec`] is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ObsSpecError {
    /// The view side is not a positive multiple of 8.
    #[error("the observation size must be a positive multiple of 8, not {0}")]
    Size(usize),
    /// No frames.
    #[error("the actor needs at least one frame")]
    Frames,
    /// The window does not pool into whole blocks.
    #[error("the local window ({window} cells) must be a multiple of the view size {size}")]
    Window {
        /// The window.
        window: usize,
        /// The view size.
        size: usize,
    },
}

impl ObsSpec {
    /// Checks the shape.
    pub fn validate(&self) -> Result<(), ObsSpecError> {
        if self.size == 0 || !self.size.is_multiple_of(8) {
            return Err(ObsSpecError::Size(self.size));
        }
        if self.frames == 0 {
            return Err(ObsSpecError::Frames);
        }
        if !self.local_window.is_multiple_of(self.size) {
            return Err(ObsSpecError::Window {
                window: self.local_window,
                size: self.size,
            });
        }
        Ok(())
    }

    /// Channels of a frame.
    pub fn channels(&self) -> usize {
        if self.mates_channel {
            MAX_CHANNELS
        } else {
            MAX_CHANNELS - 1
        }
    }

    /// Views side by side (global, and local if any).
    pub fn views(&self) -> usize {
        if self.local_window > 0 { 2 } else { 1 }
    }

    /// `(channels, height, width)` of one frame.
    pub fn frame_dims(&self) -> (usize, usize, usize) {
        (self.channels(), self.size, self.size * self.views())
    }

    /// Number of `f32` in one frame.
    pub fn frame_len(&self) -> usize {
        let (c, h, w) = self.frame_dims();
        c * h * w
    }
}

/// What the observation knows of a teammate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MateView {
    /// Last known position.
    pub pose: Option<Cell>,
    /// Last announced target.
    pub target: Option<Cell>,
}

/// The belief state of `c`, with cells off the map reading as occupied.
fn state_or_wall(belief: &BeliefGrid, c: Cell) -> Belief {
    belief.get(c).unwrap_or(Belief::Occupied)
}

/// Adds one cell's state to a block of a channel-major frame.
fn count_state(out: &mut [f32], plane: usize, block: usize, state: Belief) {
    let ch = match state {
        Belief::Free => CH_FREE,
        Belief::Occupied => CH_OCCUPIED,
        Belief::Unknown => CH_UNKNOWN,
    };
    out[ch * plane + block] += 1.0;
}

/// The counting slot of a state in [`PooledMap`] (free, occupied, unknown).
fn slot(state: Belief) -> usize {
    match state {
        Belief::Free => 0,
        Belief::Occupied => 1,
        Belief::Unknown => 2,
    }
}

/// The channels of the counting slots.
const SLOT_CHANNELS: [usize; 3] = [CH_FREE, CH_OCCUPIED, CH_UNKNOWN];

/// The global view of the frames, kept from one frame to the next: per block of the padded
/// square map, how many of its cells are free, occupied and unknown (cells beyond the map
/// count as occupied), recounted only for the cells whose state differs from the belief of
/// the last frame. A robot's belief changes in a few cells between two decisions, so a frame
/// no longer pools the whole map.
#[derive(Debug, Clone, Default)]
pub struct PooledMap {
    /// `(width, height, size)` the counts are for.
    dims: (u32, u32, usize),
    /// Per map cell, its block (`row * size + column` of the S x S global view).
    block: Vec<u32>,
    /// The belief the counts were taken from.
    seen: Vec<Belief>,
    /// Per block, the cells of each slot.
    counts: Vec<[u32; 3]>,
    /// Per block, its cells.
    totals: Vec<u32>,
}

impl PooledMap {
    /// Brings the counts up to `belief` for an S x S global view (S = `size`).
    fn sync(&mut self, belief: &BeliefGrid, size: usize) {
        let (w, h) = (belief.width(), belief.height());
        let cells = belief.cells();
        if self.dims != (w, h, size) {
            self.rebuild(belief, size);
            return;
        }
        for ((seen, &now), &b) in self.seen.iter_mut().zip(cells).zip(&self.block) {
            if *seen != now {
                let counts = &mut self.counts[b as usize];
                counts[slot(*seen)] -= 1;
                counts[slot(now)] += 1;
                *seen = now;
            }
        }
    }

    fn rebuild(&mut self, belief: &BeliefGrid, size: usize) {
        let (w, h) = (belief.width() as usize, belief.height() as usize);
        self.dims = (belief.width(), belief.height(), size);
        let side = w.max(h).max(1);
        let block_of = |v: usize| v * size / side;
        self.counts.clear();
        self.counts.resize(size * size, [0; 3]);
        self.totals.clear();
        self.totals.resize(size * size, 0);
        self.block.clear();
        self.block.reserve(w * h);
        self.seen.clear();
        self.seen.extend_from_slice(belief.cells());
        for y in 0..side {
            let row = block_of(y) * size;
            for x in 0..side {
                let b = row + block_of(x);
                self.totals[b] += 1;
                let state = if x < w && y < h {
                    self.block.push(b as u32);
                    belief.cells()[y * w + x]
                } else {
                    Belief::Occupied
                };
                self.counts[b][slot(state)] += 1;
            }
        }
    }
}

/// Writes the frame of `belief` seen by a robot at `pose` into `out`
/// ([`ObsSpec::frame_len`] values, channel-major, views side by side); `mates` are the
/// other robots (not this one). The same as [`encode_frame_with`] and a fresh
/// [`PooledMap`].
pub fn encode_frame(
    belief: &BeliefGrid,
    pose: Cell,
    mates: &[MateView],
    spec: &ObsSpec,
    out: &mut [f32],
) {
    encode_frame_with(belief, pose, mates, spec, &mut PooledMap::default(), out);
}

/// [`encode_frame`] with the global view's counts kept in `pooled` from the frames before
/// (any belief of any size may come next: the counts follow it).
pub fn encode_frame_with(
    belief: &BeliefGrid,
    pose: Cell,
    mates: &[MateView],
    spec: &ObsSpec,
    pooled: &mut PooledMap,
    out: &mut [f32],
) {
    let (_, size, width) = spec.frame_dims();
    debug_assert_eq!(out.len(), spec.frame_len());
    out.fill(0.0);
    let plane = size * width;
    // Global view: the padded square map in S x S blocks, each a fraction of its cells.
    pooled.sync(belief, size);
    for r in 0..size {
        for c in 0..size {
            let k = r * size + c;
            let t = pooled.totals[k];
            if t > 0 {
                for (n, ch) in pooled.counts[k].iter().zip(SLOT_CHANNELS) {
                    out[ch * plane + r * width + c] = *n as f32 / t as f32;
                }
            }
        }
    }
    let side = belief.width().max(belief.height()).max(1) as usize;
    let block_of = |v: usize| v * size / side;
    let mut totals = vec![0u32; plane];
    // Local view: the window around the robot, at native resolution pooled by `q`.
    let window = spec.local_window as i32;
    let half = window / 2;
    if window > 0 {
        let q = spec.local_window / size;
        for wy in 0..spec.local_window {
            let row = (wy / q) * width + size;
            for wx in 0..spec.local_window {
                let b = row + wx / q;
                totals[b] += 1;
                let c = Cell::new(pose.x - half + wx as i32, pose.y - half + wy as i32);
                count_state(out, plane, b, state_or_wall(belief, c));
            }
        }
    }
    for (b, &t) in totals.iter().enumerate() {
        if t > 0 {
            for ch in [CH_FREE, CH_OCCUPIED, CH_UNKNOWN] {
                out[ch * plane + b] /= t as f32;
            }
        }
    }
    let mut mark = |c: Cell, ch: usize| {
        if c.x >= 0 && c.y >= 0 && (c.x as usize) < side && (c.y as usize) < side {
            out[ch * plane + block_of(c.y as usize) * width + block_of(c.x as usize)] = 1.0;
        }
        if window > 0 {
            let (wx, wy) = (c.x - pose.x + half, c.y - pose.y + half);
            if (0..window).contains(&wx) && (0..window).contains(&wy) {
                let q = (spec.local_window / size) as i32;
                out[ch * plane + (wy / q) as usize * width + size + (wx / q) as usize] = 1.0;
            }
        }
    };
    mark(pose, CH_SELF);
    if spec.mates_channel {
        for p in mates.iter().filter_map(|m| m.pose) {
            mark(p, CH_MATES);
        }
    }
}

/// A reachable frontier cell with its path cost from the robot (cells).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostedFrontier {
    /// The cell.
    pub cell: Cell,
    /// Path cost from the robot's cell.
    pub cost: f64,
}

/// Per-sector summary of the reachable frontier cells and of the map around the robot,
/// in cells; [`encode_aux`] normalises it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SectorFeatures {
    /// Sector holds a reachable frontier cell.
    pub mask: [bool; N_SECTORS],
    /// Path cost to the sector's nearest reachable frontier cell (cells; infinite if none).
    pub cost: [f64; N_SECTORS],
    /// The sector's nearest reachable frontier cell: its target.
    pub nearest: [Option<Cell>; N_SECTORS],
    /// Cells of the target's frontier cluster.
    pub cluster: [usize; N_SECTORS],
    /// Reachable frontier cells of the sector near the robot.
    pub local_frontier: [usize; N_SECTORS],
    /// Fraction of unknown cells in the sector's part of the near window.
    pub unknown_near: [f32; N_SECTORS],
    /// Fraction of unknown cells within one sensor range of the target.
    pub target_gain: [f32; N_SECTORS],
    /// Teammates last known to be in the sector.
    pub mates: [usize; N_SECTORS],
    /// Euclidean distance from the nearest known teammate to the target (cells).
    pub mate_to_target: [f64; N_SECTORS],
    /// Distance from the target to the nearest announced teammate target (cells).
    pub mate_target_to_target: [f64; N_SECTORS],
    /// Distance to the nearest known teammate (cells; infinite if none).
    pub nearest_mate: f64,
    /// True if any teammate's position is known.
    pub mates_known: bool,
}

/// Scratch for [`SectorFeatures::compute`], reused across decisions.
#[derive(Debug, Default)]
pub struct FeatureScratch {
    clusterer: FrontierClusterer,
    clusters: Vec<Frontier>,
    cells: Vec<Cell>,
    /// For a near radius, the cells of its disc per sector (they depend on the offsets
    /// alone).
    near_seen: Option<(i32, [u32; N_SECTORS])>,
}

/// The half-width of row `dy` of the disc of radius `r`: the largest `dx` with `dx^2 + dy^2
/// <= r^2` (`None` outside the disc).
fn disc_half_width(r: i32, dy: i32) -> Option<i32> {
    let rest = r * r - dy * dy;
    (r >= 0 && rest >= 0).then(|| (rest as u32).isqrt() as i32)
}

/// The cells of row `y` of `belief` from column `x0` to `x1` (inclusive) that lie on the map
/// (empty if none).
fn row_slice(belief: &BeliefGrid, y: i32, x0: i32, x1: i32) -> &[Belief] {
    let (w, h) = (belief.width() as i32, belief.height() as i32);
    let (lo, hi) = (x0.max(0), x1.min(w - 1));
    if y < 0 || y >= h || lo > hi {
        return &[];
    }
    let start = (y * w + lo) as usize;
    &belief.cells()[start..start + (hi - lo + 1) as usize]
}

/// Fraction of unknown cells of `belief` in the disc of radius `r` around `centre`
/// (cells off the map count as known).
fn unknown_fraction(belief: &BeliefGrid, centre: Cell, r: i32) -> f32 {
    let (mut seen, mut unknown) = (0u32, 0u32);
    for dy in -r..=r {
        let Some(hw) = disc_half_width(r, dy) else {
            continue;
        };
        seen += (2 * hw + 1) as u32;
        let row = row_slice(belief, centre.y + dy, centre.x - hw, centre.x + hw);
        unknown += row.iter().filter(|&&b| b == Belief::Unknown).count() as u32;
    }
    if seen == 0 {
        0.0
    } else {
        unknown as f32 / seen as f32
    }
}

impl SectorFeatures {
    /// The features of a robot at `pose` with the reachable `frontiers` (any order) and
    /// the other robots' `mates`, for a sensor range of `range` cells.
    pub fn compute(
        belief: &BeliefGrid,
        pose: Cell,
        frontiers: &[CostedFrontier],
        mates: &[MateView],
        range: u32,
        scratch: &mut FeatureScratch,
    ) -> Self {
        let near = f64::from(range.max(1) * GAIN_RADIUS_FACTOR);
        let mut f = Self {
            cost: [f64::INFINITY; N_SECTORS],
            mate_to_target: [f64::INFINITY; N_SECTORS],
            mate_target_to_target: [f64::INFINITY; N_SECTORS],
            nearest_mate: f64::INFINITY,
            ..Self::default()
        };
        // Targets: per sector the cheapest cell, ties broken by row-major order so that the
        // result does not depend on the order of `frontiers`.
        let key = |c: Cell| (c.y, c.x);
        for fc in frontiers {
            let Some(k) = sector_of(pose, fc.cell) else {
                continue;
            };
            f.mask[k] = true;
            if pose.dist(fc.cell) <= near {
                f.local_frontier[k] += 1;
            }
            let better = match f.nearest[k] {
                None => true,
                Some(best) => {
                    fc.cost < f.cost[k] || (fc.cost == f.cost[k] && key(fc.cell) < key(best))
                }
            };
            if better {
                f.cost[k] = fc.cost;
                f.nearest[k] = Some(fc.cell);
            }
        }
        // Cluster sizes of the targets.
        scratch.cells.clear();
        scratch.cells.extend(frontiers.iter().map(|fc| fc.cell));
        scratch.cells.sort_unstable_by_key(|&c| key(c));
        scratch.clusterer.cluster(
            belief.width(),
            belief.height(),
            &scratch.cells,
            &mut scratch.clusters,
        );
        for k in 0..N_SECTORS {
            if let Some(t) = f.nearest[k] {
                f.cluster[k] = scratch
                    .clusters
                    .iter()
                    .find(|cl| cl.cells.binary_search_by_key(&key(t), |&c| key(c)).is_ok())
                    .map_or(1, |cl| cl.cells.len());
                f.target_gain[k] = unknown_fraction(belief, t, range as i32);
            }
        }
        // Unknown cells near the robot, per sector.
        let rn = near as i32;
        // Every cell of the disc is seen in its sector (a function of its offset alone);
        // only those on the map can be unknown (off the map reads as a wall).
        let seen = match scratch.near_seen {
            Some((r, seen)) if r == rn => seen,
            _ => {
                let mut seen = [0u32; N_SECTORS];
                for dy in -rn..=rn {
                    let Some(hw) = disc_half_width(rn, dy) else {
                        continue;
                    };
                    for dx in -hw..=hw {
                        if let Some(k) = sector_of(Cell::new(0, 0), Cell::new(dx, dy)) {
                            seen[k] += 1;
                        }
                    }
                }
                scratch.near_seen = Some((rn, seen));
                seen
            }
        };
        let mut unknown = [0u32; N_SECTORS];
        for dy in -rn..=rn {
            let Some(hw) = disc_half_width(rn, dy) else {
                continue;
            };
            let (x0, y) = (pose.x - hw, pose.y + dy);
            let row = row_slice(belief, y, x0, pose.x + hw);
            let first = x0.max(0);
            for (i, &b) in row.iter().enumerate() {
                if b == Belief::Unknown
                    && let Some(k) = sector_of(pose, Cell::new(first + i as i32, y))
                {
                    unknown[k] += 1;
                }
            }
        }
        for k in 0..N_SECTORS {
            if seen[k] > 0 {
                f.unknown_near[k] = unknown[k] as f32 / seen[k] as f32;
            }
        }
        // Teammates.
        for mate in mates {
            if let Some(p) = mate.pose {
                f.mates_known = true;
                f.nearest_mate = f.nearest_mate.min(pose.dist(p));
                if let Some(k) = sector_of(pose, p) {
                    f.mates[k] += 1;
                }
            }
            for k in 0..N_SECTORS {
                let Some(t) = f.nearest[k] else {
                    continue;
                };
                if let Some(p) = mate.pose {
                    f.mate_to_target[k] = f.mate_to_target[k].min(p.dist(t));
                }
                if let Some(mt) = mate.target {
                    f.mate_target_to_target[k] = f.mate_target_to_target[k].min(mt.dist(t));
                }
            }
        }
        f
    }

    /// The mask as a bit set (bit k = sector k).
    pub fn mask_bits(&self) -> u32 {
        self.mask
            .iter()
            .enumerate()
            .filter(|&(_, &m)| m)
            .map(|(k, _)| 1u32 << k)
            .sum()
    }

    /// The sector of the cheapest target (ties: the lowest sector), if any.
    pub fn nearest_sector(&self) -> Option<usize> {
        (0..N_SECTORS)
            .filter(|&k| self.mask[k])
            .min_by(|&a, &b| self.cost[a].total_cmp(&self.cost[b]))
    }
}

/// `exp(-d / r)`, 0 for an infinite distance.
fn closeness(d: f64, r: f64) -> f32 {
    if d.is_finite() {
        (-d / r).exp() as f32
    } else {
        0.0
    }
}

/// Writes the aux vector ([`AUX_DIM`] values) of `sectors` into `out`, for a sensor range
/// of `range` cells.
pub fn encode_aux(sectors: &SectorFeatures, range: u32, out: &mut [f32]) {
    debug_assert_eq!(out.len(), AUX_DIM);
    let r = f64::from(range.max(1));
    out[AUX_NEAREST_MATE] = closeness(sectors.nearest_mate, r);
    out[AUX_VALID_SECTORS] = sectors.mask.iter().filter(|&&m| m).count() as f32 / 8.0;
    out[AUX_MATES_KNOWN] = if sectors.mates_known { 1.0 } else { 0.0 };
    let nearest = sectors.nearest_sector();
    let c_min = nearest.map_or(0.0, |k| sectors.cost[k]);
    let cost_norm = (1.0 + COST_SCALE_RANGES).ln();
    for k in 0..N_SECTORS {
        let o = &mut out[GLOBAL_FEATURES + SECTOR_FEATURES * k..][..SECTOR_FEATURES];
        o.fill(0.0);
        let saturate = |n: usize, scale: f64| (1.0 - (-(n as f64) / scale).exp()) as f32;
        o[SF_LOCAL_FRONTIER] = saturate(sectors.local_frontier[k], 2.0 * r);
        o[SF_UNKNOWN_NEAR] = sectors.unknown_near[k];
        o[SF_MATES] = (sectors.mates[k] as f32).min(1.0);
        if !sectors.mask[k] {
            o[SF_COST] = 1.0;
            o[SF_EXTRA_COST] = 1.0;
            continue;
        }
        let c = sectors.cost[k];
        o[SF_MASK] = 1.0;
        o[SF_COST] = ((1.0 + c / r).ln() / cost_norm).min(1.0) as f32;
        o[SF_IS_NEAREST] = if nearest == Some(k) { 1.0 } else { 0.0 };
        o[SF_EXTRA_COST] = (1.0 - (-(c - c_min).max(0.0) / r).exp()) as f32;
        o[SF_CLUSTER] = saturate(sectors.cluster[k], r);
        o[SF_TARGET_GAIN] = sectors.target_gain[k];
        o[SF_MATE_NEAR_TARGET] = closeness(sectors.mate_to_target[k], r);
        o[SF_MATE_TARGET_NEAR] = closeness(sectors.mate_target_to_target[k], r);
    }
}

/// Writes [`LASER_BEAMS`] normalised ranges into `out`: along each direction, the
/// distance to the first cell that is not known free, over `range` (capped at 1).
pub fn encode_laser(belief: &BeliefGrid, pose: Cell, range: u32, out: &mut [f32]) {
    debug_assert_eq!(out.len(), LASER_BEAMS);
    let r = f64::from(range.max(1));
    for (k, o) in out.iter_mut().enumerate() {
        let a = std::f64::consts::TAU * k as f64 / LASER_BEAMS as f64;
        let (dx, dy) = (a.cos(), -a.sin());
        let mut t = 0.5;
        while t < r {
            let c = Cell::new(
                (f64::from(pose.x) + dx * t).round() as i32,
                (f64::from(pose.y) + dy * t).round() as i32,
            );
            if belief.get(c) != Some(Belief::Free) {
                break;
            }
            t += 0.5;
        }
        *o = (t.min(r) / r) as f32;
    }
}

#[cfg(test)]
mod tests;
