//! The trainer process's run loop: collect each training episode's trajectory segments,
//! store the joint episode in the replay buffer, run the scheduled MADDPG updates, publish
//! the new actor weights, and tell the world server it may start the next episode. Also
//! writes `metrics.csv`, `eval.csv`, `progress.json` and the checkpoints.
//!
//! The loop is deterministic: segments are keyed by (episode, round, robot), so the order
//! in which they arrive does not matter; the number of updates after an episode depends only
//! on the transitions seen; every random draw comes from the checkpointed RNGs.

use crate::checkpoint::{CheckpointExtra, read_meta};
use crate::config::TrainConfig;
use crate::link::{Segment, TeamLink};
use crate::maddpg::{Maddpg, UpdateStats};
use crate::replay::{EpisodeRecord, ReplayBuffer, ReplaySpec, StepRecord};
use anyhow::{Context, Result, bail};
use robot_agent::actor::{NetConfig, layout_hash};
use shared::config::{RunConfig, TrainPlan, config_path};
use shared::msg::{EpisodeMode, EpisodeSummary, RobotId, StepEnd, WeightsHeader};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// File in the run directory holding the [`TrainConfig`].
pub use shared::rundir::TRAIN_FILE;
/// Episode index of the summary that ends the run (must match the server's).
pub const END_OF_RUN: u32 = u32::MAX;
/// Per-episode metrics.
pub const METRICS_FILE: &str = "metrics.csv";
/// Evaluation rows.
pub const EVAL_FILE: &str = "eval.csv";
/// Progress after each episode.
pub const PROGRESS_FILE: &str = "progress.json";
/// Latest checkpoint directory inside the output directory.
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// The actor of the best evaluation round so far (lowest geometric mean distance ratio to
/// nearest frontier over the validation episodes, every one explored to the target), inside
/// the output directory.
pub const BEST_DIR: &str = "best";
/// Loop state saved beside a checkpoint.
const LOOP_STATE_FILE: &str = "loop-state.json";
/// How long to wait for missing segments once an episode's summary arrived.
const MISSING_GRACE: Duration = Duration::from_secs(10);
/// How long the trainer waits for the robots to subscribe to its weights.
const ROBOTS_TIMEOUT: Duration = Duration::from_secs(60);
/// Poll period of the trainer's wait.
const POLL: Duration = Duration::from_millis(50);

/// Command-line arguments of the trainer process.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainerArgs {
    /// Run id: selects the run's iceoryx2 prefix, services and files.
    #[arg(long)]
    pub run_id: String,
    /// Join a training run over Zenoh whose world server listens on this endpoint
    /// (`tcp/ADDR:PORT`; the run was started with `dme train --transport zenoh --listen
    /// ENDPOINT --remote-trainer`). The run's configuration, plan and networks come from
    /// the server; the secret from DME_RUN_SECRET.
    #[arg(long, value_name = "ENDPOINT", requires = "out")]
    pub connect: Option<String>,
    /// With `--connect`: the directory on this host for metrics.csv, eval.csv, the
    /// checkpoints and best/.
    #[arg(long, value_name = "DIR", requires = "connect")]
    pub out: Option<PathBuf>,
    /// With `--connect`: the endpoint this trainer listens on for the robots (default: an
    /// ephemeral port on every interface, or on loopback when the server is on loopback).
    #[arg(long, value_name = "ENDPOINT", requires = "connect")]
    pub listen: Option<String>,
    /// With `--connect`: seconds to wait for the world server to answer.
    #[arg(long, value_name = "SECONDS", default_value_t = shared::zlink::JOIN_TIMEOUT.as_secs(), requires = "connect")]
    pub join_timeout_s: u64,
}

/// What the trainer reads before it starts: from the run directory, or asked of the world
/// server by a trainer that joined from another host.
struct Inputs {
    cfg: RunConfig,
    plan: TrainPlan,
    net: NetConfig,
    tc: TrainConfig,
}

