//! The baseline transport: Unix domain sockets carrying bincode 2 messages.
//!
//! Every message is a plain struct with the same fields as the iceoryx2 header plus a `Vec`
//! payload, encoded with `bincode::config::standard()` and framed by a 4-byte little-endian
//! length. Each agent (or map receiver) has one connected `UnixStream`; reads block, with a
//! short timeout only so that liveness and deadlines are checked while waiting.

use super::content::{
    HELLO_ITERATION, STOP_KIND, checksum_bytes, checksum_words, clock_ns, intent_header,
    intent_words, map_bytes, peer_header, stamp_wake_words, stop_header, wake_header, wake_words,
};
use super::procs::{Peers, ROUND_TIMEOUT, START_TIMEOUT, WAIT_SLICE, Watchdog, check_deadline};
use super::{BenchPeerArgs, Driver, PeerRole, RowSpec, Transport, WireBytes, socket_path};
use anyhow::{Context, Result, bail};
use shared::msg::{IntentHeader, IntentKind, PeerHeader, WakeHeader, WakeKind};
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::time::{Duration, Instant};

/// Bytes of the length prefix of a frame.
pub const FRAME_PREFIX: usize = 4;
/// Largest frame body accepted (guards decoding against garbage lengths).
pub const MAX_FRAME: usize = 32 << 20;
/// Pause between attempts to connect or accept while the other side starts.
const CONNECT_RETRY: Duration = Duration::from_millis(2);

// The message structs below mirror the wire headers field by field; when a header changes,
// these asserts fail so that the mirrors get updated too.
const _: () = assert!(size_of::<WakeHeader>() == 32, "update WakeMsg");
const _: () = assert!(size_of::<IntentHeader>() == 80, "update IntentMsg");
const _: () = assert!(size_of::<PeerHeader>() == 56, "update MapMsg");

/// A liveness check run while a socket operation waits.
pub type Check<'a> = dyn FnMut() -> Result<()> + 'a;

fn wire_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_FRAME>()
}

/// A server -> agent wake-up: the fields of [`WakeHeader`] plus the slice words.
#[derive(Debug, Clone, PartialEq, Eq, bincode::Encode, bincode::Decode)]
pub struct WakeMsg {
    /// See [`WakeHeader::seq`].
    pub seq: u64,
    /// See [`WakeHeader::tick`].
    pub tick: u64,
    /// See [`WakeHeader::kind`].
    pub kind: u32,
    /// See [`WakeHeader::flags`].
    pub flags: u32,
    /// See [`WakeHeader::n_records`].
    pub n_records: u32,
    /// See [`WakeHeader::n_links`].
    pub n_links: u32,
    /// The slice.
    pub words: Vec<u32>,
}

impl WakeMsg {
    /// The message carrying `h` and `words`.
    pub fn new(h: &WakeHeader, words: Vec<u32>) -> Self {
        Self {
            seq: h.seq,
            tick: h.tick,
            kind: h.kind,
            flags: h.flags.bits(),
            n_records: h.n_records,
            n_links: h.n_links,
            words,
        }
    }
}

/// An agent -> server intent: the fields of [`IntentHeader`] plus the slice words.
#[derive(Debug, Clone, PartialEq, Eq, bincode::Encode, bincode::Decode)]
pub struct IntentMsg {
    /// See [`IntentHeader::seq`].
    pub seq: u64,
    /// See [`IntentHeader::robot`].
    pub robot: u32,
    /// See [`IntentHeader::kind`].
    pub kind: u32,
    /// See [`IntentHeader::flags`].
    pub flags: u32,
    /// See [`IntentHeader::n_path`].
    pub n_path: u32,
    /// See [`IntentHeader::n_watch`].
    pub n_watch: u32,
    /// See [`IntentHeader::pid`].
    pub pid: u32,
    /// See [`IntentHeader::sent_mask`].
    pub sent_mask: u64,
    /// See [`IntentHeader::bytes_map`].
    pub bytes_map: u64,
    /// See [`IntentHeader::bytes_position`].
    pub bytes_position: u64,
    /// See [`IntentHeader::msgs_map`].
    pub msgs_map: u32,
    /// See [`IntentHeader::msgs_position`].
    pub msgs_position: u32,
    /// See [`IntentHeader::decisions`].
    pub decisions: u32,
    /// See [`IntentHeader::msgs_lost`].
    pub msgs_lost: u32,
    /// See [`IntentHeader::target_x`].
    pub target_x: i32,
    /// See [`IntentHeader::target_y`].
    pub target_y: i32,
    /// The slice.
    pub words: Vec<u32>,
}

