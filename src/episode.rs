//! Exploration episodes through real processes: the checks before anything starts
//! ([`preflight`]), one episode on processes of its own ([`run_episode`]), and a batch of
//! episodes on persistent episode services ([`run_batch`]: one world server and one process
//! per robot play many episodes in a row, supervised, cleaned up, each `result.json` read
//! back as soon as the server reports it). `dme explore`, `dme eval` and `dme bench sim` all
//! start their episodes here.

use crate::launch::{self, Run, RunEnd};
use anyhow::{Context, Result, bail};
use shared::config::{EpisodeReport, RunConfig, ServicePlan};
use shared::metrics::{BatchTiming, EpisodeResult};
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
pub fn run_episode(
    cfg: &RunConfig,
    out_dir: &Path,
    run_id: Option<&str>,
    recording: Option<&viz::VizConfig>,
) -> Result<EpisodeResult> {
    let t0 = Instant::now();
    let mut cfg = cfg.clone();
    cfg.out_dir = Some(out_dir.to_string_lossy().into_owned());
    let mut outcome = None;
    run_batch(std::slice::from_ref(&cfg), run_id, recording, |_, r| {
        outcome = Some(r);
    })?;
    let mut result = outcome.context("the episode service reported nothing")??;
    // A run of its own: the launcher's wall time is the whole run, start-up and teardown
    // included.
    result.timing.launcher_wall_time_s = t0.elapsed().as_secs_f64();
    result.timing.batch = None;
    write_result(out_dir, &result)?;
    Ok(result)
}

/// What a batch of episodes cost.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatchStats {
    /// Episodes reported (successfully or not).
    pub episodes: usize,
    /// Episodes that failed.
    pub failed: usize,
    /// Times a set of processes was started (1 unless a robot failure ended a service).
    pub starts: u32,
    /// Wall time of the whole batch, start-up and teardown included, seconds.
    pub wall_s: f64,
}