impl Inputs {
    /// The run directory's files of run `run_id`.
    fn read(run_id: &str) -> Result<Self> {
        let dir = PathBuf::from(shared::rundir::run_dir(run_id));
        Ok(Self {
            cfg: RunConfig::read(&config_path(run_id))?,
            plan: TrainPlan::read(&TrainPlan::path(run_id))?,
            net: read_json(&dir.join(robot_agent::NET_FILE))?,
            tc: read_json(&dir.join(TRAIN_FILE))?,
        })
    }

    /// The same, asked of the world server of the joined run; the outputs go to `out`.
    fn fetch(joined: &shared::zlink::Joined, out: &Path) -> Result<Self> {
        let parse = |name: &str| -> Result<serde_json::Value> {
            let bytes = joined.fetch(name)?;
            serde_json::from_slice(&bytes).with_context(|| format!("the server's {name}"))
        };
        let cfg = joined.fetch_config()?;
        cfg.validate()
            .context("the world server's run configuration")?;
        let mut plan: TrainPlan =
            serde_json::from_value(parse(shared::zlink::PLAN)?).context("the server's plan")?;
        if !plan.remote_trainer {
            bail!(
                "run {} has its trainer already (it was started without --remote-trainer)",
                joined.run_id
            );
        }
        if plan.resume.is_some() {
            bail!("a trainer on another host cannot resume a run (its checkpoint is not here)");
        }
        plan.out_dir = out.to_string_lossy().into_owned();
        let inputs = Self {
            cfg,
            plan,
            net: serde_json::from_value(parse(shared::zlink::NET)?)
                .context("the server's network")?,
            tc: serde_json::from_value(parse(shared::zlink::TRAIN_CONFIG)?)
                .context("the server's trainer configuration")?,
        };
        // The setup the launcher keeps beside its outputs, so that `dme train --replot`
        // draws the curves here too.
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let setup = serde_json::json!({
            "run": inputs.cfg,
            "plan": inputs.plan,
            "train": inputs.tc,
            "net": inputs.net,
        });
        let path = out.join(shared::rundir::TRAIN_SETUP_FILE);
        std::fs::write(&path, serde_json::to_string_pretty(&setup)?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(inputs)
    }
}

/// What the loop must remember across a resume besides the checkpoint itself.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
struct LoopState {
    transitions_seen: u64,
    segments_lost: u64,
    episodes_dropped: u64,
}

/// An evaluation round's score: the geometric mean over the validation episodes of the
/// policy's distance divided by nearest frontier's on the same episode (lower is better;
/// a ratio rather than a total, so large maps do not outweigh small ones), counted only
/// when the policy reached the coverage target in every episode.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BestEval {
    /// Training episodes done before the evaluation.
    episode: u32,
    /// Geometric mean of the distance ratios to nearest frontier.
    score: f64,
}

/// The evaluation rounds in progress: per training episode, the log distance ratios so far,
/// the episodes reported and whether all of them reached the target.
#[derive(Debug)]
struct EvalRound {
    log_ratio_sum: f64,
    episodes: usize,
    all_reached: bool,
}

impl Default for EvalRound {
    fn default() -> Self {
        Self {
            log_ratio_sum: 0.0,
            episodes: 0,
            all_reached: true,
        }
    }
}

impl EvalRound {
    /// Counts one validation episode: the policy's distance, nearest frontier's, and whether
    /// the policy reached the target.
    fn add(&mut self, distance_cells: f64, nf_distance_cells: f64, reached: bool) {
        self.log_ratio_sum += (distance_cells.max(1.0) / nf_distance_cells.max(1.0)).ln();
        self.episodes += 1;
        self.all_reached &= reached;
    }

    /// The geometric mean distance ratio.
    fn score(&self) -> f64 {
        (self.log_ratio_sum / self.episodes.max(1) as f64).exp()
    }
}

