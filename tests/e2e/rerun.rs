//! Rerun recordings of real multi-process runs (built with `--features rerun`): a recorded
//! episode read back holds every entity path, one true pose per robot per tick and the
//! final coverage of `result.json`; recording changes no result; bad flags are refused
//! before anything starts.

use crate::util::{TestRun, dme};
use dme::loopback::comparable;
use shared::metrics::EpisodeResult;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::time::{Duration, Instant};
use viz::{entity, rrd};

/// A small generated map so the runs stay quick.
const SMALL: &str = "gen:office:seed=3:size=120x120";

fn trajectory(out: &Path) -> Vec<u8> {
    std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv")
}

#[test]
fn a_recorded_episode_reads_back_with_every_entity_and_the_results_coverage() {
    let run = TestRun::new("rrd");
    let file = run.out.join("episode.rrd");
    let file_arg = file.to_string_lossy().into_owned();
    let r = run.explore_ok(&[
        "--map",
        SMALL,
        "--robots",
        "3",
        "--rerun-save",
        &file_arg,
        "--rerun-map-every",
        "5",
    ]);
    assert!(r.reached_95, "coverage {}", r.explored_fraction);
    let parts = format!("{file_arg}.parts");
    assert!(
        !Path::new(&parts).exists(),
        "the parts are merged and removed"
    );
    let s = rrd::summary(&file).expect("the recording reads back");
    assert_eq!(
        s.recordings.len(),
        1,
        "one episode, one recording: {:?}",
        s.recordings
    );
    let get = |path: &str| {
        s.entities
            .get(path)
            .unwrap_or_else(|| panic!("{path} missing; present: {:?}", s.entities.keys()))
    };
    assert!(get(entity::TRUTH).static_rows >= 1);
    let ticks: Vec<i64> = (0..=r.ticks as i64).collect();
    for i in 0..3 {
        // One true pose per robot at every tick, from 0 to the last.
        assert_eq!(get(&entity::pose(i)).ticks, ticks, "robot {i}'s poses");
        for path in [
            entity::trail(i),
            entity::target(i),
            entity::path(i),
            entity::belief(i),
            entity::own_pose(i),
            entity::frontier(i),
        ] {
            assert!(get(&path).rows >= 1, "{path} has no rows");
        }
        // The belief map is decimated: the first wake-up, then at most one map per 5
        // ticks (and the last, at the episode's end).
        let beliefs = &get(&entity::belief(i)).ticks;
        let within = &beliefs[..beliefs.len() - 1];
        assert!(
            within.windows(2).all(|w| w[1] - w[0] >= 5),
            "robot {i}'s maps closer than 5 ticks: {beliefs:?}"
        );
        assert!(
            beliefs.len() < r.ticks as usize / 2,
            "robot {i}: {} maps",
            beliefs.len()
        );
    }
    assert_eq!(get(entity::LINKS).ticks, ticks);
    assert!(get(entity::MESSAGES).rows >= 1, "no message events");
    let coverage = get(entity::COVERAGE);
    assert_eq!(coverage.ticks, ticks);
    let last = coverage.last_scalar.expect("coverage values");
    assert!(
        (last - r.explored_fraction).abs() < 1e-12,
        "recorded final coverage {last}, result.json {}",
        r.explored_fraction
    );
    let distance = get(entity::DISTANCE).last_scalar.expect("distance values");
    assert!(
        (distance - r.distance_cells).abs() < 1e-6,
        "{distance} vs {}",
        r.distance_cells
    );
    let bytes = get(entity::BYTES).last_scalar.expect("bytes values");
    assert_eq!(bytes, r.bytes_total as f64);
}

#[test]
fn recording_changes_no_result() {
    let args = [
        "--map", SMALL, "--policy", "rf", "--seed", "4", "--robots", "2",
    ];
    let (plain, recorded) = (TestRun::new("rrdA"), TestRun::new("rrdB"));
    let a = plain.explore_ok(&args);
    let file = recorded.out.join("run.rrd").to_string_lossy().into_owned();
    let mut with = args.to_vec();
    with.extend(["--rerun-save", &file]);
    let b = recorded.explore_ok(&with);
    assert_eq!(
        comparable(&a).expect("serialises"),
        comparable(&b).expect("serialises")
    );
    assert!(trajectory(&plain.out) == trajectory(&recorded.out));
}

