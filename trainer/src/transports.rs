//! Opens the trainer's transport that a run's configuration names: iceoryx2's ports on one
//! host, or a Zenoh session joined to the world server. The only module that knows both.

use crate::link::TeamLink;
use std::time::Duration;

/// Opens the transport the configuration `cfg` of run `run_id` names, for weights of
/// `n_params` values; over iceoryx2, waits up to `robots_timeout` until every robot
/// subscribed to the weights.
pub fn open(
    run_id: &str,
    cfg: &shared::config::RunConfig,
    n_params: usize,
    robots_timeout: Duration,
) -> anyhow::Result<Box<dyn TeamLink>> {
    use anyhow::Context;
    Ok(match cfg.transport {
        shared::config::TransportKind::Iceoryx2 => {
            let ports = crate::ipc::TrainerPorts::open(run_id, n_params)?;
            ports.wait_for_robots(cfg.robots as usize, robots_timeout)?;
            Box::new(ports)
        }
        shared::config::TransportKind::Zenoh => {
            let connect = cfg
                .listen
                .as_deref()
                .context("a run over zenoh names the server's endpoint (listen)")?;
            let joined = shared::zlink::Joined::from_run_dir(run_id, connect)?;
            Box::new(crate::zlink::ZenohTeam::open(
                joined,
                cfg.robots as usize,
                cfg.max_rounds,
            )?)
        }
    })
}
