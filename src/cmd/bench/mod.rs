//! `dme bench`: measurements that report ratios against a baseline measured in the same run.

use std::path::Path;

use anyhow::Context;

pub mod ipc;
pub mod sim;
pub mod train;

/// The benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Tick round trip between a server and N agents, and peer map exchange, over iceoryx2
    /// and over Unix domain sockets with bincode, measured in the same run.
    Ipc(ipc::BenchIpcArgs),
    /// Simulator throughput (ticks and episodes per second) of `nf` as the map and the team
    /// grow, through the real processes and in-process as the baseline.
    Sim(sim::BenchSimArgs),
    /// MADDPG updates per second at the shipped network sizes.
    Train(train::BenchTrainArgs),
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Ipc(args) => ipc::run(&args),
        BenchCommand::Sim(args) => sim::run(&args),
        BenchCommand::Train(args) => train::run(&args),
    }
}

/// Writes a benchmark's JSON report to `out` (its directory is created if missing) and
/// says where.
fn write_report(out: &Path, json: &str) -> anyhow::Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, format!("{json}\n"))
        .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
