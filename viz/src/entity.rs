//! The entity paths of a recording: one place for the writers (world server, robots) and
//! the reader ([`crate::rrd::summary`]) and the docs.
//!
//! - `world/truth`: the ground-truth map, once (static).
//! - `world/robot/I`: robot I's true pose, every tick; `.../trail` the cells it walked;
//!   `.../target` and `.../path` its committed target and planned path, when it commits.
//! - `world/links`: the radio links, every tick, coloured by what they may carry.
//! - `messages`: one text event per robot and phase in which it sent messages.
//! - `metrics/coverage`, `metrics/distance`, `metrics/bytes`: scalar plots, every tick.
//! - `robot/I/belief`: robot I's belief map as it knows it (own scans and merged maps);
//!   `robot/I/pose`, `robot/I/frontier`: its pose and frontier cells in the same view;
//!   `robot/I/sectors`: the 8 sector probabilities of a learned policy's decision.

/// The ground truth.
pub const TRUTH: &str = "world/truth";
/// The radio links.
pub const LINKS: &str = "world/links";
/// Message events.
pub const MESSAGES: &str = "messages";
/// Team coverage (fraction of reachable cells known).
pub const COVERAGE: &str = "metrics/coverage";
/// Distance walked by the team, in cells.
pub const DISTANCE: &str = "metrics/distance";
/// Bytes sent by the team.
pub const BYTES: &str = "metrics/bytes";
/// The timeline every entity is logged on.
pub const TIMELINE: &str = "tick";

/// Robot `i`'s true pose.
pub fn pose(i: usize) -> String {
    format!("world/robot/{i}")
}

/// Robot `i`'s trail.
pub fn trail(i: usize) -> String {
    format!("world/robot/{i}/trail")
}

/// Robot `i`'s committed target.
pub fn target(i: usize) -> String {
    format!("world/robot/{i}/target")
}

/// Robot `i`'s planned path.
pub fn path(i: usize) -> String {
    format!("world/robot/{i}/path")
}

/// Robot `i`'s belief map.
pub fn belief(i: usize) -> String {
    format!("robot/{i}/belief")
}

/// Robot `i`'s pose in its own view.
pub fn own_pose(i: usize) -> String {
    format!("robot/{i}/pose")
}

/// Robot `i`'s frontier cells.
pub fn frontier(i: usize) -> String {
    format!("robot/{i}/frontier")
}

/// Robot `i`'s sector probabilities.
pub fn sectors(i: usize) -> String {
    format!("robot/{i}/sectors")
}
