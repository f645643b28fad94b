//! Loader tests: connectivity helpers, every real map in the repo's `maps/` folder, and one
//! test per error case, each checking the variant and that the message names the file.

use super::*;
use crate::grid::Truth;
use std::path::{Path, PathBuf};

const MAPS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../maps");

fn repo_map(rel: &str) -> String {
    format!("{MAPS_DIR}/{rel}")
}

/// A fresh scratch folder for one test's files, removed when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

fn scratch(test: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("dme-map-tests-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    Scratch(dir)
}

fn write(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, contents).expect("write scratch file");
    path
}

/// A binary PGM from rows of grey values.
fn pgm(rows: &[&[u8]]) -> Vec<u8> {
    let mut bytes = format!("P5\n{} {}\n255\n", rows[0].len(), rows.len()).into_bytes();
    for row in rows {
        bytes.extend_from_slice(row);
    }
    bytes
}

const GOOD_YAML: &str = "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n\
                         negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// Loads `path` and returns the error, checking that its message names `names`.
#[track_caller]
fn load_err(spec: &str, names: &Path) -> MapError {
    let err = load(spec).expect_err("load should fail");
    let msg = err.to_string();
    assert!(
        msg.contains(&names.display().to_string()),
        "message `{msg}` does not name {}",
        names.display()
    );
    err
}

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn components_are_four_connected() {
    // The two free areas touch only diagonally, which robots cannot pass.
    let map = WorldMap::from_ascii(
        "
#######
#...###
#...###
####..#
####..#
#######",
        0.05,
    )
    .expect("free cells");
    assert_eq!(map.n_reachable, 6);
    assert!(map.is_reachable(Cell::new(1, 1)));
    assert!(!map.is_reachable(Cell::new(4, 3)));
    assert_eq!(map.n_free(), 10);
    let small = reachable_from(&map.truth, Cell::new(4, 4));
    assert_eq!(small.cells().iter().filter(|&&r| r).count(), 4);
    assert!(
        reachable_from(&map.truth, Cell::new(0, 0))
            .cells()
            .iter()
            .all(|&r| !r)
    );
    assert!(
        reachable_from(&map.truth, Cell::new(-1, 3))
            .cells()
            .iter()
            .all(|&r| !r)
    );
}

#[test]
fn a_map_without_free_cells_is_an_error() {
    let err = WorldMap::from_ascii("###\n###", 0.05).expect_err("no free cell");
    assert!(matches!(err, MapError::NoFreeCell { .. }));
}

#[test]
fn every_map_in_the_repo_loads() {
    let mut n_maps = 0;
    for sub in ["ros", "houseexpo"] {
        let dir = Path::new(MAPS_DIR).join(sub);
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
            .expect("maps folder")
            .map(|e| e.expect("dir entry").path())
            .filter(|p| {
                matches!(
                    p.extension().and_then(|e| e.to_str()),
                    Some("yaml" | "json")
                )
            })
            .collect();
        entries.sort();
        for path in entries {
            let map = load(&path_str(&path)).unwrap_or_else(|e| panic!("{e:#?}"));
            let (w_m, h_m) = map.size_metres();
            let reachable_m2 = map.n_reachable as f64 * map.resolution * map.resolution;
            assert!(border_is_occupied(&map.truth), "{}", map.name);
            assert!(
                (10.0..3000.0).contains(&reachable_m2),
                "{}: {reachable_m2} m2 reachable",
                map.name
            );
            assert!(
                reachable_m2 <= w_m * h_m,
                "{}: more free area than the map",
                map.name
            );
            // Most free space of a real map is the explorable component.
            assert!(map.n_reachable * 10 >= map.n_free() * 7, "{}", map.name);
            n_maps += 1;
        }
    }
    assert_eq!(n_maps, 6);
}

