//! The trainer over Zenoh: the [`TeamLink`] of a training run whose robots may live on
//! other hosts.
//!
//! Trajectory segments (`to-trainer/traj/<i>`) and the server's episode summaries
//! (`to-trainer/summary`) arrive in one queue (first come, first filed: they travel
//! different links, so an episode's summary may come before its last segments, which
//! the trainer's loop waits for). Weights are not pushed: the trainer keeps
//! the newest frame, and robots ask its queryable `weights` for anything newer than what
//! they hold (see `robot_agent::zlink::ZenohTrainer`). Readiness goes to the server on
//! `train-ready`. A liveliness token and a probe let the server notice a trainer whose
//! process or host went away.
//!
//! Nothing that arrives is trusted: a frame that does not decode, a segment whose header
//! names another robot than its key, or one of a robot outside the team is dropped and
//! counted on stderr, and the trainer's loop checks what is left as it does on one host.

use crate::link::{LinkError, Segment, TeamLink};
use shared::msg::{EpisodeSummary, TrainReady, TrajHeader, WeightsHeader, services};
use shared::wire;
use shared::zlink::{self, Joined, ZenohError, key};
use std::cell::{Cell, RefCell};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// Frames dropped before the trainer stops naming each one on stderr.
const REPORTED_DROPS: u32 = 10;
/// After this long without a frame the server is probed even without a removal notice (a
/// removal believed false once is not announced again).
const QUIET: Duration = Duration::from_secs(30);

/// The newest weights frame and its version.
type Latest = Arc<Mutex<Option<(u32, ZBytes)>>>;

/// The trainer's session and ports for one run.
pub struct ZenohTeam {
    inbox: Subscriber<FifoChannelHandler<Sample>>,
    ready: Publisher<'static>,
    latest: Latest,
    _weights: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
    _probe: zenoh::query::Queryable<()>,
    /// Key prefix of the inbox, `dme/<run>/to-trainer/`.
    prefix: String,
    n: usize,
    /// The world server's liveliness (a trainer on another host has no parent to stop it).
    server: Subscriber<FifoChannelHandler<Sample>>,
    /// A removal of the server's token was announced and not yet checked.
    server_suspect: Cell<bool>,
    /// When something last arrived, or the server last answered a probe.
    heard: Cell<Instant>,
    run_id: String,
    dropped: Cell<u32>,
    frame: RefCell<Vec<u8>>,
    session: zenoh::Session,
}

/// Samples the inbox holds: every segment of an episode of `max_rounds` rounds of `n`
/// robots, with room to spare (the trainer reads it only between its updates, while the
/// server waits for it).
fn inbox_len(n: usize, max_rounds: u32) -> usize {
    ((max_rounds as usize + 2) * n * 4).max(4096)
}

impl ZenohTeam {
    /// Declares the trainer's ports of a team of `n` robots (episodes of at most
    /// `max_rounds` rounds) in the joined session, and waits until the server hears its
    /// readiness.
    pub fn open(joined: Joined, n: usize, max_rounds: u32) -> Result<Self, ZenohError> {
        let Joined {
            session, run_id, ..
        } = joined;
        let prefix = key(&run_id, &format!("{}/", zlink::TO_TRAINER));
        let inbox = session
            .declare_subscriber(format!("{prefix}**"))
            .with(zenoh::handlers::FifoChannel::new(inbox_len(n, max_rounds)))
            .wait()
            .map_err(ZenohError::with("declaring the trainer's inbox"))?;
        let latest: Latest = Arc::new(Mutex::new(None));
        let held = latest.clone();
        let weights_key = key(&run_id, services::WEIGHTS);
        let reply_key = weights_key.clone();
        let weights = session
            .declare_queryable(&weights_key)
            .callback(move |q| {
                let have: u32 = q
                    .parameters()
                    .get(zlink::HAVE)
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(0);
                let newer = held.lock().ok().and_then(|l| {
                    l.as_ref()
                        .filter(|(v, _)| *v > have)
                        .map(|(_, b)| b.clone())
                });
                let _ = q.reply(&reply_key, newer.unwrap_or_default()).wait();
            })
            .wait()
            .map_err(ZenohError::with("declaring the weights queryable"))?;
        let ready = session
            .declare_publisher(key(&run_id, services::TRAIN_READY))
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(ZenohError::with("declaring the readiness publisher"))?;
        // One trainer per run: a second one would answer the robots' weights queries too.
        let others = session
            .liveliness()
            .get(key(&run_id, zlink::ALIVE_TRAINER))
            .timeout(zlink::PROBE_TIMEOUT)
            .wait()
            .map_err(ZenohError::with("looking for another trainer"))?;
        while let Ok(reply) = others.recv() {
            if reply.result().is_ok() {
                return Err(ZenohError::new(
                    "joining the run",
                    format!("run {run_id} has a trainer already"),
                ));
            }
        }
        let server = session
            .liveliness()
            .declare_subscriber(key(&run_id, zlink::ALIVE_SERVER))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(ZenohError::with(
                "declaring the server's liveliness subscriber",
            ))?;
        let probe = zlink::declare_probe(&session, &zlink::probe_key(&run_id, "trainer"))?;
        let token = session
            .liveliness()
            .declare_token(key(&run_id, zlink::ALIVE_TRAINER))
            .wait()
            .map_err(ZenohError::with("declaring the trainer's liveliness token"))?;
        zlink::wait_matching(&ready, "the world server", Instant::now())?;
        Ok(Self {
            inbox,
            ready,
            latest,
            _weights: weights,
            _token: token,
            _probe: probe,
            prefix,
            n,
            server,
            server_suspect: Cell::new(false),
            heard: Cell::new(Instant::now()),
            run_id,
            dropped: Cell::new(0),
            frame: RefCell::new(Vec::new()),
            session,
        })
    }

