//! `dme bench sim`: simulator throughput, through the real processes, against two baselines
//! measured or recorded for the same episodes:
//!
//! - the reference: the authors' Python simulator's recorded median seconds per 2-robot
//!   nearest-frontier episode on the two HouseExpo maps of `maps/houseexpo/`
//!   ([`REFERENCE_MEDIANS`]; provenance in docs/RESULTS.md). For `nf`, `nf-sector` and `rf`
//!   on each map the bench plays start configurations `0..N` in batch mode (one persistent
//!   episode service), times whole `dme explore` commands (process start included), and
//!   reports both as ratios against the reference median; the batch is played a second
//!   time with every process polling before it blocks (`--spin-us`), checked to give the
//!   same episodes;
//! - the in-process lower bound: the same world and agent code in one thread without IPC
//!   (`loopback`), run on the same episodes right after.
//!
//! Then ticks per second as the map and the team grow (generated offices), in batch mode,
//! blocking at once and polling first.

use super::ipc::report::{Machine, describe_machine, shell_join};
use crate::episode::run_batch;
use crate::loopback::{comparable, run_in_process_on};
use anyhow::{Context, Result, bail};
use serde::Serialize;
use shared::config::{PolicyKind, RunConfig};
use shared::metrics::EpisodeResult;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The reference Python simulator's median wall time per 2-robot nearest-frontier (greedy)
/// episode on each HouseExpo map, seconds: recorded by the project with the authors' code,
/// not measured by this benchmark (see docs/RESULTS.md for the provenance).
pub const REFERENCE_MEDIANS: [(&str, f64); 2] = [
    ("0004d52d1aeeb8ae6de39d6bd993e992", 7.55),
    ("0a1b29dba355df2ab02630133187bfab", 12.72),
];

/// Arguments of `dme bench sim`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchSimArgs {
    /// Policies of the reference rows.
    #[arg(
        long,
        value_parser = crate::choice_arg::choice::<PolicyKind>(),
        value_delimiter = ',',
        default_value = "nf,nf-sector,rf"
    )]
    pub policies: Vec<PolicyKind>,
    /// Start configurations per reference row (episodes `0..N` of seed 1), played in batch
    /// mode and in-process.
    #[arg(long, default_value_t = 10)]
    pub episodes: u32,
    /// Whole `dme explore` commands timed per reference row (episodes `0..N`).
    #[arg(long, default_value_t = 3)]
    pub commands: u32,
    /// Map sides to measure (square generated offices), cells.
    #[arg(long, value_delimiter = ',', default_value = "100,200,400,700,1000")]
    pub sizes: Vec<u32>,
    /// Team sizes to measure on the 200x200 office.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
    pub robots: Vec<u32>,
    /// Robots in the map-size rows.
    #[arg(long, default_value_t = 3)]
    pub size_robots: u32,
    /// Episodes per scaling row (generated offices with map seeds 1..=reps).
    #[arg(long, default_value_t = 3)]
    pub reps: u32,
    /// Tick limit per scaling episode (large maps stop there; ticks per second stays
    /// meaningful).
    #[arg(long, default_value_t = 4000)]
    pub max_ticks: u64,
    /// Microseconds of polling before blocking in the second batch of every row (the first
    /// blocks at once, the default of `dme explore`): see `dme explore --spin-us`.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=i64::from(shared::config::MAX_SPIN_US)))]
    pub spin_us: u32,
    /// A short run for CI and demos: `nf` only, 2 episodes and 1 command per map, sizes 100
    /// and 400, teams 1 and 4, one episode each.
    #[arg(long)]
    pub quick: bool,
    /// JSON output file.
    #[arg(long, default_value = "runs/bench-sim.json")]
    pub out: PathBuf,
}

