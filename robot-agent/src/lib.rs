//! The robot-agent process: one per robot. It holds the robot's belief map, decides where
//! to go with its policy, talks to teammates in radio range, and answers the world server's
//! wake-ups. The pure logic is in [`agent`] and [`policy`]; [`serve`] is the process's loop
//! over the transport boundary of [`link`], and [`ipc`] is the only module that touches
//! iceoryx2.

pub mod actor;
pub mod agent;
pub mod checkpoint;
pub mod ipc;
pub mod kernels;
pub mod link;
pub mod obs;
pub mod policy;
pub mod record;
pub mod zlink;

use agent::{Agent, PeerMsg, classic_policy};
use anyhow::{Context, Result, bail};
use link::{RobotLink, TrainerLink};
use shared::config::RunConfig;
use shared::msg::{EpisodeMode, IntentHeader, IntentKind, RobotId, TrajHeader, WakeKind, WakeView};
use std::time::{Duration, Instant};

/// Command-line arguments of a robot process.
#[derive(Debug, Clone, clap::Args)]
pub struct AgentArgs {
    /// Run id: selects the run's iceoryx2 prefix, services and config file.
    #[arg(long)]
    pub run_id: String,
    /// Index of the robot this process drives (0-based).
    #[arg(long)]
    pub robot: RobotId,
    /// Process id of the world server; the agent exits when it is gone.
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// Join a run over Zenoh whose world server listens on this endpoint
    /// (`tcp/ADDR:PORT`, the server's `--listen`); the configuration comes from the server,
    /// so no run directory is needed on this host. The run's secret comes from the
    /// environment variable DME_RUN_SECRET (the launcher prints it with the join command).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// With `--connect`: seconds to wait for the world server to answer (it may still be
    /// starting).
    #[arg(long, value_name = "SECONDS", default_value_t = shared::zlink::JOIN_TIMEOUT.as_secs(), requires = "connect")]
    pub join_timeout_s: u64,
    /// With `--connect`: the endpoint this robot listens on for its teammates' messages
    /// (default: an ephemeral port on every interface, or on loopback when the server is on
    /// loopback).
    #[arg(long, value_name = "ENDPOINT", requires = "connect")]
    pub listen: Option<String>,
}

/// How long an agent waits for a wake-up before checking that the server still lives.
const POLL: Duration = Duration::from_millis(200);
/// How long an agent waits for its first wake-up at most.
const FIRST_WAKE_TIMEOUT: Duration = Duration::from_secs(60);

fn process_alive(pid: u32) -> bool {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), None).is_ok()
}

pub use shared::rundir::NET_FILE;

/// How long a robot waits for the weights version an episode asks for.
const WEIGHTS_TIMEOUT: Duration = Duration::from_secs(300);

/// Builds the policy of this robot: a classic one, or a learned one loaded from the
/// configured checkpoint (or, in a training run, initialised for weights from the trainer).
pub fn make_policy(cfg: &RunConfig, run_id: &str) -> Result<Box<dyn policy::Policy>> {
    if let Some(p) = classic_policy(cfg.policy) {
        return Ok(p);
    }
    if cfg.mode == shared::config::RunMode::Train {
        let path = format!("{}{NET_FILE}", shared::rundir::run_dir(run_id));
        let text = std::fs::read(&path).with_context(|| format!("reading {path}"))?;
        return training_policy(cfg, &text).with_context(|| format!("parsing {path}"));
    }
    let path = cfg.checkpoint.as_deref().with_context(|| {
        format!(
            "policy {} needs a checkpoint (--checkpoint DIR)",
            cfg.policy.name()
        )
    })?;
    let actor = checkpoint::load_actor(std::path::Path::new(path))?;
    Ok(Box::new(policy::LearnedPolicy::new(actor)))
}

/// The policy of a training run whose actor is described by the JSON `net` (its weights
/// come from the trainer).
fn training_policy(cfg: &RunConfig, net: &[u8]) -> Result<Box<dyn policy::Policy>> {
    let net: actor::NetConfig = serde_json::from_slice(net)?;
    let actor = actor::ActorRuntime::new(&net, cfg.seed)?;
    Ok(Box::new(policy::LearnedPolicy::new(actor)))
}

