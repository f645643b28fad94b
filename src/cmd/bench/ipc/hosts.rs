//! The rows across hosts: Zenoh between network namespaces. The peers of a `zenoh-netns`
//! row run on a host of their own (a network namespace), joined by a bridge to this
//! process's namespace; the bridge's counters give the bytes that really crossed the link
//! per round trip (Ethernet, IP, TCP and Zenoh headers and acknowledgements included),
//! next to the frames' own bytes. Needs root and `ip netns`; elsewhere the rows are skipped
//! with the reason.

use crate::netns::Hosts;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;
use std::process::Command;

/// The subnet of the benchmark's hosts (unlike the tests', this one is routed in the
/// benchmark's own namespace while it runs).
const SUBNET: &str = "10.213.77";
/// The peers' host.
const PEER: &str = "peer";

/// The peers' host and this process's address on the bridge; removed on drop.
pub struct BenchHosts {
    hosts: Hosts,
    here: String,
}

/// Bytes that crossed the link per round trip, measured on the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkBytes {
    /// From this process to the peers.
    pub out_per_round: f64,
    /// From the peers to this process.
    pub in_per_round: f64,
}

/// The bridge's counters at one moment: (sent to the peers, received from them).
#[derive(Debug, Clone, Copy)]
pub struct Counters(u64, u64);

impl BenchHosts {
    /// The peers' host, or why it cannot be made here.
    pub fn create() -> Result<Self> {
        let mut hosts = Hosts::on(SUBNET, &[PEER])?;
        let here = hosts.attach_here()?;
        Ok(Self { hosts, here })
    }

    /// This process's address, which the peers connect to.
    pub fn here(&self) -> &str {
        &self.here
    }

    /// The command that runs `exe` on the peers' host.
    pub fn command(&self, exe: &Path) -> Result<Command> {
        // `ip netns exec` runs the program by path: `/proc/self/exe` would name `ip`.
        let exe =
            std::fs::canonicalize(exe).with_context(|| format!("resolving {}", exe.display()))?;
        Ok(self.hosts.command(PEER, &exe))
    }

    /// The bridge's counters now.
    pub fn counters(&self) -> Result<Counters> {
        Ok(Counters(
            self.hosts.received_bytes(PEER)?,
            self.hosts.sent_bytes(PEER)?,
        ))
    }

    /// The bytes per round trip between two readings `a` and `b` over `rounds` rounds.
    pub fn per_round(a: Counters, b: Counters, rounds: u64) -> LinkBytes {
        let r = rounds.max(1) as f64;
        LinkBytes {
            out_per_round: b.0.saturating_sub(a.0) as f64 / r,
            in_per_round: b.1.saturating_sub(a.1) as f64 / r,
        }
    }
}
