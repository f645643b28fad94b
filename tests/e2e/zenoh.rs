//! Runs over Zenoh: the same results as over iceoryx2 on one host, a robot that joins by
//! hand with `dme agent --connect`, hosts in their own network namespaces, packet loss, and
//! a host that goes away mid-episode.

use crate::util::{TestRun, dme, parse_result};
use dme::loopback::comparable;
use dme::netns::Hosts;
use shared::metrics::EpisodeResult;
use shared::msg::RobotId;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// A small generated map so the runs stay quick.
const SMALL: &str = "gen:office:seed=3:size=120x120";

/// The run secret of the tests whose launcher and robots get it from the environment.
const SECRET: &str = "e2e-test-secret-0123456789abcdef0123";

fn same(a: &EpisodeResult, b: &EpisodeResult, what: &str) {
    assert_eq!(
        comparable(a).expect("serialises"),
        comparable(b).expect("serialises"),
        "{what}"
    );
}

#[test]
fn a_run_over_zenoh_gives_the_iceoryx2_result() {
    for (policy, enc) in [("nf", "delta"), ("utility", "full")] {
        let base = [
            "--map",
            SMALL,
            "--policy",
            policy,
            "--map-encoding",
            enc,
            "--seed",
            "6",
        ];
        let shm = TestRun::new("zi").explore_ok(&base);
        let z = TestRun::new("zz").explore_ok(&[&base[..], &["--transport", "zenoh"]].concat());
        assert_eq!(z.config.transport, shared::config::TransportKind::Zenoh);
        assert!(z.bytes_map > 0, "{policy}: maps were exchanged");
        same(&shm, &z, policy);
    }
}

#[test]
fn zenoh_options_are_checked_before_anything_starts() {
    for (args, says) in [
        (
            &["--listen", "tcp/127.0.0.1:7447"][..],
            "need --transport zenoh",
        ),
        (
            &["--transport", "zenoh", "--listen", "udp/1.2.3.4:5"][..],
            "tcp/HOST:PORT",
        ),
        (
            &["--transport", "zenoh", "--remote-robots", "1"][..],
            "needs --listen",
        ),
        (
            &["--transport", "zenoh", "--agent-timeout-ms", "3000"][..],
            "needs at least 7000 ms",
        ),
        (
            &[
                "--transport",
                "zenoh",
                "--listen",
                "tcp/127.0.0.1:7447",
                "--remote-robots",
                "7",
            ][..],
            "robots 0..3",
        ),
    ] {
        let run = TestRun::new("zbad");
        let out = run.explore(args);
        assert!(!out.status.success(), "{args:?} must be refused");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!run.out.exists(), "{args:?}: no output directory");
    }
    let out = dme()
        .args(["agent", "--run-id", "x", "--robot", "0"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--connect"));
}

/// The arguments of `dme agent` joining run `run_id` at `endpoint` as robot `robot`.
fn join_args<'a>(endpoint: &'a str, run_id: &'a str, robot: &'a str) -> [&'a str; 7] {
    [
        "agent",
        "--connect",
        endpoint,
        "--run-id",
        run_id,
        "--robot",
        robot,
    ]
}

fn spawn_agent(mut cmd: std::process::Command) -> Child {
    cmd.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("dme agent starts")
}

/// The secret in the join command a launcher printed on `stderr`, and the lines it read.
fn printed_secret(stderr: &mut impl std::io::BufRead) -> (String, String) {
    let mut seen = String::new();
    let mut line = String::new();
    while stderr.read_line(&mut line).expect("launcher's stderr") > 0 {
        seen.push_str(&line);
        if let Some(rest) = line
            .split(&format!("{}=", shared::zlink::SECRET_ENV))
            .nth(1)
        {
            let secret = rest
                .split_whitespace()
                .next()
                .expect("a secret")
                .to_string();
            return (secret, seen);
        }
        line.clear();
    }
    panic!("the launcher printed no join command: {seen}");
}

