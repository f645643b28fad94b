//! The world server's side of a training run over Zenoh: the trainer's readiness in on
//! `train-ready`, episode summaries out on `to-trainer/summary`, and the files of the run
//! directory that a robot or the trainer joining from another host needs
//! ([`zlink::SERVED_FILES`]: the actor's network, the trainer's configuration, the plan).
//!
//! The trainer is watched as robots are: its liveliness token is the hint, its probe the
//! confirmation, so a trainer whose process or host went away ends the run with that
//! reason instead of leaving the server waiting for the next weights.

use crate::link::TrainServer;
use anyhow::{Result, bail};
use shared::msg::{EpisodeSummary, TrainReady, services};
use shared::wire;
use shared::zlink::{self, ZenohError, key};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

type Sub = Subscriber<FifoChannelHandler<Sample>>;

/// Longest single wait for the trainer's readiness (its liveliness is checked between).
const READY_POLL: Duration = Duration::from_millis(200);

/// The training ports of a run over Zenoh.
pub struct ZenohTrainServer {
    session: zenoh::Session,
    ready: Sub,
    trainer: Sub,
    summary: Publisher<'static>,
    _files: Vec<zenoh::query::Queryable<()>>,
    latest: Option<TrainReady>,
    /// The summary publisher reached the trainer once.
    reached: bool,
    frame: Vec<u8>,
    run_id: String,
}

impl ZenohTrainServer {
    /// Declares the training ports of run `run_id` in the server's `session`, serving
    /// `files` (a key of [`zlink::SERVED_FILES`] and its contents).
    pub fn create(
        session: &zenoh::Session,
        run_id: &str,
        files: Vec<(&'static str, Vec<u8>)>,
    ) -> Result<Self> {
        let ready = session
            .declare_subscriber(key(run_id, services::TRAIN_READY))
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(ZenohError::with("declaring the readiness subscriber"))?;
        let trainer = session
            .liveliness()
            .declare_subscriber(key(run_id, zlink::ALIVE_TRAINER))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(ZenohError::with(
                "declaring the trainer's liveliness subscriber",
            ))?;
        let summary = session
            .declare_publisher(key(
                run_id,
                &format!("{}/{}", zlink::TO_TRAINER, services::SUMMARY),
            ))
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(ZenohError::with("declaring the summary publisher"))?;
        let mut served = Vec::with_capacity(files.len());
        for (name, bytes) in files {
            let file_key = key(run_id, name);
            let reply_key = file_key.clone();
            served.push(
                session
                    .declare_queryable(&file_key)
                    .callback(move |q| {
                        let _ = q.reply(&reply_key, bytes.as_slice()).wait();
                    })
                    .wait()
                    .map_err(ZenohError::with("declaring a run file's queryable"))?,
            );
        }
        Ok(Self {
            session: session.clone(),
            ready,
            trainer,
            summary,
            _files: served,
            latest: None,
            reached: false,
            frame: Vec::new(),
            run_id: run_id.to_string(),
        })
    }

    /// Fails if the trainer's token was removed and its probe no longer answers.
    fn check_trainer(&self) -> Result<()> {
        let mut removed = false;
        while let Some(s) = self
            .trainer
            .try_recv()
            .map_err(|e| ZenohError::new("receiving the trainer's liveliness", e))?
        {
            removed = s.kind() == SampleKind::Delete;
        }
        if removed && !zlink::answers(&self.session, &zlink::probe_key(&self.run_id, "trainer")) {
            bail!("the trainer is gone (its process or its host went away)");
        }
        Ok(())
    }
}

impl TrainServer for ZenohTrainServer {
    fn wait_ready(&mut self, episode: u32) -> Result<u32> {
        let t0 = Instant::now();
        loop {
            if let Some(r) = self.latest
                && r.episode >= episode
            {
                return Ok(r.version);
            }
            if t0.elapsed() > crate::ipc::READY_TIMEOUT {
                bail!(
                    "the trainer did not get ready for episode {episode} within {:?}",
                    crate::ipc::READY_TIMEOUT
                );
            }
            let mut next = self
                .ready
                .recv_timeout(READY_POLL)
                .map_err(|e| ZenohError::new("waiting for the trainer", e))?;
            while let Some(s) = next {
                // A frame that does not decode is not the trainer's: dropped.
                if let Ok((r, rest)) = wire::decode::<TrainReady, u8>(&s.payload().to_bytes())
                    && rest.is_empty()
                {
                    if r.stopping != 0 {
                        bail!("the trainer stopped");
                    }
                    self.latest = Some(r);
                }
                next = self
                    .ready
                    .try_recv()
                    .map_err(|e| ZenohError::new("receiving the trainer's readiness", e))?;
            }
            self.check_trainer()?;
        }
    }

    fn send_summary(&mut self, summary: EpisodeSummary) -> Result<()> {
        if !self.reached {
            zlink::wait_matching(&self.summary, "the trainer", Instant::now())?;
            self.reached = true;
        }
        wire::encode_into::<EpisodeSummary, u8>(&summary, &[], &mut self.frame);
        self.summary
            .put(self.frame.as_slice())
            .wait()
            .map_err(|e| ZenohError::new("sending an episode summary", e))?;
        Ok(())
    }
}
