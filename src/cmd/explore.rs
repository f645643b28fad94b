//! `dme explore`: exploration episodes, one OS process per robot plus the world server; with
//! `--episodes N`, N start configurations in a row on one set of processes (a persistent
//! episode service), one result per episode.

use crate::episode::{preflight, run_batch, run_episode};
use anyhow::Result;
use shared::config::{
    CommModel, DEFAULT_COMM_PERIOD, DEFAULT_D1, DEFAULT_D2, Fault, FaultSpec, MapEncoding,
    PlanMode, PolicyKind, RunConfig, Schedule, WakeMode,
};
use shared::metrics::EpisodeResult;
use shared::sensor::SensorConfig;
use std::path::{Path, PathBuf};

/// Options shared by every command that runs episodes.
#[derive(Debug, Clone, clap::Args)]
pub struct EpisodeArgs {
    /// Map spec: `gen:FAMILY:seed=N[:size=WxH][:resolution=R]` or a ROS map `.yaml` or a
    /// HouseExpo `.json` path (see `dme maps list`).
    #[arg(long, default_value = shared::map::DEFAULT_MAP_SPEC)]
    pub map: String,
    /// Number of robots, one OS process each.
    #[arg(long, default_value_t = 3)]
    pub robots: u32,
    /// Exploration policy.
    #[arg(long, value_parser = crate::choice_arg::choice::<PolicyKind>(), default_value_t = PolicyKind::Nf)]
    pub policy: PolicyKind,
    /// Communication model: nc none, cc maps within D2, lc maps within D1 and positions
    /// within D2.
    #[arg(long, value_parser = crate::choice_arg::choice::<CommModel>(), default_value_t = CommModel::Lc)]
    pub comm: CommModel,
    /// D1, the map-exchange radius, in cells.
    #[arg(long, default_value_t = DEFAULT_D1)]
    pub d1: f64,
    /// D2, the position radius (and CC's map radius), in cells.
    #[arg(long, default_value_t = DEFAULT_D2)]
    pub d2: f64,
    /// Map message encoding: full (whole map, 1 byte per cell) or delta (changed cells only,
    /// 2 bits per cell).
    #[arg(long, value_parser = crate::choice_arg::choice::<MapEncoding>(), default_value_t = MapEncoding::Full)]
    pub map_encoding: MapEncoding,
    /// Decision schedule: async (each robot decides when its own macro-action ends) or
    /// rounds (all robots decide together, the paper's Algorithm 1).
    #[arg(long, value_parser = crate::choice_arg::choice::<Schedule>(), default_value_t = Schedule::Async)]
    pub schedule: Schedule,
    /// The run's seed; every random choice (start poses, noise, policies) derives from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Tick limit of the episode.
    #[arg(long, default_value_t = 20_000)]
    pub max_ticks: u64,
    /// Round limit of the episode (rounds schedule).
    #[arg(long, default_value_t = 100)]
    pub max_rounds: u32,
    /// Sensor range in cells.
    #[arg(long, default_value_t = SensorConfig::default().range)]
    pub sensor_range: u32,
    /// Number of sensor beams.
    #[arg(long, default_value_t = SensorConfig::default().beams)]
    pub beams: u32,
    /// Sensor field of view in degrees.
    #[arg(long, default_value_t = SensorConfig::default().fov_deg)]
    pub fov: f64,
    /// Standard deviation of the Gaussian range noise, in cells (0 = noise-free).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Radio links are blocked by walls (line of sight).
    #[arg(long)]
    pub los: bool,
    /// Probability that a link is down at a given tick (seeded).
    #[arg(long, default_value_t = 0.0)]
    pub dropout: f64,
    /// Ticks between periodic exchanges with peers in range (robots also send whenever they
    /// decide).
    #[arg(long, default_value_t = DEFAULT_COMM_PERIOD)]
    pub comm_period: u32,
    /// When the server calls on agents: event (only when something they watch happens) or
    /// every-tick (plain lockstep; same results, slower).
    #[arg(long, value_parser = crate::choice_arg::choice::<WakeMode>(), default_value_t = WakeMode::Event)]
    pub wake: WakeMode,
    /// Planner traversal: known (only known-free cells) or optimistic (unknown too).
    #[arg(long, value_parser = crate::choice_arg::choice::<PlanMode>(), default_value_t = PlanMode::Known)]
    pub plan: PlanMode,
    /// Milliseconds the server waits for a robot before declaring it failed.
    #[arg(long, default_value_t = 10_000)]
    pub agent_timeout_ms: u64,
    /// Microseconds each process polls for its next message before it blocks on the
    /// wake-up event (0: block at once, the default). Polling spares the wake-up of an idle
    /// CPU (about 40 us per hop on a VM) and burns CPU while it polls; results are
    /// unchanged. Useful for batches of short episodes on a quiet machine.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(..=i64::from(shared::config::MAX_SPIN_US)))]
    pub spin_us: u32,
    /// Transport: iceoryx2 or zenoh, and for zenoh where to listen and who joins by hand.
    #[command(flatten)]
    pub net: crate::transport_args::TransportArgs,
    /// Actor checkpoint directory for learned policies (default: the shipped one,
    /// assets/checkpoints/POLICY under the current directory, else in the source tree the
    /// binary was built from).
    #[arg(long)]
    pub checkpoint: Option<String>,
    /// Episode index: with the seed, it selects the robots' start configuration (evaluation
    /// episodes use 0, 1, 2, ... for their start configurations).
    #[arg(long, default_value_t = 0)]
    pub episode: u32,
    /// Run id (selects the iceoryx2 prefix); defaults to a fresh unique id.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Inject a fault (tests): `ROBOT:jump`, `ROBOT:wall` or `ROBOT:crash@TICK`.
    #[arg(long, hide = true, value_parser = parse_fault)]
    pub fault: Option<FaultSpec>,
}

