//! The iceoryx2 transport of the benchmark: the only module of `dme bench ipc` that touches
//! iceoryx2.
//!
//! The benchmark process creates every service of a row with explicit QoS before it starts
//! the row's peers, which open them with retries. Messages are the project's wire headers as
//! user headers plus `[u32]` / `[u8]` slices written in place into loaned samples. In event
//! mode every publish is followed by a notification and receivers wait on a listener, then
//! drain all their subscribers (notifications are hints: they coalesce, and `timed_wait` can
//! return `Ok(0)` early). In busy-poll mode nobody notifies and receivers spin on
//! `receive()`.

use super::content::{
    ACK_WORDS, HELLO_ITERATION, INTENT_WORDS, PEER_HEADER_BYTES, STOP_KIND, WAKE_WORDS,
    checksum_bytes, checksum_words, clock_ns, intent_header, intent_words, map_bytes,
    map_slice_len, peer_header, stamp_wake_words, stop_header, wake_header, wake_words,
};
use super::procs::{
    Peers, ROUND_TIMEOUT, START_TIMEOUT, Ticker, WAIT_SLICE, Watchdog, check_deadline,
};
use super::{BenchPeerArgs, Driver, PeerRole, RowSpec, Transport, Wake, WireBytes};
use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared::iox::open_with_retry;
use shared::iox::{node, svc};
use shared::msg::{IntentHeader, IntentKind, PeerHeader, WakeHeader, WakeKind};
use std::time::Instant;

/// Nodes a one-to-one service admits: the two ends plus room for a cleanup node.
const PAIR_NODES: usize = 4;
/// Publishers or subscribers a one-to-one service admits (one is used).
const PAIR_PORTS: usize = 2;
/// Samples a subscriber buffers: a ping-pong has one in flight, plus the stop message.
const SUBSCRIBER_BUFFER: usize = 4;

type WakePub = Publisher<ipc::Service, [u32], WakeHeader>;
type WakeSub = Subscriber<ipc::Service, [u32], WakeHeader>;
type IntentPub = Publisher<ipc::Service, [u32], IntentHeader>;
type IntentSub = Subscriber<ipc::Service, [u32], IntentHeader>;
type MapPub = Publisher<ipc::Service, [u8], PeerHeader>;
type MapSub = Subscriber<ipc::Service, [u8], PeerHeader>;
type AckPub = Publisher<ipc::Service, [u64], ()>;
type AckSub = Subscriber<ipc::Service, [u64], ()>;

/// Service-name suffixes of a row (prefixed by `dme/<run>/bench/<group>/`).
mod names {
    pub const WAKE: &str = "wake";
    pub const WAKE_EVENT: &str = "wake-evt";
    pub const INTENT: &str = "intent";
    pub const REPLY_EVENT: &str = "reply-evt";
    pub const MAP: &str = "map";
    pub const MAP_EVENT: &str = "map-evt";
    pub const ACK: &str = "ack";
    pub const ACK_EVENT: &str = "ack-evt";
}

fn service(run_id: &str, group: &str, name: &str) -> Result<ServiceName> {
    Ok(svc(run_id, &format!("bench/{group}/{name}"))?)
}

/// A peer process's listener on the event service `name`, which the bench process created.
fn open_listener(
    node: &Node<ipc::Service>,
    run_id: &str,
    group: &str,
    name: &str,
) -> Result<Listener<ipc::Service>> {
    let name = service(run_id, group, name)?;
    open_with_retry(&name.to_string(), || {
        node.service_builder(&name).event().open()
    })?
    .listener_builder()
    .create()
    .with_context(|| format!("creating the listener of {name}"))
}

/// A peer process's notifier on the event service `name`, which the bench process created.
fn open_notifier(
    node: &Node<ipc::Service>,
    run_id: &str,
    group: &str,
    name: &str,
) -> Result<Notifier<ipc::Service>> {
    let name = service(run_id, group, name)?;
    open_with_retry(&name.to_string(), || {
        node.service_builder(&name).event().open()
    })?
    .notifier_builder()
    .create()
    .with_context(|| format!("creating the notifier of {name}"))
}

