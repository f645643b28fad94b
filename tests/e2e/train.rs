//! Training through the real processes: a short run writes a loadable checkpoint, and a
//! resumed run continues bit for bit.

use crate::util::{TestRun, dme};
use std::path::Path;

/// A network small enough for a training run in a test.
pub const SMALL_NET: &[&str] = &[
    "--obs-size",
    "16",
    "--frames",
    "2",
    "--hidden",
    "32",
    "--replay",
    "200",
];

const TINY: &str = "office:1-50:size=100x100";

fn train(run: &TestRun, out: &Path, extra: &[&str]) {
    train_on(run, out, TINY, 1, extra);
}

/// A tiny training run on the maps distribution `maps` with `eval_maps` validation maps.
fn train_on(run: &TestRun, out: &Path, maps: &str, eval_maps: u32, extra: &[&str]) {
    let status = train_command(run, out, maps, eval_maps, extra)
        .status()
        .expect("dme train runs");
    assert!(status.success(), "dme train {extra:?} failed");
}

/// The command of a tiny training run (see [`train_on`]).
pub fn train_command(
    run: &TestRun,
    out: &Path,
    maps: &str,
    eval_maps: u32,
    extra: &[&str],
) -> std::process::Command {
    let mut cmd = dme();
    cmd.args(["train", "--quiet", "--run-id", &run.id, "--out"])
        .arg(out)
        .args(["--maps", maps, "--max-rounds", "8", "--eval-every", "2"])
        .args(["--eval-maps", &eval_maps.to_string()])
        .args([
            "--warmup",
            "4",
            "--batch",
            "4",
            "--updates-per-round",
            "1",
            "--checkpoint-every",
            "2",
        ])
        .args(SMALL_NET)
        .args(extra);
    cmd
}

/// Every tensor of a safetensors file, by name.
pub fn tensors(path: &Path) -> std::collections::BTreeMap<String, Vec<f32>> {
    let map = candle_core::safetensors::load(path, &candle_core::Device::Cpu).expect("loads");
    map.into_iter()
        .map(|(k, v)| {
            (
                k,
                v.flatten_all()
                    .and_then(|t| t.to_vec1::<f32>())
                    .expect("f32"),
            )
        })
        .collect()
}

/// The rows of `metrics.csv` in the training output `dir`, without the columns that time
/// the run (updates per second, wall time).
pub fn metrics_without_timings(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .expect("csv")
        .lines()
        .map(|l| {
            let cols: Vec<&str> = l.split(',').collect();
            cols.iter()
                .enumerate()
                .filter(|(i, _)| *i != 13 && *i != cols.len() - 1)
                .map(|(_, c)| *c)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

#[test]
fn a_short_training_run_writes_a_checkpoint_that_explore_can_use() {
    let run = TestRun::new("train");
    let out = run.out.join("train");
    train(&run, &out, &["--episodes", "4"]);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    assert_eq!(metrics.lines().count(), 5, "{metrics}");
    let eval = std::fs::read_to_string(out.join("eval.csv")).expect("eval");
    assert!(eval.lines().count() >= 3, "{eval}");
    let last = metrics.lines().last().expect("row");
    let updates_total: u64 = last
        .split(',')
        .nth(12)
        .and_then(|v| v.parse().ok())
        .expect("updates");
    assert!(updates_total > 0, "no MADDPG update ran: {last}");
    assert!(out.join("checkpoint/actor.safetensors").exists());
    // best/ holds the actor of the evaluation round with the shortest total distance among
    // those that reached the target on every validation map (the first on ties); with one
    // validation map a round is one row.
    let rounds: Vec<(u64, f64)> = eval
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[7] == "1").then(|| (c[0].parse().expect("episode"), c[4].parse().expect("dist")))
        })
        .collect();
    let want = rounds
        .iter()
        .fold(None::<(u64, f64)>, |best, &(e, d)| match best {
            Some((_, bd)) if bd <= d => best,
            _ => Some((e, d)),
        })
        .expect("an evaluation that reached 95 %")
        .0;
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("best/meta.json")).expect("best/meta.json"),
    )
    .expect("json");
    assert_eq!(meta["episode"].as_u64(), Some(want), "{eval}");
    assert!(!tensors(&out.join("best/actor.safetensors")).is_empty());
    let explore = TestRun::new("useck");
    let ckpt = out.join("checkpoint");
    let r = explore.explore_ok(&[
        "--map",
        "gen:office:seed=3:size=120x120",
        "--policy",
        "dme-drl",
        "--checkpoint",
        ckpt.to_str().expect("utf8"),
    ]);
    assert!(r.reached_95, "coverage {}", r.explored_fraction);
}

#[test]
fn training_draws_sizes_resolutions_and_realism_from_the_maps_distribution() {
    let run = TestRun::new("drawn");
    let out = run.out.join("drawn");
    let maps = "office,house:1-50:size=100-130:resolution=0.05-0.08:realism=1";
    train_on(&run, &out, maps, 2, &["--episodes", "2"]);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    assert_eq!(metrics.lines().count(), 3, "{metrics}");
    let setup: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("train-config.json")).expect("train-config.json"),
    )
    .expect("json");
    let dist: shared::config::MapDistribution =
        serde_json::from_value(setup["plan"]["train_maps"].clone()).expect("distribution");
    assert_eq!(dist.to_string(), maps);
    let eval_maps: Vec<String> =
        serde_json::from_value(setup["plan"]["eval_maps"].clone()).expect("eval maps");
    assert_eq!(eval_maps, dist.validation_specs(1_900_000, 2));
    for spec in &eval_maps {
        shared::map::load(spec).expect("validation map loads");
    }
}

