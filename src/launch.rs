//! Starting, supervising and cleaning up the processes of a run.
//!
//! A run is one world server plus one robot process per robot (plus a trainer when
//! training), all started by re-executing this binary with a hidden role argument. Every
//! run has a run id; its iceoryx2 prefix, services, config file and directory derive from
//! it, so parallel runs never interfere, and teardown removes exactly what the run created:
//! the run's `/dev/shm/dme<run>_*` objects (including the node counter iceoryx2 0.10 always
//! leaves behind) and its directory under the user's runs root (`/dev/shm/dme-iox2-<uid>/`,
//! see `shared::rundir`). Runs whose launcher died
//! without cleaning up are found by their `owner.pid` file and removed at the next start.

use anyhow::{Context, Result, bail};
use shared::config::{RunConfig, config_path};
use shared::rundir::{ensure_runs_root, run_dir, runs_root};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Name of the file holding the launcher's pid in a run directory.
const OWNER_FILE: &str = "owner.pid";
/// How long children get after SIGTERM before SIGKILL.
const TERM_GRACE: Duration = Duration::from_secs(2);
/// How long robots get to exit after the server finished.
const EXIT_GRACE: Duration = Duration::from_secs(10);
/// Supervision poll period.
const POLL: Duration = Duration::from_millis(5);

/// glibc malloc settings for the trainer process (see the candle notes in docs/maddpg.md).
const TRAINER_MALLOC_TUNABLES: &str =
    "glibc.malloc.mmap_threshold=4294967296:glibc.malloc.trim_threshold=4294967296";

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static RUN_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Installs the Ctrl-C / SIGTERM handler once; supervision loops poll [`interrupted`].
pub fn install_interrupt_handler() -> Result<()> {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        result = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst))
            .context("installing the Ctrl-C handler");
    });
    result
}

/// Makes this role process die when the launcher that started it dies (so a killed
/// launcher leaves no headless run behind; the next start removes its shared memory).
pub fn die_with_parent() {
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::SIGKILL);
    // The launcher may have died before the call above took effect.
    if nix::unistd::getppid() == nix::unistd::Pid::from_raw(1) {
        std::process::exit(1);
    }
}

/// True once Ctrl-C (or SIGTERM) was received.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// Creates and returns a new directory named `base`, or `base-2`, `base-3`, ... if that
/// exists: the default output directory of a command, which two runs started in the same
/// second must not share (`create_dir` is atomic, so concurrent runs get distinct ones).
pub fn fresh_dir(base: &str) -> Result<PathBuf> {
    let base = PathBuf::from(base);
    if let Some(parent) = base.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    for n in 1u32.. {
        let dir = if n == 1 {
            base.clone()
        } else {
            PathBuf::from(format!("{}-{n}", base.display()))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("creating {}", dir.display())),
        }
    }
    bail!("no free directory name for {}", base.display())
}

/// A fresh run id, unique across processes and within this one; short, because it ends up
/// in unix socket paths.
pub fn new_run_id() -> String {
    let n = RUN_COUNTER.fetch_add(1, Ordering::Relaxed);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_micros());
    format!("r{}x{n}t{t}", std::process::id())
}

/// Checks a user-supplied run id: short, and only letters, digits and `-`. (No `_`: the
/// iceoryx2 prefix is `dme<id>_`, and a run id with `_` could be a prefix of another's.)
pub fn check_run_id(id: &str) -> Result<()> {
    if id.is_empty() || id.len() > 24 || !id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
    {
        bail!("run id {id:?} must be 1 to 24 letters, digits or '-'");
    }
    Ok(())
}

fn pid_alive(pid: i32) -> bool {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), None).is_ok()
}

/// Removes everything run `run_id` left: its transport's objects (iceoryx2's in
/// `/dev/shm`, see `shared::iox::remove_run`) and its run directory.
pub fn cleanup_run(run_id: &str) {
    remove_run(run_id, true);
}

