//! The world server's iceoryx2 ports and the [`Transport`] over them.
//!
//! This is the only module of the crate that touches iceoryx2. The server creates every
//! service of the run, with explicit QoS sized for the lockstep protocol (the defaults are
//! tiny and drop silently), before any agent opens them:
//! - `wake/<i>` and `intent/<i>`: one sample in flight per direction per phase; buffers of 4;
//! - `peer/<j>`: every teammate may publish to robot j's inbox in a phase, and robot j
//!   drains it at its next wake-up (at most two phases later), so the buffer holds `2n + 2`
//!   samples; safe overflow stays on so that a crashed robot's full
//!   inbox can never block a live sender, and receivers count sequence gaps;
//! - events: one notifier per agent on the shared reply event.

use crate::link::ServerLink;
use crate::world::{Answer, Reply, Transport, TransportError, Wake};
use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared::iox::{node, svc};
use shared::msg::{
    EpisodeSummary, IntentHeader, IntentKind, PeerHeader, TrainReady, TrajHeader, WakeHeader,
    WeightsHeader, services,
};
use std::time::{Duration, Instant};

/// How long the server waits for every agent's `Hello`.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(60);
/// How often, while waiting for answers, the server checks that agent processes live.
const LIVENESS_PERIOD: Duration = Duration::from_millis(50);
/// Longest single wait on the reply event.
const REPLY_POLL: Duration = Duration::from_millis(20);

/// Every port and service the server holds for a run.
pub struct ServerPorts {
    node: Node<ipc::Service>,
    /// The services, kept alive for the run's lifetime.
    _services: Vec<Box<dyn std::any::Any>>,
    wake: Vec<Publisher<ipc::Service, [u32], WakeHeader>>,
    wake_evt: Vec<Notifier<ipc::Service>>,
    intent: Vec<Subscriber<ipc::Service, [u32], IntentHeader>>,
    reply: Listener<ipc::Service>,
    pids: Vec<u32>,
    timeout: Duration,
    last_liveness: Instant,
    declared_dead: Vec<bool>,
    /// How long to poll for answers before blocking on the reply event.
    spin: Duration,
}

impl ServerPorts {
    /// Creates every service of a run of `n` robots; the server polls `spin` for answers
    /// before it blocks.
    pub fn create(run_id: &str, n: usize, agent_timeout: Duration, spin: Duration) -> Result<Self> {
        let node = node(run_id, "world-server")?;
        let nodes = n + 4;
        let mut wake_svcs = Vec::with_capacity(n);
        let mut intent_svcs = Vec::with_capacity(n);
        let mut events = Vec::with_capacity(n + 1);
        let mut peer_svcs = Vec::with_capacity(n);
        let mut wake = Vec::with_capacity(n);
        let mut wake_evt = Vec::with_capacity(n);
        let mut intent = Vec::with_capacity(n);
        for i in 0..n {
            let s = node
                .service_builder(&svc(run_id, &format!("{}/{i}", services::WAKE))?)
                .publish_subscribe::<[u32]>()
                .user_header::<WakeHeader>()
                .max_publishers(1)
                .max_subscribers(2)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(4)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .with_context(|| format!("creating service wake/{i}"))?;
            wake.push(
                s.publisher_builder()
                    .initial_max_slice_len(16 * 1024)
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .with_context(|| format!("creating publisher wake/{i}"))?,
            );
            wake_svcs.push(s);
            let e = node
                .service_builder(&svc(run_id, &format!("{}/{i}", services::WAKE_EVENT))?)
                .event()
                .max_notifiers(2)
                .max_listeners(2)
                .max_nodes(nodes)
                .create()
                .with_context(|| format!("creating event wake-evt/{i}"))?;
            wake_evt.push(
                e.notifier_builder()
                    .create()
                    .with_context(|| format!("creating notifier wake-evt/{i}"))?,
            );
            events.push(e);
            let s = node
                .service_builder(&svc(run_id, &format!("{}/{i}", services::INTENT))?)
                .publish_subscribe::<[u32]>()
                .user_header::<IntentHeader>()
                .max_publishers(2)
                .max_subscribers(1)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(4)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .with_context(|| format!("creating service intent/{i}"))?;
            intent.push(
                s.subscriber_builder()
                    .create()
                    .with_context(|| format!("creating subscriber intent/{i}"))?,
            );
            intent_svcs.push(s);
            let p = node
                .service_builder(&svc(run_id, &format!("{}/{i}", services::PEER))?)
                .publish_subscribe::<[u8]>()
                .user_header::<PeerHeader>()
                .max_publishers(n.max(2))
                .max_subscribers(2)
                .max_nodes(nodes)
                .subscriber_max_buffer_size(2 * n + 2)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .with_context(|| format!("creating service peer/{i}"))?;
            peer_svcs.push(p);
        }
        let e = node
            .service_builder(&svc(run_id, services::REPLY_EVENT)?)
            .event()
            .max_notifiers(n + 2)
            .max_listeners(2)
            .max_nodes(nodes)
            .create()
            .context("creating event reply-evt")?;
        let reply = e
            .listener_builder()
            .create()
            .context("creating listener reply-evt")?;
        events.push(e);
        Ok(Self {
            node,
            _services: vec![
                Box::new(wake_svcs),
                Box::new(intent_svcs),
                Box::new(events),
                Box::new(peer_svcs),
            ],
            wake,
            wake_evt,
            intent,
            reply,
            pids: vec![0; n],
            timeout: agent_timeout,
            last_liveness: Instant::now(),
            declared_dead: vec![false; n],
            spin,
        })
    }

