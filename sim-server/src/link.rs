//! What the episode service and the training loop need from a transport beyond the
//! world's [`Transport`]: the robots' hello before the first episode, and the goodbye after
//! the last ([`ServerLink`]); in training, the trainer's readiness and the episode
//! summaries ([`TrainServer`]). `ipc::ServerPorts` implements it over iceoryx2 on one host,
//! `zlink::ZenohServer` over Zenoh across hosts; `transports` opens the one a run names.

use crate::world::{Transport, Wake};
use anyhow::Result;
use shared::msg::EpisodeSummary;
use std::time::Duration;

/// How long robots get to acknowledge the shutdown.
pub const SHUTDOWN_TIMEOUT: Duration = Duration::from_secs(2);

/// The server's side of a run's transport.
pub trait ServerLink: Transport {
    /// Waits until every robot has said hello; returns their pids by robot index (pids
    /// of processes on other hosts are theirs, not this host's).
    fn wait_hello(&mut self) -> Result<Vec<u32>>;

    /// Sets how long an exchange waits for a robot before it counts as failed; returns
    /// the previous bound.
    fn set_timeout(&mut self, timeout: Duration) -> Duration;

    /// Tells the robots in `live` that the run is over and waits briefly for their goodbye.
    fn shutdown(&mut self, live: &[usize], seq: u64) -> Result<()> {
        let wakes: Vec<Wake<'_>> = live
            .iter()
            .map(|&robot| Wake {
                robot,
                header: shared::msg::WakeHeader {
                    seq,
                    kind: shared::msg::WakeKind::Shutdown as u32,
                    ..Default::default()
                },
                words: &[],
            })
            .collect();
        let timeout = self.set_timeout(SHUTDOWN_TIMEOUT);
        let mut answers = Vec::new();
        let r = self.exchange(&wakes, &mut answers);
        self.set_timeout(timeout);
        Ok(r?)
    }
}

/// The server's side of the trainer (training runs).
pub trait TrainServer {
    /// Waits until the trainer has published weights for episode `episode`; returns the
    /// version. Fails if the trainer stops or goes away.
    fn wait_ready(&mut self, episode: u32) -> Result<u32>;

    /// Sends an episode summary to the trainer.
    fn send_summary(&mut self, summary: EpisodeSummary) -> Result<()>;
}