#[test]
fn a_robot_started_by_hand_joins_with_dme_agent_connect() {
    let base = ["--map", SMALL, "--policy", "nf", "--seed", "8"];
    let shm = TestRun::new("zhi").explore_ok(&base);
    let run = TestRun::new("zhand");
    let endpoint = shared::zlink::free_loopback_endpoint().expect("a free port");
    let mut launcher = run
        .explore_command(
            &[
                &base[..],
                &[
                    "--transport",
                    "zenoh",
                    "--listen",
                    &endpoint,
                    "--remote-robots",
                    "1",
                ],
            ]
            .concat(),
        )
        .env_remove(shared::zlink::SECRET_ENV)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("dme explore starts");
    let mut stderr = std::io::BufReader::new(launcher.stderr.take().expect("piped"));
    let (secret, mut said_by_launcher) = printed_secret(&mut stderr);
    assert!(
        said_by_launcher.contains(&format!(
            "{}={secret} dme agent --connect {endpoint} --run-id {} --robot 1",
            shared::zlink::SECRET_ENV,
            run.id
        )),
        "the launcher prints the command that joins: {said_by_launcher}"
    );
    let refused = |secret: Option<&str>, robot: &str, extra: &[&str]| -> String {
        let mut cmd = dme();
        cmd.args(join_args(&endpoint, &run.id, robot)).args(extra);
        match secret {
            Some(s) => cmd.env(shared::zlink::SECRET_ENV, s),
            None => cmd.env_remove(shared::zlink::SECRET_ENV),
        };
        let out = cmd.output().expect("dme agent runs");
        assert!(
            !out.status.success(),
            "robot {robot} with secret {secret:?} joined"
        );
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // Without the secret, or with another one, nobody joins, and the run is unharmed.
    let said = refused(None, "1", &[]);
    assert!(said.contains(shared::zlink::SECRET_ENV), "{said}");
    let said = refused(
        Some("not-the-run-secret-at-all-0123456789abcdef"),
        "1",
        &["--join-timeout-s", "3"],
    );
    assert!(said.contains("answered within 3s"), "{said}");
    // Robot 0 is the launcher's: a second robot 0 is refused.
    let said = refused(Some(&secret), "0", &[]);
    assert!(said.contains("started by the run's launcher"), "{said}");
    let mut agent = dme();
    agent
        .args(join_args(&endpoint, &run.id, "1"))
        .env(shared::zlink::SECRET_ENV, &secret);
    let agent = spawn_agent(agent).wait_with_output().expect("agent exits");
    std::io::Read::read_to_string(&mut stderr, &mut said_by_launcher).expect("stderr");
    let out = launcher.wait_with_output().expect("launcher exits");
    assert!(
        agent.status.success(),
        "the robot started by hand failed: {}",
        String::from_utf8_lossy(&agent.stderr)
    );
    assert!(
        out.status.success(),
        "the launcher failed: {said_by_launcher}"
    );
    same(
        &shm,
        &parse_result(&out, "the run with a robot joined by hand"),
        "joined by hand",
    );
}

/// See: issue 11. A training run over Zenoh, one of its robots started by hand (which
/// asks the server for the actor's network description and the trainer for its weights),
/// and one whose trainer is started by hand, train to the same weights, metrics and
/// evaluations as over iceoryx2.
#[test]
fn training_over_zenoh_with_a_robot_or_the_trainer_joined_by_hand_matches_iceoryx2() {
    use crate::train::{metrics_without_timings, tensors, train_command};
    const MAPS: &str = "office:1-50:size=160x160";
    let args = ["--episodes", "4"];
    let run = TestRun::new("ztrs");
    let shm = run.out.join("shm");
    let status = train_command(&run, &shm, MAPS, 1, &args)
        .status()
        .expect("dme train runs");
    assert!(status.success(), "dme train over iceoryx2 failed");
    let zrun = TestRun::new("ztrz");
    let z = zrun.out.join("zenoh");
    let endpoint = shared::zlink::free_loopback_endpoint().expect("a free port");
    let over_zenoh = [
        "--transport",
        "zenoh",
        "--listen",
        &endpoint,
        "--remote-robots",
        "1",
    ];
    let launcher = train_command(&zrun, &z, MAPS, 1, &[&args[..], &over_zenoh].concat())
        .env(shared::zlink::SECRET_ENV, SECRET)
        .stderr(Stdio::piped())
        .spawn()
        .expect("dme train starts");
    // The launcher started this run's trainer (and the run waits for robot 1): a trainer
    // that tries to join is refused.
    let intruder = dme()
        .args([
            "trainer",
            "--connect",
            &endpoint,
            "--run-id",
            &zrun.id,
            "--out",
        ])
        .arg(zrun.out.join("intruder"))
        .env(shared::zlink::SECRET_ENV, SECRET)
        .output()
        .expect("dme trainer runs");
    let said = String::from_utf8_lossy(&intruder.stderr);
    assert!(!intruder.status.success(), "a second trainer joined");
    assert!(said.contains("has its trainer already"), "{said}");
    let mut agent = dme();
    agent
        .args(join_args(&endpoint, &zrun.id, "1"))
        .env(shared::zlink::SECRET_ENV, SECRET);
    let agent = spawn_agent(agent).wait_with_output().expect("agent exits");
    let out = launcher.wait_with_output().expect("launcher exits");
    assert!(
        out.status.success(),
        "dme train over zenoh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        agent.status.success(),
        "the robot started by hand failed: {}",
        String::from_utf8_lossy(&agent.stderr)
    );
    let same_training = |z: &std::path::Path, what: &str| {
        let updates: u64 = metrics_without_timings(z)
            .last()
            .and_then(|l| l.split(',').nth(12)?.parse().ok())
            .expect("updates_total");
        assert!(updates > 0, "{what}: no MADDPG update ran");
        assert_eq!(
            metrics_without_timings(&shm),
            metrics_without_timings(z),
            "{what}"
        );
        for f in ["checkpoint/trainer.safetensors", "best/actor.safetensors"] {
            assert_eq!(
                tensors(&shm.join(f)),
                tensors(&z.join(f)),
                "{what}: {f} differs"
            );
        }
        assert_eq!(
            std::fs::read_to_string(shm.join("eval.csv")).expect("eval"),
            std::fs::read_to_string(z.join("eval.csv")).expect("eval"),
            "{what}"
        );
    };
    same_training(&z, "a robot joined by hand");
    // The trainer joined by hand: it asks the server for the run's configuration, plan,
    // network and trainer settings, and writes its outputs where it is told.
    let trun = TestRun::new("ztrt");
    let endpoint = shared::zlink::free_loopback_endpoint().expect("a free port");
    let remote = [
        "--transport",
        "zenoh",
        "--listen",
        &endpoint,
        "--remote-trainer",
    ];
    let launcher = train_command(
        &trun,
        &trun.out.join("launcher"),
        MAPS,
        1,
        &[&args[..], &remote].concat(),
    )
    .env(shared::zlink::SECRET_ENV, SECRET)
    .stderr(Stdio::piped())
    .spawn()
    .expect("dme train starts");
    let t = trun.out.join("trainer");
    let trainer = dme()
        .args([
            "trainer",
            "--connect",
            &endpoint,
            "--run-id",
            &trun.id,
            "--out",
        ])
        .arg(&t)
        .env(shared::zlink::SECRET_ENV, SECRET)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("dme trainer runs");
    let out = launcher.wait_with_output().expect("launcher exits");
    assert!(
        trainer.status.success(),
        "the trainer started by hand failed: {}",
        String::from_utf8_lossy(&trainer.stderr)
    );
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "dme train --remote-trainer failed: {said}"
    );
    assert!(
        said.contains("dme trainer --connect"),
        "the join command is printed: {said}"
    );
    same_training(&t, "the trainer joined by hand");
    // Its output directory draws its curves as the launcher's does.
    let replot = dme()
        .args(["train", "--replot"])
        .arg(&t)
        .output()
        .expect("dme train --replot runs");
    assert!(
        replot.status.success(),
        "{}",
        String::from_utf8_lossy(&replot.stderr)
    );
    assert!(t.join("curve.png").exists());
}

