//! `dme eval`: the paper's four experiments (section IV) on held-out maps, every episode a
//! real process group (world server plus one process per robot), several at once.
//!
//! The flow: check the policies (learned ones without a checkpoint are skipped) and every
//! map, build the deduplicated plan, resume from `episodes.csv` (skipping rows already
//! there), run what is left with a progress bar, then aggregate the rows of the plan into
//! Markdown tables, PNG figures, `eval.json` and `report.md`.

mod aggregate;
mod plan;
pub(crate) mod plot;
mod report;
mod rows;
mod runner;
mod stats;
#[cfg(test)]
mod tests;

use crate::cmd::explore::{preflight, shipped_checkpoint};
use crate::launch;
use aggregate::{Lookup, Results};
use anyhow::{Context, Result, bail};
use plan::{Experiment, Plan, PlanInput, PlanSizes, RunKey, encoding_name, held_out_spec};
use report::{MapFacts, ReportInput, Sections, TableContext};
use rows::CsvWriter;
use runner::{Job, RunnerOptions};
use serde::{Deserialize, Serialize};
use shared::config::EVAL_SEED_BASE;
use shared::config::{
    CommModel, DEFAULT_COMM_PERIOD, DEFAULT_D1, DEFAULT_D2, PolicyKind, RunConfig, RunMode,
    Schedule,
};
use shared::sensor::SensorConfig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File names inside the output directory.
const CSV_FILE: &str = "episodes.csv";
const SETTINGS_FILE: &str = "settings.json";
const EVAL_JSON_FILE: &str = "eval.json";
const REPORT_FILE: &str = "report.md";
const EPISODES_DIR: &str = "episodes";
/// The table file of each experiment.
const TABLE_FILES: [(Experiment, &str); 4] = [
    (Experiment::Distance, "distance.md"),
    (Experiment::Time, "time.md"),
    (Experiment::Comm, "comm.md"),
    (Experiment::Scaling, "scaling.md"),
];
/// Version of `settings.json`; a different version refuses to resume.
const SETTINGS_FORMAT: u32 = 1;
/// The coverage that ends an episode (the paper's 95 %).
const COVERAGE_TARGET: f64 = 0.95;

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

/// Which experiments to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Suite {
    /// The paper's four experiments of section IV: distance per map (Figure 2), time to
    /// 95 % (Table II), NC / CC / LC communication (Table III), scaling with 1 to 6 robots
    /// (Figure 3).
    Paper,
}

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

/// What every episode of the evaluation shares; written to `settings.json` and compared
/// on resume, so that rows of different settings never mix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct EpisodeSettings {
    /// Version of this file.
    format: u32,
    /// The suite seed.
    seed: u64,
    /// Decision schedule.
    schedule: Schedule,
    /// Tick limit.
    max_ticks: u64,
    /// Round limit.
    max_rounds: u32,
    /// Map radius D1 (cells).
    d1: f64,
    /// Position radius D2 (cells).
    d2: f64,
    /// Ticks between periodic exchanges.
    comm_period: u32,
    /// Coverage that ends an episode.
    coverage_target: f64,
    /// Sensor model.
    sensor: SensorConfig,
    /// Learned policies by name: the checkpoint they ran with.
    checkpoints: BTreeMap<String, CheckpointId>,
}

/// Which checkpoint a learned policy ran with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct CheckpointId {
    /// Where it was.
    path: String,
    /// FNV-1a (64 bits, hex) of the actor weights: what identifies it.
    weights_fnv1a64: String,
}

/// Everything decided before the plan is built.
#[derive(Debug, Clone)]
struct Setup {
    settings: EpisodeSettings,
    /// Checkpoint of each available learned policy.
    checkpoints: BTreeMap<&'static str, String>,
    /// One line per skipped policy.
    skipped: Vec<String>,
    /// Warnings for the terminal and the report.
    warnings: Vec<String>,
    /// The plan's input.
    input: PlanInput,
    /// Episodes at once.
    jobs: usize,
}

/// FNV-1a, 64 bits: a stable fingerprint of checkpoint weights.
fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// Whether a policy can run, and with which checkpoint.
enum Availability {
    /// It can; learned ones carry their checkpoint path.
    Ready(Option<String>),
    /// It cannot; why.
    Skipped(String),
}

