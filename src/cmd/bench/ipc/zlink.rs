//! The Zenoh rows: the same tick round trip and peer map exchange over Zenoh peer sessions
//! on TCP loopback, with the frames the run's Zenoh transport sends (`shared::wire`).
//!
//! The benchmark process listens on a free loopback port and writes the endpoint into the
//! run directory (`<group>.zenoh`) before it starts the peers, which connect to it. Each
//! peer says hello once its publisher reaches the benchmark process; receivers block on
//! their subscriber's queue (Zenoh has no event to wait on: its own threads read the
//! socket and hand samples over a channel).

use super::content::{
    HELLO_ITERATION, STOP_KIND, checksum_bytes, checksum_words, clock_ns, intent_header,
    intent_words, map_bytes, peer_header, stamp_wake_words, stop_header, wake_header, wake_words,
};
use super::procs::{Peers, ROUND_TIMEOUT, START_TIMEOUT, WAIT_SLICE, Watchdog, check_deadline};
use super::{BenchPeerArgs, Driver, PeerRole, RowSpec, Transport, WireBytes};
use ::zenoh::Wait;
use ::zenoh::handlers::{FifoChannel, FifoChannelHandler};
use ::zenoh::pubsub::{Publisher, Subscriber};
use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::Sample;
use anyhow::{Context, Result, bail};
use shared::msg::{IntentHeader, IntentKind, PeerHeader, WakeHeader, WakeKind};
use shared::wire;
use std::time::Instant;

type Sub = Subscriber<FifoChannelHandler<Sample>>;

/// Bytes of an acknowledgement: iteration, one-way time, checksum.
const ACK_BYTES: usize = 24;

fn endpoint_file(run_id: &str, group: &str) -> String {
    format!("{}{group}.zenoh", shared::rundir::run_dir(run_id))
}

fn key(run_id: &str, group: &str, name: &str) -> String {
    format!("dmebench/{run_id}/{group}/{name}")
}

fn publisher(s: &::zenoh::Session, k: String) -> Result<Publisher<'static>> {
    s.declare_publisher(k)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring a publisher: {e}"))
}

fn subscriber(s: &::zenoh::Session, k: String) -> Result<Sub> {
    s.declare_subscriber(k)
        .with(FifoChannel::new(1024))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring a subscriber: {e}"))
}

/// The row's transport: across hosts if it has a peers' host.
fn transport(spec: &RowSpec<'_>) -> Transport {
    if spec.hosts.is_some() {
        Transport::ZenohNetns
    } else {
        Transport::Zenoh
    }
}

/// The benchmark side's session, listening on a free port (on loopback, or on the
/// bridge for a row across hosts) that it records for the peers of row `spec`.
fn listen(spec: &RowSpec<'_>) -> Result<::zenoh::Session> {
    let endpoint = match spec.hosts {
        Some(h) => {
            let port = std::net::TcpListener::bind((h.here(), 0))
                .and_then(|l| l.local_addr())
                .with_context(|| format!("choosing a free port on {}", h.here()))?
                .port();
            format!("tcp/{}:{port}", h.here())
        }
        None => shared::zlink::free_loopback_endpoint()?,
    };
    let secret = shared::zlink::Secret::generate()?;
    let session = shared::zlink::open(std::slice::from_ref(&endpoint), &[], &secret)?;
    let file = endpoint_file(spec.run_id, &spec.group);
    // The endpoint, then the secret (the run directory is its user's only).
    std::fs::write(&file, format!("{endpoint}\n{}", secret.reveal()))
        .with_context(|| format!("writing {file}"))?;
    Ok(session)
}

/// A peer's session, connected to the benchmark process of its row.
fn connect(args: &BenchPeerArgs) -> Result<::zenoh::Session> {
    let file = endpoint_file(&args.run_id, &args.group);
    let text = std::fs::read_to_string(&file).with_context(|| format!("reading {file}"))?;
    let (endpoint, secret) = text
        .split_once('\n')
        .with_context(|| format!("{file}: expected the endpoint, then the secret"))?;
    Ok(shared::zlink::open(
        &["tcp/127.0.0.1:0".to_string()],
        &[endpoint.to_string()],
        &shared::zlink::Secret::new(secret)?,
    )?)
}

