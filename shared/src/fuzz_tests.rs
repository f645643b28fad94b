//! Fuzz harnesses (stable Rust, proptest) for every decoder of `shared` that sees bytes
//! from another process or from a file: the map encodings, the wake-up slice and the two
//! map file loaders. Inputs are random bytes and mutations of valid messages and files.
//! Each harness asserts no panic, the right error kind for a refused input, and that what a
//! decoder accepts stays inside the bounds its caller gave (no cell beyond the map, no map
//! beyond `MAX_MAP_CELLS`). CI runs a few thousand cases each; `DME_FUZZ_CASES=1000000
//! cargo test --release -p shared fuzz_` is the long run.

use crate::grid::{Belief, Grid};
use crate::map::{FileFormat, FileSpec, MAX_MAP_CELLS, MapError, WorldMap, houseexpo, ros};
use crate::mapcodec::{MapDecodeError, decode_delta, decode_full, encode_delta};
use crate::msg::{RECORD_HEAD, WakeDecodeError, WakeFlags, WakeHeader, WakeKind, WakeView};
use crate::testing::fuzz_cases;
use proptest::prelude::*;
use std::path::PathBuf;

/// One edit of a byte string: overwrite, insert, delete, truncate, or splice a varint-like
/// run of continuation bytes (the shape that stresses length fields).
#[derive(Debug, Clone)]
pub(crate) enum Edit {
    Set(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
    Continuations(usize, u8),
}

pub(crate) fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Set(p, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Insert(p, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), 1u8..12).prop_map(|(p, n)| Edit::Continuations(p, n)),
    ]
}

pub(crate) fn apply(bytes: &mut Vec<u8>, edits: &[Edit]) {
    for e in edits {
        let at = |p: usize, len: usize| if len == 0 { 0 } else { p % len };
        match *e {
            Edit::Set(p, b) if !bytes.is_empty() => {
                let i = at(p, bytes.len());
                bytes[i] = b;
            }
            Edit::Insert(p, b) => {
                let i = at(p, bytes.len() + 1);
                bytes.insert(i, b);
            }
            Edit::Delete(p) if !bytes.is_empty() => {
                let i = at(p, bytes.len());
                bytes.remove(i);
            }
            Edit::Truncate(p) => bytes.truncate(at(p, bytes.len() + 1)),
            Edit::Continuations(p, n) => {
                let i = at(p, bytes.len() + 1);
                for _ in 0..n {
                    bytes.insert(i, 0xff);
                }
            }
            _ => {}
        }
    }
}

/// Decodes with a recording sink; checks the contract every map decoder keeps: accepted
/// cells lie inside the map, in increasing order, known for full maps; a refused message
/// delivers nothing.
fn check_map_decode(
    result: Result<(), MapDecodeError>,
    seen: &[(usize, Belief)],
    n_cells: usize,
) -> Result<(), TestCaseError> {
    match result {
        Ok(()) => {
            prop_assert!(seen.iter().all(|&(i, _)| i < n_cells));
            prop_assert!(seen.windows(2).all(|w| w[0].0 < w[1].0));
        }
        Err(_) => prop_assert!(seen.is_empty(), "a refused message delivered cells"),
    }
    Ok(())
}

fn delta_of(codes: &[u8], mask: &[bool]) -> Vec<u8> {
    let cells = codes.iter().map(|&c| Belief::from_code(c % 3)).collect();
    let grid = Grid::from_vec(codes.len() as u32, 1, cells).expect("one row");
    let mut out = Vec::new();
    encode_delta(&grid, |i| mask[i % mask.len()], &mut out);
    out
}

const HOUSEEXPO: &str = include_str!("../../maps/houseexpo/0004d52d1aeeb8ae6de39d6bd993e992.json");
const ROS_YAML: &str = include_str!("../../maps/ros/turtlebot3_world.yaml");
const ROS_PGM: &[u8] = include_bytes!("../../maps/ros/turtlebot3_world.pgm");