/// Arguments of `dme explore`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExploreArgs {
    /// Episode options.
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// Output directory (default: a new `runs/explore__POLICY-COMM__SEED__UNIXTIME`, with a
    /// `-N` suffix when another run started in the same second).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the result object as JSON on stdout and nothing else there (with
    /// `--episodes`, one object per line and episode, JSON Lines, as each episode ends; a
    /// failed episode prints `{"episode": K, "error": "..."}`).
    #[arg(long)]
    pub json: bool,
    /// Play this many start configurations, `--episode` to `--episode + N - 1`, one after
    /// the other on one set of processes (the world server and the robots reset between
    /// episodes; each result equals that of a separate run). With N > 1 each episode writes
    /// into `OUT/episode-K/`.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Also write an animated GIF of the episode (`episode.gif`).
    #[arg(long)]
    pub gif: bool,
    /// Live view and recording with Rerun.
    #[command(flatten)]
    pub rerun: crate::recording::RecordArgs,
}

fn parse_fault(s: &str) -> Result<FaultSpec, String> {
    let (robot, what) = s
        .split_once(':')
        .ok_or_else(|| format!("fault {s:?}: expected ROBOT:KIND"))?;
    let robot = robot
        .parse()
        .map_err(|_| format!("fault {s:?}: bad robot index"))?;
    let fault = match what {
        "jump" => Fault::PathJump,
        "wall" => Fault::PathWall,
        other => match other.strip_prefix("crash@") {
            Some(t) => Fault::Crash(t.parse().map_err(|_| format!("fault {s:?}: bad tick"))?),
            None => return Err(format!("fault {s:?}: unknown kind {other:?}")),
        },
    };
    Ok(FaultSpec { robot, fault })
}

impl EpisodeArgs {
    /// The run configuration these arguments describe.
    pub fn to_config(&self) -> RunConfig {
        let mut cfg = RunConfig {
            map: self.map.clone(),
            robots: self.robots,
            policy: self.policy,
            comm: self.comm,
            d1: self.d1,
            d2: self.d2,
            map_encoding: self.map_encoding,
            schedule: self.schedule,
            seed: self.seed,
            max_ticks: self.max_ticks,
            max_rounds: self.max_rounds,
            sensor: SensorConfig {
                range: self.sensor_range,
                beams: self.beams,
                fov_deg: self.fov,
                noise_std: self.noise,
            },
            los: self.los,
            dropout: self.dropout,
            comm_period: self.comm_period,
            coverage_target: 0.95,
            wake: self.wake,
            plan: self.plan,
            agent_timeout_ms: self.agent_timeout_ms,
            spin_us: self.spin_us,
            checkpoint: self
                .checkpoint
                .clone()
                .or_else(|| crate::checkpoint::shipped(self.policy)),
            out_dir: None,
            gif: false,
            fault: self.fault,
            episode: self.episode,
            ..RunConfig::default()
        };
        self.net.apply(&mut cfg);
        cfg
    }
}