fn checkpoint_flag(policy: PolicyKind) -> &'static str {
    match policy {
        PolicyKind::DmeDrl => "--checkpoint-dme-drl",
        _ => "--checkpoint-maddpg",
    }
}

/// Checks that the checkpoint at `dir` holds actor weights of `policy` that this build
/// can load (a checkpoint of an older observation layout fails here, not 60 s into every
/// episode when the robots cannot start).
fn check_checkpoint(policy: PolicyKind, dir: &Path) -> Result<()> {
    let (weights, meta) = robot_agent::checkpoint::resolve(dir);
    if !weights.exists() {
        bail!("no actor weights at {}", weights.display());
    }
    let net = robot_agent::checkpoint::read_net(&meta)?;
    let want = match policy {
        PolicyKind::DmeDrl => robot_agent::actor::LearnedKind::DmeDrl,
        _ => robot_agent::actor::LearnedKind::Maddpg,
    };
    if net.kind != want {
        bail!(
            "it holds a {:?} actor, not a {} one",
            net.kind,
            policy.name()
        );
    }
    robot_agent::checkpoint::load_actor(dir)?;
    Ok(())
}

fn availability(policy: PolicyKind, explicit: Option<&Path>) -> Result<Availability> {
    if !policy.is_learned() {
        return Ok(Availability::Ready(None));
    }
    let flag = checkpoint_flag(policy);
    if let Some(dir) = explicit {
        check_checkpoint(policy, dir).with_context(|| format!("{flag} {}", dir.display()))?;
        return Ok(Availability::Ready(Some(
            dir.to_string_lossy().into_owned(),
        )));
    }
    let Some(dir) = shipped_checkpoint(policy) else {
        return Ok(Availability::Skipped(format!(
            "{}: skipped, no checkpoint; pass {flag} DIR",
            policy.name()
        )));
    };
    let (weights, _) = robot_agent::checkpoint::resolve(Path::new(&dir));
    if !weights.exists() {
        return Ok(Availability::Skipped(format!(
            "{}: skipped, no checkpoint (looked for {}; train one with `dme train --policy {}` and pass {flag} DIR)",
            policy.name(),
            weights.display(),
            policy.name()
        )));
    }
    match check_checkpoint(policy, Path::new(&dir)) {
        Ok(()) => Ok(Availability::Ready(Some(dir))),
        Err(e) => Ok(Availability::Skipped(format!(
            "{}: skipped, the shipped checkpoint {dir} is unusable: {e:#}",
            policy.name()
        ))),
    }
}

/// Removes repeated entries, keeping the first.
fn dedup<T: PartialEq + Copy>(items: &[T]) -> Vec<T> {
    let mut out = Vec::new();
    for &item in items {
        if !out.contains(&item) {
            out.push(item);
        }
    }
    out
}

/// The seed of a generated map spec, if it is one.
fn generated_seed(spec: &str) -> Option<u64> {
    spec.strip_prefix("gen:")?
        .split(':')
        .find_map(|p| p.strip_prefix("seed="))?
        .parse()
        .ok()
}