/// A distance as `eval.csv` records it (3 decimals), so that a resumed run, which rebuilds
/// the earlier rounds from that file, scores the same numbers as the live run.
fn as_recorded(v: f64) -> f64 {
    format!("{v:.3}").parse().unwrap_or(v)
}

/// One evaluation round as recorded in `eval.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedRound {
    /// Training episodes done before the evaluation.
    pub episode: u32,
    /// Geometric mean over its episodes of the distance ratio to nearest frontier.
    pub score: f64,
    /// Validation episodes recorded.
    pub episodes: usize,
    /// True if the policy reached the coverage target in every one of them.
    pub all_reached: bool,
}

/// Every evaluation round of an `eval.csv`, in episode order (columns found by name).
pub fn recorded_rounds(path: &Path) -> Result<Vec<RecordedRound>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (c_ep, c_dist, c_reached, c_nf) = (
        col("episode")?,
        col("distance_cells")?,
        col("reached")?,
        col("nf_distance_cells")?,
    );
    let mut rounds: BTreeMap<u32, EvalRound> = BTreeMap::new();
    for line in lines {
        let cols: Vec<&str> = line.split(',').collect();
        let parsed = (
            cols.get(c_ep).and_then(|v| v.parse::<u32>().ok()),
            cols.get(c_dist).and_then(|v| v.parse::<f64>().ok()),
            cols.get(c_reached).map(|v| *v == "1"),
            cols.get(c_nf).and_then(|v| v.parse::<f64>().ok()),
        );
        let (Some(episode), Some(distance), Some(reached), Some(nf)) = parsed else {
            bail!("{}: malformed row {line:?}", path.display());
        };
        rounds
            .entry(episode)
            .or_default()
            .add(distance, nf, reached);
    }
    Ok(rounds
        .into_iter()
        .map(|(episode, r)| RecordedRound {
            episode,
            score: r.score(),
            episodes: r.episodes,
            all_reached: r.all_reached,
        })
        .collect())
}

/// The best complete evaluation round in an `eval.csv`: the lowest score among the rounds
/// with a row for each of the `n_episodes` validation episodes, all of which reached the
/// target; the earliest on ties, as during the run.
fn best_in_eval_csv(path: &Path, n_episodes: usize) -> Result<Option<BestEval>> {
    let mut best: Option<BestEval> = None;
    for r in recorded_rounds(path)? {
        if r.episodes == n_episodes && r.all_reached && best.is_none_or(|b| r.score < b.score) {
            best = Some(BestEval {
                episode: r.episode,
                score: r.score,
            });
        }
    }
    Ok(best)
}

/// Metrics header (CleanRL-style names; defined in docs/maddpg.md).
const METRICS_HEADER: &str = "episode,map,charts/episodic_return,charts/coverage,charts/distance,ticks,rounds,reached,losses/critic,losses/actor,losses/q_mean,updates,updates_total,charts/ups,replay_transitions,replay_bytes_per_transition,epsilon,weights_version,segments_lost,wall_s";
/// Evaluation header.
const EVAL_HEADER: &str = "episode,eval_map,map,policy,distance_cells,ticks,explored,reached,nf_distance_cells,nf_ticks,nf_reached";

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Keeps the header and the rows whose first column (an episode index) is below `keep`;
/// creates the file with the header if it does not exist.
fn prepare_csv(path: &Path, header: &str, keep: u32) -> Result<std::fs::File> {
    let mut lines = vec![header.to_string()];
    if let Ok(text) = std::fs::read_to_string(path) {
        lines.extend(
            text.lines()
                .skip(1)
                .filter(|l| {
                    l.split(',')
                        .next()
                        .and_then(|e| e.parse::<u32>().ok())
                        .is_some_and(|e| e < keep)
                })
                .map(String::from),
        );
    }
    let mut f =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    for l in &lines {
        writeln!(f, "{l}")?;
    }
    Ok(f)
}

