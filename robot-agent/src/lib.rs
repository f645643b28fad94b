//! The robot-agent process: one per robot. It holds the robot's belief map, decides where
//! to go with its policy, talks to teammates in radio range, and answers the world server's
//! wake-ups. The pure logic is in [`agent`] and [`policy`]; [`ipc`] is the only module that
//! touches iceoryx2.

pub mod actor;
pub mod agent;
pub mod ipc;
pub mod obs;
pub mod policy;

use agent::{Agent, PeerMsg, classic_policy};
use anyhow::{Context, Result, bail};
use shared::config::RunConfig;
use shared::msg::{IntentHeader, IntentKind, WakeKind, WakeView};
use std::time::{Duration, Instant};

/// Command-line arguments of a robot process.
#[derive(Debug, Clone, clap::Args)]
pub struct AgentArgs {
    /// Run id: selects the run's iceoryx2 prefix, services and config file.
    #[arg(long)]
    pub run_id: String,
    /// Index of the robot this process drives (0-based).
    #[arg(long)]
    pub robot: usize,
    /// Process id of the world server; the agent exits when it is gone.
    #[arg(long)]
    pub server_pid: Option<u32>,
}

/// How long an agent waits for a wake-up before checking that the server still lives.
const POLL: Duration = Duration::from_millis(200);
/// How long an agent waits for its first wake-up at most.
const FIRST_WAKE_TIMEOUT: Duration = Duration::from_secs(60);

fn process_alive(pid: u32) -> bool {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), None).is_ok()
}

/// Runs a robot process until the server ends the episode(s) or goes away.
pub fn run(args: &AgentArgs) -> Result<()> {
    let cfg = RunConfig::read(&shared::config::config_path(&args.run_id))?;
    let n = cfg.robots as usize;
    if args.robot >= n {
        bail!("robot index {} out of range for a team of {n}", args.robot);
    }
    let policy = classic_policy(cfg.policy)
        .with_context(|| format!("policy {} needs a trained checkpoint", cfg.policy.name()))?;
    let mut agent = Agent::new(args.robot, cfg, policy);
    let ports = ipc::AgentPorts::open(&args.run_id, args.robot, n)?;
    ports.send_commit(&agent::Commit {
        header: IntentHeader {
            robot: args.robot as u32,
            kind: IntentKind::Hello as u32,
            pid: std::process::id(),
            target_x: -1,
            target_y: -1,
            ..Default::default()
        },
        words: Vec::new(),
    })?;
    let mut inbox: Vec<PeerMsg> = Vec::new();
    let mut out: Vec<PeerMsg> = Vec::new();
    let mut last_wake = Instant::now();
    let mut started = false;
    loop {
        let mut ended = false;
        let woken = ports.wait_wake(POLL, |header, words| {
            if agent.crash_due(header.tick) {
                // Fault injection for the failure tests: a real SIGKILL of this process.
                let _ = nix::sys::signal::kill(nix::unistd::Pid::this(), nix::sys::signal::SIGKILL);
            }
            let view = WakeView::decode(header, words).context("decoding a wake-up")?;
            ports.drain_inbox(&mut inbox)?;
            out.clear();
            let commit = agent.handle_wake(header, &view, &mut inbox, &mut out);
            ports.send_peers(&out)?;
            ports.send_commit(&commit)?;
            if WakeKind::from_u32(header.kind) == WakeKind::End {
                ended = true;
            }
            Ok(())
        })?;
        if woken > 0 {
            last_wake = Instant::now();
            started = true;
        }
        if ended {
            return Ok(());
        }
        if let Some(pid) = args.server_pid
            && !process_alive(pid)
        {
            bail!("world server (pid {pid}) is gone");
        }
        if !started && last_wake.elapsed() > FIRST_WAKE_TIMEOUT {
            bail!("no wake-up from the world server within {FIRST_WAKE_TIMEOUT:?}");
        }
    }
}
