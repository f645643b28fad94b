//! What the trainer's loop needs from the transport: trajectory segments and episode
//! summaries in, actor weights and readiness out. `ipc` implements [`TeamLink`] over
//! iceoryx2 on one host, `zlink` over Zenoh (robots on other hosts), and `transports`
//! opens the one a run names; the trainer's loop in `process` runs unchanged on either. The robots' side is
//! `robot_agent::link`, whose [`LinkError`] this shares.

pub use robot_agent::link::LinkError;
use shared::msg::{EpisodeSummary, TrajHeader, WeightsHeader};
use std::time::Duration;

/// One received trajectory segment.
#[derive(Debug, Clone)]
pub struct Segment {
    /// The header.
    pub header: TrajHeader,
    /// Frame then vector.
    pub data: Vec<f32>,
}

/// The trainer's side of the robots and the world server.
pub trait TeamLink {
    /// Publishes actor weights (`header.sets` sets of `header.len` values in `flat`).
    fn publish_weights(&self, header: WeightsHeader, flat: &[f32]) -> Result<(), LinkError>;

    /// Tells the server that weights `version` are ready for episodes from `episode` on
    /// (`stopping`: the trainer is about to stop).
    fn announce_ready(&self, version: u32, episode: u32, stopping: bool) -> Result<(), LinkError>;

    /// Waits up to `timeout` for a wake-up, then moves every waiting segment and summary
    /// into the given vectors.
    fn poll(
        &self,
        timeout: Duration,
        segments: &mut Vec<Segment>,
        summaries: &mut Vec<EpisodeSummary>,
    ) -> Result<(), LinkError>;
}
