//! Criterion benchmarks of the exploration hot path: the ray-casting sensor, belief updates
//! and merges, frontier extraction and clustering, A* and Dijkstra, and coverage tracking;
//! plus map generation of large maps with and without the realism knobs (training draws a
//! new map every episode).
//!
//! Worlds come from the map generator (`gen:office:seed=1`, about 200x200, and its
//! 1000x1000 variant). Beliefs are realistic partial explorations: the union of noise-free
//! scans from poses every few cells along an A* path through the building. Measurement times
//! are short so that `cargo bench -p shared` stays quick.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shared::belief::{apply_scan, merge};
use shared::coverage::CoverageTracker;
use shared::frontier::{FrontierClusterer, frontier_cells};
use shared::grid::{Belief, BeliefGrid, Cell, Grid, Truth, TruthGrid};
use shared::plan::{DistanceField, Planner, Traversal};
use shared::sensor::{Sensor, SensorConfig};
use std::hint::black_box;
use std::time::Duration;

/// Cells between two scan poses along the exploration path.
const POSE_SPACING: usize = 6;
/// Number of scan poses of a partial belief.
const N_POSES: usize = 40;

/// A loaded world: ground truth and its reachable mask.
struct World {
    name: &'static str,
    truth: TruthGrid,
    reachable: Grid<bool>,
}

/// Rooms on a regular grid with door gaps, used only if the map generator fails.
fn synthetic_building(size: u32) -> (TruthGrid, Grid<bool>) {
    const ROOM: i32 = 25;
    let mut truth = Grid::new(size, size, Truth::Free);
    let last = size as i32 - 1;
    for y in 0..size as i32 {
        for x in 0..size as i32 {
            let border = x == 0 || y == 0 || x == last || y == last;
            let door = |t: i32| (10..14).contains(&(t % ROOM));
            let wall = (x % ROOM == 0 && !door(y)) || (y % ROOM == 0 && !door(x));
            if border || wall {
                truth.set(Cell::new(x, y), Truth::Occupied);
            }
        }
    }
    let reachable = truth.map(|t| t == Truth::Free);
    (truth, reachable)
}

fn world(name: &'static str, spec: &str, fallback_size: u32) -> World {
    let (truth, reachable) = match shared::map::load(spec) {
        Ok(map) => (map.truth, map.reachable),
        Err(_) => synthetic_building(fallback_size),
    };
    World {
        name,
        truth,
        reachable,
    }
}

/// The reachable cell closest (Euclidean, ties row-major) to `target`.
fn reachable_near(world: &World, target: Cell) -> Cell {
    world
        .reachable
        .iter()
        .filter(|&(_, r)| r)
        .map(|(c, _)| c)
        .min_by_key(|c| c.dist_sq(target))
        .expect("maps have reachable cells")
}

/// The ground truth as a fully known belief map.
fn known_map(world: &World) -> BeliefGrid {
    world.truth.map(Belief::from)
}

/// Corner-to-corner start and goal on the reachable space.
fn corners(world: &World) -> (Cell, Cell) {
    let (w, h) = (world.truth.width() as i32, world.truth.height() as i32);
    (
        reachable_near(world, Cell::new(0, 0)),
        reachable_near(world, Cell::new(w - 1, h - 1)),
    )
}

/// Poses every `POSE_SPACING` cells along the corner-to-corner path, starting at `offset`.
fn poses(world: &World, offset: usize) -> Vec<Cell> {
    let (start, goal) = corners(world);
    let path = Planner::new()
        .astar(&known_map(world), start, goal, Traversal::KnownFree)
        .expect("corners are connected");
    path.cells
        .iter()
        .copied()
        .skip(offset)
        .step_by(POSE_SPACING)
        .take(N_POSES)
        .collect()
}

/// A partial belief: the union of scans from `poses`.
fn explored(world: &World, sensor: &mut Sensor, poses: &[Cell]) -> BeliefGrid {
    let mut belief = Grid::new(world.truth.width(), world.truth.height(), Belief::Unknown);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut scan = Vec::new();
    for &pose in poses {
        scan.clear();
        sensor.scan(&world.truth, pose, 0.0, &mut rng, &mut scan);
        apply_scan(&mut belief, &scan);
    }
    belief
}

fn config() -> Criterion {
    Criterion::default()
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
}