impl IntentMsg {
    /// The message carrying `h` and `words`.
    pub fn new(h: &IntentHeader, words: Vec<u32>) -> Self {
        Self {
            seq: h.seq,
            robot: h.robot.get(),
            kind: h.kind,
            flags: h.flags.bits(),
            n_path: h.n_path,
            n_watch: h.n_watch,
            pid: h.pid,
            sent_mask: h.sent_mask,
            bytes_map: h.bytes_map,
            bytes_position: h.bytes_position,
            msgs_map: h.msgs_map,
            msgs_position: h.msgs_position,
            decisions: h.decisions,
            msgs_lost: h.msgs_lost,
            target_x: h.target_x,
            target_y: h.target_y,
            words,
        }
    }
}

/// A peer message: the fields of [`PeerHeader`] plus the map bytes.
#[derive(Debug, Clone, PartialEq, Eq, bincode::Encode, bincode::Decode)]
pub struct MapMsg {
    /// See [`PeerHeader::seq`] (here: the sender's clock, see `content::clock_ns`).
    pub seq: u64,
    /// See [`PeerHeader::from`].
    pub from: u32,
    /// See [`PeerHeader::to`].
    pub to: u32,
    /// See [`PeerHeader::kind`].
    pub kind: u32,
    /// See [`PeerHeader::coding`].
    pub coding: u32,
    /// See [`PeerHeader::msg_seq`] (here: the iteration).
    pub msg_seq: u32,
    /// See [`PeerHeader::pose_x`].
    pub pose_x: i32,
    /// See [`PeerHeader::pose_y`].
    pub pose_y: i32,
    /// See [`PeerHeader::target_x`].
    pub target_x: i32,
    /// See [`PeerHeader::target_y`].
    pub target_y: i32,
    /// See [`PeerHeader::width`].
    pub width: u32,
    /// See [`PeerHeader::height`].
    pub height: u32,
    /// See [`PeerHeader::episode`].
    pub reserved: u32,
    /// The map slice (empty for a position message).
    pub map: Vec<u8>,
}

impl MapMsg {
    /// The message carrying `h` and `map`.
    pub fn new(h: &PeerHeader, map: Vec<u8>) -> Self {
        Self {
            seq: h.seq,
            from: h.from.get(),
            to: h.to.get(),
            kind: h.kind,
            coding: h.coding,
            msg_seq: h.msg_seq,
            pose_x: h.pose_x,
            pose_y: h.pose_y,
            target_x: h.target_x,
            target_y: h.target_y,
            width: h.width,
            height: h.height,
            reserved: h.episode,
            map,
        }
    }
}

/// The receiver's answer to a peer message (the same three words as on iceoryx2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, bincode::Encode, bincode::Decode)]
pub struct AckMsg {
    /// The iteration (`msg_seq`) of the message answered.
    pub iteration: u64,
    /// Sender clock to receiver clock after the copy and checksum, in ns.
    pub one_way_ns: u64,
    /// Checksum of the map bytes received.
    pub checksum: u64,
}

/// Encodes `msg` into `frame` (cleared first) as a length-prefixed frame.
pub fn encode_frame<T: bincode::Encode>(msg: &T, frame: &mut Vec<u8>) -> Result<()> {
    frame.clear();
    frame.extend_from_slice(&[0; FRAME_PREFIX]);
    bincode::encode_into_std_write(msg, frame, wire_config()).context("encoding a message")?;
    let len = frame.len() - FRAME_PREFIX;
    if len > MAX_FRAME {
        bail!("message of {len} bytes exceeds the frame limit of {MAX_FRAME} bytes");
    }
    let prefix = u32::try_from(len).context("frame length")?.to_le_bytes();
    frame[..FRAME_PREFIX].copy_from_slice(&prefix);
    Ok(())
}

