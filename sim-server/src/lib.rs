//! The world-server process: owns the ground truth, the true poses and the sensor model,
//! runs the tick clock and the link model, measures coverage, and writes the episode's
//! outputs. The pure tick loop is [`world`]; [`service`] plays many episodes in a row on
//! one set of processes, [`train`] a training run; [`ipc`] is the only module that touches
//! iceoryx2; [`output`] writes files.

pub mod ipc;
pub mod link;
pub mod output;
pub mod service;
pub mod train;
pub mod transports;
pub mod world;
pub mod zlink;

use anyhow::{Context, Result};
use shared::config::{RunConfig, ServicePlan, config_path};
use std::path::PathBuf;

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
        || PathBuf::from(shared::rundir::run_dir(run_id)),
        PathBuf::from,
    )
}

/// File in the run directory that exists once every robot has said hello; it holds the
/// robots' pids as JSON (for tools and tests that act on a live run).
pub const RUNNING_FILE: &str = "running.json";

/// Writes [`RUNNING_FILE`].
pub fn mark_running(run_id: &str, pids: &[u32]) -> Result<()> {
    let path = format!("{}{RUNNING_FILE}", shared::rundir::run_dir(run_id));
    std::fs::write(&path, serde_json::to_string(pids)?).with_context(|| format!("writing {path}"))
}

/// Announces the next episode's recording to the robots (key `key` within the run's
/// recordings; `log` false: not logged) and opens the server's share of it when logged.
pub fn record_episode(
    run_id: &str,
    cfg: &viz::VizConfig,
    key: &str,
    log: bool,
) -> Result<Option<viz::Recorder>> {
    let episode = viz::EpisodeRecording {
        recording_id: cfg.recording_id(key),
        log,
    };
    episode.write(run_id)?;
    if !log {
        return Ok(None);
    }
    Ok(Some(viz::Recorder::open(cfg, &episode, viz::Role::Server)?))
}

/// Runs the world server of run `args.run_id`: a training run, or the episodes of its
/// service plan (see [`service`]; without a plan file, the configured episode alone).
pub fn run(args: &ServerArgs) -> Result<()> {
    let cfg = RunConfig::read(&config_path(&args.run_id))?;
    if cfg.mode == shared::config::RunMode::Train {
        let plan = shared::config::TrainPlan::read(&shared::config::TrainPlan::path(&args.run_id))?;
        return train::run(&args.run_id, &cfg, &plan);
    }
    let plan_path = ServicePlan::path(&args.run_id);
    let plan = if std::path::Path::new(&plan_path).exists() {
        ServicePlan::read(&plan_path)?
    } else {
        ServicePlan {
            episodes: vec![cfg.clone()],
        }
    };
    service::run(&args.run_id, &cfg, &plan)
}