/// The segments of one episode, by (round, robot).
#[derive(Debug, Default)]
struct Assembly {
    steps: BTreeMap<(u32, RobotId), Segment>,
    finals: BTreeMap<RobotId, u32>,
    summary: Option<(EpisodeSummary, Instant)>,
}

impl Assembly {
    /// Files one segment of a team of `n`; a segment of a robot outside the team is
    /// refused (whatever a header says, nothing else is trusted before
    /// [`Assembly::into_record`] and the replay buffer's checks).
    fn file(&mut self, seg: Segment, n: usize) -> Result<(), RobotId> {
        let h = seg.header;
        if h.robot.index() >= n {
            return Err(h.robot);
        }
        if StepEnd::from_u32(h.done).is_some_and(StepEnd::is_final) {
            self.finals.insert(h.robot, h.round);
        }
        self.steps.insert((h.round, h.robot), seg);
        Ok(())
    }

    fn complete(&self, n: usize) -> bool {
        // A robot's rounds 0..=last cannot all be present if there are fewer segments
        // than that: checked first, so a claimed last round of u32::MAX costs nothing.
        self.summary.is_some()
            && self.finals.len() == n
            && self.finals.iter().all(|(&robot, &last)| {
                (last as usize) < self.steps.len()
                    && (0..=last).all(|t| self.steps.contains_key(&(t, robot)))
            })
    }

    /// The joint episode; missing segments are counted and cut the episode short.
    fn into_record(self, episode: u32, n: usize) -> (Option<EpisodeRecord>, u64) {
        let rounds_per_robot: Vec<u32> = RobotId::team(n)
            .map(|r| {
                self.finals
                    .get(&r)
                    .copied()
                    .map_or(0, |l| l.saturating_add(1))
            })
            .collect();
        let expected: u64 = rounds_per_robot.iter().map(|&k| u64::from(k)).sum();
        let present = self.steps.len() as u64;
        let lost = expected.saturating_sub(present);
        let len = rounds_per_robot.iter().copied().min().unwrap_or(0);
        if lost > 0 || len < 2 || rounds_per_robot.iter().any(|&k| k != len) {
            return (None, lost);
        }
        let mut rounds = Vec::with_capacity(len as usize);
        for t in 0..len {
            let mut row = Vec::with_capacity(n);
            for r in RobotId::team(n) {
                let Some(seg) = self.steps.get(&(t, r)) else {
                    return (None, lost + 1);
                };
                let h = seg.header;
                // The header's split is not trusted: a wrong one gives lengths that the
                // replay buffer refuses.
                let fl = (h.frame_len as usize).min(seg.data.len());
                row.push(StepRecord {
                    frame: seg.data[..fl].to_vec(),
                    vector: seg.data[fl..].to_vec(),
                    mask: h.action_mask as u8,
                    action: h.action.min(255) as u8,
                    reward_prev: h.reward,
                    ticks_prev: h.ticks_prev,
                    done: StepEnd::from_u32(h.done) == Some(StepEnd::Terminal),
                });
            }
            rounds.push(row);
        }
        (Some(EpisodeRecord { episode, rounds }), 0)
    }
}

/// What training on one episode did.
struct EpisodeTraining {
    /// Mean losses over the episode's updates.
    stats: UpdateStats,
    /// Updates run.
    updates: u64,
    /// Their rate.
    updates_per_sec: f64,
    /// The episode's return, mean over robots.
    episodic_return: f64,
}

struct Loop {
    ports: Box<dyn TeamLink>,
    maddpg: Maddpg,
    replay: ReplayBuffer,
    state: LoopState,
    plan: TrainPlan,
    n: usize,
    out: PathBuf,
    metrics: std::fs::File,
    eval: std::fs::File,
    assemblies: BTreeMap<u32, Assembly>,
    eval_rounds: BTreeMap<u32, EvalRound>,
    best: Option<BestEval>,
    version: u32,
    started: Instant,
    ended: bool,
}

