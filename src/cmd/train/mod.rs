//! `dme train`: train DME-DRL (or the raw-MADDPG baseline) with the world server, one robot
//! process per robot and the trainer process, all over iceoryx2.

mod compare;

use crate::launch::{self, Run, RunEnd};
use crate::loopback::run_in_process;
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use robot_agent::actor::{LearnedKind, NetConfig};
use shared::config::{
    CommModel, DEFAULT_D1, DEFAULT_D2, EVAL_EPISODE_BASE, MAX_EVAL_MAPS, MapDistribution, Novelty,
    PolicyKind, RunConfig, RunMode, Schedule, TrainPlan, VALIDATION_SEED_BASE,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use trainer::config::TrainConfig;

/// Training episodes when `--episodes` is not given.
pub const DEFAULT_EPISODES: u32 = 2000;

/// DME-DRL ablations: one part of the network or observation removed.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Ablation {
    /// The full network.
    None,
    /// No map frames: no CNN and no GRU; an MLP over the aux vector.
    NoCnn,
    /// One frame (K = 1): the recurrent layer sees no history.
    NoGru,
    /// Frames without the teammate channel.
    NoMates,
}

impl Ablation {
    /// Applies the ablation to the DME-DRL network `net`.
    pub fn apply(self, net: &mut NetConfig) {
        match self {
            Self::None => {}
            Self::NoCnn => net.map = false,
            Self::NoGru => net.obs.frames = 1,
            Self::NoMates => net.obs.mates_channel = false,
        }
    }
}

/// The schedules `dme train` accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrainSchedule {
    /// The paper's Algorithm 1: all robots decide together; one round is one RL timestep.
    Rounds,
}

