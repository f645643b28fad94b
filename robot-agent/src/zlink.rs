//! The robot process over Zenoh: the [`RobotLink`] of a robot that may run on another host
//! than the world server.
//!
//! The robot connects to the server's endpoint and listens on one of its own, so that
//! teammates, which learn its address by gossip, send peer messages to it directly. Before
//! it says hello it waits until the server and every teammate are reachable (each of its
//! publishers has a subscriber), since Zenoh keeps nothing for late subscribers. A wake-up
//! frame lists the peer messages the robot must hold before handling it; the robot waits
//! for them (up to a quarter of the run's agent timeout, so that a sender whose host went
//! away cannot make this robot late too; one still missing then is left to the agent's loss
//! count), which keeps a run over Zenoh identical to the same run over iceoryx2.

use crate::agent::{Commit, PeerMsg};
use crate::link::{LinkError, RobotLink};
use anyhow::Result;
use shared::msg::{IntentHeader, PeerHeader, RobotId, StartInfo, WakeHeader, WakeKind, services};
use shared::wire;
use shared::zlink::{self, ZenohError, key};
use std::cell::RefCell;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

/// Samples a subscriber's queue holds before Zenoh applies back-pressure.
const QUEUE: usize = 4096;

type Sub = Subscriber<FifoChannelHandler<Sample>>;

mod train;
pub use shared::zlink::Joined;
pub use train::ZenohTrainer;

/// What the robot has received but not yet handed on.
#[derive(Default)]
struct Held {
    /// Peer messages received and not yet drained.
    received: Vec<PeerMsg>,
    /// Every peer message received (sender, episode, sender's phase) that a later wake-up
    /// may still list; pruned after each wake-up.
    got: Vec<(RobotId, u32, u64)>,
    /// The episode of the last `Start` wake-up.
    episode: Option<u32>,
    expect: Vec<(RobotId, u64)>,
    words: Vec<u32>,
    frame: Vec<u8>,
    /// A removal of the server's token was announced and not yet checked.
    server_suspect: bool,
    server_gone: bool,
    /// When the last wake-up arrived.
    last_wake: Option<Instant>,
    /// When the server was last probed.
    last_probe: Option<Instant>,
}

/// The robot's ports over Zenoh.
pub struct ZenohAgent {
    session: zenoh::Session,
    wake: Sub,
    intent: Publisher<'static>,
    inbox: Sub,
    peers: Vec<Option<Publisher<'static>>>,
    server: Sub,
    _token: zenoh::liveliness::LivelinessToken,
    _probe: zenoh::query::Queryable<()>,
    held: RefCell<Held>,
    /// This robot.
    robot: RobotId,
    /// Longest wait for the peer messages a wake-up lists.
    barrier: Duration,
    /// How long the server must have been silent before a removal of its token is believed.
    silence: Duration,
    run_id: String,
}

