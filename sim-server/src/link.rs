//! What the episode service and the training loop need from a transport beyond the
//! world's [`Transport`]: the robots' hello before the first episode, and the goodbye after
//! the last. [`crate::ipc::ServerPorts`] implements it over iceoryx2 on one host,
//! [`crate::zlink::ZenohServer`] over Zenoh across hosts.

use crate::world::Transport;
use anyhow::Result;

/// The server's side of a run's transport.
pub trait ServerLink: Transport {
    /// Waits until every robot has said hello; returns their pids by robot index (pids
    /// of processes on other hosts are theirs, not this host's).
    fn wait_hello(&mut self) -> Result<Vec<u32>>;

    /// Tells the robots in `live` that the run is over and waits briefly for their goodbye.
    fn shutdown(&mut self, live: &[usize], seq: u64) -> Result<()>;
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
