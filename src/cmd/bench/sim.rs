//! `dme bench sim`: simulator throughput (ticks and episodes per second) of `nf` as the map
//! grows and as the team grows, through the real processes and, as the baseline measured in
//! the same run, in-process (the same world and agent code with no IPC).

use super::ipc::report::{Machine, describe_machine, shell_join};
use crate::episode::run_episode;
use crate::loopback::run_in_process;
use anyhow::{Context, Result};
use serde::Serialize;
use shared::config::{PolicyKind, RunConfig};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `dme bench sim`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchSimArgs {
    /// Map sides to measure (square generated offices), cells.
    #[arg(long, value_delimiter = ',', default_value = "100,200,400,700,1000")]
    pub sizes: Vec<u32>,
    /// Team sizes to measure on the 200x200 office.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
    pub robots: Vec<u32>,
    /// Robots in the map-size rows.
    #[arg(long, default_value_t = 3)]
    pub size_robots: u32,
    /// Episodes per row (different seeds); the table reports their totals.
    #[arg(long, default_value_t = 3)]
    pub reps: u32,
    /// Tick limit per episode (large maps stop there; ticks per second stays meaningful).
    #[arg(long, default_value_t = 4000)]
    pub max_ticks: u64,
    /// A short run for CI and demos: sizes 100 and 400, teams 1 and 4, one episode each.
    #[arg(long)]
    pub quick: bool,
    /// JSON output file.
    #[arg(long, default_value = "bench-sim.json")]
    pub out: PathBuf,
}

/// One measured row.
#[derive(Debug, Clone, Serialize)]
pub struct SimRow {
    /// `size` or `robots`.
    pub group: String,
    /// Map side in cells.
    pub side: u32,
    /// Robots.
    pub robots: u32,
    /// Episodes measured.
    pub episodes: u32,
    /// Ticks simulated in total.
    pub ticks: u64,
    /// Episodes that reached 95 %.
    pub reached: u32,
    /// Multi-process: episode wall time (server side), seconds, total.
    pub mp_episode_s: f64,
    /// Multi-process: launcher wall time including process start-up, seconds, total.
    pub mp_total_s: f64,
    /// Multi-process ticks per second (episode wall time).
    pub mp_ticks_per_s: f64,
    /// Multi-process episodes per second (launcher wall time, start-up included).
    pub mp_episodes_per_s: f64,
    /// Wake-up phases (server round trips) in total.
    pub phases: u64,
    /// Median of the per-episode round-trip p50, microseconds.
    pub rtt_p50_us: f64,
    /// In-process ticks per second (the same code without IPC).
    pub inproc_ticks_per_s: f64,
    /// In-process episodes per second.
    pub inproc_episodes_per_s: f64,
    /// `mp_ticks_per_s / inproc_ticks_per_s`.
    pub ratio: f64,
}

/// The JSON document of `dme bench sim`.
#[derive(Debug, Clone, Serialize)]
pub struct SimDoc {
    /// Where it ran.
    pub machine: Machine,
    /// The exact command line.
    pub command: String,
    /// How the numbers were measured.
    pub method: Vec<String>,
    /// The rows.
    pub rows: Vec<SimRow>,
}

