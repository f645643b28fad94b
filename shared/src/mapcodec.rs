//! Map message encodings: `full` (one byte per cell, the whole map: the paper's accounting)
//! and `delta` (only selected cells, packed at 2 bits per cell in runs).
//!
//! Delta layout: a LEB128 varint `n_runs`; then `n_runs` pairs of varints `(gap, len)` where
//! `gap` is the number of cells skipped since the end of the previous run (row-major) and
//! `len >= 1` the run length; then the 2-bit belief codes of every cell in the runs, in
//! order, four per byte, lowest bits first. A scan reveals discs of cells that are
//! contiguous along rows, so runs are long and the overhead per cell is close to 2 bits.

use crate::grid::{Belief, BeliefGrid};

/// Why a map message could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MapDecodeError {
    /// The payload ended early or a varint was malformed.
    #[error("map message truncated or malformed")]
    Malformed,
    /// A run addresses a cell outside the receiver's map.
    #[error("map message addresses cell {0} outside a map of {1} cells")]
    OutOfRange(usize, usize),
    /// A full map message has the wrong number of bytes.
    #[error("full map message of {0} bytes for a map of {1} cells")]
    WrongSize(usize, usize),
    /// A cell carries a code that is no belief state (full maps: a byte above 2; delta
    /// maps: the 2-bit code 3).
    #[error("map message holds the invalid cell code {0}")]
    BadCode(u8),
}

fn push_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn read_varint(bytes: &[u8], pos: &mut usize) -> Result<u64, MapDecodeError> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *bytes.get(*pos).ok_or(MapDecodeError::Malformed)?;
        *pos += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(MapDecodeError::Malformed)
}

/// Appends the whole map, one byte per cell.
pub fn encode_full(belief: &BeliefGrid, out: &mut Vec<u8>) {
    out.extend(belief.cells().iter().map(|b| b.code()));
}

