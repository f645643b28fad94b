//! Live view and recordings of exploration runs with [Rerun](https://rerun.io).
//!
//! Every process of a run logs its own share of one Rerun recording per episode: the world
//! server logs the ground truth, the true poses and trails, each robot's committed target
//! and path, the radio links, the messages sent and the team's metrics; each robot process
//! logs its own belief map, frontier cells and (learned policies) the 8 sector
//! probabilities of each decision. Rerun shows data of one application id and recording id
//! as one recording, whichever process sent it.
//!
//! The launcher writes a [`VizConfig`] into the run directory ([`VizConfig::write_into`]) when
//! `--rerun`, `--rerun-connect` or `--rerun-save` is given; the processes read it at start.
//! Before each episode the world server writes an [`EpisodeRecording`] (which recording the
//! episode goes to, and whether it is logged at all), which the robots read when the episode
//! starts. With a viewer the processes stream to it over gRPC; with a file each process writes
//! a part (`DIR/RECORDING/ROLE.rrd`) and the launcher merges the parts into one `.rrd`
//! ([`rrd::merge`]).
//!
//! The Rerun SDK is about 400 crates, so it is behind this crate's `rerun` feature (the
//! root package's `rerun` feature). Without it [`Recorder::open`] fails with
//! [`VizError::NotBuilt`], and everything else here still works.
//!
//! Logging reads the run's state and never feeds back into it: results are the same with
//! and without a recording (a test checks `result.json`).

pub mod entity;
pub mod paint;

#[cfg(feature = "rerun")]
mod rec;
#[cfg(feature = "rerun")]
pub mod rrd;

#[cfg(not(feature = "rerun"))]
mod off;

#[cfg(not(feature = "rerun"))]
pub use off::{Recorder, check_connect, merge, spawn_viewer};
#[cfg(feature = "rerun")]
pub use rec::{Recorder, check_connect, spawn_viewer};
#[cfg(feature = "rerun")]
pub use rrd::merge;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file, in the run directory, holding the run's [`VizConfig`].
pub const CONFIG_FILE: &str = "viz.json";

/// The file, in the run directory, holding the current episode's [`EpisodeRecording`].
pub const EPISODE_FILE: &str = "viz-episode.json";

/// Default ticks between two belief maps of one robot (poses, targets, links and metrics are
/// logged at every tick).
pub const DEFAULT_MAP_EVERY: u32 = 10;

/// The Rerun application id of every recording.
pub const APPLICATION_ID: &str = "dme";

/// The Rerun release this crate is built against; the viewer should be the same
/// (`pip install rerun-sdk==0.36.3`).
pub const RERUN_VERSION: &str = "0.36.3";

/// True if this build can log to Rerun (the `rerun` feature).
pub const fn enabled() -> bool {
    cfg!(feature = "rerun")
}

/// Why logging could not be set up or finished.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VizError {
    /// This binary was built without the `rerun` feature.
    #[error(
        "this dme was built without Rerun support; rebuild with `cargo build --release --features rerun`"
    )]
    NotBuilt,
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A configuration file is not valid JSON of the expected shape.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: serde_json::Error,
    },
    /// The Rerun SDK refused (a bad address, a sink that could not be opened, a flush that
    /// failed).
    #[error("rerun: {0}")]
    Rerun(String),
    /// A recording could not be decoded or encoded.
    #[error("{path}: {reason}")]
    Rrd {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

/// Where a run's processes send their data, and how much they log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VizConfig {
    /// A viewer's gRPC address (`rerun+http://HOST:PORT/proxy`) to stream to.
    pub connect: Option<String>,
    /// The directory each process writes its parts into (`DIR/RECORDING/ROLE.rrd`), merged
    /// by the launcher at the end.
    pub parts_dir: Option<PathBuf>,
    /// Ticks between two belief maps of one robot (at least 1).
    pub map_every: u32,
    /// The prefix of the recording ids (the run id, unless the launcher chose another).
    pub recording_prefix: String,
    /// In a training run, log every this many-th evaluation (its validation episodes);
    /// 0 logs none. Other runs log every episode.
    pub eval_every: u32,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &str) -> Result<Option<T>, VizError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(VizError::Io {
                path: path.to_string(),
                source,
            });
        }
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|source| VizError::Json {
            path: path.to_string(),
            source,
        })
}

