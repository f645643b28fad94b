//! Smoke tests of the evaluation suite and the benchmarks as a user runs them (`--quick`):
//! they complete, write their JSON and report files, and leave nothing behind.

use crate::util::{TestRun, dme};

fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("json")
}

#[test]
fn eval_quick_writes_the_report_tables_and_figures() {
    let run = TestRun::new("evq");
    let out = run.out.join("eval");
    let status = dme()
        .args([
            "eval", "--suite", "paper", "--quick", "--jobs", "2", "--out",
        ])
        .arg(&out)
        .status()
        .expect("dme eval runs");
    assert!(status.success());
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
    // Rerunning resumes: nothing new to run, same rows.
    let status = dme()
        .args([
            "eval", "--suite", "paper", "--quick", "--jobs", "2", "--out",
        ])
        .arg(&out)
        .status()
        .expect("dme eval reruns");
    assert!(status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("episodes.csv"))
            .expect("csv")
            .lines()
            .count(),
        n
    );
}

#[test]
fn benches_run_quick_and_write_json() {
    let run = TestRun::new("bench");
    std::fs::create_dir_all(&run.out).expect("dir");
    for (bench, key) in [("ipc", "tick"), ("sim", "rows"), ("train", "rows")] {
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
}