/// Decodes a frame body read by [`read_frame`]; the whole body must be consumed.
pub fn decode_body<T: bincode::Decode<()>>(body: &[u8]) -> Result<T> {
    let (msg, used) =
        bincode::decode_from_slice(body, wire_config()).context("decoding a message")?;
    if used != body.len() {
        bail!(
            "frame of {} bytes holds {used} bytes of message",
            body.len()
        );
    }
    Ok(msg)
}

fn is_wait(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

/// Fills `buf`, running `check` whenever a read times out; returns the bytes read, fewer
/// than `buf.len()` only at end of stream.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8], check: &mut Check<'_>) -> Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if is_wait(e.kind()) => check()?,
            Err(e) => return Err(e).context("reading from the socket"),
        }
    }
    Ok(filled)
}

/// Reads one frame's body into `body`. Returns `false` if the stream ended cleanly before
/// the frame started.
pub fn read_frame<R: Read>(r: &mut R, body: &mut Vec<u8>, check: &mut Check<'_>) -> Result<bool> {
    let mut prefix = [0u8; FRAME_PREFIX];
    match read_full(r, &mut prefix, check)? {
        0 => return Ok(false),
        FRAME_PREFIX => {}
        _ => bail!("the socket closed inside a frame header"),
    }
    let len = u32::from_le_bytes(prefix) as usize;
    if len > MAX_FRAME {
        bail!("frame of {len} bytes exceeds the limit of {MAX_FRAME} bytes");
    }
    body.resize(len, 0);
    if read_full(r, body, check)? < len {
        bail!("the socket closed inside a frame of {len} bytes");
    }
    Ok(true)
}

/// Writes all of `bytes`, running `check` whenever a write times out.
pub fn write_frame<W: Write>(w: &mut W, bytes: &[u8], check: &mut Check<'_>) -> Result<()> {
    let mut sent = 0;
    while sent < bytes.len() {
        match w.write(&bytes[sent..]) {
            Ok(0) => bail!("the socket closed while writing"),
            Ok(n) => sent += n,
            Err(e) if is_wait(e.kind()) => check()?,
            Err(e) => return Err(e).context("writing to the socket"),
        }
    }
    Ok(())
}

fn configure(stream: &UnixStream) -> Result<()> {
    stream
        .set_nonblocking(false)
        .context("making the socket blocking")?;
    stream
        .set_read_timeout(Some(WAIT_SLICE))
        .context("setting the socket read timeout")?;
    stream
        .set_write_timeout(Some(WAIT_SLICE))
        .context("setting the socket write timeout")?;
    Ok(())
}

fn connect(path: &Path, dog: &Watchdog) -> Result<UnixStream> {
    let t0 = Instant::now();
    loop {
        match UnixStream::connect(path) {
            Ok(s) => {
                configure(&s)?;
                return Ok(s);
            }
            Err(e) if t0.elapsed() > START_TIMEOUT => {
                return Err(e).with_context(|| format!("connecting to {}", path.display()));
            }
            Err(_) => {
                dog.check()?;
                std::thread::sleep(CONNECT_RETRY);
            }
        }
    }
}

/// Binds the row's socket, starts `n` peers of `role`, and accepts their connections; each
/// peer's first frame is a hello `H` from which `index` tells its slot.
fn accept_peers<H: bincode::Decode<()>>(
    spec: &RowSpec<'_>,
    role: PeerRole,
    index: impl Fn(&H) -> Option<usize>,
) -> Result<(Vec<UnixStream>, Peers)> {
    let path = spec.socket_path();
    let listener =
        UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
    listener
        .set_nonblocking(true)
        .context("making the listening socket non-blocking")?;
    let mut peers = Peers::default();
    for i in 0..spec.n_peers {
        peers.spawn(
            spec.peer_command()?,
            &spec.peer_args(role, Transport::UdsBincode, i),
            format!("{} {i} (uds-bincode)", role.label()),
        )?;
    }
    let deadline = Instant::now() + START_TIMEOUT;
    let mut slots: Vec<Option<UnixStream>> = (0..spec.n_peers).map(|_| None).collect();
    let mut accepted = 0;
    let mut body = Vec::new();
    while accepted < spec.n_peers {
        match listener.accept() {
            Ok((mut stream, _)) => {
                configure(&stream)?;
                let mut check = || -> Result<()> {
                    peers.check()?;
                    check_deadline(deadline, "waiting for the peers' hello")
                };
                if !read_frame(&mut stream, &mut body, &mut check)? {
                    bail!("a bench peer closed its socket before saying hello");
                }
                let hello: H = decode_body(&body)?;
                let slot = index(&hello)
                    .and_then(|i| slots.get_mut(i))
                    .filter(|s| s.is_none())
                    .context("a bench peer sent an unexpected hello")?;
                *slot = Some(stream);
                accepted += 1;
            }
            Err(e) if is_wait(e.kind()) => {
                peers.check()?;
                check_deadline(deadline, "waiting for the peers to connect")?;
                std::thread::sleep(CONNECT_RETRY);
            }
            Err(e) => return Err(e).context("accepting a bench peer"),
        }
    }
    // Everyone is connected; the socket file is no longer needed.
    let _ = std::fs::remove_file(&path);
    Ok((slots.into_iter().flatten().collect(), peers))
}

