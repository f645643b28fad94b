//! `dme train --compare DIR...`: several training runs (seeds of one recipe, ablations,
//! sweep points) side by side: their validation curves in one figure and a table of each
//! run's best and last validation score, with the mean and 95 % interval across the runs.

use super::{EVAL_FILE, PROGRESS_FILE, RUN_FILE, TrainSetup};
use crate::stats::Summary;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// The validation curve of the run in `dir`: its complete evaluation rounds' scores
/// (geometric-mean distance ratio against nearest frontier), by training episode.
pub(super) fn validation_curve(dir: &Path) -> Result<Vec<(f64, f64)>> {
    let setup = read_setup(dir)?;
    Ok(trainer::process::recorded_rounds(&dir.join(EVAL_FILE))?
        .iter()
        .filter(|r| r.episodes == setup.plan.eval_episodes())
        .map(|r| (f64::from(r.episode), r.score))
        .collect())
}

fn read_setup(dir: &Path) -> Result<TrainSetup> {
    let path = dir.join(RUN_FILE);
    serde_json::from_str(
        &std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))
}

/// One run's line of the comparison table.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct RunLine {
    /// The run directory's name.
    pub label: String,
    /// Validation rounds recorded.
    pub rounds: usize,
    /// The best (lowest) score and the episode it was measured after.
    pub best: Option<(f64, f64)>,
    /// The last score and its episode.
    pub last: Option<(f64, f64)>,
    /// Trainer wall time of the latest session, seconds (progress.json).
    pub wall_s: Option<f64>,
}

impl RunLine {
    fn of(label: String, curve: &[(f64, f64)], wall_s: Option<f64>) -> Self {
        let best = curve
            .iter()
            .copied()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(e, s)| (s, e));
        let last = curve.last().map(|&(e, s)| (s, e));
        Self {
            label,
            rounds: curve.len(),
            best,
            last,
            wall_s,
        }
    }
}

/// The comparison table in Markdown: one line per run, then the mean and 95 % interval of
/// the best and of the last scores across the runs (Student's t over the runs).
pub(super) fn table(lines: &[RunLine]) -> String {
    let score =
        |v: Option<(f64, f64)>| v.map_or("-".to_string(), |(s, e)| format!("{s:.3} (ep {e:.0})"));
    let mut out = String::from(
        "| run | validations | best score (episode) | last score (episode) | trainer wall time |\n\
         | --- | --- | --- | --- | --- |\n",
    );
    for l in lines {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            l.label,
            l.rounds,
            score(l.best),
            score(l.last),
            l.wall_s
                .map_or("-".to_string(), |w| format!("{:.0} min", w / 60.0))
        ));
    }
    let across = |pick: fn(&RunLine) -> Option<(f64, f64)>| {
        let v: Vec<f64> = lines.iter().filter_map(pick).map(|(s, _)| s).collect();
        match Summary::of(&v) {
            Some(s) => match s.ci95 {
                Some(h) => format!("{:.3} [{:.3}, {:.3}]", s.mean, s.mean - h, s.mean + h),
                None => format!("{:.3} (one run)", s.mean),
            },
            None => "-".to_string(),
        }
    };
    out.push_str(&format!(
        "| mean [95 % interval] over {} runs | | {} | {} | |\n",
        lines.len(),
        across(|l| l.best),
        across(|l| l.last)
    ));
    out
}

/// `dme train --compare DIR...`: the runs' validation curves in one figure, and the table.
pub(super) fn compare(dirs: &[PathBuf], png: &Path) -> Result<()> {
    let mut runs = Vec::new();
    let mut lines = Vec::new();
    for d in dirs {
        let label = d.file_name().map_or_else(
            || d.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let points = validation_curve(d)?;
        let wall_s = std::fs::read_to_string(d.join(PROGRESS_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["wall_s"].as_f64());
        lines.push(RunLine::of(label.clone(), &points, wall_s));
        runs.push(crate::plot::RunCurve { label, points });
    }
    if let Some(parent) = png.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    crate::plot::runs_figure(&runs, "Validation during training", png)?;
    println!(
        "Validation score: the geometric mean over the validation episodes of distance / nf's distance (below 1: shorter than nf).\n"
    );
    print!("{}", table(&lines));
    println!("\nwrote {}", png.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_gives_each_runs_best_and_last_and_the_interval_across_runs() {
        let a = RunLine::of("a".into(), &[(50.0, 1.2), (100.0, 0.9), (150.0, 1.0)], None);
        let b = RunLine::of("b".into(), &[(50.0, 1.1), (100.0, 1.3)], Some(600.0));
        assert_eq!(a.best, Some((0.9, 100.0)));
        assert_eq!(a.last, Some((1.0, 150.0)));
        assert_eq!(b.best, Some((1.1, 50.0)));
        let t = table(&[a, b]);
        assert!(
            t.contains("| a | 3 | 0.900 (ep 100) | 1.000 (ep 150) | - |"),
            "{t}"
        );
        assert!(
            t.contains("| b | 2 | 1.100 (ep 50) | 1.300 (ep 100) | 10 min |"),
            "{t}"
        );
        // Best scores 0.9 and 1.1: mean 1.0, sd 0.1414, t(1) = 12.706: half-width 1.2706.
        assert!(t.contains("| 1.000 [-0.271, 2.271] |"), "{t}");
        let empty = RunLine::of("c".into(), &[], None);
        assert!(table(&[empty]).contains("| c | 0 | - | - | - |"));
    }
}
