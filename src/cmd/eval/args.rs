//! The command line of `dme eval`: its flags, the default method sets and the plans shown
//! after the flags in `--help`, generated from the suites' data.

use super::plan::{COMM_SETTINGS, Experiment, Plan, PlanInput, PlanSizes, encoding_name};
use super::suite::{Suite, SuiteMaps};
use shared::config::{DEFAULT_D1, DEFAULT_D2, PolicyKind, Schedule, TransportKind};
use std::fmt::Write;
use std::ops::Range;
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
/// The team of experiments 1 to 3 by default.
const DEFAULT_ROBOTS: u32 = 3;

/// Arguments of `dme eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// The experiment suite (its plans are below).
    #[arg(long, value_enum, default_value_t = Suite::Paper)]
    pub suite: Suite,
    /// Output directory: episodes.csv, one table per experiment (distance.md, time.md,
    /// comm.md, scaling.md), the figures (fig_distance.png, fig_scaling.png), eval.json,
    /// report.md, settings.json. Rerunning the same command with the same directory
    /// resumes: episodes already in episodes.csv are not run again.
    #[arg(long)]
    pub out: PathBuf,
    /// Small plan for CI and demos (a few minutes on 2 cores): paper, 2 held-out maps x 2
    /// start configurations for distance and time (the same episodes), 1 other map for the
    /// communication experiment, 1 map with 1 and 3 robots for scaling; real, the 2 smallest
    /// maps x 2 starts; see below.
    #[arg(long)]
    pub quick: bool,
    /// Seed of every episode; start configuration r of each map is the run with
    /// (seed, episode r), the same start poses for every method.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Episodes at once, each its own process group (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Extra maps evaluated in every experiment besides the suite's own, ids 0, 1, ... in
    /// the tables: map specs (ROS .yaml, HouseExpo .json, gen:...), comma-separated or
    /// repeated, e.g. `maps/ros/intel_lab.yaml`.
    #[arg(long, value_delimiter = ',')]
    pub maps: Vec<String>,
    /// Methods of experiments 1, 2 and 4 (distance, time, scaling), comma-separated.
    /// Learned ones without a checkpoint are skipped.
    #[arg(long, value_parser = crate::choice_arg::choice::<PolicyKind>(), value_delimiter = ',', default_values_t = DEFAULT_POLICIES)]
    pub policies: Vec<PolicyKind>,
    /// Policies whose rows in --out's episodes.csv are dropped and run again (for a
    /// retrained checkpoint), comma-separated; the other policies' rows are kept.
    #[arg(long, value_parser = crate::choice_arg::choice::<PolicyKind>(), value_delimiter = ',')]
    pub rerun: Vec<PolicyKind>,
    /// Methods of experiment 3 (NC / CC / LC, paper suite only), comma-separated; the paper
    /// evaluates DME-DRL, and nf gives a reference that needs no checkpoint.
    #[arg(long, value_parser = crate::choice_arg::choice::<PolicyKind>(), value_delimiter = ',', default_values_t = DEFAULT_COMM_POLICIES)]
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
    #[arg(long, value_parser = crate::choice_arg::choice::<Schedule>(), default_value_t = Schedule::Rounds)]
    pub schedule: Schedule,
    /// Robots in experiments 1 to 3 (experiment 4 varies it).
    #[arg(long, default_value_t = DEFAULT_ROBOTS)]
    pub robots: u32,
    /// What carries every episode's messages: iceoryx2 (shared memory) or zenoh (TCP on
    /// loopback); the results are the same.
    #[arg(long, value_parser = crate::choice_arg::choice::<TransportKind>(), default_value_t = TransportKind::Iceoryx2)]
    pub transport: TransportKind,
    /// Round limit of every episode (rounds schedule), instead of the suite's (paper: 100;
    /// real: none).
    #[arg(long)]
    pub max_rounds: Option<u32>,
    /// Tick limit of every episode, instead of the suite's (paper: 20000; real: scaled with
    /// each map's reachable area, see below).
    #[arg(long)]
    pub max_ticks: Option<u64>,
    /// Start configurations per map (default 10, or 2 with --quick).
    #[arg(long)]
    pub starts: Option<u32>,
    /// Keep every episode's result.json under DIR/episodes/ (by default each episode's
    /// directory is deleted once its row is in episodes.csv).
    #[arg(long)]
    pub keep_episodes: bool,
}