impl ZenohAgent {
    /// Declares robot `robot`'s ports of an `n_robots` team in the joined session, and waits
    /// until the server and every teammate are reachable. With the run's agent timeout
    /// `agent_timeout`, a wake-up waits at most a quarter of it for the peer messages it
    /// lists, and the server counts as gone only after it has been silent for longer than
    /// it (plus two leases) and no longer answers its probe.
    pub fn open(
        joined: Joined,
        robot: RobotId,
        n_robots: usize,
        agent_timeout: Duration,
    ) -> Result<Self> {
        let Joined {
            session, run_id, ..
        } = joined;
        let publisher = |name: String| {
            session
                .declare_publisher(key(&run_id, &name))
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(ZenohError::with("declaring a publisher"))
        };
        let subscriber = |name: String| {
            session
                .declare_subscriber(key(&run_id, &name))
                .with(zenoh::handlers::FifoChannel::new(QUEUE))
                .wait()
                .map_err(ZenohError::with("declaring a subscriber"))
        };
        let wake = subscriber(format!("{}/{robot}", services::WAKE))?;
        let inbox = subscriber(format!("{}/{robot}", services::PEER))?;
        let intent = publisher(format!("{}/{robot}", services::INTENT))?;
        let mut peers = Vec::with_capacity(n_robots);
        for j in 0..n_robots {
            peers.push(if j == robot.index() {
                None
            } else {
                Some(
                    session
                        .declare_publisher(key(&run_id, &format!("{}/{j}", services::PEER)))
                        .congestion_control(CongestionControl::Drop)
                        .wait()
                        .map_err(ZenohError::with("declaring a peer publisher"))?,
                )
            });
        }
        let server = session
            .liveliness()
            .declare_subscriber(key(&run_id, zlink::ALIVE_SERVER))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(QUEUE))
            .wait()
            .map_err(ZenohError::with(
                "declaring the server's liveliness subscriber",
            ))?;
        let token = session
            .liveliness()
            .declare_token(key(&run_id, &format!("{}/{robot}", zlink::ALIVE_ROBOT)))
            .wait()
            .map_err(ZenohError::with("declaring the robot's liveliness token"))?;
        let probe = zlink::declare_probe(
            &session,
            &zlink::probe_key(&run_id, &format!("robot/{robot}")),
        )?;
        let t0 = Instant::now();
        zlink::wait_matching(&intent, "the world server", t0)?;
        for (j, p) in peers.iter().enumerate() {
            if let Some(p) = p {
                zlink::wait_matching(p, &format!("robot {j}"), t0)?;
            }
        }
        Ok(Self {
            session,
            wake,
            intent,
            inbox,
            peers,
            server,
            _token: token,
            _probe: probe,
            held: RefCell::new(Held::default()),
            robot,
            barrier: agent_timeout / 4,
            silence: agent_timeout + 2 * Duration::from_millis(zlink::LEASE_MS),
            run_id,
        })
    }

    /// The session, which the robot's [`ZenohTrainer`] shares in training runs.
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Moves the peer messages waiting in the subscriber into `held`, until `until` if it
    /// is given and `done` is not yet true.
    fn receive_peers(
        &self,
        held: &mut Held,
        until: Option<Instant>,
        done: impl Fn(&Held) -> bool,
    ) -> Result<(), LinkError> {
        loop {
            let s = match until {
                Some(t) if !done(held) => self.inbox.recv_deadline(t),
                _ => self.inbox.try_recv(),
            }
            .map_err(|e| LinkError::new("receiving a peer message", e))?;
            let Some(s) = s else { return Ok(()) };
            let bytes = s.payload().to_bytes();
            // A frame that does not decode is dropped; the agent counts the gap it leaves.
            if let Ok((header, payload)) = wire::decode::<PeerHeader, u8>(&bytes)
                && header.to == self.robot
                && matches!(self.peers.get(header.from.index()), Some(Some(_)))
            {
                held.got.push((header.from, header.episode, header.seq));
                held.received.push(PeerMsg { header, payload });
            }
        }
    }
}

/// True if every expected message of the current episode has been received: one of the
/// sender's, sent in that phase or later, since a sender's messages to one robot arrive in
/// the order they were sent.
fn has_expected(held: &Held) -> bool {
    held.expect.iter().all(|&(from, seq)| {
        held.got
            .iter()
            .any(|&(f, e, s)| f == from && Some(e) == held.episode && s >= seq)
    })
}

/// Forgets, once wake-up `h` is handled, the messages no later wake-up can list: those of
/// earlier phases or of another episode.
fn after_wake(held: &mut Held, h: &WakeHeader) {
    let episode = held.episode;
    // At a start, only the messages of its own phase can belong to the new episode: a
    // late message of the last one may carry the same episode number (evaluation batches
    // repeat them), but not that phase.
    let start = WakeKind::from_u32(h.kind) == Some(WakeKind::Start);
    held.got
        .retain(|&(_, e, s)| Some(e) == episode && (s == h.seq || (!start && s > h.seq)));
}