impl Setup {
    fn from_args(args: &EvalArgs) -> Result<Self> {
        let mut sizes = if args.quick {
            PlanSizes::quick()
        } else {
            PlanSizes::full()
        };
        if let Some(starts) = args.starts {
            if starts == 0 {
                bail!("--starts must be at least 1");
            }
            sizes.starts = starts;
        }
        if args.jobs == Some(0) {
            bail!("--jobs must be at least 1");
        }
        let jobs = args.jobs.unwrap_or_else(|| {
            std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
        });
        let policies = dedup(&args.policies);
        let comm_policies = dedup(&args.comm_policies);
        let mut checkpoints = BTreeMap::new();
        let mut skipped = Vec::new();
        let mut ready = Vec::new();
        for policy in dedup(&[policies.clone(), comm_policies.clone()].concat()) {
            let explicit = match policy {
                PolicyKind::DmeDrl => args.checkpoint_dme_drl.as_deref(),
                PolicyKind::Maddpg => args.checkpoint_maddpg.as_deref(),
                _ => None,
            };
            match availability(policy, explicit)? {
                Availability::Ready(ckpt) => {
                    if let Some(ckpt) = ckpt {
                        checkpoints.insert(policy.name(), ckpt);
                    }
                    ready.push(policy);
                }
                Availability::Skipped(why) => skipped.push(why),
            }
        }
        let policies: Vec<PolicyKind> =
            policies.into_iter().filter(|p| ready.contains(p)).collect();
        let comm_policies: Vec<PolicyKind> = comm_policies
            .into_iter()
            .filter(|p| ready.contains(p))
            .collect();
        if policies.is_empty() {
            bail!(
                "no method of --policies can run ({}); add a baseline such as nf",
                skipped.join("; ")
            );
        }
        let mut warnings = Vec::new();
        let mut extra_maps: Vec<String> = Vec::new();
        for spec in &args.maps {
            let spec = spec.trim().to_string();
            if spec.is_empty() {
                bail!("--maps: empty entry");
            }
            if extra_maps.contains(&spec) {
                bail!("--maps: {spec:?} is listed twice");
            }
            if let Some(seed) = generated_seed(&spec)
                && seed < EVAL_SEED_BASE
            {
                warnings.push(format!(
                    "--maps entry {spec} has a seed below {EVAL_SEED_BASE}, a training seed: it is not held out"
                ));
            }
            extra_maps.push(spec);
        }
        let held_out_max = sizes
            .time_maps
            .max(sizes.comm_map_offset + sizes.comm_maps)
            .max(sizes.distance_maps)
            .max(sizes.scaling_maps);
        if let Some(dup) = extra_maps
            .iter()
            .find(|s| (0..held_out_max).any(|k| held_out_spec(k) == **s))
        {
            bail!("--maps: {dup} is already one of the suite's held-out maps");
        }
        let mut settings_checkpoints = BTreeMap::new();
        for (name, path) in &checkpoints {
            let (weights, _) = robot_agent::checkpoint::resolve(Path::new(path));
            let bytes = std::fs::read(&weights)
                .with_context(|| format!("reading {}", weights.display()))?;
            settings_checkpoints.insert(
                (*name).to_string(),
                CheckpointId {
                    path: path.clone(),
                    weights_fnv1a64: format!("{:016x}", fnv1a64(&bytes)),
                },
            );
        }
        let defaults = RunConfig::default();
        let settings = EpisodeSettings {
            format: SETTINGS_FORMAT,
            seed: args.seed,
            schedule: args.schedule,
            max_ticks: args.max_ticks,
            max_rounds: args.max_rounds,
            d1: DEFAULT_D1,
            d2: DEFAULT_D2,
            comm_period: DEFAULT_COMM_PERIOD,
            coverage_target: COVERAGE_TARGET,
            sensor: defaults.sensor,
            checkpoints: settings_checkpoints,
        };
        Ok(Self {
            settings,
            checkpoints,
            skipped,
            warnings,
            input: PlanInput {
                sizes,
                policies,
                comm_policies,
                robots: args.robots,
                extra_maps,
            },
            jobs,
        })
    }

    /// The run configuration of one episode.
    fn episode_config(&self, run: &RunKey) -> RunConfig {
        let s = &self.settings;
        RunConfig {
            map: run.map.clone(),
            robots: run.robots,
            policy: run.policy,
            comm: run.comm,
            d1: s.d1,
            d2: s.d2,
            map_encoding: run.encoding,
            schedule: s.schedule,
            seed: s.seed,
            max_ticks: s.max_ticks,
            max_rounds: s.max_rounds,
            sensor: s.sensor,
            comm_period: s.comm_period,
            coverage_target: s.coverage_target,
            checkpoint: self.checkpoints.get(run.policy.name()).cloned(),
            result_only: true,
            episode: run.start,
            mode: RunMode::Explore,
            ..RunConfig::default()
        }
    }
}