impl Loop {
    fn publish(&self, episode: u32) -> Result<()> {
        let mut flat = self.maddpg.actor_weights()?;
        let len = flat.len() as u32;
        let mut sets = 1;
        if let Some(ema) = self.maddpg.ema_weights()? {
            flat.extend_from_slice(&ema);
            sets = 2;
        }
        self.ports.publish_weights(
            WeightsHeader {
                version: self.version,
                len,
                layout_hash: layout_hash(self.maddpg.actor_var_map())?,
                sets,
                reserved: 0,
            },
            &flat,
        )?;
        Ok(self.ports.announce_ready(self.version, episode, false)?)
    }

    fn file_segment(&mut self, seg: Segment) {
        let episode = seg.header.episode;
        let filed = self
            .assemblies
            .entry(episode)
            .or_default()
            .file(seg, self.n);
        if let Err(robot) = filed {
            eprintln!(
                "trainer: dropped a segment of episode {episode} from robot {robot}, outside the team of {}",
                self.n
            );
        }
    }

    fn file_summary(&mut self, s: EpisodeSummary) -> Result<()> {
        if s.episode == END_OF_RUN {
            self.ended = true;
            return Ok(());
        }
        if s.mode == EpisodeMode::Eval as u32 {
            let k = s.eval_map as usize;
            let map = self.plan.eval_spec(k).unwrap_or_default().to_string();
            let (nd, nt, nr) = self.plan.eval_reference.get(k).copied().unwrap_or_default();
            writeln!(
                self.eval,
                "{},{k},{map},{},{:.3},{},{:.5},{},{nd:.3},{nt},{}",
                s.episode,
                policy_name(self.maddpg.net()),
                s.distance_cells,
                s.ticks,
                s.explored,
                s.reached,
                u32::from(nr)
            )?;
            self.eval.flush()?;
            return self.score_eval(&s);
        }
        self.assemblies.entry(s.episode).or_default().summary = Some((s, Instant::now()));
        Ok(())
    }

    /// Adds one evaluation episode to its round; when the round is complete and beats the
    /// best so far, saves the evaluated actor as the best checkpoint.
    fn score_eval(&mut self, s: &EpisodeSummary) -> Result<()> {
        let k = s.eval_map as usize;
        let (nf, _, _) = self.plan.eval_reference.get(k).copied().unwrap_or_default();
        let round = self.eval_rounds.entry(s.episode).or_default();
        round.add(
            as_recorded(s.distance_cells),
            as_recorded(nf),
            s.reached != 0,
        );
        if round.episodes < self.plan.eval_episodes() {
            return Ok(());
        }
        let Some(round) = self.eval_rounds.remove(&s.episode) else {
            return Ok(());
        };
        // The server evaluates the weights it waited for after this training episode, and
        // the trainer trains on nothing until the next training episode arrives, so the
        // current actor is the one evaluated.
        if s.weights_version != self.version || !round.all_reached {
            return Ok(());
        }
        let score = round.score();
        if self.best.is_none_or(|b| score < b.score) {
            self.best = Some(BestEval {
                episode: s.episode,
                score,
            });
            self.save_best(s.episode)?;
        }
        Ok(())
    }

    /// Writes the current actor (and trainer state, without replay) to `best/`.
    fn save_best(&self, episodes_done: u32) -> Result<()> {
        self.save_swapped(BEST_DIR, episodes_done, false)
    }

    fn poll(&mut self) -> Result<()> {
        let mut segs = Vec::new();
        let mut sums = Vec::new();
        self.ports.poll(POLL, &mut segs, &mut sums)?;
        for s in segs {
            self.file_segment(s);
        }
        for s in sums {
            self.file_summary(s)?;
        }
        Ok(())
    }

