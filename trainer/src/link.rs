//! What the trainer's loop needs from the transport: trajectory segments and episode
//! summaries in, actor weights and readiness out. [`crate::ipc`] implements [`TeamLink`]
//! over iceoryx2 on one host, [`crate::zlink`] over Zenoh (robots on other hosts); the
//! loop in [`crate::process`] runs unchanged on either. The robots' side is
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
            let secret = shared::zlink::Secret::read_from(std::path::Path::new(
                &shared::rundir::run_dir(run_id),
            ))?;
            let joined = shared::zlink::Joined::open(
                run_id,
                connect,
                None,
                &secret,
                shared::zlink::JOIN_TIMEOUT,
            )?;
            Box::new(crate::zlink::ZenohTeam::open(
                joined,
                cfg.robots as usize,
                cfg.max_rounds,
            )?)
        }
    })
}