/// The world server's host and three robot hosts, or `None` (with the reason printed)
/// where network namespaces cannot be made.
fn hosts() -> Option<Hosts> {
    match Hosts::new(&["server", "r0", "r1", "r2"]) {
        Ok(h) => Some(h),
        Err(why) => {
            eprintln!("skipping: network namespaces are not available here ({why})");
            None
        }
    }
}

/// `dme ARGS` run on host `node`.
fn dme_on(h: &Hosts, node: &str, args: &[&str]) -> std::process::Command {
    let mut cmd = h.command(node, std::path::Path::new(env!("CARGO_BIN_EXE_dme")));
    cmd.args(args).env_remove("IOX2_LOG_LEVEL");
    cmd
}

/// Starts a 3-robot run on host `server` whose robots each join from their own host.
fn start_across(h: &Hosts, run: &TestRun, args: &[&str]) -> (Child, Vec<Child>) {
    let endpoint = format!("tcp/{}:7447", h.addr("server").expect("a host"));
    let mut launcher = dme_on(
        h,
        "server",
        &[
            "explore",
            "--json",
            "--run-id",
            &run.id,
            "--out",
            run.out.to_str().expect("utf-8 path"),
            "--robots",
            "3",
            "--transport",
            "zenoh",
            "--listen",
            &endpoint,
            "--remote-robots",
            "0,1,2",
        ],
    );
    launcher
        .args(args)
        .env(shared::zlink::SECRET_ENV, SECRET)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let launcher = launcher.spawn().expect("dme explore starts");
    let agents = ["r0", "r1", "r2"]
        .iter()
        .enumerate()
        .map(|(i, node)| {
            let robot = i.to_string();
            let mut agent = dme_on(h, node, &join_args(&endpoint, &run.id, &robot));
            agent.env(shared::zlink::SECRET_ENV, SECRET);
            spawn_agent(agent)
        })
        .collect();
    (launcher, agents)
}

