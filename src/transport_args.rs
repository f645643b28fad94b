//! The command-line options that choose a run's transport, shared by `dme explore` and
//! `dme train`: iceoryx2 on one host, or Zenoh with a listening endpoint and robots that
//! join by hand from other hosts.

use shared::config::{RunConfig, TransportKind};

/// Transport options of a run.
#[derive(Debug, Clone, clap::Args)]
pub struct TransportArgs {
    /// What carries the run's messages: iceoryx2 (shared memory on this host) or zenoh
    /// (TCP; robots may join from other hosts, see --remote-robots). Same results.
    #[arg(long, value_parser = crate::choice_arg::choice::<TransportKind>(), default_value_t = TransportKind::Iceoryx2)]
    pub transport: TransportKind,
    /// Zenoh: the endpoint the world server listens on, `tcp/ADDR:PORT` (default: a free
    /// port on 127.0.0.1, which only this host can reach; `tcp/0.0.0.0:7447` accepts robots
    /// from other hosts).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    /// Zenoh: robots (comma-separated indices) that this command does not start; each joins
    /// from its host with `dme agent --connect ENDPOINT --run-id ID --robot I` (the
    /// command prints them, with the run id) and the episode starts when all have joined.
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub remote_robots: Vec<u32>,
}

impl TransportArgs {
    /// Writes the options into `cfg` (checked by `RunConfig::validate`).
    pub fn apply(&self, cfg: &mut RunConfig) {
        cfg.transport = self.transport;
        cfg.listen.clone_from(&self.listen);
        cfg.remote_robots.clone_from(&self.remote_robots);
    }
}