/// A new directory `runs/explore__POLICY-COMM__SEED__UNIXTIME` (with a `-N` suffix if a
/// run started in the same second took that name).
fn default_out(cfg: &RunConfig) -> Result<PathBuf> {
    let unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    crate::launch::fresh_dir(&format!(
        "runs/explore__{}-{}__{}__{unix}",
        cfg.policy.name(),
        cfg.comm.name(),
        cfg.seed
    ))
}

/// `dme explore`.
pub fn run(args: &ExploreArgs) -> Result<()> {
    let mut cfg = args.episode.to_config();
    cfg.gif = args.gif;
    let map = preflight(&cfg)?;
    // Refuse an unsafe runs root before the output directory is made.
    shared::rundir::ensure_runs_root()?;
    // Bad Rerun flags are refused before the output directory is made, too.
    let recording = args
        .rerun
        .start(&format!("explore-{}", crate::launch::new_run_id()), 0)?;
    let out = match &args.out {
        Some(out) => out.clone(),
        None => default_out(&cfg)?,
    };
    if !args.json {
        eprintln!(
            "dme explore: {} ({}x{} cells at {} m), {} robots, policy {}, comm {}; starting {} processes{}",
            map.name,
            map.truth.width(),
            map.truth.height(),
            map.resolution,
            cfg.robots,
            cfg.policy.name(),
            cfg.comm.name(),
            cfg.robots + 1,
            if args.episodes > 1 {
                format!(" for {} episodes", args.episodes)
            } else {
                String::new()
            }
        );
    }
    drop(map);
    let viz_cfg = recording.as_ref().map(|r| &r.cfg);
    let played = if args.episodes > 1 {
        run_many(args, &cfg, &out, viz_cfg)
    } else {
        run_episode(&cfg, &out, args.episode.run_id.as_deref(), viz_cfg).and_then(|result| {
            if args.json {
                println!("{}", serde_json::to_string(&result)?);
            } else {
                print_summary(&result, &out, args.gif);
            }
            Ok(())
        })
    };
    // The recording is written even when an episode failed: it shows what happened.
    let recorded = recording.map_or(Ok(()), crate::recording::Recording::finish);
    played.and(recorded)
}

/// `dme explore --episodes N`: the start configurations in a row on one set of processes.
fn run_many(
    args: &ExploreArgs,
    cfg: &RunConfig,
    out: &Path,
    recording: Option<&viz::VizConfig>,
) -> Result<()> {
    let first = cfg.episode;
    let episodes: Vec<RunConfig> = (0..args.episodes)
        .map(|k| {
            let episode = first + k;
            RunConfig {
                episode,
                out_dir: Some(
                    out.join(format!("episode-{episode}"))
                        .to_string_lossy()
                        .into_owned(),
                ),
                ..cfg.clone()
            }
        })
        .collect();
    let mut episode_s = Vec::new();
    let mut distances = Vec::new();
    let mut failures = 0;
    let stats = run_batch(
        &episodes,
        args.episode.run_id.as_deref(),
        recording,
        |k, result| {
            let episode = first + k as u32;
            match result {
                Ok(r) => {
                    episode_s.push(r.timing.wall_time_s);
                    distances.push(r.distance_cells);
                    if args.json {
                        match serde_json::to_string(&r) {
                            Ok(line) => println!("{line}"),
                            Err(e) => eprintln!("episode {episode}: {e}"),
                        }
                    } else {
                        println!(
                            "episode {episode}: coverage {:.1} % after {} ticks, distance {:.1} cells ({:.2} m), episode {:.1} ms, batch share {:.1} ms",
                            100.0 * r.explored_fraction,
                            r.ticks,
                            r.distance_cells,
                            r.distance_m,
                            1e3 * r.timing.wall_time_s,
                            1e3 * r.timing.launcher_wall_time_s
                        );
                    }
                }
                Err(e) => {
                    failures += 1;
                    if args.json {
                        println!(
                            "{}",
                            serde_json::json!({ "episode": episode, "error": format!("{e:#}") })
                        );
                    } else {
                        eprintln!("episode {episode} failed: {e:#}");
                    }
                }
            }
        },
    )?;
    if !args.json {
        episode_s.sort_by(f64::total_cmp);
        let median = episode_s.get(episode_s.len() / 2).copied().unwrap_or(0.0);
        let mean = distances.iter().sum::<f64>() / distances.len().max(1) as f64;
        println!(
            "dme explore: {} episodes ({} failed) in {:.2} s on {} process start(s): {:.1} episodes/s, median episode {:.1} ms, mean distance {:.1} cells; outputs in {}/episode-K/",
            stats.episodes,
            failures,
            stats.wall_s,
            stats.starts,
            stats.episodes as f64 / stats.wall_s.max(1e-9),
            1e3 * median,
            mean,
            out.display()
        );
    }
    if failures > 0 {
        anyhow::bail!("{failures} of {} episodes failed", stats.episodes);
    }
    Ok(())
}

