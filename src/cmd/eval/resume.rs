//! Resuming an output directory: `settings.json` must match the settings of this run
//! (a new learned policy may join), and `episodes.csv` tells what is done, what can be
//! copied from an episode another experiment ran, and what is left to run.

use super::plan::Plan;
use super::rows::{self, CsvWriter};
use super::setup::{EpisodeSettings, Setup};
use super::{CSV_FILE, SETTINGS_FILE};
use anyhow::{Context, Result};
use shared::config::PolicyKind;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The settings of a directory that already holds episodes (`theirs`) and of this run
/// (`ours`): an error naming what differs, or the merged settings. Everything must be
/// equal, except that a learned policy new to the directory adds its checkpoint; a policy
/// whose checkpoint weights changed is an error (its old rows would mix with new ones). The
/// weights identify a checkpoint, not where it was: the same weights found elsewhere (a
/// run started from another checkout) are accepted, and their path is updated.
pub(super) fn merge_settings(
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
    let (old, new) = (
        old.as_object().cloned().unwrap_or_default(),
        new.as_object().cloned().unwrap_or_default(),
    );
    let keys: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    let shown = |v: Option<&serde_json::Value>| v.map_or("absent".to_string(), |v| v.to_string());
    let mut differ: Vec<String> = keys
        .into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| {
            format!(
                "{k}: {} there, {} now",
                shown(old.get(k)),
                shown(new.get(k))
            )
        })
        .collect();
    let mut merged = theirs.clone();
    for (policy, id) in &ours.checkpoints {
        match theirs.checkpoints.get(policy) {
            Some(old_id) if old_id.weights_fnv1a64 != id.weights_fnv1a64 => differ.push(format!(
                "the {policy} checkpoint: {} (weights {}) there, {} (weights {}) now; \
                 --rerun {policy} drops its rows and plays them again",
                old_id.path, old_id.weights_fnv1a64, id.path, id.weights_fnv1a64
            )),
            _ => {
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

/// The settings to write to `settings.json` (`None`: it already holds them), checked
/// against the settings an earlier run of this directory used (see [`merge_settings`]).
/// The checkpoints of the `rerun` policies are forgotten first: their rows are dropped.
fn settings_to_write(
    out: &Path,
    settings: &EpisodeSettings,
    rerun: &[PolicyKind],
) -> Result<Option<EpisodeSettings>> {
    let path = out.join(SETTINGS_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let on_disk: EpisodeSettings = serde_json::from_str(&text).with_context(|| {
                format!(
                    "parsing {} (written by another version of dme eval? use another --out)",
                    path.display()
                )
            })?;
            let mut theirs = on_disk.clone();
            for p in rerun {
                theirs.checkpoints.remove(p.name());
            }
            let merged = merge_settings(&theirs, settings).map_err(|why| {
                anyhow::anyhow!(
                    "{} holds episodes run with other settings ({why}); use another --out or the same settings",
                    out.display()
                )
            })?;
            Ok((merged != on_disk).then_some(merged))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Some(settings.clone())),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// The state of the output directory when the evaluation starts.
pub(super) struct Resumed {
    /// `DIR/episodes.csv`.
    pub(super) csv_path: PathBuf,
    /// Warnings about the CSV (cut-off or unreadable lines).
    pub(super) warnings: Vec<String>,
    /// What is done, copied and left to run.
    pub(super) work: rows::ResumeWork,
    /// The open CSV, with the copied rows already appended.
    pub(super) writer: CsvWriter,
}

/// Creates or reopens the output directory: checks its settings, loads `episodes.csv`,
/// drops the rows of the `rerun` policies, works out what is left and appends the rows
/// that can be copied. Nothing is changed on disk unless the settings check passes; the
/// rows are dropped before the new settings are written, so an interruption in between
/// leaves a directory that the same command resumes.
pub(super) fn resume_output(
    out: &Path,
    plan: &Plan,
    setup: &Setup,
    rerun: &[PolicyKind],
) -> Result<Resumed> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let new_settings = settings_to_write(out, &setup.settings, rerun)?;
    let csv_path = out.join(CSV_FILE);
    let mut loaded = rows::load(&csv_path)?;
    let mut warnings = Vec::new();
    if !rerun.is_empty() {
        let before = loaded.rows.len();
        loaded.rows.retain(|r| !rerun.contains(&r.key.run.policy));
        let dropped = before - loaded.rows.len();
        if dropped > 0 {
            rows::rewrite(&csv_path, &loaded.rows)?;
        }
        let names: Vec<&str> = rerun.iter().map(|p| p.name()).collect();
        warnings.push(format!(
            "--rerun {}: dropped {dropped} rows of {}; they run again",
            names.join(","),
            csv_path.display()
        ));
    }
    if let Some(merged) = new_settings {
        let path = out.join(SETTINGS_FILE);
        std::fs::write(&path, serde_json::to_string_pretty(&merged)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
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