/// Arguments of `dme train`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Learned policy to train.
    #[arg(long, value_parser = crate::choice_arg::choice::<LearnedKind>(), default_value_t = LearnedKind::DmeDrl)]
    pub policy: LearnedKind,
    /// Robots in the team (one process each).
    #[arg(long, default_value_t = 3)]
    pub robots: u32,
    /// Training episodes (M; the paper used 6000) [default: 2000]. With --resume: the new
    /// total, to extend a finished run.
    #[arg(long)]
    pub episodes: Option<u32>,
    /// Training map distribution:
    /// `FAMILY[,FAMILY...]:LO-HI[:size=WxH|:size=LO-HI][:resolution=R|:resolution=LO-HI][:realism=F]`.
    /// Generated floor plans of those families with map seeds LO..=HI (below 1000000:
    /// evaluation seeds are 1000000 and up, disjoint and fixed). Per episode, `size=LO-HI`
    /// draws each side from LO..=HI cells (100..=1000), `resolution=LO-HI` the metres per
    /// cell (0.02..=0.2), and `realism=F` each realism knob (clutter, ragged, pillars,
    /// corridors, outline; see `dme maps list`) from 0..=F. Example:
    /// `office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1`.
    #[arg(long, default_value = "office,house:1-100000")]
    pub maps: String,
    /// Communication model during training.
    #[arg(long, value_parser = crate::choice_arg::choice::<CommModel>(), default_value_t = CommModel::Lc)]
    pub comm: CommModel,
    /// D1, the map-exchange radius, in cells.
    #[arg(long, default_value_t = DEFAULT_D1)]
    pub d1: f64,
    /// D2, the position radius, in cells.
    #[arg(long, default_value_t = DEFAULT_D2)]
    pub d2: f64,
    /// Decision schedule; training uses the paper's rounds (Algorithm 1, the only choice).
    #[arg(long, value_enum, default_value_t = TrainSchedule::Rounds)]
    pub schedule: TrainSchedule,
    /// Rounds per episode (T; paper 50).
    #[arg(long, default_value_t = 50)]
    pub max_rounds: u32,
    /// Seed of the run: maps, start poses, weights, noise, minibatches.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory: metrics.csv, eval.csv, curve.png, checkpoint/ (the latest, to
    /// resume from), best/ (the best evaluation's actor) (default
    /// `runs/train__POLICY__SEED__UNIXTIME`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Resume from the output directory of an earlier run (continues bit for bit from its
    /// latest checkpoint, with the configuration it was started with).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Evaluate greedily on the validation maps every this many episodes (0: never), against
    /// nearest frontier on the same maps (eval.csv); the best evaluation's actor is kept in
    /// best/.
    #[arg(long, default_value_t = 100)]
    pub eval_every: u32,
    /// Number of validation maps: generated floor plans spanning the training distribution
    /// (families, sizes, resolutions, realism) with seeds 1900000 and up, disjoint from
    /// training, from `dme eval`'s held-out maps and from `dme eval --suite validation`
    /// (at most 10000).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=i64::from(MAX_EVAL_MAPS)))]
    pub eval_maps: u32,
    /// Start configurations per validation map (each a different set of start poses).
    #[arg(long, default_value_t = 3)]
    pub eval_starts: u32,
    /// Round limit of a validation episode (training episodes keep --max-rounds): large
    /// enough that every method finishes on the largest maps.
    #[arg(long, default_value_t = 1000)]
    pub eval_max_rounds: u32,
    /// Write a checkpoint every this many episodes (and always at the end).
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u32,
    /// Discount factor gamma (paper 0.95).
    #[arg(long, default_value_t = TrainConfig::default().gamma)]
    pub gamma: f64,
    /// Ticks per discount step: a transition whose joint action lasted T ticks is
    /// discounted by gamma^(T / this) (semi-MDP discounting of the macro-actions; 0: one
    /// discount per round, the paper's, under which long trips cost no time).
    #[arg(long, default_value_t = TrainConfig::default().discount_ticks)]
    pub discount_ticks: f64,
    /// Soft-update weight tau (paper 0.01).
    #[arg(long, default_value_t = TrainConfig::default().tau)]
    pub tau: f64,
    /// Actor learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr_actor)]
    pub lr_actor: f64,
    /// Critic learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr_critic)]
    pub lr_critic: f64,
    /// Minibatch size (joint transitions; all robots share the indices).
    #[arg(long, default_value_t = TrainConfig::default().batch_size)]
    pub batch: usize,
    /// MADDPG updates per round played (the paper updates every round: 1).
    #[arg(long, default_value_t = TrainConfig::default().updates_per_round)]
    pub updates_per_round: f64,
    /// Actor gradient estimator: expected-q (exact expected Q over the 8 sectors, the
    /// default; see docs/maddpg.md) or gumbel-st (straight-through Gumbel-softmax, the
    /// paper's MADDPG recipe).
    #[arg(long, value_enum, default_value_t = TrainConfig::default().actor_gradient)]
    pub actor_gradient: trainer::config::ActorGradient,
    /// Decay of an exponential moving average of the actor's weights (Polyak averaging,
    /// updated after every update); when positive, validation episodes and best/ use the
    /// average instead of the online actor (0: off; 0.995 averages over ~200 updates).
    #[arg(long, default_value_t = TrainConfig::default().ema_decay)]
    pub ema: f64,
    /// Start the weights that read the map branch (the actor head's GRU columns, the
    /// critic's frame-embedding columns) at zero, so that DME-DRL starts as the no-cnn
    /// network and the map's contribution grows only where the gradient asks for it.
    #[arg(long)]
    pub zero_map_init: bool,
    /// The critic reads the aux vectors and actions only, not the frames (the actor still
    /// reads them; DME-DRL only).
    #[arg(long)]
    pub critic_without_map: bool,
    /// Replay capacity in transitions.
    #[arg(long, default_value_t = TrainConfig::default().replay_capacity)]
    pub replay: usize,
    /// Transitions collected before the first update.
    #[arg(long, default_value_t = TrainConfig::default().warmup_transitions)]
    pub warmup: usize,
    /// Reward weight per newly sensed cell, w1 (paper 2e-4).
    #[arg(long, default_value_t = shared::config::DEFAULT_REWARD_AREA)]
    pub w1: f64,
    /// Which newly sensed cells the w1 term counts: `own` (new to the robot's belief, the
    /// paper's reward) or `team` (sensed by this robot before any teammate, from the world
    /// server's ground truth; a training signal only, no policy observes it).
    #[arg(long, value_parser = crate::choice_arg::choice::<Novelty>(), default_value_t = Novelty::Own)]
    pub reward_novelty: Novelty,
    /// Reward weight per cell walked, w2 (paper -1e-3).
    #[arg(long, default_value_t = shared::config::DEFAULT_REWARD_DISTANCE, allow_hyphen_values = true)]
    pub w2: f64,
    /// Probability of a random valid sector at the first episode.
    #[arg(long, default_value_t = 0.3)]
    pub epsilon_start: f64,
    /// Probability of a random valid sector after the decay.
    #[arg(long, default_value_t = 0.05)]
    pub epsilon_end: f64,
    /// Episodes over which epsilon decays linearly.
    #[arg(long, default_value_t = 1000)]
    pub epsilon_decay: u32,
    /// Side S of the downsampled map the actor sees (multiple of 8).
    #[arg(long, default_value_t = NetConfig::new(LearnedKind::DmeDrl).obs.size)]
    pub obs_size: usize,
    /// Frames K the recurrent layer reads.
    #[arg(long, default_value_t = NetConfig::new(LearnedKind::DmeDrl).obs.frames)]
    pub frames: usize,
    /// Hidden width of the actor's GRU and heads.
    #[arg(long, default_value_t = NetConfig::new(LearnedKind::DmeDrl).hidden)]
    pub hidden: usize,
    /// Side of the egocentric local view in cells (a multiple of --obs-size; 0: the global
    /// view only, as in the paper).
    #[arg(long, default_value_t = NetConfig::new(LearnedKind::DmeDrl).obs.local_window)]
    pub local_window: usize,
    /// Weight of a fixed nearest-frontier prior added to the actor's logits (on the sector
    /// of the nearest reachable frontier), so that an untrained actor acts like nearest
    /// frontier and training learns a residual (0: off, the paper's actor).
    #[arg(long, default_value_t = 0.0)]
    pub nf_prior: f32,
    /// Train an ablation of DME-DRL: no-cnn (no map input: the actor is an MLP over the
    /// aux vector), no-gru (one frame, K = 1), no-mates (frames without the teammate
    /// channel).
    #[arg(long, value_enum, default_value_t = Ablation::None)]
    pub ablation: Ablation,
    /// Transport: iceoryx2 or zenoh (the trainer and every robot over TCP; robots may
    /// join from other hosts). With --resume, the run continues on the transport given
    /// here. Same results either way.
    #[command(flatten)]
    pub net_args: crate::transport_args::TransportArgs,
    /// Zenoh, with --listen: start no trainer here; it joins from its host with the
    /// printed `dme trainer --connect ...` command and writes the outputs there (not with
    /// --resume).
    #[arg(long)]
    pub remote_trainer: bool,
    /// Run id (selects the iceoryx2 prefix); defaults to a fresh unique id.
    #[arg(long)]
    pub run_id: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Live view and recording of evaluation episodes with Rerun (training episodes are
    /// not logged).
    #[command(flatten)]
    pub rerun: crate::recording::RecordArgs,
    /// With a Rerun flag: log every this many-th evaluation (each of its validation
    /// episodes is one recording).
    #[arg(long, value_name = "N", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub rerun_evals: u32,
    /// Only redraw `curve.png` of the finished run in this directory.
    #[arg(long, hide = true)]
    pub replot: Option<PathBuf>,
    /// Only draw the validation curves of these training output directories into one
    /// figure (seeds, ablations), written to --png; each is labelled with its directory
    /// name.
    #[arg(long, num_args = 1.., value_name = "DIR")]
    pub compare: Vec<PathBuf>,
    /// Output of --compare.
    #[arg(long, default_value = "runs/compare.png")]
    pub png: PathBuf,
}

