//! Unit tests of the classic policies and the cost-utility policy on hand-drawn belief maps:
//! each test names a choice that only the rule under test makes.

use super::*;
use shared::frontier::sector_of;
use shared::grid::{Belief, Grid};
use shared::rng::{Stream, rng_for};

/// A belief map from rows of `.` (free), `#` (occupied) and `?` (unknown); `R` marks the
/// robot (free) and is returned as the pose.
fn belief(rows: &str) -> (BeliefGrid, Cell) {
    let rows: Vec<&str> = rows
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let (w, h) = (rows[0].len() as u32, rows.len() as u32);
    let mut g = Grid::new(w, h, Belief::Unknown);
    let mut pose = None;
    for (y, row) in rows.iter().enumerate() {
        for (x, ch) in row.chars().enumerate() {
            let c = Cell::new(x as i32, y as i32);
            match ch {
                '.' => g.set(c, Belief::Free),
                '#' => g.set(c, Belief::Occupied),
                'R' => {
                    g.set(c, Belief::Free);
                    pose = Some(c);
                }
                _ => {}
            }
        }
    }
    (g, pose.expect("the map marks the robot with R"))
}

/// Runs `f` on a decision context over `belief` for a robot at `pose` (sensor range 3, fresh
/// scratch), with the given teammates, policy seed and traversal.
fn with_ctx<R>(
    belief: &BeliefGrid,
    pose: Cell,
    teammates: &[Teammate],
    seed: u64,
    traversal: Traversal,
    f: impl FnOnce(&mut DecisionCtx<'_>) -> R,
) -> R {
    let frontiers = FrontierSet::from_belief(belief);
    let mut rng = rng_for(seed, Stream::Policy, 0);
    let (mut planner, mut field, mut reach) =
        (Planner::new(), DistanceField::new(), Reachable::new());
    let (mut reach_fresh, mut reachable) = (false, Vec::new());
    let mut ctx = DecisionCtx::new(
        DecisionView {
            robot: shared::msg::RobotId::new(0),
            belief,
            pose,
            frontiers: &frontiers,
            teammates,
            sensor_range: 3,
            tick: 0,
            rng: &mut rng,
            traversal,
        },
        Scratch {
            planner: &mut planner,
            field: &mut field,
            reach: &mut reach,
            reach_fresh: &mut reach_fresh,
            reachable: &mut reachable,
        },
    );
    f(&mut ctx)
}

/// What `policy` chooses on `map` with the given teammates and policy seed.
fn decide(policy: &mut dyn Policy, map: &str, teammates: &[Teammate], seed: u64) -> Option<Choice> {
    let (belief, pose) = belief(map);
    with_ctx(
        &belief,
        pose,
        teammates,
        seed,
        Traversal::KnownFree,
        |ctx| policy.choose(ctx),
    )
}

/// Two frontier cells: (1,2) on the left, 4 cells away in a straight line but behind a wall
/// (reached by a detour over the top corridor), and (9,1) on the right, a short walk away.
const WALLED: &str = "
    ###########
    #?#.....#.?
    #.#.###.#.#
    #...#R....#
    ###########
";

#[test]
fn nf_takes_the_shortest_path_not_the_nearest_cell() {
    let c = decide(&mut NearestFrontier, WALLED, &[], 1).expect("a frontier");
    // (9,1) touches the unknown (10,1); (1,2), Euclidean-nearer, costs the detour.
    assert_eq!(c.target, Cell::new(9, 1));
    assert_eq!(c.action, sector_of(Cell::new(5, 3), c.target));
}

#[test]
fn nf_sector_picks_the_sector_with_the_nearest_centroid_then_its_nearest_cell() {
    assert!(
        SectorGreedy.commits_to_target(),
        "the reference's greedy keeps its target"
    );
    // Two frontier cells up-left (a short row along the unknown), one far to the right.
    let map = "
        ?????.......
        ?...........
        ...R.......?
        ............
    ";
    let pose = Cell::new(3, 2);
    let c = decide(&mut SectorGreedy, map, &[], 1).expect("a frontier");
    let (b, _) = belief(map);
    let mut cells = Vec::new();
    shared::frontier::frontier_cells(&b, &mut cells);
    let sector = c.action.expect("a sector");
    // Its centroid is the nearest of all non-empty sectors.
    let centroid = |k: usize| {
        let in_k: Vec<Cell> = cells
            .iter()
            .copied()
            .filter(|&f| sector_of(pose, f) == Some(k))
            .collect();
        (!in_k.is_empty()).then(|| {
            let n = in_k.len() as f64;
            let (sx, sy) = in_k.iter().fold((0.0, 0.0), |(x, y), f| {
                (x + f64::from(f.x), y + f64::from(f.y))
            });
            (sx / n - 3.0).powi(2) + (sy / n - 2.0).powi(2)
        })
    };
    let best = (0..8).filter_map(centroid).fold(f64::INFINITY, f64::min);
    assert_eq!(centroid(sector), Some(best));
    // And the target is that sector's Euclidean-nearest frontier cell.
    assert_eq!(
        Some(c.target),
        classic::nearest_euclidean_in_sector(pose, &cells, sector)
    );
    assert_ne!(c.target, Cell::new(11, 2), "not the lone cell far right");
}

#[test]
fn rf_draws_only_reachable_frontiers_from_its_seed_and_commits_to_them() {
    assert!(RandomFrontier.commits_to_target());
    assert!(!NearestFrontier.commits_to_target());
    let first = decide(&mut RandomFrontier, WALLED, &[], 7).map(|c| c.target);
    assert_eq!(
        first,
        decide(&mut RandomFrontier, WALLED, &[], 7).map(|c| c.target)
    );
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..64 {
        let c = decide(&mut RandomFrontier, WALLED, &[], seed).expect("a frontier");
        assert!(
            [Cell::new(1, 2), Cell::new(9, 1)].contains(&c.target),
            "{:?}",
            c.target
        );
        seen.insert((c.target.x, c.target.y));
    }
    assert_eq!(seen.len(), 2, "different seeds draw different frontiers");
}

#[test]
fn no_reachable_frontier_means_no_choice() {
    let closed = "
        #####?
        #.R.#?
        #####?
    ";
    assert!(decide(&mut NearestFrontier, closed, &[], 1).is_none());
    assert!(decide(&mut SectorGreedy, closed, &[], 1).is_none());
    assert!(decide(&mut RandomFrontier, closed, &[], 1).is_none());
    assert!(decide(&mut CostUtility::default(), closed, &[], 1).is_none());
}

/// Two equal pockets of unknown at equal path cost, left and right of the robot.
const TWIN: &str = "
    ?.........?
    ?....R....?
    ?.........?
";

#[test]
fn utility_avoids_the_cluster_a_teammate_announced() {
    let alone = decide(&mut CostUtility::default(), TWIN, &[], 1).expect("a frontier");
    // A teammate announcing the target this robot would take alone halves (and more) that
    // cluster's gain, so it turns to the other side.
    let mates = [
        Teammate::default(),
        Teammate {
            pose: Some(Cell::new(5, 0)),
            target: Some(alone.target),
            heard_at: Some(0),
        },
    ];
    let coordinated = decide(&mut CostUtility::default(), TWIN, &mates, 1).expect("a frontier");
    assert_ne!(
        coordinated.target.x < 5,
        alone.target.x < 5,
        "alone {:?}, with the teammate {:?}",
        alone.target,
        coordinated.target
    );
}

#[test]
fn utility_trades_gain_against_cost() {
    // Left: a frontier cell next to the robot opening onto one unknown cell; right, far: a
    // wide unknown area. Nearest frontier takes the left; utility's gain term, normalised
    // over the candidates, outweighs the longer walk.
    let map = "
        #################
        #?R.........????#
        #...........????#
        #...........????#
        #################
    ";
    let near = decide(&mut NearestFrontier, map, &[], 1).expect("a frontier");
    assert_eq!(near.target, Cell::new(1, 2));
    let c = decide(&mut CostUtility::default(), map, &[], 1).expect("a frontier");
    assert_eq!(c.target.x, 11, "chose {:?}", c.target);
}

mod sector_field {
    use super::*;
    use crate::obs::{CostedFrontier, FeatureScratch, SectorFeatures};
    use proptest::prelude::*;

    /// The sector features and each sector target's path from `field`, with the cost of a
    /// reachable frontier cell the field did not settle taken as infinite (the partial
    /// field), or with such cells left out (the full field, as the features were computed
    /// before).
    fn features(
        belief: &BeliefGrid,
        pose: Cell,
        cells: &[Cell],
        field: &DistanceField,
        partial: bool,
    ) -> (SectorFeatures, Vec<Option<Path>>) {
        let costed: Vec<CostedFrontier> = cells
            .iter()
            .filter_map(|&cell| match field.dist(cell) {
                Some(cost) => Some(CostedFrontier { cell, cost }),
                None => partial.then_some(CostedFrontier {
                    cell,
                    cost: f64::INFINITY,
                }),
            })
            .collect();
        let f = SectorFeatures::compute(
            belief,
            pose,
            &costed,
            &[],
            6,
            &mut FeatureScratch::default(),
        );
        let paths = f
            .nearest
            .iter()
            .map(|t| t.and_then(|t| field.path_to(t)))
            .collect();
        (f, paths)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// The field that stops once every sector holding a reachable frontier cell has
        /// one gives the same sector features, and the same path to every sector's target,
        /// as the field over every reachable cell.
        #[test]
        fn the_sector_field_gives_the_features_of_the_full_field(
            (w, h) in (2u32..40, 2u32..40),
            codes in proptest::collection::vec(0u8..10, 1600),
            at in any::<proptest::sample::Index>(),
            optimistic in any::<bool>(),
        ) {
            let mut belief = Grid::new(w, h, Belief::Unknown);
            for idx in 0..belief.len() {
                belief[idx] = match codes[idx] {
                    0..=1 => Belief::Occupied,
                    2..=3 => Belief::Unknown,
                    _ => Belief::Free,
                };
            }
            let pose = belief.cell_of(at.index(belief.len()));
            belief.set(pose, Belief::Free);
            let traversal = if optimistic { Traversal::Optimistic } else { Traversal::KnownFree };
            let (cells, partial, targets) = with_ctx(&belief, pose, &[], 1, traversal, |ctx| {
                let cells = ctx.reachable_frontiers().to_vec();
                let partial = features(&belief, pose, &cells, ctx.sector_field(), true);
                let targets: Vec<Option<Path>> =
                    partial.0.nearest.iter().map(|t| t.and_then(|t| ctx.path_to(t))).collect();
                (cells, partial, targets)
            });
            let mut full_field = DistanceField::new();
            full_field.compute(&belief, pose, traversal);
            let full = features(&belief, pose, &cells, &full_field, false);
            prop_assert_eq!(&partial.0, &full.0);
            prop_assert_eq!(&partial.1, &full.1);
            prop_assert_eq!(&targets, &full.1);
        }
    }
}