/// Width of the plan text in `--help`.
const HELP_WIDTH: usize = 92;
/// Indentation of a plan's lines under its `full` / `--quick` label.
const HELP_INDENT: &str = "           ";

/// The plans of every suite, shown after the flags in `dme eval --help`; generated from
/// the suites' data, with the episode counts of the plans themselves.
pub fn plan_help() -> String {
    let mut out = wrap(
        "",
        "",
        "Plans (P = available methods of --policies, C = of --comm-policies, E = number of \
         --maps entries, shown first with ids 0 to E-1; suite map k has id E + k):",
    );
    for suite in Suite::ALL {
        let def = suite.definition();
        let _ = writeln!(out);
        let _ = writeln!(out, "--suite {}: {}.", def.name, def.title);
        let files = match def.maps {
            SuiteMaps::Files(files) => files,
            SuiteMaps::HeldOut | SuiteMaps::Drawn { .. } => &[],
        };
        let end = if files.is_empty() { "." } else { ":" };
        out.push_str(&wrap(
            "  Maps: ",
            "  ",
            &format!("{}{end}", def.maps.describe()),
        ));
        for (k, file) in files.iter().enumerate() {
            let _ = writeln!(out, "{HELP_INDENT}k = {k}  {}", file.spec());
        }
        for (label, quick) in [("full", false), ("--quick", true)] {
            let _ = writeln!(out);
            let sizes = def.sizes(quick);
            for (i, e) in sizes.experiments.iter().enumerate() {
                let first = if i == 0 {
                    format!("  {label:<9}")
                } else {
                    HELP_INDENT.to_string()
                };
                let line = format!(
                    "{}. {:<9} {}",
                    e.experiment.number(),
                    format!("{}:", e.experiment.name()),
                    experiment_help(sizes, e.experiment, e.maps.clone())
                );
                out.push_str(&wrap(&first, &format!("{HELP_INDENT}{:13}", ""), &line));
            }
            out.push_str(&wrap(HELP_INDENT, HELP_INDENT, &counts_help(suite, sizes)));
        }
        out.push_str(&wrap(
            "  ",
            "  ",
            &format!(
                "Every episode: {} schedule, {}, ends at 95 % coverage, D1 {DEFAULT_D1}, D2 {DEFAULT_D2}.",
                schedule_name(Schedule::Rounds),
                def.limits.describe()
            ),
        ));
    }
    out.push_str("\nAn episode needed by several experiments runs once and is reported in each.");
    out
}

/// The name of a schedule on the command line.
fn schedule_name(schedule: Schedule) -> &'static str {
    match schedule {
        Schedule::Rounds => "rounds",
        Schedule::Async => "async",
    }
}

/// `k = 3`, `k = 0, 1` or `k = 0..9`.
fn k_range(maps: &Range<usize>) -> String {
    match maps.len() {
        0 => "none".to_string(),
        1 => format!("k = {}", maps.start),
        2 => format!("k = {}, {}", maps.start, maps.start + 1),
        _ => format!("k = {}..{}", maps.start, maps.end - 1),
    }
}