/// The newest weights message received from the trainer.
struct ReceivedWeights {
    header: shared::msg::WeightsHeader,
    flat: Vec<f32>,
}

/// Loads the weights version `want` from the trainer into the agent's actor, waiting for
/// it if it has not arrived yet: the online actor for training episodes, the moving
/// average (when the trainer publishes one) for evaluation episodes.
fn ensure_weights(
    agent: &mut Agent,
    train: &impl TrainerLink,
    latest: &mut Option<ReceivedWeights>,
    want: u32,
    mode: EpisodeMode,
) -> Result<()> {
    let t0 = Instant::now();
    while latest.as_ref().map(|r| r.header.version) != Some(want) {
        if let Some((header, flat)) = train.receive_weights()? {
            if header.version > want {
                bail!(
                    "got weights version {} while waiting for {want}",
                    header.version
                );
            }
            *latest = Some(ReceivedWeights { header, flat });
            continue;
        }
        if t0.elapsed() > WEIGHTS_TIMEOUT {
            bail!("weights version {want} did not arrive within {WEIGHTS_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let r = latest.as_ref().context("no weights received")?;
    let len = r.header.len as usize;
    let set = usize::from(mode == EpisodeMode::Eval && r.header.sets >= 2);
    let weights = r.flat.get(set * len..(set + 1) * len).with_context(|| {
        format!(
            "weights version {want}: {} values, the header announces {} sets of {len}",
            r.flat.len(),
            r.header.sets
        )
    })?;
    agent
        .policy_mut()
        .load_weights(r.header.layout_hash, weights)
        .with_context(|| format!("weights version {want}"))
}

/// The team size, if the robot of `args` is one of it.
fn check_robot(args: &AgentArgs, cfg: &RunConfig) -> Result<usize> {
    let n = cfg.robots as usize;
    if args.robot.index() >= n {
        bail!("robot index {} out of range for a team of {n}", args.robot);
    }
    Ok(n)
}

/// A robot over Zenoh. One that joined from another host has no run directory: it asks
/// the server for the actor's network description in training runs, and records nothing.
fn serve_zenoh(args: &AgentArgs, cfg: RunConfig, joined: zlink::Joined) -> Result<()> {
    let n = check_robot(args, &cfg)?;
    let training = cfg.mode == shared::config::RunMode::Train;
    let policy = if training && args.connect.is_some() && classic_policy(cfg.policy).is_none() {
        let net = joined.fetch(shared::zlink::NET)?;
        training_policy(&cfg, &net).context("the server's network description")?
    } else {
        make_policy(&cfg, &args.run_id)?
    };
    let timeout = Duration::from_millis(cfg.agent_timeout_ms);
    let link = zlink::ZenohAgent::open(joined, args.robot, n, timeout)?;
    let train = if training {
        Some(zlink::ZenohTrainer::open(
            link.session(),
            &args.run_id,
            args.robot,
        )?)
    } else {
        None
    };
    let agent = Agent::new(args.robot, cfg, policy);
    let recorder = match args.connect {
        Some(_) => None,
        None => record::AgentRecorder::for_run(&args.run_id, args.robot)?,
    };
    serve_recorded(agent, &link, train.as_ref(), args.server_pid, recorder)
}

/// Runs a robot process until the server shuts the run down or goes away.
pub fn run(args: &AgentArgs) -> Result<()> {
    if let Some(connect) = &args.connect {
        let joined = zlink::Joined::by_hand(
            "a robot",
            &args.run_id,
            connect,
            args.listen.as_deref(),
            Duration::from_secs(args.join_timeout_s),
        )?;
        let cfg = joined.fetch_config()?;
        cfg.validate()
            .context("the world server's run configuration")?;
        if !cfg.remote_robots.contains(&args.robot.get()) {
            bail!(
                "robot {} is started by the run's launcher; the robots that join by hand are {:?}",
                args.robot,
                cfg.remote_robots
            );
        }
        return serve_zenoh(args, cfg, joined);
    }
    let cfg = RunConfig::read(&shared::config::config_path(&args.run_id))?;
    if cfg.transport == shared::config::TransportKind::Zenoh {
        let connect = cfg
            .listen
            .clone()
            .context("a run over zenoh names the server's endpoint (listen)")?;
        let joined = zlink::Joined::from_run_dir(&args.run_id, &connect)?;
        return serve_zenoh(args, cfg, joined);
    }
    let n = check_robot(args, &cfg)?;
    let policy = make_policy(&cfg, &args.run_id)?;
    let training = cfg.mode == shared::config::RunMode::Train;
    let ports = ipc::AgentPorts::open(&args.run_id, args.robot, n, cfg.spin())?;
    let agent = Agent::new(args.robot, cfg, policy);
    let train = if training {
        Some(ipc::TrainPorts::open(&ports, &args.run_id)?)
    } else {
        None
    };
    let recorder = record::AgentRecorder::for_run(&args.run_id, args.robot)?;
    serve_recorded(agent, &ports, train.as_ref(), args.server_pid, recorder)
}

/// The robot's loop: says hello, then answers every wake-up (decode, peers in, decide,
/// peers out, trajectory out, commitment out) until a shutdown wake-up, or until the world
/// server's process `server_pid` is gone. With `train`, it loads the weights each
/// episode asks for and sends a trajectory segment per decision.
pub fn serve(
    agent: Agent,
    link: &impl RobotLink,
    train: Option<&impl TrainerLink>,
    server_pid: Option<u32>,
) -> Result<()> {
    serve_recorded(agent, link, train, server_pid, None)
}

/// [`serve`], logging to `recorder` after every wake-up when the run is recorded.
pub fn serve_recorded(
    mut agent: Agent,
    link: &impl RobotLink,
    train: Option<&impl TrainerLink>,
    server_pid: Option<u32>,
    mut recorder: Option<record::AgentRecorder>,
) -> Result<()> {
    let robot = agent.robot();
    let n = agent.n_robots();
    link.send_commit(&agent::Commit {
        header: IntentHeader {
            robot,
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
    let mut latest_weights: Option<ReceivedWeights> = None;
    let mut traj_buf: Vec<f32> = Vec::new();
    loop {
        let mut shutdown = false;
        let woken = link.wait_wake(POLL, |header, words| -> Result<()> {
            if agent.crash_due(header.tick) {
                // Fault injection for the failure tests: a real SIGKILL of this process.
                let _ = nix::sys::signal::kill(nix::unistd::Pid::this(), nix::sys::signal::SIGKILL);
            }
            let view = WakeView::decode(header, words).context("decoding a wake-up")?;
            if let (Some(start), Some(train)) = (view.start, train) {
                ensure_weights(
                    &mut agent,
                    train,
                    &mut latest_weights,
                    start.weights_version,
                    start.mode,
                )?;
            }
            link.drain_inbox(&mut inbox)?;
            out.clear();
            let commit = agent.handle_wake(header, &view, &mut inbox, &mut out);
            link.send_peers(&out)?;
            if let (Some(step), Some(train)) = (agent.take_traj(), train) {
                traj_buf.clear();
                traj_buf.extend_from_slice(&step.step.frame);
                traj_buf.extend_from_slice(&step.step.vector);
                let h = TrajHeader {
                    episode: step.episode,
                    round: step.round,
                    robot,
                    n_robots: n as u32,
                    action: u32::from(step.step.action),
                    action_mask: u32::from(step.step.mask),
                    reward: step.reward_prev,
                    done: step.done as u32,
                    weights_version: step.weights_version,
                    len: traj_buf.len() as u32,
                    frame_len: step.step.frame.len() as u32,
                    ticks_prev: step.ticks_prev,
                };
                train.send_traj(&h, &traj_buf)?;
            }
            link.send_commit(&commit)?;
            if let Some(recorder) = &mut recorder {
                recorder.after_wake(&agent, header.tick, &view)?;
            }
            if view.kind == WakeKind::Shutdown {
                shutdown = true;
            }
            Ok(())
        })?;
        if woken > 0 {
            last_wake = Instant::now();
            started = true;
        }
        if shutdown {
            return Ok(());
        }
        if let Some(pid) = server_pid
            && !process_alive(pid)
        {
            bail!("world server (pid {pid}) is gone");
        }
        if link.server_gone() {
            bail!("the world server is gone");
        }
        if !started && last_wake.elapsed() > FIRST_WAKE_TIMEOUT {
            bail!("no wake-up from the world server within {FIRST_WAKE_TIMEOUT:?}");
        }
    }
}

#[cfg(test)]
mod serve_tests;
