//! The world server over Zenoh: the [`ServerLink`] of a run whose robots may live on other
//! hosts.
//!
//! The server listens on the configured endpoint, serves the run's configuration to robots
//! that join (a queryable at `dme/<run>/config`), and holds a liveliness token so robots
//! notice when it goes away. Wake-ups go to `wake/<i>` as [`shared::zlink::encode_wake`]
//! frames that list the peer messages robot `i` must have before it handles them (learnt
//! from the `sent_mask` of every commitment); commitments arrive on `intent/*`. A robot is
//! failed when its answer is late, or when its liveliness token disappears (its process or
//! its host went away), which needs no pid of this host.

use crate::link::ServerLink;
use crate::world::{Answer, Reply, Transport, TransportError, Wake};
use anyhow::{Context, Result, bail};
use shared::config::RunConfig;
use shared::msg::{IntentHeader, IntentKind, RobotId, WakeKind, services};
use shared::wire;
use shared::zlink::{self, ZenohError, key};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

/// How long the server waits for every robot's hello.
const HELLO_TIMEOUT: Duration = crate::ipc::HELLO_TIMEOUT;
/// Longest single wait for an answer (liveliness is checked between waits).
const REPLY_POLL: Duration = Duration::from_millis(20);
/// Samples a subscriber's queue holds before Zenoh applies back-pressure.
const QUEUE: usize = 4096;

type Sub = Subscriber<FifoChannelHandler<Sample>>;

pub mod train;

/// The server's Zenoh session and ports for one run.
pub struct ZenohServer {
    session: zenoh::Session,
    wake: Vec<Publisher<'static>>,
    intent: Sub,
    alive: Sub,
    _config: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
    _probe: zenoh::query::Queryable<()>,
    /// Per robot: the peer messages (sender, sender's phase) sent to it since its last
    /// wake-up, which its next wake-up lists.
    expect: Vec<Vec<(RobotId, u64)>>,
    /// Per robot: a removal of its token was announced and not yet checked.
    suspect: Vec<bool>,
    /// Per robot: when its last answer arrived.
    heard: Vec<Option<Instant>>,
    /// Per robot: declared gone (reported once by [`Transport::failed`]).
    gone: Vec<bool>,
    reported: Vec<bool>,
    pids: Vec<u32>,
    timeout: Duration,
    frame: Vec<u8>,
    run_id: String,
}

/// The robot a key `.../<name>/<i>` names, if it is one of `n`.
fn robot_of(sample: &Sample, n: usize) -> Option<usize> {
    let k = sample.key_expr().as_str();
    let i: usize = k.rsplit('/').next()?.parse().ok()?;
    (i < n).then_some(i)
}

impl ZenohServer {
    /// Listens on `cfg.listen` and declares every port of run `run_id`.
    pub fn create(run_id: &str, cfg: &RunConfig, timeout: Duration) -> Result<Self> {
        let n = cfg.robots as usize;
        let listen = cfg
            .listen
            .clone()
            .context("a run over zenoh needs the endpoint the server listens on")?;
        let secret = zlink::Secret::of_run(run_id)?;
        let session = zlink::open(std::slice::from_ref(&listen), &[], &secret)?;
        let mut wake = Vec::with_capacity(n);
        for i in 0..n {
            wake.push(
                session
                    .declare_publisher(key(run_id, &format!("{}/{i}", services::WAKE)))
                    // A wake-up that finds the queue stalled (the robot's host went away)
                    // is dropped rather than stall the world; the robot then times out.
                    .congestion_control(CongestionControl::Drop)
                    .wait()
                    .map_err(ZenohError::with("declaring a wake-up publisher"))?,
            );
        }
        let intent = session
            .declare_subscriber(key(run_id, &format!("{}/*", services::INTENT)))
            .with(zenoh::handlers::FifoChannel::new(QUEUE))
            .wait()
            .map_err(ZenohError::with("declaring the intent subscriber"))?;
        let alive = session
            .liveliness()
            .declare_subscriber(key(run_id, &format!("{}/*", zlink::ALIVE_ROBOT)))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(QUEUE))
            .wait()
            .map_err(ZenohError::with("declaring the liveliness subscriber"))?;
        let json = serde_json::to_string(cfg).context("writing the configuration")?;
        let config_key = key(run_id, zlink::CONFIG);
        let reply_key = config_key.clone();
        let config = session
            .declare_queryable(&config_key)
            .callback(move |q| {
                let _ = q.reply(&reply_key, json.as_bytes()).wait();
            })
            .wait()
            .map_err(ZenohError::with("declaring the configuration queryable"))?;
        let probe = zlink::declare_probe(&session, &zlink::probe_key(run_id, "server"))?;
        let token = session
            .liveliness()
            .declare_token(key(run_id, zlink::ALIVE_SERVER))
            .wait()
            .map_err(ZenohError::with("declaring the server's liveliness token"))?;
        Ok(Self {
            session,
            wake,
            intent,
            alive,
            _config: config,
            _token: token,
            _probe: probe,
            expect: vec![Vec::new(); n],
            suspect: vec![false; n],
            heard: vec![None; n],
            gone: vec![false; n],
            reported: vec![false; n],
            pids: vec![0; n],
            timeout,
            frame: Vec::new(),
            run_id: run_id.to_string(),
        })
    }

    /// The session, which the training ports share ([`train::ZenohTrainServer`]).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Reads the liveliness changes received so far.
    fn poll_alive(&mut self) -> Result<(), TransportError> {
        let n = self.wake.len();
        while let Some(s) = self.alive.try_recv().map_err(|e| TransportError::Receive {
            step: "receiving liveliness",
            reason: e.to_string(),
        })? {
            let Some(i) = robot_of(&s, n) else { continue };
            self.suspect[i] = s.kind() == SampleKind::Delete;
        }
        // A removal is also announced when only a route through another robot's host
        // closed: it counts when the token cannot be found.
        // A robot heard from within a lease is not gone.
        let lease = Duration::from_millis(zlink::LEASE_MS);
        for i in 0..n {
            if self.suspect[i] && self.heard[i].is_none_or(|t| t.elapsed() > lease) {
                self.suspect[i] = false;
                let k = zlink::probe_key(&self.run_id, &format!("robot/{i}"));
                if !zlink::answers(&self.session, &k) {
                    self.gone[i] = true;
                }
            }
        }
        Ok(())
    }

    /// The intent of a sample, or `None` for bytes that do not decode (counted as not
    /// having answered: a robot that sends garbage times out).
    fn decode(sample: &Sample, words: &mut Vec<u32>) -> Option<IntentHeader> {
        words.clear();
        let bytes = sample.payload().to_bytes();
        wire::decode_into::<IntentHeader, u32>(&bytes, words).ok()
    }
}