fn measure(group: &str, side: u32, robots: u32, args: &BenchSimArgs, reps: u32) -> Result<SimRow> {
    let mut row = SimRow {
        group: group.to_string(),
        side,
        robots,
        episodes: reps,
        ticks: 0,
        reached: 0,
        mp_episode_s: 0.0,
        mp_total_s: 0.0,
        mp_ticks_per_s: 0.0,
        mp_episodes_per_s: 0.0,
        phases: 0,
        rtt_p50_us: 0.0,
        inproc_ticks_per_s: 0.0,
        inproc_episodes_per_s: 0.0,
        ratio: 0.0,
    };
    let dir = std::env::temp_dir().join(format!("dme-bench-sim-{}", std::process::id()));
    let mut rtts = Vec::new();
    let mut inproc_s = 0.0;
    let mut inproc_ticks = 0u64;
    for rep in 0..reps {
        let cfg = RunConfig {
            map: format!("gen:office:seed={}:size={side}x{side}", rep + 1),
            robots,
            policy: PolicyKind::Nf,
            seed: u64::from(rep) + 1,
            max_ticks: args.max_ticks,
            result_only: true,
            ..RunConfig::default()
        };
        let r = run_episode(&cfg, &dir, None)?;
        row.ticks += r.ticks;
        row.reached += u32::from(r.reached_95);
        row.mp_episode_s += r.timing.wall_time_s;
        row.mp_total_s += r.timing.launcher_wall_time_s;
        row.phases += r.wake_phases;
        rtts.push(r.timing.rtt_us.p50);
        let t0 = Instant::now();
        let (out, _) = run_in_process(&cfg)?;
        inproc_s += t0.elapsed().as_secs_f64();
        inproc_ticks += out.result.ticks;
        crate::launch::interrupted()
            .then(|| anyhow::anyhow!("interrupted"))
            .map_or(Ok(()), Err)?;
    }
    let _ = std::fs::remove_dir_all(&dir);
    rtts.sort_by(f64::total_cmp);
    row.rtt_p50_us = rtts.get(rtts.len() / 2).copied().unwrap_or(0.0);
    row.mp_ticks_per_s = row.ticks as f64 / row.mp_episode_s.max(1e-9);
    row.mp_episodes_per_s = f64::from(reps) / row.mp_total_s.max(1e-9);
    row.inproc_ticks_per_s = inproc_ticks as f64 / inproc_s.max(1e-9);
    row.inproc_episodes_per_s = f64::from(reps) / inproc_s.max(1e-9);
    row.ratio = row.mp_ticks_per_s / row.inproc_ticks_per_s.max(1e-9);
    Ok(row)
}

/// The table printed by `dme bench sim`.
pub fn table(rows: &[SimRow]) -> String {
    let mut s = String::from(
        "group   side  robots  eps  ticks  reached  mp ticks/s  mp eps/s  rtt p50 us  inproc ticks/s  inproc eps/s  ratio\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{:<6} {:>5} {:>7} {:>4} {:>6} {:>8} {:>11.0} {:>9.2} {:>11.0} {:>15.0} {:>13.2} {:>6.2}\n",
            r.group,
            r.side,
            r.robots,
            r.episodes,
            r.ticks,
            r.reached,
            r.mp_ticks_per_s,
            r.mp_episodes_per_s,
            r.rtt_p50_us,
            r.inproc_ticks_per_s,
            r.inproc_episodes_per_s,
            r.ratio
        ));
    }
    s
}

/// `dme bench sim`.
pub fn run(args: &BenchSimArgs) -> Result<()> {
    crate::launch::install_interrupt_handler()?;
    let (sizes, robots, reps) = if args.quick {
        (vec![100, 400], vec![1, 4], 1)
    } else {
        (args.sizes.clone(), args.robots.clone(), args.reps.max(1))
    };
    let mut rows = Vec::new();
    for &side in &sizes {
        eprintln!("bench sim: {side}x{side}, {} robots", args.size_robots);
        rows.push(measure("size", side, args.size_robots, args, reps)?);
    }
    for &n in &robots {
        eprintln!("bench sim: 200x200, {n} robots");
        rows.push(measure("robots", 200, n, args, reps)?);
    }
    let doc = SimDoc {
        machine: describe_machine(),
        command: shell_join(&std::env::args().collect::<Vec<_>>()),
        method: vec![
            "policy nf, comm lc (D1 20, D2 60), async schedule, event wake-ups; generated offices, seeds 1..=reps".into(),
            format!("episodes run to 95 % coverage or {} ticks", args.max_ticks),
            "mp = one world-server process plus one process per robot over iceoryx2 (dme explore's path); ticks/s over the server's episode wall time, episodes/s over the launcher's wall time (process start-up included)".into(),
            "inproc = the same world and agent code in one thread without IPC, measured right after each multi-process episode; ratio = mp ticks/s / inproc ticks/s".into(),
        ],
        rows,
    };
    print!("{}", table(&doc.rows));
    for m in &doc.method {
        println!("method: {m}");
    }
    std::fs::write(&args.out, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
