//! `dme bench`: measurements that report ratios against a baseline measured in the same run.

pub mod ipc;

/// The benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Tick round trip between a server and N agents, and peer map exchange, over iceoryx2
    /// and over Unix domain sockets with bincode, measured in the same run.
    Ipc(ipc::BenchIpcArgs),
}

/// Runs a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Ipc(args) => ipc::run(&args),
    }
}