    /// Waits until episode `e` is complete (or its missing segments are given up on).
    fn collect(&mut self, e: u32) -> Result<(Option<EpisodeRecord>, EpisodeSummary)> {
        loop {
            self.poll()?;
            if self.ended {
                bail!("the run ended before episode {e} was played");
            }
            let a = self.assemblies.entry(e).or_default();
            let give_up = a.summary.is_some_and(|(_, t)| t.elapsed() > MISSING_GRACE);
            if a.complete(self.n) || give_up {
                let a = self.assemblies.remove(&e).unwrap_or_default();
                let Some((summary, _)) = a.summary else {
                    bail!("episode {e} has no summary");
                };
                let (record, lost) = a.into_record(e, self.n);
                self.state.segments_lost += lost;
                if record.is_none() {
                    self.state.episodes_dropped += 1;
                }
                return Ok((record, summary));
            }
        }
    }

    fn train_on(&mut self, record: Option<EpisodeRecord>) -> Result<EpisodeTraining> {
        let mut ret = 0.0;
        if let Some(rec) = record {
            let t = rec.rounds.len().saturating_sub(1) as u64;
            ret = rec
                .rounds
                .iter()
                .skip(1)
                .flat_map(|row| row.iter().map(|s| f64::from(s.reward_prev)))
                .sum::<f64>()
                / self.n as f64;
            self.replay
                .push_episode(rec)
                .context("storing an episode in the replay buffer")?;
            self.state.transitions_seen += t;
        }
        let due = self
            .maddpg
            .config()
            .updates_due(self.state.transitions_seen)
            .saturating_sub(self.maddpg.updates());
        let mut mean = UpdateStats::default();
        let t0 = Instant::now();
        for s in self.maddpg.run_updates(&self.replay, due)? {
            mean.critic_loss += s.critic_loss;
            mean.actor_loss += s.actor_loss;
            mean.q_mean += s.q_mean;
        }
        let secs = t0.elapsed().as_secs_f64();
        if due > 0 {
            let k = due as f64;
            mean.critic_loss /= k;
            mean.actor_loss /= k;
            mean.q_mean /= k;
        }
        let ups = if secs > 0.0 { due as f64 / secs } else { 0.0 };
        Ok(EpisodeTraining {
            stats: mean,
            updates: due,
            updates_per_sec: ups,
            episodic_return: ret,
        })
    }

    /// Writes a complete checkpoint (with the replay snapshot and the loop state).
    fn checkpoint(&self, episodes_done: u32) -> Result<()> {
        self.save_swapped(CHECKPOINT_DIR, episodes_done, true)
    }

    /// Writes a checkpoint into a fresh directory and swaps it in for the previous one
    /// named `name`, so an interruption never leaves a mix of two. `full` adds the replay
    /// snapshot and the loop state that resuming needs.
    fn save_swapped(&self, name: &str, episodes_done: u32, full: bool) -> Result<()> {
        let dir = self.out.join(name);
        let tmp = self.out.join(format!("{name}.tmp"));
        let prev = self.out.join(format!("{name}.prev"));
        let _ = std::fs::remove_dir_all(&tmp);
        self.maddpg.save(
            &tmp,
            &CheckpointExtra {
                episode: u64::from(episodes_done),
                command: &self.plan.command,
                replay: full.then_some(&self.replay),
            },
        )?;
        if full {
            let path = tmp.join(LOOP_STATE_FILE);
            std::fs::write(&path, serde_json::to_string_pretty(&self.state)?)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        let _ = std::fs::remove_dir_all(&prev);
        if dir.exists() {
            std::fs::rename(&dir, &prev)
                .with_context(|| format!("moving {} aside", dir.display()))?;
        }
        std::fs::rename(&tmp, &dir).with_context(|| format!("installing {}", dir.display()))?;
        let _ = std::fs::remove_dir_all(&prev);
        Ok(())
    }

    fn progress(&self, done: u32) -> Result<()> {
        let path = self.out.join(PROGRESS_FILE);
        let tmp = self.out.join(format!("{PROGRESS_FILE}.tmp"));
        let v = serde_json::json!({
            "episodes_done": done,
            "episodes": self.plan.episodes,
            "updates": self.maddpg.updates(),
            "transitions_seen": self.state.transitions_seen,
            "segments_lost": self.state.segments_lost,
            "episodes_dropped": self.state.episodes_dropped,
            "replay_bytes_per_transition": self.replay.bytes_per_transition(),
            "wall_s": self.started.elapsed().as_secs_f64(),
        });
        std::fs::write(&tmp, serde_json::to_string_pretty(&v)?)?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
    }
}

fn policy_name(net: &NetConfig) -> &'static str {
    match net.kind {
        robot_agent::actor::LearnedKind::DmeDrl => "dme-drl",
        robot_agent::actor::LearnedKind::Maddpg => "maddpg",
    }
}

