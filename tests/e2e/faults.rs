//! Faults and bad input: crashed robots, bad intents, interrupted runs, stale shared
//! memory, parallel runs, invalid arguments.

use crate::util::{TestRun, dme};
use dme::loopback::comparable;
use std::time::{Duration, Instant};

const SMALL: &str = "gen:office:seed=3:size=120x120";

#[test]
fn a_robot_killed_mid_episode_is_reported_and_the_others_finish() {
    let run = TestRun::new("kill");
    let r = run.explore_ok(&["--map", SMALL, "--fault", "1:crash@30"]);
    assert_eq!(r.failed_robots, vec![shared::msg::RobotId::new(1)]);
    assert!(r.per_robot[1].failed);
    assert!(r.per_robot[1].failed_at_tick.is_some_and(|t| t >= 30));
    assert!(r.ticks > 30);
    assert!(
        r.reached_95,
        "the two live robots finish: {}",
        r.explored_fraction
    );
}

#[test]
fn intents_through_walls_or_jumping_are_rejected_and_counted() {
    for fault in ["0:jump", "0:wall"] {
        let run = TestRun::new("bad");
        let r = run.explore_ok(&["--map", SMALL, "--fault", fault]);
        assert!(r.rejected_intents >= 1, "{fault}");
        assert_eq!(r.per_robot[0].rejected_steps, r.rejected_intents, "{fault}");
        assert!(r.reached_95, "{fault}");
    }
}

#[test]
fn bad_arguments_fail_before_anything_starts() {
    let cases: [(&[&str], &str); 5] = [
        (&["--robots", "100000"], "robots"),
        (&["--robots", "0"], "robots"),
        (&["--policy", "teleport"], "teleport"),
        (&["--d1", "80", "--d2", "60"], "--d1"),
        (&["--map", "/nonexistent/map.yaml"], "nonexistent"),
    ];
    for (args, needle) in cases {
        let run = TestRun::new("arg");
        let out = run.explore(args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!std::path::Path::new(&shared::rundir::run_dir(&run.id)).exists());
    }
}

/// Writes a ROS map whose free space is a `side` x `side` square inside a wall.
fn tiny_ros_map(dir: &std::path::Path, side: usize) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).expect("dir");
    let n = side + 4;
    let mut pgm = format!("P5\n{n} {n}\n255\n").into_bytes();
    for y in 0..n {
        for x in 0..n {
            let free = (2..2 + side).contains(&x) && (2..2 + side).contains(&y);
            pgm.push(if free { 254 } else { 0 });
        }
    }
    std::fs::write(dir.join("tiny.pgm"), pgm).expect("pgm");
    let yaml = "image: tiny.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    std::fs::write(dir.join("tiny.yaml"), yaml).expect("yaml");
    dir.join("tiny.yaml")
}

#[test]
fn more_robots_than_the_map_can_place_is_a_clear_error() {
    let run = TestRun::new("full");
    let map = tiny_ros_map(&run.out.join("map"), 3);
    let spec = map.to_str().expect("utf8");
    // 9 free cells: 9 robots fit, 10 do not.
    let r = run.explore_ok(&["--map", spec, "--robots", "9", "--comm", "nc"]);
    assert!(r.reached_95);
    let out = run.explore(&["--map", spec, "--robots", "10"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("too few to place 10 robots"), "{err}");
    assert!(!std::path::Path::new(&shared::rundir::run_dir(&run.id)).exists());
}

/// Starts a long `dme explore` (a 600 x 600 map, 3 robots, woken every tick) and waits
/// until its robots are up (their iceoryx2 node files exist); returns the launcher and its
/// children (the server and the robots).
fn start_long_explore(run: &TestRun) -> (std::process::Child, Vec<u32>) {
    let child = dme()
        .args(["explore", "--json", "--run-id", &run.id, "--out"])
        .arg(&run.out)
        .args([
            "--map",
            "gen:office:seed=2:size=600x600",
            "--wake",
            "every-tick",
            "--robots",
            "3",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts");
    wait_running(&run.id);
    let kids = children_of(child.id());
    assert!(kids.len() >= 4, "children {kids:?}");
    (child, kids)
}

fn signal(child: &std::process::Child, sig: nix::sys::signal::Signal) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), sig).expect("signal");
}

#[test]
fn ctrl_c_stops_every_child_and_removes_shared_memory() {
    let run = TestRun::new("int");
    let (mut child, kids) = start_long_explore(&run);
    signal(&child, nix::sys::signal::SIGINT);
    let status = child.wait().expect("exits");
    assert!(!status.success());
    for pid in kids {
        assert!(
            !std::path::Path::new(&format!("/proc/{pid}")).exists() || is_zombie(pid),
            "child {pid} still runs"
        );
    }
    // TestRun's drop asserts that no shared memory and no run directory is left.
}

