//! The robot process's iceoryx2 ports: wake-ups in, commitments out, peer messages both ways
//! (the [`RobotLink`] and [`TrainerLink`] of one host).
//!
//! This is the only module of the crate that touches iceoryx2. The world server creates
//! every service of the run with its final QoS; agents open them (with retries, since the
//! processes start concurrently). Nodes run with signal handling disabled, so SIGTERM and
//! SIGINT keep their default effect on a robot process; the launcher cleans up after it.

use crate::agent::{Commit, PeerMsg};
use crate::link::{LinkError, RobotLink, TrainerLink};
use anyhow::{Context, Result};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared::iox::{node, open_with_retry, svc};
use shared::msg::{
    IntentHeader, PeerHeader, RobotId, TrajHeader, WakeHeader, WeightsHeader, services,
};
use std::time::{Duration, Instant};

/// The ports of one robot process.
pub struct AgentPorts {
    node: Node<ipc::Service>,
    wake: Subscriber<ipc::Service, [u32], WakeHeader>,
    wake_listener: Listener<ipc::Service>,
    intent: Publisher<ipc::Service, [u32], IntentHeader>,
    reply: Notifier<ipc::Service>,
    inbox: Subscriber<ipc::Service, [u8], PeerHeader>,
    peers: Vec<Option<Publisher<ipc::Service, [u8], PeerHeader>>>,
    /// How long to poll for a wake-up before blocking on the wake event.
    spin: Duration,
}

impl AgentPorts {
    /// Opens every port robot `robot` of an `n_robots` team needs; the robot polls `spin`
    /// for a wake-up before it blocks.
    pub fn open(run_id: &str, robot: RobotId, n_robots: usize, spin: Duration) -> Result<Self> {
        let node = node(run_id, &format!("agent-{robot}"))?;
        let wake_name = svc(run_id, &format!("{}/{robot}", services::WAKE))?;
        let wake_svc = open_with_retry(&wake_name.to_string(), || {
            node.service_builder(&wake_name)
                .publish_subscribe::<[u32]>()
                .user_header::<WakeHeader>()
                .open()
        })?;
        let wake = wake_svc
            .subscriber_builder()
            .create()
            .context("creating wake subscriber")?;
        let evt_name = svc(run_id, &format!("{}/{robot}", services::WAKE_EVENT))?;
        let evt = open_with_retry(&evt_name.to_string(), || {
            node.service_builder(&evt_name).event().open()
        })?;
        let wake_listener = evt
            .listener_builder()
            .create()
            .context("creating wake listener")?;
        let intent_name = svc(run_id, &format!("{}/{robot}", services::INTENT))?;
        let intent_svc = open_with_retry(&intent_name.to_string(), || {
            node.service_builder(&intent_name)
                .publish_subscribe::<[u32]>()
                .user_header::<IntentHeader>()
                .open()
        })?;
        let intent = intent_svc
            .publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .context("creating intent publisher")?;
        let reply_name = svc(run_id, services::REPLY_EVENT)?;
        let reply_svc = open_with_retry(&reply_name.to_string(), || {
            node.service_builder(&reply_name).event().open()
        })?;
        let reply = reply_svc
            .notifier_builder()
            .create()
            .context("creating reply notifier")?;
        let inbox_name = svc(run_id, &format!("{}/{robot}", services::PEER))?;
        let inbox_svc = open_with_retry(&inbox_name.to_string(), || {
            node.service_builder(&inbox_name)
                .publish_subscribe::<[u8]>()
                .user_header::<PeerHeader>()
                .open()
        })?;
        let inbox = inbox_svc
            .subscriber_builder()
            .create()
            .context("creating peer inbox subscriber")?;
        let mut peers = Vec::with_capacity(n_robots);
        for j in 0..n_robots {
            if j == robot.index() {
                peers.push(None);
                continue;
            }
            let name = svc(run_id, &format!("{}/{j}", services::PEER))?;
            let s = open_with_retry(&name.to_string(), || {
                node.service_builder(&name)
                    .publish_subscribe::<[u8]>()
                    .user_header::<PeerHeader>()
                    .open()
            })?;
            peers.push(Some(
                s.publisher_builder()
                    .initial_max_slice_len(64 * 1024)
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .with_context(|| format!("creating peer publisher to robot {j}"))?,
            ));
        }
        // The services must outlive the ports' creation only; the ports keep them alive.
        drop((wake_svc, evt, intent_svc, reply_svc, inbox_svc));
        Ok(Self {
            node,
            wake,
            wake_listener,
            intent,
            reply,
            inbox,
            peers,
            spin,
        })
    }

    /// The node (for liveness checks).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}

impl RobotLink for AgentPorts {
    /// Drains waiting wake-ups first (notifications coalesce), then waits on the wake
    /// event; each slice is read in place (zero copy).
    fn wait_wake<E: From<LinkError>>(
        &self,
        timeout: Duration,
        mut f: impl FnMut(&WakeHeader, &[u32]) -> Result<(), E>,
    ) -> Result<usize, E> {
        // Calls `f` on every wake-up waiting now; how many there were.
        let mut drain = || -> Result<usize, E> {
            let mut n = 0;
            while let Some(s) = self
                .wake
                .receive()
                .map_err(|e| LinkError::new("receiving a wake-up", e))?
            {
                f(s.user_header(), s.payload())?;
                n += 1;
            }
            Ok(n)
        };
        let mut n = drain()?;
        // Poll while the spin lasts, yielding to whoever shares the CPU.
        let until = Instant::now() + self.spin;
        while n == 0 && Instant::now() < until {
            std::thread::yield_now();
            n = drain()?;
        }
        if n > 0 {
            self.wake_listener
                .try_wait(|_| {})
                .map_err(|e| LinkError::new("clearing wake events", e))?;
            return Ok(n);
        }
        self.wake_listener
            .timed_wait(|_| {}, timeout)
            .map_err(|e| LinkError::new("waiting for a wake event", e))?;
        drain()
    }

