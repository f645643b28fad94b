//! `dme bench train`: MADDPG updates per second of the learned policies' networks at the
//! stated batch sizes and candle thread counts, and with `--against PYTHON` the same
//! update in PyTorch (`scripts/torch_replica.py`, fed the exact network shapes) measured
//! in the same run, alternating the two so that both see the same machine load.
//!
//! Each measurement runs in a fresh worker process (`RAYON_NUM_THREADS` is read once per
//! process). Ratios are candle time over PyTorch time (below 1: candle is faster) and each
//! row's speed-up over its 1-thread twin.

use super::ipc::report::{Machine, describe_machine, shell_join};
use anyhow::{Context, Result, bail};
use robot_agent::actor::{LearnedKind, NetConfig};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The PyTorch replica, relative to the source tree.
const REPLICA: &str = "scripts/torch_replica.py";

/// Arguments of `dme bench train`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchTrainArgs {
    /// Policies whose networks are measured.
    #[arg(
        long,
        value_parser = crate::choice_arg::choice::<LearnedKind>(),
        value_delimiter = ',',
        default_value = "dme-drl,maddpg"
    )]
    pub policies: Vec<LearnedKind>,
    /// Minibatch sizes (joint transitions).
    #[arg(long, value_delimiter = ',', default_value = "32,64")]
    pub batches: Vec<usize>,
    /// Robots in the team (critic input width).
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// Candle threads to compare (PyTorch runs with the same number).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub threads: Vec<usize>,
    /// Timed updates per measurement (the median is reported).
    #[arg(long, default_value_t = 20)]
    pub iters: usize,
    /// Untimed updates before them.
    #[arg(long, default_value_t = 3)]
    pub warmup: usize,
    /// Measurements of each row (alternating candle and PyTorch with --against); the
    /// median of each side and of the per-pair ratios is reported.
    #[arg(long, default_value_t = 3)]
    pub pairs: usize,
    /// Side of the DME-DRL actor's egocentric view in cells (the shipped network's by
    /// default; 0 measures the single-view network of the paper's layout).
    #[arg(long)]
    pub local_window: Option<usize>,
    /// Also run the PyTorch replica (scripts/torch_replica.py) with this Python
    /// interpreter, e.g. ~/torch-venv/bin/python, and print candle / PyTorch per row.
    #[arg(long, value_name = "PYTHON")]
    pub against: Option<PathBuf>,
    /// A short run: batch 32, 1 thread, 5 updates, one measurement.
    #[arg(long)]
    pub quick: bool,
    /// JSON output file.
    #[arg(long, default_value = "runs/bench-train.json")]
    pub out: PathBuf,
    /// Internal: measure one network (JSON `NetConfig`) and print the report as JSON.
    #[arg(long, hide = true)]
    pub worker: Option<String>,
}

/// One side of a row: the medians over its measurements.
#[derive(Debug, Clone, Serialize)]
pub struct Side {
    /// Median over the measurements of their median ms per update.
    pub median_ms: f64,
    /// Each measurement's median ms per update.
    pub runs_ms: Vec<f64>,
    /// The last measurement's report (phases, parameter counts, ...).
    pub report: serde_json::Value,
}

