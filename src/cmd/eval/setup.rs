//! Everything decided before the plan is built: which policies can run (learned ones
//! need a usable checkpoint), the extra maps, the settings every episode shares, and each
//! episode's run configuration; then every map of the plan is loaded and checked before
//! any process starts.

use super::args::EvalArgs;
use super::plan::{Experiment, Plan, PlanInput, RunKey};
use super::report::{self, MapFacts};
use super::suite::{EpisodeLimits, Limits, Suite, SuiteDef, SuiteMaps, TickLimit};
use crate::checkpoint;
use crate::episode::preflight;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use shared::config::{
    CommModel, DEFAULT_COMM_PERIOD, DEFAULT_D1, DEFAULT_D2, EVAL_SEED_BASE, LearnedKind,
    PolicyKind, RunConfig, RunMode, Schedule,
};
use shared::sensor::SensorConfig;
use std::collections::BTreeMap;
use std::path::Path;

/// Version of `settings.json`; a different version refuses to resume.
pub(super) const SETTINGS_FORMAT: u32 = 1;
/// The coverage that ends an episode (the paper's 95 %).
const COVERAGE_TARGET: f64 = 0.95;

/// What every episode of the evaluation shares; written to `settings.json` and compared
/// on resume, so that rows of different settings never mix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct EpisodeSettings {
    /// Version of this file.
    pub(super) format: u32,
    /// The suite (files written before there were suites hold the paper suite's).
    #[serde(default = "suite_before_suites")]
    pub(super) suite: Suite,
    /// The suite seed.
    pub(super) seed: u64,
    /// Decision schedule.
    pub(super) schedule: Schedule,
    /// Tick limit of every episode; absent when it scales with the map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) max_ticks: Option<u64>,
    /// Ticks per reachable cell (each map's limit is `ceil` of this times its reachable
    /// cells); absent with a fixed tick limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) ticks_per_reachable_cell: Option<f64>,
    /// Round limit; absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) max_rounds: Option<u32>,
    /// Map radius D1 (cells).
    pub(super) d1: f64,
    /// Position radius D2 (cells).
    pub(super) d2: f64,
    /// Ticks between periodic exchanges.
    pub(super) comm_period: u32,
    /// Coverage that ends an episode.
    pub(super) coverage_target: f64,
    /// Sensor model.
    pub(super) sensor: SensorConfig,
    /// Learned policies by name: the checkpoint they ran with.
    pub(super) checkpoints: BTreeMap<String, CheckpointId>,
}

/// The suite of a `settings.json` that does not name one: only the paper suite existed.
fn suite_before_suites() -> Suite {
    Suite::Paper
}

/// Limits of the configurations that only check maps and checkpoints before anything runs
/// (`preflight` validates them; no episode runs with them).
const PROBE_LIMITS: Limits = Limits {
    max_ticks: 1,
    max_rounds: 1,
};

/// Which checkpoint a learned policy ran with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub(super) struct CheckpointId {
    /// Where it was, relative to the directory `dme eval` ran in when it was under it
    /// (informative only: the weights identify the checkpoint).
    pub(super) path: String,
    /// FNV-1a (64 bits, hex) of the actor weights: what identifies it.
    pub(super) weights_fnv1a64: String,
}

/// Everything decided before the plan is built.
#[derive(Debug, Clone)]
pub(super) struct Setup {
    /// The suite.
    pub(super) suite: &'static SuiteDef,
    /// The episode limits: the suite's, or the ones `--max-ticks` / `--max-rounds` set.
    pub(super) limits: EpisodeLimits,
    /// What every episode shares, as `settings.json` records it.
    pub(super) settings: EpisodeSettings,
    /// Checkpoint of each available learned policy.
    pub(super) checkpoints: BTreeMap<&'static str, String>,
    /// One line per skipped policy.
    pub(super) skipped: Vec<String>,
    /// Warnings for the terminal and the report.
    pub(super) warnings: Vec<String>,
    /// The plan's input.
    pub(super) input: PlanInput,
    /// Episodes at once.
    pub(super) jobs: usize,
    /// What carries the episodes' messages (it changes no result, so `settings.json` does
    /// not record it).
    pub(super) transport: shared::config::TransportKind,
}

/// Whether a policy can run, and with which checkpoint.
enum Availability {
    /// It can; learned ones carry their checkpoint path.
    Ready(Option<String>),
    /// It cannot; why.
    Skipped(String),
}

fn checkpoint_flag(kind: LearnedKind) -> &'static str {
    match kind {
        LearnedKind::DmeDrl => "--checkpoint-dme-drl",
        LearnedKind::Maddpg => "--checkpoint-maddpg",
    }
}