/// The training curve figure written beside the metrics.
pub const CURVE_FILE: &str = "curve.png";

/// Draws `curve.png` from a run directory's metrics.csv and eval.csv.
pub fn write_curve(dir: &Path) -> Result<PathBuf> {
    let setup: TrainSetup = serde_json::from_str(
        &std::fs::read_to_string(dir.join(RUN_FILE))
            .with_context(|| format!("reading {}", dir.join(RUN_FILE).display()))?,
    )?;
    let metrics = std::fs::read_to_string(dir.join(METRICS_FILE))
        .with_context(|| format!("reading {}", dir.join(METRICS_FILE).display()))?;
    let returns = metrics
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Some((c.first()?.parse().ok()?, c.get(2)?.parse().ok()?))
        })
        .collect();
    let eval = if dir.join(EVAL_FILE).exists() {
        compare::validation_curve(dir)?
    } else {
        Vec::new()
    };
    let curve = crate::plot::TrainingCurve {
        policy: setup.run.policy,
        returns,
        eval,
        nf_reference: Some(1.0),
    };
    let path = dir.join(CURVE_FILE);
    crate::plot::training_figure(
        &curve,
        &format!(
            "Training {} ({} robots, {} episodes, seed {})",
            setup.run.policy.name(),
            setup.run.robots,
            setup.plan.episodes,
            setup.run.seed
        ),
        &path,
    )?;
    Ok(path)
}

