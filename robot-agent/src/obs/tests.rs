//! Observation encoding: frame layout, aux features, and size invariance.

use super::*;
use proptest::prelude::*;
use shared::frontier::frontier_cells;
use shared::grid::Grid;
use shared::plan::{DistanceField, Traversal};

/// The aux vector and the frame of a robot at `pose`, through the same steps the learned
/// policy takes (frontier cells, distance field, sector features).
fn observe(
    belief: &BeliefGrid,
    pose: Cell,
    mates: &[MateView],
    range: u32,
    spec: &ObsSpec,
) -> (Vec<f32>, Vec<f32>) {
    let mut cells = Vec::new();
    frontier_cells(belief, &mut cells);
    cells.retain(|&c| c != pose);
    let mut field = DistanceField::new();
    field.compute(belief, pose, Traversal::KnownFree);
    let costed: Vec<CostedFrontier> = cells
        .iter()
        .filter_map(|&cell| field.dist(cell).map(|cost| CostedFrontier { cell, cost }))
        .collect();
    let sectors = SectorFeatures::compute(
        belief,
        pose,
        &costed,
        mates,
        range,
        &mut FeatureScratch::default(),
    );
    let mut aux = vec![0.0; AUX_DIM];
    encode_aux(&sectors, range, &mut aux);
    let mut frame = vec![0.0; spec.frame_len()];
    encode_frame(belief, pose, mates, spec, &mut frame);
    (aux, frame)
}

/// The local view (view 1) of a frame, channel by channel.
fn local_view(frame: &[f32], spec: &ObsSpec) -> Vec<f32> {
    let (c, h, w) = spec.frame_dims();
    let mut out = Vec::new();
    for ch in 0..c {
        for y in 0..h {
            let row = (ch * h + y) * w + spec.size;
            out.extend_from_slice(&frame[row..row + spec.size]);
        }
    }
    out
}

#[test]
fn frame_channels_are_fractions_and_mark_self_and_mates_in_both_views() {
    let mut b = Grid::new(16, 8, Belief::Unknown);
    for x in 0..8 {
        for y in 0..8 {
            b.set(Cell::new(x, y), Belief::Free);
        }
    }
    let mates = [MateView {
        pose: Some(Cell::new(12, 2)),
        target: None,
    }];
    let spec = ObsSpec {
        size: 8,
        frames: 1,
        local_window: 16,
        mates_channel: true,
    };
    let mut out = vec![0.0; spec.frame_len()];
    encode_frame(&b, Cell::new(1, 1), &mates, &spec, &mut out);
    let (_, h, w) = spec.frame_dims();
    assert_eq!((h, w), (8, 16));
    let plane = h * w;
    // Every block's free + occupied + unknown fractions sum to 1, in both views.
    for blk in 0..plane {
        let s = out[blk] + out[plane + blk] + out[2 * plane + blk];
        assert!((s - 1.0).abs() < 1e-6, "block {blk}: {s}");
    }
    // Global view: the map is 16 wide, 2 cells per block; the bottom half is padding.
    assert_eq!(out[CH_OCCUPIED * plane + 7 * w], 1.0);
    assert_eq!(out[CH_FREE * plane], 1.0);
    assert_eq!(out[CH_SELF * plane], 1.0);
    assert_eq!(out[CH_MATES * plane + w + 6], 1.0);
    // Local view (columns 8..16): a 16-cell window centred on (1, 1) in 2-cell blocks; the
    // robot sits in the window's centre block (4, 4), the teammate at window cell (19, 9)
    // is outside it, and cells left of the map are walls.
    assert_eq!(out[CH_SELF * plane + 4 * w + 8 + 4], 1.0);
    assert_eq!(
        out[CH_MATES * plane..(CH_MATES + 1) * plane]
            .iter()
            .enumerate()
            .filter(|&(i, &v)| v > 0.0 && i % w >= 8)
            .count(),
        0
    );
    assert_eq!(out[CH_OCCUPIED * plane + 4 * w + 8], 1.0);
    assert_eq!(out[CH_FREE * plane + 4 * w + 8 + 4], 1.0);
}