/// `1..6` or `{1, 3}` for a list of team sizes.
fn robot_list(counts: &[u32]) -> String {
    let contiguous = counts.windows(2).all(|w| w[1] == w[0] + 1);
    match counts {
        [first, .., last] if contiguous && counts.len() > 2 => format!("{first}..{last}"),
        _ => format!(
            "{{{}}}",
            counts
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `E + 10 maps (k = 0..9)`, with `other` maps when they are disjoint from `base`.
fn maps_help(maps: &Range<usize>, base: &Range<usize>) -> String {
    let other = if maps.start >= base.end || maps.end <= base.start {
        "other "
    } else {
        ""
    };
    let noun = if maps.len() == 1 { "map" } else { "maps" };
    format!("E + {} {other}{noun} ({})", maps.len(), k_range(maps))
}

/// The plan of one experiment in words.
fn experiment_help(sizes: &PlanSizes, experiment: Experiment, maps: Range<usize>) -> String {
    let distance = sizes.maps_of(Experiment::Distance);
    let starts = sizes.starts;
    match experiment {
        Experiment::Distance => format!(
            "{} x {starts} starts x P methods, {DEFAULT_ROBOTS} robots, LC full",
            maps_help(&maps, &maps)
        ),
        Experiment::Time if maps == distance => "the same maps and episodes as 1.".to_string(),
        Experiment::Time => {
            let shared = maps.start.max(distance.start)..maps.end.min(distance.end);
            let reuse = if shared.is_empty() {
                String::new()
            } else {
                format!(" (maps {}..{} reuse 1.)", shared.start, shared.end - 1)
            };
            format!(
                "{} x {starts} starts x P methods{reuse}",
                maps_help(&maps, &distance)
            )
        }
        Experiment::Comm => {
            let settings: Vec<String> = COMM_SETTINGS
                .iter()
                .map(|&(comm, encoding)| match comm {
                    shared::config::CommModel::Nc => "NC".to_string(),
                    _ => format!("{} {}", comm.name().to_uppercase(), encoding_name(encoding)),
                })
                .collect();
            format!(
                "{} x {starts} starts x C methods x {{{}}}",
                maps_help(&maps, &distance),
                settings.join(", ")
            )
        }
        Experiment::Scaling => {
            let reuse = if sizes.robot_counts.contains(&DEFAULT_ROBOTS)
                && maps.start >= distance.start
                && maps.end <= distance.end
            {
                format!(" ({DEFAULT_ROBOTS} robots reuse 1.)")
            } else {
                String::new()
            };
            format!(
                "{} x {starts} starts x P methods x {} robots{reuse}",
                maps_help(&maps, &distance),
                robot_list(sizes.robot_counts)
            )
        }
    }
}

/// Episodes and rows of a plan without `--maps`, with the baselines only and with both
/// checkpoints.
fn counts_help(suite: Suite, sizes: &PlanSizes) -> String {
    let comm = sizes.has(Experiment::Comm);
    let count = |policies: &[PolicyKind], comm_policies: &[PolicyKind]| {
        let plan = Plan::build(PlanInput {
            suite,
            sizes: sizes.clone(),
            policies: policies.to_vec(),
            comm_policies: if comm {
                comm_policies.to_vec()
            } else {
                Vec::new()
            },
            robots: DEFAULT_ROBOTS,
            extra_maps: Vec::new(),
        });
        format!("{} episodes, {} rows", plan.episodes.len(), plan.n_rows())
    };
    let baselines: Vec<PolicyKind> = DEFAULT_POLICIES
        .into_iter()
        .filter(|p| !p.is_learned())
        .collect();
    let comm_baselines = [PolicyKind::Nf];
    let sizes_of = |p: usize, c: usize| {
        if comm {
            format!("(P = {p}, C = {c})")
        } else {
            format!("(P = {p})")
        }
    };
    format!(
        "Without --maps and checkpoints {}: {}; with both checkpoints {}: {}.",
        sizes_of(baselines.len(), comm_baselines.len()),
        count(&baselines, &comm_baselines),
        sizes_of(DEFAULT_POLICIES.len(), DEFAULT_COMM_POLICIES.len()),
        count(&DEFAULT_POLICIES, &DEFAULT_COMM_POLICIES)
    )
}

/// `text` wrapped at [`HELP_WIDTH`]: the first line after `first`, the others after `rest`.
fn wrap(first: &str, rest: &str, text: &str) -> String {
    let mut out = String::new();
    let mut line = first.to_string();
    let mut empty = true;
    for word in text.split(' ') {
        if !empty && line.len() + 1 + word.len() > HELP_WIDTH {
            out.push_str(line.trim_end());
            out.push('\n');
            line = rest.to_string();
            empty = true;
        }
        if !empty {
            line.push(' ');
        }
        line.push_str(word);
        empty = false;
    }
    out.push_str(line.trim_end());
    out.push('\n');
    out
}