#[test]
fn ros_maps_keep_their_resolution_and_can_be_resampled() {
    let native = load(&repo_map("ros/aws_small_house.yaml")).expect("loads");
    assert_eq!(native.resolution, 0.05);
    assert!(native.rooms.is_empty());
    let coarse = load(&repo_map("ros/aws_small_house.yaml:resolution=0.1")).expect("loads");
    assert_eq!(coarse.resolution, 0.1);
    let ratio = f64::from(native.width()) / f64::from(coarse.width());
    assert!((1.8..2.2).contains(&ratio), "width ratio {ratio}");
    // Conservative downsampling loses free area, never gains it.
    let native_m2 = native.n_free() as f64 * 0.05 * 0.05;
    let coarse_m2 = coarse.n_free() as f64 * 0.1 * 0.1;
    assert!(coarse_m2 <= native_m2, "{coarse_m2} > {native_m2}");
}

#[test]
fn margin_option_sets_the_wall_around_the_free_space() {
    let tight = load(&repo_map("ros/turtlebot3_world.yaml:margin=1")).expect("loads");
    let loose = load(&repo_map("ros/turtlebot3_world.yaml:margin=6")).expect("loads");
    assert_eq!(loose.width(), tight.width() + 10);
    assert_eq!(loose.height(), tight.height() + 10);
    assert_eq!(loose.n_reachable, tight.n_reachable);
}

#[test]
fn houseexpo_plans_rasterise_with_rooms() {
    let map = load(&repo_map("houseexpo/0004d52d1aeeb8ae6de39d6bd993e992.json")).expect("loads");
    assert_eq!(map.name, "0004d52d1aeeb8ae6de39d6bd993e992");
    assert_eq!(map.resolution, 0.05);
    // 10.07 x 8.06 m of polygon at 0.05 m plus a 2-cell margin.
    assert!((200..=210).contains(&map.width()), "width {}", map.width());
    assert!(
        (160..=170).contains(&map.height()),
        "height {}",
        map.height()
    );
    // room_num says 4, but room_category lists 3 boxes.
    assert_eq!(map.rooms.len(), 3);
    assert_eq!(map.n_reachable, map.n_free());
    let big = load(&repo_map("houseexpo/0a1b29dba355df2ab02630133187bfab.json")).expect("loads");
    // 7 rooms, 8 boxes: Bedroom has two.
    assert_eq!(big.rooms.len(), 8);
    assert!(big.rooms.iter().any(|r| r.name == "Bedroom"));
    let coarse = load(&repo_map(
        "houseexpo/0a1b29dba355df2ab02630133187bfab.json:resolution=0.1",
    ))
    .expect("loads");
    // Same extent at half the cells, give or take a rounding cell (margins excluded).
    let inner = |m: &WorldMap| m.width() - 4;
    assert!((inner(&coarse) * 2).abs_diff(inner(&big)) <= 2);
}

#[test]
fn a_small_pgm_map_follows_the_thresholds() {
    let dir = scratch("small_pgm");
    // 254 free, 205 unknown (a wall here), 0 occupied.
    let rows: [&[u8]; 4] = [
        &[0, 0, 0, 0, 0],
        &[0, 254, 254, 205, 0],
        &[0, 254, 254, 254, 0],
        &[0, 0, 0, 0, 0],
    ];
    write(&dir, "map.pgm", pgm(&rows));
    let yaml = write(&dir, "map.yaml", GOOD_YAML);
    let map = load(&path_str(&yaml)).expect("loads");
    assert_eq!(map.n_free(), 5);
    assert_eq!(map.n_reachable, 5);
    // Free box is 3x2; margin 2 on each side.
    assert_eq!((map.width(), map.height()), (7, 6));
    assert_eq!(map.truth[Cell::new(4, 2)], Truth::Occupied);

    let negated = write(
        &dir,
        "neg.yaml",
        GOOD_YAML.replace("negate: 0", "negate: 1"),
    );
    let map = load(&path_str(&negated)).expect("loads");
    // With negate, the 0-valued frame is free and the 254s are walls.
    assert_eq!(map.n_free(), 14);
}

#[test]
fn missing_map_file_is_a_read_error() {
    let dir = scratch("missing");
    let path = dir.join("nope.yaml");
    let err = load_err(&path_str(&path), &path);
    assert!(matches!(err, MapError::Read { .. }), "{err:?}");
    let json = dir.join("nope.json");
    let err = load_err(&path_str(&json), &json);
    assert!(matches!(err, MapError::Read { .. }), "{err:?}");
}

