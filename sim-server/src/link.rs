//! What the episode service and the training loop need from a transport beyond the
//! world's [`Transport`]: the robots' hello before the first episode, and the goodbye after
//! the last ([`ServerLink`]); in training, the trainer's readiness and the episode
//! summaries ([`TrainServer`]). [`crate::ipc::ServerPorts`] implements it over iceoryx2 on one host,
//! [`crate::zlink::ZenohServer`] over Zenoh across hosts.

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

/// Opens the transport the configuration names, for run `run_id`'s episode service (the
/// configuration's JSON is served to robots that join over Zenoh).
pub fn open(run_id: &str, cfg: &shared::config::RunConfig) -> Result<Box<dyn ServerLink>> {
    let n = cfg.robots as usize;
    let timeout = std::time::Duration::from_millis(cfg.agent_timeout_ms);
    Ok(match cfg.transport {
        shared::config::TransportKind::Iceoryx2 => Box::new(crate::ipc::ServerPorts::create(
            run_id,
            n,
            timeout,
            cfg.spin(),
        )?),
        shared::config::TransportKind::Zenoh => {
            Box::new(crate::zlink::ZenohServer::create(run_id, cfg, timeout)?)
        }
    })
}

/// The server's side of the trainer (training runs).
pub trait TrainServer {
    /// Waits until the trainer has published weights for episode `episode`; returns the
    /// version. Fails if the trainer stops or goes away.
    fn wait_ready(&mut self, episode: u32) -> Result<u32>;

    /// Sends an episode summary to the trainer.
    fn send_summary(&mut self, summary: EpisodeSummary) -> Result<()>;
}

/// Opens the transport and the training ports the configuration names, for training run
/// `run_id` (over Zenoh, processes that join from another host are served `files`, see
/// `shared::zlink::SERVED_FILES`).
pub fn open_training(
    run_id: &str,
    cfg: &shared::config::RunConfig,
    files: Vec<(&'static str, Vec<u8>)>,
) -> Result<(Box<dyn ServerLink>, Box<dyn TrainServer>)> {
    let n = cfg.robots as usize;
    let timeout = std::time::Duration::from_millis(cfg.agent_timeout_ms);
    Ok(match cfg.transport {
        shared::config::TransportKind::Iceoryx2 => {
            let ports = crate::ipc::ServerPorts::create(run_id, n, timeout, cfg.spin())?;
            let train =
                crate::ipc::TrainServerPorts::create(ports.node(), run_id, n, cfg.max_rounds)?;
            (Box::new(ports), Box::new(train))
        }
        shared::config::TransportKind::Zenoh => {
            let ports = crate::zlink::ZenohServer::create(run_id, cfg, timeout)?;
            let train =
                crate::zlink::train::ZenohTrainServer::create(ports.session(), run_id, files)?;
            (Box::new(ports), Box::new(train))
        }
    })
}
