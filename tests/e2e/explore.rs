//! Exploration through real processes: coverage, policies, maps, determinism.

use crate::util::{TestRun, repo_map};
use dme::loopback::comparable;

/// A small generated map so the many runs below stay quick.
const SMALL: &str = "gen:office:seed=3:size=120x120";

#[test]
fn three_nf_robots_reach_95_percent_on_the_default_map() {
    let run = TestRun::new("nf3");
    let r = run.explore_ok(&["--robots", "3", "--policy", "nf"]);
    assert!(r.reached_95, "coverage {}", r.explored_fraction);
    assert!(r.explored_fraction >= 0.95);
    assert!(r.distance_cells > 0.0);
    assert_eq!(r.per_robot.len(), 3);
    // One OS process per robot plus the server, all distinct from the launcher.
    let mut pids = r.pids.agents.clone();
    pids.push(r.pids.server);
    pids.push(r.pids.launcher);
    pids.sort_unstable();
    pids.dedup();
    assert_eq!(pids.len(), 5, "pids {:?}", r.pids);
    assert!(run.out.join("final.png").exists());
    assert!(run.out.join("trajectory.csv").exists());
    assert!(run.out.join("result.json").exists());
}

#[test]
fn every_policy_and_comm_model_completes() {
    for policy in ["rf", "nf", "nf-sector", "utility"] {
        for comm in ["nc", "cc", "lc"] {
            let run = TestRun::new("pc");
            let r = run.explore_ok(&["--map", SMALL, "--policy", policy, "--comm", comm]);
            assert!(
                r.reached_95,
                "{policy}/{comm}: coverage {}",
                r.explored_fraction
            );
            assert!(r.failed_robots.is_empty(), "{policy}/{comm}");
        }
    }
}

#[test]
fn rounds_schedule_completes() {
    let run = TestRun::new("rounds");
    let r = run.explore_ok(&[
        "--map",
        SMALL,
        "--schedule",
        "rounds",
        "--max-rounds",
        "400",
    ]);
    assert!(r.reached_95, "coverage {}", r.explored_fraction);
    assert!(r.rounds > 0);
}

#[test]
fn same_command_twice_gives_identical_results() {
    let args = [
        "--map", SMALL, "--policy", "rf", "--seed", "11", "--comm", "lc",
    ];
    let (run_a, run_b) = (TestRun::new("detA"), TestRun::new("detB"));
    let a = run_a.explore_ok(&args);
    let b = run_b.explore_ok(&args);
    assert_eq!(
        comparable(&a).expect("serialises"),
        comparable(&b).expect("serialises")
    );
    assert_ne!(a.pids.server, b.pids.server);
    // Not only the summary: every robot's cell at every tick, and the final picture of the
    // explored map.
    for file in ["trajectory.csv", "final.png"] {
        let read = |run: &TestRun| std::fs::read(run.out.join(file)).expect(file);
        assert!(
            read(&run_a) == read(&run_b),
            "{file} differs between identical runs"
        );
    }
}

#[test]
fn waking_on_events_gives_the_same_result_as_every_tick_lockstep() {
    for policy in ["nf", "utility", "rf"] {
        let base = [
            "--map",
            SMALL,
            "--policy",
            policy,
            "--seed",
            "5",
            "--map-encoding",
            "delta",
        ];
        let ev = TestRun::new("ev").explore_ok(&[&base[..], &["--wake", "event"]].concat());
        let et = TestRun::new("et").explore_ok(&[&base[..], &["--wake", "every-tick"]].concat());
        let mut a = comparable(&ev).expect("serialises");
        let mut b = comparable(&et).expect("serialises");
        for v in [&mut a, &mut b] {
            let o = v.as_object_mut().expect("object");
            o.remove("wake_phases");
            o["config"].as_object_mut().expect("config").remove("wake");
        }
        assert_eq!(a, b, "{policy}");
        assert!(ev.wake_phases <= et.wake_phases, "{policy}");
        if policy == "rf" {
            // Long walks to random frontiers: most ticks need no agent at all.
            assert!(
                ev.wake_phases < et.wake_phases,
                "{policy}: event mode should need fewer round trips"
            );
        }
    }
}