/// The server side of the tick round trip over Unix domain sockets.
pub struct TickServer {
    streams: Vec<UnixStream>,
    peers: Peers,
    wake: WakeMsg,
    frame: Vec<u8>,
    body: Vec<u8>,
    sink: u32,
}

impl TickServer {
    /// Starts `spec.n_peers` agents and waits until each has connected and said hello.
    pub fn start(spec: &RowSpec<'_>) -> Result<Self> {
        let (streams, peers) = accept_peers(spec, PeerRole::TickAgent, |h: &IntentMsg| {
            (IntentKind::from_u32(h.kind) == Some(IntentKind::Hello)).then_some(h.robot as usize)
        })?;
        Ok(Self {
            streams,
            peers,
            wake: WakeMsg::new(&wake_header(0, WakeKind::Step), wake_words()),
            frame: Vec::new(),
            body: Vec::new(),
            sink: 0,
        })
    }
}

impl Driver for TickServer {
    fn settle(&mut self) -> Result<()> {
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        self.wake.seq = seq;
        self.wake.tick = seq;
        stamp_wake_words(&mut self.wake.words, seq);
        let expected = checksum_words(&self.wake.words);
        let deadline = Instant::now() + ROUND_TIMEOUT;
        let peers = &mut self.peers;
        let mut check = || -> Result<()> {
            peers.check()?;
            check_deadline(deadline, "waiting for intents")
        };
        for stream in &mut self.streams {
            // One encode per agent, as a server whose wake-ups differ per robot would do.
            encode_frame(&self.wake, &mut self.frame)?;
            write_frame(stream, &self.frame, &mut check)?;
        }
        for (robot, stream) in self.streams.iter_mut().enumerate() {
            if !read_frame(stream, &mut self.body, &mut check)? {
                bail!("agent {robot} closed its socket");
            }
            let intent: IntentMsg = decode_body(&self.body)?;
            if intent.seq != seq || intent.words.first() != Some(&expected) {
                bail!("agent {robot} answered round {seq} with a wrong intent");
            }
            self.sink = self.sink.wrapping_add(checksum_words(&intent.words));
        }
        std::hint::black_box(self.sink);
        Ok(None)
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: self.frame.len(),
            reply: FRAME_PREFIX + self.body.len(),
        }
    }

    fn finish(self) -> Result<()> {
        let Self {
            streams, mut peers, ..
        } = self;
        // Closing the sockets is the stop message: the agents read end of stream and exit.
        drop(streams);
        peers.finish()
    }
}

/// The agent side of the tick round trip over Unix domain sockets.
pub fn tick_agent(args: &BenchPeerArgs) -> Result<()> {
    let mut dog = Watchdog::new(args.parent_pid);
    let mut stream = connect(&socket_path(&args.run_id, &args.group), &dog)?;
    let mut intent = IntentMsg::new(
        &intent_header(0, args.index, IntentKind::Hello),
        intent_words(args.index),
    );
    let mut frame = Vec::new();
    let mut body = Vec::new();
    encode_frame(&intent, &mut frame)?;
    write_frame(&mut stream, &frame, &mut || dog.check())?;
    intent.kind = IntentKind::Commit as u32;
    loop {
        if !read_frame(&mut stream, &mut body, &mut || dog.check())? {
            return Ok(());
        }
        dog.activity();
        let wake: WakeMsg = decode_body(&body)?;
        if WakeKind::from_u32(wake.kind) == Some(WakeKind::End) {
            return Ok(());
        }
        intent.seq = wake.seq;
        if let Some(first) = intent.words.first_mut() {
            *first = checksum_words(&wake.words);
        }
        encode_frame(&intent, &mut frame)?;
        write_frame(&mut stream, &frame, &mut || dog.check())?;
    }
}

