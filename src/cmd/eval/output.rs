//! The outputs of a finished evaluation: the rows of the plan aggregated into one table
//! file per experiment, the figures, `report.md`, `eval.json`, and the terminal summary.

use super::aggregate::{self, Lookup, Results};
use super::args::EvalArgs;
use super::plan::{Experiment, FIG_DISTANCE, FIG_SCALING, Plan, encoding_name};
use super::report::{self, MapFacts, ReportInput, Sections, TableContext};
use super::rows;
use super::runner::RunStats;
use super::setup::{EpisodeSettings, Setup};
use super::suite::{EpisodeLimits, SuiteDef};
use super::{CSV_FILE, EVAL_JSON_FILE, REPORT_FILE};
use crate::plot;
use crate::stats;
use anyhow::{Context, Result};
use serde::Serialize;
use shared::config::{PolicyKind, Schedule};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Longest map name in a figure's category label.
const MAX_LABEL_NAME: usize = 10;

/// The label of a map along the distance figure's x axis: its id and the first word of a
/// short name with several (the family of a generated map, `houseexpo`) or the start of
/// its name.
fn category_label(maps: &[MapFacts], id: usize) -> String {
    let Some(m) = maps.iter().find(|m| m.id == id) else {
        return id.to_string();
    };
    let name = match m.name.split_once(' ') {
        Some((first, _)) => first.to_string(),
        None => m.name.chars().take(MAX_LABEL_NAME).collect(),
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

/// `k = 3` or `k = 0 to 9` for the suite map indices `range`.
fn index_range(range: std::ops::Range<usize>) -> String {
    match range.len() {
        0 => "none".to_string(),
        1 => format!("k = {}", range.start),
        _ => format!("k = {} to {}", range.start, range.end - 1),
    }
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

/// `experiment 3`, `experiments 1 and 2`, `experiments 1 to 3` or `experiments 1, 2 and 4`.
fn experiments_phrase(experiments: &[Experiment]) -> String {
    let numbers: Vec<usize> = experiments.iter().map(|e| e.number()).collect();
    match numbers.as_slice() {
        [] => "no experiment".to_string(),
        [one] => format!("experiment {one}"),
        [first, .., last] if numbers.len() > 2 && last - first + 1 == numbers.len() => {
            format!("experiments {first} to {last}")
        }
        [init @ .., last] => {
            let init: Vec<String> = init.iter().map(usize::to_string).collect();
            format!("experiments {} and {last}", init.join(", "))
        }
    }
}

/// The episode limits in the report: `at most 100 rounds and 20000 ticks per episode`, or
/// the per-map budget, with the suite's reason when they are the suite's.
fn limits_sentence(limits: &EpisodeLimits, suite: &SuiteDef) -> String {
    let mut text = format!("{} per episode", limits.describe());
    if limits.per_map() {
        text.push_str(" (each map's limit is in the map table)");
    }
    if *limits == suite.limits && !suite.limits_note.is_empty() {
        text.push_str(&format!(" ({})", suite.limits_note));
    }
    text
}

fn setup_lines(args: &EvalArgs, setup: &Setup, plan: &Plan) -> Vec<String> {
    let s = &setup.settings;
    let sizes = &plan.input.sizes;
    let experiments = sizes.experiment_list();
    let except = |skip: Experiment| -> Vec<Experiment> {
        experiments.iter().copied().filter(|&e| e != skip).collect()
    };
    let schedule = match s.schedule {
        Schedule::Rounds => "rounds (the paper's Algorithm 1: all robots decide together)",
        Schedule::Async => "async (each robot decides when its own macro-action ends)",
    };
    let counts: Vec<String> = sizes.robot_counts.iter().map(u32::to_string).collect();
    let scaling_part = if sizes.has(Experiment::Scaling) {
        format!(
            "; experiment 4 varies the team over {{{}}}",
            counts.join(", ")
        )
    } else {
        String::new()
    };
    let comm_part = if sizes.has(Experiment::Comm) {
        "; experiment 3 compares NC, CC (maps within D2) and LC, CC and LC each with full and delta map encodings"
    } else {
        ""
    };
    let comm_methods = if sizes.has(Experiment::Comm) {
        format!(
            "; {} (experiment 3)",
            if plan.input.comm_policies.is_empty() {
                "none".to_string()
            } else {
                names(&plan.input.comm_policies).join(", ")
            }
        )
    } else {
        String::new()
    };
    let distance_maps = sizes.maps_of(Experiment::Distance);
    let map_ranges: Vec<String> = sizes
        .experiments
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let other = e.experiment != Experiment::Distance
                && (e.maps.start >= distance_maps.end || e.maps.end <= distance_maps.start);
            format!(
                "{} for {}{}",
                index_range(e.maps.clone()),
                if i == 0 {
                    format!("experiment {}", e.experiment.number())
                } else {
                    e.experiment.number().to_string()
                },
                if other {
                    " (other maps, as in the paper)"
                } else {
                    ""
                }
            )
        })
        .collect();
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
            "Schedule {schedule}; {}; an episode ends when the team has sensed {:.0} % of the reachable free cells.",
            limits_sentence(&setup.limits, setup.suite),
            100.0 * s.coverage_target
        ),
        format!(
            "Robots: {} in {}{scaling_part}; one OS process per robot plus the world server, over iceoryx2 shared memory.",
            plan.input.robots,
            experiments_phrase(&except(Experiment::Scaling))
        ),
        format!(
            "Communication: LC with D1 {} and D2 {} cells and full map messages in {}{comm_part}; periodic exchange every {} ticks, no dropout, no line-of-sight blocking.",
            s.d1,
            s.d2,
            experiments_phrase(&except(Experiment::Comm)),
            s.comm_period
        ),
        format!(
            "Sensor: range {} cells, {} beams, field of view {} degrees, range noise sd {} cells; planner over known-free cells.",
            s.sensor.range, s.sensor.beams, s.sensor.fov_deg, s.sensor.noise_std
        ),
        format!(
            "Methods: {} ({}){comm_methods}. Checkpoints: {}.",
            names(&plan.input.policies).join(", "),
            experiments_phrase(&except(Experiment::Comm)),
            checkpoints.join(", ")
        ),
        format!(
            "Maps: {}; {}{}.",
            setup.suite.maps.describe(),
            map_ranges.join(", "),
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

/// Everything the outputs are written from.
pub(super) struct Finished<'a> {
    pub(super) args: &'a EvalArgs,
    pub(super) command: &'a str,
    pub(super) setup: &'a Setup,
    pub(super) plan: &'a Plan,
    pub(super) maps: &'a [MapFacts],
    pub(super) warnings: &'a [String],
    pub(super) work: &'a rows::ResumeWork,
    pub(super) stats: &'a RunStats,
    pub(super) started: Instant,
}

/// Category labels of the distance figure are ids only when there are more maps than this.
const MAX_NAMED_CATEGORIES: usize = 12;
/// The y axis of both figures.
const DISTANCE_AXIS: &str = "distance travelled by the team (m)";

/// A summary as the figures draw it.
fn estimate(s: &stats::Summary) -> plot::Estimate {
    plot::Estimate {
        mean: s.mean,
        ci95: s.ci95,
    }
}

/// One series per method from `cells[position][method]`.
fn series(policies: &[PolicyKind], cells: &[Vec<Option<stats::Summary>>]) -> Vec<plot::Series> {
    policies
        .iter()
        .enumerate()
        .map(|(j, &policy)| plot::Series {
            policy,
            values: cells
                .iter()
                .map(|row| row[j].as_ref().map(estimate))
                .collect(),
        })
        .collect()
}

/// Draws the figures of the suite's experiments: `fig_distance.png`, `fig_scaling.png`.
fn write_figures(f: &Finished<'_>, results: &Results) -> Result<()> {
    if let Some(d) = &results.distance {
        distance_figure(f, d)?;
    }
    if let Some(s) = &results.scaling {
        scaling_figure(f, s)?;
    }
    Ok(())
}

/// Figure 2: the distance per map and method.
fn distance_figure(f: &Finished<'_>, d: &aggregate::DistanceResults) -> Result<()> {
    let plan = f.plan;
    let categories: Vec<String> = if d.map_ids.len() <= MAX_NAMED_CATEGORIES {
        d.map_ids
            .iter()
            .map(|&id| category_label(f.maps, id))
            .collect()
    } else {
        d.map_ids.iter().map(usize::to_string).collect()
    };
    let distance_subtitle = format!(
        "{} robots, LC; bars: mean over {} start configurations, whiskers: 95 % confidence interval (Student's t)",
        plan.input.robots, plan.input.sizes.starts
    );
    plot::bar_figure(
        &series(&d.policies, &d.cells),
        &categories,
        plot::FigureText {
            title: "Distance travelled per map and method",
            subtitle: &distance_subtitle,
            x_desc: "map (id and family or name; see the map table in report.md)",
            y_desc: DISTANCE_AXIS,
        },
        &f.args.out.join(FIG_DISTANCE),
    )
}

/// Figure 3: the distance against the number of robots.
fn scaling_figure(f: &Finished<'_>, s: &aggregate::ScalingResults) -> Result<()> {
    let plan = f.plan;
    let scaling_subtitle = format!(
        "LC; points: mean over {} x {} start configurations, whiskers: 95 % confidence interval (Student's t)",
        plural(plan.maps_of(Experiment::Scaling).len(), "map"),
        plan.input.sizes.starts
    );
    plot::line_figure(
        &s.robot_counts,
        &series(&s.policies, &s.cells),
        plot::FigureText {
            title: "Distance travelled against the number of robots",
            subtitle: &scaling_subtitle,
            x_desc: "number of robots",
            y_desc: DISTANCE_AXIS,
        },
        &f.args.out.join(FIG_SCALING),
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
pub(super) fn write_outputs(f: &Finished<'_>, csv_path: &Path) -> Result<Results> {
    let (plan, setup, out) = (f.plan, f.setup, &f.args.out);
    let all_rows = rows::load(csv_path)?.rows;
    let lookup = Lookup::new(plan, rows::latest_by_key(&all_rows));
    let results = Results::compute(&lookup);
    let ctx = TableContext {
        maps: f.maps,
        starts: plan.input.sizes.starts,
        robots: plan.input.robots,
    };
    let sections = Sections::render(&results, plan.maps_of(Experiment::Scaling).len(), ctx);
    for (experiment, title, body) in sections.iter() {
        write_file(
            &out.join(experiment.table_file()),
            &report::table_file(title, body),
        )?;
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
        title: setup.suite.title,
        limits_per_map: setup.limits.per_map(),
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
        suite: setup.suite.name,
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
            rows_per_experiment: plan
                .input
                .sizes
                .experiment_list()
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

/// The terminal summary: the headline numbers and where the outputs are.
pub(super) fn print_summary(results: &Results, plan: &Plan, out: &Path, wall: f64) {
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
    if let Some(d) = &results.distance {
        headline("distance", &d.ranking);
    }
    if let Some(t) = &results.time {
        headline("time", &t.ranking);
        let reached: Vec<String> = t
            .reached
            .iter()
            .map(|(p, r)| format!("{} {}/{}", p.name(), r.reached, r.finished))
            .collect();
        println!("  reached   95 %: {}", reached.join(", "));
    }
    for t in results.comm.iter().flat_map(|c| &c.tables) {
        println!(
            "  comm      {} {}: LC saved {:.1} % of CC's data, travelled {:+.1} %",
            t.policy.name(),
            encoding_name(t.encoding),
            100.0 * t.saved.unwrap_or(0.0),
            100.0 * t.extra_distance.unwrap_or(0.0)
        );
    }
    let experiments = plan.input.sizes.experiment_list();
    let files: Vec<&str> = [REPORT_FILE, CSV_FILE]
        .into_iter()
        .chain(experiments.iter().map(|e| e.table_file()))
        .chain(experiments.iter().filter_map(|e| e.figure_file()))
        .chain([EVAL_JSON_FILE])
        .collect();
    println!("  wrote     {}/{{{}}}", out.display(), files.join(", "));
}