/// The benchmark process's iceoryx2 node, shared by every row of a run.
pub struct Endpoint {
    node: Node<ipc::Service>,
}

impl Endpoint {
    /// Creates the node of run `run_id`.
    pub fn create(run_id: &str) -> Result<Self> {
        Ok(Self {
            node: node(run_id, "bench")?,
        })
    }
}

/// Waits up to one slice for a notification (event mode) or yields the CPU for a moment
/// (busy-poll mode).
fn idle(listener: &Listener<ipc::Service>, wake: Wake) -> Result<()> {
    match wake {
        Wake::Event => {
            listener
                .timed_wait(|_| {}, WAIT_SLICE)
                .context("waiting on a listener")?;
        }
        Wake::BusyPoll | Wake::Blocking => std::hint::spin_loop(),
    }
    Ok(())
}

fn ticker(wake: Wake) -> Ticker {
    match wake {
        Wake::BusyPoll => Ticker::spinning(),
        Wake::Event | Wake::Blocking => Ticker::blocking(),
    }
}

/// The server side of the tick round trip over iceoryx2.
pub struct TickServer {
    wake: Vec<WakePub>,
    wake_evt: Vec<Notifier<ipc::Service>>,
    intent: Vec<IntentSub>,
    reply: Listener<ipc::Service>,
    mode: Wake,
    words: Vec<u32>,
    answered: Vec<bool>,
    sink: u32,
    peers: Peers,
}

impl TickServer {
    /// Creates the row's services, starts `spec.n_peers` agents and waits for their hello.
    pub fn start(endpoint: &Endpoint, spec: &RowSpec<'_>) -> Result<Self> {
        let node = &endpoint.node;
        let n = spec.n_peers;
        let (run_id, group) = (spec.run_id, spec.group.as_str());
        let mut wake = Vec::with_capacity(n);
        let mut wake_evt = Vec::with_capacity(n);
        let mut intent = Vec::with_capacity(n);
        for i in 0..n {
            let s = node
                .service_builder(&service(run_id, group, &format!("{}/{i}", names::WAKE))?)
                .publish_subscribe::<[u32]>()
                .user_header::<WakeHeader>()
                .max_publishers(PAIR_PORTS)
                .max_subscribers(PAIR_PORTS)
                .max_nodes(PAIR_NODES)
                .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .with_context(|| format!("creating service wake/{i}"))?;
            wake.push(
                s.publisher_builder()
                    .initial_max_slice_len(WAKE_WORDS)
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .with_context(|| format!("creating publisher wake/{i}"))?,
            );
            let e = node
                .service_builder(&service(
                    run_id,
                    group,
                    &format!("{}/{i}", names::WAKE_EVENT),
                )?)
                .event()
                .max_notifiers(PAIR_PORTS)
                .max_listeners(PAIR_PORTS)
                .max_nodes(PAIR_NODES)
                .create()
                .with_context(|| format!("creating event wake-evt/{i}"))?;
            wake_evt.push(
                e.notifier_builder()
                    .create()
                    .with_context(|| format!("creating notifier wake-evt/{i}"))?,
            );
            let s = node
                .service_builder(&service(run_id, group, &format!("{}/{i}", names::INTENT))?)
                .publish_subscribe::<[u32]>()
                .user_header::<IntentHeader>()
                .max_publishers(PAIR_PORTS)
                .max_subscribers(PAIR_PORTS)
                .max_nodes(PAIR_NODES)
                .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .with_context(|| format!("creating service intent/{i}"))?;
            intent.push(
                s.subscriber_builder()
                    .create()
                    .with_context(|| format!("creating subscriber intent/{i}"))?,
            );
        }
        let e = node
            .service_builder(&service(run_id, group, names::REPLY_EVENT)?)
            .event()
            .max_notifiers(n + 1)
            .max_listeners(PAIR_PORTS)
            .max_nodes(n + PAIR_NODES)
            .create()
            .context("creating event reply-evt")?;
        let reply = e
            .listener_builder()
            .create()
            .context("creating listener reply-evt")?;
        let mut peers = Peers::default();
        for i in 0..n {
            peers.spawn(
                spec.peer_command()?,
                &spec.peer_args(PeerRole::TickAgent, Transport::Iceoryx2, i),
                format!("agent {i} (iceoryx2 {})", spec.wake.as_str()),
            )?;
        }
        let mut server = Self {
            wake,
            wake_evt,
            intent,
            reply,
            mode: spec.wake,
            words: wake_words(),
            answered: vec![false; n],
            sink: 0,
            peers,
        };
        server.wait_hello()?;
        Ok(server)
    }