    fn drain_inbox(&self, inbox: &mut Vec<PeerMsg>) -> Result<(), LinkError> {
        while let Some(s) = self
            .inbox
            .receive()
            .map_err(|e| LinkError::new("receiving a peer message", e))?
        {
            inbox.push(PeerMsg {
                header: *s.user_header(),
                payload: s.payload().to_vec(),
            });
        }
        Ok(())
    }

    /// Each message is written in place into a loaned sample.
    fn send_peers(&self, out: &[PeerMsg]) -> Result<(), LinkError> {
        for m in out {
            let Some(Some(p)) = self.peers.get(m.header.to.index()) else {
                continue;
            };
            let to = m.header.to;
            let mut s = p
                .loan_slice_uninit(m.payload.len())
                .map_err(|e| LinkError {
                    what: "loaning a peer message",
                    reason: format!("to robot {to}: {e:?}"),
                })?;
            *s.user_header_mut() = m.header;
            s.write_from_slice(&m.payload)
                .send()
                .map_err(|e| LinkError {
                    what: "sending a peer message",
                    reason: format!("to robot {to}: {e:?}"),
                })?;
        }
        Ok(())
    }

    fn send_commit(&self, c: &Commit) -> Result<(), LinkError> {
        let mut s = self
            .intent
            .loan_slice_uninit(c.words.len())
            .map_err(|e| LinkError::new("loaning an intent", e))?;
        *s.user_header_mut() = c.header;
        s.write_from_slice(&c.words)
            .send()
            .map_err(|e| LinkError::new("sending an intent", e))?;
        self.reply
            .notify()
            .map_err(|e| LinkError::new("notifying the server", e))?;
        Ok(())
    }
}

/// The training ports of a robot process: trajectory segments out, actor weights in.
pub struct TrainPorts {
    traj: Publisher<ipc::Service, [f32], TrajHeader>,
    weights: Subscriber<ipc::Service, [f32], WeightsHeader>,
    notify: Notifier<ipc::Service>,
}

impl TrainPorts {
    /// Opens the trainer services of run `run_id` (created by the world server).
    pub fn open(ports: &AgentPorts, run_id: &str) -> Result<Self> {
        let node = &ports.node;
        let traj_name = svc(run_id, services::TRAJ)?;
        let traj_svc = open_with_retry(&traj_name.to_string(), || {
            node.service_builder(&traj_name)
                .publish_subscribe::<[f32]>()
                .user_header::<TrajHeader>()
                .open()
        })?;
        // A full trainer buffer discards the newest segment instead of blocking this robot
        // forever behind a stalled trainer; the trainer detects and counts the gap.
        let traj = traj_svc
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .initial_max_slice_len(8 * 1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .context("creating trajectory publisher")?;
        let w_name = svc(run_id, services::WEIGHTS)?;
        let w_svc = open_with_retry(&w_name.to_string(), || {
            node.service_builder(&w_name)
                .publish_subscribe::<[f32]>()
                .user_header::<WeightsHeader>()
                .open()
        })?;
        let weights = w_svc
            .subscriber_builder()
            .create()
            .context("creating weights subscriber")?;
        let e_name = svc(run_id, services::TRAIN_EVENT)?;
        let e_svc = open_with_retry(&e_name.to_string(), || {
            node.service_builder(&e_name).event().open()
        })?;
        let notify = e_svc
            .notifier_builder()
            .create()
            .context("creating trainer notifier")?;
        Ok(Self {
            traj,
            weights,
            notify,
        })
    }
}

impl TrainerLink for TrainPorts {
    fn send_traj(&self, header: &TrajHeader, data: &[f32]) -> Result<(), LinkError> {
        let mut s = self
            .traj
            .loan_slice_uninit(data.len())
            .map_err(|e| LinkError::new("loaning a trajectory segment", e))?;
        *s.user_header_mut() = *header;
        s.write_from_slice(data)
            .send()
            .map_err(|e| LinkError::new("sending a trajectory segment", e))?;
        self.notify
            .notify()
            .map_err(|e| LinkError::new("notifying the trainer", e))?;
        Ok(())
    }

    fn receive_weights(&self) -> Result<Option<(WeightsHeader, Vec<f32>)>, LinkError> {
        let mut newest: Option<(WeightsHeader, Vec<f32>)> = None;
        while let Some(s) = self
            .weights
            .receive()
            .map_err(|e| LinkError::new("receiving weights", e))?
        {
            let h = *s.user_header();
            if newest.as_ref().is_none_or(|(n, _)| h.version > n.version) {
                newest = Some((h, s.payload().to_vec()));
            }
        }
        Ok(newest)
    }
}