/// Runs the trainer process of run `args.run_id`.
pub fn run(args: &TrainerArgs) -> Result<()> {
    let (inputs, joined) = match (&args.connect, &args.out) {
        (Some(connect), Some(out)) => {
            let joined = shared::zlink::Joined::by_hand(
                "a trainer",
                &args.run_id,
                connect,
                args.listen.as_deref(),
                Duration::from_secs(args.join_timeout_s),
            )?;
            (Inputs::fetch(&joined, out)?, Some(joined))
        }
        _ => (Inputs::read(&args.run_id)?, None),
    };
    let Inputs { cfg, plan, net, tc } = inputs;
    let n = cfg.robots as usize;
    let (maddpg, replay, state) = match &plan.resume {
        Some(ckpt) => {
            let ckpt = PathBuf::from(ckpt);
            let r = Maddpg::load(&ckpt)?;
            let meta = read_meta(&ckpt)?;
            if u64::from(plan.start_episode) != meta.episode {
                bail!(
                    "resume plan starts at episode {} but the checkpoint holds {}",
                    plan.start_episode,
                    meta.episode
                );
            }
            let replay = r
                .replay
                .context("the checkpoint has no replay snapshot; cannot resume bit for bit")?;
            let state: LoopState = read_json(&ckpt.join(LOOP_STATE_FILE))?;
            (r.maddpg, replay, state)
        }
        None => {
            let m = Maddpg::new(net, n, tc.clone())?;
            let replay = ReplayBuffer::new(ReplaySpec::new(&net, n), tc.replay_capacity);
            (m, replay, LoopState::default())
        }
    };
    let out = PathBuf::from(&plan.out_dir);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let metrics = prepare_csv(&out.join(METRICS_FILE), METRICS_HEADER, plan.start_episode)?;
    let eval = prepare_csv(&out.join(EVAL_FILE), EVAL_HEADER, plan.start_episode + 1)?;
    // A resumed run continues the selection from the rounds evaluated before its start.
    let best = best_in_eval_csv(&out.join(EVAL_FILE), plan.eval_episodes())?;
    // Room for the online actor and, with a moving average, its copy.
    let n_params = maddpg.actor_weights()?.len()
        * if maddpg.ema_weights()?.is_some() {
            2
        } else {
            1
        };
    let ports: Box<dyn TeamLink> = match joined {
        Some(joined) => Box::new(crate::zlink::ZenohTeam::open(joined, n, cfg.max_rounds)?),
        None => crate::transports::open(&args.run_id, &cfg, n_params, ROBOTS_TIMEOUT)?,
    };
    let mut lp = Loop {
        ports,
        maddpg,
        replay,
        state,
        n,
        out,
        metrics,
        eval,
        assemblies: BTreeMap::new(),
        eval_rounds: BTreeMap::new(),
        best,
        version: plan.start_episode + 1,
        started: Instant::now(),
        ended: false,
        plan,
    };
    lp.publish(lp.plan.start_episode)?;
    for e in lp.plan.start_episode..lp.plan.episodes {
        let (record, summary) = lp.collect(e)?;
        let EpisodeTraining {
            stats,
            updates: due,
            updates_per_sec: ups,
            episodic_return: ret,
        } = lp.train_on(record)?;
        lp.version += 1;
        let done = e + 1;
        let (map, _) = lp.plan.train_maps.spec_for(cfg.seed, e);
        writeln!(
            lp.metrics,
            "{e},{map},{ret:.6},{:.5},{:.3},{},{},{},{:.6},{:.6},{:.6},{due},{},{ups:.2},{},{:.1},{:.4},{},{},{:.2}",
            summary.explored,
            summary.distance_cells,
            summary.ticks,
            summary.rounds,
            summary.reached,
            stats.critic_loss,
            stats.actor_loss,
            stats.q_mean,
            lp.maddpg.updates(),
            lp.replay.len(),
            lp.replay.bytes_per_transition(),
            lp.plan.epsilon(e),
            summary.weights_version,
            lp.state.segments_lost,
            lp.started.elapsed().as_secs_f64(),
        )?;
        lp.metrics.flush()?;
        if done % lp.plan.checkpoint_every == 0 || done == lp.plan.episodes {
            lp.checkpoint(done)?;
        }
        lp.progress(done)?;
        lp.publish(done)?;
    }
    while !lp.ended {
        lp.poll()?;
    }
    Ok(())
}

