//! The robot's side of the trainer over Zenoh (training runs): trajectory segments out to
//! `to-trainer/traj/<i>`, and actor weights asked of the trainer's queryable.
//!
//! Weights are asked for rather than pushed: a robot needs them only at the start of an
//! episode, the server starts an episode only after the trainer announced that its weights
//! are ready, and Zenoh keeps nothing for a subscriber that comes late, so a query is the
//! one way a robot is sure to get the version it waits for, whenever it joined.

use crate::link::{LinkError, TrainerLink};
use shared::msg::{RobotId, TrajHeader, WeightsHeader, services};
use shared::wire;
use shared::zlink::{self, ZenohError, key};
use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

/// Longest wait for the trainer's answer to one weights query: long enough for megabytes
/// of weights to cross a slow link (a query that times out is asked again, from scratch).
const QUERY_TIMEOUT: Duration = Duration::from_secs(120);

/// A robot's link to the trainer over Zenoh.
pub struct ZenohTrainer {
    session: zenoh::Session,
    traj: Publisher<'static>,
    weights_key: String,
    /// The version of the newest weights handed out.
    have: Cell<u32>,
    frame: RefCell<Vec<u8>>,
}

impl ZenohTrainer {
    /// Declares robot `robot`'s trajectory publisher in `session` (the robot's, from
    /// [`super::ZenohAgent::session`]) and waits until the trainer subscribes to it.
    pub fn open(
        session: &zenoh::Session,
        run_id: &str,
        robot: RobotId,
    ) -> Result<Self, ZenohError> {
        let traj = session
            .declare_publisher(key(
                run_id,
                &format!("{}/{}/{robot}", zlink::TO_TRAINER, services::TRAJ),
            ))
            // Segments are not dropped: a missing one costs the trainer its episode.
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(ZenohError::with("declaring the trajectory publisher"))?;
        zlink::wait_matching(&traj, "the trainer", Instant::now())?;
        Ok(Self {
            session: session.clone(),
            traj,
            weights_key: key(run_id, services::WEIGHTS),
            have: Cell::new(0),
            frame: RefCell::new(Vec::new()),
        })
    }
}

impl TrainerLink for ZenohTrainer {
    fn send_traj(&self, header: &TrajHeader, data: &[f32]) -> Result<(), LinkError> {
        let mut frame = self.frame.borrow_mut();
        wire::encode_into::<TrajHeader, f32>(header, data, &mut frame);
        self.traj
            .put(frame.as_slice())
            .wait()
            .map_err(|e| LinkError::new("sending a trajectory segment", e))
    }

    /// Asks the trainer for weights newer than those handed out last (none yet: any).
    fn receive_weights(&self) -> Result<Option<(WeightsHeader, Vec<f32>)>, LinkError> {
        let replies = self
            .session
            .get(format!(
                "{}?{}={}",
                self.weights_key,
                zlink::HAVE,
                self.have.get()
            ))
            .timeout(QUERY_TIMEOUT)
            .wait()
            .map_err(|e| LinkError::new("asking the trainer for weights", e))?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else { continue };
            let bytes = sample.payload().to_bytes();
            if bytes.is_empty() {
                continue;
            }
            let (header, flat) = wire::decode::<WeightsHeader, f32>(&bytes)
                .map_err(|e| LinkError::new("decoding the trainer's weights", e))?;
            if header.version > self.have.get() {
                self.have.set(header.version);
                return Ok(Some((header, flat)));
            }
        }
        Ok(None)
    }
}