/// Prints the one-screen summary of an episode.
pub fn print_summary(r: &EpisodeResult, out: &Path, gif: bool) {
    let c = &r.config;
    let mb = |b: u64| b as f64 / 1e6;
    let per_robot: Vec<String> = r
        .per_robot_distance
        .iter()
        .enumerate()
        .map(|(i, d)| format!("r{i} {d:.1}"))
        .collect();
    let failed = if r.failed_robots.is_empty() {
        "none".to_string()
    } else {
        format!("{:?}", r.failed_robots)
    };
    println!(
        "dme explore: {} ({}x{} cells, {} m/cell), {} robots, policy {}, comm {} (D1 {}, D2 {}), {} maps, {} schedule, seed {}",
        r.map.name,
        r.map.width,
        r.map.height,
        r.map.resolution,
        c.robots,
        c.policy.name(),
        c.comm.name(),
        c.d1,
        c.d2,
        match c.map_encoding {
            MapEncoding::Full => "full",
            MapEncoding::Delta => "delta",
        },
        match c.schedule {
            Schedule::Async => "async",
            Schedule::Rounds => "rounds",
        },
        c.seed
    );
    println!(
        "  coverage       {:.1} % of {} reachable cells after {} ticks ({}; reached 95 %: {})",
        100.0 * r.explored_fraction,
        r.map.reachable_cells,
        r.ticks,
        serde_json::to_value(r.end_reason)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default(),
        if r.reached_95 { "yes" } else { "no" }
    );
    println!(
        "  distance       {:.1} cells = {:.2} m  ({})",
        r.distance_cells,
        r.distance_m,
        per_robot.join(", ")
    );
    println!(
        "  decisions      {}   overlap {:.3}   rounds {}",
        r.decisions, r.overlap, r.rounds
    );
    println!(
        "  sent           {:.3} MB  (maps {:.3} MB in {} msgs, positions {:.3} MB in {} msgs)",
        mb(r.bytes_total),
        mb(r.bytes_map),
        r.messages_map,
        mb(r.bytes_position),
        r.messages_position
    );
    println!(
        "  failed robots  {failed}   rejected steps {}",
        r.rejected_intents
    );
    let t = &r.timing;
    println!(
        "  wall time      {:.2} s total, episode {:.3} s ({:.0} ticks/s); round trip p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us over {} phases",
        t.launcher_wall_time_s,
        t.wall_time_s,
        t.ticks_per_second,
        t.rtt_us.p50,
        t.rtt_us.p99,
        t.rtt_us.p999,
        t.rtt_us.max,
        t.rtt_us.count
    );
    let agents: Vec<String> = r.pids.agents.iter().map(u32::to_string).collect();
    println!(
        "  processes      launcher {}, server {}, robots {}",
        r.pids.launcher,
        r.pids.server,
        agents.join(" ")
    );
    println!(
        "  output         {}/ (result.json, trajectory.csv, final.png{})",
        out.display(),
        if gif { ", episode.gif" } else { "" }
    );
}
