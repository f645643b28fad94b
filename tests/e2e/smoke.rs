//! Smoke tests of the evaluation suites and the benchmarks as a user runs them (`--quick`):
//! they complete, write their JSON and report files, and leave nothing behind.

use crate::util::{TestRun, dme, left_behind, run_ids_of};
use std::path::Path;

/// Runs `dme eval ARGS --out OUT` to success and checks that no run of it left shared
/// memory or a run directory behind (its run ids are its own, made from its pid).
fn eval_ok(args: &[&str], out: &Path) {
    let child = dme()
        .arg("eval")
        .args(args)
        .arg("--out")
        .arg(out)
        .spawn()
        .expect("dme eval starts");
    let pid = child.id();
    let status = child.wait_with_output().expect("dme eval runs").status;
    assert!(status.success(), "dme eval {args:?}: {status}");
    let left = left_behind(&run_ids_of(pid));
    assert!(left.is_empty(), "dme eval {args:?} left {left:?}");
}

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("json")
}

#[test]
fn eval_quick_writes_the_report_tables_and_figures() {
    let run = TestRun::new("evq");
    let out = run.out.join("eval");
    let args = ["--suite", "paper", "--quick", "--jobs", "2"];
    eval_ok(&args, &out);
    for f in [
        "episodes.csv",
        "report.md",
        "distance.md",
        "time.md",
        "comm.md",
        "scaling.md",
        "fig_distance.png",
        "fig_scaling.png",
        "eval.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let rows = std::fs::read_to_string(out.join("episodes.csv")).expect("csv");
    let n = rows.lines().count();
    assert!(n > 10, "only {n} rows");
    // Rerunning resumes: nothing new to run, the same rows byte for byte.
    eval_ok(&args, &out);
    assert_eq!(
        std::fs::read_to_string(out.join("episodes.csv")).expect("csv"),
        rows
    );
    // An interrupted evaluation (rows deleted) runs exactly the missing episodes again,
    // with the same results.
    let kept: String = rows.lines().take(n - 3).map(|l| format!("{l}\n")).collect();
    std::fs::write(out.join("episodes.csv"), kept).expect("truncate");
    eval_ok(&args, &out);
    let mut again: Vec<String> = std::fs::read_to_string(out.join("episodes.csv"))
        .expect("csv")
        .lines()
        .map(|l| strip_wall_time(l, &rows))
        .collect();
    let mut want: Vec<String> = rows.lines().map(|l| strip_wall_time(l, &rows)).collect();
    again.sort();
    want.sort();
    assert_eq!(again, want, "the re-run rows differ from the first run's");
}

/// A CSV row without its wall-time columns (the only ones a re-run may change).
fn strip_wall_time(line: &str, csv: &str) -> String {
    let header: Vec<&str> = csv.lines().next().unwrap_or_default().split(',').collect();
    line.split(',')
        .zip(&header)
        .filter(|(_, h)| !h.contains("wall"))
        .map(|(v, _)| v)
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn eval_real_quick_plays_the_smallest_real_maps_within_their_tick_budgets() {
    let run = TestRun::new("evr");
    let out = run.out.join("eval");
    let args = ["--suite", "real", "--quick", "--jobs", "2"];
    eval_ok(&args, &out);
    for f in [
        "episodes.csv",
        "report.md",
        "distance.md",
        "time.md",
        "fig_distance.png",
        "eval.json",
        "settings.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    for f in ["comm.md", "scaling.md", "fig_scaling.png"] {
        assert!(
            !out.join(f).exists(),
            "{f}: not an experiment of the real suite"
        );
    }
    let doc = json(&out.join("eval.json"));
    assert_eq!(doc["suite"], "real");
    let maps = doc["maps"].as_array().expect("maps");
    assert_eq!(maps.len(), 2, "--quick plays 2 maps");
    for m in maps {
        assert!(m["spec"].as_str().is_some_and(|s| s.starts_with("maps/")));
        for side in ["width", "height"] {
            let cells = m[side].as_u64().expect("cells");
            assert!((100..=500).contains(&cells), "{side} {cells}");
        }
        let reachable = m["reachable_cells"].as_f64().expect("reachable");
        let budget = (0.5 * reachable).ceil() as u64;
        assert_eq!(m["limits"]["max_ticks"].as_u64(), Some(budget));
        assert_eq!(
            m["limits"]["max_rounds"].as_u64(),
            Some(u64::from(u32::MAX))
        );
    }
    // Every method reached 95 % in every episode: the budget cut nobody off.
    let reached = doc["results"]["time"]["reached"]
        .as_array()
        .expect("reached");
    let n_policies = doc["policies"].as_array().expect("policies").len();
    assert_eq!(reached.len(), n_policies);
    for r in reached {
        assert_eq!(r[1]["reached"], r[1]["finished"], "{r}");
        assert_eq!(r[1]["finished"].as_u64(), Some(4), "2 maps x 2 starts: {r}");
    }
    let rows = std::fs::read_to_string(out.join("episodes.csv")).expect("csv");
    let n = rows.lines().count();
    assert_eq!(n, 1 + 2 * 2 * n_policies * 2, "distance and time rows");
    assert!(
        rows.lines()
            .skip(1)
            .all(|l| l.starts_with("distance,maps/") || l.starts_with("time,maps/"))
    );
    assert!(doc["results"].get("comm").is_none());
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(report.contains("ceil(0.5 x reachable cells)"));
    // Rerunning resumes: nothing new to run, the same rows byte for byte.
    eval_ok(&args, &out);
    let again = std::fs::read_to_string(out.join("episodes.csv")).expect("csv");
    assert_eq!(again, rows);
    // --rerun nf drops nf's rows and plays them again (now at the end of the file, after
    // the other policies' kept rows), with the same results.
    let rerun: Vec<&str> = args.iter().copied().chain(["--rerun", "nf"]).collect();
    eval_ok(&rerun, &out);
    let after = std::fs::read_to_string(out.join("episodes.csv")).expect("csv");
    let policy_col = rows
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "policy"))
        .expect("a policy column");
    let is_nf = |l: &&str| l.split(',').nth(policy_col) == Some("nf");
    let n_nf = rows.lines().skip(1).filter(is_nf).count();
    assert!(n_nf > 0 && n_nf < n - 1, "{n_nf} nf rows of {}", n - 1);
    let tail: Vec<&str> = after.lines().skip(n - n_nf).collect();
    assert_eq!(tail.len(), n_nf, "the same number of rows");
    assert!(tail.iter().all(is_nf), "nf's rows ran again, last");
    let sorted = |csv: &str| {
        let mut v: Vec<String> = csv.lines().map(|l| strip_wall_time(l, &rows)).collect();
        v.sort();
        v
    };
    assert_eq!(sorted(&after), sorted(&rows), "the same results");
}