/// One reference row: a policy on a HouseExpo map against the reference simulator.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceRow {
    /// Map id.
    pub map: String,
    /// Policy.
    pub policy: String,
    /// Episodes in batch mode (and in-process).
    pub episodes: u32,
    /// Median ticks per episode.
    pub median_ticks: u64,
    /// Episodes that reached 95 %.
    pub reached: u32,
    /// Mean total distance, cells.
    pub mean_distance_cells: f64,
    /// Mean total steps, each counting 1 (the reference's distance measure).
    pub mean_moves: f64,
    /// The reference's recorded median seconds per episode (greedy, 2 robots).
    pub reference_s: f64,
    /// Batch mode: median of the episodes' shares of the batch's wall time, seconds.
    pub batch_median_s: f64,
    /// Batch mode: median server-side episode wall time, seconds.
    pub batch_episode_median_s: f64,
    /// Batch mode: episodes / wall time of the whole batch (start-up and teardown included).
    pub batch_episodes_per_s: f64,
    /// `reference_s / batch_median_s`: how many times the reference's episodes per second.
    pub batch_ratio: f64,
    /// The same batch with every process polling `spin_us` before it blocks: median of
    /// the episodes' shares, seconds.
    pub spin_median_s: f64,
    /// `reference_s / spin_median_s`.
    pub spin_ratio: f64,
    /// Whole `dme explore` commands: median wall time from spawn to exit, seconds.
    pub command_median_s: f64,
    /// `reference_s / command_median_s`.
    pub command_ratio: f64,
    /// In-process (no IPC, one thread): median seconds per episode.
    pub inproc_median_s: f64,
    /// `batch_median_s / inproc_median_s`: the cost of the processes and the IPC.
    pub over_inproc: f64,
    /// Median wake-up phases per episode (server -> woken robots -> server round trips).
    pub median_phases: f64,
    /// Median over the episodes of (batch share - in-process time) / phases, microseconds:
    /// what the processes and their wake-ups add per phase.
    pub batch_us_per_phase: f64,
}