fn write_json<T: Serialize>(path: &str, value: &T) -> Result<(), VizError> {
    let text = serde_json::to_string(value).map_err(|source| VizError::Json {
        path: path.to_string(),
        source,
    })?;
    // Written whole and renamed, so a reader never sees half a file.
    let tmp = format!("{path}.tmp");
    let io = |source| VizError::Io {
        path: path.to_string(),
        source,
    };
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

impl VizConfig {
    /// The config file of run `run_id`.
    pub fn path(run_id: &str) -> String {
        format!("{}{CONFIG_FILE}", shared::rundir::run_dir(run_id))
    }

    /// The config of run `run_id`, or `None` if the run logs nothing.
    pub fn read(run_id: &str) -> Result<Option<Self>, VizError> {
        read_json(&Self::path(run_id))
    }

    /// Writes the config into directory `dir` (the launcher's run directory, before any
    /// process starts).
    pub fn write_into(&self, dir: &Path) -> Result<(), VizError> {
        write_json(&dir.join(CONFIG_FILE).to_string_lossy(), self)
    }

    /// The recording id of the episode with key `key` (an episode index, or a training
    /// evaluation's name).
    pub fn recording_id(&self, key: &str) -> String {
        format!("{}-{key}", self.recording_prefix)
    }
}

/// What [`merge`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MergeStats {
    /// Part files read.
    pub parts: usize,
    /// Messages written.
    pub messages: u64,
    /// Parts that ended early (a process killed while writing): their messages up to the
    /// damage are kept. Each entry is the part and what the decoder said.
    pub damaged: Vec<(PathBuf, String)>,
}

/// Which recording the current episode goes to, written by the world server before the
/// episode starts and read by the robots when it starts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeRecording {
    /// The Rerun recording id.
    pub recording_id: String,
    /// False if this episode is not logged (training episodes between logged evaluations).
    pub log: bool,
}

impl EpisodeRecording {
    /// The episode file of run `run_id`.
    pub fn path(run_id: &str) -> String {
        format!("{}{EPISODE_FILE}", shared::rundir::run_dir(run_id))
    }

    /// Writes the file for run `run_id`.
    pub fn write(&self, run_id: &str) -> Result<(), VizError> {
        write_json(&Self::path(run_id), self)
    }

    /// The current episode's recording of run `run_id` (`None` before the server wrote one).
    pub fn read(run_id: &str) -> Result<Option<Self>, VizError> {
        read_json(&Self::path(run_id))
    }
}

/// Which process logs: its part file is named after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The world server.
    Server,
    /// The robot process of this index.
    Robot(usize),
}

impl Role {
    /// The file name of this role's part of a recording.
    pub fn part_name(self) -> String {
        match self {
            Role::Server => "server.rrd".to_string(),
            Role::Robot(i) => format!("robot-{i}.rrd"),
        }
    }
}

/// The Rerun gRPC address of a viewer listening on `host:port`.
pub fn grpc_url(host: &str, port: u16) -> String {
    format!("rerun+http://{host}:{port}/proxy")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_and_a_missing_file_is_none() {
        let dir = std::env::temp_dir().join(format!("viz-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let cfg = VizConfig {
            connect: Some(grpc_url("127.0.0.1", 9876)),
            parts_dir: Some(dir.join("parts")),
            map_every: 7,
            recording_prefix: "run-x".into(),
            eval_every: 2,
        };
        cfg.write_into(&dir).expect("write");
        let path = dir.join(CONFIG_FILE).to_string_lossy().into_owned();
        let back: Option<VizConfig> = read_json(&path).expect("read");
        assert_eq!(back, Some(cfg.clone()));
        assert_eq!(cfg.recording_id("episode-3"), "run-x-episode-3");
        let missing: Option<VizConfig> =
            read_json(&dir.join("nothing.json").to_string_lossy()).expect("missing is fine");
        assert_eq!(missing, None);
        std::fs::write(dir.join("bad.json"), "{\"connect\": 3}").expect("write bad");
        let bad: Result<Option<VizConfig>, _> = read_json(&dir.join("bad.json").to_string_lossy());
        assert!(matches!(bad, Err(VizError::Json { .. })), "{bad:?}");
        std::fs::remove_dir_all(&dir).expect("clean");
    }

    #[test]
    fn part_names_differ_per_role() {
        assert_eq!(Role::Server.part_name(), "server.rrd");
        assert_eq!(Role::Robot(2).part_name(), "robot-2.rrd");
        assert_ne!(Role::Robot(0).part_name(), Role::Robot(1).part_name());
    }
}