impl RobotLink for ZenohAgent {
    fn wait_wake<E: From<LinkError>>(
        &self,
        timeout: Duration,
        mut f: impl FnMut(&WakeHeader, &[u32]) -> Result<(), E>,
    ) -> Result<usize, E> {
        let mut n = 0;
        let mut next = self
            .wake
            .recv_timeout(timeout)
            .map_err(|e| LinkError::new("waiting for a wake-up", e))?;
        while let Some(s) = next {
            let bytes = s.payload().to_bytes();
            let (header, words) = {
                let mut held = self.held.borrow_mut();
                let held = &mut *held;
                held.last_wake = Some(Instant::now());
                let h = zlink::decode_wake(&bytes, &mut held.expect, &mut held.words)
                    .map_err(|e| LinkError::new("decoding a wake-up frame", e))?;
                if WakeKind::from_u32(h.kind) == Some(WakeKind::Start) {
                    held.episode = StartInfo::read(&held.words).ok().map(|s| s.episode);
                }
                // Only teammates send to this robot: an expectation naming anyone else
                // (itself, a robot outside the team) cannot be met.
                held.expect
                    .retain(|(from, _)| matches!(self.peers.get(from.index()), Some(Some(_))));
                let until = Instant::now() + self.barrier;
                self.receive_peers(held, Some(until), has_expected)?;
                if !has_expected(held) {
                    eprintln!(
                        "robot {}: wake-up {}: a listed peer message did not arrive within {:?} (listed: {:?}); this run may differ from the same run over iceoryx2",
                        self.robot, h.seq, self.barrier, held.expect
                    );
                }
                (h, std::mem::take(&mut held.words))
            };
            f(&header, &words)?;
            let mut held = self.held.borrow_mut();
            after_wake(&mut held, &header);
            held.words = words;
            drop(held);
            n += 1;
            next = self
                .wake
                .try_recv()
                .map_err(|e| LinkError::new("receiving a wake-up", e))?;
        }
        Ok(n)
    }

    fn send_commit(&self, c: &Commit) -> Result<(), LinkError> {
        let mut held = self.held.borrow_mut();
        wire::encode_into::<IntentHeader, u32>(&c.header, &c.words, &mut held.frame);
        self.intent
            .put(held.frame.as_slice())
            .wait()
            .map_err(|e| LinkError::new("sending an intent", e))
    }

    fn drain_inbox(&self, inbox: &mut Vec<PeerMsg>) -> Result<(), LinkError> {
        let mut held = self.held.borrow_mut();
        self.receive_peers(&mut held, None, |_| true)?;
        inbox.append(&mut held.received);
        Ok(())
    }

    fn send_peers(&self, out: &[PeerMsg]) -> Result<(), LinkError> {
        let mut held = self.held.borrow_mut();
        for m in out {
            let Some(Some(p)) = self.peers.get(m.header.to.index()) else {
                continue;
            };
            wire::encode_into::<PeerHeader, u8>(&m.header, &m.payload, &mut held.frame);
            p.put(held.frame.as_slice()).wait().map_err(|e| LinkError {
                what: "sending a peer message",
                reason: format!("to robot {}: {e}", m.header.to),
            })?;
        }
        Ok(())
    }

    /// A removal of the server's token counts once no wake-up came for the silence bound
    /// and the server's probe does not answer (a removal is also announced when only a
    /// route through a teammate whose host went away closed, and the server may be busy
    /// waiting out that teammate's timeout).
    fn server_gone(&self) -> bool {
        let mut held = self.held.borrow_mut();
        while let Ok(Some(s)) = self.server.try_recv() {
            held.server_suspect = s.kind() == SampleKind::Delete;
        }
        let quiet = held.last_wake.is_none_or(|t| t.elapsed() > self.silence);
        // Silent past the bound, the server is also probed now and then without a notice
        // (a removal believed false once is not announced again).
        let due = held
            .last_probe
            .is_none_or(|t| t.elapsed() > Duration::from_millis(zlink::LEASE_MS));
        if quiet && (held.server_suspect || due) {
            held.server_suspect = false;
            held.last_probe = Some(Instant::now());
            held.server_gone =
                !zlink::answers(&self.session, &zlink::probe_key(&self.run_id, "server"));
        }
        held.server_gone
    }
}