fn availability(policy: PolicyKind, explicit: Option<&Path>) -> Result<Availability> {
    let Some(kind) = policy.learned() else {
        return Ok(Availability::Ready(None));
    };
    let flag = checkpoint_flag(kind);
    if let Some(dir) = explicit {
        checkpoint::check(policy, dir).with_context(|| format!("{flag} {}", dir.display()))?;
        return Ok(Availability::Ready(Some(
            dir.to_string_lossy().into_owned(),
        )));
    }
    let Some(dir) = checkpoint::shipped(policy) else {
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
    match checkpoint::check(policy, Path::new(&dir)) {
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
    pub(super) fn from_args(args: &EvalArgs) -> Result<Self> {
        let suite = args.suite.definition();
        let mut sizes = suite.sizes(args.quick).clone();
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
        let mut limits = suite.limits;
        if let Some(ticks) = args.max_ticks {
            if ticks == 0 {
                bail!("--max-ticks must be at least 1");
            }
            limits.ticks = TickLimit::Fixed(ticks);
        }
        if let Some(rounds) = args.max_rounds {
            if rounds == 0 {
                bail!("--max-rounds must be at least 1");
            }
            limits.max_rounds = Some(rounds);
        }
        let policies = dedup(&args.policies);
        // Only a suite with the communication experiment plays --comm-policies.
        let comm_policies = if sizes.has(Experiment::Comm) {
            dedup(&args.comm_policies)
        } else {
            Vec::new()
        };
        let mut checkpoints = BTreeMap::new();
        let mut skipped = Vec::new();
        let mut ready = Vec::new();
        for policy in dedup(&[policies.clone(), comm_policies.clone()].concat()) {
            let explicit = match policy.learned() {
                Some(LearnedKind::DmeDrl) => args.checkpoint_dme_drl.as_deref(),
                Some(LearnedKind::Maddpg) => args.checkpoint_maddpg.as_deref(),
                None => None,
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
        let suite_specs: Vec<String> = (0..sizes.n_suite_maps())
            .filter_map(|k| suite.maps.spec(k))
            .collect();
        if let Some(dup) = extra_maps.iter().find(|s| suite_specs.contains(s)) {
            bail!("--maps: {dup} is already one of the suite's maps");
        }
        // The records name a checkpoint relative to the current directory (the shipped
        // ones are found by absolute path); its weights identify it on resume.
        let mut settings_checkpoints = BTreeMap::new();
        for (name, path) in &checkpoints {
            settings_checkpoints.insert(
                (*name).to_string(),
                CheckpointId {
                    path: checkpoint::relative_to_cwd(Path::new(path))
                        .display()
                        .to_string(),
                    weights_fnv1a64: checkpoint::fingerprint(Path::new(path))?,
                },
            );
        }
        let defaults = RunConfig::default();
        let (max_ticks, ticks_per_reachable_cell) = match limits.ticks {
            TickLimit::Fixed(ticks) => (Some(ticks), None),
            TickLimit::PerReachableCell(budget) => (None, Some(budget)),
        };
        let settings = EpisodeSettings {
            format: SETTINGS_FORMAT,
            suite: args.suite,
            seed: args.seed,
            schedule: args.schedule,
            max_ticks,
            ticks_per_reachable_cell,
            max_rounds: limits.max_rounds,
            d1: DEFAULT_D1,
            d2: DEFAULT_D2,
            comm_period: DEFAULT_COMM_PERIOD,
            coverage_target: COVERAGE_TARGET,
            sensor: defaults.sensor,
            checkpoints: settings_checkpoints,
        };
        Ok(Self {
            suite,
            limits,
            settings,
            checkpoints,
            skipped,
            warnings,
            input: PlanInput {
                suite: args.suite,
                sizes,
                policies,
                comm_policies,
                robots: args.robots,
                extra_maps,
            },
            jobs,
            transport: args.transport,
        })
    }

    /// The run configuration of one episode, with the limits of its map.
    pub(super) fn episode_config(&self, run: &RunKey, limits: Limits) -> RunConfig {
        let s = &self.settings;
        RunConfig {
            map: located(&self.suite.maps, &run.map),
            robots: run.robots,
            policy: run.policy,
            comm: run.comm,
            d1: s.d1,
            d2: s.d2,
            map_encoding: run.encoding,
            schedule: s.schedule,
            seed: s.seed,
            max_ticks: limits.max_ticks,
            max_rounds: limits.max_rounds,
            sensor: s.sensor,
            comm_period: s.comm_period,
            coverage_target: s.coverage_target,
            checkpoint: self.checkpoints.get(run.policy.name()).cloned(),
            result_only: true,
            episode: run.start,
            mode: RunMode::Explore,
            transport: self.transport,
            ..RunConfig::default()
        }
    }
}

/// The spec an episode loads for the plan's map `spec`: a suite map file is read from the
/// current directory (a checkout) if it is there, else from the source tree the binary was
/// built from, as the shipped checkpoints are. The plan, the rows and the report keep the
/// suite's relative spec.
fn located(maps: &SuiteMaps, spec: &str) -> String {
    let SuiteMaps::Files(files) = maps else {
        return spec.to_string();
    };
    let Some(file) = files.iter().find(|f| f.spec() == spec) else {
        return spec.to_string();
    };
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join(file.path);
    if Path::new(file.path).exists() || !source.exists() {
        return spec.to_string();
    }
    format!("{}{}", source.display(), &spec[file.path.len()..])
}

/// Loads and checks every map of the plan (and each learned policy's checkpoint once)
/// before any process starts; each map's facts carry the limits of its episodes.
pub(super) fn check_maps(plan: &Plan, setup: &Setup) -> Result<Vec<MapFacts>> {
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
        let cfg = setup.episode_config(&probe, PROBE_LIMITS);
        let map = preflight(&cfg).with_context(|| {
            if entry.id < n_extra {
                format!("--maps entry {:?}", entry.spec)
            } else {
                format!("suite map {}", entry.spec)
            }
        })?;
        let experiments = plan
            .input
            .sizes
            .experiment_list()
            .into_iter()
            .filter(|&e| plan.maps_of(e).iter().any(|m| m.id == entry.id))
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
            limits: setup.limits.on_map(map.n_reachable),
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
            preflight(&setup.episode_config(&probe, PROBE_LIMITS))
                .with_context(|| format!("checking the {} checkpoint", policy.name()))?;
        }
    }
    Ok(facts)
}
