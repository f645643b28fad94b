//! Byte frames of the wire headers, for transports that carry bytes rather than typed
//! shared-memory samples (Zenoh, across hosts).
//!
//! A frame is a 4-byte tag naming the header type and its layout version, the header's
//! fields in little-endian order (no padding), then the slice's elements, little-endian.
//! Decoding never trusts a count a header claims: the slice length comes from the frame's
//! own length, which the caller bounds ([`MAX_FRAME_BYTES`]), so no decoder allocates more
//! than the bytes it was given. Unknown flag bits and wrong tags are refused; what the
//! counts and kinds inside a header mean is checked by the same decoders that check them
//! on one host ([`crate::msg::WakeView`], the world's intent checks, the map codecs).

use crate::msg::{
    EpisodeSummary, IntentFlags, IntentHeader, PeerHeader, RobotId, TrainReady, TrajHeader,
    WakeFlags, WakeHeader, WeightsHeader,
};

/// Largest frame any process accepts (a full map of 4096 x 4096 cells, or an actor's
/// weights, fit with room to spare).
pub const MAX_FRAME_BYTES: usize = 64 << 20;

/// Why a frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Shorter than its tag and header.
    #[error("a {what} frame of {len} bytes is shorter than its {need}-byte header")]
    Short {
        /// The header type expected.
        what: &'static str,
        /// Bytes received.
        len: usize,
        /// Bytes the tag and header take.
        need: usize,
    },
    /// Longer than [`MAX_FRAME_BYTES`].
    #[error("a {what} frame of {len} bytes exceeds the {max}-byte bound")]
    TooLong {
        /// The header type expected.
        what: &'static str,
        /// Bytes received.
        len: usize,
        /// The bound.
        max: usize,
    },
    /// The tag names another header type or layout version.
    #[error("expected a {what} frame (tag {want:#010x}), got tag {got:#010x}")]
    Tag {
        /// The header type expected.
        what: &'static str,
        /// The tag expected.
        want: u32,
        /// The tag received.
        got: u32,
    },
    /// The slice is not a whole number of elements.
    #[error("a {what} frame's slice of {len} bytes is not a multiple of {elem} bytes")]
    Ragged {
        /// The header type expected.
        what: &'static str,
        /// Slice bytes.
        len: usize,
        /// Bytes per element.
        elem: usize,
    },
    /// A flag field holds bits its type does not define.
    #[error("a {what} frame sets unknown flag bits {bits:#x}")]
    Flags {
        /// The header type expected.
        what: &'static str,
        /// The unknown bits.
        bits: u32,
    },
}

/// A little-endian reader over a header's bytes (the length was checked before).
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(s) = self.bytes.get(self.at..self.at + N) {
            out.copy_from_slice(s);
        }
        self.at += N;
        out
    }
}