/// Waits until `p` reaches a subscriber.
fn wait_matching(p: &Publisher<'_>, dog: &Watchdog) -> Result<()> {
    let deadline = Instant::now() + START_TIMEOUT;
    while !p
        .matching_status()
        .wait()
        .map_err(|e| anyhow::anyhow!("checking the subscribers: {e}"))?
        .matching()
    {
        dog.check()?;
        check_deadline(deadline, "waiting for the benchmark process")?;
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    Ok(())
}

/// The next sample of `sub`, running `check` between waits.
fn next(sub: &Sub, check: &mut dyn FnMut() -> Result<()>) -> Result<Vec<u8>> {
    loop {
        if let Some(s) = sub
            .recv_timeout(WAIT_SLICE)
            .map_err(|e| anyhow::anyhow!("receiving: {e}"))?
        {
            return Ok(s.payload().to_bytes().into_owned());
        }
        check()?;
    }
}

fn put(p: &Publisher<'_>, frame: &[u8]) -> Result<()> {
    p.put(frame)
        .wait()
        .map_err(|e| anyhow::anyhow!("publishing: {e}"))
}

/// The server side of the tick round trip over Zenoh.
pub struct TickServer {
    _session: ::zenoh::Session,
    wake: Vec<Publisher<'static>>,
    intent: Sub,
    peers: Peers,
    header: WakeHeader,
    words: Vec<u32>,
    frame: Vec<u8>,
    reply_len: usize,
    got: Vec<u32>,
    sink: u32,
}

impl TickServer {
    /// Starts `spec.n_peers` agents and waits until each has said hello.
    pub fn start(spec: &RowSpec<'_>) -> Result<Self> {
        let session = listen(spec)?;
        let mut wake = Vec::with_capacity(spec.n_peers);
        for i in 0..spec.n_peers {
            wake.push(publisher(
                &session,
                key(spec.run_id, &spec.group, &format!("wake/{i}")),
            )?);
        }
        let intent = subscriber(&session, key(spec.run_id, &spec.group, "intent/*"))?;
        let mut peers = Peers::default();
        for i in 0..spec.n_peers {
            peers.spawn(
                spec.peer_command()?,
                &spec.peer_args(PeerRole::TickAgent, transport(spec), i),
                format!("agent {i} ({})", transport(spec).as_str()),
            )?;
        }
        let deadline = Instant::now() + START_TIMEOUT;
        let mut seen = vec![false; spec.n_peers];
        let mut got = Vec::new();
        while seen.iter().any(|s| !s) {
            let bytes = next(&intent, &mut || {
                peers.check()?;
                check_deadline(deadline, "waiting for the agents' hello")
            })?;
            let h: IntentHeader = wire::decode_into(&bytes, &mut got)?;
            let slot = seen
                .get_mut(h.robot.index())
                .filter(|_| IntentKind::from_u32(h.kind) == Some(IntentKind::Hello))
                .context("a bench agent sent an unexpected hello")?;
            *slot = true;
        }
        Ok(Self {
            _session: session,
            wake,
            intent,
            peers,
            header: wake_header(0, WakeKind::Step),
            words: wake_words(),
            frame: Vec::new(),
            reply_len: 0,
            got,
            sink: 0,
        })
    }
}

impl Driver for TickServer {
    fn settle(&mut self) -> Result<()> {
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        self.header.seq = seq;
        self.header.tick = seq;
        stamp_wake_words(&mut self.words, seq);
        let expected = checksum_words(&self.words);
        for p in &self.wake {
            // One encode per agent, as a server whose wake-ups differ per robot would do.
            wire::encode_into(&self.header, &self.words, &mut self.frame);
            put(p, &self.frame)?;
        }
        let deadline = Instant::now() + ROUND_TIMEOUT;
        for _ in 0..self.wake.len() {
            let peers = &mut self.peers;
            let bytes = next(&self.intent, &mut || {
                peers.check()?;
                check_deadline(deadline, "waiting for intents")
            })?;
            self.got.clear();
            let h: IntentHeader = wire::decode_into(&bytes, &mut self.got)?;
            if h.seq != seq || self.got.first() != Some(&expected) {
                bail!("agent {} answered round {seq} with a wrong intent", h.robot);
            }
            self.reply_len = bytes.len();
            self.sink = self.sink.wrapping_add(checksum_words(&self.got));
        }
        std::hint::black_box(self.sink);
        Ok(None)
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: self.frame.len(),
            reply: self.reply_len,
        }
    }

    fn finish(self) -> Result<()> {
        let Self {
            wake,
            mut peers,
            mut frame,
            ..
        } = self;
        for p in &wake {
            wire::encode_into(
                &wake_header(u64::MAX, WakeKind::End),
                &[] as &[u32],
                &mut frame,
            );
            put(p, &frame)?;
        }
        peers.finish()
    }
}

/// The agent side of the tick round trip over Zenoh.
pub fn tick_agent(args: &BenchPeerArgs) -> Result<()> {
    let mut dog = Watchdog::new(args.parent_pid);
    let session = connect(args)?;
    let wake = subscriber(
        &session,
        key(&args.run_id, &args.group, &format!("wake/{}", args.index)),
    )?;
    let intent = publisher(
        &session,
        key(&args.run_id, &args.group, &format!("intent/{}", args.index)),
    )?;
    wait_matching(&intent, &dog)?;
    let mut header = intent_header(0, args.index, IntentKind::Hello);
    let mut words = intent_words(args.index);
    let mut frame = Vec::new();
    wire::encode_into(&header, &words, &mut frame);
    put(&intent, &frame)?;
    header.kind = IntentKind::Commit as u32;
    let mut got = Vec::new();
    loop {
        let bytes = next(&wake, &mut || dog.check())?;
        dog.activity();
        got.clear();
        let w: WakeHeader = wire::decode_into(&bytes, &mut got)?;
        if WakeKind::from_u32(w.kind) == Some(WakeKind::End) {
            return Ok(());
        }
        header.seq = w.seq;
        if let Some(first) = words.first_mut() {
            *first = checksum_words(&got);
        }
        wire::encode_into(&header, &words, &mut frame);
        put(&intent, &frame)?;
    }
}