    fn wait_hello(&mut self) -> Result<()> {
        let deadline = Instant::now() + START_TIMEOUT;
        let mut missing = self.intent.len();
        while missing > 0 {
            for (i, sub) in self.intent.iter().enumerate() {
                while let Some(s) = sub.receive().context("receiving a hello")? {
                    if IntentKind::from_u32(s.user_header().kind) == Some(IntentKind::Hello)
                        && !self.answered[i]
                    {
                        self.answered[i] = true;
                        missing -= 1;
                    }
                }
            }
            if missing > 0 {
                // Agents notify their hello in every mode.
                self.reply
                    .timed_wait(|_| {}, WAIT_SLICE)
                    .context("waiting for the agents' hello")?;
                self.peers.check()?;
                check_deadline(deadline, "waiting for the agents' hello")?;
            }
        }
        Ok(())
    }
}

impl Driver for TickServer {
    fn settle(&mut self) -> Result<()> {
        // Replies drained before their notification was consumed leave stale wake-ups.
        self.reply
            .try_wait(|_| {})
            .context("clearing stale notifications")?;
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        stamp_wake_words(&mut self.words, seq);
        let expected = checksum_words(&self.words);
        for (robot, publisher) in self.wake.iter().enumerate() {
            let mut sample = publisher
                .loan_slice_uninit(WAKE_WORDS)
                .with_context(|| format!("loaning a wake-up for agent {robot}"))?;
            *sample.user_header_mut() = wake_header(seq, WakeKind::Step);
            let receivers = sample
                .write_from_slice(&self.words)
                .send()
                .with_context(|| format!("sending a wake-up to agent {robot}"))?;
            if receivers == 0 {
                bail!("agent {robot} is not connected");
            }
            if self.mode == Wake::Event {
                self.wake_evt[robot]
                    .notify()
                    .with_context(|| format!("notifying agent {robot}"))?;
            }
        }
        self.answered.fill(false);
        let mut pending = self.intent.len();
        let deadline = Instant::now() + ROUND_TIMEOUT;
        let mut ticker = ticker(self.mode);
        loop {
            for (robot, sub) in self.intent.iter().enumerate() {
                if self.answered[robot] {
                    continue;
                }
                while let Some(s) = sub.receive().context("receiving an intent")? {
                    if s.user_header().seq != seq {
                        continue;
                    }
                    let words = s.payload();
                    if words.first() != Some(&expected) {
                        bail!("agent {robot} answered round {seq} with a wrong checksum");
                    }
                    self.sink = self.sink.wrapping_add(checksum_words(words));
                    self.answered[robot] = true;
                    pending -= 1;
                    break;
                }
            }
            if pending == 0 {
                std::hint::black_box(self.sink);
                return Ok(None);
            }
            idle(&self.reply, self.mode)?;
            if ticker.due() {
                self.peers.check()?;
                check_deadline(deadline, "waiting for intents")?;
            }
        }
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: std::mem::size_of::<WakeHeader>() + WAKE_WORDS * size_of::<u32>(),
            reply: std::mem::size_of::<IntentHeader>() + INTENT_WORDS * size_of::<u32>(),
        }
    }

    fn finish(mut self) -> Result<()> {
        for (robot, publisher) in self.wake.iter().enumerate() {
            let mut sample = publisher
                .loan_slice_uninit(0)
                .with_context(|| format!("loaning the stop message for agent {robot}"))?;
            *sample.user_header_mut() = wake_header(0, WakeKind::End);
            sample
                .write_from_fn(|_| 0)
                .send()
                .with_context(|| format!("sending the stop message to agent {robot}"))?;
            self.wake_evt[robot]
                .notify()
                .with_context(|| format!("notifying agent {robot}"))?;
        }
        self.peers.finish()
    }
}

