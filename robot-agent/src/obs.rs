//! Observation encoding for the learned policies: what a robot's actor sees, computed from
//! the robot's own belief map and what it heard from teammates (never ground truth).
//!
//! **Frame** (DME-DRL), shape `(CHANNELS, S, S)`, `f32` in `[0, 1]`: the belief map padded
//! to a square of side `L = max(width, height)` (padding counts as occupied) and divided
//! into `S x S` blocks; channels
//! 0. fraction of the block's cells known free,
//! 1. fraction known occupied,
//! 2. fraction unknown,
//! 3. 1 in the block holding the robot,
//! 4. 1 in blocks holding a teammate's last known position.
//!
//! The actor reads the last `K` frames (one per decision, oldest first; missing frames at
//! the start of an episode are all-zero).
//!
//! **Aux vector** (both learned policies), [`AUX_DIM`] values: the pose `(x / L, y / L)`,
//! then per sector k = 0..8 (see `shared::frontier::sector_of`): 1 if the sector holds a
//! reachable frontier cell, the path cost to its nearest one divided by `L` (1 if none,
//! capped at 1), the number of reachable frontier cells in it divided by [`COUNT_SCALE`]
//! (capped at 1), the fraction of unknown cells among the sector's cells within
//! [`GAIN_RADIUS_FACTOR`] sensor ranges of the robot (an information-gain proxy), and the
//! number of teammates whose last known position lies in the sector (capped at 1).
//!
//! **Raw vector** (the raw-MADDPG baseline), [`RAW_DIM`] values: the aux vector followed by
//! [`LASER_BEAMS`] ranges: along evenly spaced directions, the distance from the robot to
//! the first cell that is not known free, divided by the sensor range (capped at 1).

use crate::policy::{DecisionCtx, Teammate};
use serde::{Deserialize, Serialize};
use shared::frontier::{N_SECTORS, sector_of};
use shared::grid::{Belief, BeliefGrid, Cell};

/// Channels of a frame.
pub const CHANNELS: usize = 5;
/// Channel: known free fraction.
pub const CH_FREE: usize = 0;
/// Channel: known occupied fraction.
pub const CH_OCCUPIED: usize = 1;
/// Channel: unknown fraction.
pub const CH_UNKNOWN: usize = 2;
/// Channel: the robot itself.
pub const CH_SELF: usize = 3;
/// Channel: teammates' last known positions.
pub const CH_MATES: usize = 4;
/// Per-sector features in the aux vector.
pub const SECTOR_FEATURES: usize = 5;
/// The information-gain window of a sector reaches this many sensor ranges.
pub const GAIN_RADIUS_FACTOR: u32 = 2;
/// Length of the aux vector.
pub const AUX_DIM: usize = 2 + SECTOR_FEATURES * N_SECTORS;
/// Number of laser ranges in the raw vector.
pub const LASER_BEAMS: usize = 16;
/// Length of the raw vector.
pub const RAW_DIM: usize = AUX_DIM + LASER_BEAMS;
/// Frontier cell counts are divided by this before capping at 1.
pub const COUNT_SCALE: f32 = 200.0;

/// Shape of the map observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObsSpec {
    /// Side `S` of the downsampled map (a multiple of 8).
    pub size: usize,
    /// Number of frames `K` the recurrent layer reads.
    pub frames: usize,
}

impl Default for ObsSpec {
    fn default() -> Self {
        Self {
            size: 32,
            frames: 4,
        }
    }
}

impl ObsSpec {
    /// Number of `f32` in one frame.
    pub fn frame_len(&self) -> usize {
        CHANNELS * self.size * self.size
    }
}

/// Writes the frame of `belief` seen by robot `robot` at `pose` into `out`
/// (`CHANNELS * size * size` values, channel-major).
pub fn encode_frame(
    belief: &BeliefGrid,
    pose: Cell,
    teammates: &[Teammate],
    robot: usize,
    size: usize,
    out: &mut [f32],
) {
    debug_assert_eq!(out.len(), CHANNELS * size * size);
    out.fill(0.0);
    let side = belief.width().max(belief.height()).max(1) as usize;
    let block_of = |v: usize| v * size / side;
    let plane = size * size;
    // Count cells per block; padding outside the map counts as occupied.
    let mut totals = vec![0u32; plane];
    for y in 0..side {
        let by = block_of(y);
        for x in 0..side {
            let b = by * size + block_of(x);
            totals[b] += 1;
            let state = if x < belief.width() as usize && y < belief.height() as usize {
                belief[y * belief.width() as usize + x]
            } else {
                Belief::Occupied
            };
            let ch = match state {
                Belief::Free => CH_FREE,
                Belief::Occupied => CH_OCCUPIED,
                Belief::Unknown => CH_UNKNOWN,
            };
            out[ch * plane + b] += 1.0;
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
            out[ch * plane + block_of(c.y as usize) * size + block_of(c.x as usize)] = 1.0;
        }
    };
    mark(pose, CH_SELF);
    for (j, mate) in teammates.iter().enumerate() {
        if j != robot
            && let Some(p) = mate.pose
        {
            mark(p, CH_MATES);
        }
    }
}

