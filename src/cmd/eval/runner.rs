//! Runs the planned episodes on persistent episode services (`episode::run_batch`: one world
//! server and one process per robot play many episodes in a row), several services at once,
//! writing every finished episode's rows to `episodes.csv` as soon as it ends.
//!
//! The episodes that share a process configuration (robots, policy, checkpoint, map
//! encoding, ...) are grouped into batches, each batch one service; a group is split into
//! about as many batches as there are workers, so the workers stay busy. A failed episode is
//! recorded as failed and the batch goes on.
//!
//! Ctrl-C stops the scheduling of new batches; the services already running are stopped
//! by their own supervisors, and their episodes not yet finished are not recorded (a rerun
//! plays them again).

use super::plan::{PlannedEpisode, RowKey};
use super::rows::{CsvWriter, Metrics, Outcome, Row};
use crate::episode::run_batch;
use crate::launch;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use shared::config::RunConfig;
use shared::metrics::EpisodeResult;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Without a terminal, a plain progress line is printed every this many percent.
const PLAIN_PROGRESS_STEP_PERCENT: usize = 10;

/// One episode to run.
#[derive(Debug, Clone)]
pub struct Job {
    /// The episode and the experiments it reports to.
    pub episode: PlannedEpisode,
    /// Its run configuration.
    pub cfg: RunConfig,
    /// Its output directory (under `DIR/episodes/`).
    pub out_dir: PathBuf,
}

impl Job {
    /// A short description for progress output.
    fn label(&self) -> String {
        let run = &self.episode.run;
        format!(
            "map {} {} {} {} {} robots, start {}",
            self.episode.map_id,
            run.policy.name(),
            run.comm.name(),
            super::plan::encoding_name(run.encoding),
            run.robots,
            run.start
        )
    }
}

/// How to run the jobs.
#[derive(Debug, Clone)]
pub struct RunnerOptions {
    /// Episodes at once.
    pub jobs: usize,
    /// Keep each episode's `result.json` instead of deleting its directory.
    pub keep_episodes: bool,
    /// The suite seed, recorded in every row.
    pub seed: u64,
}

/// What running the jobs did.
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Episodes that finished (successfully or with an error).
    pub finished: usize,
    /// Episodes that failed with an error (recorded as failed rows).
    pub failed: usize,
    /// True if Ctrl-C stopped the run before every job had finished.
    pub interrupted: bool,
    /// Wall time of the whole batch.
    pub wall: Duration,
}

/// The rows an episode's outcome gives, one per experiment that needs it.
fn rows_of(job: &Job, outcome: &Outcome, seed: u64) -> Vec<Row> {
    job.episode
        .experiments
        .iter()
        .map(|&experiment| Row {
            key: RowKey {
                experiment,
                run: job.episode.run.clone(),
            },
            seed,
            outcome: outcome.clone(),
        })
        .collect()
}

/// Most episodes in one batch: a batch's episodes are recorded as they finish, but a smaller
/// batch lets an interrupted or failing service lose less.
const MAX_BATCH: usize = 200;

/// Splits the jobs into batches of job indices: jobs with equal process configurations go
/// together (in plan order), and each group into `workers` batches of about equal size (at
/// most [`MAX_BATCH`] each).
pub fn batches(jobs: &[Job], workers: usize) -> Vec<Vec<usize>> {
    let mut groups: Vec<(RunConfig, Vec<usize>)> = Vec::new();
    for (i, job) in jobs.iter().enumerate() {
        let key = job.cfg.process_config();
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(i),
            None => groups.push((key, vec![i])),
        }
    }
    let mut out = Vec::new();
    for (_, members) in groups {
        let n_batches = members
            .len()
            .div_ceil(MAX_BATCH)
            .max(workers.max(1))
            .min(members.len());
        let size = members.len().div_ceil(n_batches.max(1));
        out.extend(members.chunks(size.max(1)).map(<[usize]>::to_vec));
    }
    out
}