fn file_spec(format: FileFormat, resolution: Option<f64>) -> FileSpec {
    FileSpec {
        path: PathBuf::from("fuzz/input"),
        format,
        resolution,
        margin: 1,
    }
}

/// What every loader promises for any input: a map within the cell limit whose parts
/// agree, or an error.
fn check_loaded(result: Result<WorldMap, MapError>) -> Result<(), TestCaseError> {
    if let Ok(map) = result {
        let (w, h) = (u64::from(map.truth.width()), u64::from(map.truth.height()));
        prop_assert!(w * h <= MAX_MAP_CELLS);
        prop_assert!(map.resolution.is_finite() && map.resolution > 0.0);
    } else if let Err(e) = result {
        // Every refusal names its input.
        prop_assert!(!e.to_string().is_empty());
    }
    Ok(())
}

/// A small binary PGM with header fields taken from the fuzzer.
fn pgm(width: u32, height: u32, maxval: u32, body: &[u8]) -> Vec<u8> {
    let mut out = format!("P5\n{width} {height}\n{maxval}\n").into_bytes();
    out.extend_from_slice(body);
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(4000)))]

    #[test]
    fn fuzz_full_map_messages(
        bytes in proptest::collection::vec(prop_oneof![8 => 0u8..3, 1 => 3u8..=255], 0..300),
        n_cells in prop_oneof![Just(None), (0usize..300).prop_map(Some)],
    ) {
        // Mostly the size the receiver expects, so that the cell codes are what is tested.
        let n_cells = n_cells.unwrap_or(bytes.len());
        let mut seen = Vec::new();
        let r = decode_full(&bytes, n_cells, |i, b| seen.push((i, b)));
        match r {
            Err(MapDecodeError::WrongSize(len, n)) => prop_assert!(len != n && len == bytes.len()),
            Err(MapDecodeError::BadCode(c)) => {
                prop_assert!(bytes.len() == n_cells && c > 2 && bytes.contains(&c));
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
            Ok(()) => {
                prop_assert!(bytes.len() == n_cells && bytes.iter().all(|&b| b <= 2));
                prop_assert!(seen.iter().all(|&(_, b)| b.is_known()));
            }
        }
        check_map_decode(r, &seen, n_cells)?;
    }

    #[test]
    fn fuzz_delta_map_messages(
        codes in proptest::collection::vec(0u8..3, 1..300),
        mask in proptest::collection::vec(any::<bool>(), 1..40),
        edits in proptest::collection::vec(edit(), 0..6),
        n_cells in prop_oneof![Just(None), (0usize..400).prop_map(Some)],
        raw in proptest::collection::vec(any::<u8>(), 0..64),
        use_raw in proptest::bool::weighted(0.2),
    ) {
        let mut bytes = if use_raw { raw } else { delta_of(&codes, &mask) };
        apply(&mut bytes, &edits);
        let n = n_cells.unwrap_or(codes.len());
        let mut seen = Vec::new();
        let r = decode_delta(&bytes, n, |i, b| seen.push((i, b)));
        if let Err(MapDecodeError::OutOfRange(cell, limit)) = r {
            prop_assert!(cell >= limit && limit == n);
        }
        if let Err(MapDecodeError::BadCode(c)) = r {
            prop_assert_eq!(c, 3);
        }
        prop_assert!(!matches!(r, Err(MapDecodeError::WrongSize(..))));
        check_map_decode(r, &seen, n)?;
        if edits.is_empty() && !use_raw && n_cells.is_none() {
            prop_assert!(r.is_ok(), "a valid message was refused: {r:?}");
        }
    }

    #[test]
    fn fuzz_wake_slices(
        kind in prop_oneof![0u32..6, any::<u32>()],
        n_records in prop_oneof![0u32..6, any::<u32>()],
        n_links in prop_oneof![0u32..6, any::<u32>()],
        words in proptest::collection::vec(prop_oneof![0u32..8, any::<u32>()], 0..120),
    ) {
        let header = WakeHeader {
            seq: 1,
            tick: 1,
            kind,
            flags: WakeFlags::default(),
            n_records,
            n_links,
        };
        match WakeView::decode(&header, &words) {
            Ok(view) => {
                prop_assert!(WakeKind::from_u32(kind).is_some());
                prop_assert_eq!(view.records.len(), n_records as usize);
                prop_assert_eq!(view.links.len(), n_links as usize);
                let cell_words: usize = view.records.iter().map(|r| RECORD_HEAD + r.cells.len()).sum();
                prop_assert!(cell_words + 3 * view.links.len() <= words.len());
            }
            Err(WakeDecodeError::UnknownKind(k)) => {
                prop_assert!(k == kind && WakeKind::from_u32(kind).is_none());
            }
            Err(WakeDecodeError::Truncated | WakeDecodeError::UnknownMode(_)) => {}
        }
    }

    #[test]
    fn fuzz_houseexpo_files(
        edits in proptest::collection::vec(edit(), 0..4),
        raw in proptest::collection::vec(any::<u8>(), 0..200),
        use_raw in proptest::bool::weighted(0.1),
        resolution in prop_oneof![Just(None), (1u32..40).prop_map(|r| Some(f64::from(r) / 100.0))],
    ) {
        let mut bytes = if use_raw { raw } else { HOUSEEXPO.as_bytes().to_vec() };
        apply(&mut bytes, &edits);
        let text = String::from_utf8_lossy(&bytes);
        let r = houseexpo::from_text(&file_spec(FileFormat::HouseExpoJson, resolution), &text);
        if edits.is_empty() && !use_raw {
            prop_assert!(r.is_ok(), "the valid file was refused: {:?}", r.as_ref().err());
        }
        check_loaded(r)?;
    }

    #[test]
    fn fuzz_ros_files(
        yaml_edits in proptest::collection::vec(edit(), 0..3),
        image_edits in proptest::collection::vec(edit(), 0..4),
        header in proptest::option::weighted(0.3, (0u32..70000, 0u32..70000, 0u32..70000)),
        resolution in prop_oneof![Just(None), (1u32..40).prop_map(|r| Some(f64::from(r) / 100.0))],
    ) {
        let mut yaml = ROS_YAML.as_bytes().to_vec();
        apply(&mut yaml, &yaml_edits);
        let mut image = match header {
            // A header claiming any size, over a small body.
            Some((w, h, maxval)) => pgm(w, h, maxval, &ROS_PGM[ROS_PGM.len() - 600..]),
            None => ROS_PGM.to_vec(),
        };
        apply(&mut image, &image_edits);
        let text = String::from_utf8_lossy(&yaml);
        let spec = file_spec(FileFormat::RosYaml, resolution);
        let r = ros::from_parts(&spec, &text, |_| Ok(image.clone()));
        if yaml_edits.is_empty() && image_edits.is_empty() && header.is_none() {
            prop_assert!(r.is_ok(), "the valid map was refused: {:?}", r.as_ref().err());
        }
        check_loaded(r)?;
    }
}

#[test]
fn an_image_header_claiming_a_huge_size_is_refused_before_decoding() {
    let image = pgm(60_000, 60_000, 255, &[0; 16]);
    let spec = file_spec(FileFormat::RosYaml, None);
    let r = ros::from_parts(&spec, ROS_YAML, |_| Ok(image.clone()));
    assert!(
        matches!(
            r,
            Err(MapError::TooLarge {
                width: 60_000,
                height: 60_000,
                ..
            })
        ),
        "{r:?}"
    );
}

#[test]
fn a_wake_header_claiming_billions_of_records_allocates_nothing_for_them() {
    let header = WakeHeader {
        seq: 1,
        tick: 1,
        kind: WakeKind::Step as u32,
        flags: WakeFlags::default(),
        n_records: u32::MAX,
        n_links: u32::MAX,
    };
    // Before the capacities were bounded by the slice, this asked the allocator for room
    // for u32::MAX records (128 GiB); now it is a truncated slice.
    assert_eq!(
        WakeView::decode(&header, &[0; 8]).map(|_| ()),
        Err(WakeDecodeError::Truncated)
    );
}