    /// The server's node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}

impl ServerLink for ServerPorts {
    fn wait_hello(&mut self) -> Result<Vec<u32>> {
        let n = self.intent.len();
        let mut seen = vec![false; n];
        let t0 = Instant::now();
        while seen.iter().any(|s| !s) {
            self.reply
                .timed_wait(|_| {}, REPLY_POLL)
                .context("waiting for agents' hello")?;
            for (i, sub) in self.intent.iter().enumerate() {
                while let Some(s) = sub.receive().context("receiving hello")? {
                    let h = s.user_header();
                    if IntentKind::from_u32(h.kind) == Some(IntentKind::Hello) {
                        seen[i] = true;
                        self.pids[i] = h.pid;
                    }
                }
            }
            if t0.elapsed() > HELLO_TIMEOUT {
                let missing: Vec<usize> = (0..n).filter(|&i| !seen[i]).collect();
                bail!("robots {missing:?} did not start within {HELLO_TIMEOUT:?}");
            }
        }
        Ok(self.pids.clone())
    }

    fn set_timeout(&mut self, timeout: Duration) -> Duration {
        std::mem::replace(&mut self.timeout, timeout)
    }
}

fn process_alive(pid: u32) -> bool {
    pid != 0 && nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), None).is_ok()
}

impl ServerPorts {
    /// Robots whose process died, checked at most every [`LIVENESS_PERIOD`].
    fn dead_robots(&mut self) -> Vec<usize> {
        if self.last_liveness.elapsed() < LIVENESS_PERIOD {
            return Vec::new();
        }
        self.last_liveness = Instant::now();
        let dead: Vec<usize> = (0..self.pids.len())
            .filter(|&i| {
                !self.declared_dead[i] && self.pids[i] != 0 && !process_alive(self.pids[i])
            })
            .collect();
        for &i in &dead {
            self.declared_dead[i] = true;
        }
        dead
    }
}