#[test]
fn malformed_yaml_is_a_yaml_error() {
    let dir = scratch("malformed");
    let path = write(&dir, "bad.yaml", "image: [unclosed\nresolution: 0.05\n");
    let err = load_err(&path_str(&path), &path);
    assert!(matches!(err, MapError::Yaml { .. }), "{err:?}");
    let wrong_type = write(&dir, "type.yaml", GOOD_YAML.replace("0.05", "fine"));
    let err = load_err(&path_str(&wrong_type), &wrong_type);
    assert!(matches!(err, MapError::Yaml { .. }), "{err:?}");
}

#[test]
fn missing_required_keys_are_named() {
    let dir = scratch("keys");
    for key in ["image", "resolution", "occupied_thresh", "free_thresh"] {
        let text: String = GOOD_YAML
            .lines()
            .filter(|l| !l.starts_with(key))
            .map(|l| format!("{l}\n"))
            .collect();
        let path = write(&dir, &format!("no_{key}.yaml"), text);
        let err = load_err(&path_str(&path), &path);
        assert!(
            matches!(err, MapError::MissingKey { key: k, .. } if k == key),
            "{err:?}"
        );
        assert!(err.to_string().contains(key));
    }
}

#[test]
fn missing_image_is_image_not_found() {
    let dir = scratch("no_image");
    let path = write(&dir, "map.yaml", GOOD_YAML);
    let err = load_err(&path_str(&path), &path);
    assert!(
        matches!(&err, MapError::ImageNotFound { image, .. } if image == &dir.join("map.pgm")),
        "{err:?}"
    );
    assert!(err.to_string().contains("map.pgm"));
}

#[test]
fn undecodable_image_is_image_decode() {
    let dir = scratch("garbage");
    let image = write(&dir, "map.pgm", b"this is not an image at all");
    let path = write(&dir, "map.yaml", GOOD_YAML);
    let err = load_err(&path_str(&path), &image);
    assert!(matches!(err, MapError::ImageDecode { .. }), "{err:?}");
    assert!(err.to_string().contains(&path_str(&path)));
}

#[test]
fn thresholds_out_of_range_are_invalid() {
    let dir = scratch("thresholds");
    write(&dir, "map.pgm", pgm(&[&[254, 254], &[254, 254]]));
    let cases = [
        (
            "occupied_thresh: 0.65",
            "occupied_thresh: 1.5",
            "occupied_thresh",
        ),
        ("free_thresh: 0.196", "free_thresh: -0.1", "free_thresh"),
        ("free_thresh: 0.196", "free_thresh: 0.7", "free_thresh"),
        ("negate: 0", "negate: 2", "negate"),
    ];
    for (idx, (from, to, key)) in cases.iter().enumerate() {
        let path = write(&dir, &format!("t{idx}.yaml"), GOOD_YAML.replace(from, to));
        let err = load_err(&path_str(&path), &path);
        assert!(
            matches!(err, MapError::InvalidValue { key: k, .. } if k == *key),
            "{to}: {err:?}"
        );
    }
}

#[test]
fn non_positive_resolution_is_invalid() {
    let dir = scratch("resolution");
    write(&dir, "map.pgm", pgm(&[&[254, 254], &[254, 254]]));
    for (idx, res) in ["0", "-0.05"].iter().enumerate() {
        let text = GOOD_YAML.replace("resolution: 0.05", &format!("resolution: {res}"));
        let path = write(&dir, &format!("r{idx}.yaml"), text);
        let err = load_err(&path_str(&path), &path);
        assert!(
            matches!(
                err,
                MapError::InvalidValue {
                    key: "resolution",
                    ..
                }
            ),
            "{err:?}"
        );
    }
}

#[test]
fn ros_map_without_free_cells_is_an_error() {
    let dir = scratch("all_walls");
    write(&dir, "map.pgm", pgm(&[&[0, 205], &[205, 0]]));
    let path = write(&dir, "map.yaml", GOOD_YAML);
    let err = load_err(&path_str(&path), &path);
    assert!(matches!(err, MapError::NoFreeCell { .. }), "{err:?}");
}

