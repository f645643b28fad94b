//! Generator invariants: reachability, wall thickness, border, determinism, room kinds, and
//! what still holds with the realism knobs on.

use super::*;
use crate::grid::Cell;
use crate::map::{MapSpec, border_is_occupied, load};
use proptest::prelude::*;

fn generated(spec: &str) -> WorldMap {
    load(spec).unwrap_or_else(|e| panic!("{spec}: {e}"))
}

/// Occupied cells with free cells on two opposite sides: walls only one cell thick.
fn thin_wall_cells(truth: &TruthGrid) -> Vec<Cell> {
    let free = |c: Cell| truth.get(c) == Some(Truth::Free);
    truth
        .iter()
        .filter(|&(c, t)| {
            t == Truth::Occupied
                && ((free(c.offset(-1, 0)) && free(c.offset(1, 0)))
                    || (free(c.offset(0, -1)) && free(c.offset(0, 1))))
        })
        .map(|(c, _)| c)
        .collect()
}

/// Free cells that lie in no fully free 3x3 window: passages (doors) narrower than
/// [`plan::MIN_DOOR_CELLS`] cells.
fn narrow_passage_cells(truth: &TruthGrid) -> Vec<Cell> {
    let side = plan::MIN_DOOR_CELLS;
    let free = |c: Cell| truth.get(c) == Some(Truth::Free);
    let window_free =
        |corner: Cell| (0..side).all(|dy| (0..side).all(|dx| free(corner.offset(dx, dy))));
    truth
        .iter()
        .filter(|&(c, t)| {
            t == Truth::Free
                && !(0..side).any(|dy| (0..side).any(|dx| window_free(c.offset(-dx, -dy))))
        })
        .map(|(c, _)| c)
        .collect()
}

/// Checks every invariant the generator promises for maps without obstacle knobs (and for
/// the structure of every map, before its obstacles).
#[track_caller]
fn check_invariants(map: &WorldMap) {
    let name = &map.name;
    assert!(
        border_is_occupied(&map.truth),
        "{name}: border has a free cell"
    );
    assert_eq!(
        map.n_reachable,
        map.n_free(),
        "{name}: unreachable free cells"
    );
    let thin = thin_wall_cells(&map.truth);
    assert!(
        thin.is_empty(),
        "{name}: 1-cell walls at {:?}",
        &thin[..thin.len().min(5)]
    );
    let narrow = narrow_passage_cells(&map.truth);
    assert!(
        narrow.is_empty(),
        "{name}: narrow passages at {:?}",
        &narrow[..narrow.len().min(5)]
    );
    assert!(!map.rooms.is_empty(), "{name}: no rooms");
    for room in &map.rooms {
        for y in room.min.y..=room.max.y {
            for x in room.min.x..=room.max.x {
                assert!(
                    map.is_reachable(Cell::new(x, y)),
                    "{name}: room {room:?} not free"
                );
            }
        }
    }
}

/// The built and sealed plan of `spec` before its obstacles, as a map.
fn structure(spec: &GenSpec) -> WorldMap {
    let (truth, spaces, _) = lay_out(spec);
    let rooms = spaces.iter().map(Space::room).collect();
    WorldMap::from_truth(format!("{spec} (structure)"), truth, spec.resolution, rooms)
        .unwrap_or_else(|e| panic!("{spec}: {e}"))
}

/// Free cells of a structure outside every room: doors and corridor openings.
fn door_cells(structure: &WorldMap) -> Vec<Cell> {
    structure
        .truth
        .iter()
        .filter(|&(c, t)| t == Truth::Free && !structure.rooms.iter().any(|r| r.contains(c)))
        .map(|(c, _)| c)
        .collect()
}