/// Files of a training output directory, as the trainer process writes them.
pub use trainer::process::{BEST_DIR, CHECKPOINT_DIR, EVAL_FILE, METRICS_FILE, PROGRESS_FILE};
/// The configuration of the run, to resume it.
pub const RUN_FILE: &str = shared::rundir::TRAIN_SETUP_FILE;

/// Everything needed to (re)start a training run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TrainSetup {
    /// The base run configuration.
    pub run: RunConfig,
    /// The plan.
    pub plan: TrainPlan,
    /// Trainer hyperparameters.
    pub train: TrainConfig,
    /// Network sizes.
    pub net: NetConfig,
}

/// Parses a `--maps` distribution (see [`MapDistribution::parse`]).
pub fn parse_maps(s: &str) -> Result<MapDistribution> {
    MapDistribution::parse(s).with_context(|| format!("--maps {s:?}"))
}

/// The validation map specs: `n` maps spanning the training distribution (its families,
/// sizes, resolutions and realism) with seeds from [`VALIDATION_SEED_BASE`] (never drawn in
/// training, never reported by `dme eval`).
pub fn eval_specs(dist: &MapDistribution, n: u32) -> Vec<String> {
    dist.validation_specs(VALIDATION_SEED_BASE, n)
}

/// The nearest-frontier baseline on each validation episode (map `j / starts`, start
/// configuration `EVAL_EPISODE_BASE + j`), with the validation's start poses and limits.
pub fn eval_reference(
    run: &RunConfig,
    specs: &[String],
    starts: u32,
) -> Result<Vec<(f64, u64, bool)>> {
    let starts = starts.max(1) as usize;
    (0..specs.len() * starts)
        .map(|j| {
            let cfg = RunConfig {
                map: specs[j / starts].clone(),
                policy: PolicyKind::Nf,
                mode: RunMode::Explore,
                episode: EVAL_EPISODE_BASE + j as u32,
                ..run.clone()
            };
            let (out, _) = run_in_process(&cfg)?;
            Ok((
                out.result.distance_cells,
                out.result.ticks,
                out.result.reached_95,
            ))
        })
        .collect()
}

fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

impl TrainArgs {
    fn setup(&self, out: &Path) -> Result<TrainSetup> {
        let TrainSchedule::Rounds = self.schedule;
        let dist = parse_maps(&self.maps)?;
        let mut run = RunConfig {
            map: dist.spec_for(self.seed, 0).0,
            robots: self.robots,
            policy: self.policy.policy(),
            comm: self.comm,
            d1: self.d1,
            d2: self.d2,
            schedule: Schedule::Rounds,
            seed: self.seed,
            max_rounds: self.max_rounds,
            mode: RunMode::Train,
            reward_area: self.w1,
            reward_novelty: self.reward_novelty,
            reward_distance: self.w2,
            ..RunConfig::default()
        };
        self.net_args.apply(&mut run);
        run.validate()?;
        let kind = self.policy;
        let mut net = NetConfig::new(kind);
        net.obs.size = self.obs_size;
        net.obs.frames = self.frames;
        net.obs.local_window = self.local_window;
        net.hidden = self.hidden;
        if !(self.nf_prior.is_finite() && self.nf_prior >= 0.0) {
            bail!(
                "--nf-prior must be a finite number >= 0, not {}",
                self.nf_prior
            );
        }
        net.nf_prior = self.nf_prior;
        if self.ablation != Ablation::None {
            if kind != LearnedKind::DmeDrl {
                bail!("--ablation applies to --policy dme-drl only");
            }
            self.ablation.apply(&mut net);
        }
        net.obs
            .validate()
            .context("--obs-size, --frames and --local-window")?;
        let train = TrainConfig {
            seed: self.seed,
            gamma: self.gamma,
            tau: self.tau,
            lr_actor: self.lr_actor,
            lr_critic: self.lr_critic,
            batch_size: self.batch,
            updates_per_round: self.updates_per_round,
            replay_capacity: self.replay,
            warmup_transitions: self.warmup,
            actor_gradient: self.actor_gradient,
            ema_decay: self.ema,
            discount_ticks: self.discount_ticks,
            zero_map_init: self.zero_map_init,
            critic_reads_map: !self.critic_without_map,
            ..TrainConfig::default()
        };
        train.validate()?;
        let eval_maps = eval_specs(&dist, self.eval_maps);
        let eval_starts = self.eval_starts.max(1);
        eprintln!(
            "dme train: computing the nearest-frontier baseline on {} validation maps x {eval_starts} starts",
            eval_maps.len()
        );
        let eval_run = RunConfig {
            max_rounds: self.eval_max_rounds,
            ..run.clone()
        };
        let eval_reference = eval_reference(&eval_run, &eval_maps, eval_starts)?;
        let plan = TrainPlan {
            episodes: self.episodes.unwrap_or(DEFAULT_EPISODES),
            start_episode: 0,
            train_maps: dist,
            eval_every: self.eval_every,
            eval_maps,
            eval_starts,
            eval_max_rounds: self.eval_max_rounds,
            eval_reference,
            epsilon_start: self.epsilon_start,
            epsilon_end: self.epsilon_end,
            epsilon_decay_episodes: self.epsilon_decay,
            out_dir: out.to_string_lossy().into_owned(),
            checkpoint_every: self.checkpoint_every.max(1),
            resume: None,
            command: command_line(),
            remote_trainer: false,
        };
        Ok(TrainSetup {
            run,
            plan,
            train,
            net,
        })
    }
}