/// [`cleanup_run`], scanning for iceoryx2's dead nodes only if `dead_nodes`: a run whose
/// processes all exited successfully left no dead node, only the shared-memory objects
/// iceoryx2 leaves (its node counter) and the run directory.
fn remove_run(run_id: &str, dead_nodes: bool) {
    if dead_nodes {
        shared::iox::remove_run(run_id);
    } else {
        shared::iox::remove_run_shm(run_id);
    }
    let _ = std::fs::remove_dir_all(run_dir(run_id));
}

/// The transport objects of run `run_id` that still exist (`/dev/shm` names).
pub fn leftovers(run_id: &str) -> Vec<String> {
    shared::iox::leftovers(run_id)
}

/// Name of the lock file in the runs root (see [`RootLock`]).
const LOCK_FILE: &str = ".lock";

/// An exclusive lock on the runs root, held while stale runs are removed and while a run id
/// is claimed. Without it, a launcher that had read a dead owner's pid could remove the
/// directory another launcher had just created for the same run id (a resumed run that
/// reuses the id of a killed one): the stale check and the removal are not one step.
struct RootLock(std::fs::File);

impl RootLock {
    fn take() -> Result<Self> {
        ensure_runs_root()?;
        let path = format!("{}{LOCK_FILE}", runs_root());
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening {path}"))?;
        file.lock().with_context(|| format!("locking {path}"))?;
        Ok(Self(file))
    }
}

impl Drop for RootLock {
    fn drop(&mut self) {
        let _ = self.0.unlock();
    }
}

/// Removes runs whose launcher is gone (crashed or killed before it could clean up), with
/// the root's lock held (see [`claim_run_dir`], the one caller outside tests). Returns the
/// ids removed.
fn clean_stale_locked() -> Vec<String> {
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(runs_root()) else {
        return removed;
    };
    for e in entries.flatten() {
        let id = e.file_name().to_string_lossy().into_owned();
        let owner = std::fs::read_to_string(e.path().join(OWNER_FILE))
            .ok()
            .and_then(|s| s.trim().parse::<i32>().ok());
        // Only runs a launcher owned: a run started by hand (no owner file) is left alone.
        let stale = owner.is_some_and(|pid| !pid_alive(pid));
        if stale {
            cleanup_run(&id);
            removed.push(id);
        }
    }
    removed
}

/// Removes stale runs, then creates the directory of run `run_id` with this process as its
/// owner, all under the root's lock. Fails if a live run already uses the id.
pub fn claim_run_dir(run_id: &str) -> Result<PathBuf> {
    let _lock = RootLock::take()?;
    clean_stale_locked();
    let dir = PathBuf::from(run_dir(run_id));
    if dir.exists() {
        bail!(
            "run id {run_id} is in use ({} exists); pick another --run-id",
            dir.display()
        );
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let owner = dir.join(OWNER_FILE);
    if let Err(e) = std::fs::write(&owner, std::process::id().to_string()) {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(e).with_context(|| format!("writing {}", owner.display()));
    }
    Ok(dir)
}

/// A child process of the run and its role.
#[derive(Debug)]
pub struct RoleProcess {
    /// `server`, `robot 2`, `trainer`.
    pub role: String,
    /// The process.
    pub child: Child,
    /// Exit status once it exited.
    pub status: Option<ExitStatus>,
    /// A pidfd of the process, readable once it exited (none where the kernel has no pidfds).
    exit_fd: Option<std::os::fd::OwnedFd>,
}

impl RoleProcess {
    fn new(role: impl Into<String>, child: Child) -> Self {
        let exit_fd = rustix::process::Pid::from_raw(child.id() as i32).and_then(|pid| {
            rustix::process::pidfd_open(pid, rustix::process::PidfdFlags::empty()).ok()
        });
        Self {
            role: role.into(),
            child,
            status: None,
            exit_fd,
        }
    }
}

/// The processes of a running run; dropping it kills what is left and cleans up.
#[derive(Debug)]
pub struct Run {
    /// The run id.
    pub run_id: String,
    /// The world server.
    pub server: RoleProcess,
    /// One process per robot.
    pub agents: Vec<RoleProcess>,
    /// The trainer, when training.
    pub trainer: Option<RoleProcess>,
    cleaned: bool,
}

/// How a supervised run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// The server finished its work and exited successfully.
    Finished,
    /// Ctrl-C or SIGTERM arrived; everything was stopped.
    Interrupted,
}