#[test]
fn robots_on_their_own_hosts_reach_95_percent_with_the_iceoryx2_result() {
    let Some(h) = hosts() else { return };
    let base = ["--policy", "nf", "--seed", "2"];
    let shm = TestRun::new("zns").explore_ok(&[&base[..], &["--robots", "3"]].concat());
    let run = TestRun::new("znet");
    let (launcher, agents) = start_across(&h, &run, &base);
    let out = launcher.wait_with_output().expect("launcher exits");
    for (i, a) in agents.into_iter().enumerate() {
        let a = a.wait_with_output().expect("agent exits");
        assert!(
            a.status.success(),
            "robot {i}: {}",
            String::from_utf8_lossy(&a.stderr)
        );
    }
    let r = parse_result(&out, "the run across hosts");
    assert!(r.reached_95, "coverage {}", r.explored_fraction);
    same(&shm, &r, "across hosts");
    // Maps go from robot to robot: the server's host sends and receives far less than the
    // robots' map messages, which all crossed the bridge between robot hosts.
    let server = h.sent_bytes("server").expect("counter");
    let robots: u64 = ["r0", "r1", "r2"]
        .iter()
        .map(|n| h.sent_bytes(n).expect("counter"))
        .sum();
    assert!(r.bytes_map > 1_000_000, "maps exchanged: {}", r.bytes_map);
    assert!(
        robots >= r.bytes_map,
        "robot hosts sent {robots} B for {} B of maps",
        r.bytes_map
    );
    assert!(
        server * 5 < r.bytes_map,
        "the server's host sent {server} B"
    );
}

#[test]
fn lost_packets_change_nothing_and_a_host_that_goes_away_is_a_failed_robot() {
    let Some(h) = hosts() else { return };
    h.rate_limit("20mbit").expect("tc tbf");
    let lossy = h.random_loss(2);
    if !lossy {
        eprintln!("nft is not installed: only the rate limit's queue drops packets");
    }
    let base = ["--map", SMALL, "--policy", "nf", "--seed", "4"];
    let shm = TestRun::new("zls").explore_ok(&[&base[..], &["--robots", "3"]].concat());
    let run = TestRun::new("zloss");
    let (launcher, agents) = start_across(&h, &run, &base);
    let r = parse_result(
        &launcher.wait_with_output().expect("exits"),
        "the lossy run",
    );
    for a in agents {
        a.wait_with_output().expect("agent exits");
    }
    let dropped = h.dropped_packets().expect("counters");
    // 2 % of some thousand packets: none dropped would mean the rule did nothing.
    assert!(!lossy || dropped > 0, "the fault dropped no packet");
    eprintln!("packets dropped on the bridge: {dropped}");
    // TCP sends again what was dropped: the run is the same, only slower.
    same(&shm, &r, "over lossy links");
    assert!(r.per_robot.iter().all(|p| p.msgs_lost == 0));

    // Robot 2's host goes away mid-episode: its link stops carrying anything.
    let run = TestRun::new("zgone");
    let (launcher, mut agents) = start_across(&h, &run, &["--policy", "nf", "--seed", "4"]);
    let running = std::path::PathBuf::from(format!(
        "{}{}",
        shared::rundir::run_dir(&run.id),
        sim_server::RUNNING_FILE
    ));
    let t0 = Instant::now();
    let mut launcher = launcher;
    while !running.exists() {
        if t0.elapsed() > Duration::from_secs(60) || launcher.try_wait().ok().flatten().is_some() {
            let _ = launcher.kill();
            let out = launcher.wait_with_output().expect("exits");
            panic!(
                "the run never went live: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    h.cut("r2").expect("link down");
    let r = parse_result(
        &launcher.wait_with_output().expect("exits"),
        "the run that lost a host",
    );
    let _ = agents[2].kill();
    let said: Vec<String> = agents
        .into_iter()
        .map(|a| {
            let out = a.wait_with_output().expect("agent exits");
            String::from_utf8_lossy(&out.stderr).into_owned()
        })
        .collect();
    assert_eq!(
        r.failed_robots,
        vec![RobotId::new(2)],
        "the robots said {said:?}; per robot {:?}",
        r.per_robot
            .iter()
            .map(|p| (p.robot, p.failed_at_tick))
            .collect::<Vec<_>>()
    );
    assert!(r.ticks > 0);
}
