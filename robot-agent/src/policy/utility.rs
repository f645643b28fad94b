//! `utility`: coordinated cost-utility exploration in the style of Burgard et al. (IEEE T-RO
//! 2005).
//!
//! Candidates are the frontier clusters (8-connected); each is represented by its cell with
//! the smallest path cost. Its utility is the expected information gain, the number of
//! unknown cells within sensor range of the representative, discounted for every target a
//! teammate announced nearby: a teammate target at distance `d < R` (R = sensor range)
//! multiplies the gain by `d / R`, since the area around it will be seen by that teammate.
//! The score is `gain / max_gain - BETA * cost / max_cost`, both terms normalised over the
//! candidates, and the best score wins (ties: the first cluster in row-major order).
//! Without communication the robot hears no targets and the policy reduces to an
//! uncoordinated gain-versus-cost trade-off.

use super::{Choice, DecisionCtx, Policy};
use shared::frontier::{cluster_frontiers, sector_of};
use shared::grid::{Belief, Cell};

/// Weight of the normalised path cost against the normalised gain.
pub const BETA: f64 = 1.0;

/// The cost-utility policy; it caches the sensor disc offsets.
#[derive(Debug, Default)]
pub struct CostUtility {
    disc: Vec<(i32, i32)>,
    disc_radius: u32,
}

impl CostUtility {
    fn disc(&mut self, radius: u32) -> &[(i32, i32)] {
        if self.disc_radius != radius || self.disc.is_empty() {
            let r = radius as i32;
            self.disc = (-r..=r)
                .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
                .filter(|&(dx, dy)| dx * dx + dy * dy <= r * r)
                .collect();
            self.disc_radius = radius;
        }
        &self.disc
    }
}

impl Policy for CostUtility {
    fn choose(&mut self, ctx: &mut DecisionCtx<'_>) -> Option<Choice> {
        let range = ctx.sensor_range;
        let belief = ctx.belief;
        let (teammates, robot, pose) = (ctx.teammates, ctx.robot, ctx.pose);
        let clusters = cluster_frontiers(belief, ctx.reachable_frontiers());
        let field = ctx.field();
        let disc = self.disc(range).to_vec();
        let r = f64::from(range);
        let mut scored: Vec<(Cell, f64, f64)> = Vec::with_capacity(clusters.len());
        for cluster in &clusters {
            let Some((rep, cost)) = cluster
                .cells
                .iter()
                .filter_map(|&c| field.dist(c).map(|d| (c, d)))
                .fold(None, |best: Option<(Cell, f64)>, (c, d)| match best {
                    Some((_, bd)) if bd <= d => best,
                    _ => Some((c, d)),
                })
            else {
                continue;
            };
            let unknown = disc
                .iter()
                .filter(|&&(dx, dy)| belief.get(rep.offset(dx, dy)) == Some(Belief::Unknown))
                .count();
            let mut gain = unknown as f64;
            for (j, mate) in teammates.iter().enumerate() {
                if j == robot.index() {
                    continue;
                }
                if let Some(t) = mate.target {
                    let d = rep.dist(t);
                    if d < r {
                        gain *= d / r;
                    }
                }
            }
            scored.push((rep, gain, cost));
        }
        let max_gain = scored.iter().map(|s| s.1).fold(0.0, f64::max);
        let max_cost = scored.iter().map(|s| s.2).fold(0.0, f64::max);
        let norm = |v: f64, m: f64| if m > 0.0 { v / m } else { 0.0 };
        let mut best: Option<(f64, Cell)> = None;
        for &(rep, gain, cost) in &scored {
            let score = norm(gain, max_gain) - BETA * norm(cost, max_cost);
            if best.is_none_or(|(bs, _)| score > bs) {
                best = Some((score, rep));
            }
        }
        let (_, target) = best?;
        Some(Choice {
            target,
            action: sector_of(pose, target),
        })
    }
}