/// Checks what the generator promises with realism knobs on:
/// - the structure (after `corridors`, `outline` and the big hall, before any obstacle)
///   keeps every invariant of [`check_invariants`]: border, reachability, walls of at least
///   2 cells, passages of at least 3 cells, rooms fully free;
/// - obstacles (`pillars`, `clutter`, `ragged`) only turn free cells occupied (no hole in
///   any wall), and may be one cell thin;
/// - the border is occupied and every free cell is reachable;
/// - every door and opening stays free and at least 3 cells wide (each of its cells lies in
///   a fully free 3x3 window);
/// - every room keeps free cells.
#[track_caller]
fn check_knobbed_invariants(spec: &GenSpec) {
    let base = structure(spec);
    check_invariants(&base);
    let map = generate(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
    let name = &map.name;
    assert!(
        border_is_occupied(&map.truth),
        "{name}: border has a free cell"
    );
    assert_eq!(
        map.n_reachable,
        map.n_free(),
        "{name}: unreachable free cells"
    );
    let opened: Vec<Cell> = map
        .truth
        .iter()
        .filter(|&(c, t)| t == Truth::Free && base.truth[c] != Truth::Free)
        .map(|(c, _)| c)
        .collect();
    assert!(opened.is_empty(), "{name}: walls opened at {opened:?}");
    let side = plan::MIN_DOOR_CELLS;
    let free = |c: Cell| map.truth.get(c) == Some(Truth::Free);
    let window_free =
        |corner: Cell| (0..side).all(|dy| (0..side).all(|dx| free(corner.offset(dx, dy))));
    for door in door_cells(&base) {
        let wide = (0..side).any(|dy| (0..side).any(|dx| window_free(door.offset(-dx, -dy))));
        assert!(wide, "{name}: door cell {door:?} blocked or narrowed");
    }
    assert_eq!(map.rooms, base.rooms, "{name}: obstacles changed the rooms");
    for room in &map.rooms {
        let any_free = (room.min.y..=room.max.y)
            .any(|y| (room.min.x..=room.max.x).any(|x| map.is_reachable(Cell::new(x, y))));
        assert!(any_free, "{name}: room {room:?} filled");
    }
}

/// `spec` with `knob` at `level` and every other knob at 0.
fn with_knob(spec: &str, knob: Knob, level: f64) -> GenSpec {
    let Ok(MapSpec::Generated(mut g)) = MapSpec::parse(spec) else {
        panic!("{spec} is not a generator spec")
    };
    g.realism = Realism::default();
    *g.realism.knob_mut(knob) = level;
    g
}

fn kinds(map: &WorldMap) -> Vec<&str> {
    let mut kinds: Vec<&str> = map.rooms.iter().map(|r| r.name.as_str()).collect();
    kinds.sort_unstable();
    kinds.dedup();
    kinds
}

/// FNV-1a over the grid, for snapshotting maps compactly.
fn fingerprint(map: &WorldMap) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &t in map.truth.cells() {
        hash ^= t as u64;
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!(
        "{}x{} free={} rooms={} hash={hash:016x}",
        map.width(),
        map.height(),
        map.n_free(),
        map.rooms.len()
    )
}

#[test]
fn invariant_checks_catch_thin_walls_and_narrow_doors() {
    // A one-cell wall stub, with room to pass under it.
    let map = WorldMap::from_ascii(
        "
##########
#...#....#
#...#....#
#........#
#........#
#........#
##########",
        0.05,
    )
    .expect("free cells");
    assert_eq!(
        thin_wall_cells(&map.truth),
        vec![Cell::new(4, 1), Cell::new(4, 2)]
    );
    assert_eq!(narrow_passage_cells(&map.truth), Vec::<Cell>::new());
    // A one-cell-wide door in a three-cell wall.
    let door = WorldMap::from_ascii(
        "
#########
#...###.#
#.......#
#...###.#
#########",
        0.05,
    )
    .expect("free cells");
    assert_eq!(
        narrow_passage_cells(&door.truth),
        vec![
            Cell::new(7, 1),
            Cell::new(4, 2),
            Cell::new(5, 2),
            Cell::new(6, 2),
            Cell::new(7, 2),
            Cell::new(7, 3)
        ]
    );
}

#[test]
fn default_map_is_an_office_of_the_paper_scale() {
    let map = generated(crate::map::DEFAULT_MAP_SPEC);
    assert_eq!((map.width(), map.height()), (200, 200));
    assert_eq!(map.resolution, 0.05);
    assert_eq!(map.name, "gen:office:seed=1:size=200x200:resolution=0.05");
    check_invariants(&map);
    let k = kinds(&map);
    assert!(k.contains(&"corridor") && k.contains(&"office"), "{k:?}");
    assert!(map.rooms.len() >= 5, "{} rooms", map.rooms.len());
}

#[test]
fn default_maps_do_not_change_by_accident() {
    let all: Vec<String> = families()
        .iter()
        .map(|f| fingerprint(&generated(&f.example_spec())))
        .collect();
    expect_test::expect![[r#"
        200x200 free=35836 rooms=6 hash=c858105ecb454beb
        200x200 free=35850 rooms=8 hash=9b81c8990fcaa039
        480x200 free=88300 rooms=10 hash=16ed2424a92f7515"#]]
    .assert_eq(&all.join("\n"));
}

#[test]
fn knobbed_maps_do_not_change_by_accident() {
    let all: Vec<String> = families()
        .iter()
        .map(|f| {
            let spec = format!(
                "{}:size=400x300:resolution=0.1:clutter=0.5:ragged=0.5:pillars=0.5:\
                 corridors=0.5:outline=0.5",
                f.example_spec()
            );
            fingerprint(&generated(&spec))
        })
        .collect();
    expect_test::expect![[r#"
        400x300 free=41406 rooms=20 hash=6f01e28c38384631
        400x300 free=101236 rooms=81 hash=8772bdd149426195
        400x300 free=42233 rooms=16 hash=cf8b06b4118cb61a"#]]
    .assert_eq(&all.join("\n"));
}

#[test]
fn every_family_has_its_room_kinds() {
    let office = generated("gen:office:seed=2:size=400x400");
    check_invariants(&office);
    let k = kinds(&office);
    assert!(
        k.contains(&"corridor") && k.contains(&"office"),
        "office: {k:?}"
    );

    let house = generated("gen:house:seed=2");
    check_invariants(&house);
    let k = kinds(&house);
    for kind in ["living_room", "kitchen", "bathroom"] {
        assert!(k.contains(&kind), "house lacks {kind}: {k:?}");
    }
    assert!(house.rooms.len() >= 4, "house: {} rooms", house.rooms.len());

    let hospital = generated("gen:hospital:seed=2");
    check_invariants(&hospital);
    let k = kinds(&hospital);
    for kind in ["corridor", "patient_room", "hall", "lobby"] {
        assert!(k.contains(&kind), "hospital lacks {kind}: {k:?}");
    }
}

#[test]
fn largest_maps_keep_the_invariants() {
    for family in families() {
        let map = generated(&format!("gen:{}:seed=5:size=1000x1000", family.name));
        check_invariants(&map);
        assert!(
            map.rooms.len() > 30,
            "{}: {} rooms",
            map.name,
            map.rooms.len()
        );
    }
}

#[test]
fn seeds_change_the_plan() {
    let a = generated("gen:office:seed=1");
    let b = generated("gen:office:seed=2");
    assert_ne!(a.truth, b.truth);
}

#[test]
fn rooms_keep_their_metric_size_across_resolutions() {
    // At 0.1 m/cell the same 200x200 cells hold a 20 m floor: more rooms than at 0.05.
    let fine = generated("gen:office:seed=3:size=200x200:resolution=0.05");
    let coarse = generated("gen:office:seed=3:size=200x200:resolution=0.1");
    check_invariants(&coarse);
    assert!(coarse.rooms.len() > fine.rooms.len());
}

#[test]
fn family_names_round_trip() {
    for info in families() {
        assert_eq!(Family::from_name(info.name), Some(info.family));
        assert_eq!(info.family.name(), info.name);
        let spec = MapSpec::parse(&info.example_spec()).expect("example parses");
        assert!(matches!(spec, MapSpec::Generated(g) if g.family == info.family));
    }
    assert_eq!(Family::from_name("castle"), None);
}

#[test]
fn every_knob_changes_the_grid() {
    // Floors big enough for the knob to have room to act: corridor wings and outlines need
    // a building of some tens of metres, pillared halls rooms of 40 m2 (which houses
    // rarely have, so houses are not asked for pillars).
    let office = "gen:office:size=400x300:resolution=0.1";
    let house = "gen:house:size=200x200:resolution=0.05";
    let hospital = "gen:hospital:size=600x400:resolution=0.08";
    let cases = [
        (Knob::Clutter, [office, house, hospital]),
        (Knob::Ragged, [office, house, hospital]),
        (Knob::Pillars, [office, hospital, "gen:office"]),
        (Knob::Corridors, [office, house, hospital]),
        (Knob::Outline, [office, house, hospital]),
    ];
    for (knob, specs) in cases {
        for spec in specs {
            for seed in 1..=3 {
                let spec = format!("{spec}:seed={seed}");
                let plain = generated(&spec);
                let knobbed = generate(&with_knob(&spec, knob, 1.0)).expect("generates");
                assert!(
                    plain.truth != knobbed.truth,
                    "{spec}: {} changes nothing",
                    knob.name()
                );
            }
        }
    }
}

/// The share of a plan's space area that survives building and sealing.
fn kept_after_sealing(spec: &GenSpec) -> f64 {
    let planned: i64 = plan_for(spec)
        .0
        .spaces()
        .iter()
        .map(|s| s.rect.area())
        .sum();
    let kept: i64 = lay_out(spec).1.iter().map(|s| s.rect.area()).sum();
    kept as f64 / planned as f64
}

#[test]
fn long_corridors_stay_one_network() {
    // With fewer cross corridors, parallel corridors would meet only through rooms (which
    // get one door each, so never join them); the knob links them, so that sealing loses
    // (almost) nothing.
    for spec in [
        "gen:office:size=500x500:resolution=0.1",
        "gen:office:size=1000x600:resolution=0.2",
        "gen:house:size=400x400:resolution=0.1",
    ] {
        for seed in 1..=6 {
            let spec = with_knob(&format!("{spec}:seed={seed}"), Knob::Corridors, 1.0);
            let (plan, _) = plan_for(&spec);
            let predicted = plan.connected_area_fraction();
            assert!(predicted > 0.97, "{spec}: only {predicted} connected");
            let kept = kept_after_sealing(&spec);
            assert!(kept > 0.97, "{spec}: sealing kept only {kept}");
        }
    }
}

#[test]
fn outlines_keep_the_building_connected() {
    // An outline that would cut the building apart is drawn again.
    for family in families() {
        for seed in 1..=8 {
            let spec = format!(
                "gen:{}:seed={seed}:size=400x300:resolution=0.1",
                family.name
            );
            let spec = with_knob(&spec, Knob::Outline, 1.0);
            let kept = kept_after_sealing(&spec);
            assert!(kept > 0.85, "{spec}: sealing kept only {kept}");
        }
    }
}

#[test]
fn knobs_at_zero_change_nothing() {
    let spec = "gen:hospital:seed=4";
    let explicit = generated(&format!(
        "{spec}:clutter=0:ragged=0:pillars=0:corridors=0:outline=0"
    ));
    assert_eq!(explicit.truth, generated(spec).truth);
    assert_eq!(explicit.name, generated(spec).name);
}

#[test]
fn obstacle_knobs_leave_the_layout_in_place() {
    // Clutter and ragged walls draw from their own streams after the plan is built: the
    // structure under them is the knob-free map, and they only add occupied cells.
    for family in families() {
        let plain = generated(&format!("gen:{}:seed=6", family.name));
        let mut spec = with_knob(&format!("gen:{}:seed=6", family.name), Knob::Clutter, 1.0);
        spec.realism.ragged = 1.0;
        assert_eq!(structure(&spec).truth, plain.truth, "{spec}");
        let knobbed = generate(&spec).expect("generates");
        assert!(knobbed.n_free() < plain.n_free(), "{spec}");
        check_knobbed_invariants(&spec);
    }
}

#[test]
fn big_knobbed_maps_keep_the_invariants() {
    for family in families() {
        for res in ["0.02", "0.1", "0.2"] {
            let spec = format!("gen:{}:seed=7:size=500x500:resolution={res}", family.name);
            let Ok(MapSpec::Generated(mut g)) = MapSpec::parse(&spec) else {
                panic!("{spec}")
            };
            g.realism = Realism::uniform(1.0);
            check_knobbed_invariants(&g);
        }
    }
}

#[test]
fn outlines_never_leave_corridors_facing_through_a_narrow_gap() {
    // Found by the property test below: a cut trimmed a hall until it overlapped the next
    // one by a single cell, which the builder opened as a one-cell passage.
    let spec = "gen:house:seed=4125208311325203771:size=362x289:resolution=0.2:\
                corridors=0.033613063518306695:outline=0.807089316232015";
    let Ok(MapSpec::Generated(g)) = MapSpec::parse(spec) else {
        panic!("{spec}")
    };
    check_knobbed_invariants(&g);
}

fn any_spec() -> impl Strategy<Value = GenSpec> {
    let family = prop::sample::select(vec![Family::Office, Family::House, Family::Hospital]);
    let resolution = prop::sample::select(vec![0.02, 0.05, 0.1, 0.2]);
    (family, any::<u64>(), 100u32..=400, 100u32..=400, resolution).prop_map(
        |(family, seed, width, height, resolution)| GenSpec {
            seed,
            width,
            height,
            resolution,
            ..GenSpec::new(family)
        },
    )
}

/// A spec with every knob drawn: each is 0 a third of the time, otherwise in (0, 1].
fn any_knobbed_spec() -> impl Strategy<Value = GenSpec> {
    let level = prop_oneof![Just(0.0), 0.01f64..=1.0, 0.01f64..=1.0];
    (
        any_spec(),
        [
            level.clone(),
            level.clone(),
            level.clone(),
            level.clone(),
            level,
        ],
    )
        .prop_map(|(spec, levels)| {
            let mut realism = Realism::default();
            for (knob, level) in Knob::ALL.into_iter().zip(levels) {
                *realism.knob_mut(knob) = level;
            }
            GenSpec { realism, ..spec }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn knobbed_maps_keep_their_invariants(spec in any_knobbed_spec()) {
        check_knobbed_invariants(&spec);
    }

    #[test]
    fn knobbed_specs_round_trip_through_their_printed_form(spec in any_knobbed_spec()) {
        let printed = spec.to_string();
        let parsed = MapSpec::parse(&printed).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(parsed, MapSpec::Generated(spec));
    }

    #[test]
    fn knobbed_generation_is_deterministic(spec in any_knobbed_spec()) {
        let a = generate(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let b = generate(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(a.truth, b.truth);
        prop_assert_eq!(a.rooms, b.rooms);
    }

    #[test]
    fn generated_maps_keep_every_invariant(spec in any_spec()) {
        let map = generate(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        check_invariants(&map);
        prop_assert_eq!((map.width(), map.height()), (spec.width, spec.height));
    }

    #[test]
    fn generation_is_deterministic(spec in any_spec()) {
        let a = generate(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let b = generate(&spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(a.truth, b.truth);
        prop_assert_eq!(a.rooms, b.rooms);
    }
}