#[test]
fn bad_maps_distributions_fail_before_anything_starts() {
    let cases = [
        ("office,castle:1-5", "castle"),
        ("office:5-1", "LO <= HI"),
        ("office:1-1000000", "evaluation seeds"),
        ("office:1-5:resolution=0.5", "0.2"),
        ("office:1-5:size=100-2000", "1000"),
        ("office:1-5:realism=2", "realism"),
    ];
    for (maps, needle) in cases {
        let run = TestRun::new("badmaps");
        let out = dme()
            .args(["train", "--quiet", "--run-id", &run.id, "--out"])
            .arg(run.out.join("never"))
            .args(["--maps", maps])
            .output()
            .expect("dme train runs");
        assert!(!out.status.success(), "--maps {maps} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--maps") && err.contains(needle),
            "{maps}: {err}"
        );
        assert!(!run.out.join("never").exists(), "{maps}: output written");
    }
}

#[test]
fn resuming_continues_bit_for_bit() {
    let run = TestRun::new("resA");
    let straight = run.out.join("straight");
    train(&run, &straight, &["--episodes", "4"]);
    let run2 = TestRun::new("resB");
    let split = run2.out.join("split");
    train(&run2, &split, &["--episodes", "2"]);
    let status = dme()
        .args(["train", "--quiet", "--run-id", &run2.id, "--resume"])
        .arg(&split)
        .args(["--episodes", "4"])
        .status()
        .expect("resume runs");
    assert!(status.success());
    let a = tensors(&straight.join("checkpoint/trainer.safetensors"));
    let b = tensors(&split.join("checkpoint/trainer.safetensors"));
    assert_eq!(a.len(), b.len());
    for (name, va) in &a {
        assert_eq!(Some(va), b.get(name), "tensor {name} differs after resume");
    }
    assert_eq!(
        tensors(&straight.join("best/actor.safetensors")),
        tensors(&split.join("best/actor.safetensors")),
        "the best actor differs after resume"
    );
    assert_eq!(
        metrics_without_timings(&straight),
        metrics_without_timings(&split)
    );
    assert_eq!(
        std::fs::read_to_string(straight.join("eval.csv")).expect("eval"),
        std::fs::read_to_string(split.join("eval.csv")).expect("eval")
    );
}

/// See: issue 13. A training run SIGKILLed in the middle of an episode (not at a
/// checkpoint boundary) resumes from its latest checkpoint to the same weights, metrics and
/// evaluations as an uninterrupted run, with the actor's moving average on.
#[test]
fn resuming_after_a_kill_mid_episode_continues_bit_for_bit() {
    let extra = ["--episodes", "8", "--ema", "0.9"];
    let run = TestRun::new("killA");
    let straight = run.out.join("straight");
    train(&run, &straight, &extra);

    let run2 = TestRun::new("killB");
    let killed = run2.out.join("killed");
    let mut child = dme()
        .args(["train", "--quiet", "--run-id", &run2.id, "--out"])
        .arg(&killed)
        .args(["--maps", TINY, "--max-rounds", "8", "--eval-every", "2"])
        .args(["--eval-maps", "1", "--warmup", "4", "--batch", "4"])
        .args(["--updates-per-round", "1", "--checkpoint-every", "2"])
        .args(SMALL_NET)
        .args(extra)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("dme train starts");
    // Kill as soon as episode 3 is under way: the latest checkpoint is episode 2's.
    let progress = killed.join("progress.json");
    let watchdog = std::time::Instant::now() + std::time::Duration::from_secs(300);
    loop {
        let done = std::fs::read_to_string(&progress)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["episodes_done"].as_u64());
        if done.is_some_and(|d| d >= 3) {
            break;
        }
        assert!(
            child.try_wait().expect("status").is_none(),
            "the run ended by itself"
        );
        assert!(
            std::time::Instant::now() < watchdog,
            "the run never got to episode 3"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::SIGKILL,
    )
    .expect("kill");
    child.wait().expect("reaped");
    let status = dme()
        .args(["train", "--quiet", "--run-id", &run2.id, "--resume"])
        .arg(&killed)
        .status()
        .expect("resume runs");
    assert!(status.success(), "resume after the kill failed");
    let a = tensors(&straight.join("checkpoint/trainer.safetensors"));
    let b = tensors(&killed.join("checkpoint/trainer.safetensors"));
    assert!(
        a.keys().any(|k| k.starts_with("ema.")),
        "no moving average saved"
    );
    assert_eq!(a.len(), b.len());
    for (name, va) in &a {
        assert_eq!(
            Some(va),
            b.get(name),
            "tensor {name} differs after the kill and resume"
        );
    }
    assert_eq!(
        std::fs::read_to_string(straight.join("eval.csv")).expect("eval"),
        std::fs::read_to_string(killed.join("eval.csv")).expect("eval")
    );
    let rows = |p: &Path| {
        std::fs::read_to_string(p.join("metrics.csv"))
            .expect("metrics")
            .lines()
            .map(|l| l.split(',').take(11).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        rows(&straight),
        rows(&killed),
        "metrics differ (first 11 columns)"
    );
}