fn progress_bar(total: usize) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {pos}/{len} episodes [{elapsed_precise} < {eta_precise}] {wide_bar} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// Runs `jobs` with `opts.jobs` workers and appends their rows to `writer`.
pub fn run_jobs(jobs: &[Job], opts: &RunnerOptions, writer: &mut CsvWriter) -> Result<RunStats> {
    let t0 = Instant::now();
    let total = jobs.len();
    let bar = progress_bar(total);
    let plain = !std::io::stderr().is_terminal();
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut stats = RunStats::default();
    let mut first_error: Option<anyhow::Error> = None;
    let mut last_plain_percent = 0;
    let batches = batches(jobs, opts.jobs);
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, Result<EpisodeResult>)>();
        for _ in 0..opts.jobs.max(1) {
            let tx = tx.clone();
            let (next, stop, batches) = (&next, &stop, &batches);
            scope.spawn(move || {
                loop {
                    if launch::interrupted() || stop.load(Ordering::SeqCst) {
                        break;
                    }
                    let b = next.fetch_add(1, Ordering::SeqCst);
                    let Some(batch) = batches.get(b) else { break };
                    let episodes: Vec<RunConfig> = batch
                        .iter()
                        .map(|&i| RunConfig {
                            out_dir: Some(jobs[i].out_dir.to_string_lossy().into_owned()),
                            ..jobs[i].cfg.clone()
                        })
                        .collect();
                    let mut reported = vec![false; batch.len()];
                    let ran = run_batch(&episodes, None, None, |k, result| {
                        reported[k] = true;
                        let _ = tx.send((batch[k], result));
                    });
                    if let Err(e) = ran {
                        // The processes could not start, or the user interrupted: report
                        // the episodes this batch did not get to.
                        if launch::interrupted() {
                            break;
                        }
                        let text = format!("{e:#}");
                        for (&i, _) in batch.iter().zip(&reported).filter(|(_, r)| !**r) {
                            if tx.send((i, Err(anyhow::anyhow!("{text}")))).is_err() {
                                break;
                            }
                        }
                    }
                }
            });
        }
        drop(tx);
        for (i, result) in rx {
            let job = &jobs[i];
            let outcome = match result {
                Ok(r) => Outcome::Ok(Metrics::from_result(&r)),
                Err(_) if launch::interrupted() => {
                    stats.interrupted = true;
                    let _ = std::fs::remove_dir_all(&job.out_dir);
                    continue;
                }
                Err(e) => {
                    stats.failed += 1;
                    bar.println(format!("episode failed ({}): {e:#}", job.label()));
                    Outcome::Failed(format!("{e:#}"))
                }
            };
            stats.finished += 1;
            if first_error.is_none() {
                for row in rows_of(job, &outcome, opts.seed) {
                    if let Err(e) = writer.append(&row) {
                        stop.store(true, Ordering::SeqCst);
                        first_error = Some(e);
                        break;
                    }
                }
            }
            if !opts.keep_episodes {
                let _ = std::fs::remove_dir_all(&job.out_dir);
            }
            bar.inc(1);
            bar.set_message(job.label());
            let percent = 100 * stats.finished / total.max(1);
            if plain && percent >= last_plain_percent + PLAIN_PROGRESS_STEP_PERCENT {
                last_plain_percent = percent - percent % PLAIN_PROGRESS_STEP_PERCENT;
                eprintln!(
                    "dme eval: {}/{} episodes ({percent} %), {:.0} s",
                    stats.finished,
                    total,
                    t0.elapsed().as_secs_f64()
                );
            }
        }
    });
    bar.finish_and_clear();
    if launch::interrupted() && stats.finished < total {
        stats.interrupted = true;
    }
    stats.wall = t0.elapsed();
    match first_error {
        Some(e) => Err(e),
        None => Ok(stats),
    }
}
