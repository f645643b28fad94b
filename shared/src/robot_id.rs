//! [`RobotId`]: a robot's index in its team, the one identity every message, result and
//! per-robot table uses, so that a robot cannot be confused with a cell index or a count.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// A robot's index in its team, `0..n_robots` (at most 64 robots: peer masks are `u64`).
/// `#[repr(C)]` over a `u32` so that it sits in zero-copy headers, and a plain number in
/// JSON.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    ZeroCopySend,
)]
#[serde(transparent)]
#[repr(C)]
pub struct RobotId {
    index: u32,
}

/// Most robots a team may have (peer masks are `u64`).
pub const MAX_ROBOTS: usize = 64;

impl RobotId {
    /// Robot `index`.
    pub const fn new(index: u32) -> Self {
        Self { index }
    }

    /// Robot `index`, from a `usize` (saturates at `u32::MAX`, which no team reaches).
    pub fn from_index(index: usize) -> Self {
        Self::new(u32::try_from(index).unwrap_or(u32::MAX))
    }

    /// The index, for indexing per-robot tables.
    pub const fn index(self) -> usize {
        self.index as usize
    }

    /// The index as on the wire.
    pub const fn get(self) -> u32 {
        self.index
    }

    /// This robot's bit in a peer mask (`None` beyond [`MAX_ROBOTS`]).
    pub fn bit(self) -> Option<u64> {
        1u64.checked_shl(self.index)
    }

    /// Every robot of a team of `n`, in index order.
    pub fn team(n: usize) -> impl Iterator<Item = RobotId> {
        (0..n).map(Self::from_index)
    }
}

impl std::str::FromStr for RobotId {
    type Err = std::num::ParseIntError;

    /// A decimal index (`"2"`), as on a command line.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.parse().map(Self::new)
    }
}

impl std::fmt::Display for RobotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_bits_and_json_agree() {
        let r = RobotId::from_index(5);
        assert_eq!((r.index(), r.get(), r.to_string()), (5, 5, "5".to_string()));
        assert_eq!(r.bit(), Some(32));
        assert_eq!(RobotId::new(64).bit(), None);
        assert_eq!(serde_json::to_string(&r).expect("json"), "5");
        let back: RobotId = serde_json::from_str("5").expect("parse");
        assert_eq!(back, r);
        assert_eq!("7".parse::<RobotId>(), Ok(RobotId::new(7)));
        assert!("-1".parse::<RobotId>().is_err());
        let team: Vec<usize> = RobotId::team(3).map(RobotId::index).collect();
        assert_eq!(team, vec![0, 1, 2]);
    }
}
