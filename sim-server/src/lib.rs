//! The world-server process: owns the ground truth, the true poses and the sensor model,
//! runs the tick clock and the link model, measures coverage, and writes the episode's
//! outputs. The pure tick loop is [`world`]; [`ipc`] is the only module that touches
//! iceoryx2; [`output`] writes files.

pub mod ipc;
pub mod output;
pub mod train;
pub mod world;

use anyhow::{Context, Result};
use shared::config::{RunConfig, config_path};
use std::path::PathBuf;
use std::time::Duration;

/// Command-line arguments of the world server.
#[derive(Debug, Clone, clap::Args)]
pub struct ServerArgs {
    /// Run id: selects the run's iceoryx2 prefix, services and config file.
    #[arg(long)]
    pub run_id: String,
}

/// The directory outputs go to: the configured `out_dir`, else the run directory.
pub fn output_dir(cfg: &RunConfig, run_id: &str) -> PathBuf {
    cfg.out_dir.as_ref().map_or_else(
        || PathBuf::from(shared::msg::run_dir(run_id)),
        PathBuf::from,
    )
}

/// File in the run directory that exists once every robot has said hello; it holds the
/// robots' pids as JSON (for tools and tests that act on a live run).
pub const RUNNING_FILE: &str = "running.json";

/// Writes [`RUNNING_FILE`].
pub fn mark_running(run_id: &str, pids: &[u32]) -> Result<()> {
    let path = format!("{}{RUNNING_FILE}", shared::msg::run_dir(run_id));
    std::fs::write(&path, serde_json::to_string(pids)?).with_context(|| format!("writing {path}"))
}

/// Runs one episode as the world server of run `args.run_id`.
pub fn run(args: &ServerArgs) -> Result<()> {
    let cfg = RunConfig::read(&config_path(&args.run_id))?;
    if cfg.mode == shared::config::RunMode::Train {
        let plan = shared::config::TrainPlan::read(&shared::config::TrainPlan::path(&args.run_id))?;
        return train::run(&args.run_id, &cfg, &plan);
    }
    let map = shared::map::load(&cfg.map).with_context(|| format!("loading map {}", cfg.map))?;
    let n = cfg.robots as usize;
    let mut world = world::World::new(map, cfg.clone())?;
    let mut ports =
        ipc::ServerPorts::create(&args.run_id, n, Duration::from_millis(cfg.agent_timeout_ms))?;
    let pids = ports.wait_hello()?;
    mark_running(&args.run_id, &pids)?;
    for (i, pid) in pids.into_iter().enumerate() {
        world.set_pid(i, pid);
    }
    let outputs = world.run(&mut ports)?;
    output::write_all(&output_dir(&cfg, &args.run_id), &outputs)?;
    let live: Vec<usize> = (0..n)
        .filter(|&i| !outputs.result.per_robot[i].failed)
        .collect();
    ports.shutdown(&live, u64::MAX)
}