/// One scaling row: ticks per second as the map or the team grows.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleRow {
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
    /// Batch mode: ticks per second of server-side episode wall time.
    pub mp_ticks_per_s: f64,
    /// The same batch with every process polling `spin_us` before it blocks.
    pub spin_ticks_per_s: f64,
    /// Batch mode: microseconds per tick per 1000 map cells (flat when cost is linear in
    /// cells).
    pub mp_us_per_tick_per_kcell: f64,
    /// Batch mode: episodes per second of the whole batch's wall time.
    pub mp_episodes_per_s: f64,
    /// Median of the per-episode round-trip p50, microseconds.
    pub rtt_p50_us: f64,
    /// In-process ticks per second (the same code without IPC).
    pub inproc_ticks_per_s: f64,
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
    /// Against the reference simulator.
    pub reference: Vec<ReferenceRow>,
    /// As the map and the team grow.
    pub scaling: Vec<ScaleRow>,
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    match values.len() {
        0 => 0.0,
        n if n % 2 == 1 => values[n / 2],
        n => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

fn check_interrupt() -> Result<()> {
    if crate::launch::interrupted() {
        bail!("interrupted");
    }
    Ok(())
}

/// Plays `episodes` in one batch and returns their results (fails if one fails: a benchmark
/// of failing episodes measures nothing) and the batch's wall time.
fn batch(episodes: &[RunConfig]) -> Result<(Vec<EpisodeResult>, f64)> {
    let mut results: Vec<Option<EpisodeResult>> = vec![None; episodes.len()];
    let mut first_error = None;
    let stats = run_batch(episodes, None, None, |k, r| match r {
        Ok(r) => results[k] = Some(r),
        Err(e) => {
            if first_error.is_none() {
                first_error = Some(e.context(format!("episode {k} of the batch")));
            }
        }
    })?;
    if let Some(e) = first_error {
        return Err(e);
    }
    let results = results
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .context("an episode of the batch reported nothing")?;
    Ok((results, stats.wall_s))
}

/// Plays `episodes` again with every process polling `spin_us` before it blocks, checks
/// that every episode's result equals the one in `reference` (polling changes timing only:
/// everything but the timings, the pids, the output directory and `spin_us` itself) and
/// returns the results.
fn spin_batch(
    episodes: &[RunConfig],
    spin_us: u32,
    reference: &[EpisodeResult],
) -> Result<Vec<EpisodeResult>> {
    let spun: Vec<RunConfig> = episodes
        .iter()
        .map(|c| RunConfig {
            spin_us,
            ..c.clone()
        })
        .collect();
    let (results, _) = batch(&spun)?;
    for (k, (a, b)) in results.iter().zip(reference).enumerate() {
        if comparable(a)? != comparable(b)? {
            bail!("episode {k}: polling before blocking changed the result");
        }
    }
    Ok(results)
}

/// Wall time of one whole `dme explore` command for `cfg`, spawned as a child process.
fn time_command(cfg: &RunConfig, out: &Path) -> Result<f64> {
    let exe = crate::launch::role_executable()?;
    let t0 = Instant::now();
    let output = std::process::Command::new(exe)
        .args(["explore", "--json", "--map", &cfg.map])
        .args(["--robots", &cfg.robots.to_string()])
        .args(["--policy", cfg.policy.name()])
        .args(["--seed", &cfg.seed.to_string()])
        .args(["--episode", &cfg.episode.to_string()])
        .args(["--max-ticks", &cfg.max_ticks.to_string()])
        .arg("--out")
        .arg(out)
        .stdin(std::process::Stdio::null())
        .output()
        .context("running dme explore")?;
    let wall = t0.elapsed().as_secs_f64();
    if !output.status.success() {
        bail!(
            "dme explore failed: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    Ok(wall)
}

fn reference_row(
    map_id: &str,
    reference_s: f64,
    policy: PolicyKind,
    n_episodes: u32,
    n_commands: u32,
    spin_us: u32,
    dir: &Path,
) -> Result<ReferenceRow> {
    let map = format!(
        "{}/maps/houseexpo/{map_id}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let map = if Path::new(&format!("maps/houseexpo/{map_id}.json")).exists() {
        format!("maps/houseexpo/{map_id}.json")
    } else {
        map
    };
    let episodes: Vec<RunConfig> = (0..n_episodes)
        .map(|k| RunConfig {
            map: map.clone(),
            robots: 2,
            policy,
            seed: 1,
            episode: k,
            result_only: true,
            out_dir: Some(dir.join(format!("ep{k}")).to_string_lossy().into_owned()),
            ..RunConfig::default()
        })
        .collect();
    let (results, batch_wall) = batch(&episodes)?;
    check_interrupt()?;
    let mut spin_shares: Vec<f64> = spin_batch(&episodes, spin_us, &results)?
        .iter()
        .map(|r| r.timing.launcher_wall_time_s)
        .collect();
    check_interrupt()?;
    let mut commands = Vec::new();
    for cfg in episodes.iter().take(n_commands as usize) {
        commands.push(time_command(cfg, &dir.join("command"))?);
        check_interrupt()?;
    }
    // Loaded once, as the episode service does; each episode clones it, as the service does.
    let world_map = shared::map::load(&map)?;
    let mut inproc = Vec::new();
    for cfg in &episodes {
        let t0 = Instant::now();
        let (out, _) = run_in_process_on(world_map.clone(), cfg)?;
        inproc.push(t0.elapsed().as_secs_f64());
        if out.result.ticks != results[inproc.len() - 1].ticks {
            bail!("episode {}: the in-process run differs", cfg.episode);
        }
        check_interrupt()?;
    }
    let mut shares: Vec<f64> = results
        .iter()
        .map(|r| r.timing.launcher_wall_time_s)
        .collect();
    let mut walls: Vec<f64> = results.iter().map(|r| r.timing.wall_time_s).collect();
    let mut ticks: Vec<f64> = results.iter().map(|r| r.ticks as f64).collect();
    let mut phases: Vec<f64> = results.iter().map(|r| r.wake_phases as f64).collect();
    let mut per_phase: Vec<f64> = results
        .iter()
        .zip(&inproc)
        .map(|(r, &t)| 1e6 * (r.timing.launcher_wall_time_s - t) / r.wake_phases.max(1) as f64)
        .collect();
    let batch_median_s = median(&mut shares);
    let spin_median_s = median(&mut spin_shares);
    let command_median_s = median(&mut commands);
    let inproc_median_s = median(&mut inproc);
    Ok(ReferenceRow {
        map: map_id[..8].to_string(),
        policy: policy.name().to_string(),
        episodes: n_episodes,
        median_ticks: median(&mut ticks) as u64,
        reached: results.iter().filter(|r| r.reached_95).count() as u32,
        mean_distance_cells: results.iter().map(|r| r.distance_cells).sum::<f64>()
            / results.len().max(1) as f64,
        mean_moves: results.iter().map(|r| r.moves as f64).sum::<f64>()
            / results.len().max(1) as f64,
        reference_s,
        batch_median_s,
        batch_episode_median_s: median(&mut walls),
        batch_episodes_per_s: f64::from(n_episodes) / batch_wall.max(1e-9),
        batch_ratio: reference_s / batch_median_s.max(1e-9),
        spin_median_s,
        spin_ratio: reference_s / spin_median_s.max(1e-9),
        command_median_s,
        command_ratio: if command_median_s > 0.0 {
            reference_s / command_median_s
        } else {
            0.0
        },
        inproc_median_s,
        over_inproc: batch_median_s / inproc_median_s.max(1e-9),
        median_phases: median(&mut phases),
        batch_us_per_phase: median(&mut per_phase),
    })
}

fn scale_row(
    group: &str,
    side: u32,
    robots: u32,
    args: &BenchSimArgs,
    reps: u32,
    dir: &Path,
) -> Result<ScaleRow> {
    let episodes: Vec<RunConfig> = (0..reps)
        .map(|rep| RunConfig {
            map: format!("gen:office:seed={}:size={side}x{side}", rep + 1),
            robots,
            policy: PolicyKind::Nf,
            seed: 1,
            episode: rep,
            max_ticks: args.max_ticks,
            result_only: true,
            out_dir: Some(dir.join(format!("ep{rep}")).to_string_lossy().into_owned()),
            ..RunConfig::default()
        })
        .collect();
    let (results, batch_wall) = batch(&episodes)?;
    check_interrupt()?;
    let spun = spin_batch(&episodes, args.spin_us, &results)?;
    check_interrupt()?;
    let mut inproc_s = 0.0;
    let mut inproc_ticks = 0u64;
    for cfg in &episodes {
        // The server's episode wall time does not include loading the map either.
        let world_map = shared::map::load(&cfg.map)?;
        let t0 = Instant::now();
        let (out, _) = run_in_process_on(world_map, cfg)?;
        inproc_s += t0.elapsed().as_secs_f64();
        inproc_ticks += out.result.ticks;
        check_interrupt()?;
    }
    let ticks: u64 = results.iter().map(|r| r.ticks).sum();
    let episode_s: f64 = results.iter().map(|r| r.timing.wall_time_s).sum();
    let mut rtts: Vec<f64> = results.iter().map(|r| r.timing.rtt_us.p50).collect();
    let mp_ticks_per_s = ticks as f64 / episode_s.max(1e-9);
    let spin_s: f64 = spun.iter().map(|r| r.timing.wall_time_s).sum();
    let inproc_ticks_per_s = inproc_ticks as f64 / inproc_s.max(1e-9);
    let kcells = f64::from(side) * f64::from(side) / 1000.0;
    Ok(ScaleRow {
        group: group.to_string(),
        side,
        robots,
        episodes: reps,
        ticks,
        reached: results.iter().filter(|r| r.reached_95).count() as u32,
        mp_ticks_per_s,
        spin_ticks_per_s: ticks as f64 / spin_s.max(1e-9),
        mp_us_per_tick_per_kcell: 1e6 / mp_ticks_per_s.max(1e-9) / kcells,
        mp_episodes_per_s: f64::from(reps) / batch_wall.max(1e-9),
        rtt_p50_us: median(&mut rtts),
        inproc_ticks_per_s,
        ratio: mp_ticks_per_s / inproc_ticks_per_s.max(1e-9),
    })
}

/// The reference table printed by `dme bench sim`.
pub fn reference_table(rows: &[ReferenceRow]) -> String {
    let mut s = String::from(
        "map       policy     eps  ticks  reached  distance  moves  ref s  batch ms  eps/s  x ref  spin ms  x ref  command ms  x ref  inproc ms  x inproc  phases  us/phase\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{:<9} {:<9} {:>4} {:>6} {:>8} {:>9.0} {:>6.0} {:>6.2} {:>9.2} {:>6.1} {:>6.0} {:>8.2} {:>6.0} {:>11.1} {:>6.0} {:>10.2} {:>9.2} {:>7.1} {:>9.1}\n",
            r.map,
            r.policy,
            r.episodes,
            r.median_ticks,
            r.reached,
            r.mean_distance_cells,
            r.mean_moves,
            r.reference_s,
            1e3 * r.batch_median_s,
            r.batch_episodes_per_s,
            r.batch_ratio,
            1e3 * r.spin_median_s,
            r.spin_ratio,
            1e3 * r.command_median_s,
            r.command_ratio,
            1e3 * r.inproc_median_s,
            r.over_inproc,
            r.median_phases,
            r.batch_us_per_phase
        ));
    }
    s
}

/// The scaling table printed by `dme bench sim`.
pub fn scale_table(rows: &[ScaleRow]) -> String {
    let mut s = String::from(
        "group   side  robots  eps  ticks  reached  mp ticks/s  spin ticks/s  us/tick/kcell  mp eps/s  rtt p50 us  inproc ticks/s  ratio\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{:<6} {:>5} {:>7} {:>4} {:>6} {:>8} {:>11.0} {:>13.0} {:>14.3} {:>9.2} {:>11.0} {:>15.0} {:>6.2}\n",
            r.group,
            r.side,
            r.robots,
            r.episodes,
            r.ticks,
            r.reached,
            r.mp_ticks_per_s,
            r.spin_ticks_per_s,
            r.mp_us_per_tick_per_kcell,
            r.mp_episodes_per_s,
            r.rtt_p50_us,
            r.inproc_ticks_per_s,
            r.ratio
        ));
    }
    s
}