impl Transport for ServerPorts {
    fn failed(&mut self) -> Vec<usize> {
        self.dead_robots()
    }

    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError> {
        let deliver = |step: &'static str, robot: usize| {
            move |e: &dyn std::fmt::Debug| TransportError::Deliver {
                step,
                robot,
                reason: format!("{e:?}"),
            }
        };
        let receive = |step: &'static str| {
            move |e: &dyn std::fmt::Debug| TransportError::Receive {
                step,
                reason: format!("{e:?}"),
            }
        };
        let n = self.intent.len();
        let mut expected: Vec<Option<u64>> = vec![None; n];
        for w in wakes {
            let p = &self.wake[w.robot];
            let mut s = p
                .loan_slice_uninit(w.words.len())
                .map_err(|e| deliver("loaning a wake-up for", w.robot)(&e))?;
            *s.user_header_mut() = w.header;
            s.write_from_slice(w.words)
                .send()
                .map_err(|e| deliver("sending a wake-up to", w.robot)(&e))?;
            self.wake_evt[w.robot]
                .notify()
                .map_err(|e| deliver("notifying", w.robot)(&e))?;
            expected[w.robot] = Some(w.header.seq);
        }
        let mut pending = wakes.len();
        let t0 = Instant::now();
        let spin_until = t0 + self.spin;
        let mut last_check = t0;
        let mut spinning = !self.spin.is_zero();
        while pending > 0 {
            // Poll first while the spin lasts (yielding to whoever shares the CPU), then
            // block on the reply event; either way the queues are drained after.
            if spinning && Instant::now() < spin_until {
                std::thread::yield_now();
            } else {
                spinning = false;
                self.reply
                    .timed_wait(|_| {}, REPLY_POLL)
                    .map_err(|e| receive("waiting for intents")(&e))?;
            }
            for (i, sub) in self.intent.iter().enumerate() {
                let Some(seq) = expected[i] else { continue };
                while let Some(s) = sub
                    .receive()
                    .map_err(|e| receive("receiving an intent")(&e))?
                {
                    let h = *s.user_header();
                    if h.seq == seq && IntentKind::from_u32(h.kind) != Some(IntentKind::Hello) {
                        answers.push((
                            i,
                            Answer::Reply(Reply {
                                header: h,
                                words: s.payload().to_vec(),
                            }),
                        ));
                        expected[i] = None;
                        pending -= 1;
                        break;
                    }
                }
            }
            if pending == 0 {
                if spinning {
                    // The notifications of the answers polled stay pending; clear them so
                    // that the next wait does not return at once.
                    self.reply
                        .try_wait(|_| {})
                        .map_err(|e| receive("clearing reply events")(&e))?;
                }
                break;
            }
            let now = Instant::now();
            let timed_out = now.duration_since(t0) > self.timeout;
            if timed_out || now.duration_since(last_check) > LIVENESS_PERIOD {
                last_check = now;
                for (i, slot) in expected.iter_mut().enumerate() {
                    if slot.is_some() && (timed_out || !process_alive(self.pids[i])) {
                        answers.push((i, Answer::Failed));
                        *slot = None;
                        pending -= 1;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The services a training run adds, created by the server: trajectory segments (agents ->
/// trainer), actor weights (trainer -> agents, the latest kept for late readers), the
/// trainer's readiness (trainer -> server) and episode summaries (server -> trainer).
///
/// Trajectory QoS: the trainer drains continuously, and the buffer holds every segment of
/// several episodes; overflow is not safe (never drops silently) and a full buffer discards
/// the newest segment, which the trainer detects as a missing (episode, round, robot) and
/// counts.
pub struct TrainServerPorts {
    _services: Vec<Box<dyn std::any::Any>>,
    ready: Subscriber<ipc::Service, TrainReady, ()>,
    ready_listener: Listener<ipc::Service>,
    summary: Publisher<ipc::Service, EpisodeSummary, ()>,
    train_notify: Notifier<ipc::Service>,
    latest: Option<TrainReady>,
}

/// Trajectory segments the trainer's buffer must hold: rounds per episode x robots x margin.
pub fn traj_buffer(n_robots: usize, max_rounds: u32) -> usize {
    (max_rounds as usize + 2) * n_robots * 4
}

/// How long the server waits for the trainer to publish the next weights.
pub const READY_TIMEOUT: Duration = Duration::from_secs(3600);

impl TrainServerPorts {
    /// Creates the training services of run `run_id` with `n` robots.
    pub fn create(
        node: &Node<ipc::Service>,
        run_id: &str,
        n: usize,
        max_rounds: u32,
    ) -> Result<Self> {
        let nodes = n + 4;
        let traj = node
            .service_builder(&svc(run_id, services::TRAJ)?)
            .publish_subscribe::<[f32]>()
            .user_header::<TrajHeader>()
            .max_publishers(n + 1)
            .max_subscribers(2)
            .max_nodes(nodes)
            .subscriber_max_buffer_size(traj_buffer(n, max_rounds))
            .history_size(0)
            .enable_safe_overflow(false)
            .create()
            .context("creating service traj")?;
        let weights = node
            .service_builder(&svc(run_id, services::WEIGHTS)?)
            .publish_subscribe::<[f32]>()
            .user_header::<WeightsHeader>()
            .max_publishers(2)
            .max_subscribers(n + 2)
            .max_nodes(nodes)
            .history_size(1)
            .subscriber_max_buffer_size(2)
            .enable_safe_overflow(true)
            .create()
            .context("creating service weights")?;
        let train_evt = node
            .service_builder(&svc(run_id, services::TRAIN_EVENT)?)
            .event()
            .max_notifiers(n + 2)
            .max_listeners(2)
            .max_nodes(nodes)
            .create()
            .context("creating event train-evt")?;
        let ready_svc = node
            .service_builder(&svc(run_id, services::TRAIN_READY)?)
            .publish_subscribe::<TrainReady>()
            .max_publishers(2)
            .max_subscribers(2)
            .max_nodes(nodes)
            .history_size(1)
            .subscriber_max_buffer_size(8)
            .enable_safe_overflow(true)
            .create()
            .context("creating service train-ready")?;
        let ready_evt = node
            .service_builder(&svc(run_id, services::TRAIN_READY_EVENT)?)
            .event()
            .max_notifiers(2)
            .max_listeners(2)
            .max_nodes(nodes)
            .create()
            .context("creating event train-ready-evt")?;
        let summary_svc = node
            .service_builder(&svc(run_id, services::SUMMARY)?)
            .publish_subscribe::<EpisodeSummary>()
            .max_publishers(2)
            .max_subscribers(2)
            .max_nodes(nodes)
            .history_size(0)
            .subscriber_max_buffer_size(256)
            .enable_safe_overflow(false)
            .create()
            .context("creating service summary")?;
        let ready = ready_svc
            .subscriber_builder()
            .create()
            .context("creating train-ready subscriber")?;
        let ready_listener = ready_evt
            .listener_builder()
            .create()
            .context("creating train-ready listener")?;
        let summary = summary_svc
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .context("creating summary publisher")?;
        let train_notify = train_evt
            .notifier_builder()
            .create()
            .context("creating train-evt notifier")?;
        Ok(Self {
            _services: vec![
                Box::new(traj),
                Box::new(weights),
                Box::new(train_evt),
                Box::new(ready_svc),
                Box::new(ready_evt),
                Box::new(summary_svc),
            ],
            ready,
            ready_listener,
            summary,
            train_notify,
            latest: None,
        })
    }

    /// Process id of the trainer, once it announced itself.
    pub fn trainer_pid(&self) -> Option<u32> {
        self.latest.map(|r| r.pid)
    }
}

impl crate::link::TrainServer for TrainServerPorts {
    /// Fails if the trainer stops or its process dies.
    fn wait_ready(&mut self, episode: u32) -> Result<u32> {
        let t0 = Instant::now();
        loop {
            while let Some(s) = self
                .ready
                .receive()
                .context("receiving trainer readiness")?
            {
                let r = *s.payload();
                if r.stopping != 0 {
                    bail!("the trainer stopped");
                }
                self.latest = Some(r);
            }
            if let Some(r) = self.latest
                && r.episode >= episode
            {
                return Ok(r.version);
            }
            if let Some(pid) = self.latest.map(|r| r.pid)
                && !process_alive(pid)
            {
                bail!("the trainer process (pid {pid}) is gone");
            }
            if t0.elapsed() > READY_TIMEOUT {
                bail!(
                    "the trainer did not get ready for episode {episode} within {READY_TIMEOUT:?}"
                );
            }
            self.ready_listener
                .timed_wait(|_| {}, REPLY_POLL * 10)
                .context("waiting for the trainer")?;
        }
    }

    fn send_summary(&mut self, summary: EpisodeSummary) -> Result<()> {
        self.summary
            .send_copy(summary)
            .context("sending an episode summary")?;
        self.train_notify
            .notify()
            .context("notifying the trainer")?;
        Ok(())
    }
}