/// The executable the roles run: this very binary (through `/proc/self/exe`, so a rebuild
/// of the file on disk during a long evaluation cannot mix versions or break the start).
pub fn role_executable() -> Result<PathBuf> {
    let proc_exe = PathBuf::from("/proc/self/exe");
    if proc_exe.exists() {
        return Ok(proc_exe);
    }
    std::env::current_exe().context("locating the dme executable")
}

/// `cfg`, with a free port on loopback for the world server to listen on when the run is
/// over Zenoh and names no endpoint.
fn with_endpoint(cfg: &RunConfig) -> Result<RunConfig> {
    let mut cfg = cfg.clone();
    if cfg.transport == shared::config::TransportKind::Zenoh && cfg.listen.is_none() {
        cfg.listen = Some(shared::zlink::free_loopback_endpoint()?);
    }
    Ok(cfg)
}

/// Where the trainer of a run runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainerAt {
    /// No trainer (exploration and evaluation runs).
    Nowhere,
    /// A process the launcher starts.
    Here,
    /// On another host, started by hand (`dme trainer --connect`).
    Remote,
}

/// The command that joins role `role` (`agent --robot I`, `trainer --out DIR`) to run
/// `run_id` over Zenoh from another host, with the run's secret.
fn join_command(
    cfg: &RunConfig,
    run_id: &str,
    secret: Option<&(shared::zlink::Secret, bool)>,
    role: &str,
) -> String {
    // A wildcard address is where the server listens, not where to reach it.
    let endpoint = cfg.listen.as_deref().unwrap_or("?");
    let endpoint = match endpoint.strip_prefix("tcp/0.0.0.0:") {
        Some(port) => format!("tcp/THIS-HOST-ADDRESS:{port}"),
        None => endpoint.to_string(),
    };
    let secret = match secret {
        Some((_, true)) => format!("\"${}\"", shared::zlink::SECRET_ENV),
        Some((s, false)) => s.reveal().to_string(),
        None => String::new(),
    };
    let (verb, rest) = role.split_once(' ').unwrap_or((role, ""));
    // One compute thread, as the launcher gives the processes it starts (design section 8;
    // the same results need the same arithmetic).
    format!(
        "RAYON_NUM_THREADS=1 {}={secret} dme {verb} --connect {endpoint} --run-id {run_id} {rest}",
        shared::zlink::SECRET_ENV
    )
}

/// The secret of a run over Zenoh, kept in its run directory `dir` for the processes the
/// launcher starts: the one [`shared::zlink::SECRET_ENV`] gives (then `true`), else a new
/// one. `None` for runs over iceoryx2.
fn run_secret(cfg: &RunConfig, dir: &Path) -> Result<Option<(shared::zlink::Secret, bool)>> {
    if cfg.transport != shared::config::TransportKind::Zenoh {
        return Ok(None);
    }
    let (secret, given) = match shared::zlink::Secret::from_env()? {
        Some(s) => (s, true),
        None => (shared::zlink::Secret::generate()?, false),
    };
    secret.write_into(dir)?;
    Ok(Some((secret, given)))
}

fn role_command(exe: &Path, role: &str, run_id: &str) -> Command {
    let mut cmd = Command::new(exe);
    cmd.arg(role).arg("--run-id").arg(run_id);
    // One compute thread per role (design section 8).
    cmd.env("RAYON_NUM_THREADS", "1");
    if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
        cmd.env("IOX2_LOG_LEVEL", "Error");
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::null());
    cmd
}

