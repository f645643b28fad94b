//! What a robot's loop needs from the transport that carries its messages: wake-ups in and
//! commitments out (the world server), peer messages both ways (teammates), and, in
//! training, trajectory segments out and actor weights in (the trainer).
//!
//! `ipc` implements these traits over iceoryx2 shared memory; another transport
//! (Zenoh, for robots on other hosts) implements the same two traits and `serve`
//! runs unchanged. They mirror the world server's `Transport` on the other side.

use crate::agent::{Commit, PeerMsg};
use shared::msg::{TrajHeader, WakeHeader, WeightsHeader};
use std::time::Duration;

/// A transport operation that failed; the robot cannot go on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {reason}")]
pub struct LinkError {
    /// What the robot was doing: "receiving a wake-up", "sending an intent", ...
    pub what: &'static str,
    /// The transport's own error, as text.
    pub reason: String,
}

impl LinkError {
    /// A failure of `what` for the transport's reason `why`.
    pub fn new(what: &'static str, why: impl std::fmt::Debug) -> Self {
        Self {
            what,
            reason: format!("{why:?}"),
        }
    }
}

/// The robot's side of the world and of its teammates.
pub trait RobotLink {
    /// Waits up to `timeout` for wake-ups and calls `f` on each one received, in order;
    /// returns how many there were (0 after a timeout). An error of `f` ends the wait.
    fn wait_wake<E: From<LinkError>>(
        &self,
        timeout: Duration,
        f: impl FnMut(&WakeHeader, &[u32]) -> Result<(), E>,
    ) -> Result<usize, E>;

    /// Sends a commitment (or the first hello) to the world server.
    fn send_commit(&self, c: &Commit) -> Result<(), LinkError>;

    /// Moves every peer message waiting for this robot into `inbox`.
    fn drain_inbox(&self, inbox: &mut Vec<PeerMsg>) -> Result<(), LinkError>;

    /// Sends each message to the teammate its header names (messages to itself or to a
    /// robot outside the team are dropped).
    fn send_peers(&self, out: &[PeerMsg]) -> Result<(), LinkError>;

    /// True once the transport knows that the world server went away (transports that
    /// cannot watch the server's process id, such as robots on another host).
    fn server_gone(&self) -> bool {
        false
    }
}

/// The robot's side of the trainer (training runs only).
pub trait TrainerLink {
    /// Sends one trajectory segment (frame then vector) and wakes the trainer.
    fn send_traj(&self, header: &TrajHeader, data: &[f32]) -> Result<(), LinkError>;

    /// The newest weights received since the last call, if any.
    fn receive_weights(&self) -> Result<Option<(WeightsHeader, Vec<f32>)>, LinkError>;
}
