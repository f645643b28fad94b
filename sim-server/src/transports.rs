//! Opens the transport a run's configuration names: iceoryx2's ports on one host, or a
//! Zenoh session for robots (and a trainer) on other hosts. The only module that knows
//! both; the world, the episode service and the training loop see the traits of
//! [`crate::link`].

use crate::link::{ServerLink, TrainServer};
use anyhow::Result;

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
