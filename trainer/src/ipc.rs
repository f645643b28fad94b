//! The trainer process's iceoryx2 ports: trajectory segments and episode summaries in,
//! actor weights and readiness out. The only module of the crate that touches iceoryx2; the
//! world server creates the services, the trainer opens them.

use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use shared::iox::open_with_retry;
use shared::iox::{node, svc};
use shared::msg::{EpisodeSummary, TrainReady, TrajHeader, WeightsHeader, services};
use std::time::{Duration, Instant};

/// One received trajectory segment.
#[derive(Debug, Clone)]
pub struct Segment {
    /// The header.
    pub header: TrajHeader,
    /// Frame then vector.
    pub data: Vec<f32>,
}

/// The trainer's ports.
pub struct TrainerPorts {
    _node: Node<ipc::Service>,
    traj: Subscriber<ipc::Service, [f32], TrajHeader>,
    summary: Subscriber<ipc::Service, EpisodeSummary, ()>,
    wake: Listener<ipc::Service>,
    weights: Publisher<ipc::Service, [f32], WeightsHeader>,
    weights_svc: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        [f32],
        WeightsHeader,
    >,
    ready: Publisher<ipc::Service, TrainReady, ()>,
    ready_notify: Notifier<ipc::Service>,
}

impl TrainerPorts {
    /// Opens the trainer's ports of run `run_id`; `n_params` sizes the weights samples.
    pub fn open(run_id: &str, n_params: usize) -> Result<Self> {
        let node = node(run_id, "trainer")?;
        let name = svc(run_id, services::TRAJ)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name)
                .publish_subscribe::<[f32]>()
                .user_header::<TrajHeader>()
                .open()
        })?;
        let traj = s
            .subscriber_builder()
            .create()
            .context("creating traj subscriber")?;
        let name = svc(run_id, services::SUMMARY)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name)
                .publish_subscribe::<EpisodeSummary>()
                .open()
        })?;
        let summary = s
            .subscriber_builder()
            .create()
            .context("creating summary subscriber")?;
        let name = svc(run_id, services::TRAIN_EVENT)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name).event().open()
        })?;
        let wake = s
            .listener_builder()
            .create()
            .context("creating train-evt listener")?;
        let name = svc(run_id, services::WEIGHTS)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name)
                .publish_subscribe::<[f32]>()
                .user_header::<WeightsHeader>()
                .open()
        })?;
        let weights = s
            .publisher_builder()
            .initial_max_slice_len(n_params.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .context("creating weights publisher")?;
        let weights_svc = s;
        let name = svc(run_id, services::TRAIN_READY)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name)
                .publish_subscribe::<TrainReady>()
                .open()
        })?;
        let ready = s
            .publisher_builder()
            .create()
            .context("creating ready publisher")?;
        let name = svc(run_id, services::TRAIN_READY_EVENT)?;
        let s = open_with_retry(&name.to_string(), || {
            node.service_builder(&name).event().open()
        })?;
        let ready_notify = s
            .notifier_builder()
            .create()
            .context("creating ready notifier")?;
        Ok(Self {
            _node: node,
            traj,
            summary,
            wake,
            weights,
            weights_svc,
            ready,
            ready_notify,
        })
    }

    /// Waits until `n` robots subscribe to the weights (so none misses the first version).
    pub fn wait_for_robots(&self, n: usize, timeout: Duration) -> Result<()> {
        let t0 = Instant::now();
        while self.weights_svc.dynamic_config().number_of_subscribers() < n {
            if t0.elapsed() > timeout {
                bail!(
                    "only {} of {n} robots subscribed to the weights within {timeout:?}",
                    self.weights_svc.dynamic_config().number_of_subscribers()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.weights
            .update_connections()
            .context("connecting the weights publisher")?;
        Ok(())
    }

    /// Publishes actor weights (written in place into the loaned sample).
    pub fn publish_weights(&self, header: WeightsHeader, flat: &[f32]) -> Result<()> {
        let mut s = self
            .weights
            .loan_slice_uninit(flat.len())
            .context("loaning a weights sample")?;
        *s.user_header_mut() = header;
        s.write_from_slice(flat).send().context("sending weights")?;
        Ok(())
    }

    /// Tells the server that weights `version` are ready for episodes from `episode` on.
    pub fn announce_ready(&self, version: u32, episode: u32, stopping: bool) -> Result<()> {
        self.ready
            .send_copy(TrainReady {
                version,
                episode,
                stopping: u32::from(stopping),
                pid: std::process::id(),
            })
            .context("sending readiness")?;
        self.ready_notify.notify().context("notifying the server")?;
        Ok(())
    }

    /// Waits up to `timeout` for a wake-up, then moves every waiting segment and summary
    /// into the given vectors.
    pub fn poll(
        &self,
        timeout: Duration,
        segments: &mut Vec<Segment>,
        summaries: &mut Vec<EpisodeSummary>,
    ) -> Result<()> {
        self.wake
            .timed_wait(|_| {}, timeout)
            .context("waiting for trajectory segments")?;
        // Late subscribers receive the latest weights (history) on a connection update.
        self.weights
            .update_connections()
            .context("updating weights connections")?;
        while let Some(s) = self.traj.receive().context("receiving a segment")? {
            segments.push(Segment {
                header: *s.user_header(),
                data: s.payload().to_vec(),
            });
        }
        while let Some(s) = self.summary.receive().context("receiving a summary")? {
            summaries.push(*s.payload());
        }
        Ok(())
    }
}
