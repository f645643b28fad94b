//! The open lists of the best-first search: a binary heap that breaks ties by rule, and a
//! radix heap for the searches whose result does not depend on the order of ties.
//!
//! A search that goes through every tie (`all_ties` in `Search::run`) settles every node
//! whose `f` is at most the goal's cost whatever the order among equal `f`, and reads its
//! paths from the keys, so it only needs the nodes in order of `f`. With a consistent
//! heuristic the `f` it pops never decreases, which is what a radix heap asks: a key lives in
//! the bucket of the highest bit in which it differs from the last key popped, so a push is
//! one `xor` and a leading-zero count, and each key moves to a lower bucket at most once per
//! bit instead of being sifted through a binary heap at every push and pop.

use std::collections::BinaryHeap;

/// An open list: nodes by `f` (fixed point), with their `g` for tie-breaking.
pub(super) trait Open {
    /// Empties the list.
    fn clear(&mut self);
    /// Adds node `idx` with estimate `f` and cost so far `g`.
    fn push(&mut self, f: u64, g: u64, idx: u32);
    /// Removes a node with the smallest `f`: `(f, idx)`.
    fn pop(&mut self) -> Option<(u64, usize)>;
}

/// A heap entry packed into one integer so that heap comparisons are a single `u128`
/// compare: the max-heap holds the bitwise complement of `f << 64 | (u32::MAX - g_cells) << 32
/// | idx`, so it pops the smallest `f`, then the largest `g` (whole cells, `g >> 32`), then the
/// smallest index.
fn open_entry(f: u64, g: u64, idx: u32) -> u128 {
    let deeper_first = u32::MAX - (g >> 32) as u32;
    !((u128::from(f) << 64) | (u128::from(deeper_first) << 32) | u128::from(idx))
}

/// The tie-breaking open list: smallest `f`, then deepest (largest whole-cell `g`), then
/// smallest index.
#[derive(Debug, Clone, Default)]
pub(super) struct TieHeap(BinaryHeap<u128>);

impl Open for TieHeap {
    fn clear(&mut self) {
        self.0.clear();
    }

    fn push(&mut self, f: u64, g: u64, idx: u32) {
        self.0.push(open_entry(f, g, idx));
    }

    fn pop(&mut self) -> Option<(u64, usize)> {
        self.0
            .pop()
            .map(|e| (((!e) >> 64) as u64, (!e) as u32 as usize))
    }
}

/// Buckets of [`RadixHeap`]: one for keys equal to the last popped, one per differing bit.
const BUCKETS: usize = 65;

/// A monotone priority queue over `u64` keys (see the module header): every key pushed must
/// be at least the last key popped. Among equal keys the order is unspecified.
#[derive(Debug, Clone)]
pub(super) struct RadixHeap {
    last: u64,
    len: usize,
    /// Bit `b` set when bucket `b` is not empty.
    filled: u128,
    buckets: [Vec<(u64, u32)>; BUCKETS],
}

impl Default for RadixHeap {
    fn default() -> Self {
        Self {
            last: 0,
            len: 0,
            filled: 0,
            buckets: std::array::from_fn(|_| Vec::new()),
        }
    }
}

impl RadixHeap {
    /// The bucket of `key`: 0 if it equals the last key popped, else one plus the index of
    /// the highest bit in which they differ.
    #[inline(always)]
    fn bucket(&self, key: u64) -> usize {
        (u64::BITS - (key ^ self.last).leading_zeros()) as usize
    }

    #[inline(always)]
    fn put(&mut self, key: u64, idx: u32) {
        let b = self.bucket(key);
        self.buckets[b].push((key, idx));
        self.filled |= 1 << b;
    }
}

impl Open for RadixHeap {
    fn clear(&mut self) {
        if self.len > 0 {
            for b in &mut self.buckets {
                b.clear();
            }
        }
        self.last = 0;
        self.len = 0;
        self.filled = 0;
    }

    fn push(&mut self, f: u64, _g: u64, idx: u32) {
        debug_assert!(f >= self.last, "a key below the last popped: not monotone");
        self.put(f, idx);
        self.len += 1;
    }

    fn pop(&mut self) -> Option<(u64, usize)> {
        if self.len == 0 {
            return None;
        }
        if self.filled & 1 == 0 {
            // Refill bucket 0: the smallest key of the lowest non-empty bucket becomes the
            // last key, and that bucket's keys spread over the buckets below it.
            let b = self.filled.trailing_zeros() as usize;
            let mut moved = std::mem::take(&mut self.buckets[b]);
            self.filled &= !(1 << b);
            self.last = moved.iter().map(|&(k, _)| k).min().unwrap_or(self.last);
            for &(key, idx) in &moved {
                self.put(key, idx);
            }
            moved.clear();
            self.buckets[b] = moved;
        }
        let (key, idx) = self.buckets[0].pop()?;
        if self.buckets[0].is_empty() {
            self.filled &= !1;
        }
        self.len -= 1;
        Some((key, idx as usize))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Pushes that never go below the last pop, mixed with pops: the radix heap pops the
        /// same keys as a sorted reference, and the same multiset of indices per key.
        #[test]
        fn the_radix_heap_pops_keys_in_order(
            ops in prop::collection::vec((any::<bool>(), 0u64..1 << 40, 0u32..1000), 1..300),
        ) {
            let mut radix = RadixHeap::default();
            let mut reference: Vec<(u64, u32)> = Vec::new();
            let mut last = 0u64;
            for (pop, delta, idx) in ops {
                if pop {
                    let got = radix.pop();
                    reference.sort_unstable();
                    let want = (!reference.is_empty()).then(|| reference[0].0);
                    prop_assert_eq!(got.map(|g| g.0), want);
                    if let Some((key, idx)) = got {
                        let at = reference.iter().position(|&e| e == (key, idx as u32));
                        prop_assert!(at.is_some(), "popped ({}, {}) was never pushed", key, idx);
                        reference.remove(at.unwrap_or(0));
                        last = key;
                    }
                } else {
                    // Keys near the last pop, with equal keys and wide gaps both common.
                    let key = last + (delta >> (delta % 41));
                    radix.push(key, 0, idx);
                    reference.push((key, idx));
                }
            }
            reference.sort_unstable();
            for (key, _) in reference {
                prop_assert_eq!(radix.pop().map(|g| g.0), Some(key));
            }
            prop_assert_eq!(radix.pop(), None);
            // Cleared while full (a search that stops early), it starts afresh.
            radix.push(last + 7, 0, 2);
            radix.push(last + (1 << 35), 0, 3);
            radix.clear();
            prop_assert_eq!(radix.pop(), None);
            radix.push(5, 0, 1);
            prop_assert_eq!(radix.pop(), Some((5, 1)));
            prop_assert_eq!(radix.pop(), None);
        }
    }

    #[test]
    fn the_tie_heap_pops_smallest_f_then_deepest_then_smallest_index() {
        let mut h = TieHeap::default();
        h.push(10 << 32, 2 << 32, 7);
        h.push(10 << 32, 5 << 32, 9);
        h.push(10 << 32, 5 << 32, 3);
        h.push(9 << 32, 0, 20);
        let order: Vec<usize> = std::iter::from_fn(|| h.pop().map(|(_, i)| i)).collect();
        assert_eq!(order, vec![20, 3, 9, 7]);
    }
}