/// One field of a header: its bytes on the wire.
trait Field: Sized {
    const BYTES: usize;
    fn put(&self, out: &mut Vec<u8>);
    /// `None` for a value the type cannot hold (flag bits it does not define).
    fn get(r: &mut Reader<'_>) -> Result<Self, u32>;
}

macro_rules! plain_field {
    ($($t:ty),+) => {$(
        impl Field for $t {
            const BYTES: usize = std::mem::size_of::<$t>();
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, u32> {
                Ok(<$t>::from_le_bytes(r.take()))
            }
        }
    )+};
}
plain_field!(u32, u64, i32, f32, f64);

impl Field for RobotId {
    const BYTES: usize = 4;
    fn put(&self, out: &mut Vec<u8>) {
        self.get().put(out);
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, u32> {
        Ok(RobotId::new(<u32 as Field>::get(r)?))
    }
}

macro_rules! flag_field {
    ($($t:ty),+) => {$(
        impl Field for $t {
            const BYTES: usize = 4;
            fn put(&self, out: &mut Vec<u8>) {
                self.bits().put(out);
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, u32> {
                let bits = <u32 as Field>::get(r)?;
                let known = <$t>::from_bits_truncate(bits);
                if known.bits() == bits { Ok(known) } else { Err(bits & !known.bits()) }
            }
        }
    )+};
}
flag_field!(WakeFlags, IntentFlags);

/// A header with a byte frame.
pub trait WireHeader: Sized + Copy {
    /// The header's name, for errors.
    const WHAT: &'static str;
    /// The tag of its frames: the type and its layout version.
    const TAG: u32;
    /// Bytes of the header's fields.
    const BYTES: usize;
    /// Appends the fields.
    fn put(&self, out: &mut Vec<u8>);
    /// Reads the fields from exactly [`WireHeader::BYTES`] bytes; `Err` holds unknown flag
    /// bits.
    fn get(bytes: &[u8]) -> Result<Self, u32>;
}

/// Declares the wire layout of a header: its tag and its fields in order (every field).
macro_rules! wire_header {
    ($ty:ident, $tag:literal, { $($field:ident: $ft:ty),+ $(,)? }) => {
        impl WireHeader for $ty {
            const WHAT: &'static str = stringify!($ty);
            const TAG: u32 = u32::from_be_bytes(*$tag);
            const BYTES: usize = 0 $(+ <$ft as Field>::BYTES)+;
            fn put(&self, out: &mut Vec<u8>) {
                $(Field::put(&self.$field, out);)+
            }
            fn get(bytes: &[u8]) -> Result<Self, u32> {
                let mut r = Reader { bytes, at: 0 };
                Ok(Self { $($field: <$ft as Field>::get(&mut r)?),+ })
            }
        }
    };
}

wire_header!(WakeHeader, b"Wak4", {
    seq: u64, tick: u64, kind: u32, flags: WakeFlags, n_records: u32, n_links: u32,
});
wire_header!(IntentHeader, b"Int1", {
    seq: u64, robot: RobotId, kind: u32, flags: IntentFlags, n_path: u32, n_watch: u32,
    pid: u32, sent_mask: u64, bytes_map: u64, bytes_position: u64, msgs_map: u32,
    msgs_position: u32, decisions: u32, msgs_lost: u32, target_x: i32, target_y: i32,
});
wire_header!(PeerHeader, b"Pee2", {
    seq: u64, from: RobotId, to: RobotId, kind: u32, coding: u32, msg_seq: u32, pose_x: i32,
    pose_y: i32, target_x: i32, target_y: i32, width: u32, height: u32, episode: u32,
});
wire_header!(TrajHeader, b"Tra3", {
    episode: u32, round: u32, robot: RobotId, n_robots: u32, action: u32, action_mask: u32,
    reward: f32, done: u32, weights_version: u32, len: u32, frame_len: u32, ticks_prev: u32,
});
wire_header!(WeightsHeader, b"Wei2", {
    version: u32, len: u32, layout_hash: u64, sets: u32, reserved: u32,
});
wire_header!(TrainReady, b"Rdy1", { version: u32, episode: u32, stopping: u32, pid: u32 });
wire_header!(EpisodeSummary, b"Sum1", {
    episode: u32, mode: u32, eval_map: u32, rounds: u32, ticks: u64, explored: f64,
    distance_cells: f64, bytes_total: u64, reached: u32, failed: u32, weights_version: u32,
    map_seed: u32,
});

/// An element of a frame's slice.
pub trait Element: Copy {
    /// Bytes per element.
    const BYTES: usize;
    /// Appends the element.
    fn put(self, out: &mut Vec<u8>);
    /// Reads one element from exactly [`Element::BYTES`] bytes.
    fn get(bytes: &[u8]) -> Self;
}

macro_rules! element {
    ($($t:ty),+) => {$(
        impl Element for $t {
            const BYTES: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(bytes: &[u8]) -> Self {
                let mut b = [0u8; std::mem::size_of::<$t>()];
                b.copy_from_slice(bytes);
                <$t>::from_le_bytes(b)
            }
        }
    )+};
}
element!(u8, u32, f32);

/// Bytes of a frame's tag.
pub const TAG_BYTES: usize = 4;

/// The frame of `header` followed by `items`.
pub fn encode<H: WireHeader, T: Element>(header: &H, items: &[T]) -> Vec<u8> {
    let mut out = Vec::new();
    append(header, items, &mut out);
    out
}

/// [`encode`] into `out` (cleared first), to reuse its buffer.
pub fn encode_into<H: WireHeader, T: Element>(header: &H, items: &[T], out: &mut Vec<u8>) {
    out.clear();
    append(header, items, out);
}

/// Appends the frame of `header` and `items` to `out`.
pub fn append<H: WireHeader, T: Element>(header: &H, items: &[T], out: &mut Vec<u8>) {
    out.reserve(TAG_BYTES + H::BYTES + items.len() * T::BYTES);
    out.extend_from_slice(&H::TAG.to_be_bytes());
    header.put(out);
    for &x in items {
        x.put(out);
    }
}

/// Decodes a frame of header `H` and a slice of `T`, appending the slice to `items`.
pub fn decode_into<H: WireHeader, T: Element>(
    bytes: &[u8],
    items: &mut Vec<T>,
) -> Result<H, WireError> {
    let what = H::WHAT;
    let need = TAG_BYTES + H::BYTES;
    if bytes.len() > MAX_FRAME_BYTES {
        return Err(WireError::TooLong {
            what,
            len: bytes.len(),
            max: MAX_FRAME_BYTES,
        });
    }
    let short = WireError::Short {
        what,
        len: bytes.len(),
        need,
    };
    let tag = bytes.get(..TAG_BYTES).ok_or(short.clone())?;
    let got = u32::from_be_bytes([tag[0], tag[1], tag[2], tag[3]]);
    if got != H::TAG {
        return Err(WireError::Tag {
            what,
            want: H::TAG,
            got,
        });
    }
    let (Some(head), Some(rest)) = (bytes.get(TAG_BYTES..need), bytes.get(need..)) else {
        return Err(short);
    };
    if !rest.len().is_multiple_of(T::BYTES) {
        return Err(WireError::Ragged {
            what,
            len: rest.len(),
            elem: T::BYTES,
        });
    }
    let header = H::get(head).map_err(|bits| WireError::Flags { what, bits })?;
    items.reserve(rest.len() / T::BYTES);
    items.extend(rest.chunks_exact(T::BYTES).map(T::get));
    Ok(header)
}

/// Decodes a frame of header `H` and a slice of `T`.
pub fn decode<H: WireHeader, T: Element>(bytes: &[u8]) -> Result<(H, Vec<T>), WireError> {
    let mut items = Vec::new();
    let h = decode_into(bytes, &mut items)?;
    Ok((h, items))
}

// Every field of every header is listed: the byte layout is as long as the struct.
const _: () = assert!(WakeHeader::BYTES == std::mem::size_of::<WakeHeader>());
const _: () = assert!(IntentHeader::BYTES == std::mem::size_of::<IntentHeader>());
const _: () = assert!(PeerHeader::BYTES == std::mem::size_of::<PeerHeader>());
const _: () = assert!(TrajHeader::BYTES == std::mem::size_of::<TrajHeader>());
const _: () = assert!(WeightsHeader::BYTES == std::mem::size_of::<WeightsHeader>());
const _: () = assert!(TrainReady::BYTES == std::mem::size_of::<TrainReady>());
const _: () = assert!(EpisodeSummary::BYTES == std::mem::size_of::<EpisodeSummary>());

#[cfg(test)]
mod tests;
