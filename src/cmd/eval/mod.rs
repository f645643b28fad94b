//! `dme eval`: an evaluation suite (the paper's four experiments of section IV on held-out
//! generated maps, or experiments 1 and 2 on the real maps), every episode a real process
//! group (world server plus one process per robot), several at once.
//!
//! The flow: check the policies (learned ones without a checkpoint are skipped) and every
//! map, build the deduplicated plan of the suite, resume from `episodes.csv` (skipping rows
//! already there), run what is left with a progress bar, then aggregate the rows of the
//! plan into Markdown tables, PNG figures, `eval.json` and `report.md`.

mod aggregate;
mod args;
mod output;
mod plan;
mod report;
mod resume;
mod rows;
mod runner;
mod setup;
mod suite;
#[cfg(test)]
mod tests;

pub use args::{EvalArgs, plan_help};
pub use suite::Suite;

use crate::launch;
use anyhow::{Context, Result, bail};
use output::{Finished, print_summary, write_outputs};
use plan::{Plan, RunKey, encoding_name};
use resume::resume_output;
use runner::{Job, RunnerOptions};
use setup::{Setup, check_maps};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File names inside the output directory.
const CSV_FILE: &str = "episodes.csv";
const SETTINGS_FILE: &str = "settings.json";
const EVAL_JSON_FILE: &str = "eval.json";
const REPORT_FILE: &str = "report.md";
const EPISODES_DIR: &str = "episodes";

/// The command line, quoted where a shell would need it; the program is named relative to
/// the current directory, or by its file name when it lies elsewhere, so that the reports
/// do not depend on where the build directory is.
fn command_line() -> String {
    std::env::args()
        .enumerate()
        .map(|(i, a)| if i == 0 { program_name(&a) } else { a })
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

/// How the command line names the program `argv0`.
fn program_name(argv0: &str) -> String {
    let path = Path::new(argv0);
    if !path.is_absolute() {
        return argv0.to_string();
    }
    let relative = crate::checkpoint::relative_to_cwd(path);
    if relative.is_absolute() {
        path.file_name()
            .map_or_else(|| argv0.to_string(), |n| n.to_string_lossy().into_owned())
    } else {
        format!("./{}", relative.display())
    }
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
    let mut resumed = resume_output(&args.out, &plan, &setup, &args.rerun)?;
    for w in &resumed.warnings {
        eprintln!("dme eval: warning: {w}");
    }
    let jobs: Vec<Job> = resumed
        .work
        .to_run
        .iter()
        .map(|episode| {
            let facts = maps
                .iter()
                .find(|m| m.id == episode.map_id)
                .with_context(|| format!("map {} was not checked", episode.run.map))?;
            Ok(Job {
                cfg: setup.episode_config(&episode.run, facts.limits),
                out_dir: episode_dir(&args.out, episode.map_id, &episode.run),
                episode: episode.clone(),
            })
        })
        .collect::<Result<_>>()?;
    eprintln!(
        "dme eval: suite {}{}, seed {}: {} episodes ({} rows) on {} maps; {} rows already in {}, {} copied from shared episodes, {} episodes to run, {} at once",
        setup.suite.name,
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
    print_summary(&results, &plan, &args.out, started.elapsed().as_secs_f64());
    Ok(())
}