    fn drop_frame(&self, name: &str, why: impl std::fmt::Display) {
        let k = self.dropped.get() + 1;
        self.dropped.set(k);
        if k <= REPORTED_DROPS {
            eprintln!("trainer: dropped a frame on {name}: {why}");
        }
    }

    /// Files one received sample.
    fn file(&self, s: &Sample, segments: &mut Vec<Segment>, summaries: &mut Vec<EpisodeSummary>) {
        let name = s
            .key_expr()
            .as_str()
            .strip_prefix(&self.prefix)
            .unwrap_or_default();
        let bytes = s.payload().to_bytes();
        if name == services::SUMMARY {
            match wire::decode::<EpisodeSummary, u8>(&bytes) {
                Ok((h, rest)) if rest.is_empty() => summaries.push(h),
                Ok(_) => self.drop_frame(name, "a summary carries no slice"),
                Err(e) => self.drop_frame(name, e),
            }
            return;
        }
        let robot = name
            .strip_prefix(services::TRAJ)
            .and_then(|r| r.strip_prefix('/'))
            .and_then(|r| r.parse::<usize>().ok())
            .filter(|&i| i < self.n);
        let Some(robot) = robot else {
            self.drop_frame(name, "not a key of the team's segments or the summaries");
            return;
        };
        match wire::decode::<TrajHeader, f32>(&bytes) {
            Ok((header, data)) if header.robot.index() == robot => {
                segments.push(Segment { header, data });
            }
            Ok((h, _)) => self.drop_frame(name, format!("the header names robot {}", h.robot)),
            Err(e) => self.drop_frame(name, e),
        }
    }
}

impl TeamLink for ZenohTeam {
    /// Kept as the frame the weights queryable answers with.
    fn publish_weights(&self, header: WeightsHeader, flat: &[f32]) -> Result<(), LinkError> {
        let frame = ZBytes::from(wire::encode(&header, flat));
        let mut latest = self
            .latest
            .lock()
            .map_err(|e| LinkError::new("keeping the weights", e.to_string()))?;
        *latest = Some((header.version, frame));
        Ok(())
    }

    fn announce_ready(&self, version: u32, episode: u32, stopping: bool) -> Result<(), LinkError> {
        let mut frame = self.frame.borrow_mut();
        let ready = TrainReady {
            version,
            episode,
            stopping: u32::from(stopping),
            pid: std::process::id(),
        };
        wire::encode_into::<TrainReady, u8>(&ready, &[], &mut frame);
        self.ready
            .put(frame.as_slice())
            .wait()
            .map_err(|e| LinkError::new("sending readiness", e))
    }

    fn poll(
        &self,
        timeout: Duration,
        segments: &mut Vec<Segment>,
        summaries: &mut Vec<EpisodeSummary>,
    ) -> Result<(), LinkError> {
        let mut next = self
            .inbox
            .recv_timeout(timeout)
            .map_err(|e| LinkError::new("waiting for trajectory segments", e))?;
        let got = next.is_some();
        while let Some(s) = next {
            self.file(&s, segments, summaries);
            next = self
                .inbox
                .try_recv()
                .map_err(|e| LinkError::new("receiving a segment", e))?;
        }
        // A removal of the server's token counts once its probe does not answer either
        // (a removal is also announced when only a route through another host closed).
        while let Ok(Some(s)) = self.server.try_recv() {
            self.server_suspect
                .set(s.kind() == zenoh::sample::SampleKind::Delete);
        }
        if got {
            self.heard.set(Instant::now());
        } else if self.server_suspect.get() || self.heard.get().elapsed() > QUIET {
            self.server_suspect.set(false);
            if zlink::answers(&self.session, &zlink::probe_key(&self.run_id, "server")) {
                self.heard.set(Instant::now());
                return Ok(());
            }
            return Err(LinkError::new(
                "waiting for trajectory segments",
                "the world server is gone",
            ));
        }
        Ok(())
    }
}
