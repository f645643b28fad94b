//! Helpers for the end-to-end tests: find the `dme` binary, give every test its own run id
//! and output directory, and check that nothing is left in `/dev/shm` afterwards.

use shared::metrics::EpisodeResult;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A test's private run: unique id (unique across test threads and concurrent cargo runs),
/// output directory, and a leak check on drop.
pub struct TestRun {
    pub id: String,
    pub out: PathBuf,
}

impl TestRun {
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("t{}x{n}{tag}", std::process::id());
        let id: String = id.chars().take(24).collect();
        let out = std::env::temp_dir().join("dme-e2e").join(&id);
        let _ = std::fs::remove_dir_all(&out);
        Self { id, out }
    }

    /// The `dme explore` command of this run with `args`, JSON on stdout.
    pub fn explore_command(&self, args: &[&str]) -> Command {
        let mut cmd = dme();
        cmd.arg("explore")
            .arg("--json")
            .arg("--run-id")
            .arg(&self.id)
            .arg("--out")
            .arg(&self.out)
            .args(args);
        cmd
    }

    /// `dme explore` for this run with `args`, JSON on stdout.
    pub fn explore(&self, args: &[&str]) -> Output {
        self.explore_command(args).output().expect("dme runs")
    }

    /// Runs `dme explore` and parses the result, failing the test on error.
    pub fn explore_ok(&self, args: &[&str]) -> EpisodeResult {
        parse_result(&self.explore(args), &format!("dme explore {args:?}"))
    }
}

/// The one result object a successful `dme explore --json` (`what`) printed, failing the
/// test otherwise.
pub fn parse_result(out: &Output, what: &str) -> EpisodeResult {
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{what}: stdout is not one result object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// What a run left in `/dev/shm` and in the user's runs root (`/dev/shm/dme-iox2-<uid>/`): every entry whose
/// name contains `needle` (a run id, or the `r<pid>x` start of the ids a launcher makes).
/// Reads the directories itself rather than through the code under test, and fails the
/// test if `/dev/shm` cannot be read (an empty answer must mean "nothing left").
pub fn left_behind(needle: &str) -> Vec<String> {
    let shm = std::fs::read_dir("/dev/shm").unwrap_or_else(|e| panic!("reading /dev/shm: {e}"));
    let mut left: Vec<String> = shm
        .map(|e| {
            e.expect("a /dev/shm entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .filter(|n| n.contains(needle))
        .map(|n| format!("/dev/shm/{n}"))
        .collect();
    if let Ok(runs) = std::fs::read_dir(shared::rundir::runs_root()) {
        left.extend(
            runs.map(|e| {
                e.expect("a runs-root entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .filter(|n| n.contains(needle))
            .map(|n| format!("{}{n}", shared::rundir::runs_root())),
        );
    }
    left
}

/// The start `r<pid>x` of every run id the launcher process `pid` makes (see
/// `dme::launch::new_run_id`), for leak checks of commands that pick their own run ids.
pub fn run_ids_of(pid: u32) -> String {
    format!("r{pid}x")
}

impl Drop for TestRun {
    fn drop(&mut self) {
        let left = left_behind(&self.id);
        let dir_left = std::path::Path::new(&shared::rundir::run_dir(&self.id)).exists();
        dme::launch::cleanup_run(&self.id);
        let _ = std::fs::remove_dir_all(&self.out);
        if !std::thread::panicking() {
            assert!(
                left.is_empty(),
                "run {} leaked shared memory: {left:?}",
                self.id
            );
            assert!(!dir_left, "run {} left its run directory", self.id);
        }
    }
}

/// The `dme` binary under test.
pub fn dme() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_dme"));
    cmd.env_remove("IOX2_LOG_LEVEL");
    cmd
}

/// Path of a map shipped in the repository.
pub fn repo_map(rel: &str) -> String {
    format!("{}/maps/{rel}", env!("CARGO_MANIFEST_DIR"))
}