/// Loads and checks every map of the plan (and each learned policy's checkpoint once)
/// before any process starts.
fn check_maps(plan: &Plan, setup: &Setup) -> Result<Vec<MapFacts>> {
    let n_extra = plan.input.extra_maps.len();
    let mut facts = Vec::new();
    for entry in &plan.all_maps {
        let probe = RunKey {
            map: entry.spec.clone(),
            policy: PolicyKind::Nf,
            comm: CommModel::Lc,
            encoding: shared::config::MapEncoding::Full,
            robots: plan.max_robots_on(&entry.spec),
            start: 0,
        };
        let cfg = setup.episode_config(&probe);
        let map = preflight(&cfg).with_context(|| {
            if entry.id < n_extra {
                format!("--maps entry {:?}", entry.spec)
            } else {
                format!("held-out map {}", entry.spec)
            }
        })?;
        let experiments = Experiment::ALL
            .into_iter()
            .filter(|e| plan.maps[e].iter().any(|m| m.id == entry.id))
            .map(Experiment::name)
            .collect();
        facts.push(MapFacts {
            id: entry.id,
            spec: entry.spec.clone(),
            name: report::short_name(&entry.spec, &map.name),
            width: map.width(),
            height: map.height(),
            resolution: map.resolution,
            reachable_cells: map.n_reachable,
            experiments,
        });
    }
    let learned = plan
        .input
        .policies
        .iter()
        .chain(&plan.input.comm_policies)
        .filter(|p| p.is_learned());
    if let Some(first) = plan.all_maps.first() {
        for &policy in learned {
            let probe = RunKey {
                map: first.spec.clone(),
                policy,
                comm: CommModel::Lc,
                encoding: shared::config::MapEncoding::Full,
                robots: plan.input.robots,
                start: 0,
            };
            preflight(&setup.episode_config(&probe))
                .with_context(|| format!("checking the {} checkpoint", policy.name()))?;
        }
    }
    Ok(facts)
}

/// The settings of a directory that already holds episodes (`theirs`) and of this run
/// (`ours`): an error naming what differs, or the merged settings. Everything must be
/// equal, except that a learned policy new to the directory adds its checkpoint; a policy
/// whose checkpoint weights changed is an error (its old rows would mix with new ones).
fn merge_settings(
    theirs: &EpisodeSettings,
    ours: &EpisodeSettings,
) -> Result<EpisodeSettings, String> {
    let strip = |s: &EpisodeSettings| -> serde_json::Value {
        serde_json::to_value(EpisodeSettings {
            checkpoints: BTreeMap::new(),
            ..s.clone()
        })
        .unwrap_or_default()
    };
    let (old, new) = (strip(theirs), strip(ours));
    let mut differ: Vec<String> = new
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(k, v)| old.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            let before = old
                .get(k.as_str())
                .map_or("absent".to_string(), |o| o.to_string());
            format!("{k}: {before} there, {v} now")
        })
        .collect();
    let mut merged = theirs.clone();
    for (policy, id) in &ours.checkpoints {
        match theirs.checkpoints.get(policy) {
            Some(old_id) if old_id.weights_fnv1a64 != id.weights_fnv1a64 => differ.push(format!(
                "the {policy} checkpoint: {} (weights {}) there, {} (weights {}) now",
                old_id.path, old_id.weights_fnv1a64, id.path, id.weights_fnv1a64
            )),
            Some(_) => {}
            None => {
                merged.checkpoints.insert(policy.clone(), id.clone());
            }
        }
    }
    if differ.is_empty() {
        Ok(merged)
    } else {
        Err(differ.join("; "))
    }
}

