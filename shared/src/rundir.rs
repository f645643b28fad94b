//! Where a run keeps its files besides its shared memory: one runs root per user,
//! `/dev/shm/dme-iox2-<uid>/` (`/tmp/dme-iox2-<uid>/` where there is no `/dev/shm`), and under
//! it one directory per run (its config, plan, owner file and the iceoryx2 root path).
//!
//! The root lives on `/dev/shm`, a memory file system, because iceoryx2 writes a file for
//! every node, service and port under its root and syncs each one to disk: on a disk-backed
//! `/tmp` that was about 60 `fsync` calls and 20 ms per `dme explore` command.
//!
//! The root is per user so that a second user on the host can start runs of their own, and
//! so that nobody else can choose where a user's runs go: [`ensure_runs_root`] creates it
//! with mode 0700 and refuses one that is a symbolic link, belongs to another user or can be
//! written by others. The name is derived from the effective uid alone, not from
//! `$XDG_RUNTIME_DIR`, so that every process of a run (and a robot started by hand from
//! another shell, under `sudo -u`, or in a CI container without a login session) agrees on
//! it; the path stays short because iceoryx2 puts unix sockets under it (108 bytes at most).

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;
use std::sync::OnceLock;

/// Why the runs root cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunsRootError {
    /// Creating or inspecting it failed.
    #[error("runs root {path}: {source}")]
    Io {
        /// The root.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// It is a symbolic link or not a directory.
    #[error("runs root {path} is not a plain directory (a symbolic link or a file); remove it")]
    NotADirectory {
        /// The root.
        path: PathBuf,
    },
    /// Another user owns it.
    #[error(
        "runs root {path} belongs to uid {owner}, not to this user (uid {uid}); refusing to use it"
    )]
    NotOwned {
        /// The root.
        path: PathBuf,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        uid: u32,
    },
    /// Group or others may read, write or enter it.
    #[error(
        "runs root {path} has mode {mode:o}: others may reach it; expected 700 (chmod 700 it or remove it)"
    )]
    Permissive {
        /// The root.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
}

/// The effective uid of this process.
fn euid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

/// The parent of all of this user's run directories, `/dev/shm/dme-iox2-<uid>/` (or under
/// `/tmp` without `/dev/shm`).
pub fn runs_root() -> &'static str {
    static ROOT: OnceLock<String> = OnceLock::new();
    ROOT.get_or_init(|| root_for(euid(), std::path::Path::new("/dev/shm").is_dir()))
}

fn root_for(uid: u32, shm: bool) -> String {
    let base = if shm { "/dev/shm" } else { "/tmp" };
    format!("{base}/dme-iox2-{uid}/")
}

/// Creates the runs root if it is missing (mode 0700) and checks that it is a directory of
/// this user that nobody else can reach. Call it before creating a run directory.
pub fn ensure_runs_root() -> Result<(), RunsRootError> {
    check_root(runs_root(), euid())
}

fn check_root(root: &str, uid: u32) -> Result<(), RunsRootError> {
    // Without the trailing slash: with it, the lookups below would follow a symbolic link.
    let path = PathBuf::from(root.trim_end_matches('/'));
    let io = |source| RunsRootError::Io {
        path: path.clone(),
        source,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(e)),
    }
    let meta = std::fs::symlink_metadata(&path).map_err(io)?;
    if !meta.file_type().is_dir() {
        return Err(RunsRootError::NotADirectory { path });
    }
    if meta.uid() != uid {
        return Err(RunsRootError::NotOwned {
            path,
            owner: meta.uid(),
            uid,
        });
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(RunsRootError::Permissive { path, mode });
    }
    Ok(())
}

/// File, in the run directory of a training run, holding the actor's `NetConfig`.
pub const NET_FILE: &str = "net.json";
/// File, in the run directory of a training run, holding the trainer's `TrainConfig`.
pub const TRAIN_FILE: &str = "trainer.json";
/// File, in the run directory of a training run, holding its `TrainPlan`.
pub const PLAN_FILE: &str = "plan.json";
/// File, in a training run's output directory, holding its whole setup (configuration,
/// plan, trainer settings, network), which `dme train --resume` and `--replot` read.
pub const TRAIN_SETUP_FILE: &str = "train-config.json";

/// Directory that holds everything of a run outside `/dev/shm`.
pub fn run_dir(run_id: &str) -> String {
    format!("{}{run_id}/", runs_root())
}

/// The iceoryx2 root path of a run (short: unix socket paths are limited to 108 bytes).
pub fn iox_root(run_id: &str) -> String {
    format!("{}{run_id}/iox/", runs_root())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> String {
        let dir = std::env::temp_dir().join(format!("dme-rundir-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&dir);
        format!("{}/", dir.display())
    }

    #[test]
    fn the_root_is_per_user_and_short() {
        assert_eq!(root_for(1000, true), "/dev/shm/dme-iox2-1000/");
        assert_eq!(root_for(1000, false), "/tmp/dme-iox2-1000/");
        assert_ne!(root_for(1000, true), root_for(1001, true));
        assert!(runs_root().ends_with(&format!("-{}/", euid())));
        // Room for a 24-character run id and iceoryx2's socket names under its root.
        assert!(iox_root(&"x".repeat(24)).len() < 60);
    }

    #[test]
    fn a_missing_root_is_created_owner_only() {
        let root = scratch("new");
        check_root(&root, euid()).expect("a fresh root");
        let meta = std::fs::metadata(&root).expect("created");
        assert!(meta.is_dir());
        assert_eq!(meta.permissions().mode() & 0o777, 0o700);
        // A second check of the same root passes.
        check_root(&root, euid()).expect("the same root again");
        std::fs::remove_dir_all(&root).expect("cleanup");
    }

    #[test]
    fn a_root_of_another_user_is_refused() {
        let root = scratch("other");
        check_root(&root, euid()).expect("a fresh root");
        let err = check_root(&root, euid() + 1).expect_err("not ours");
        assert!(
            matches!(err, RunsRootError::NotOwned { owner, uid, .. } if owner == euid() && uid == euid() + 1),
            "{err}"
        );
        std::fs::remove_dir_all(&root).expect("cleanup");
    }

    #[test]
    fn a_root_others_can_reach_is_refused() {
        let root = scratch("open");
        check_root(&root, euid()).expect("a fresh root");
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        let err = check_root(&root, euid()).expect_err("mode 755");
        assert!(
            matches!(err, RunsRootError::Permissive { mode: 0o755, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("chmod 700"), "{err}");
        std::fs::remove_dir_all(&root).expect("cleanup");
    }

    #[test]
    fn a_symlink_or_a_file_is_refused() {
        let target = scratch("target");
        check_root(&target, euid()).expect("a real directory");
        let link = scratch("link");
        std::os::unix::fs::symlink(target.trim_end_matches('/'), link.trim_end_matches('/'))
            .expect("symlink");
        let err = check_root(&link, euid()).expect_err("a symlink");
        assert!(matches!(err, RunsRootError::NotADirectory { .. }), "{err}");
        std::fs::remove_file(link.trim_end_matches('/')).expect("cleanup link");
        std::fs::remove_dir_all(&target).expect("cleanup");
        let file = scratch("file");
        std::fs::write(file.trim_end_matches('/'), b"").expect("a file");
        let err = check_root(&file, euid()).expect_err("a file");
        assert!(matches!(err, RunsRootError::NotADirectory { .. }), "{err}");
        std::fs::remove_file(file.trim_end_matches('/')).expect("cleanup file");
    }
}