fn read_progress(out: &Path) -> Option<(u32, u32)> {
    let text = std::fs::read_to_string(out.join(PROGRESS_FILE)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some((
        v.get("episodes_done")?.as_u64()? as u32,
        v.get("episodes")?.as_u64()? as u32,
    ))
}

/// Starts the processes of a training run described by `setup` and supervises them with a
/// progress bar.
pub fn run_training(
    setup: &TrainSetup,
    run_id: Option<&str>,
    quiet: bool,
    recording: Option<&viz::VizConfig>,
    trainer_at: launch::TrainerAt,
) -> Result<()> {
    let out = PathBuf::from(&setup.plan.out_dir);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let run_id = match run_id {
        Some(id) => {
            launch::check_run_id(id)?;
            id.to_string()
        }
        None => launch::new_run_id(),
    };
    launch::install_interrupt_handler()?;
    std::fs::write(out.join(RUN_FILE), serde_json::to_string_pretty(setup)?)
        .with_context(|| format!("writing {}", out.join(RUN_FILE).display()))?;
    let extra_files = |dir: &Path| -> Result<()> {
        std::fs::write(
            dir.join(robot_agent::NET_FILE),
            serde_json::to_string(&setup.net)?,
        )?;
        std::fs::write(
            dir.join(trainer::TRAIN_FILE),
            serde_json::to_string(&setup.train)?,
        )?;
        let plan = TrainPlan {
            remote_trainer: trainer_at == launch::TrainerAt::Remote,
            ..setup.plan.clone()
        };
        plan.write(&dir.join(shared::rundir::PLAN_FILE).to_string_lossy())?;
        if let Some(v) = recording {
            v.write_into(dir)?;
        }
        Ok(())
    };
    let mut run = Run::start_with(&run_id, &setup.run, trainer_at, extra_files)?;
    let total = setup.plan.episodes;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(u64::from(total))
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} episode {pos}/{len} [{elapsed_precise} < {eta_precise}] {wide_bar} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(setup.plan.start_episode));
    bar.reset_eta();
    let mut last_poll = Instant::now();
    let end = run.supervise_with(|| {
        if last_poll.elapsed() > Duration::from_millis(250) {
            last_poll = Instant::now();
            if let Some((done, _)) = read_progress(&out) {
                bar.set_position(u64::from(done));
            }
        }
    });
    bar.finish_and_clear();
    run.cleanup();
    match end? {
        RunEnd::Interrupted => {
            if trainer::checkpoint::read_meta(&latest_checkpoint(&out)).is_ok() {
                bail!(
                    "interrupted; all processes of run {run_id} were stopped; resume with --resume {} (from its last checkpoint, written every --checkpoint-every episodes)",
                    out.display()
                )
            }
            bail!(
                "interrupted before the first checkpoint (written every --checkpoint-every episodes); all processes of run {run_id} were stopped; nothing to resume: run the command again"
            )
        }
        RunEnd::Finished => Ok(()),
    }
}

