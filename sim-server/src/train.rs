//! The world server's side of a training run: episode after episode on maps drawn from the
//! training distribution, each started only when the trainer has published the weights it
//! must use (so training is a deterministic function of the seed), with evaluations on
//! held-out maps every few episodes.

use crate::link::ServerLink;
use crate::world::World;
use anyhow::{Context, Result, bail};
use shared::config::{EVAL_EPISODE_BASE, RunConfig, RunMode, TrainPlan};
use shared::msg::{EpisodeMode, EpisodeSummary};

/// Episode index of the end-of-run summary that tells the trainer to finish.
pub const END_OF_RUN: u32 = u32::MAX;

fn summary(
    episode: u32,
    mode: EpisodeMode,
    eval_map: u32,
    map_seed: u64,
    r: &shared::metrics::EpisodeResult,
) -> EpisodeSummary {
    EpisodeSummary {
        episode,
        mode: mode as u32,
        eval_map,
        rounds: r.rounds,
        ticks: r.ticks,
        explored: r.explored_fraction,
        distance_cells: r.distance_cells,
        bytes_total: r.bytes_total,
        reached: u32::from(r.reached_95),
        failed: r.failed_robots.len() as u32,
        weights_version: r.config.weights_version,
        map_seed: map_seed as u32,
    }
}

/// Plays one episode of `cfg` on `spec`; fails if a robot failed (training needs the whole
/// team).
fn play(
    ports: &mut dyn ServerLink,
    cfg: RunConfig,
    spec: &str,
    recorder: Option<viz::Recorder>,
) -> Result<shared::metrics::EpisodeResult> {
    let map = shared::map::load(spec).with_context(|| format!("loading map {spec}"))?;
    let mut world = World::new(map, cfg)?;
    if let Some(rec) = recorder {
        world.record_to(rec);
    }
    let out = world.run(ports)?;
    if !out.result.failed_robots.is_empty() {
        bail!(
            "robots {:?} failed during a training episode",
            out.result.failed_robots
        );
    }
    Ok(out.result)
}

/// Runs the training episodes of `plan` with base configuration `cfg`.
pub fn run(run_id: &str, cfg: &RunConfig, plan: &TrainPlan) -> Result<()> {
    let n = cfg.robots as usize;
    // What a process that joins from another host needs of the run directory (the files
    // that exist: the network only for learned policies).
    let files = shared::zlink::SERVED_FILES
        .iter()
        .filter_map(|&(name, file)| {
            let path = format!("{}{file}", shared::rundir::run_dir(run_id));
            std::fs::read(path).ok().map(|bytes| (name, bytes))
        })
        .collect();
    let (mut ports, mut train) = crate::transports::open_training(run_id, cfg, files)?;
    let pids = ports.wait_hello()?;
    crate::mark_running(run_id, &pids)?;
    let recording = viz::VizConfig::read(run_id)?;
    // Training episodes are never logged; evaluations every `eval_every`-th time.
    let announce = |key: &str, log: bool| -> Result<Option<viz::Recorder>> {
        match &recording {
            Some(v) => crate::record_episode(run_id, v, key, log && v.eval_every > 0),
            None => Ok(None),
        }
    };
    let mut evaluations = 0u32;
    for e in plan.start_episode..plan.episodes {
        let version = train.wait_ready(e)?;
        let (spec, map_seed) = plan.train_maps.spec_for(cfg.seed, e);
        let ep_cfg = RunConfig {
            map: spec.clone(),
            episode: e,
            mode: RunMode::Train,
            weights_version: version,
            epsilon: plan.epsilon(e),
            ..cfg.clone()
        };
        let rec = announce(&format!("train-{e}"), false)?;
        let r = play(ports.as_mut(), ep_cfg, &spec, rec)?;
        train.send_summary(summary(e, EpisodeMode::Train, 0, map_seed, &r))?;
        let done = e + 1;
        let eval_due =
            plan.eval_every > 0 && (done % plan.eval_every == 0 || done == plan.episodes);
        if eval_due && plan.eval_episodes() > 0 {
            let version = train.wait_ready(done)?;
            let logged = recording
                .as_ref()
                .is_some_and(|v| v.eval_every > 0 && evaluations.is_multiple_of(v.eval_every));
            evaluations += 1;
            for j in 0..plan.eval_episodes() {
                let spec = plan
                    .eval_spec(j)
                    .context("validation episode without a map")?;
                let ev_cfg = RunConfig {
                    map: spec.to_string(),
                    episode: EVAL_EPISODE_BASE + j as u32,
                    mode: RunMode::Eval,
                    weights_version: version,
                    epsilon: 0.0,
                    max_rounds: if plan.eval_max_rounds > 0 {
                        plan.eval_max_rounds
                    } else {
                        cfg.max_rounds
                    },
                    ..cfg.clone()
                };
                let rec = announce(&format!("eval-after-{done}-map-{j}"), logged)?;
                let r = play(ports.as_mut(), ev_cfg, spec, rec)?;
                train.send_summary(summary(done, EpisodeMode::Eval, j as u32, j as u64, &r))?;
            }
        }
    }
    // Let the trainer write its last checkpoint before the run ends.
    train.wait_ready(plan.episodes)?;
    train.send_summary(EpisodeSummary {
        episode: END_OF_RUN,
        ..EpisodeSummary::default()
    })?;
    ports.shutdown(&(0..n).collect::<Vec<_>>(), u64::MAX)
}