#[test]
fn without_the_teammate_channel_frames_have_four_channels() {
    let spec = ObsSpec {
        mates_channel: false,
        ..ObsSpec::default()
    };
    assert_eq!(spec.channels(), 4);
    assert_eq!(spec.frame_len(), 4 * 32 * 64);
    let b = Grid::new(50, 50, Belief::Free);
    let mates = [MateView {
        pose: Some(Cell::new(3, 3)),
        target: None,
    }];
    let mut out = vec![0.0; spec.frame_len()];
    encode_frame(&b, Cell::new(25, 25), &mates, &spec, &mut out);
    assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn spec_validation_names_the_problem() {
    let bad = |f: fn(&mut ObsSpec)| {
        let mut s = ObsSpec::default();
        f(&mut s);
        s.validate()
    };
    assert_eq!(bad(|s| s.size = 12), Err(ObsSpecError::Size(12)));
    assert_eq!(bad(|s| s.frames = 0), Err(ObsSpecError::Frames));
    assert_eq!(
        bad(|s| s.local_window = 100),
        Err(ObsSpecError::Window {
            window: 100,
            size: 32
        })
    );
    assert_eq!(ObsSpec::default().validate(), Ok(()));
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

/// A room of known free cells with unknown space beyond its open right side.
fn room_with_an_opening() -> (BeliefGrid, Cell) {
    let mut b = Grid::new(120, 60, Belief::Unknown);
    for y in 10..50 {
        for x in 10..60 {
            let wall = y == 10 || y == 49 || x == 10;
            b.set(
                Cell::new(x, y),
                if wall { Belief::Occupied } else { Belief::Free },
            );
        }
    }
    (b, Cell::new(20, 30))
}

#[test]
fn exactly_the_cheapest_sector_is_marked_nearest_and_empty_sectors_read_as_far() {
    let (b, pose) = room_with_an_opening();
    let (aux, _) = observe(&b, pose, &[], 40, &ObsSpec::default());
    let sector = |k: usize, f: usize| aux[GLOBAL_FEATURES + SECTOR_FEATURES * k + f];
    let nearest: Vec<usize> = (0..N_SECTORS)
        .filter(|&k| sector(k, SF_IS_NEAREST) == 1.0)
        .collect();
    assert_eq!(nearest.len(), 1);
    let k = nearest[0];
    assert_eq!(sector(k, SF_EXTRA_COST), 0.0);
    for j in 0..N_SECTORS {
        if sector(j, SF_MASK) == 0.0 {
            assert_eq!((sector(j, SF_COST), sector(j, SF_EXTRA_COST)), (1.0, 1.0));
        } else {
            assert!(sector(j, SF_COST) >= sector(k, SF_COST));
        }
    }
    // The frontier is the opening on the right (x = 59): sectors pointing left are empty.
    assert_eq!(sector(4, SF_MASK), 0.0);
    assert!(aux.iter().all(|v| (0.0..=1.0).contains(v)), "{aux:?}");
}

#[test]
fn a_teammate_at_the_target_is_seen_in_its_sector_features() {
    let (b, pose) = room_with_an_opening();
    let (alone, _) = observe(&b, pose, &[], 40, &ObsSpec::default());
    let mate = MateView {
        pose: Some(Cell::new(58, 30)),
        target: Some(Cell::new(59, 30)),
    };
    let (with, _) = observe(&b, pose, &[mate], 40, &ObsSpec::default());
    assert_eq!(alone[AUX_MATES_KNOWN], 0.0);
    assert_eq!(with[AUX_MATES_KNOWN], 1.0);
    let k = (0..N_SECTORS)
        .find(|&k| with[GLOBAL_FEATURES + SECTOR_FEATURES * k + SF_IS_NEAREST] == 1.0)
        .expect("a nearest sector");
    let at = |v: &[f32], f: usize| v[GLOBAL_FEATURES + SECTOR_FEATURES * k + f];
    assert_eq!(at(&alone, SF_MATE_NEAR_TARGET), 0.0);
    assert!(at(&with, SF_MATE_NEAR_TARGET) > 0.5);
    assert!(at(&with, SF_MATE_TARGET_NEAR) > 0.5);
}

#[test]
fn sector_features_do_not_depend_on_the_order_of_the_frontier_cells() {
    let (b, pose) = room_with_an_opening();
    let mut cells = Vec::new();
    frontier_cells(&b, &mut cells);
    let mut field = DistanceField::new();
    field.compute(&b, pose, Traversal::KnownFree);
    let mut costed: Vec<CostedFrontier> = cells
        .iter()
        .filter_map(|&cell| field.dist(cell).map(|cost| CostedFrontier { cell, cost }))
        .collect();
    let mut scratch = FeatureScratch::default();
    let a = SectorFeatures::compute(&b, pose, &costed, &[], 40, &mut scratch);
    costed.reverse();
    let z = SectorFeatures::compute(&b, pose, &costed, &[], 40, &mut scratch);
    assert_eq!(a, z);
}

/// A random local scene: a `side x side` patch of free, occupied and unknown cells inside
/// a ring of walls, with the robot on a free cell near its centre and maybe a teammate.
#[derive(Debug, Clone)]
struct Scene {
    side: i32,
    cells: Vec<Belief>,
    mate: Option<(i32, i32)>,
}

fn any_scene() -> impl Strategy<Value = Scene> {
    (20i32..60).prop_flat_map(|side| {
        let n = (side * side) as usize;
        (
            proptest::collection::vec(0u8..10, n),
            proptest::option::of((1..side - 1, 1..side - 1)),
        )
            .prop_map(move |(raw, mate)| Scene {
                side,
                cells: raw
                    .iter()
                    .map(|&v| match v {
                        0 => Belief::Occupied,
                        1..=2 => Belief::Unknown,
                        _ => Belief::Free,
                    })
                    .collect(),
                mate,
            })
    })
}

/// The scene placed at `(ox, oy)` in a `width x height` map whose other cells are walls;
/// returns the map, the robot's cell and the teammate.
fn embed(
    scene: &Scene,
    width: u32,
    height: u32,
    ox: i32,
    oy: i32,
) -> (BeliefGrid, Cell, Vec<MateView>) {
    let mut b = Grid::new(width, height, Belief::Occupied);
    let s = scene.side;
    for y in 0..s {
        for x in 0..s {
            let ring = x == 0 || y == 0 || x == s - 1 || y == s - 1;
            let state = if ring {
                Belief::Occupied
            } else {
                scene.cells[(y * s + x) as usize]
            };
            b.set(Cell::new(ox + x, oy + y), state);
        }
    }
    let pose = Cell::new(ox + s / 2, oy + s / 2);
    b.set(pose, Belief::Free);
    let mates = scene
        .mate
        .map(|(x, y)| MateView {
            pose: Some(Cell::new(ox + x, oy + y)),
            target: Some(Cell::new(ox + y, oy + x)),
        })
        .into_iter()
        .collect();
    (b, pose, mates)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// See: the generalization issue (#8). The same local scene embedded in two maps of
    /// different size gives the same aux vector and the same local view; only the global
    /// view may differ.
    #[test]
    fn the_same_local_scene_gives_the_same_local_features_at_any_map_size(
        scene in any_scene(),
        big in 300u32..600,
        offset in (0i32..200, 0i32..200),
        range in 10u32..50,
    ) {
        let spec = ObsSpec { size: 16, frames: 1, local_window: 64, mates_channel: true };
        let s = scene.side;
        let (small_map, small_pose, small_mates) = embed(&scene, s as u32 + 2, s as u32 + 2, 1, 1);
        let (ox, oy) = (offset.0 + 1, offset.1 + 1);
        let (big_map, big_pose, big_mates) = embed(&scene, big, big + 37, ox, oy);
        let (aux_small, frame_small) = observe(&small_map, small_pose, &small_mates, range, &spec);
        let (aux_big, frame_big) = observe(&big_map, big_pose, &big_mates, range, &spec);
        prop_assert_eq!(aux_small, aux_big);
        prop_assert_eq!(local_view(&frame_small, &spec), local_view(&frame_big, &spec));
    }
}

/// The frame as `encode_frame` built it before the global view's counts were kept between
/// frames (every cell of the padded map pooled at every frame): the oracle of
/// `a_kept_pooled_map_gives_the_frames_of_a_fresh_count`.
fn frame_by_cells(
    belief: &BeliefGrid,
    pose: Cell,
    mates: &[MateView],
    spec: &ObsSpec,
    out: &mut [f32],
) {
    let (_, size, width) = spec.frame_dims();
    debug_assert_eq!(out.len(), spec.frame_len());
    out.fill(0.0);
    let plane = size * width;
    let mut totals = vec![0u32; plane];
    // Global view: the padded square map in S x S blocks.
    let side = belief.width().max(belief.height()).max(1) as usize;
    let block_of = |v: usize| v * size / side;
    for y in 0..side {
        let row = block_of(y) * width;
        for x in 0..side {
            let b = row + block_of(x);
            totals[b] += 1;
            count_state(
                out,
                plane,
                b,
                state_or_wall(belief, Cell::new(x as i32, y as i32)),
            );
        }
    }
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

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// A pooled map kept across frames, with cells changing between them (and a map of
    /// another size in between), gives every frame exactly as pooling every cell afresh.
    #[test]
    fn a_kept_pooled_map_gives_the_frames_of_a_fresh_count(
        (w, h) in (1u32..70, 1u32..70),
        (w2, h2) in (1u32..30, 1u32..30),
        size in prop_oneof![Just(8usize), Just(16)],
        window in prop_oneof![Just(0usize), Just(16), Just(32)],
        mates_channel in any::<bool>(),
        batches in proptest::collection::vec(
            (
                proptest::collection::vec((any::<proptest::sample::Index>(), 0u8..3), 0..60),
                any::<proptest::sample::Index>(),
            ),
            1..6,
        ),
        switch_at in 0usize..6,
    ) {
        let spec = ObsSpec { size, frames: 1, local_window: window, mates_channel };
        prop_assert!(spec.validate().is_ok());
        let code = |c: u8| match c {
            0 => Belief::Unknown,
            1 => Belief::Free,
            _ => Belief::Occupied,
        };
        let mut pooled = PooledMap::default();
        let mut belief = Grid::new(w, h, Belief::Unknown);
        let mut other = Grid::new(w2, h2, Belief::Free);
        for (k, (changes, at)) in batches.into_iter().enumerate() {
            let map = if k == switch_at { &mut other } else { &mut belief };
            for (i, c) in changes {
                let idx = i.index(map.len());
                map[idx] = code(c);
            }
            let pose = map.cell_of(at.index(map.len()));
            let mates = [MateView { pose: Some(map.cell_of(0)), target: None }];
            let mut kept = vec![0.0; spec.frame_len()];
            encode_frame_with(map, pose, &mates, &spec, &mut pooled, &mut kept);
            let mut fresh = vec![0.0; spec.frame_len()];
            frame_by_cells(map, pose, &mates, &spec, &mut fresh);
            prop_assert_eq!(kept, fresh);
        }
    }
}

/// The fraction of unknown cells in the disc of radius `r` around `centre`, cell by cell
/// (off the map counts as known): the oracle of the row-wise `unknown_fraction`.
fn unknown_fraction_by_cells(belief: &BeliefGrid, centre: Cell, r: i32) -> f32 {
    let (mut seen, mut unknown) = (0u32, 0u32);
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy > r * r {
                continue;
            }
            seen += 1;
            if belief.get(centre.offset(dx, dy)) == Some(Belief::Unknown) {
                unknown += 1;
            }
        }
    }
    if seen == 0 {
        0.0
    } else {
        unknown as f32 / seen as f32
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// The unknown fractions near the robot (per sector) and around each sector's target,
    /// summed row by row, equal a count cell by cell, for robots anywhere on maps of any
    /// shape (discs reaching over every edge) and with a scratch reused across radii.
    #[test]
    fn unknown_fractions_by_rows_equal_a_count_by_cells(
        (w, h) in (1u32..50, 1u32..50),
        codes in proptest::collection::vec(0u8..3, 2500),
        at in any::<proptest::sample::Index>(),
        ranges in proptest::collection::vec(1u32..20, 1..3),
    ) {
        let mut belief = Grid::new(w, h, Belief::Unknown);
        for idx in 0..belief.len() {
            belief[idx] = match codes[idx] {
                0 => Belief::Unknown,
                1 => Belief::Free,
                _ => Belief::Occupied,
            };
        }
        let pose = belief.cell_of(at.index(belief.len()));
        let mut cells = Vec::new();
        frontier_cells(&belief, &mut cells);
        cells.retain(|&c| c != pose);
        let costed: Vec<CostedFrontier> = cells
            .iter()
            .map(|&cell| CostedFrontier { cell, cost: pose.dist(cell) })
            .collect();
        let mut scratch = FeatureScratch::default();
        for range in ranges {
            let f = SectorFeatures::compute(&belief, pose, &costed, &[], range, &mut scratch);
            let rn = (range * GAIN_RADIUS_FACTOR) as i32;
            let (mut seen, mut unknown) = ([0u32; N_SECTORS], [0u32; N_SECTORS]);
            for dy in -rn..=rn {
                for dx in -rn..=rn {
                    if dx * dx + dy * dy > rn * rn {
                        continue;
                    }
                    let c = pose.offset(dx, dy);
                    let Some(k) = sector_of(pose, c) else { continue };
                    seen[k] += 1;
                    if belief.get(c) == Some(Belief::Unknown) {
                        unknown[k] += 1;
                    }
                }
            }
            for k in 0..N_SECTORS {
                let want = if seen[k] > 0 { unknown[k] as f32 / seen[k] as f32 } else { 0.0 };
                prop_assert_eq!(f.unknown_near[k], want, "sector {} range {}", k, range);
                let gain = f.nearest[k].map_or(0.0, |t| unknown_fraction_by_cells(&belief, t, range as i32));
                prop_assert_eq!(f.target_gain[k], gain, "sector {} range {}", k, range);
            }
        }
    }
}