fn write_result(out_dir: &Path, result: &EpisodeResult) -> Result<()> {
    let path = out_dir.join(sim_server::output::RESULT_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(result)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Where a batch stands while one of its services runs.
struct BatchState<'a, F: FnMut(usize, Result<EpisodeResult>)> {
    episodes: &'a [RunConfig],
    on_episode: F,
    /// Position in `episodes` of the service's first episode.
    first: usize,
    /// Episodes of the current service reported so far.
    reported: usize,
    /// The last report said the service stops.
    stopped: bool,
    failed: usize,
    starts: u32,
    launch_unix_ns: u64,
    /// Seconds from the batch's start to the end of the previous episode.
    previous_end_s: f64,
    pids: shared::metrics::Pids,
}

impl<F: FnMut(usize, Result<EpisodeResult>)> BatchState<'_, F> {
    /// Hands every report the server of run `run_id` has written since the last call to
    /// `on_episode`, in plan order.
    fn poll(&mut self, run_id: &str) {
        while !self.stopped && self.first + self.reported < self.episodes.len() {
            let path = ServicePlan::done_path(run_id, self.reported);
            let Ok(text) = std::fs::read_to_string(&path) else {
                return;
            };
            let index = self.first + self.reported;
            self.reported += 1;
            let outcome = serde_json::from_str::<EpisodeReport>(&text)
                .with_context(|| format!("parsing {path}"))
                .and_then(|report| self.collect(index, &report));
            if outcome.is_err() {
                self.failed += 1;
            }
            (self.on_episode)(index, outcome);
        }
    }

    /// The result of episode `index`, read back from its `result.json` and completed with
    /// the launcher's view: pids and timing.
    fn collect(&mut self, index: usize, report: &EpisodeReport) -> Result<EpisodeResult> {
        self.stopped = report.last;
        let since_start_s =
            report.finished_unix_ns.saturating_sub(self.launch_unix_ns) as f64 / 1e9;
        let share_s = (since_start_s - self.previous_end_s).max(0.0);
        self.previous_end_s = since_start_s;
        if let Some(error) = &report.error {
            bail!("{error}");
        }
        let out_dir = self.episodes[index]
            .out_dir
            .as_deref()
            .context("an episode of a batch without an output directory")?;
        let path = Path::new(out_dir).join(sim_server::output::RESULT_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let mut result: EpisodeResult =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        result.pids = self.pids.clone();
        result.timing.launcher_wall_time_s = share_s;
        result.timing.batch = Some(BatchTiming {
            index,
            episodes: self.episodes.len(),
            since_start_s,
            share_s,
            starts: self.starts,
        });
        write_result(Path::new(out_dir), &result)?;
        Ok(result)
    }
}

/// Runs `episodes` in order through persistent episode services (one world server and one
/// process per robot for many episodes, see `sim_server::service`), calling
/// `on_episode(index, result)` as each one ends. Every episode needs its `out_dir`, and all
/// must share one process configuration ([`RunConfig::process_config`]: robots, policy,
/// checkpoint, ...). A failed episode is reported and the batch goes on: when a robot
/// failed, or the server stopped, the episodes left are played by freshly started processes.
/// `run_id` names the first service's run (later ones get fresh ids). With `recording`,
/// the processes log to Rerun. Fails only when the processes cannot be started or the user
/// interrupts.
pub fn run_batch(
    episodes: &[RunConfig],
    run_id: Option<&str>,
    recording: Option<&viz::VizConfig>,
    on_episode: impl FnMut(usize, Result<EpisodeResult>),
) -> Result<BatchStats> {
    let t0 = Instant::now();
    let Some(base) = episodes.first() else {
        return Ok(BatchStats::default());
    };
    let process = base.process_config();
    if let Some(k) = episodes.iter().position(|e| e.process_config() != process) {
        bail!("episode {k} of the batch needs other robot processes than episode 0");
    }
    for cfg in episodes {
        let dir = cfg
            .out_dir
            .as_deref()
            .context("an episode of a batch without an output directory")?;
        std::fs::create_dir_all(dir).with_context(|| format!("creating {dir}"))?;
        let _ = std::fs::remove_file(Path::new(dir).join(sim_server::output::RESULT_FILE));
    }
    if let Some(id) = run_id {
        launch::check_run_id(id)?;
    }
    launch::install_interrupt_handler()?;
    let mut state = BatchState {
        episodes,
        on_episode,
        first: 0,
        reported: 0,
        stopped: false,
        failed: 0,
        starts: 0,
        launch_unix_ns: sim_server::service::unix_ns(),
        previous_end_s: 0.0,
        pids: shared::metrics::Pids::default(),
    };
    while state.first < episodes.len() {
        let run_id = match run_id.filter(|_| state.starts == 0) {
            Some(id) => id.to_string(),
            None => launch::new_run_id(),
        };
        state.starts += 1;
        state.reported = 0;
        state.stopped = false;
        let plan = ServicePlan {
            episodes: episodes[state.first..].to_vec(),
        };
        let mut run = Run::start_with(
            &run_id,
            &episodes[state.first],
            crate::launch::TrainerAt::Nowhere,
            |dir| {
                plan.write(&ServicePlan::path(&run_id))?;
                if let Some(v) = recording {
                    v.write_into(dir)?;
                }
                Ok(())
            },
        )?;
        state.pids = run.pids();
        let end = run.supervise_with(|| state.poll(&run_id));
        state.poll(&run_id);
        run.cleanup();
        match end {
            Ok(RunEnd::Interrupted) => bail!(
                "interrupted; all processes of run {run_id} were stopped and its shared memory removed"
            ),
            Ok(RunEnd::Finished) if state.reported == 0 => {
                // The server ended without playing anything: blame the first episode.
                state.failed += 1;
                (state.on_episode)(
                    state.first,
                    Err(anyhow::anyhow!(
                        "the world server ended without playing the episode"
                    )),
                );
                state.reported = 1;
            }
            Ok(RunEnd::Finished) => {}
            Err(e) => {
                // The service broke down inside the episode after the last one reported.
                let index = state.first + state.reported;
                if index < episodes.len() && !state.stopped {
                    state.failed += 1;
                    (state.on_episode)(index, Err(e));
                    state.reported += 1;
                }
            }
        }
        state.first += state.reported;
    }
    Ok(BatchStats {
        episodes: episodes.len(),
        failed: state.failed,
        starts: state.starts,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}
