//! The Rerun flags of `dme explore` and `dme train` (`--rerun`, `--rerun-connect`,
//! `--rerun-save`): checked before any process starts, turned into the run's
//! [`viz::VizConfig`], and, for a recording file, the processes' parts merged into it at
//! the end.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The port of a viewer that `--rerun` starts (Rerun's default).
const VIEWER_PORT: u16 = 9876;

/// Rerun flags (the binary must be built with `--features rerun`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RecordArgs {
    /// Stream the run live to a Rerun viewer, started for it (the `rerun` executable on
    /// PATH, from `pip install rerun-sdk==0.36.3`; a viewer already listening on port 9876
    /// is used instead). Needs a build with `--features rerun`.
    #[arg(long)]
    pub rerun: bool,
    /// Stream the run to the Rerun viewer listening at ADDR (`HOST:PORT`, or
    /// `rerun+http://HOST:PORT/proxy`) instead of starting one.
    #[arg(long, value_name = "ADDR")]
    pub rerun_connect: Option<String>,
    /// Record the run into FILE (`.rrd`; one recording per episode), to open later with
    /// `rerun FILE`. Works with or without a live viewer.
    #[arg(long, value_name = "FILE")]
    pub rerun_save: Option<PathBuf>,
    /// Ticks between two belief maps of a robot in the stream or recording (poses, targets,
    /// links and metrics are logged at every tick).
    #[arg(long, value_name = "TICKS", default_value_t = viz::DEFAULT_MAP_EVERY,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub rerun_map_every: u32,
}

/// A run being logged: its configuration for the processes and where its parts go.
#[derive(Debug)]
pub struct Recording {
    /// What the processes read from the run directory.
    pub cfg: viz::VizConfig,
    /// The recording file and the directory of its parts.
    save: Option<(PathBuf, PathBuf)>,
}

impl RecordArgs {
    /// True if any Rerun flag is given.
    pub fn wanted(&self) -> bool {
        self.rerun || self.rerun_connect.is_some() || self.rerun_save.is_some()
    }

    /// Checks the flags and prepares the run's logging (starting a viewer for `--rerun`);
    /// `None` if no flag is given. `prefix` names the recordings; `eval_every` is for
    /// training runs (log every this many-th evaluation). Nothing is started or written
    /// when the flags are bad.
    pub fn start(&self, prefix: &str, eval_every: u32) -> Result<Option<Recording>> {
        if !self.wanted() {
            return Ok(None);
        }
        if !viz::enabled() {
            bail!(
                "--rerun, --rerun-connect and --rerun-save need a dme built with Rerun: \
                 cargo build --release --features rerun (then run target/release/dme)"
            );
        }
        if self.rerun && self.rerun_connect.is_some() {
            bail!(
                "--rerun starts a viewer and --rerun-connect uses a running one: give one of them"
            );
        }
        let save = match &self.rerun_save {
            Some(file) => Some(prepare_save(file)?),
            None => None,
        };
        let connect = match (&self.rerun_connect, self.rerun) {
            (Some(addr), _) => Some(viz::check_connect(addr).context("--rerun-connect")?),
            (None, true) => Some(viz::spawn_viewer(VIEWER_PORT).context("--rerun")?),
            (None, false) => None,
        };
        Ok(Some(Recording {
            cfg: viz::VizConfig {
                connect,
                parts_dir: save.as_ref().map(|(_, parts)| parts.clone()),
                map_every: self.rerun_map_every,
                recording_prefix: prefix.to_string(),
                eval_every,
            },
            save,
        }))
    }
}

/// The absolute recording file for `file` and its parts directory (emptied).
fn prepare_save(file: &Path) -> Result<(PathBuf, PathBuf)> {
    if file.extension().is_none_or(|x| x != "rrd") {
        bail!(
            "--rerun-save {}: the file name must end in .rrd (the viewer opens files by their extension)",
            file.display()
        );
    }
    if file.is_dir() {
        bail!("--rerun-save {}: is a directory", file.display());
    }
    let parent = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent)
        .with_context(|| format!("--rerun-save: creating {}", parent.display()))?;
    let parent = parent
        .canonicalize()
        .with_context(|| format!("--rerun-save: {}", parent.display()))?;
    let name = file
        .file_name()
        .context("--rerun-save: the path has no file name")?;
    let file = parent.join(name);
    let mut parts = file.clone().into_os_string();
    parts.push(".parts");
    let parts = PathBuf::from(parts);
    if parts.exists() {
        std::fs::remove_dir_all(&parts)
            .with_context(|| format!("removing the stale parts {}", parts.display()))?;
    }
    Ok((file, parts))
}

impl Recording {
    /// Merges the processes' parts into the recording file (if one was asked for) and says
    /// where it is on stderr; the file is written even when an episode failed.
    pub fn finish(self) -> Result<()> {
        let Some((file, parts)) = self.save else {
            return Ok(());
        };
        if !parts.exists() {
            bail!(
                "--rerun-save {}: no episode was recorded (no process wrote its part)",
                file.display()
            );
        }
        let stats = viz::merge(&parts, &file)
            .with_context(|| format!("writing the recording {}", file.display()))?;
        for (part, why) in &stats.damaged {
            eprintln!(
                "dme: {} ended early ({why}); what it held before is in the recording",
                part.display()
            );
        }
        eprintln!(
            "dme: recording {} ({} parts, {} messages); open it with `rerun {}`",
            file.display(),
            stats.parts,
            stats.messages,
            file.display()
        );
        Ok(())
    }
}