/// `dme train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    if !args.compare.is_empty() {
        return compare::compare(&args.compare, &args.png);
    }
    if let Some(dir) = &args.replot {
        let path = write_curve(dir)?;
        println!("wrote {}", path.display());
        return Ok(());
    }
    let trainer_at = if args.remote_trainer {
        if args.resume.is_some() {
            bail!("--remote-trainer: a run cannot be resumed with its trainer on another host");
        }
        if args.net_args.listen.is_none() {
            bail!(
                "--remote-trainer needs --transport zenoh and --listen tcp/ADDR:PORT, an endpoint the trainer's host can reach"
            );
        }
        launch::TrainerAt::Remote
    } else {
        launch::TrainerAt::Here
    };
    let recording = args.rerun.start(
        &format!("train-{}", crate::launch::new_run_id()),
        args.rerun_evals,
    )?;
    let setup = if let Some(dir) = &args.resume {
        let mut setup = resume_setup(dir, args.episodes)?;
        args.net_args.apply(&mut setup.run);
        setup.run.validate()?;
        setup
    } else {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let out = match &args.out {
            Some(out) => out.clone(),
            None => crate::launch::fresh_dir(&format!(
                "runs/train__{}__{}__{unix}",
                args.policy.policy().name(),
                args.seed
            ))?,
        };
        args.setup(&out)?
    };
    let t0 = Instant::now();
    let trained = run_training(
        &setup,
        args.run_id.as_deref(),
        args.quiet || args.remote_trainer,
        recording.as_ref().map(|r| &r.cfg),
        trainer_at,
    );
    let recorded = recording.map_or(Ok(()), crate::recording::Recording::finish);
    trained.and(recorded)?;
    if args.remote_trainer {
        eprintln!(
            "dme train: {} episodes played in {:.1} min; the trainer wrote metrics, evaluations and checkpoints on its host (its --out)",
            setup.plan.episodes,
            t0.elapsed().as_secs_f64() / 60.0
        );
        return Ok(());
    }
    write_curve(Path::new(&setup.plan.out_dir))?;
    print_summary(&setup, t0.elapsed())
}

/// The latest checkpoint directory of the training run in `dir`: `checkpoint/`, or
/// `checkpoint.prev/` when an interruption came while a new checkpoint was being swapped in
/// (it may hold none yet).
fn latest_checkpoint(dir: &Path) -> PathBuf {
    let ckpt = dir.join(CHECKPOINT_DIR);
    if ckpt.exists() {
        ckpt
    } else {
        dir.join(format!("{CHECKPOINT_DIR}.prev"))
    }
}

/// The setup of the run in `dir`, advanced to continue after its latest checkpoint;
/// `episodes` replaces the total (to extend a finished run).
pub fn resume_setup(dir: &Path, episodes: Option<u32>) -> Result<TrainSetup> {
    let path = dir.join(RUN_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--resume {}: reading {}", dir.display(), path.display()))?;
    let mut setup: TrainSetup =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if let Some(total) = episodes {
        setup.plan.episodes = total;
    }
    let ckpt = latest_checkpoint(dir);
    let meta = trainer::checkpoint::read_meta(&ckpt)
        .with_context(|| format!("--resume {}: no checkpoint", dir.display()))?;
    if meta.episode >= u64::from(setup.plan.episodes) {
        bail!(
            "--resume {}: the run already finished its {} episodes",
            dir.display(),
            setup.plan.episodes
        );
    }
    setup.plan.start_episode = meta.episode as u32;
    setup.plan.resume = Some(ckpt.to_string_lossy().into_owned());
    setup.plan.out_dir = dir.to_string_lossy().into_owned();
    Ok(setup)
}

fn print_summary(setup: &TrainSetup, wall: Duration) -> Result<()> {
    let out = Path::new(&setup.plan.out_dir);
    println!(
        "dme train: {} episodes of {} with {} robots in {:.1} min",
        setup.plan.episodes - setup.plan.start_episode,
        setup.run.policy.name(),
        setup.run.robots,
        wall.as_secs_f64() / 60.0
    );
    println!("  metrics      {}", out.join(METRICS_FILE).display());
    println!("  evaluations  {}", out.join(EVAL_FILE).display());
    println!("  curve        {}", out.join(CURVE_FILE).display());
    println!(
        "  checkpoint   {} (latest; use: dme explore --policy {} --checkpoint {})",
        out.join(CHECKPOINT_DIR).display(),
        setup.run.policy.name(),
        out.join(CHECKPOINT_DIR).display()
    );
    let best = out.join(BEST_DIR);
    match trainer::checkpoint::read_meta(&best) {
        Ok(meta) => println!(
            "  best         {} (the actor after episode {}: the lowest validation distance relative to nf)",
            best.display(),
            meta.episode
        ),
        Err(_) => println!(
            "  best         none (no evaluation round explored every validation episode to the target)"
        ),
    }
    Ok(())
}