/// `dme bench sim`.
pub fn run(args: &BenchSimArgs) -> Result<()> {
    crate::launch::install_interrupt_handler()?;
    let (policies, n_episodes, n_commands, sizes, robots, reps) = if args.quick {
        (vec![PolicyKind::Nf], 2, 1, vec![100, 400], vec![1, 4], 1)
    } else {
        (
            args.policies.clone(),
            args.episodes.max(1),
            args.commands,
            args.sizes.clone(),
            args.robots.clone(),
            args.reps.max(1),
        )
    };
    let dir = std::env::temp_dir().join(format!("dme-bench-sim-{}", std::process::id()));
    let machine = describe_machine();
    let mut reference = Vec::new();
    for &(map_id, reference_s) in &REFERENCE_MEDIANS {
        for &policy in &policies {
            eprintln!("bench sim: {policy:?} on houseexpo {map_id}, 2 robots");
            reference.push(reference_row(
                map_id,
                reference_s,
                policy,
                n_episodes,
                n_commands,
                args.spin_us,
                &dir,
            )?);
        }
    }
    let mut scaling = Vec::new();
    for &side in &sizes {
        eprintln!("bench sim: {side}x{side}, {} robots", args.size_robots);
        scaling.push(scale_row("size", side, args.size_robots, args, reps, &dir)?);
    }
    for &n in &robots {
        eprintln!("bench sim: 200x200, {n} robots");
        scaling.push(scale_row("robots", 200, n, args, reps, &dir)?);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let doc = SimDoc {
        machine,
        command: shell_join(&std::env::args().collect::<Vec<_>>()),
        method: vec![
            format!("reference rows: 2 robots, comm lc, async schedule, seed 1, start configurations 0..{n_episodes} on each HouseExpo map; ref s = the reference Python simulator's recorded median per greedy (nearest-frontier) episode on that map, the same constant for every policy (no recorded timings exist for the others)"),
            "distance = mean total path length in cells (diagonal steps count sqrt(2)); moves = mean total steps, each counting 1, the reference's own distance measure (the length of its A* paths)".into(),
            "batch ms = median of each episode's share of the wall time of one persistent episode service playing them all (from the previous episode's end, or from the processes' start, to its end); x ref = ref s / batch ms; eps/s = episodes / the batch's whole wall time, start-up and teardown included".into(),
            format!("command ms = median wall time of {n_commands} whole `dme explore` commands (spawn to exit: launcher, map loading, process start, episode, outputs, teardown); x ref = ref s / command ms"),
            "inproc ms = median of the same episodes in one thread without IPC (src/loopback.rs), the lower bound, on the map loaded once beforehand (as the episode service loads each map once); x inproc = batch ms / inproc ms".into(),
            "phases = median wake-up phases per episode (the server wakes the robots that have a reason, they answer; a robot walking its path is not woken); us/phase = median over the episodes of (batch share - in-process time) / phases, what the processes and their wake-ups add per phase (compare `dme bench ipc`'s tick round trip)".into(),
            format!("scaling rows: nf, comm lc, async, generated offices with map seeds 1..=reps, one batch per row, to 95 % coverage or {} ticks; ticks/s over the server's episode wall time; us/tick/kcell = microseconds per tick per 1000 map cells", args.max_ticks),
            format!("batch and command columns: event wake-ups, each process blocks at once; spin columns: the same batch again with every process polling {} us (yielding the CPU between polls) before it blocks on the event (`--spin-us`), checked to give every episode the same result as the first batch (all but timings); it always runs second, on warm caches; x ref = ref s / spin ms; nothing pinned, no priorities changed; other work on the machine changes every timing (see machine.load_average)", args.spin_us),
        ],
        reference,
        scaling,
    };
    print!("{}", reference_table(&doc.reference));
    println!();
    print!("{}", scale_table(&doc.scaling));
    for m in &doc.method {
        println!("method: {m}");
    }
    println!(
        "machine: load average at start {}",
        doc.machine.load_average
    );
    super::write_report(&args.out, &serde_json::to_string_pretty(&doc)?)
}