fn ack_bytes(iteration: u64, one_way_ns: u64, checksum: u64) -> [u8; ACK_BYTES] {
    let mut out = [0u8; ACK_BYTES];
    out[..8].copy_from_slice(&iteration.to_le_bytes());
    out[8..16].copy_from_slice(&one_way_ns.to_le_bytes());
    out[16..].copy_from_slice(&checksum.to_le_bytes());
    out
}

fn read_ack(bytes: &[u8]) -> Result<(u64, u64, u64)> {
    if bytes.len() != ACK_BYTES {
        bail!("an acknowledgement of {} bytes", bytes.len());
    }
    let word = |i: usize| {
        let mut w = [0u8; 8];
        w.copy_from_slice(&bytes[i * 8..i * 8 + 8]);
        u64::from_le_bytes(w)
    };
    Ok((word(0), word(1), word(2)))
}

/// The sender side of the peer map exchange over Zenoh.
pub struct MapSender {
    _session: ::zenoh::Session,
    map: Publisher<'static>,
    ack: Sub,
    peers: Peers,
    header: PeerHeader,
    body: Vec<u8>,
    expected: u64,
    frame: Vec<u8>,
}

impl MapSender {
    /// Starts the receiver and waits until it has said hello.
    pub fn start(spec: &RowSpec<'_>) -> Result<Self> {
        let session = listen(spec)?;
        let map = publisher(&session, key(spec.run_id, &spec.group, "map"))?;
        let ack = subscriber(&session, key(spec.run_id, &spec.group, "ack"))?;
        let mut peers = Peers::default();
        peers.spawn(
            spec.peer_command()?,
            &spec.peer_args(PeerRole::MapReceiver, transport(spec), 0),
            "map receiver 0 (zenoh)".to_string(),
        )?;
        let deadline = Instant::now() + START_TIMEOUT;
        let hello = next(&ack, &mut || {
            peers.check()?;
            check_deadline(deadline, "waiting for the map receiver's hello")
        })?;
        if read_ack(&hello)?.0 != HELLO_ITERATION {
            bail!("the map receiver sent an unexpected hello");
        }
        let body = map_bytes(spec.bytes);
        Ok(Self {
            _session: session,
            map,
            ack,
            peers,
            header: peer_header(0, 0, body.len()),
            expected: checksum_bytes(&body),
            body,
            frame: Vec::new(),
        })
    }
}

impl Driver for MapSender {
    fn settle(&mut self) -> Result<()> {
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        self.header.seq = clock_ns();
        self.header.msg_seq = seq as u32;
        wire::encode_into(&self.header, &self.body, &mut self.frame);
        put(&self.map, &self.frame)?;
        let deadline = Instant::now() + ROUND_TIMEOUT;
        let peers = &mut self.peers;
        let bytes = next(&self.ack, &mut || {
            peers.check()?;
            check_deadline(deadline, "waiting for the map acknowledgement")
        })?;
        let (iteration, one_way, checksum) = read_ack(&bytes)?;
        if iteration != u64::from(seq as u32) || checksum != self.expected {
            bail!("the map receiver answered iteration {seq} with a wrong acknowledgement");
        }
        Ok(Some(one_way))
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: self.frame.len(),
            reply: ACK_BYTES,
        }
    }

    fn finish(self) -> Result<()> {
        let Self {
            map,
            mut peers,
            mut frame,
            ..
        } = self;
        wire::encode_into(&stop_header(), &[] as &[u8], &mut frame);
        put(&map, &frame)?;
        peers.finish()
    }
}

/// The receiver side of the peer map exchange over Zenoh.
pub fn map_receiver(args: &BenchPeerArgs) -> Result<()> {
    let mut dog = Watchdog::new(args.parent_pid);
    let session = connect(args)?;
    let map = subscriber(&session, key(&args.run_id, &args.group, "map"))?;
    let ack = publisher(&session, key(&args.run_id, &args.group, "ack"))?;
    wait_matching(&ack, &dog)?;
    put(&ack, &ack_bytes(HELLO_ITERATION, 0, 0))?;
    let mut body = Vec::new();
    loop {
        let bytes = next(&map, &mut || dog.check())?;
        dog.activity();
        body.clear();
        // Decoding copies the map out of the frame into the receiver's own vector.
        let h: PeerHeader = wire::decode_into(&bytes, &mut body)?;
        if h.kind == STOP_KIND {
            return Ok(());
        }
        let checksum = checksum_bytes(&body);
        put(
            &ack,
            &ack_bytes(
                u64::from(h.msg_seq),
                clock_ns().saturating_sub(h.seq),
                checksum,
            ),
        )?;
    }
}
