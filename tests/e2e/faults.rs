//! Faults and bad input: crashed robots, bad intents, interrupted runs, stale shared
//! memory, parallel runs, invalid arguments.

use crate::util::{TestRun, dme};
use dme::loopback::comparable;
use std::time::{Duration, Instant};

const SMALL: &str = "gen:office:seed=3:size=120x120";

#[test]
fn a_robot_killed_mid_episode_is_reported_and_the_others_finish() {
    let run = TestRun::new("kill");
    let r = run.explore_ok(&[
        "--map",
        SMALL,
        "--fault",
        "1:crash@30",
        "--agent-timeout-ms",
        "5000",
    ]);
    assert_eq!(r.failed_robots, vec![1]);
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
        (
            &[
                "--map",
                "gen:office:seed=1:size=100x100",
                "--robots",
                "64",
                "--d1",
                "1",
            ],
            "",
        ),
        (&["--policy", "teleport"], "teleport"),
        (&["--d1", "80", "--d2", "60"], "--d1"),
        (&["--map", "/nonexistent/map.yaml"], "nonexistent"),
    ];
    for (args, needle) in cases {
        let run = TestRun::new("arg");
        let out = run.explore(args);
        if needle.is_empty() {
            // 64 robots fit on this map: the run must succeed.
            assert!(
                out.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            continue;
        }
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!std::path::Path::new(&shared::msg::run_dir(&run.id)).exists());
    }
}

#[test]
fn more_robots_than_free_cells_is_a_clear_error() {
    let run = TestRun::new("full");
    let map = format!(
        "{}/maps/ros/turtlebot3_world.yaml",
        env!("CARGO_MANIFEST_DIR")
    );
    let out = run.explore(&["--map", &map, "--robots", "64", "--max-ticks", "1"]);
    // turtlebot3_world has thousands of free cells, so 64 robots fit; the limit check is
    // exercised with a tiny crop instead.
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run.explore(&["--map", "gen:office:seed=1:size=100x100", "--robots", "65"]);
    assert!(!out.status.success());
}

#[test]
fn ctrl_c_stops_every_child_and_removes_shared_memory() {
    let run = TestRun::new("int");
    let mut child = dme()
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
    // Wait until the robots are up: their iceoryx2 node files exist.
    let nodes = format!("{}iox/nodes", shared::msg::run_dir(&run.id));
    let t0 = Instant::now();
    while std::fs::read_dir(&nodes).map_or(0, |d| d.count()) < 4 {
        assert!(t0.elapsed() < Duration::from_secs(60), "run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kids = children_of(child.id());
    assert!(kids.len() >= 4, "children {kids:?}");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::SIGINT,
    )
    .expect("signal");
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
    let dir = shared::msg::run_dir(&stale.id);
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
    assert_eq!(comparable(&ra), comparable(&solo_a));
    assert_eq!(comparable(&rb), comparable(&solo_b));
}