/// Writes `settings.json`, or checks it against the settings an earlier run of this
/// directory used (see [`merge_settings`]).
fn check_settings(out: &Path, settings: &EpisodeSettings) -> Result<()> {
    let path = out.join(SETTINGS_FILE);
    let merged = match std::fs::read_to_string(&path) {
        Ok(text) => {
            let theirs: EpisodeSettings = serde_json::from_str(&text).with_context(|| {
                format!(
                    "parsing {} (written by another version of dme eval? use another --out)",
                    path.display()
                )
            })?;
            let merged = merge_settings(&theirs, settings).map_err(|why| {
                anyhow::anyhow!(
                    "{} holds episodes run with other settings ({why}); use another --out or the same settings",
                    out.display()
                )
            })?;
            if merged == theirs {
                return Ok(());
            }
            merged
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => settings.clone(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    std::fs::write(&path, serde_json::to_string_pretty(&merged)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Longest map name in a figure's category label.
const MAX_LABEL_NAME: usize = 10;

/// The label of a map along the distance figure's x axis: its id and family (generated
/// maps) or the start of its name.
fn category_label(maps: &[MapFacts], id: usize) -> String {
    let Some(m) = maps.iter().find(|m| m.id == id) else {
        return id.to_string();
    };
    let name = if m.spec.starts_with("gen:") {
        m.name.split(' ').next().unwrap_or_default().to_string()
    } else {
        m.name.chars().take(MAX_LABEL_NAME).collect()
    };
    format!("{id} {name}")
}

/// `1 map`, `2 maps`.
fn plural(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// `k = 3` or `k = 0 to 9` for the held-out indices `range`.
fn index_range(range: std::ops::Range<usize>) -> String {
    match range.len() {
        0 => "none".to_string(),
        1 => format!("k = {}", range.start),
        _ => format!("k = {} to {}", range.start, range.end - 1),
    }
}

/// The command line, quoted where a shell would need it.
fn command_line() -> String {
    std::env::args()
        .map(|a| {
            if a.is_empty() || a.contains(|c: char| c.is_whitespace() || "\"'$`\\".contains(c)) {
                format!("'{}'", a.replace('\'', "'\\''"))
            } else {
                a
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The directory of one episode under `DIR/episodes/`.
fn episode_dir(out: &Path, map_id: usize, run: &RunKey) -> PathBuf {
    out.join(EPISODES_DIR).join(format!(
        "m{map_id}-{}-{}-{}-r{}-s{}",
        run.policy.name(),
        run.comm.name(),
        encoding_name(run.encoding),
        run.robots,
        run.start
    ))
}

/// Counts for `eval.json`.
#[derive(Debug, Serialize)]
struct PlanCounts {
    episodes: usize,
    rows: usize,
    rows_per_experiment: BTreeMap<&'static str, usize>,
}

/// What this invocation did, for `eval.json`.
#[derive(Debug, Serialize)]
struct RunCounts {
    rows_present: usize,
    rows_reused: usize,
    rows_copied: usize,
    episodes_run: usize,
    episodes_failed: usize,
    jobs: usize,
    wall_time_s: f64,
}

/// `eval.json`: the aggregated numbers and how they were made.
#[derive(Debug, Serialize)]
struct EvalJson<'a> {
    command: &'a str,
    suite: &'static str,
    quick: bool,
    seed: u64,
    robots: u32,
    settings: &'a EpisodeSettings,
    policies: Vec<&'static str>,
    comm_policies: Vec<&'static str>,
    skipped: &'a [String],
    warnings: &'a [String],
    statistics: &'static str,
    distance_unit: &'static str,
    maps: &'a [MapFacts],
    plan: PlanCounts,
    run: RunCounts,
    results: &'a Results,
}

/// How the statistics are computed (stated in the report and in `eval.json`).
const STATISTICS: &str = "mean, sample standard deviation (n - 1) and the 95 % confidence \
    interval of the mean, t(0.975, n - 1) * sd / sqrt(n) with Student's t, over the start \
    configurations of a map (scaling: over every map and start configuration)";

fn names(policies: &[PolicyKind]) -> Vec<&'static str> {
    policies.iter().map(|p| p.name()).collect()
}

fn setup_lines(args: &EvalArgs, setup: &Setup, plan: &Plan) -> Vec<String> {
    let s = &setup.settings;
    let sizes = &plan.input.sizes;
    let schedule = match s.schedule {
        Schedule::Rounds => "rounds (the paper's Algorithm 1: all robots decide together)",
        Schedule::Async => "async (each robot decides when its own macro-action ends)",
    };
    let counts: Vec<String> = sizes.robot_counts.iter().map(u32::to_string).collect();
    let mut checkpoints: Vec<String> = s
        .checkpoints
        .iter()
        .map(|(p, c)| {
            format!(
                "{p}: `{}` (actor weights FNV-1a {})",
                c.path, c.weights_fnv1a64
            )
        })
        .collect();
    if checkpoints.is_empty() {
        checkpoints.push("none".to_string());
    }
    vec![
        format!(
            "Seed **{}**: start configuration r of every map is the run `RunConfig {{ seed: {}, episode: r, .. }}`, the same start poses for every method; everything else is deterministic, so rerunning the command reproduces every number but the wall times.",
            s.seed, s.seed
        ),
        format!(
            "Plan: {}{} distinct episodes, {} rows (an episode needed by several experiments runs once and is reported in each); {} start configurations per map.",
            if args.quick { "--quick, " } else { "full, " },
            plan.episodes.len(),
            plan.n_rows(),
            sizes.starts
        ),
        format!(
            "Schedule {schedule}; at most {} rounds and {} ticks per episode; an episode ends when the team has sensed {:.0} % of the reachable free cells.",
            s.max_rounds,
            s.max_ticks,
            100.0 * s.coverage_target
        ),
        format!(
            "Robots: {} in experiments 1 to 3; experiment 4 varies the team over {{{}}}; one OS process per robot plus the world server, over iceoryx2 shared memory.",
            plan.input.robots,
            counts.join(", ")
        ),
        format!(
            "Communication: LC with D1 {} and D2 {} cells and full map messages in experiments 1, 2 and 4; experiment 3 compares NC, CC (maps within D2) and LC, CC and LC each with full and delta map encodings; periodic exchange every {} ticks, no dropout, no line-of-sight blocking.",
            s.d1, s.d2, s.comm_period
        ),
        format!(
            "Sensor: range {} cells, {} beams, field of view {} degrees, range noise sd {} cells; planner over known-free cells.",
            s.sensor.range, s.sensor.beams, s.sensor.fov_deg, s.sensor.noise_std
        ),
        format!(
            "Methods: {} (experiments 1, 2, 4); {} (experiment 3). Checkpoints: {}.",
            names(&plan.input.policies).join(", "),
            if plan.input.comm_policies.is_empty() {
                "none".to_string()
            } else {
                names(&plan.input.comm_policies).join(", ")
            },
            checkpoints.join(", ")
        ),
        format!(
            "Maps: held-out generated floor plans `gen:FAMILY:seed=1000000+k` (office for even k, house for odd k; training draws seeds below {EVAL_SEED_BASE}): {} for experiment 1, {} for 2, {} for 3 (other maps, as in the paper), {} for 4{}.",
            index_range(0..sizes.distance_maps),
            index_range(0..sizes.time_maps),
            index_range(sizes.comm_map_offset..sizes.comm_map_offset + sizes.comm_maps),
            index_range(0..sizes.scaling_maps),
            if plan.input.extra_maps.is_empty() {
                String::new()
            } else {
                format!(
                    ", plus the {} --maps entries in every experiment",
                    plan.input.extra_maps.len()
                )
            }
        ),
        format!(
            "Statistics: {STATISTICS}. Distances are in metres (cells walked x resolution), summed over the team; data in MB = 1e6 bytes."
        ),
        format!(
            "Episode directories: each episode writes only result.json into `episodes/`; {}.",
            if args.keep_episodes {
                "kept (--keep-episodes)"
            } else {
                "deleted once its row is in episodes.csv (--keep-episodes keeps them)"
            }
        ),
    ]
}

/// The state of the output directory when the evaluation starts.
struct Resumed {
    /// `DIR/episodes.csv`.
    csv_path: PathBuf,
    /// Warnings about the CSV (cut-off or unreadable lines).
    warnings: Vec<String>,
    /// What is done, copied and left to run.
    work: rows::ResumeWork,
    /// The open CSV, with the copied rows already appended.
    writer: CsvWriter,
}

/// Creates or reopens the output directory: checks its settings, loads `episodes.csv`,
/// works out what is left and appends the rows that can be copied.
fn resume_output(out: &Path, plan: &Plan, setup: &Setup) -> Result<Resumed> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    check_settings(out, &setup.settings)?;
    let csv_path = out.join(CSV_FILE);
    let loaded = rows::load(&csv_path)?;
    let mut warnings = Vec::new();
    if loaded.truncated_tail {
        warnings.push(format!(
            "{} ended in a partial line (interrupted while writing); it was removed and its episode runs again",
            csv_path.display()
        ));
    }
    for (line, why) in &loaded.bad_lines {
        warnings.push(format!(
            "{} line {line} is unreadable ({why}); its episode runs again",
            csv_path.display()
        ));
    }
    let work = rows::resume(&plan.episodes, &loaded.rows);
    let mut writer = CsvWriter::open(&csv_path)?;
    for row in &work.to_copy {
        writer.append(row)?;
    }
    Ok(Resumed {
        csv_path,
        warnings,
        work,
        writer,
    })
}

/// Everything the outputs are written from.
struct Finished<'a> {
    args: &'a EvalArgs,
    command: &'a str,
    setup: &'a Setup,
    plan: &'a Plan,
    maps: &'a [MapFacts],
    warnings: &'a [String],
    work: &'a rows::ResumeWork,
    stats: &'a runner::RunStats,
    started: Instant,
}

/// Draws `fig_distance.png` and `fig_scaling.png`.
fn write_figures(f: &Finished<'_>, results: &Results) -> Result<()> {
    let plan = f.plan;
    let categories: Vec<String> = results
        .distance
        .map_ids
        .iter()
        .map(|&id| category_label(f.maps, id))
        .collect();
    let distance_subtitle = format!(
        "{} robots, LC; bars: mean over {} start configurations, whiskers: 95 % confidence interval (Student's t)",
        plan.input.robots, plan.input.sizes.starts
    );
    plot::distance_figure(
        &results.distance,
        plot::FigureText {
            title: "Distance travelled per map and method",
            subtitle: &distance_subtitle,
            categories: &categories,
        },
        &f.args.out.join(report::FIG_DISTANCE),
    )?;
    let scaling_subtitle = format!(
        "LC; points: mean over {} x {} start configurations, whiskers: 95 % confidence interval (Student's t)",
        plural(plan.maps[&Experiment::Scaling].len(), "map"),
        plan.input.sizes.starts
    );
    plot::scaling_figure(
        &results.scaling,
        plot::FigureText {
            title: "Distance travelled against the number of robots",
            subtitle: &scaling_subtitle,
            categories: &[],
        },
        &f.args.out.join(report::FIG_SCALING),
    )
}

/// The failed rows of the plan as (what, error) for the report.
fn failed_list(lookup: &Lookup<'_>, plan: &Plan) -> Vec<(String, String)> {
    lookup
        .failed_rows()
        .into_iter()
        .map(|row| {
            let r = &row.key.run;
            let what = format!(
                "{} map {} ({}), {} {} {}, {} robots, start {}",
                row.key.experiment.name(),
                plan.map_id(&r.map).unwrap_or_default(),
                r.map,
                r.policy.name(),
                r.comm.name(),
                encoding_name(r.encoding),
                r.robots,
                r.start
            );
            let error = match &row.outcome {
                rows::Outcome::Failed(e) => e.replace('`', "'"),
                rows::Outcome::Ok(_) => String::new(),
            };
            (what, error)
        })
        .collect()
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Aggregates the rows of the plan and writes the tables, figures, `report.md` and
/// `eval.json`.
fn write_outputs(f: &Finished<'_>, csv_path: &Path) -> Result<Results> {
    let (plan, setup, out) = (f.plan, f.setup, &f.args.out);
    let all_rows = rows::load(csv_path)?.rows;
    let lookup = Lookup::new(plan, rows::latest_by_key(&all_rows));
    let results = Results::compute(&lookup);
    let ctx = TableContext {
        maps: f.maps,
        starts: plan.input.sizes.starts,
        robots: plan.input.robots,
    };
    let sections = Sections::render(&results, plan.maps[&Experiment::Scaling].len(), ctx);
    for (experiment, file) in TABLE_FILES {
        let (title, body) = sections.get(experiment);
        write_file(&out.join(file), &report::table_file(title, body))?;
    }
    write_figures(f, &results)?;

    let failed = failed_list(&lookup, plan);
    let present = lookup.n_present();
    let wall = f.started.elapsed().as_secs_f64();
    let episodes_lines = vec![
        format!(
            "{present} of {} rows present; {} of them failed (listed at the end, not counted in the tables).",
            plan.n_rows(),
            failed.len()
        ),
        format!(
            "This invocation: ran {} episodes ({} failed) with {} at once, reused {} rows already in episodes.csv, copied {} rows from episodes another experiment had run; {wall:.0} s in total.",
            f.stats.finished,
            f.stats.failed,
            setup.jobs,
            f.work.done,
            f.work.to_copy.len()
        ),
    ];
    let report_input = ReportInput {
        command: f.command,
        setup: setup_lines(f.args, setup, plan),
        skipped: &setup.skipped,
        warnings: f.warnings,
        maps: f.maps,
        episodes: episodes_lines,
        failed,
    };
    write_file(
        &out.join(REPORT_FILE),
        &report::report_md(&report_input, &sections),
    )?;

    let eval_json = EvalJson {
        command: f.command,
        suite: "paper",
        quick: f.args.quick,
        seed: setup.settings.seed,
        robots: plan.input.robots,
        settings: &setup.settings,
        policies: names(&plan.input.policies),
        comm_policies: names(&plan.input.comm_policies),
        skipped: &setup.skipped,
        warnings: f.warnings,
        statistics: STATISTICS,
        distance_unit: "m",
        maps: f.maps,
        plan: PlanCounts {
            episodes: plan.episodes.len(),
            rows: plan.n_rows(),
            rows_per_experiment: Experiment::ALL
                .into_iter()
                .map(|e| (e.name(), plan.n_rows_of(e)))
                .collect(),
        },
        run: RunCounts {
            rows_present: present,
            rows_reused: f.work.done,
            rows_copied: f.work.to_copy.len(),
            episodes_run: f.stats.finished,
            episodes_failed: f.stats.failed,
            jobs: setup.jobs,
            wall_time_s: wall,
        },
        results: &results,
    };
    write_file(
        &out.join(EVAL_JSON_FILE),
        &serde_json::to_string_pretty(&eval_json)?,
    )?;
    Ok(results)
}

/// `dme eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let started = Instant::now();
    launch::install_interrupt_handler()?;
    let command = command_line();
    let setup = Setup::from_args(args)?;
    for line in setup.skipped.iter().chain(&setup.warnings) {
        eprintln!("dme eval: {line}");
    }
    let plan = Plan::build(setup.input.clone());
    eprintln!(
        "dme eval: checking {} maps and the policies",
        plan.all_maps.len()
    );
    let maps = check_maps(&plan, &setup)?;
    let mut resumed = resume_output(&args.out, &plan, &setup)?;
    for w in &resumed.warnings {
        eprintln!("dme eval: warning: {w}");
    }
    let jobs: Vec<Job> = resumed
        .work
        .to_run
        .iter()
        .map(|episode| Job {
            cfg: setup.episode_config(&episode.run),
            out_dir: episode_dir(&args.out, episode.map_id, &episode.run),
            episode: episode.clone(),
        })
        .collect();
    eprintln!(
        "dme eval: suite paper{}, seed {}: {} episodes ({} rows) on {} maps; {} rows already in {}, {} copied from shared episodes, {} episodes to run, {} at once",
        if args.quick { " --quick" } else { "" },
        setup.settings.seed,
        plan.episodes.len(),
        plan.n_rows(),
        plan.all_maps.len(),
        resumed.work.done,
        resumed.csv_path.display(),
        resumed.work.to_copy.len(),
        jobs.len(),
        setup.jobs
    );
    let opts = RunnerOptions {
        jobs: setup.jobs,
        keep_episodes: args.keep_episodes,
        seed: setup.settings.seed,
    };
    let stats = runner::run_jobs(&jobs, &opts, &mut resumed.writer)?;
    if !args.keep_episodes {
        // Only removes the folder when it is empty.
        let _ = std::fs::remove_dir(args.out.join(EPISODES_DIR));
    }
    if stats.interrupted {
        bail!(
            "interrupted: {} of {} episodes finished this time and are kept in {}; rerun the same command to continue",
            stats.finished,
            jobs.len(),
            resumed.csv_path.display()
        );
    }
    let warnings: Vec<String> = setup
        .warnings
        .iter()
        .chain(&resumed.warnings)
        .cloned()
        .collect();
    let finished = Finished {
        args,
        command: &command,
        setup: &setup,
        plan: &plan,
        maps: &maps,
        warnings: &warnings,
        work: &resumed.work,
        stats: &stats,
        started,
    };
    let results = write_outputs(&finished, &resumed.csv_path)?;
    print_summary(&results, &args.out, started.elapsed().as_secs_f64());
    Ok(())
}

/// The terminal summary: the headline numbers and where the outputs are.
fn print_summary(results: &Results, out: &Path, wall: f64) {
    let headline = |what: &str, r: &aggregate::Ranking| match r.best_two() {
        Some((best, second)) => println!(
            "  {what:<9} best {}, second {}, reduction {:.2} % over {} maps",
            best.name(),
            second.name(),
            100.0 * r.reduction.unwrap_or(0.0),
            r.common_maps
        ),
        None => println!("  {what:<9} fewer than two methods with results"),
    };
    println!("dme eval: done in {wall:.0} s");
    headline("distance", &results.distance.ranking);
    headline("time", &results.time.ranking);
    for t in &results.comm.tables {
        println!(
            "  comm      {} {}: LC saved {:.1} % of CC's data, travelled {:+.1} %",
            t.policy.name(),
            encoding_name(t.encoding),
            100.0 * t.saved.unwrap_or(0.0),
            100.0 * t.extra_distance.unwrap_or(0.0)
        );
    }
    println!(
        "  wrote     {}/{{{REPORT_FILE}, {CSV_FILE}, distance.md, time.md, comm.md, scaling.md, {}, {}, {EVAL_JSON_FILE}}}",
        out.display(),
        report::FIG_DISTANCE,
        report::FIG_SCALING
    );
}