/// The agent side of the tick round trip over iceoryx2.
pub fn tick_agent(args: &BenchPeerArgs) -> Result<()> {
    let (run_id, group, robot) = (args.run_id.as_str(), args.group.as_str(), args.index);
    let node = node(run_id, &format!("bench-agent-{robot}"))?;
    let name = service(run_id, group, &format!("{}/{robot}", names::WAKE))?;
    let wake: WakeSub = open_with_retry(&name.to_string(), || {
        node.service_builder(&name)
            .publish_subscribe::<[u32]>()
            .user_header::<WakeHeader>()
            .open()
    })?
    .subscriber_builder()
    .create()
    .context("creating the wake-up subscriber")?;
    let listener = open_listener(
        &node,
        run_id,
        group,
        &format!("{}/{robot}", names::WAKE_EVENT),
    )?;
    let name = service(run_id, group, &format!("{}/{robot}", names::INTENT))?;
    let intent: IntentPub = open_with_retry(&name.to_string(), || {
        node.service_builder(&name)
            .publish_subscribe::<[u32]>()
            .user_header::<IntentHeader>()
            .open()
    })?
    .publisher_builder()
    .initial_max_slice_len(INTENT_WORDS)
    .allocation_strategy(AllocationStrategy::PowerOfTwo)
    .create()
    .context("creating the intent publisher")?;
    let reply = open_notifier(&node, run_id, group, names::REPLY_EVENT)?;

    let mut path = intent_words(robot);
    let mut hello = intent
        .loan_slice_uninit(INTENT_WORDS)
        .context("loaning the hello")?;
    *hello.user_header_mut() = intent_header(0, robot, IntentKind::Hello);
    hello
        .write_from_slice(&path)
        .send()
        .context("sending the hello")?;
    reply.notify().context("notifying the hello")?;

    let mut dog = Watchdog::new(args.parent_pid);
    let mut ticker = ticker(args.wake);
    loop {
        let mut handled = false;
        while let Some(s) = wake.receive().context("receiving a wake-up")? {
            dog.activity();
            let header = *s.user_header();
            if WakeKind::from_u32(header.kind) == Some(WakeKind::End) {
                return Ok(());
            }
            path[0] = checksum_words(s.payload());
            drop(s);
            let mut answer = intent
                .loan_slice_uninit(INTENT_WORDS)
                .context("loaning an intent")?;
            *answer.user_header_mut() = intent_header(header.seq, robot, IntentKind::Commit);
            answer
                .write_from_slice(&path)
                .send()
                .context("sending an intent")?;
            if args.wake == Wake::Event {
                reply.notify().context("notifying the server")?;
            }
            handled = true;
        }
        if !handled {
            idle(&listener, args.wake)?;
            if ticker.due() {
                dog.check()?;
            }
        }
    }
}

/// The sender side of the peer map exchange over iceoryx2.
pub struct MapSender {
    map: MapPub,
    map_evt: Notifier<ipc::Service>,
    ack: AckSub,
    ack_listener: Listener<ipc::Service>,
    mode: Wake,
    bytes: Vec<u8>,
    expected: u64,
    peers: Peers,
}

