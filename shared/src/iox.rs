//! Run isolation for iceoryx2: the config, node and service names every process of a run
//! derives from the run id, so parallel runs never see each other.
//!
//! This is the one place outside the binaries' `ipc` modules that names iceoryx2 types; it
//! holds no ports and does no messaging, only the derivation that all processes must agree
//! on (prefix, root path, service names), the retrying open every process that joins the
//! server's services needs, and the removal of what a finished or killed run left.

use crate::msg::{iox_prefix, service_name};
use crate::rundir::iox_root;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// Why a run's iceoryx2 identity could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum IoxSetupError {
    /// The run id does not make a valid file prefix or root path.
    #[error("run id {0:?} does not make a valid iceoryx2 prefix or root path")]
    RunId(String),
    /// A node or service name is not valid.
    #[error("invalid iceoryx2 name {0:?}")]
    Name(String),
    /// The node could not be created.
    #[error("creating iceoryx2 node {name} for run {run_id}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// Run id.
        run_id: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A service the world server creates did not become available in time.
    #[error("opening service {service}: gave up after {waited:?}: {reason}")]
    Open {
        /// The service name.
        service: String,
        /// How long the opener retried.
        waited: std::time::Duration,
        /// What iceoryx2 said the last time.
        reason: String,
    },
}

/// How long [`open_with_retry`] keeps retrying to open a service the server creates.
pub const OPEN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);
/// First pause between attempts to open a service; it doubles after every failed attempt up
/// to [`OPEN_RETRY_MAX`]. The server creates its services within milliseconds of the robots'
/// start, so a fixed pause of 10 ms cost every run up to that much at its start.
const OPEN_RETRY: std::time::Duration = std::time::Duration::from_micros(250);
/// Longest pause between attempts to open a service.
const OPEN_RETRY_MAX: std::time::Duration = std::time::Duration::from_millis(10);

/// Calls `open` (the opening of service `what`) until it succeeds or [`OPEN_TIMEOUT`]
/// passes: the processes of a run start concurrently, and the server creates the services.
pub fn open_with_retry<T, E: std::fmt::Debug>(
    what: &str,
    open: impl FnMut() -> Result<T, E>,
) -> Result<T, IoxSetupError> {
    retry_open(what, open, std::thread::sleep)
}

/// [`open_with_retry`], pausing with `sleep` between attempts.
fn retry_open<T, E: std::fmt::Debug>(
    what: &str,
    mut open: impl FnMut() -> Result<T, E>,
    mut sleep: impl FnMut(std::time::Duration),
) -> Result<T, IoxSetupError> {
    let t0 = std::time::Instant::now();
    let mut pause = OPEN_RETRY;
    loop {
        match open() {
            Ok(v) => return Ok(v),
            Err(e) if t0.elapsed() > OPEN_TIMEOUT => {
                return Err(IoxSetupError::Open {
                    service: what.to_string(),
                    waited: t0.elapsed(),
                    reason: format!("{e:?}"),
                });
            }
            Err(_) => {
                sleep(pause);
                pause = (pause * 2).min(OPEN_RETRY_MAX);
            }
        }
    }
}

/// The iceoryx2 configuration of run `run_id`: its own prefix and root path, nothing read
/// from disk (a stray `config/iceoryx2.toml` in the working directory is ignored).
pub fn run_config(run_id: &str) -> Result<Config, IoxSetupError> {
    let bad = || IoxSetupError::RunId(run_id.to_string());
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(iox_prefix(run_id).as_bytes()).map_err(|_| bad())?;
    cfg.global
        .set_root_path(&Path::new(iox_root(run_id).as_bytes()).map_err(|_| bad())?);
    // No scans for dead nodes when a node is created or dropped or a service is opened: a
    // run's root is its own, and the launcher cleans up after a run whose processes did not
    // all exit cleanly (`remove_run`). Each scan reads and parses the details of every node
    // of the run, so the processes of a 16-robot run spent most of their start there.
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    Ok(cfg)
}

/// A node of run `run_id` named `name`. Signal handling is left to the OS, so SIGTERM and
/// SIGINT keep their default effect; the launcher cleans up after killed processes.
pub fn node(run_id: &str, name: &str) -> Result<Node<ipc::Service>, IoxSetupError> {
    let cfg = run_config(run_id)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|_| IoxSetupError::Name(name.to_string()))?)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IoxSetupError::Node {
            name: name.to_string(),
            run_id: run_id.to_string(),
            reason: format!("{e:?}"),
        })
}

/// The service name `dme/<run>/<suffix>`.
pub fn svc(run_id: &str, suffix: &str) -> Result<ServiceName, IoxSetupError> {
    let name = service_name(run_id, suffix);
    ServiceName::new(&name).map_err(|_| IoxSetupError::Name(name))
}

/// Where iceoryx2 keeps its shared-memory objects.
const SHM_DIR: &str = "/dev/shm";

/// Removes what run `run_id` left in iceoryx2: the resources of its dead nodes, then every
/// `/dev/shm` object with the run's prefix (including the node counter iceoryx2 0.10 always
/// leaves behind). Call it only when no process of the run is alive.
pub fn remove_run(run_id: &str) {
    if let Ok(node) = node(run_id, "cleanup") {
        let _ = node.try_cleanup_dead_nodes();
    }
    remove_run_shm(run_id);
}

/// Removes every `/dev/shm` object with the prefix of run `run_id`, and nothing else: after
/// a run whose processes all exited cleanly (each removed its own node and ports), this is
/// all that is left, and it spares [`remove_run`]'s creation of a node (a few ms).
pub fn remove_run_shm(run_id: &str) {
    let prefix = iox_prefix(run_id);
    if let Ok(entries) = std::fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// The `/dev/shm` objects of run `run_id` that still exist.
pub fn leftovers(run_id: &str) -> Vec<String> {
    let prefix = iox_prefix(run_id);
    std::fs::read_dir(SHM_DIR)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_is_retried_with_pauses_that_double_up_to_the_longest() {
        let mut calls = 0;
        let mut pauses = Vec::new();
        let opened = retry_open(
            "test/service",
            || {
                calls += 1;
                if calls < 9 { Err("not yet") } else { Ok(calls) }
            },
            |d| pauses.push(d.as_micros()),
        );
        assert_eq!(opened.expect("opens on the ninth attempt"), 9);
        assert_eq!(calls, 9, "no attempt after the one that succeeded");
        assert_eq!(pauses, [250, 500, 1000, 2000, 4000, 8000, 10_000, 10_000]);
    }
}
