//! `dme bench train`: MADDPG updates per second at the shipped network sizes, for both
//! learned policies and the stated batch sizes, with 1 and 2 candle threads. Each row runs
//! in a fresh worker process (`RAYON_NUM_THREADS` is read once per process); the ratio
//! compares each row with its 1-thread twin measured in the same run.

use super::ipc::report::{Machine, describe_machine, shell_join};
use anyhow::{Context, Result, bail};
use robot_agent::actor::{LearnedKind, NetConfig};
use serde::Serialize;
use std::path::PathBuf;
use std::process::Command;

/// Arguments of `dme bench train`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchTrainArgs {
    /// Minibatch sizes (joint transitions).
    #[arg(long, value_delimiter = ',', default_value = "32,64")]
    pub batches: Vec<usize>,
    /// Robots in the team (critic input width).
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// Candle threads to compare.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<usize>,
    /// Timed updates per row.
    #[arg(long, default_value_t = 30)]
    pub iters: usize,
    /// Untimed updates before them.
    #[arg(long, default_value_t = 3)]
    pub warmup: usize,
    /// A short run: batch 32, 1 thread, 5 updates.
    #[arg(long)]
    pub quick: bool,
    /// JSON output file.
    #[arg(long, default_value = "bench-train.json")]
    pub out: PathBuf,
    /// Internal: measure one configuration and print it as JSON (`dme-drl` or `maddpg`).
    #[arg(long, hide = true)]
    pub worker: Option<String>,
}

/// One measured row.
#[derive(Debug, Clone, Serialize)]
pub struct TrainRow {
    /// `dme-drl` or `maddpg`.
    pub policy: String,
    /// Batch size.
    pub batch: usize,
    /// Candle threads.
    pub threads: usize,
    /// The trainer's report (median/mean/min/max ms, updates per second, phases,
    /// parameter counts, replay bytes per transition).
    pub report: serde_json::Value,
    /// Updates per second relative to the 1-thread row of the same policy and batch.
    pub speedup_vs_1_thread: Option<f64>,
}

/// The JSON document of `dme bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct TrainDoc {
    /// Where it ran.
    pub machine: Machine,
    /// The exact command line.
    pub command: String,
    /// The network sizes measured.
    pub nets: Vec<NetConfig>,
    /// How it was measured.
    pub method: Vec<String>,
    /// The rows.
    pub rows: Vec<TrainRow>,
}

fn kind_of(name: &str) -> Result<LearnedKind> {
    match name {
        "dme-drl" => Ok(LearnedKind::DmeDrl),
        "maddpg" => Ok(LearnedKind::Maddpg),
        other => bail!("unknown policy {other:?} (dme-drl or maddpg)"),
    }
}

fn worker(args: &BenchTrainArgs, name: &str) -> Result<()> {
    let net = NetConfig::new(kind_of(name)?);
    let batch = args.batches.first().copied().unwrap_or(32);
    let report = trainer::bench::measure_updates(net, args.robots, batch, args.iters, args.warmup)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// `dme bench train`.
pub fn run(args: &BenchTrainArgs) -> Result<()> {
    if let Some(name) = &args.worker {
        return worker(args, name);
    }
    let (batches, threads, iters) = if args.quick {
        (vec![32], vec![1], 5)
    } else {
        (args.batches.clone(), args.threads.clone(), args.iters)
    };
    let exe = crate::launch::role_executable()?;
    let mut rows: Vec<TrainRow> = Vec::new();
    for policy in ["dme-drl", "maddpg"] {
        for &batch in &batches {
            for &t in &threads {
                eprintln!("bench train: {policy}, batch {batch}, {t} thread(s)");
                let out = Command::new(&exe)
                    .args(["bench", "train", "--worker", policy])
                    .arg("--batches")
                    .arg(batch.to_string())
                    .arg("--robots")
                    .arg(args.robots.to_string())
                    .arg("--iters")
                    .arg(iters.to_string())
                    .arg("--warmup")
                    .arg(args.warmup.to_string())
                    .env("RAYON_NUM_THREADS", t.to_string())
                    .output()
                    .context("running a bench worker")?;
                if !out.status.success() {
                    bail!(
                        "bench worker failed: {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                }
                let report: serde_json::Value = serde_json::from_slice(&out.stdout)
                    .context("parsing the bench worker's report")?;
                rows.push(TrainRow {
                    policy: policy.into(),
                    batch,
                    threads: t,
                    report,
                    speedup_vs_1_thread: None,
                });
            }
        }
    }
    let ups = |r: &TrainRow| r.report["updates_per_sec"].as_f64().unwrap_or(0.0);
    let base: Vec<(String, usize, f64)> = rows
        .iter()
        .filter(|r| r.threads == 1)
        .map(|r| (r.policy.clone(), r.batch, ups(r)))
        .collect();
    for r in &mut rows {
        let u = ups(r);
        r.speedup_vs_1_thread = base
            .iter()
            .find(|(p, b, _)| *p == r.policy && *b == r.batch)
            .filter(|(_, _, b1)| *b1 > 0.0)
            .map(|(_, _, b1)| u / b1);
    }
    println!(
        "policy    batch  threads  median ms  updates/s  actor params  critic params  speedup"
    );
    for r in &rows {
        println!(
            "{:<9} {:>5} {:>8} {:>10.1} {:>10.2} {:>13} {:>14} {:>8}",
            r.policy,
            r.batch,
            r.threads,
            r.report["median_ms"].as_f64().unwrap_or(0.0),
            ups(r),
            r.report["actor_params"].as_u64().unwrap_or(0),
            r.report["critic_params"].as_u64().unwrap_or(0),
            r.speedup_vs_1_thread
                .map_or_else(|| "-".to_string(), |s| format!("{s:.2}x"))
        );
    }
    let doc = TrainDoc {
        machine: describe_machine(),
        command: shell_join(&std::env::args().collect::<Vec<_>>()),
        nets: vec![
            NetConfig::new(LearnedKind::DmeDrl),
            NetConfig::new(LearnedKind::Maddpg),
        ],
        method: vec![
            format!("one MADDPG update (critic + actor + soft updates) for {} robots on seeded synthetic replay data; {iters} timed updates after {} warm-up; median reported", args.robots, args.warmup),
            "each row in a fresh process with RAYON_NUM_THREADS set; sampling the minibatch is excluded (reported separately as median_sample_ms)".into(),
        ],
        rows,
    };
    std::fs::write(&args.out, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