impl MapSender {
    /// Creates the row's services, starts the receiver and waits for its hello.
    pub fn start(endpoint: &Endpoint, spec: &RowSpec<'_>) -> Result<Self> {
        let node = &endpoint.node;
        let (run_id, group) = (spec.run_id, spec.group.as_str());
        let slice_len = map_slice_len(spec.bytes);
        let s = node
            .service_builder(&service(run_id, group, names::MAP)?)
            .publish_subscribe::<[u8]>()
            .user_header::<PeerHeader>()
            .max_publishers(PAIR_PORTS)
            .max_subscribers(PAIR_PORTS)
            .max_nodes(PAIR_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
            .context("creating service map")?;
        let map = s
            .publisher_builder()
            .initial_max_slice_len(slice_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .context("creating publisher map")?;
        let map_evt = node
            .service_builder(&service(run_id, group, names::MAP_EVENT)?)
            .event()
            .max_notifiers(PAIR_PORTS)
            .max_listeners(PAIR_PORTS)
            .max_nodes(PAIR_NODES)
            .create()
            .context("creating event map-evt")?
            .notifier_builder()
            .create()
            .context("creating notifier map-evt")?;
        let ack = node
            .service_builder(&service(run_id, group, names::ACK)?)
            .publish_subscribe::<[u64]>()
            .max_publishers(PAIR_PORTS)
            .max_subscribers(PAIR_PORTS)
            .max_nodes(PAIR_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
            .context("creating service ack")?
            .subscriber_builder()
            .create()
            .context("creating subscriber ack")?;
        let ack_listener = node
            .service_builder(&service(run_id, group, names::ACK_EVENT)?)
            .event()
            .max_notifiers(PAIR_PORTS)
            .max_listeners(PAIR_PORTS)
            .max_nodes(PAIR_NODES)
            .create()
            .context("creating event ack-evt")?
            .listener_builder()
            .create()
            .context("creating listener ack-evt")?;
        let mut peers = Peers::default();
        peers.spawn(
            spec.peer_command()?,
            &spec.peer_args(PeerRole::MapReceiver, Transport::Iceoryx2, 0),
            format!("map receiver (iceoryx2 {})", spec.wake.as_str()),
        )?;
        let bytes = map_bytes(spec.bytes);
        let expected = checksum_bytes(&bytes);
        let mut sender = Self {
            map,
            map_evt,
            ack,
            ack_listener,
            mode: spec.wake,
            bytes,
            expected,
            peers,
        };
        sender.wait_hello()?;
        Ok(sender)
    }

    fn wait_hello(&mut self) -> Result<()> {
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            while let Some(s) = self.ack.receive().context("receiving the hello")? {
                if s.payload().first() == Some(&HELLO_ITERATION) {
                    return Ok(());
                }
            }
            self.ack_listener
                .timed_wait(|_| {}, WAIT_SLICE)
                .context("waiting for the receiver's hello")?;
            self.peers.check()?;
            check_deadline(deadline, "waiting for the receiver's hello")?;
        }
    }
}

impl Driver for MapSender {
    fn settle(&mut self) -> Result<()> {
        self.ack_listener
            .try_wait(|_| {})
            .context("clearing stale notifications")?;
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        let mut sample = self
            .map
            .loan_slice_uninit(self.bytes.len())
            .context("loaning a map message")?;
        *sample.user_header_mut() = peer_header(clock_ns(), seq, self.bytes.len());
        let receivers = sample
            .write_from_slice(&self.bytes)
            .send()
            .context("sending a map message")?;
        if receivers == 0 {
            bail!("the map receiver is not connected");
        }
        if self.mode == Wake::Event {
            self.map_evt.notify().context("notifying the receiver")?;
        }
        let iteration = u64::from(seq as u32);
        let deadline = Instant::now() + ROUND_TIMEOUT;
        let mut ticker = ticker(self.mode);
        loop {
            while let Some(s) = self.ack.receive().context("receiving an ack")? {
                let &[it, one_way_ns, checksum] = s.payload() else {
                    bail!("the map receiver sent a malformed acknowledgement");
                };
                if it != iteration {
                    continue;
                }
                if checksum != self.expected {
                    bail!("the map receiver answered iteration {seq} with a wrong checksum");
                }
                return Ok(Some(one_way_ns));
            }
            idle(&self.ack_listener, self.mode)?;
            if ticker.due() {
                self.peers.check()?;
                check_deadline(deadline, "waiting for the map acknowledgement")?;
            }
        }
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: PEER_HEADER_BYTES + self.bytes.len(),
            reply: ACK_WORDS * size_of::<u64>(),
        }
    }

    fn finish(mut self) -> Result<()> {
        let mut sample = self
            .map
            .loan_slice_uninit(0)
            .context("loaning the stop message")?;
        *sample.user_header_mut() = stop_header();
        sample
            .write_from_fn(|_| 0)
            .send()
            .context("sending the stop message")?;
        self.map_evt.notify().context("notifying the receiver")?;
        self.peers.finish()
    }
}

/// The receiver side of the peer map exchange over iceoryx2.
pub fn map_receiver(args: &BenchPeerArgs) -> Result<()> {
    let (run_id, group) = (args.run_id.as_str(), args.group.as_str());
    let node = node(run_id, "bench-map-receiver")?;
    let name = service(run_id, group, names::MAP)?;
    let map: MapSub = open_with_retry(&name.to_string(), || {
        node.service_builder(&name)
            .publish_subscribe::<[u8]>()
            .user_header::<PeerHeader>()
            .open()
    })?
    .subscriber_builder()
    .create()
    .context("creating the map subscriber")?;
    let listener = open_listener(&node, run_id, group, names::MAP_EVENT)?;
    let name = service(run_id, group, names::ACK)?;
    let ack: AckPub = open_with_retry(&name.to_string(), || {
        node.service_builder(&name)
            .publish_subscribe::<[u64]>()
            .open()
    })?
    .publisher_builder()
    .initial_max_slice_len(ACK_WORDS)
    .allocation_strategy(AllocationStrategy::PowerOfTwo)
    .create()
    .context("creating the ack publisher")?;
    let ack_evt = open_notifier(&node, run_id, group, names::ACK_EVENT)?;

    ack.loan_slice_uninit(ACK_WORDS)
        .context("loaning the hello")?
        .write_from_slice(&[HELLO_ITERATION, 0, 0])
        .send()
        .context("sending the hello")?;
    ack_evt.notify().context("notifying the hello")?;

    let mut dog = Watchdog::new(args.parent_pid);
    let mut ticker = ticker(args.wake);
    let mut copy: Vec<u8> = Vec::new();
    loop {
        let mut handled = false;
        while let Some(s) = map.receive().context("receiving a map message")? {
            dog.activity();
            let header = *s.user_header();
            if header.kind == STOP_KIND {
                return Ok(());
            }
            // Copy the map out of shared memory, as the agent's inbox does.
            copy.clear();
            copy.extend_from_slice(s.payload());
            drop(s);
            let checksum = checksum_bytes(&copy);
            let one_way_ns = clock_ns().saturating_sub(header.seq);
            ack.loan_slice_uninit(ACK_WORDS)
                .context("loaning an ack")?
                .write_from_slice(&[u64::from(header.msg_seq), one_way_ns, checksum])
                .send()
                .context("sending an ack")?;
            if args.wake == Wake::Event {
                ack_evt.notify().context("notifying the sender")?;
            }
            handled = true;
        }
        if !handled {
            idle(&listener, args.wake)?;
            if ticker.due() {
                dog.check()?;
            }
        }
    }
}
