//! The trainer process's iceoryx2 ports: trajectory segments and episode summaries in,
//! actor weights and readiness out (the [`crate::link::TeamLink`] of one host). The only
//! module of the crate that touches iceoryx2; the world server creates the services, the
//! trainer opens them.

use crate::link::Segment;
use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use robot_agent::link::LinkError;
use shared::iox::{node, open_with_retry, svc};
use shared::msg::{EpisodeSummary, TrainReady, TrajHeader, WeightsHeader, services};
use std::time::{Duration, Instant};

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
}

impl crate::link::TeamLink for TrainerPorts {
    /// Written in place into the loaned sample.
    fn publish_weights(&self, header: WeightsHeader, flat: &[f32]) -> Result<(), LinkError> {
        let mut s = self
            .weights
            .loan_slice_uninit(flat.len())
            .map_err(|e| LinkError::new("loaning a weights sample", e))?;
        *s.user_header_mut() = header;
        s.write_from_slice(flat)
            .send()
            .map_err(|e| LinkError::new("sending weights", e))?;
        Ok(())
    }

    fn announce_ready(&self, version: u32, episode: u32, stopping: bool) -> Result<(), LinkError> {
        self.ready
            .send_copy(TrainReady {
                version,
                episode,
                stopping: u32::from(stopping),
                pid: std::process::id(),
            })
            .map_err(|e| LinkError::new("sending readiness", e))?;
        self.ready_notify
            .notify()
            .map_err(|e| LinkError::new("notifying the server", e))?;
        Ok(())
    }

    fn poll(
        &self,
        timeout: Duration,
        segments: &mut Vec<Segment>,
        summaries: &mut Vec<EpisodeSummary>,
    ) -> Result<(), LinkError> {
        self.wake
            .timed_wait(|_| {}, timeout)
            .map_err(|e| LinkError::new("waiting for trajectory segments", e))?;
        // Late subscribers receive the latest weights (history) on a connection update.
        self.weights
            .update_connections()
            .map_err(|e| LinkError::new("updating weights connections", e))?;
        while let Some(s) = self
            .traj
            .receive()
            .map_err(|e| LinkError::new("receiving a segment", e))?
        {
            segments.push(Segment {
                header: *s.user_header(),
                data: s.payload().to_vec(),
            });
        }
        while let Some(s) = self
            .summary
            .receive()
            .map_err(|e| LinkError::new("receiving a summary", e))?
        {
            summaries.push(*s.payload());
        }
        Ok(())
    }
}