/// See: issue 13. A SIGKILLed launcher cannot clean up: its role processes must exit on
/// their own (parent-death signal), and the next start removes the dead run's shared
/// memory and run directory.
#[test]
fn a_sigkilled_launcher_takes_its_processes_along_and_the_next_start_cleans_up() {
    let run = TestRun::new("kill9");
    let (mut child, kids) = start_long_explore(&run);
    signal(&child, nix::sys::signal::SIGKILL);
    child.wait().expect("reaped");
    // A watchdog against a hung test, not a timing assertion.
    let watchdog = Instant::now() + Duration::from_secs(120);
    for pid in &kids {
        while std::path::Path::new(&format!("/proc/{pid}")).exists() && !is_zombie(*pid) {
            assert!(
                Instant::now() < watchdog,
                "role process {pid} outlived its launcher"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    // The dead run left its segments (the launcher could not remove them) unless another
    // test's launcher, starting meanwhile, already removed them as stale; either way the
    // next start must leave none.
    let other = TestRun::new("kill9b");
    let r = other.explore_ok(&["--map", "gen:office:seed=3:size=120x120"]);
    assert!(r.reached_95);
    let left = crate::util::left_behind(&run.id);
    assert!(left.is_empty(), "the dead run is still there: {left:?}");
    // TestRun's drop checks both runs once more.
}

/// Waits until every robot of the run said hello (the server writes `running.json`).
fn wait_running(run_id: &str) {
    let path = format!(
        "{}{}",
        shared::rundir::run_dir(run_id),
        sim_server::RUNNING_FILE
    );
    // A watchdog against a hung test, not a timing assertion: a healthy start takes well
    // under a second.
    let watchdog = Instant::now() + Duration::from_secs(300);
    while !std::path::Path::new(&path).exists() {
        if Instant::now() > watchdog {
            panic!("run {run_id} never started (no {path})");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn is_zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rsplit(')')
                .next()
                .is_some_and(|r| r.trim_start().starts_with('Z'))
        })
        .unwrap_or(true)
}

#[test]
fn a_stale_segment_from_a_crashed_run_does_not_break_the_next_run() {
    // Fake the remains of a crashed run: a run directory owned by a dead process and a
    // shared-memory object with its prefix.
    let stale = TestRun::new("stale");
    let dead = std::process::Command::new("true").spawn().expect("spawn");
    let dead_pid = dead.id();
    let _ = {
        let mut d = dead;
        d.wait()
    };
    let dir = shared::rundir::run_dir(&stale.id);
    std::fs::create_dir_all(format!("{dir}iox")).expect("dir");
    std::fs::write(format!("{dir}owner.pid"), dead_pid.to_string()).expect("owner");
    let shm = format!(
        "/dev/shm/{}leftover_node.global_mgmt",
        shared::msg::iox_prefix(&stale.id)
    );
    std::fs::write(&shm, [0u8; 16]).expect("shm");
    let run = TestRun::new("after");
    let r = run.explore_ok(&["--map", SMALL]);
    assert!(r.reached_95);
    assert!(
        !std::path::Path::new(&shm).exists(),
        "stale segment not removed"
    );
    assert!(
        !std::path::Path::new(&dir).exists(),
        "stale run dir not removed"
    );
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let a = TestRun::new("parA");
    let b = TestRun::new("parB");
    let args_a = ["--map", SMALL, "--seed", "21", "--policy", "rf"];
    let args_b = ["--map", SMALL, "--seed", "22", "--policy", "utility"];
    let (ra, rb) = std::thread::scope(|s| {
        let ha = s.spawn(|| a.explore_ok(&args_a));
        let hb = s.spawn(|| b.explore_ok(&args_b));
        (ha.join().expect("a"), hb.join().expect("b"))
    });
    let solo_a = TestRun::new("soloA").explore_ok(&args_a);
    let solo_b = TestRun::new("soloB").explore_ok(&args_b);
    assert_eq!(
        comparable(&ra).expect("serialises"),
        comparable(&solo_a).expect("serialises")
    );
    assert_eq!(
        comparable(&rb).expect("serialises"),
        comparable(&solo_b).expect("serialises")
    );
}

#[test]
fn an_external_sigkill_of_a_robot_is_detected_and_reported() {
    let run = TestRun::new("ext");
    let child = dme()
        .args(["explore", "--json", "--run-id", &run.id, "--out"])
        .arg(&run.out)
        .args([
            "--map",
            "gen:office:seed=2:size=400x400",
            "--wake",
            "every-tick",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts");
    wait_running(&run.id);
    let victim = children_of(child.id())
        .into_iter()
        .find(|&pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args: Vec<&[u8]> = cmd.split(|&b| b == 0).collect();
            args.contains(&b"__agent".as_slice())
                && args.windows(2).any(|w| w[0] == b"--robot" && w[1] == b"1")
        })
        .expect("robot 1 runs");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(victim as i32),
        nix::sys::signal::SIGKILL,
    )
    .expect("kill");
    let out = child.wait_with_output().expect("exits");
    assert!(
        out.status.success(),
        "the run must finish without the killed robot"
    );
    let r: shared::metrics::EpisodeResult = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(r.failed_robots, vec![shared::msg::RobotId::new(1)]);
    assert_eq!(r.pids.agents[1], victim);
    assert!(r.ticks > 0);
}