#[cfg(test)]
mod fuzz_tests;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_round_is_complete_fully_reached_lowest_ratio_and_earliest_on_ties() {
        let dir = std::env::temp_dir().join(format!("dme-best-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join(EVAL_FILE);
        // Validation episode 0 has nf distance 10, episode 1 nf distance 40.
        let row = |e: u32, k: u32, d: f64, reached: u32| {
            let nf = if k == 0 { 10.0 } else { 40.0 };
            format!("{e},{k},gen:office:seed={k},dme-drl,{d:.3},100,0.95,{reached},{nf:.3},1,1\n")
        };
        let mut text = format!("{EVAL_HEADER}\n");
        for r in [
            // Ratios 1 and 0.5: score sqrt(0.5).
            row(2, 0, 10.0, 1),
            row(2, 1, 20.0, 1),
            // Better, but one episode was not explored to the target.
            row(4, 0, 5.0, 1),
            row(4, 1, 5.0, 0),
            // Better, but incomplete (the run stopped mid-round).
            row(6, 0, 1.0, 1),
            // Ratios 2 and 0.25: as good as episode 2; the earlier one stays.
            row(8, 0, 20.0, 1),
            row(8, 1, 10.0, 1),
            // Ratios 0.5 and 0.95: the best score although its total distance (43) is
            // longer than episode 2's (30): large maps do not outweigh small ones.
            row(12, 0, 5.0, 1),
            row(12, 1, 38.0, 1),
        ] {
            text.push_str(&r);
        }
        std::fs::write(&path, text).expect("write");
        let best = best_in_eval_csv(&path, 2)
            .expect("parses")
            .expect("a best round");
        assert_eq!(best.episode, 12);
        assert!((best.score - (0.5f64 * 0.95).sqrt()).abs() < 1e-12);
        let without_12: String = std::fs::read_to_string(&path)
            .expect("read")
            .lines()
            .filter(|l| !l.starts_with("12,"))
            .map(|l| format!("{l}\n"))
            .collect();
        std::fs::write(&path, without_12).expect("write");
        let best = best_in_eval_csv(&path, 2)
            .expect("parses")
            .expect("a best round");
        assert_eq!(best.episode, 2, "ties keep the earliest round");
        std::fs::write(&path, format!("{EVAL_HEADER}\n2,0,x\n")).expect("write");
        assert!(
            best_in_eval_csv(&path, 2).is_err(),
            "a malformed row is an error"
        );
        std::fs::write(&path, "episode,distance_cells\n").expect("write");
        let err = best_in_eval_csv(&path, 2).expect_err("a missing column is an error");
        assert!(format!("{err:#}").contains("no column reached"), "{err:#}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