#[test]
fn polling_before_blocking_changes_no_result() {
    // Polling changes only who waits how: the wake-ups drained while polling, and the
    // answers, must be exactly those that blocking would have delivered.
    let base = [
        "--map", SMALL, "--policy", "nf", "--seed", "3", "--robots", "3",
    ];
    let blocked = TestRun::new("block").explore_ok(&base);
    let polled = TestRun::new("poll").explore_ok(&[&base[..], &["--spin-us", "500"]].concat());
    assert_eq!(polled.config.spin_us, 500);
    assert_eq!(
        comparable(&blocked).expect("serialises"),
        comparable(&polled).expect("serialises")
    );
}

#[test]
fn multi_process_run_matches_the_in_process_oracle() {
    let run = TestRun::new("oracle");
    let r = run.explore_ok(&["--map", SMALL, "--policy", "utility", "--seed", "9"]);
    let (out, _) = dme::loopback::run_in_process(&r.config).expect("in-process run");
    let mut a = comparable(&r).expect("serialises");
    let mut b = comparable(&out.result).expect("serialises");
    for v in [&mut a, &mut b] {
        v.as_object_mut().expect("object").remove("config");
    }
    assert_eq!(a, b);
}

#[test]
fn knobbed_generated_maps_explore_to_95_percent() {
    // Clutter, pillars, ragged walls and outlines leave every free cell reachable, so a team
    // still covers the map.
    for spec in [
        "gen:office:seed=4:size=160x160:clutter=1:ragged=1:pillars=1:outline=1",
        "gen:house:seed=5:size=160x160:resolution=0.08:clutter=0.7:ragged=0.7:corridors=1",
    ] {
        let run = TestRun::new("knob");
        let r = run.explore_ok(&["--map", spec, "--robots", "2"]);
        assert!(r.failed_robots.is_empty(), "{spec}");
        assert!(r.reached_95, "{spec}: coverage {}", r.explored_fraction);
    }
}

#[test]
fn each_repository_map_explores() {
    // Large real maps run to a tick limit; small ones to 95 %.
    let maps = [
        ("ros/turtlebot3_world.yaml", None),
        ("ros/aws_small_house.yaml", Some("600")),
        ("ros/intel_lab.yaml", Some("300")),
        ("ros/willow_garage_gazebo.yaml", Some("300")),
        ("houseexpo/0004d52d1aeeb8ae6de39d6bd993e992.json", None),
        ("houseexpo/0a1b29dba355df2ab02630133187bfab.json", None),
    ];
    for (rel, limit) in maps {
        let run = TestRun::new("map");
        let spec = repo_map(rel);
        let mut args = vec!["--map", spec.as_str(), "--robots", "2"];
        if let Some(l) = limit {
            args.extend(["--max-ticks", l]);
        }
        let r = run.explore_ok(&args);
        assert!(r.failed_robots.is_empty(), "{rel}");
        assert!(
            r.explored_fraction > 0.02,
            "{rel}: coverage {}",
            r.explored_fraction
        );
        if limit.is_none() {
            assert!(r.reached_95, "{rel}: coverage {}", r.explored_fraction);
        }
    }
}

#[test]
fn the_shipped_checkpoints_reach_95_percent_on_the_default_map() {
    for policy in ["dme-drl", "maddpg"] {
        for schedule in ["async", "rounds"] {
            let run = TestRun::new("ship");
            let r = run.explore_ok(&["--policy", policy, "--schedule", schedule]);
            assert!(
                r.reached_95,
                "{policy}/{schedule}: coverage {}",
                r.explored_fraction
            );
            assert_eq!(r.config.policy.name(), policy);
        }
    }
}

#[test]
fn runs_started_together_without_out_get_their_own_directories() {
    // Two `dme explore` started at once with the same policy and seed used to share
    // `runs/explore__...__UNIXTIME`, and one could not find its result.json.
    let a = TestRun::new("outa");
    let b = TestRun::new("outb");
    std::fs::create_dir_all(&a.out).expect("work dir");
    let start = |run: &TestRun| {
        crate::util::dme()
            .current_dir(&a.out)
            .args([
                "explore", "--json", "--map", SMALL, "--policy", "nf", "--run-id",
            ])
            .arg(&run.id)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("dme starts")
    };
    let (ca, cb) = (start(&a), start(&b));
    for child in [ca, cb] {
        let out = child.wait_with_output().expect("dme runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let dirs: Vec<_> = std::fs::read_dir(a.out.join("runs"))
        .expect("runs/")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(dirs.len(), 2, "{dirs:?}");
    for d in &dirs {
        assert!(
            d.join("result.json").exists(),
            "{} has no result",
            d.display()
        );
    }
}