#[test]
fn houseexpo_errors_name_the_file() {
    let dir = scratch("houseexpo");
    let not_json = write(&dir, "a.json", "{ verts: oops");
    let err = load_err(&path_str(&not_json), &not_json);
    assert!(matches!(err, MapError::Json { .. }), "{err:?}");

    let no_verts = write(&dir, "b.json", r#"{"id": "b", "room_num": 0}"#);
    let err = load_err(&path_str(&no_verts), &no_verts);
    assert!(
        matches!(err, MapError::MissingKey { key: "verts", .. }),
        "{err:?}"
    );

    let two = write(&dir, "c.json", r#"{"verts": [[0, 0], [1, 1]]}"#);
    let err = load_err(&path_str(&two), &two);
    assert!(matches!(err, MapError::InvalidPolygon { .. }), "{err:?}");

    let bad_vertex = write(&dir, "d.json", r#"{"verts": [[0, 0], [1, "x"], [1, 1]]}"#);
    let err = load_err(&path_str(&bad_vertex), &bad_vertex);
    assert!(matches!(err, MapError::InvalidPolygon { .. }), "{err:?}");

    // JSON has no infinity; an overflowing literal is rejected by the parser itself.
    let infinite = write(&dir, "e.json", r#"{"verts": [[0, 0], [1e999, 0], [1, 1]]}"#);
    let err = load_err(&path_str(&infinite), &infinite);
    assert!(
        matches!(err, MapError::Json { .. } | MapError::InvalidPolygon { .. }),
        "{err:?}"
    );

    let flat = write(&dir, "f.json", r#"{"verts": [[0, 0], [1, 0], [2, 0]]}"#);
    let err = load_err(&path_str(&flat), &flat);
    assert!(matches!(err, MapError::NoFreeCell { .. }), "{err:?}");

    let bad_rooms = write(
        &dir,
        "g.json",
        r#"{"verts": [[0, 0], [1, 0], [1, 1], [0, 1]], "room_category": {"Kitchen": [[0, 0, 1]]}}"#,
    );
    let err = load_err(&path_str(&bad_rooms), &bad_rooms);
    assert!(
        matches!(
            err,
            MapError::InvalidValue {
                key: "room_category",
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn oversized_requests_fail_before_allocating() {
    let dir = scratch("huge");
    let path = write(
        &dir,
        "h.json",
        r#"{"verts": [[0, 0], [5000, 0], [5000, 5000], [0, 5000]]}"#,
    );
    let err = load_err(&path_str(&path), &path);
    assert!(matches!(err, MapError::TooLarge { .. }), "{err:?}");
}

#[test]
fn unsupported_extension_is_named() {
    let err = load("maps/thing.png").expect_err("png alone is not a map");
    assert!(matches!(err, MapError::UnsupportedFormat { .. }));
    assert!(err.to_string().contains("maps/thing.png"));
}

proptest::proptest! {
    /// The largest component is the biggest of the sets `reachable_from` fills (an
    /// independent flood fill), the first in row-major order among equal ones; on grids of
    /// every shape, including single rows and columns.
    #[test]
    fn the_largest_component_is_the_biggest_flood_fill_and_the_first_of_a_tie(
        w in 1u32..24,
        h in 1u32..24,
        bits in proptest::collection::vec(proptest::bool::weighted(0.6), 1..600),
    ) {
        let cells: Vec<Truth> = (0..(w * h) as usize)
            .map(|i| if bits[i % bits.len()] { Truth::Free } else { Truth::Occupied })
            .collect();
        let truth = Grid::from_vec(w, h, cells).expect("sized");
        let mut best: Option<Grid<bool>> = None;
        let mut best_size = 0;
        let mut done = Grid::new(w, h, false);
        for (c, t) in truth.iter() {
            if t != Truth::Free || done[c] {
                continue;
            }
            let comp = reachable_from(&truth, c);
            let size = comp.cells().iter().filter(|&&r| r).count();
            for (d, &r) in comp.cells().iter().enumerate() {
                if r {
                    done[d] = true;
                }
            }
            if size > best_size {
                best_size = size;
                best = Some(comp);
            }
        }
        let want = best.unwrap_or_else(|| Grid::new(w, h, false));
        let got = largest_free_component(&truth);
        proptest::prop_assert_eq!(got.cells(), want.cells());
    }
}
