//! What the benchmark's messages carry, identical for both transports: a wake-up holding one
//! tick record of about 200 words, an intent holding a 100-cell path, a peer message holding
//! a `PeerHeader` and optionally a full map, and a small acknowledgement.
//!
//! The far side proves that it read a payload by echoing a checksum of it: a tick agent
//! writes the checksum of the wake-up words into the first word of its path, and a map
//! receiver returns the checksum of the map bytes in its acknowledgement.

use shared::grid::{Belief, Cell};
use shared::msg::{
    IntentHeader, IntentKind, MapCoding, PeerHeader, PeerKind, WakeFlags, WakeHeader, WakeKind,
    WakeWriter, pack_cell,
};
use std::time::{SystemTime, UNIX_EPOCH};

/// Words in a wake-up slice: one tick record (its header, `shared::msg::RECORD_HEAD` words,
/// plus the scan cells).
pub const WAKE_WORDS: usize = 200;
/// Cells in the scan delta of a wake-up.
const SCAN_CELLS: usize = WAKE_WORDS - shared::msg::RECORD_HEAD;
/// Words in an intent slice: a path of this many cells.
pub const INTENT_WORDS: usize = 100;
/// Width of the map the cell indices refer to (a 1000 x 1000 map).
const MAP_WIDTH: u32 = 1000;
/// The scan delta covers rows of this many cells next to the robot.
const SCAN_ROW_CELLS: u32 = 14;
/// Every this many scan cells, one is occupied (the others are free).
const OCCUPIED_EVERY: u32 = 7;
/// The map bytes repeat a pattern of this many cells: one occupied, two free, two unknown.
const MAP_PATTERN_CELLS: usize = 5;
/// Pose of the robot in the wake-up record.
const ROBOT_POSE: Cell = Cell::new(417, 233);
/// Bytes of a `PeerHeader`; a peer message of at most this size is a position message.
pub const PEER_HEADER_BYTES: usize = std::mem::size_of::<PeerHeader>();
/// `PeerHeader::kind` value that tells a map receiver to exit (not a [`PeerKind`]).
pub const STOP_KIND: u32 = 0;
/// Words of an acknowledgement: `[iteration, one-way ns, checksum]`.
pub const ACK_WORDS: usize = 3;
/// Iteration number of the hello a map receiver sends once its ports are up.
pub const HELLO_ITERATION: u64 = u64::MAX;

/// Wrapping sum of words: cheap, and the compiler cannot skip reading them.
pub fn checksum_words(words: &[u32]) -> u32 {
    words.iter().fold(0u32, |acc, &w| acc.wrapping_add(w))
}

/// Sum of bytes (vectorises well): cheap, and the compiler cannot skip reading them.
pub fn checksum_bytes(bytes: &[u8]) -> u64 {
    bytes.iter().map(|&b| u64::from(b)).sum()
}

/// Nanoseconds on the system-wide real-time clock; every process reads the same clock, so
/// the difference of two readings in two processes is a one-way time.
pub fn clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The wake-up slice: one tick record whose cells are a scan delta along a ray fan.
pub fn wake_words() -> Vec<u32> {
    let center = ROBOT_POSE.y as u32 * MAP_WIDTH + ROBOT_POSE.x as u32;
    let cells: Vec<u32> = (0..SCAN_CELLS as u32)
        .map(|k| {
            let state = if k.is_multiple_of(OCCUPIED_EVERY) {
                Belief::Occupied
            } else {
                Belief::Free
            };
            let (row, col) = (k / SCAN_ROW_CELLS, k % SCAN_ROW_CELLS);
            pack_cell(center + row * MAP_WIDTH + col, state)
        })
        .collect();
    let mut writer = WakeWriter::default();
    writer.push_record(0, ROBOT_POSE, 0, &cells);
    debug_assert_eq!(writer.words.len(), WAKE_WORDS);
    writer.words
}

/// Sets the tick of the wake-up record (its first word) for round `seq`.
pub fn stamp_wake_words(words: &mut [u32], seq: u64) {
    if let Some(tick) = words.first_mut() {
        *tick = seq as u32;
    }
}

/// The header of the wake-up of round `seq`.
pub fn wake_header(seq: u64, kind: WakeKind) -> WakeHeader {
    WakeHeader {
        seq,
        tick: seq,
        kind: kind as u32,
        flags: WakeFlags::NONE,
        n_records: 1,
        n_links: 0,
    }
}

/// The intent slice of robot `robot`: a straight path of cell indices.
pub fn intent_words(robot: usize) -> Vec<u32> {
    let start = ROBOT_POSE.y as u32 * MAP_WIDTH + robot as u32;
    (0..INTENT_WORDS as u32).map(|k| start + k).collect()
}

/// The header of robot `robot`'s answer to round `seq`.
pub fn intent_header(seq: u64, robot: usize, kind: IntentKind) -> IntentHeader {
    IntentHeader {
        seq,
        robot: shared::msg::RobotId::from_index(robot),
        kind: kind as u32,
        n_path: INTENT_WORDS as u32,
        pid: std::process::id(),
        target_x: ROBOT_POSE.x,
        target_y: ROBOT_POSE.y,
        ..Default::default()
    }
}

/// Bytes of the map slice of a peer message of `bytes` bytes: none for a position message.
pub fn map_slice_len(bytes: usize) -> usize {
    if bytes <= PEER_HEADER_BYTES { 0 } else { bytes }
}

/// Bytes of a whole peer message on iceoryx2: the header plus the map slice.
pub fn peer_message_bytes(bytes: usize) -> usize {
    PEER_HEADER_BYTES + map_slice_len(bytes)
}

/// Map bytes of a peer message of `bytes` bytes: belief codes, one byte per cell.
pub fn map_bytes(bytes: usize) -> Vec<u8> {
    (0..map_slice_len(bytes))
        .map(|i| match i % MAP_PATTERN_CELLS {
            0 => Belief::Occupied.code(),
            1 | 2 => Belief::Free.code(),
            _ => Belief::Unknown.code(),
        })
        .collect()
}

/// The header of a peer message: `seq` carries the sender's clock (see [`clock_ns`]) and
/// `msg_seq` the iteration, so the receiver can report the one-way time.
pub fn peer_header(sent_ns: u64, iteration: u64, map_len: usize) -> PeerHeader {
    let side = (map_len as f64).sqrt() as u32;
    PeerHeader {
        seq: sent_ns,
        from: shared::msg::RobotId::new(0),
        to: shared::msg::RobotId::new(1),
        kind: if map_len == 0 {
            PeerKind::Position as u32
        } else {
            PeerKind::Map as u32
        },
        coding: MapCoding::Full as u32,
        msg_seq: iteration as u32,
        pose_x: ROBOT_POSE.x,
        pose_y: ROBOT_POSE.y,
        target_x: -1,
        target_y: -1,
        width: side,
        height: side,
        episode: 0,
    }
}

/// The header that tells a map receiver to exit.
pub fn stop_header() -> PeerHeader {
    PeerHeader {
        kind: STOP_KIND,
        ..Default::default()
    }
}
