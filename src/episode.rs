//! One exploration episode through real processes: the checks before anything starts
//! ([`preflight`]) and the run itself ([`run_episode`]: world server plus one process per
//! robot, supervised, cleaned up, its `result.json` read back). `dme explore`, `dme eval`
//! and `dme bench sim` all start their episodes here.

use crate::launch::{self, Run, RunEnd};
use anyhow::{Context, Result, bail};
use shared::config::RunConfig;
use shared::metrics::EpisodeResult;
use std::path::Path;
use std::time::Instant;

/// Checks a configuration against its map before any process starts: the map loads, it can
/// hold the robots, the policy is available.
pub fn preflight(cfg: &RunConfig) -> Result<shared::map::WorldMap> {
    cfg.validate()?;
    let map = shared::map::load(&cfg.map)?;
    if map.n_reachable < cfg.robots as usize {
        bail!(
            "--robots {}: the map {} has only {} reachable free cells, too few to place {} robots",
            cfg.robots,
            map.name,
            map.n_reachable,
            cfg.robots
        );
    }
    if map.truth.len() > shared::msg::MAX_CELLS {
        bail!(
            "the map {} has {} cells, more than the {} the wire format addresses",
            map.name,
            map.truth.len(),
            shared::msg::MAX_CELLS
        );
    }
    if cfg.policy.is_learned() {
        let path = cfg
            .checkpoint
            .as_deref()
            .context("a learned policy needs a checkpoint")?;
        let (weights, _) = robot_agent::checkpoint::resolve(Path::new(path));
        if !weights.exists() {
            bail!(
                "--policy {}: no checkpoint at {} (train one with `dme train --policy {}` or pass --checkpoint DIR)",
                cfg.policy.name(),
                weights.display(),
                cfg.policy.name()
            );
        }
        // Load the weights once here, so a stale or corrupt checkpoint fails now and not
        // in every robot process.
        crate::checkpoint::check(cfg.policy, Path::new(path))
            .with_context(|| format!("--policy {}: the checkpoint {path}", cfg.policy.name()))?;
    }
    Ok(map)
}

/// Runs one episode through real processes and returns its result, with pids and the
/// launcher's wall time filled in. Outputs go to `out_dir`.
pub fn run_episode(cfg: &RunConfig, out_dir: &Path, run_id: Option<&str>) -> Result<EpisodeResult> {
    let t0 = Instant::now();
    let run_id = match run_id {
        Some(id) => {
            launch::check_run_id(id)?;
            id.to_string()
        }
        None => launch::new_run_id(),
    };
    let mut cfg = cfg.clone();
    cfg.out_dir = Some(out_dir.to_string_lossy().into_owned());
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let result_path = out_dir.join(sim_server::output::RESULT_FILE);
    let _ = std::fs::remove_file(&result_path);
    launch::install_interrupt_handler()?;
    let mut run = Run::start(&run_id, &cfg, false)?;
    let end = run.supervise();
    let pids = run.pids();
    run.cleanup();
    match end? {
        RunEnd::Interrupted => bail!(
            "interrupted; all processes of run {run_id} were stopped and its shared memory removed"
        ),
        RunEnd::Finished => {}
    }
    let text = std::fs::read_to_string(&result_path)
        .with_context(|| format!("reading {}", result_path.display()))?;
    let mut result: EpisodeResult = serde_json::from_str(&text)
        .with_context(|| format!("parsing {}", result_path.display()))?;
    result.pids = pids;
    result.timing.launcher_wall_time_s = t0.elapsed().as_secs_f64();
    std::fs::write(&result_path, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", result_path.display()))?;
    Ok(result)
}
