//! `dme bench ipc` (placeholder until the benchmark lands).

/// Arguments of `dme bench ipc`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchIpcArgs {}

/// Arguments of the hidden peer role of the IPC benchmark.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchPeerArgs {}

/// Runs the benchmark.
pub fn run(_args: &BenchIpcArgs) -> anyhow::Result<()> {
    anyhow::bail!("dme bench ipc is not implemented yet")
}

/// Runs one peer process of the benchmark.
pub fn peer(_args: &BenchPeerArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