#[test]
fn benches_run_quick_and_write_json() {
    let run = TestRun::new("bench");
    std::fs::create_dir_all(&run.out).expect("dir");
    for (bench, key) in [("ipc", "tick"), ("sim", "reference"), ("train", "rows")] {
        let file = run.out.join(format!("{bench}.json"));
        let status = dme()
            .args(["bench", bench, "--quick", "--out"])
            .arg(&file)
            .status()
            .expect("dme bench runs");
        assert!(status.success(), "bench {bench}");
        let doc = json(&file);
        let rows = doc[key]
            .as_array()
            .unwrap_or_else(|| panic!("{bench}: no {key}"));
        assert!(!rows.is_empty(), "bench {bench}: no rows");
        assert!(doc["machine"]["nproc"].as_u64().is_some());
    }
    // The simulator bench reports its ratios against the reference and the in-process
    // bound, and its scaling rows.
    let sim = json(&run.out.join("sim.json"));
    for row in sim["reference"].as_array().expect("reference rows") {
        for key in ["batch_ratio", "command_ratio", "over_inproc"] {
            assert!(row[key].as_f64().is_some_and(|v| v > 0.0), "sim: {key}");
        }
    }
    assert!(sim["scaling"].as_array().is_some_and(|r| !r.is_empty()));
    let ipc = json(&run.out.join("ipc.json"));
    assert!(ipc["leftovers"].as_array().is_some_and(Vec::is_empty));
    // Both transports measured in the same run, with the ratio.
    let transports: Vec<&str> = ipc["tick"]
        .as_array()
        .expect("rows")
        .iter()
        .filter_map(|r| r["transport"].as_str())
        .collect();
    assert!(transports.contains(&"iceoryx2") && transports.contains(&"uds-bincode"));
    // Across namespaces, the link carried at least the frames themselves, per round trip
    // (or the rows say why they were skipped).
    let across: Vec<&serde_json::Value> = ipc["tick"]
        .as_array()
        .expect("rows")
        .iter()
        .filter(|r| r["transport"] == "zenoh-netns")
        .collect();
    if across.is_empty() {
        let skipped = ipc["skipped"].to_string();
        assert!(skipped.contains("zenoh-netns"), "{skipped}");
        // Skipped only where namespaces cannot be made.
        assert!(
            dme::netns::Hosts::new(&["probe"]).is_err(),
            "namespaces work here, but the bench skipped its rows across hosts: {skipped}"
        );
    }
    for r in across {
        let n = r["robots"].as_f64().expect("N");
        let out = r["link"]["out_per_round"].as_f64().expect("link bytes out");
        let back = r["link"]["in_per_round"].as_f64().expect("link bytes in");
        assert!(
            out >= n * r["wake_bytes"].as_f64().expect("wake bytes"),
            "{r}"
        );
        assert!(
            back >= n * r["intent_bytes"].as_f64().expect("intent bytes"),
            "{r}"
        );
    }
}