#[test]
fn each_episode_of_a_batch_is_its_own_recording() {
    let run = TestRun::new("rrdN");
    let file = run.out.join("batch.rrd");
    let out = run.explore(&[
        "--map",
        SMALL,
        "--robots",
        "2",
        "--episodes",
        "2",
        "--rerun-save",
        &file.to_string_lossy(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let results: Vec<EpisodeResult> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a result per line"))
        .collect();
    assert_eq!(results.len(), 2);
    let s = rrd::summary(&file).expect("reads back");
    assert_eq!(s.recordings.len(), 2, "{:?}", s.recordings);
    let poses = &s.entities[&entity::pose(0)];
    let expected: usize = results.iter().map(|r| r.ticks as usize + 1).sum();
    assert_eq!(poses.rows, expected, "one pose per tick of each episode");
}

#[test]
fn a_learned_policy_logs_its_sector_probabilities() {
    let run = TestRun::new("rrdL");
    let file = run.out.join("l.rrd");
    let r = run.explore_ok(&[
        "--map",
        SMALL,
        "--robots",
        "2",
        "--policy",
        "dme-drl",
        "--rerun-save",
        &file.to_string_lossy(),
    ]);
    let s = rrd::summary(&file).expect("reads back");
    for i in 0..2 {
        let rows = s.entities.get(&entity::sectors(i)).map_or(0, |e| e.rows);
        assert!(rows >= 1, "robot {i}: no sector probabilities");
        assert!(
            rows as u64 <= r.per_robot[i].decisions,
            "robot {i}: {rows} rows"
        );
    }
}

#[test]
fn a_viewer_that_is_not_there_neither_stops_nor_changes_the_run() {
    let args = ["--map", SMALL, "--robots", "2", "--seed", "6"];
    let (plain, streamed) = (TestRun::new("rrdC"), TestRun::new("rrdD"));
    let a = plain.explore_ok(&args);
    let mut with = args.to_vec();
    // Nothing listens on port 1.
    with.extend(["--rerun-connect", "127.0.0.1:1"]);
    let mut child = streamed
        .explore_command(&with)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dme starts");
    let deadline = Instant::now() + Duration::from_secs(600);
    while child.try_wait().expect("wait").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the run hung on an absent viewer");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().expect("output");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let b: EpisodeResult = serde_json::from_slice(&out.stdout).expect("one result");
    assert_eq!(comparable(&a).expect("a"), comparable(&b).expect("b"));
}

#[test]
fn bad_rerun_flags_are_refused_before_anything_starts() {
    let dir = std::env::temp_dir().join(format!("dme-e2e-rrdbad-{}", std::process::id()));
    let cases: [(&[&str], &str); 3] = [
        (&["--rerun-save", "x.png"], ".rrd"),
        (&["--rerun-connect", "http://[::1"], "--rerun-connect"),
        (
            &["--rerun", "--rerun-connect", "127.0.0.1:9"],
            "give one of them",
        ),
    ];
    for (flags, said) in cases {
        let out = dme()
            .arg("explore")
            .arg("--out")
            .arg(&dir)
            .args(flags)
            .output()
            .expect("dme runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} accepted");
        assert!(err.contains(said), "{flags:?}: {err}");
        assert!(!dir.exists(), "{flags:?}: the output directory was made");
    }
}

/// The Rerun executable (`DME_RERUN_BIN`, else `rerun` on `PATH`), if installed.
fn rerun_executable() -> Option<std::path::PathBuf> {
    if let Some(bin) = std::env::var_os("DME_RERUN_BIN") {
        return Some(bin.into());
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("rerun"))
        .find(|p| p.is_file())
}

#[test]
fn a_live_stream_reaches_a_listening_rerun_server() {
    let Some(bin) = rerun_executable() else {
        // CI installs the viewer (.ci/run); elsewhere the test needs it installed.
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have the rerun executable (pip install rerun-sdk==0.36.3)"
        );
        eprintln!("skipped: no rerun executable (pip install rerun-sdk==0.36.3)");
        return;
    };
    let run = TestRun::new("rrdS");
    std::fs::create_dir_all(&run.out).expect("out");
    let saved = run.out.join("served.rrd");
    // A port of this test process's own, away from the viewer's default 9876.
    let port = 20_000 + std::process::id() % 20_000;
    let mut server = std::process::Command::new(&bin)
        .arg("--serve-grpc")
        .arg("--port")
        .arg(port.to_string())
        .arg("--save")
        .arg(&saved)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .process_group(0)
        .spawn()
        .expect("rerun starts");
    std::thread::sleep(Duration::from_secs(2));
    let addr = format!("127.0.0.1:{port}");
    let r = run.explore_ok(&["--map", SMALL, "--robots", "2", "--rerun-connect", &addr]);
    // Let the server write what it got, then stop it (its whole process group).
    let mut size = 0;
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(200));
        let now = std::fs::metadata(&saved).map_or(0, |m| m.len());
        if now > 0 && now == size {
            break;
        }
        size = now;
    }
    let pgid = nix::unistd::Pid::from_raw(-(server.id() as i32));
    let _ = nix::sys::signal::kill(pgid, nix::sys::signal::SIGTERM);
    let _ = server.wait();
    let s = rrd::summary(&saved).expect("the server's file reads back");
    assert_eq!(s.recordings.len(), 1, "{:?}", s.recordings);
    let ticks: Vec<i64> = (0..=r.ticks as i64).collect();
    for i in 0..2 {
        assert_eq!(
            s.entities[&entity::pose(i)].ticks,
            ticks,
            "robot {i}'s poses"
        );
        assert!(s.entities[&entity::belief(i)].rows >= 1, "robot {i}'s maps");
    }
    let last = s.entities[entity::COVERAGE].last_scalar.expect("coverage");
    assert!((last - r.explored_fraction).abs() < 1e-12);
}

#[test]
fn training_records_every_nth_evaluation_and_no_training_episode() {
    let run = TestRun::new("rrdT");
    let out = run.out.join("train");
    let file = run.out.join("evals.rrd");
    let status = dme()
        .args(["train", "--quiet", "--run-id", &run.id, "--out"])
        .arg(&out)
        .args(["--maps", "office:1-50:size=100x100", "--max-rounds", "8"])
        .args(["--episodes", "4", "--eval-every", "1", "--eval-maps", "1"])
        .args(["--eval-starts", "1", "--warmup", "4", "--batch", "4"])
        .args(crate::train::SMALL_NET)
        .args(["--rerun-evals", "2", "--rerun-save"])
        .arg(&file)
        .status()
        .expect("dme train runs");
    assert!(status.success(), "dme train failed");
    let s = rrd::summary(&file).expect("reads back");
    // Evaluations after episodes 1, 2, 3 and 4: the first and the third are recorded.
    let keys: Vec<String> = s
        .recordings
        .iter()
        .map(|id| {
            id.rsplit_once("-eval-")
                .map_or(id.clone(), |(_, k)| k.to_string())
        })
        .collect();
    assert_eq!(
        keys,
        ["after-1-map-0", "after-3-map-0"],
        "{:?}",
        s.recordings
    );
    assert!(s.entities.contains_key(&entity::belief(0)));
}
