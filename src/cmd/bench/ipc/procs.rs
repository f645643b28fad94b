//! The processes of a benchmark row and the timeouts that keep every wait finite.
//!
//! The benchmark process starts its peers by re-executing itself as `dme __bench-peer`, and
//! stops them at the end of each row: it asks them to exit, waits, then sends SIGTERM and,
//! after a grace period, SIGKILL. A peer watches its parent and exits on its own when the
//! parent is gone or when nothing arrives for [`PEER_IDLE_TIMEOUT`].

use super::BenchPeerArgs;
use anyhow::{Context, Result, bail};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Longest single blocking wait (event wait, socket read) before liveness is checked again.
pub const WAIT_SLICE: Duration = Duration::from_millis(20);
/// How often waiting loops check peer processes, the parent, Ctrl-C and deadlines.
pub const CHECK_PERIOD: Duration = Duration::from_millis(50);
/// Busy-poll loops read the clock only every this many polls.
pub const SPIN_CHECK_EVERY: u32 = 256;
/// Longest one round trip may take before the benchmark gives up.
pub const ROUND_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the peers of a row get to start and say hello.
pub const START_TIMEOUT: Duration = Duration::from_secs(30);
/// A peer that receives nothing for this long exits with an error.
pub const PEER_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// How long peers get to exit by themselves after the stop message.
const EXIT_GRACE: Duration = Duration::from_secs(5);
/// How long peers get after SIGTERM before SIGKILL.
const TERM_GRACE: Duration = Duration::from_secs(2);
/// Poll period while waiting for peers to exit.
const REAP_POLL: Duration = Duration::from_millis(2);

/// Tells waiting loops when to run their (comparatively costly) liveness checks.
#[derive(Debug)]
pub struct Ticker {
    next: Instant,
    calls: u32,
    clock_every: u32,
}

impl Ticker {
    /// A ticker for a loop that blocks between calls (reads the clock on every call).
    pub fn blocking() -> Self {
        Self::new(1)
    }

    /// A ticker for a busy-poll loop (reads the clock every [`SPIN_CHECK_EVERY`] calls).
    pub fn spinning() -> Self {
        Self::new(SPIN_CHECK_EVERY)
    }

    fn new(clock_every: u32) -> Self {
        Self {
            next: Instant::now() + CHECK_PERIOD,
            calls: 0,
            clock_every,
        }
    }

    /// True about every [`CHECK_PERIOD`].
    pub fn due(&mut self) -> bool {
        self.calls = self.calls.wrapping_add(1);
        if !self.calls.is_multiple_of(self.clock_every) {
            return false;
        }
        let now = Instant::now();
        if now < self.next {
            return false;
        }
        self.next = now + CHECK_PERIOD;
        true
    }
}

/// Fails once `deadline` has passed.
pub fn check_deadline(deadline: Instant, what: &str) -> Result<()> {
    if Instant::now() > deadline {
        bail!("timed out {what}");
    }
    Ok(())
}

#[derive(Debug)]
struct PeerProcess {
    label: String,
    child: Child,
    status: Option<ExitStatus>,
}

/// The peer processes of one benchmark row; dropping it kills what is left.
#[derive(Debug, Default)]
pub struct Peers {
    procs: Vec<PeerProcess>,
}

impl Peers {
    /// Starts `cmd __bench-peer <args>` (`cmd` runs the benchmark's executable); `label`
    /// names it in messages.
    pub fn spawn(&mut self, mut cmd: Command, args: &BenchPeerArgs, label: String) -> Result<()> {
        cmd.arg("__bench-peer").args(args.to_cli());
        if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
            cmd.env("IOX2_LOG_LEVEL", "Error");
        }
        cmd.stdin(Stdio::null()).stdout(Stdio::null());
        let child = cmd
            .spawn()
            .with_context(|| format!("starting bench peer {label}"))?;
        self.procs.push(PeerProcess {
            label,
            child,
            status: None,
        });
        Ok(())
    }

    /// Fails on Ctrl-C or when a peer exited before it was asked to.
    pub fn check(&mut self) -> Result<()> {
        if crate::launch::interrupted() {
            bail!("interrupted");
        }
        for p in &mut self.procs {
            if p.status.is_none()
                && let Some(status) = p
                    .child
                    .try_wait()
                    .with_context(|| format!("checking bench peer {}", p.label))?
            {
                p.status = Some(status);
                bail!("bench peer {} exited early ({status})", p.label);
            }
        }
        Ok(())
    }

    fn reap(&mut self) {
        for p in &mut self.procs {
            if p.status.is_none()
                && let Ok(Some(status)) = p.child.try_wait()
            {
                p.status = Some(status);
            }
        }
    }

    fn any_running(&self) -> bool {
        self.procs.iter().any(|p| p.status.is_none())
    }

    fn wait_exit(&mut self, grace: Duration) {
        let t0 = Instant::now();
        loop {
            self.reap();
            if !self.any_running() || t0.elapsed() > grace {
                return;
            }
            std::thread::sleep(REAP_POLL);
        }
    }

    /// After the stop message: waits for every peer to exit, kills stragglers, and fails
    /// if a peer exited unsuccessfully or had to be killed.
    pub fn finish(&mut self) -> Result<()> {
        self.wait_exit(EXIT_GRACE);
        let stragglers: Vec<String> = self
            .procs
            .iter()
            .filter(|p| p.status.is_none())
            .map(|p| p.label.clone())
            .collect();
        self.stop();
        if !stragglers.is_empty() {
            bail!(
                "bench peers {stragglers:?} did not exit within {EXIT_GRACE:?} after the stop message"
            );
        }
        for p in &self.procs {
            if let Some(status) = p.status
                && !status.success()
            {
                bail!("bench peer {} failed ({status})", p.label);
            }
        }
        Ok(())
    }

    /// SIGTERM to every live peer, SIGKILL after a grace period, then reap.
    pub fn stop(&mut self) {
        for p in &self.procs {
            if p.status.is_none()
                && let Ok(pid) = i32::try_from(p.child.id())
            {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(pid),
                    nix::sys::signal::SIGTERM,
                );
            }
        }
        self.wait_exit(TERM_GRACE);
        for p in &mut self.procs {
            if p.status.is_none() {
                let _ = p.child.kill();
                p.status = p.child.wait().ok();
            }
        }
    }
}

impl Drop for Peers {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A peer's view of its parent: exits when the parent is gone or nothing arrives.
#[derive(Debug)]
pub struct Watchdog {
    parent_pid: u32,
    last_activity: Instant,
}

impl Watchdog {
    /// Watches the process `parent_pid`, which must be this process's parent.
    pub fn new(parent_pid: u32) -> Self {
        Self {
            parent_pid,
            last_activity: Instant::now(),
        }
    }

    /// Records that a message arrived.
    pub fn activity(&mut self) {
        self.last_activity = Instant::now();
    }

    /// Fails when the parent is gone (this process was re-parented) or has been silent for
    /// [`PEER_IDLE_TIMEOUT`].
    pub fn check(&self) -> Result<()> {
        if std::os::unix::process::parent_id() != self.parent_pid {
            bail!("the benchmark process {} is gone", self.parent_pid);
        }
        if self.last_activity.elapsed() > PEER_IDLE_TIMEOUT {
            bail!("nothing arrived for {PEER_IDLE_TIMEOUT:?}");
        }
        Ok(())
    }
}