/// One measured row.
#[derive(Debug, Clone, Serialize)]
pub struct TrainRow {
    /// `dme-drl` or `maddpg`.
    pub policy: String,
    /// Batch size.
    pub batch: usize,
    /// Threads.
    pub threads: usize,
    /// candle.
    pub candle: Side,
    /// PyTorch, with --against.
    pub torch: Option<Side>,
    /// Median over the pairs of candle ms / PyTorch ms.
    pub ratio: Option<f64>,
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

fn net_of(kind: LearnedKind, local_window: Option<usize>) -> Result<NetConfig> {
    let mut net = NetConfig::new(kind);
    if let Some(w) = local_window {
        net.obs.local_window = w;
        net.obs
            .validate()
            .with_context(|| format!("--local-window {w}"))?;
    }
    Ok(net)
}

/// The network as the replica reads it: the `NetConfig` plus the derived widths.
fn replica_json(net: &NetConfig) -> Result<String> {
    let mut v = serde_json::to_value(net)?;
    v["vector_len"] = net.vector_len().into();
    v["critic_hidden"] = trainer::config::TrainConfig::default().critic_hidden.into();
    Ok(v.to_string())
}

fn worker(args: &BenchTrainArgs, net_json: &str) -> Result<()> {
    let net: NetConfig = serde_json::from_str(net_json).context("parsing the worker's network")?;
    let batch = args.batches.first().copied().unwrap_or(32);
    let report = trainer::bench::measure_updates(net, args.robots, batch, args.iters, args.warmup)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

fn run_json(cmd: &mut Command, what: &str) -> Result<serde_json::Value> {
    let out = cmd.output().with_context(|| format!("running {what}"))?;
    if !out.status.success() {
        bail!(
            "{what} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line).with_context(|| format!("parsing the report of {what}"))
}

/// The replica script: beside the working directory or in the source tree.
fn replica_path() -> Result<PathBuf> {
    [
        PathBuf::from(REPLICA),
        Path::new(env!("CARGO_MANIFEST_DIR")).join(REPLICA),
    ]
    .into_iter()
    .find(|p| p.exists())
    .with_context(|| format!("{REPLICA} not found (run from the repository)"))
}

/// Checks that `python` can import torch; otherwise says how to set one up.
fn check_torch(python: &Path) -> Result<()> {
    let ok = Command::new(python)
        .args(["-c", "import torch"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        bail!(
            "--against {}: that interpreter cannot import torch; set one up with\n  \
             python3 -m venv ~/torch-venv && ~/torch-venv/bin/pip install torch numpy\n\
             and pass --against ~/torch-venv/bin/python",
            python.display()
        );
    }
    Ok(())
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn ms_of(report: &serde_json::Value) -> f64 {
    report["median_ms"].as_f64().unwrap_or(0.0)
}

/// `dme bench train`.
pub fn run(args: &BenchTrainArgs) -> Result<()> {
    if let Some(net) = &args.worker {
        return worker(args, net);
    }
    let (batches, threads, iters, pairs) = if args.quick {
        (vec![32], vec![1], 5, 1)
    } else {
        (
            args.batches.clone(),
            args.threads.clone(),
            args.iters,
            args.pairs.max(1),
        )
    };
    let torch = match &args.against {
        Some(python) => {
            check_torch(python)?;
            Some((python.clone(), replica_path()?))
        }
        None => None,
    };
    let exe = crate::launch::role_executable()?;
    let mut rows: Vec<TrainRow> = Vec::new();
    let mut nets = Vec::new();
    for &kind in &args.policies {
        let policy = kind.name();
        let net = net_of(kind, args.local_window)?;
        nets.push(net);
        let net_json = serde_json::to_string(&net)?;
        let actor_critic = |r: &serde_json::Value| {
            format!(
                "{},{}",
                r["actor_params"].as_u64().unwrap_or(0),
                r["critic_params"].as_u64().unwrap_or(0)
            )
        };
        for &batch in &batches {
            for &t in &threads {
                let mut candle_runs = Vec::new();
                let mut torch_runs = Vec::new();
                let mut ratios = Vec::new();
                let (mut candle_last, mut torch_last) = (serde_json::Value::Null, None);
                for pair in 0..pairs {
                    eprintln!(
                        "bench train: {policy}, batch {batch}, {t} thread(s), measurement {}/{pairs}",
                        pair + 1
                    );
                    let c = run_json(
                        Command::new(&exe)
                            .args(["bench", "train", "--worker", &net_json])
                            .arg("--batches")
                            .arg(batch.to_string())
                            .arg("--robots")
                            .arg(args.robots.to_string())
                            .arg("--iters")
                            .arg(iters.to_string())
                            .arg("--warmup")
                            .arg(args.warmup.to_string())
                            .env("RAYON_NUM_THREADS", t.to_string()),
                        "the candle bench worker",
                    )?;
                    candle_runs.push(ms_of(&c));
                    if let Some((python, script)) = &torch {
                        let p = run_json(
                            Command::new(python)
                                .arg(script)
                                .arg("--net")
                                .arg(replica_json(&net)?)
                                .arg("--robots")
                                .arg(args.robots.to_string())
                                .arg("--batch")
                                .arg(batch.to_string())
                                .arg("--threads")
                                .arg(t.to_string())
                                .arg("--iters")
                                .arg(iters.to_string())
                                .arg("--warmup")
                                .arg(args.warmup.to_string())
                                .arg("--expect-params")
                                .arg(actor_critic(&c)),
                            "the PyTorch replica",
                        )?;
                        torch_runs.push(ms_of(&p));
                        if ms_of(&p) > 0.0 {
                            ratios.push(ms_of(&c) / ms_of(&p));
                        }
                        torch_last = Some(p);
                    }
                    candle_last = c;
                }
                rows.push(TrainRow {
                    policy: policy.to_string(),
                    batch,
                    threads: t,
                    candle: Side {
                        median_ms: median(&candle_runs),
                        runs_ms: candle_runs,
                        report: candle_last,
                    },
                    torch: torch_last.map(|report| Side {
                        median_ms: median(&torch_runs),
                        runs_ms: torch_runs,
                        report,
                    }),
                    ratio: (!ratios.is_empty()).then(|| median(&ratios)),
                    speedup_vs_1_thread: None,
                });
            }
        }
    }
    let base: Vec<(String, usize, f64)> = rows
        .iter()
        .filter(|r| r.threads == 1)
        .map(|r| (r.policy.clone(), r.batch, r.candle.median_ms))
        .collect();
    for r in &mut rows {
        r.speedup_vs_1_thread = base
            .iter()
            .find(|(p, b, _)| *p == r.policy && *b == r.batch)
            .filter(|_| r.candle.median_ms > 0.0)
            .map(|(_, _, ms1)| ms1 / r.candle.median_ms);
    }
    print_table(&rows);
    let doc = TrainDoc {
        machine: describe_machine(),
        command: shell_join(&std::env::args().collect::<Vec<_>>()),
        nets,
        method: vec![
            format!(
                "one MADDPG update (critic + actor + soft updates) for {} robots on seeded synthetic replay data; {iters} timed updates after {} warm-up per measurement, median; {pairs} measurements per row",
                args.robots, args.warmup
            ),
            "each measurement in a fresh process with RAYON_NUM_THREADS (PyTorch: torch.set_num_threads) set; sampling the minibatch is excluded".into(),
            "with --against: candle and PyTorch alternate, measurement by measurement, so that each pair shares the machine's load; ratio = median over the pairs of candle ms / PyTorch ms; the replica refuses to run unless its parameter counts equal the Rust networks'".into(),
        ],
        rows,
    };
    super::write_report(&args.out, &serde_json::to_string_pretty(&doc)?)
}

fn print_table(rows: &[TrainRow]) {
    println!(
        "policy    batch  threads  candle ms  updates/s  torch ms  candle/torch  actor params  critic params  vs 1 thread"
    );
    for r in rows {
        let c = &r.candle;
        println!(
            "{:<9} {:>5} {:>8} {:>10.1} {:>10.2} {:>9} {:>13} {:>13} {:>14} {:>12}",
            r.policy,
            r.batch,
            r.threads,
            c.median_ms,
            if c.median_ms > 0.0 {
                1e3 / c.median_ms
            } else {
                0.0
            },
            r.torch
                .as_ref()
                .map_or_else(|| "-".to_string(), |t| format!("{:.1}", t.median_ms)),
            r.ratio
                .map_or_else(|| "-".to_string(), |x| format!("{x:.2}")),
            c.report["actor_params"].as_u64().unwrap_or(0),
            c.report["critic_params"].as_u64().unwrap_or(0),
            r.speedup_vs_1_thread
                .map_or_else(|| "-".to_string(), |s| format!("{s:.2}x"))
        );
    }
}