impl ServerLink for ZenohServer {
    fn wait_hello(&mut self) -> Result<Vec<u32>> {
        let n = self.wake.len();
        let mut seen = vec![false; n];
        let t0 = Instant::now();
        let mut words = Vec::new();
        while seen.iter().any(|s| !s) {
            if let Some(s) = self
                .intent
                .recv_timeout(REPLY_POLL)
                .map_err(|e| ZenohError::new("waiting for hellos", e))?
                && let Some(h) = Self::decode(&s, &mut words)
                && IntentKind::from_u32(h.kind) == Some(IntentKind::Hello)
                && robot_of(&s, n) == Some(h.robot.index())
            {
                seen[h.robot.index()] = true;
                self.pids[h.robot.index()] = h.pid;
            }
            if t0.elapsed() > HELLO_TIMEOUT {
                let missing: Vec<usize> = (0..n).filter(|&i| !seen[i]).collect();
                bail!("robots {missing:?} did not join within {HELLO_TIMEOUT:?}");
            }
        }
        Ok(self.pids.clone())
    }

    fn set_timeout(&mut self, timeout: Duration) -> Duration {
        std::mem::replace(&mut self.timeout, timeout)
    }
}

impl Transport for ZenohServer {
    fn failed(&mut self) -> Vec<usize> {
        if self.poll_alive().is_err() {
            return Vec::new();
        }
        let out: Vec<usize> = (0..self.gone.len())
            .filter(|&i| self.gone[i] && !self.reported[i])
            .collect();
        for &i in &out {
            self.reported[i] = true;
        }
        out
    }

    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError> {
        let n = self.wake.len();
        let mut expected: Vec<Option<u64>> = vec![None; n];
        for w in wakes {
            let kind = WakeKind::from_u32(w.header.kind);
            // A new episode drops every message of the last one; an episode's end and a
            // goodbye need none.
            let expect = if matches!(
                kind,
                Some(WakeKind::Start | WakeKind::End | WakeKind::Shutdown)
            ) {
                self.expect[w.robot].clear();
                &[][..]
            } else {
                &self.expect[w.robot][..]
            };
            zlink::encode_wake(&w.header, expect, w.words, &mut self.frame);
            self.expect[w.robot].clear();
            self.wake[w.robot]
                .put(self.frame.as_slice())
                .wait()
                .map_err(|e| TransportError::Deliver {
                    step: "sending a wake-up to",
                    robot: w.robot,
                    reason: e.to_string(),
                })?;
            expected[w.robot] = Some(w.header.seq);
        }
        let mut pending = wakes.len();
        let t0 = Instant::now();
        let mut words = Vec::new();
        while pending > 0 {
            let got =
                self.intent
                    .recv_timeout(REPLY_POLL)
                    .map_err(|e| TransportError::Receive {
                        step: "waiting for intents",
                        reason: e.to_string(),
                    })?;
            if let Some(s) = got
                && let Some(h) = Self::decode(&s, &mut words)
                && let i = h.robot.index()
                && robot_of(&s, n) == Some(i)
                && expected[i] == Some(h.seq)
                && IntentKind::from_u32(h.kind) != Some(IntentKind::Hello)
            {
                let mut mask = h.sent_mask;
                while mask != 0 {
                    let j = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    if let Some(e) = self.expect.get_mut(j)
                        && e.len() < zlink::MAX_EXPECT
                    {
                        e.push((h.robot, h.seq));
                    }
                }
                answers.push((
                    i,
                    Answer::Reply(Reply {
                        header: h,
                        words: std::mem::take(&mut words),
                    }),
                ));
                expected[i] = None;
                self.heard[i] = Some(Instant::now());
                pending -= 1;
                continue;
            }
            self.poll_alive()?;
            let timed_out = t0.elapsed() > self.timeout;
            for (i, slot) in expected.iter_mut().enumerate() {
                if slot.is_some() && (timed_out || self.gone[i]) {
                    answers.push((i, Answer::Failed));
                    *slot = None;
                    pending -= 1;
                }
            }
        }
        Ok(())
    }
}