impl Run {
    /// Prepares the run directory, writes `cfg`, and starts the server and the robots.
    pub fn start(run_id: &str, cfg: &RunConfig, with_trainer: TrainerAt) -> Result<Self> {
        Self::start_with(run_id, cfg, with_trainer, |_| Ok(()))
    }

    /// Like [`Run::start`], with `extra_files(run_dir)` writing more files into the run
    /// directory before any process starts.
    pub fn start_with(
        run_id: &str,
        cfg: &RunConfig,
        with_trainer: TrainerAt,
        extra_files: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<Self> {
        let dir = claim_run_dir(run_id)?;
        let started = (|| -> Result<Self> {
            let cfg = &with_endpoint(cfg)?;
            cfg.write(&config_path(run_id))?;
            let secret = run_secret(cfg, &dir)?;
            extra_files(&dir)?;
            let exe = role_executable()?;
            let server = role_command(&exe, "__server", run_id)
                .spawn()
                .context("starting the world server")?;
            let server_pid = server.id();
            let mut run = Self {
                run_id: run_id.to_string(),
                server: RoleProcess::new("server", server),
                agents: Vec::new(),
                trainer: None,
                cleaned: false,
            };
            for i in 0..cfg.robots {
                if cfg.remote_robots.contains(&i) {
                    eprintln!(
                        "dme: robot {i} joins from its host with: {}",
                        join_command(cfg, run_id, secret.as_ref(), &format!("agent --robot {i}"))
                    );
                    continue;
                }
                let child = role_command(&exe, "__agent", run_id)
                    .arg("--robot")
                    .arg(i.to_string())
                    .arg("--server-pid")
                    .arg(server_pid.to_string())
                    .spawn()
                    .with_context(|| format!("starting robot {i}"))?;
                run.agents
                    .push(RoleProcess::new(format!("robot {i}"), child));
            }
            if with_trainer == TrainerAt::Remote {
                // The malloc thresholds of a trainer the launcher starts (read at start).
                eprintln!(
                    "dme: the trainer joins from its host with: GLIBC_TUNABLES={TRAINER_MALLOC_TUNABLES} {}",
                    join_command(cfg, run_id, secret.as_ref(), "trainer --out DIR")
                );
            }
            if with_trainer == TrainerAt::Here {
                let mut cmd = role_command(&exe, "__trainer", run_id);
                // candle on CPU spends 20-35 % in malloc's mmap/munmap of large temporaries
                // unless these thresholds are raised (read at process start).
                if std::env::var_os("GLIBC_TUNABLES").is_none() {
                    cmd.env("GLIBC_TUNABLES", TRAINER_MALLOC_TUNABLES);
                }
                let child = cmd.spawn().context("starting the trainer")?;
                run.trainer = Some(RoleProcess::new("trainer", child));
            }
            Ok(run)
        })();
        if started.is_err() {
            cleanup_run(run_id);
        }
        started
    }

    /// Process ids of the roles (the launcher's own included).
    pub fn pids(&self) -> shared::metrics::Pids {
        shared::metrics::Pids {
            launcher: std::process::id(),
            server: self.server.child.id(),
            agents: self.agents.iter().map(|a| a.child.id()).collect(),
            trainer: self.trainer.as_ref().map(|t| t.child.id()),
        }
    }

    fn all_mut(&mut self) -> impl Iterator<Item = &mut RoleProcess> {
        std::iter::once(&mut self.server)
            .chain(self.agents.iter_mut())
            .chain(self.trainer.iter_mut())
    }

    fn all(&self) -> impl Iterator<Item = &RoleProcess> {
        std::iter::once(&self.server)
            .chain(self.agents.iter())
            .chain(self.trainer.iter())
    }

    /// Sleeps for [`POLL`] at most, waking as soon as a child that has not been reaped
    /// exits (on the children's pidfds; a plain sleep where there are none).
    fn pause(&self) {
        use rustix::event::{PollFd, PollFlags, Timespec, poll};
        let mut fds: Vec<PollFd<'_>> = self
            .all()
            .filter(|p| p.status.is_none())
            .filter_map(|p| p.exit_fd.as_ref())
            .map(|fd| PollFd::new(fd, PollFlags::IN))
            .collect();
        let timeout = Timespec {
            tv_sec: 0,
            tv_nsec: POLL.as_nanos() as i64,
        };
        if fds.is_empty() || poll(&mut fds, Some(&timeout)).is_err() {
            std::thread::sleep(POLL);
        }
    }

    fn reap(&mut self) {
        for p in self.all_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(s)) => p.status = Some(s),
                    Ok(None) => {}
                    // It cannot be waited for (SIGCHLD ignored, say): its pidfd, readable
                    // once it exits, would make every pause return at once.
                    Err(_) => p.exit_fd = None,
                }
            }
        }
    }

    /// Waits until the server exits (reaping robots that exit or crash meanwhile) or the
    /// user interrupts. On success the robots get a grace period to exit.
    pub fn supervise(&mut self) -> Result<RunEnd> {
        self.supervise_with(|| {})
    }

    /// [`Run::supervise`], calling `tick` on every poll (for progress output). A trainer
    /// that fails ends the run as a server failure does.
    pub fn supervise_with(&mut self, mut tick: impl FnMut()) -> Result<RunEnd> {
        loop {
            self.reap();
            tick();
            if let Some(t) = &self.trainer
                && let Some(status) = t.status
                && !status.success()
            {
                self.stop();
                bail!("the trainer failed ({status}); see its message above");
            }
            // A robot that dies before the run is live would leave the server waiting for
            // its hello: fail fast instead.
            if let Some(p) = self
                .agents
                .iter()
                .find(|p| p.status.is_some_and(|s| !s.success()))
                && !Path::new(&format!(
                    "{}{}",
                    run_dir(&self.run_id),
                    sim_server::RUNNING_FILE
                ))
                .exists()
            {
                let role = p.role.clone();
                self.stop();
                bail!("{role} failed before the run started; see its message above");
            }
            if interrupted() {
                self.stop();
                return Ok(RunEnd::Interrupted);
            }
            if let Some(status) = self.server.status {
                if !status.success() {
                    self.stop();
                    bail!("the world server failed ({status}); see its message above");
                }
                let t0 = Instant::now();
                while t0.elapsed() < EXIT_GRACE && self.all_mut().any(|p| p.status.is_none()) {
                    self.reap();
                    if interrupted() {
                        break;
                    }
                    self.pause();
                }
                self.stop();
                return Ok(RunEnd::Finished);
            }
            self.pause();
        }
    }

    /// SIGTERM to every live child, then SIGKILL after a grace period, then reap.
    pub fn stop(&mut self) {
        for p in self.all_mut() {
            if p.status.is_none() {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(p.child.id() as i32),
                    nix::sys::signal::SIGTERM,
                );
            }
        }
        let t0 = Instant::now();
        while t0.elapsed() < TERM_GRACE && self.all_mut().any(|p| p.status.is_none()) {
            self.reap();
            self.pause();
        }
        for p in self.all_mut() {
            if p.status.is_none() {
                let _ = p.child.kill();
                p.status = p.child.wait().ok();
            }
        }
    }

    /// Stops everything and removes the run's shared memory and directory.
    pub fn cleanup(&mut self) {
        if !self.cleaned {
            self.stop();
            let clean = self.all().all(|p| p.status.is_some_and(|s| s.success()));
            remove_run(&self.run_id, !clean);
            self.cleaned = true;
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        self.cleanup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `p`'s pidfd reports the process's exit, without waiting.
    fn exit_reported(p: &RoleProcess) -> bool {
        use rustix::event::{PollFd, PollFlags, Timespec, poll};
        let fd = p.exit_fd.as_ref().expect("Linux hands out pidfds");
        let mut fds = [PollFd::new(fd, PollFlags::IN)];
        let zero = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        poll(&mut fds, Some(&zero)).expect("poll") == 1
    }

    #[test]
    fn a_role_process_pidfd_reports_its_exit_and_only_then() {
        let mut alive = RoleProcess::new(
            "sleeper",
            Command::new("sleep")
                .arg("30")
                .spawn()
                .expect("spawn sleep"),
        );
        assert!(!exit_reported(&alive), "a sleeping process has not exited");
        alive.child.kill().expect("kill sleep");
        alive.child.wait().expect("reap sleep");
        let mut done = RoleProcess::new("true", Command::new("true").spawn().expect("spawn true"));
        let status = done.child.wait().expect("reap true");
        assert!(status.success());
        // Reaped or not, a process that exited is reported at once.
        assert!(exit_reported(&done));
        assert!(exit_reported(&alive));
    }

    #[test]
    fn fresh_dir_never_hands_out_a_name_twice() {
        let root = std::env::temp_dir().join(format!("dme-fresh-{}", std::process::id()));
        let base = root.join("runs").join("explore__nf-lc__1__100");
        let base = base.to_string_lossy();
        let a = fresh_dir(&base).expect("first");
        let b = fresh_dir(&base).expect("second");
        let c = fresh_dir(&base).expect("third");
        assert_eq!(a.to_string_lossy(), base);
        assert_eq!(b.to_string_lossy(), format!("{base}-2"));
        assert_eq!(c.to_string_lossy(), format!("{base}-3"));
        assert!(a.is_dir() && b.is_dir() && c.is_dir());
        std::fs::remove_dir_all(&root).expect("cleanup");
    }

    /// See: the CI failure of 2026-12-21. A run that reuses the id of a killed one (`dme
    /// train --resume --run-id`) keeps its fresh directory while other launchers sweep
    /// stale runs at the same moment.
    #[test]
    fn a_reused_run_id_survives_concurrent_stale_sweeps() {
        let mut dead = Command::new("true").spawn().expect("spawn true");
        let dead_pid = dead.id();
        dead.wait().expect("reap true");
        let id = format!("t{}reuse", std::process::id());
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let sweepers: Vec<_> = (0..2)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let _lock = RootLock::take().expect("lock");
                        clean_stale_locked();
                    }
                })
            })
            .collect();
        let mut lost = 0;
        for _ in 0..200 {
            {
                // The killed run's directory (made under the lock, so no sweep sees it half made).
                let _lock = RootLock::take().expect("lock");
                let dir = PathBuf::from(run_dir(&id));
                std::fs::create_dir_all(&dir).expect("stale dir");
                std::fs::write(dir.join(OWNER_FILE), dead_pid.to_string()).expect("stale owner");
                std::fs::write(dir.join("config.json"), "{}").expect("stale config");
            }
            let Ok(claimed) = claim_run_dir(&id) else {
                // A sweep removed the directory between its creation and the owner file.
                lost += 1;
                continue;
            };
            let written = std::fs::write(claimed.join("config.json"), "{}");
            std::thread::sleep(Duration::from_micros(200));
            if written.is_err()
                || !claimed.join(OWNER_FILE).exists()
                || !claimed.join("config.json").exists()
            {
                lost += 1;
            }
            // Let the next round start from a stale directory again.
            std::fs::write(claimed.join(OWNER_FILE), dead_pid.to_string()).ok();
        }
        stop.store(true, Ordering::Relaxed);
        for s in sweepers {
            s.join().expect("sweeper");
        }
        cleanup_run(&id);
        assert_eq!(
            lost, 0,
            "a sweep removed a freshly claimed run in {lost} of 200 rounds"
        );
    }
}
