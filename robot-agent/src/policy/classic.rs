//! The classic frontier policies: random frontier (`rf`), nearest frontier by path cost
//! (`nf`), and the reference code's sector greedy (`nf-sector`).

use super::{Choice, DecisionCtx, Policy};
use rand::Rng;
use shared::frontier::sector_of;
use shared::grid::Cell;

/// `rf`: a uniformly random reachable frontier cell (the reference's random frontier). As in
/// the reference, the robot then walks to it: it keeps the target until it is reached or
/// found unreachable (see [`Policy::commits_to_target`]), under either schedule.
#[derive(Debug, Default)]
pub struct RandomFrontier;

impl Policy for RandomFrontier {
    fn commits_to_target(&self) -> bool {
        true
    }

    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice> {
        let n = ctx.reachable_frontiers().len();
        if n == 0 {
            return None;
        }
        let k = ctx.rng().random_range(0..n);
        let target = ctx.reachable_frontiers()[k];
        Some(Choice {
            target,
            action: sector_of(ctx.pose, target),
        })
    }
}

/// `nf`: the reachable frontier cell with the smallest path cost (Yamauchi).
#[derive(Debug, Default)]
pub struct NearestFrontier;

impl Policy for NearestFrontier {
    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice> {
        let target = ctx.nearest()?;
        Some(Choice {
            target,
            action: sector_of(ctx.pose, target),
        })
    }
}

/// `nf-sector`: the reference's greedy. Frontier cells are binned into the 8 sectors around
/// the robot; the sector whose centroid is nearest (Euclidean) wins, and in it the frontier
/// cell nearest to the robot (Euclidean). As in the reference (whose `move_to_targets`
/// walks each robot along its whole path), the robot keeps that target until it is reached
/// or found unreachable. Unlike the reference, only reachable cells count and cells in the
/// robot's own column fall into the right sector.
#[derive(Debug, Default)]
pub struct SectorGreedy;

impl Policy for SectorGreedy {
    fn commits_to_target(&self) -> bool {
        true
    }

    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice> {
        let pose = ctx.pose;
        let cells = ctx.reachable_frontiers();
        let mut sums = [(0.0f64, 0.0f64, 0usize); 8];
        for &c in cells {
            if let Some(k) = sector_of(pose, c) {
                sums[k].0 += f64::from(c.x);
                sums[k].1 += f64::from(c.y);
                sums[k].2 += 1;
            }
        }
        let (px, py) = (f64::from(pose.x), f64::from(pose.y));
        let mut best: Option<(f64, usize)> = None;
        for (k, &(sx, sy, n)) in sums.iter().enumerate() {
            if n == 0 {
                continue;
            }
            let (cx, cy) = (sx / n as f64, sy / n as f64);
            let d = (cx - px).powi(2) + (cy - py).powi(2);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, k));
            }
        }
        let (_, sector) = best?;
        let target = nearest_euclidean_in_sector(pose, cells, sector)?;
        Some(Choice {
            target,
            action: Some(sector),
        })
    }
}

/// The cell of `cells` in `sector` around `pose` nearest to `pose` (Euclidean); ties go to
/// the first.
pub fn nearest_euclidean_in_sector(pose: Cell, cells: &[Cell], sector: usize) -> Option<Cell> {
    cells
        .iter()
        .filter(|&&c| sector_of(pose, c) == Some(sector))
        .min_by_key(|&&c| c.dist_sq(pose))
        .copied()
}