fn benches(c: &mut Criterion) {
    let worlds = [
        world("200", shared::map::DEFAULT_MAP_SPEC, 200),
        world("1000", "gen:office:seed=1:size=1000x1000", 1000),
    ];
    let mut sensor = Sensor::new(SensorConfig::default());
    let mut noisy = Sensor::new(SensorConfig {
        noise_std: 1.0,
        ..SensorConfig::default()
    });
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut scan = Vec::with_capacity(8192);
    let mut planner = Planner::new();
    let mut field = DistanceField::new();
    let mut clusterer = FrontierClusterer::new();
    let mut frontier = Vec::new();
    let mut clusters = Vec::new();

    for world in &worlds {
        let id = |what: &str| format!("{what}/{}", world.name);
        let route = poses(world, 0);
        let belief = explored(world, &mut sensor, &route);
        let other = explored(world, &mut sensor, &poses(world, POSE_SPACING / 2));
        let pose = route[route.len() / 2];

        if world.name == "200" {
            c.bench_function("sensor/scan_r40", |b| {
                b.iter(|| {
                    scan.clear();
                    sensor.scan(black_box(&world.truth), pose, 0.0, &mut rng, &mut scan);
                    black_box(scan.len())
                })
            });
            let open = Grid::new(200, 200, Truth::Free);
            c.bench_function("sensor/scan_r40_open_space", |b| {
                b.iter(|| {
                    scan.clear();
                    sensor.scan(
                        black_box(&open),
                        Cell::new(100, 100),
                        0.0,
                        &mut rng,
                        &mut scan,
                    );
                    black_box(scan.len())
                })
            });
            c.bench_function("sensor/scan_r40_noisy", |b| {
                b.iter(|| {
                    scan.clear();
                    noisy.scan(black_box(&world.truth), pose, 0.0, &mut rng, &mut scan);
                    black_box(scan.len())
                })
            });

            scan.clear();
            sensor.scan(&world.truth, pose, 0.0, &mut rng, &mut scan);
            let mut updated = belief.clone();
            c.bench_function("belief/apply_scan", |b| {
                b.iter(|| black_box(apply_scan(&mut updated, black_box(&scan))))
            });

            let mut tracker = CoverageTracker::new(&world.reachable, 2);
            c.bench_function("coverage/observe_scan", |b| {
                b.iter(|| black_box(tracker.observe(0, black_box(&scan))))
            });
        }

        c.bench_function(&id("frontier/extract"), |b| {
            b.iter(|| {
                frontier_cells(black_box(&belief), &mut frontier);
                black_box(frontier.len())
            })
        });
        frontier_cells(&belief, &mut frontier);
        c.bench_function(&id("frontier/cluster"), |b| {
            b.iter(|| {
                clusterer.cluster(belief.width(), belief.height(), &frontier, &mut clusters);
                black_box(clusters.len())
            })
        });

        let known = known_map(world);
        let (start, goal) = corners(world);
        c.bench_function(&id("plan/astar_corner_to_corner"), |b| {
            b.iter(|| {
                black_box(planner.astar(black_box(&known), start, goal, Traversal::KnownFree))
            })
        });
        c.bench_function(&id("plan/dijkstra_field"), |b| {
            b.iter(|| field.compute(black_box(&known), start, Traversal::KnownFree))
        });
        let here = route[route.len() - 1];
        c.bench_function(&id("plan/nearest_frontier"), |b| {
            b.iter(|| {
                black_box(planner.nearest(
                    black_box(&belief),
                    here,
                    Traversal::KnownFree,
                    &frontier,
                ))
            })
        });

        let mut into = belief.clone();
        c.bench_function(&id("belief/merge"), |b| {
            b.iter(|| black_box(merge(&mut into, black_box(&other))))
        });
    }
}

/// Generation of 500x500 maps, plain and with every realism knob at 1.
fn generation(c: &mut Criterion) {
    let all_knobs = "clutter=1:ragged=1:pillars=1:corridors=1:outline=1";
    let obstacles = "clutter=1:ragged=1:pillars=1";
    let specs = [
        (
            "map/generate_500_office",
            "gen:office:seed=3:size=500x500".to_string(),
        ),
        (
            "map/generate_500_office_obstacle_knobs",
            format!("gen:office:seed=3:size=500x500:{obstacles}"),
        ),
        (
            "map/generate_500_office_all_knobs",
            format!("gen:office:seed=3:size=500x500:{all_knobs}"),
        ),
        (
            "map/generate_500_hospital_0.1_all_knobs",
            format!("gen:hospital:seed=3:size=500x500:resolution=0.1:{all_knobs}"),
        ),
        (
            "map/generate_500_house_0.2",
            "gen:house:seed=3:size=500x500:resolution=0.2".to_string(),
        ),
        (
            "map/generate_500_house_0.2_all_knobs",
            format!("gen:house:seed=3:size=500x500:resolution=0.2:{all_knobs}"),
        ),
    ];
    for (name, spec) in specs {
        c.bench_function(name, |b| {
            b.iter(|| black_box(shared::map::load(black_box(&spec)).map(|m| m.n_reachable)))
        });
    }
}

criterion_group! {
    name = hot_path;
    config = config();
    targets = benches, generation
}
criterion_main!(hot_path);