/// Appends a delta message holding exactly the cells for which `include(index)` is true.
/// Returns the number of cells encoded.
pub fn encode_delta(
    belief: &BeliefGrid,
    include: impl Fn(usize) -> bool,
    out: &mut Vec<u8>,
) -> usize {
    let cells = belief.cells();
    // First pass: the runs.
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut prev_end = 0usize;
    let mut i = 0usize;
    while i < cells.len() {
        if !include(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i < cells.len() && include(i) {
            i += 1;
        }
        runs.push(((start - prev_end) as u64, (i - start) as u64));
        prev_end = i;
    }
    push_varint(out, runs.len() as u64);
    for &(gap, len) in &runs {
        push_varint(out, gap);
        push_varint(out, len);
    }
    // Second pass: the packed codes.
    let mut n = 0usize;
    let mut acc = 0u8;
    let mut pos = 0usize;
    for &(gap, len) in &runs {
        pos += gap as usize;
        for cell in &cells[pos..pos + len as usize] {
            acc |= cell.code() << (2 * (n % 4));
            n += 1;
            if n.is_multiple_of(4) {
                out.push(acc);
                acc = 0;
            }
        }
        pos += len as usize;
    }
    if !n.is_multiple_of(4) {
        out.push(acc);
    }
    n
}

/// Calls `sink(index, belief)` for every known cell of a full map message. A message that
/// is refused calls `sink` for no cell.
pub fn decode_full(
    bytes: &[u8],
    n_cells: usize,
    mut sink: impl FnMut(usize, Belief),
) -> Result<(), MapDecodeError> {
    if bytes.len() != n_cells {
        return Err(MapDecodeError::WrongSize(bytes.len(), n_cells));
    }
    if let Some(&bad) = bytes.iter().find(|&&b| b > 2) {
        return Err(MapDecodeError::BadCode(bad));
    }
    for (i, &b) in bytes.iter().enumerate() {
        let belief = Belief::from_code(b);
        if belief.is_known() {
            sink(i, belief);
        }
    }
    Ok(())
}

/// Fills the unknown cells of the receiver's `belief` from a full map message, the merge
/// rule "known beats unknown": every cell unknown in `belief` and known in the message
/// takes the message's value, and `on_fill(index, value)` is called for it (in index
/// order). The same cells as [`decode_full`] followed by that rule, without a call per
/// known cell of the message. A message that is refused changes nothing and calls
/// `on_fill` for no cell.
pub fn fill_unknown_full(
    bytes: &[u8],
    belief: &mut [Belief],
    mut on_fill: impl FnMut(usize, Belief),
) -> Result<(), MapDecodeError> {
    if bytes.len() != belief.len() {
        return Err(MapDecodeError::WrongSize(bytes.len(), belief.len()));
    }
    // The largest byte is found without an early exit, so the check runs over whole
    // vectors; only a message that holds a bad code is searched for it.
    if bytes.iter().fold(0u8, |m, &b| m.max(b)) > 2 {
        let bad = bytes.iter().copied().find(|&b| b > 2).unwrap_or(3);
        return Err(MapDecodeError::BadCode(bad));
    }
    // Per block of 64 cells, a branch-free test (one that vectorizes) of whether any cell
    // is to be filled, unknown here and known in the message; only such blocks are
    // visited cell by cell.
    const BLOCK: usize = 64;
    for (k, (mine, theirs)) in belief
        .chunks_mut(BLOCK)
        .zip(bytes.chunks(BLOCK))
        .enumerate()
    {
        let fills = mine.iter().zip(theirs).fold(0u8, |acc, (cell, &code)| {
            acc | (code & u8::from(*cell == Belief::Unknown).wrapping_neg())
        });
        if fills == 0 {
            continue;
        }
        for (j, (cell, &code)) in mine.iter_mut().zip(theirs).enumerate() {
            if *cell == Belief::Unknown && code != 0 {
                let b = Belief::from_code(code);
                *cell = b;
                on_fill(k * BLOCK + j, b);
            }
        }
    }
    Ok(())
}

/// Calls `sink(index, belief)` for every cell of a delta message. A message that is
/// refused calls `sink` for no cell.
pub fn decode_delta(
    bytes: &[u8],
    n_cells: usize,
    mut sink: impl FnMut(usize, Belief),
) -> Result<(), MapDecodeError> {
    let mut pos = 0usize;
    let n_runs = read_varint(bytes, &mut pos)? as usize;
    let mut runs = Vec::with_capacity(n_runs.min(bytes.len()));
    let mut total = 0usize;
    let mut end = 0usize;
    for _ in 0..n_runs {
        let gap = read_varint(bytes, &mut pos)? as usize;
        let len = read_varint(bytes, &mut pos)? as usize;
        let start = end.checked_add(gap).ok_or(MapDecodeError::Malformed)?;
        end = start.checked_add(len).ok_or(MapDecodeError::Malformed)?;
        if end > n_cells {
            return Err(MapDecodeError::OutOfRange(end - 1, n_cells));
        }
        runs.push((start, len));
        total += len;
    }
    let packed = bytes.get(pos..).ok_or(MapDecodeError::Malformed)?;
    if packed.len() != total.div_ceil(4) {
        return Err(MapDecodeError::Malformed);
    }
    let code_of = |n: usize| (packed[n / 4] >> (2 * (n % 4))) & 3;
    if (0..total).any(|n| code_of(n) == 3) {
        return Err(MapDecodeError::BadCode(3));
    }
    let mut n = 0usize;
    for (start, len) in runs {
        for idx in start..start + len {
            sink(idx, Belief::from_code(code_of(n)));
            n += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use proptest::prelude::*;

    fn grid_from(codes: &[u8], width: u32) -> BeliefGrid {
        let cells = codes.iter().map(|&c| Belief::from_code(c % 3)).collect();
        Grid::from_vec(width, codes.len() as u32 / width, cells).expect("size")
    }

    /// The block test of [`fill_unknown_full`] on what maps are made of: blocks the
    /// receiver knows entirely, blocks unknown to both, single fills at a block's last cell
    /// and at the map's last cell (in a partial final block), and refused messages.
    #[test]
    fn filling_skips_nothing_it_should_fill_in_uniform_blocks() {
        let n = 64 * 3 + 10;
        let mut mine = vec![Belief::Unknown; n];
        mine[..64].fill(Belief::Free);
        let mut message = vec![0u8; n];
        message[..64].fill(2);
        message[127] = 2;
        message[n - 1] = 1;
        let mut filled = Vec::new();
        fill_unknown_full(&message, &mut mine, |i, b| filled.push((i, b))).expect("valid");
        assert_eq!(filled, [(127, Belief::Occupied), (n - 1, Belief::Free)]);
        assert!(mine[..64].iter().all(|&b| b == Belief::Free));
        assert_eq!(mine.iter().filter(|b| b.is_known()).count(), 66);
        let before = mine.clone();
        for bad in [255u8, 3] {
            let mut m = message.clone();
            m[n - 1] = bad;
            let got = fill_unknown_full(&m, &mut mine, |_, _| panic!("filled"));
            assert_eq!(got, Err(MapDecodeError::BadCode(bad)));
        }
        let mut long = message.clone();
        long.push(1);
        let got = fill_unknown_full(&long, &mut mine, |_, _| panic!("filled"));
        assert_eq!(got, Err(MapDecodeError::WrongSize(n + 1, n)));
        assert_eq!(mine, before);
    }

    #[test]
    fn full_map_is_one_byte_per_cell() {
        let g = Grid::new(20, 10, Belief::Free);
        let mut out = Vec::new();
        encode_full(&g, &mut out);
        assert_eq!(out.len(), 200);
    }

    #[test]
    fn a_full_map_round_trips_every_state_and_refuses_code_3() {
        let g = grid_from(&[0, 1, 2, 2, 1, 0], 3);
        let mut out = Vec::new();
        encode_full(&g, &mut out);
        let mut seen = Vec::new();
        decode_full(&out, 6, |i, b| seen.push((i, b))).expect("a valid full map");
        assert_eq!(
            seen,
            vec![
                (1, Belief::Free),
                (2, Belief::Occupied),
                (3, Belief::Occupied),
                (4, Belief::Free)
            ]
        );
        out[0] = 3;
        assert_eq!(
            decode_full(&out, 6, |_, _| panic!("a refused message delivers nothing")),
            Err(MapDecodeError::BadCode(3))
        );
    }

    #[test]
    fn delta_of_nothing_is_one_byte() {
        let g = Grid::new(20, 10, Belief::Free);
        let mut out = Vec::new();
        assert_eq!(encode_delta(&g, |_| false, &mut out), 0);
        assert_eq!(out, vec![0]);
    }

    #[test]
    fn wrong_full_size_is_rejected() {
        assert_eq!(
            decode_full(&[1, 2], 3, |_, _| {}),
            Err(MapDecodeError::WrongSize(2, 3))
        );
    }

    #[test]
    fn invalid_cell_codes_are_rejected() {
        assert_eq!(
            decode_full(&[1, 7, 2], 3, |_, _| {}),
            Err(MapDecodeError::BadCode(7))
        );
        // One run of one cell with code 3.
        assert_eq!(
            decode_delta(&[1, 0, 1, 0b11], 10, |_, _| {}),
            Err(MapDecodeError::BadCode(3))
        );
        assert_eq!(decode_delta(&[1, 0, 1, 0b10], 10, |_, _| {}), Ok(()));
    }

    /// Gaps and runs at and across the varint byte boundaries (127/128, 16383/16384 cells)
    /// round-trip: the random masks of the property test only make short ones.
    #[test]
    fn long_gaps_and_runs_round_trip_through_multi_byte_varints() {
        let (w, h) = (400u32, 100u32);
        let n = (w * h) as usize;
        let codes: Vec<u8> = (0..n).map(|i| (i % 3) as u8).collect();
        let g = grid_from(&codes, w);
        let mut selected = vec![false; n];
        let mut at = 0usize;
        for (gap, run) in [(127, 128), (128, 127), (16_383, 1), (1, 16_384), (2, 300)] {
            at += gap;
            for s in selected.iter_mut().skip(at).take(run) {
                *s = true;
            }
            at += run;
        }
        assert!(at < n);
        let mut out = Vec::new();
        let encoded = encode_delta(&g, |i| selected[i], &mut out);
        let mut got = Vec::new();
        decode_delta(&out, n, |i, b| got.push((i, b))).expect("decodes");
        let want: Vec<_> = (0..n).filter(|&i| selected[i]).map(|i| (i, g[i])).collect();
        assert_eq!(encoded, want.len());
        assert_eq!(got, want);
        let mut v = Vec::new();
        for x in [
            0u64,
            127,
            128,
            16_383,
            16_384,
            u64::from(u32::MAX),
            u64::MAX,
        ] {
            v.clear();
            push_varint(&mut v, x);
            let mut pos = 0;
            assert_eq!(read_varint(&v, &mut pos), Ok(x));
            assert_eq!(pos, v.len());
        }
    }

    #[test]
    fn delta_out_of_range_is_rejected() {
        let g = Grid::new(10, 10, Belief::Free);
        let mut out = Vec::new();
        encode_delta(&g, |i| i > 90, &mut out);
        assert!(matches!(
            decode_delta(&out, 50, |_, _| {}),
            Err(MapDecodeError::OutOfRange(_, 50))
        ));
        // The error names the last cell the run addresses: cells 91..=99 of a 100-cell
        // map, sent to a receiver of 95 cells.
        assert_eq!(
            decode_delta(&out, 95, |_, _| {}),
            Err(MapDecodeError::OutOfRange(99, 95))
        );
    }

    proptest! {
        /// Filling the unknown cells of a belief from a full message equals decoding it and
        /// applying "known beats unknown" cell by cell; a refused message changes nothing.
        #[test]
        fn filling_unknown_cells_equals_decoding_then_merging(
            mine in proptest::collection::vec(0u8..3, 1..300),
            theirs in proptest::collection::vec(0u8..4, 300),
            bad in any::<bool>(),
        ) {
            let n = mine.len();
            let mut message: Vec<u8> = theirs[..n].iter().map(|&c| c % 3).collect();
            if bad {
                message[n / 2] = 3;
            }
            let before: Vec<Belief> = mine.iter().map(|&c| Belief::from_code(c)).collect();
            let mut want = before.clone();
            let mut want_filled = Vec::new();
            let decoded = decode_full(&message, n, |i, b| {
                if want[i] == Belief::Unknown {
                    want[i] = b;
                    want_filled.push((i, b));
                }
            });
            let mut got = before.clone();
            let mut filled = Vec::new();
            let result = fill_unknown_full(&message, &mut got, |i, b| filled.push((i, b)));
            prop_assert_eq!(&result, &decoded);
            prop_assert_eq!(result.is_err(), bad);
            prop_assert_eq!(&filled, &want_filled);
            prop_assert_eq!(&got, &want);
            if bad {
                prop_assert_eq!(&got, &before);
            }
            let mut short = before.clone();
            prop_assert_eq!(
                fill_unknown_full(&message[1..], &mut short, |_, _| {}),
                Err(MapDecodeError::WrongSize(n - 1, n))
            );
        }

        #[test]
        fn delta_round_trips_exactly_the_selected_cells(
            codes in proptest::collection::vec(0u8..3, 1..400),
            mask in proptest::collection::vec(any::<bool>(), 400),
        ) {
            let width = 1 + (codes.len() as u32 % 17);
            let n = (codes.len() as u32 / width * width) as usize;
            prop_assume!(n > 0);
            let g = grid_from(&codes[..n], width);
            let mut out = Vec::new();
            let encoded = encode_delta(&g, |i| mask[i], &mut out);
            let mut got = Vec::new();
            decode_delta(&out, n, |i, b| got.push((i, b))).expect("decodes");
            let want: Vec<_> = (0..n).filter(|&i| mask[i]).map(|i| (i, g[i])).collect();
            prop_assert_eq!(encoded, want.len());
            prop_assert_eq!(got, want);
        }

        /// Random bytes decode to cells inside the map or to a typed error, and a refused
        /// message touches no cell.
        #[test]
        fn garbage_decodes_inside_the_map_or_is_refused_whole(
            bytes in proptest::collection::vec(any::<u8>(), 0..600),
            n_cells in 1usize..500,
        ) {
            for full in [false, true] {
                let mut touched = Vec::new();
                let sink = |i: usize, b: Belief| touched.push((i, b));
                let result = if full {
                    decode_full(&bytes, n_cells, sink)
                } else {
                    decode_delta(&bytes, n_cells, sink)
                };
                match result {
                    Ok(()) => prop_assert!(touched.iter().all(|&(i, _)| i < n_cells)),
                    Err(e) => {
                        prop_assert!(touched.is_empty(), "{e}: cells applied before the error");
                        prop_assert!(matches!(
                            e,
                            MapDecodeError::Malformed
                                | MapDecodeError::OutOfRange(_, _)
                                | MapDecodeError::WrongSize(_, _)
                                | MapDecodeError::BadCode(_)
                        ));
                    }
                }
            }
        }

        /// A valid delta message with one byte changed still decodes inside the map or is
        /// refused whole.
        #[test]
        fn mutated_delta_messages_are_decoded_or_refused_whole(
            codes in proptest::collection::vec(0u8..3, 16..300),
            mask in proptest::collection::vec(any::<bool>(), 300),
            at in any::<usize>(),
            value in any::<u8>(),
        ) {
            let n = codes.len();
            let g = grid_from(&codes, n as u32);
            let mut msg = Vec::new();
            encode_delta(&g, |i| mask[i], &mut msg);
            let k = at % msg.len();
            msg[k] = value;
            let mut touched = Vec::new();
            match decode_delta(&msg, n, |i, b| touched.push((i, b))) {
                Ok(()) => prop_assert!(touched.iter().all(|&(i, _)| i < n)),
                Err(_) => prop_assert!(touched.is_empty()),
            }
        }
    }
}
