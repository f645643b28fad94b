//! The trainer: stores the robots' episodes in a replay buffer, trains the actor (shared
//! with `robot-agent`) and a centralized critic with MADDPG, checkpoints everything needed
//! to resume bit for bit, and measures its own update rate. The algorithm and its
//! hyperparameters are documented in `docs/maddpg.md`.

pub mod adam;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod critic;
pub mod ipc;
pub mod link;
pub mod maddpg;
pub mod process;
pub mod replay;
pub mod transports;
pub mod zlink;

#[cfg(test)]
mod testutil;

pub use process::{TRAIN_FILE, TrainerArgs, run};
