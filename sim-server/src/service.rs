//! The persistent episode service: one world server and one process per robot play the
//! episodes of a [`ServicePlan`] in a row, instead of starting their processes again for
//! every episode.
//!
//! Each episode gets a fresh [`World`] (ground truth, poses, sensor, coverage) and the robots
//! reset their whole state at its first wake-up, exactly as in a training run, so an episode
//! played here gives the result it gives alone. After each episode the server writes its
//! outputs and then an [`EpisodeReport`] into the run directory (atomically, by rename), which
//! the launcher watches to stream results as they come.
//!
//! A failed episode does not poison the next: an episode that cannot be set up (its map does
//! not load, it has no room for the robots) is reported and the next one starts; an episode
//! in which a robot failed, or the transport broke, is reported as the service's last, and
//! the launcher starts fresh processes for the episodes left.

use crate::link::ServerLink;
use crate::world::World;
use anyhow::{Context, Result};
use shared::config::{EpisodeReport, RunConfig, ServicePlan};
use shared::map::WorldMap;
use shared::msg::RobotId;
use std::collections::HashMap;

/// Nanoseconds since the Unix epoch (0 if the clock is before it).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// How one episode of the plan went, as far as the service is concerned.
enum Played {
    /// Played and its outputs written; `last` when a robot failed in it (the service stops).
    Done { last: bool },
    /// Could not be set up; the processes are unaffected.
    Skipped(anyhow::Error),
    /// The transport broke or the outputs could not be written: the service stops.
    Broken(anyhow::Error),
}

/// The maps of the plan, each loaded once.
#[derive(Default)]
struct MapCache {
    maps: HashMap<String, WorldMap>,
}

impl MapCache {
    fn get(&mut self, spec: &str) -> Result<WorldMap> {
        if let Some(map) = self.maps.get(spec) {
            return Ok(map.clone());
        }
        let map = shared::map::load(spec).with_context(|| format!("loading map {spec}"))?;
        self.maps.insert(spec.to_string(), map.clone());
        Ok(map)
    }
}

/// The episode's world, freshly set up.
fn setup(cfg: &RunConfig, maps: &mut MapCache) -> Result<World> {
    let map = maps.get(&cfg.map)?;
    Ok(World::new(map, cfg.clone())?)
}

/// What the service knows of its robots while it plays.
struct Robots<'a> {
    /// Their process ids, in robot order.
    pids: &'a [u32],
    /// Those that have not failed.
    live: Vec<usize>,
    /// Set once they were told to shut down: how that went.
    shut: Option<Result<()>>,
}

impl Robots<'_> {
    /// Tells the live robots to shut down, once.
    fn shut_down(&mut self, ports: &mut dyn ServerLink) {
        if self.shut.is_none() {
            self.shut = Some(ports.shutdown(&self.live, u64::MAX));
        }
    }
}

/// Plays episode `cfg` in `world` (its freshly set-up world, or why it could not be set up).
/// After the plan's `final_one`, or an episode a robot failed in (the service's last), the
/// robots are told to shut down before the outputs are written, so their exits overlap the
/// writing.
fn play(
    ports: &mut dyn ServerLink,
    robots: &mut Robots<'_>,
    cfg: &RunConfig,
    world: Result<World>,
    final_one: bool,
    run_id: &str,
    recording: Option<(&viz::VizConfig, String)>,
) -> Played {
    let mut world = match world {
        Ok(world) => world,
        Err(e) => return Played::Skipped(e),
    };
    if let Some((viz_cfg, key)) = recording {
        match crate::record_episode(run_id, viz_cfg, &key, true) {
            Ok(Some(rec)) => world.record_to(rec),
            Ok(None) => {}
            Err(e) => return Played::Broken(e),
        }
    }
    for (i, &pid) in robots.pids.iter().enumerate() {
        world.set_pid(i, pid);
    }
    let outputs = match world.run(ports) {
        Ok(outputs) => outputs,
        Err(e) => return Played::Broken(e),
    };
    let failed = &outputs.result.failed_robots;
    robots
        .live
        .retain(|&i| !failed.contains(&RobotId::from_index(i)));
    let last = !failed.is_empty();
    if final_one || last {
        robots.shut_down(ports);
    }
    if let Err(e) = crate::output::write_all(&crate::output_dir(cfg, run_id), &outputs) {
        return Played::Broken(e);
    }
    Played::Done { last }
}

/// Writes `report` to its file in the run directory, atomically.
fn write_report(run_id: &str, report: &EpisodeReport) -> Result<()> {
    let path = ServicePlan::done_path(run_id, report.index);
    let tmp = format!("{path}.tmp");
    std::fs::write(&tmp, serde_json::to_string(report)?)
        .with_context(|| format!("writing {tmp}"))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming {tmp} to {path}"))
}

/// Plays the episodes of `plan` as the world server of run `run_id`, whose robot processes
/// were started with configuration `cfg`.
pub fn run(run_id: &str, cfg: &RunConfig, plan: &ServicePlan) -> Result<()> {
    let n = cfg.robots as usize;
    let process = cfg.process_config();
    // The launcher chooses the endpoint of a run over Zenoh after writing the plan.
    let episodes: Vec<RunConfig> = plan
        .episodes
        .iter()
        .map(|e| RunConfig {
            listen: cfg.listen.clone(),
            ..e.clone()
        })
        .collect();
    if let Some(k) = episodes.iter().position(|e| e.process_config() != process) {
        anyhow::bail!(
            "episode {k} of the plan needs other robot processes than the run's configuration"
        );
    }
    let done_dir = ServicePlan::done_dir(run_id);
    std::fs::create_dir_all(&done_dir).with_context(|| format!("creating {done_dir}"))?;
    let mut ports = crate::transports::open(run_id, cfg)?;
    // The first episode's world (its map loaded, sensor tables built) is set up while the
    // robot processes start; one that cannot be set up is reported by its episode, as the
    // others are.
    let mut maps = MapCache::default();
    let mut first_world = episodes.first().map(|e| setup(e, &mut maps));
    let pids = ports.wait_hello()?;
    let mut robots = Robots {
        pids: &pids,
        live: (0..n).collect(),
        shut: None,
    };
    crate::mark_running(run_id, &pids)?;
    let recording = viz::VizConfig::read(run_id)?;
    let mut broken = None;
    for (index, episode) in episodes.iter().enumerate() {
        let started_unix_ns = unix_ns();
        let key = format!("{index:03}-episode-{}", episode.episode);
        let rec = recording.as_ref().map(|v| (v, key));
        let world = match first_world.take() {
            Some(world) => world,
            None => setup(episode, &mut maps),
        };
        let final_one = index + 1 == episodes.len();
        let played = play(
            ports.as_mut(),
            &mut robots,
            episode,
            world,
            final_one,
            run_id,
            rec,
        );
        let (error, last) = match played {
            Played::Done { last } => (None, last),
            Played::Skipped(e) => (Some(format!("{e:#}")), false),
            Played::Broken(e) => {
                let text = format!("{e:#}");
                broken = Some(e);
                (Some(text), true)
            }
        };
        write_report(
            run_id,
            &EpisodeReport {
                index,
                error,
                last,
                started_unix_ns,
                finished_unix_ns: unix_ns(),
            },
        )?;
        if last {
            break;
        }
    }
    if let Some(e) = broken {
        return Err(e.context("the episode service stopped"));
    }
    robots.shut_down(ports.as_mut());
    robots.shut.unwrap_or(Ok(()))
}