/// The sender side of the peer map exchange over Unix domain sockets.
pub struct MapSender {
    stream: UnixStream,
    peers: Peers,
    msg: MapMsg,
    expected: u64,
    frame: Vec<u8>,
    body: Vec<u8>,
}

impl MapSender {
    /// Starts the receiver and waits until it has connected and said hello.
    pub fn start(spec: &RowSpec<'_>) -> Result<Self> {
        let (mut streams, peers) = accept_peers(spec, PeerRole::MapReceiver, |h: &AckMsg| {
            (h.iteration == HELLO_ITERATION).then_some(0)
        })?;
        let stream = streams.pop().context("the map receiver did not connect")?;
        let map = map_bytes(spec.bytes);
        let expected = checksum_bytes(&map);
        Ok(Self {
            stream,
            peers,
            msg: MapMsg::new(&peer_header(0, 0, map.len()), map),
            expected,
            frame: Vec::new(),
            body: Vec::new(),
        })
    }
}

impl Driver for MapSender {
    fn settle(&mut self) -> Result<()> {
        Ok(())
    }

    fn round(&mut self, seq: u64) -> Result<Option<u64>> {
        let deadline = Instant::now() + ROUND_TIMEOUT;
        let peers = &mut self.peers;
        let mut check = || -> Result<()> {
            peers.check()?;
            check_deadline(deadline, "waiting for the map acknowledgement")
        };
        self.msg.seq = clock_ns();
        self.msg.msg_seq = seq as u32;
        encode_frame(&self.msg, &mut self.frame)?;
        write_frame(&mut self.stream, &self.frame, &mut check)?;
        if !read_frame(&mut self.stream, &mut self.body, &mut check)? {
            bail!("the map receiver closed its socket");
        }
        let ack: AckMsg = decode_body(&self.body)?;
        if ack.iteration != u64::from(seq as u32) || ack.checksum != self.expected {
            bail!("the map receiver answered iteration {seq} with a wrong acknowledgement");
        }
        Ok(Some(ack.one_way_ns))
    }

    fn wire_bytes(&self) -> WireBytes {
        WireBytes {
            request: self.frame.len(),
            reply: FRAME_PREFIX + self.body.len(),
        }
    }

    fn finish(self) -> Result<()> {
        let Self {
            mut stream,
            mut peers,
            mut frame,
            ..
        } = self;
        encode_frame(&MapMsg::new(&stop_header(), Vec::new()), &mut frame)?;
        write_frame(&mut stream, &frame, &mut || peers.check())?;
        drop(stream);
        peers.finish()
    }
}

/// The receiver side of the peer map exchange over Unix domain sockets.
pub fn map_receiver(args: &BenchPeerArgs) -> Result<()> {
    let mut dog = Watchdog::new(args.parent_pid);
    let mut stream = connect(&socket_path(&args.run_id, &args.group), &dog)?;
    let mut frame = Vec::new();
    let mut body = Vec::new();
    let hello = AckMsg {
        iteration: HELLO_ITERATION,
        one_way_ns: 0,
        checksum: 0,
    };
    encode_frame(&hello, &mut frame)?;
    write_frame(&mut stream, &frame, &mut || dog.check())?;
    loop {
        if !read_frame(&mut stream, &mut body, &mut || dog.check())? {
            return Ok(());
        }
        dog.activity();
        // Decoding copies the map out of the frame into the receiver's own vector.
        let msg: MapMsg = decode_body(&body)?;
        if msg.kind == STOP_KIND {
            return Ok(());
        }
        let checksum = checksum_bytes(&msg.map);
        let ack = AckMsg {
            iteration: u64::from(msg.msg_seq),
            one_way_ns: clock_ns().saturating_sub(msg.seq),
            checksum,
        };
        encode_frame(&ack, &mut frame)?;
        write_frame(&mut stream, &frame, &mut || dog.check())?;
    }
}
