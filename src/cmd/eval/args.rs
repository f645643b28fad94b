//! The command line of `dme eval`: its flags, the default method sets and the plan text
//! shown after the flags in `--help`.

use super::Suite;
use shared::config::{PolicyKind, Schedule};
use std::path::PathBuf;

/// The policies evaluated by default: the paper's four methods, then two more baselines.
pub(super) const DEFAULT_POLICIES: [PolicyKind; 6] = [
    PolicyKind::DmeDrl,
    PolicyKind::Maddpg,
    PolicyKind::Rf,
    PolicyKind::Nf,
    PolicyKind::Utility,
    PolicyKind::NfSector,
];
/// The policies of the communication experiment by default.
const DEFAULT_COMM_POLICIES: [PolicyKind; 2] = [PolicyKind::DmeDrl, PolicyKind::Nf];

/// Arguments of `dme eval`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_long_help = PLAN_HELP)]
pub struct EvalArgs {
    /// The experiment suite.
    #[arg(long, value_enum, default_value_t = Suite::Paper)]
    pub suite: Suite,
    /// Output directory: episodes.csv, distance.md, time.md, comm.md, scaling.md,
    /// fig_distance.png, fig_scaling.png, eval.json, report.md. Rerunning the same command
    /// with the same directory resumes: episodes already in episodes.csv are not run again.
    #[arg(long)]
    pub out: PathBuf,
    /// Small plan for CI and demos (a few minutes on 2 cores): 2 held-out maps x 2 start
    /// configurations for distance and time (the same episodes), 1 other map for the
    /// communication experiment, 1 map with 1 and 3 robots for scaling; see below.
    #[arg(long)]
    pub quick: bool,
    /// Seed of every episode; start configuration r of each map is the run with
    /// (seed, episode r), the same start poses for every method.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Episodes at once, each its own process group (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Extra maps evaluated in every experiment besides the generated held-out ones, ids 0,
    /// 1, ... in the tables: map specs (ROS .yaml, HouseExpo .json, gen:...), comma-separated
    /// or repeated, e.g. `maps/ros/intel_lab.yaml`.
    #[arg(long, value_delimiter = ',')]
    pub maps: Vec<String>,
    /// Methods of experiments 1, 2 and 4 (distance, time, scaling), comma-separated.
    /// Learned ones without a checkpoint are skipped.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = DEFAULT_POLICIES)]
    pub policies: Vec<PolicyKind>,
    /// Methods of experiment 3 (NC / CC / LC), comma-separated; the paper evaluates DME-DRL,
    /// and nf gives a reference that needs no checkpoint.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = DEFAULT_COMM_POLICIES)]
    pub comm_policies: Vec<PolicyKind>,
    /// DME-DRL checkpoint directory (default: the shipped one in assets/checkpoints/dme-drl,
    /// skipped if absent; a directory given here must hold actor weights).
    #[arg(long, value_name = "DIR")]
    pub checkpoint_dme_drl: Option<PathBuf>,
    /// Raw-MADDPG checkpoint directory (default: the shipped one in
    /// assets/checkpoints/maddpg, skipped if absent; a directory given here must hold actor
    /// weights).
    #[arg(long, value_name = "DIR")]
    pub checkpoint_maddpg: Option<PathBuf>,
    /// Decision schedule: rounds (the paper's Algorithm 1) or async.
    #[arg(long, value_enum, default_value_t = Schedule::Rounds)]
    pub schedule: Schedule,
    /// Robots in experiments 1 to 3 (experiment 4 varies it).
    #[arg(long, default_value_t = 3)]
    pub robots: u32,
    /// Round limit of an episode (rounds schedule).
    #[arg(long, default_value_t = 100)]
    pub max_rounds: u32,
    /// Tick limit of an episode.
    #[arg(long, default_value_t = 20_000)]
    pub max_ticks: u64,
    /// Start configurations per map (default 10, or 2 with --quick).
    #[arg(long)]
    pub starts: Option<u32>,
    /// Keep every episode's result.json under DIR/episodes/ (by default each episode's
    /// directory is deleted once its row is in episodes.csv).
    #[arg(long)]
    pub keep_episodes: bool,
}

/// The exact plans, shown after the flags in `dme eval --help`.
const PLAN_HELP: &str = "\
Plans (P = available methods of --policies, C = of --comm-policies, E = number of --maps
entries; held-out map k is gen:office:seed=1000000+k for even k, gen:house:seed=1000000+k for
odd k; training only uses seeds below 1000000):

  full     1. distance: E + 10 maps (k = 0..9) x 10 starts x P methods, 3 robots, LC full
           2. time:     E + 20 maps (k = 0..19) x 10 starts x P methods (maps 0..9 reuse 1.)
           3. comm:     E + 10 other maps (k = 20..29) x 10 starts x C methods x
                        {NC, CC full, CC delta, LC full, LC delta}
           4. scaling:  E + 10 maps (k = 0..9) x 10 starts x P methods x 1..6 robots
                        (3 robots reuse 1.)
           Without --maps and checkpoints (P = 4, C = 1): 3300 episodes, 4100 rows;
           with both checkpoints (P = 6, C = 2): 5200 episodes, 6400 rows.

  --quick  1. distance: E + 2 maps (k = 0, 1) x 2 starts x P methods, 3 robots, LC full
           2. time:     the same maps and episodes as 1.
           3. comm:     E + 1 other map (k = 2) x 2 starts x C methods x the 5 settings
           4. scaling:  E + 1 map (k = 0) x 2 starts x P methods x {1, 3} robots
           Without --maps and checkpoints: 34 episodes (58 rows); with both checkpoints: 56
           episodes (92 rows).

An episode needed by several experiments runs once and is reported in each. Every episode:
rounds schedule, at most 100 rounds and 20000 ticks, ends at 95 % coverage, D1 20, D2 60.";