/// Per-sector summary of the reachable frontier cells.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SectorFeatures {
    /// Sector holds a reachable frontier cell.
    pub mask: [bool; N_SECTORS],
    /// Path cost to the sector's nearest reachable frontier cell (cells).
    pub cost: [f64; N_SECTORS],
    /// The sector's nearest reachable frontier cell.
    pub nearest: [Option<Cell>; N_SECTORS],
    /// Number of reachable frontier cells in the sector.
    pub count: [usize; N_SECTORS],
    /// Fraction of unknown cells in the sector's part of the gain window.
    pub unknown: [f32; N_SECTORS],
    /// Teammates last known to be in the sector.
    pub mates: [usize; N_SECTORS],
}

impl SectorFeatures {
    /// Computes the features from a decision context (settles the distance field).
    pub fn compute(ctx: &mut DecisionCtx<'_>) -> Self {
        let pose = ctx.pose;
        let cells: Vec<Cell> = ctx.reachable_frontiers().to_vec();
        let field = ctx.field();
        let mut f = Self {
            cost: [f64::INFINITY; N_SECTORS],
            ..Self::default()
        };
        for c in cells {
            let (Some(k), Some(d)) = (sector_of(pose, c), field.dist(c)) else {
                continue;
            };
            f.mask[k] = true;
            f.count[k] += 1;
            if d < f.cost[k] {
                f.cost[k] = d;
                f.nearest[k] = Some(c);
            }
        }
        let r = (ctx.sensor_range * GAIN_RADIUS_FACTOR) as i32;
        let mut seen = [0u32; N_SECTORS];
        let mut unknown = [0u32; N_SECTORS];
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy > r * r {
                    continue;
                }
                let c = pose.offset(dx, dy);
                let (Some(k), Some(b)) = (sector_of(pose, c), ctx.belief.get(c)) else {
                    continue;
                };
                seen[k] += 1;
                if b == Belief::Unknown {
                    unknown[k] += 1;
                }
            }
        }
        for k in 0..N_SECTORS {
            f.unknown[k] = if seen[k] > 0 {
                unknown[k] as f32 / seen[k] as f32
            } else {
                0.0
            };
        }
        for (j, mate) in ctx.teammates.iter().enumerate() {
            if j != ctx.robot
                && let Some(k) = mate.pose.and_then(|p| sector_of(pose, p))
            {
                f.mates[k] += 1;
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
}

/// Writes the aux vector ([`AUX_DIM`] values) into `out`.
pub fn encode_aux(belief: &BeliefGrid, pose: Cell, sectors: &SectorFeatures, out: &mut [f32]) {
    debug_assert_eq!(out.len(), AUX_DIM);
    let side = f64::from(belief.width().max(belief.height()).max(1));
    out[0] = (f64::from(pose.x) / side) as f32;
    out[1] = (f64::from(pose.y) / side) as f32;
    for k in 0..N_SECTORS {
        let base = 2 + SECTOR_FEATURES * k;
        out[base] = if sectors.mask[k] { 1.0 } else { 0.0 };
        out[base + 1] = if sectors.mask[k] {
            (sectors.cost[k] / side).min(1.0) as f32
        } else {
            1.0
        };
        out[base + 2] = (sectors.count[k] as f32 / COUNT_SCALE).min(1.0);
        out[base + 3] = sectors.unknown[k];
        out[base + 4] = (sectors.mates[k] as f32).min(1.0);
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
mod tests {
    use super::*;
    use shared::grid::Grid;

    #[test]
    fn frame_channels_are_fractions_and_mark_self_and_mates() {
        let mut b = Grid::new(16, 8, Belief::Unknown);
        for x in 0..8 {
            for y in 0..8 {
                b.set(Cell::new(x, y), Belief::Free);
            }
        }
        let mates = vec![
            Teammate::default(),
            Teammate {
                pose: Some(Cell::new(12, 2)),
                ..Teammate::default()
            },
        ];
        let size = 8;
        let mut out = vec![0.0; CHANNELS * size * size];
        encode_frame(&b, Cell::new(1, 1), &mates, 0, size, &mut out);
        let plane = size * size;
        // Every block's free + occupied + unknown fractions sum to 1.
        for blk in 0..plane {
            let s = out[blk] + out[plane + blk] + out[2 * plane + blk];
            assert!((s - 1.0).abs() < 1e-6);
        }
        // The map is 16 wide: 2 cells per block; the bottom half is padding (occupied).
        assert_eq!(out[CH_OCCUPIED * plane + 7 * size], 1.0);
        assert_eq!(out[CH_FREE * plane], 1.0);
        assert_eq!(out[CH_SELF * plane], 1.0);
        assert_eq!(out[CH_MATES * plane + size + 6], 1.0);
        assert!(out.contains(&1.0));
    }

    #[test]
    fn laser_stops_at_the_first_cell_not_known_free() {
        let mut b = Grid::new(20, 20, Belief::Free);
        b.set(Cell::new(15, 10), Belief::Occupied);
        let mut out = vec![0.0; LASER_BEAMS];
        encode_laser(&b, Cell::new(10, 10), 40, &mut out);
        // Beam 0 points right: the wall 5 cells away.
        assert!((out[0] * 40.0 - 4.5).abs() <= 0.5, "{}", out[0] * 40.0);
        assert!(out.iter().all(|&v| (0.0..=1.0).contains(&v)));
    }
}
