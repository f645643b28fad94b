//! `dme bench ipc`: the tick round trip between a server and N agent processes, and the
//! peer map exchange between two processes, over iceoryx2 (event wake-ups and busy-polling),
//! over Zenoh (TCP loopback, the transport of runs across hosts) and over a baseline of Unix
//! domain sockets carrying bincode 2, measured in the same run.
//!
//! The benchmark process is the server (tick) or the sender (peer); it starts every peer as
//! a real OS process by re-executing itself as `dme __bench-peer`, fresh for each row. Each
//! row is a closed-loop ping-pong: warm-up iterations, then measured iterations recorded in
//! an hdrhistogram. Every run has its own run id, hence its own iceoryx2 prefix, services
//! and run directory (which also holds the sockets); at the end, on error and on Ctrl-C the
//! peers are stopped and the run is cleaned up, and the `/dev/shm` leftovers are reported.
//!
//! Code map: `content` builds the messages both transports carry, `iox` is the only module
//! touching iceoryx2, `uds` is the baseline, `zlink` the Zenoh rows, `procs` starts, watches and stops processes,
//! `report` turns histograms into rows, tables and JSON.

mod content;
mod hosts;
mod iox;
mod procs;
pub(crate) mod report;
mod uds;
mod zlink;

#[cfg(test)]
mod tests;

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use report::{BenchDoc, Latency, PeerRow, TickRow};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Robot counts of the tick round trip.
const DEFAULT_ROBOTS: [usize; 5] = [1, 2, 4, 8, 16];
/// Robot counts with `--quick`.
const QUICK_ROBOTS: [usize; 3] = [1, 2, 4];
/// Peer message sizes in bytes: a position, a delta, 200x200, 500x500 and 1000x1000 maps.
const DEFAULT_SIZES: [usize; 5] = [56, 4096, 40_000, 250_000, 1_000_000];
/// Peer message sizes with `--quick`.
const QUICK_SIZES: [usize; 3] = [56, 40_000, 1_000_000];
/// Measured tick iterations per row.
const TICK_ITERS: u64 = 20_000;
/// Measured peer iterations per row for small messages.
const PEER_ITERS: u64 = 20_000;
/// Map bytes a peer row moves at most, which caps the iterations of large messages.
const PEER_BYTES_PER_ROW: u64 = 5_000_000_000;
/// Fewest measured peer iterations per row, whatever the size.
const MIN_PEER_ITERS: u64 = 1000;
/// Measured iterations per row with `--quick`.
const QUICK_ITERS: u64 = 300;
/// The default warm-up is this fraction of the iterations ...
const WARMUP_DIVISOR: u64 = 10;
/// ... but at least this many.
const MIN_WARMUP: u64 = 50;
/// Most robots the tick round trip accepts.
const MAX_BENCH_ROBOTS: usize = shared::msg::MAX_ROBOTS;
/// Largest peer message accepted (the socket frames must stay below their limit).
const MAX_PEER_BYTES: usize = 16_000_000;
/// Histogram range: 1 ns to 60 s, 3 significant digits.
const HIST_MAX_NS: u64 = 60_000_000_000;
/// Significant digits of the histograms.
const HIST_SIGFIG: u8 = 3;
/// Unix socket paths must be shorter than this (`sun_path` is 108 bytes).
const SUN_PATH_MAX: usize = 108;
/// How long to wait, after an error, for a Ctrl-C that may have caused it to be noticed.
const INTERRUPT_SETTLE: Duration = Duration::from_millis(100);

/// Which part of the benchmark to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// The tick round trip (server and N agents).
    Tick,
    /// The peer map exchange (two processes).
    Peer,
    /// Both.
    All,
}

/// A transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// iceoryx2 shared memory.
    Iceoryx2,
    /// Unix domain sockets with bincode 2 (the baseline).
    UdsBincode,
    /// Zenoh peer sessions over TCP loopback, with the run's byte frames.
    Zenoh,
    /// The same, with the peers on a host of their own (a network namespace joined by a
    /// bridge; root and `ip netns` only).
    ZenohNetns,
}

impl Transport {
    /// The name used in tables, JSON and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::UdsBincode => "uds-bincode",
            Transport::Zenoh => "zenoh",
            Transport::ZenohNetns => "zenoh-netns",
        }
    }
}

/// How a receiver waits for a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Wake {
    /// iceoryx2 events: `notify` after publishing, `timed_wait` on a listener.
    Event,
    /// Spinning on `receive()`.
    BusyPoll,
    /// Blocking socket reads (the baseline).
    Blocking,
}

impl Wake {
    /// The name used in tables, JSON and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Wake::Event => "event",
            Wake::BusyPoll => "busy-poll",
            Wake::Blocking => "blocking",
        }
    }
}

/// What a bench peer process does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PeerRole {
    /// Answers every wake-up with an intent (tick round trip).
    TickAgent,
    /// Reads every map message and acknowledges it (peer map exchange).
    MapReceiver,
}

impl PeerRole {
    /// The name used on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            PeerRole::TickAgent => "tick-agent",
            PeerRole::MapReceiver => "map-receiver",
        }
    }

    /// The name used in messages.
    pub fn label(self) -> &'static str {
        match self {
            PeerRole::TickAgent => "agent",
            PeerRole::MapReceiver => "map receiver",
        }
    }
}

/// Arguments of `dme bench ipc`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchIpcArgs {
    /// Robot counts N of the tick round trip, comma-separated [default: 1,2,4,8,16; with
    /// --quick: 1,2,4]
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    pub robots: Option<Vec<usize>>,
    /// Peer message sizes in bytes, comma-separated; 56 or less is a position message (the
    /// 56-byte PeerHeader alone), larger sizes are map bytes sent after the header
    /// [default: 56,4096,40000,250000,1000000; with --quick: 56,40000,1000000]
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    pub sizes: Option<Vec<usize>>,
    /// Measured iterations of every row [default: 20000 per tick row; 20000 per peer row,
    /// fewer for large messages (5 GB of map bytes per row, at least 1000); with --quick:
    /// 300]
    #[arg(long, value_name = "N")]
    pub iters: Option<u64>,
    /// Warm-up iterations of every row, not recorded [default: a tenth of the iterations,
    /// at least 50]
    #[arg(long, value_name = "N")]
    pub warmup: Option<u64>,
    /// A short run for CI and demos: 300 iterations, N in {1,2,4}, sizes {56, 40000,
    /// 1000000}; --robots, --sizes, --iters and --warmup still override
    #[arg(long)]
    pub quick: bool,
    /// Which part to run
    #[arg(long, value_enum, default_value_t = Part::All)]
    pub part: Part,
    /// Where to write the JSON report
    #[arg(long, value_name = "FILE", default_value = "runs/bench-ipc.json")]
    pub out: PathBuf,
    /// Skip the iceoryx2 busy-polling rows (each busy-polling process burns a core)
    #[arg(long)]
    pub no_busy_poll: bool,
    /// Skip the rows across hosts (zenoh-netns: the peers in a network namespace of their
    /// own, which needs root and `ip netns`; skipped with the reason where unavailable)
    #[arg(long)]
    pub no_netns: bool,
}

/// Arguments of the hidden peer role of the IPC benchmark (`dme __bench-peer`), started by
/// `dme bench ipc` only.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct BenchPeerArgs {
    /// Run id of the benchmark run (selects the iceoryx2 prefix and the run directory)
    #[arg(long)]
    pub run_id: String,
    /// What this peer does
    #[arg(long, value_enum)]
    pub role: PeerRole,
    /// The transport
    #[arg(long, value_enum)]
    pub transport: Transport,
    /// How to wait for messages
    #[arg(long, value_enum)]
    pub wake: Wake,
    /// The benchmark row: selects its services or its socket
    #[arg(long)]
    pub group: String,
    /// Agent index (tick agents)
    #[arg(long, default_value_t = 0)]
    pub index: usize,
    /// Process id of the benchmark process; the peer exits when it is gone
    #[arg(long)]
    pub parent_pid: u32,
}

impl BenchPeerArgs {
    /// The arguments after `__bench-peer` that parse back into `self`.
    pub fn to_cli(&self) -> Vec<String> {
        vec![
            "--run-id".into(),
            self.run_id.clone(),
            "--role".into(),
            self.role.as_str().into(),
            "--transport".into(),
            self.transport.as_str().into(),
            "--wake".into(),
            self.wake.as_str().into(),
            "--group".into(),
            self.group.clone(),
            "--index".into(),
            self.index.to_string(),
            "--parent-pid".into(),
            self.parent_pid.to_string(),
        ]
    }
}

/// The socket of row `group` of run `run_id`, inside the run directory.
fn socket_path(run_id: &str, group: &str) -> PathBuf {
    PathBuf::from(format!("{}{group}.sock", shared::rundir::run_dir(run_id)))
}

/// Bytes one request and one reply take on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct WireBytes {
    request: usize,
    reply: usize,
}

/// One row's ports and peers, driven by the benchmark process.
trait Driver {
    /// Untimed housekeeping before a round (e.g. stale notifications).
    fn settle(&mut self) -> Result<()>;
    /// One timed round trip; returns the one-way time the far side measured, if any.
    fn round(&mut self, seq: u64) -> Result<Option<u64>>;
    /// Bytes of a request and a reply on the wire.
    fn wire_bytes(&self) -> WireBytes;
    /// Stops the peers and checks that they exited cleanly.
    fn finish(self) -> Result<()>
    where
        Self: Sized;
}

/// What a row's peers need to know.
struct RowSpec<'a> {
    run_id: &'a str,
    exe: &'a Path,
    /// Unique within the run: names the row's services and socket.
    group: String,
    wake: Wake,
    n_peers: usize,
    /// Peer message size (peer rows).
    bytes: usize,
    /// The peers' host (rows across hosts).
    hosts: Option<&'a hosts::BenchHosts>,
}

impl RowSpec<'_> {
    fn peer_args(&self, role: PeerRole, transport: Transport, index: usize) -> BenchPeerArgs {
        BenchPeerArgs {
            run_id: self.run_id.to_string(),
            role,
            transport,
            wake: self.wake,
            group: self.group.clone(),
            index,
            parent_pid: std::process::id(),
        }
    }

    fn socket_path(&self) -> PathBuf {
        socket_path(self.run_id, &self.group)
    }

    /// The command that starts a peer: this executable, on the peers' host if the row has
    /// one.
    fn peer_command(&self) -> Result<std::process::Command> {
        match self.hosts {
            Some(h) => h.command(self.exe),
            None => Ok(std::process::Command::new(self.exe)),
        }
    }
}

/// Warm-up and measured iterations of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Counts {
    warmup: u64,
    iters: u64,
}

/// One row to measure: a transport, a wake mode, and N (tick) or a size (peer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Case {
    transport: Transport,
    wake: Wake,
    size: usize,
}

/// What to measure, resolved from the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Plan {
    robots: Vec<usize>,
    sizes: Vec<usize>,
    tick: bool,
    peer: bool,
    iters: Option<u64>,
    warmup: Option<u64>,
    quick: bool,
    busy_poll: bool,
    cores: usize,
    /// Why the rows across hosts are not measured (`None`: they are).
    no_netns: Option<String>,
}

/// Whether busy-polling with N agents fits the machine: the server and every agent spin, so
/// it needs N + 1 cores. With more spinners than cores a reply waits for the scheduler to
/// preempt a spinner (measured on 2 vCPUs with N = 2: p50 about 4 ms instead of 2 us).
fn tick_busy_poll_fits(n_robots: usize, cores: usize) -> bool {
    n_robots < cores
}

impl Plan {
    fn new(args: &BenchIpcArgs, cores: usize) -> Result<Self> {
        let robots = args.robots.clone().unwrap_or_else(|| {
            if args.quick {
                QUICK_ROBOTS.to_vec()
            } else {
                DEFAULT_ROBOTS.to_vec()
            }
        });
        let sizes = args.sizes.clone().unwrap_or_else(|| {
            if args.quick {
                QUICK_SIZES.to_vec()
            } else {
                DEFAULT_SIZES.to_vec()
            }
        });
        if let Some(&n) = robots.iter().find(|&&n| n == 0 || n > MAX_BENCH_ROBOTS) {
            bail!("--robots: {n} is not between 1 and {MAX_BENCH_ROBOTS}");
        }
        if let Some(&b) = sizes.iter().find(|&&b| b > MAX_PEER_BYTES) {
            bail!("--sizes: {b} exceeds the largest message of {MAX_PEER_BYTES} bytes");
        }
        if args.iters == Some(0) {
            bail!("--iters must be at least 1");
        }
        Ok(Self {
            robots,
            sizes,
            tick: args.part != Part::Peer,
            peer: args.part != Part::Tick,
            iters: args.iters,
            warmup: args.warmup,
            quick: args.quick,
            busy_poll: !args.no_busy_poll,
            cores,
            no_netns: args.no_netns.then(|| "skipped (--no-netns)".to_string()),
        })
    }

    fn counts(&self, default_iters: u64) -> Counts {
        let iters = self.iters.unwrap_or(if self.quick {
            QUICK_ITERS
        } else {
            default_iters
        });
        let warmup = self
            .warmup
            .unwrap_or((iters / WARMUP_DIVISOR).max(MIN_WARMUP));
        Counts { warmup, iters }
    }

    fn tick_counts(&self) -> Counts {
        self.counts(TICK_ITERS)
    }

    fn peer_counts(&self, bytes: usize) -> Counts {
        let by_budget = PEER_BYTES_PER_ROW / (bytes as u64).max(1);
        self.counts(by_budget.clamp(MIN_PEER_ITERS, PEER_ITERS))
    }

    /// The tick rows, and why some busy-poll rows are not measured.
    fn tick_cases(&self) -> (Vec<Case>, Vec<String>) {
        let mut cases = Vec::new();
        let mut too_many = Vec::new();
        for &n in &self.robots {
            cases.push(Case {
                transport: Transport::Iceoryx2,
                wake: Wake::Event,
                size: n,
            });
            if self.busy_poll {
                if tick_busy_poll_fits(n, self.cores) {
                    cases.push(Case {
                        transport: Transport::Iceoryx2,
                        wake: Wake::BusyPoll,
                        size: n,
                    });
                } else {
                    too_many.push(n.to_string());
                }
            }
            cases.push(Case {
                transport: Transport::UdsBincode,
                wake: Wake::Blocking,
                size: n,
            });
            cases.push(Case {
                transport: Transport::Zenoh,
                wake: Wake::Blocking,
                size: n,
            });
            if self.no_netns.is_none() {
                cases.push(Case {
                    transport: Transport::ZenohNetns,
                    wake: Wake::Blocking,
                    size: n,
                });
            }
        }
        let mut skipped = self.netns_note("tick");
        if !self.busy_poll {
            skipped.push("tick: iceoryx2 busy-poll skipped (--no-busy-poll)".to_string());
        } else if !too_many.is_empty() {
            skipped.push(format!(
                "tick: iceoryx2 busy-poll skipped for N = {}: the server and all N agents spin, \
                 so N + 1 spinning processes would time-share {} cores and every hop would wait \
                 for the scheduler to preempt a spinner (N = 2 on 2 vCPUs measured p50 ~4 ms), \
                 which measures the scheduler, not the transport; busy-poll runs only for \
                 N < nproc",
                too_many.join(", "),
                self.cores
            ));
        }
        (cases, skipped)
    }

    /// The peer rows, and why the busy-poll rows may not be measured.
    fn peer_cases(&self) -> (Vec<Case>, Vec<String>) {
        let busy = self.busy_poll && self.cores >= 2;
        let mut cases = Vec::new();
        for &bytes in &self.sizes {
            cases.push(Case {
                transport: Transport::Iceoryx2,
                wake: Wake::Event,
                size: bytes,
            });
            if busy {
                cases.push(Case {
                    transport: Transport::Iceoryx2,
                    wake: Wake::BusyPoll,
                    size: bytes,
                });
            }
            cases.push(Case {
                transport: Transport::UdsBincode,
                wake: Wake::Blocking,
                size: bytes,
            });
            cases.push(Case {
                transport: Transport::Zenoh,
                wake: Wake::Blocking,
                size: bytes,
            });
            if self.no_netns.is_none() {
                cases.push(Case {
                    transport: Transport::ZenohNetns,
                    wake: Wake::Blocking,
                    size: bytes,
                });
            }
        }
        let mut skipped = self.netns_note("peer");
        if !self.busy_poll {
            skipped.push("peer: iceoryx2 busy-poll skipped (--no-busy-poll)".to_string());
        } else if !busy {
            skipped.push(format!(
                "peer: iceoryx2 busy-poll skipped: two spinning processes need 2 cores, this \
                 machine has {}",
                self.cores
            ));
        }
        (cases, skipped)
    }

    /// Why `part`'s rows across hosts are not measured, if they are not.
    fn netns_note(&self, part: &str) -> Vec<String> {
        self.no_netns
            .iter()
            .map(|why| format!("{part}: zenoh-netns {why}"))
            .collect()
    }

    /// The method notes printed with the tables and stored in the JSON.
    fn method(&self) -> Vec<String> {
        let tick = self.tick_counts();
        let peer_iters: Vec<String> = self
            .sizes
            .iter()
            .map(|&b| format!("{} for {b} B", self.peer_counts(b).iters))
            .collect();
        vec![
            "Processes, not threads: this process is the tick server and the map sender; every \
             agent and the map receiver is a separate process (`dme __bench-peer`), started \
             fresh for each row. Nothing is pinned to a core and no priority is changed."
                .to_string(),
            format!(
                "Closed loop, back to back: per row first warm-up iterations (not recorded; a \
                 tenth of the measured ones, at least {MIN_WARMUP}, unless --warmup), then {} \
                 measured tick iterations, and peer iterations: {}; every round trip is \
                 recorded in an hdrhistogram (ns, 3 significant digits).",
                tick.iters,
                peer_iters.join(", ")
            ),
            format!(
                "Tick: per iteration the server writes to each of the N agents a WakeHeader \
                 (32 B) and a {}-word scan delta; each agent checksums it and answers an \
                 IntentHeader (80 B) and a {}-word path carrying the checksum, which the server \
                 verifies and reads. RTT = first publish to last reply.",
                content::WAKE_WORDS,
                content::INTENT_WORDS
            ),
            "Peer: ping-pong between two processes. The sender copies the map from a prepared \
             buffer into the loaned sample (iceoryx2) or into the frame (bincode); the \
             receiver copies it into its own buffer (iceoryx2) or decodes it (bincode), \
             checksums it, and answers a 3-word acknowledgement. Sizes are map bytes after the \
             56-byte PeerHeader; 56 means a position message (the header alone)."
                .to_string(),
            "MB/s = message bytes (56 B header + map bytes) / median one-way time, 1 MB = 10^6 \
             bytes; the one-way time runs from the sender's clock reading before the loan or \
             encode to the receiver's after its copy and checksum (CLOCK_REALTIME, which all \
             processes share)."
                .to_string(),
            "iceoryx2 event: notify after every publish; the receiver waits on a listener \
             (timed_wait in 20 ms slices) and drains its subscribers after every wake-up. \
             iceoryx2 busy-poll: receive() in a spin loop, no notifications; every polling \
             process burns a core, so busy-poll runs only where the spinning processes fit \
             the cores."
                .to_string(),
            "Baseline uds-bincode: one connected UnixStream per peer, blocking reads, messages \
             as plain structs with the same fields and a Vec payload encoded with bincode 2.0.1 \
             (config::standard, varint) behind a 4-byte length prefix; encoding and decoding \
             are inside the timed region."
                .to_string(),
            "zenoh: peer sessions over TCP on loopback (the configuration of runs across \
             hosts), publishers that block on congestion, subscribers whose queue the receiver \
             blocks on; messages are the run's byte frames (shared::wire: a 4-byte tag, the \
             header's fields, the slice), encoded and decoded inside the timed region; the \
             bytes columns count those frames, not Zenoh's own headers or TCP's."
                .to_string(),
            "zenoh-netns: the same, with the peers on a host of their own: a network \
             namespace joined to this process's by a Linux bridge (veth pairs, no shaping). \
             link out / link in: bytes the bridge carried per round trip towards the peers \
             and back, over the measured iterations (Ethernet, IP, TCP and Zenoh headers, \
             acknowledgements and keep-alives included). The bridge counts packets as the \
             kernel hands them over, before segmentation (up to 64 kB each), so a physical \
             1500-byte MTU link would add about 66 B of headers per 1448 B of payload to the \
             large rows."
                .to_string(),
            "ratio = uds-bincode p50 / this row's p50 within the same N or size (above 1: \
             faster than the baseline)."
                .to_string(),
            "Event and blocking RTTs on an idle 2-vCPU VM are dominated by waking a halted vCPU \
             (about 40 us per hop); they are several times lower when the other core is busy, \
             and not comparable with bare-metal figures."
                .to_string(),
        ]
    }
}

/// The histograms of one row.
struct Measured {
    rtt: Histogram<u64>,
    one_way: Histogram<u64>,
}

fn new_histogram() -> Result<Histogram<u64>> {
    Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG).context("creating a histogram")
}

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// Runs the warm-up and the measured rounds of `driver`, then finishes it.
/// With `hosts`, also counts the bytes the bridge carried over the measured rounds.
fn drive<D: Driver>(
    mut driver: D,
    counts: Counts,
    hosts: Option<&hosts::BenchHosts>,
) -> Result<(Measured, WireBytes, Option<hosts::LinkBytes>)> {
    let mut rtt = new_histogram()?;
    let mut one_way = new_histogram()?;
    let mut first = None;
    for k in 0..counts.warmup + counts.iters {
        if crate::launch::interrupted() {
            bail!("interrupted");
        }
        if k == counts.warmup
            && let Some(h) = hosts
        {
            first = Some(h.counters()?);
        }
        let seq = k + 1;
        driver.settle()?;
        let t0 = Instant::now();
        let far = driver.round(seq)?;
        let elapsed = t0.elapsed();
        if k >= counts.warmup {
            rtt.saturating_record(nanos(elapsed).max(1));
            if let Some(ns) = far {
                one_way.saturating_record(ns.max(1));
            }
        }
    }
    let link = match (hosts, first) {
        (Some(h), Some(a)) => Some(hosts::BenchHosts::per_round(a, h.counters()?, counts.iters)),
        _ => None,
    };
    let wire = driver.wire_bytes();
    driver.finish()?;
    Ok((Measured { rtt, one_way }, wire, link))
}

/// What every row of a run shares.
struct Bench {
    run_id: String,
    exe: PathBuf,
    endpoint: iox::Endpoint,
    rows: usize,
    /// The peers' host of the rows across hosts.
    hosts: Option<hosts::BenchHosts>,
}

impl Bench {
    /// A group name unique within the run: `<part><row number>`.
    fn next_group(&mut self, part: &str) -> String {
        self.rows += 1;
        format!("{part}{}", self.rows)
    }

    fn spec(&self, group: String, case: Case, n_peers: usize) -> Result<RowSpec<'_>> {
        let spec = RowSpec {
            run_id: &self.run_id,
            exe: &self.exe,
            group,
            wake: case.wake,
            n_peers,
            bytes: case.size,
            hosts: match case.transport {
                Transport::ZenohNetns => Some(
                    self.hosts
                        .as_ref()
                        .context("a row across hosts without the peers' host")?,
                ),
                _ => None,
            },
        };
        let socket = spec.socket_path();
        if socket.as_os_str().len() >= SUN_PATH_MAX {
            bail!("socket path {} is too long", socket.display());
        }
        Ok(spec)
    }

    fn tick_row(&mut self, case: Case, counts: Counts) -> Result<TickRow> {
        let group = self.next_group("t");
        let spec = self.spec(group, case, case.size)?;
        let hosts = spec.hosts;
        let (measured, wire, link) = match case.transport {
            Transport::Iceoryx2 => drive(
                iox::TickServer::start(&self.endpoint, &spec)?,
                counts,
                hosts,
            )?,
            Transport::UdsBincode => drive(uds::TickServer::start(&spec)?, counts, hosts)?,
            Transport::Zenoh | Transport::ZenohNetns => {
                drive(zlink::TickServer::start(&spec)?, counts, hosts)?
            }
        };
        Ok(TickRow {
            transport: case.transport,
            wake: case.wake,
            robots: case.size,
            iterations: counts.iters,
            warmup: counts.warmup,
            rtt: Latency::from_histogram(&measured.rtt),
            wake_bytes: wire.request,
            intent_bytes: wire.reply,
            link,
            ratio_vs_baseline: None,
        })
    }

    fn peer_row(&mut self, case: Case, counts: Counts) -> Result<PeerRow> {
        let group = self.next_group("p");
        let spec = self.spec(group, case, 1)?;
        let hosts = spec.hosts;
        let (measured, wire, link) = match case.transport {
            Transport::Iceoryx2 => {
                drive(iox::MapSender::start(&self.endpoint, &spec)?, counts, hosts)?
            }
            Transport::UdsBincode => drive(uds::MapSender::start(&spec)?, counts, hosts)?,
            Transport::Zenoh | Transport::ZenohNetns => {
                drive(zlink::MapSender::start(&spec)?, counts, hosts)?
            }
        };
        let message_bytes = content::peer_message_bytes(case.size);
        let one_way = Latency::from_histogram(&measured.one_way);
        Ok(PeerRow {
            transport: case.transport,
            wake: case.wake,
            bytes: case.size,
            message_bytes,
            wire_bytes: wire.request,
            link,
            iterations: counts.iters,
            warmup: counts.warmup,
            rtt: Latency::from_histogram(&measured.rtt),
            one_way_p50_us: one_way.p50_us,
            mb_per_s: report::mb_per_s(message_bytes, one_way.p50_us),
            ratio_vs_baseline: None,
        })
    }
}

/// The rows of a run.
#[derive(Debug, Default)]
struct Results {
    tick: Vec<TickRow>,
    peer: Vec<PeerRow>,
}

/// Measures every row of `plan`; everything it starts is stopped before it returns.
fn measure(run_id: &str, plan: &Plan, hosts: Option<hosts::BenchHosts>) -> Result<Results> {
    let mut bench = Bench {
        run_id: run_id.to_string(),
        exe: crate::launch::role_executable()?,
        endpoint: iox::Endpoint::create(run_id)?,
        rows: 0,
        hosts,
    };
    let mut results = Results::default();
    if plan.tick {
        let counts = plan.tick_counts();
        for case in plan.tick_cases().0 {
            let t0 = Instant::now();
            let row = bench.tick_row(case, counts).with_context(|| {
                format!(
                    "tick round trip over {} ({}) with N = {}",
                    case.transport.as_str(),
                    case.wake.as_str(),
                    case.size
                )
            })?;
            eprintln!(
                "tick {:<11} {:<9} N={:<3} {} iterations: p50 {} us ({:.1} s)",
                case.transport.as_str(),
                case.wake.as_str(),
                case.size,
                counts.iters,
                report::fmt_us(row.rtt.p50_us),
                t0.elapsed().as_secs_f64()
            );
            results.tick.push(row);
        }
    }
    if plan.peer {
        for case in plan.peer_cases().0 {
            let counts = plan.peer_counts(case.size);
            let t0 = Instant::now();
            let row = bench.peer_row(case, counts).with_context(|| {
                format!(
                    "peer map exchange over {} ({}) of {} bytes",
                    case.transport.as_str(),
                    case.wake.as_str(),
                    case.size
                )
            })?;
            eprintln!(
                "peer {:<11} {:<9} {:>8} B {} iterations: p50 {} us ({:.1} s)",
                case.transport.as_str(),
                case.wake.as_str(),
                case.size,
                counts.iters,
                report::fmt_us(row.rtt.p50_us),
                t0.elapsed().as_secs_f64()
            );
            results.peer.push(row);
        }
    }
    report::fill_ratios(&mut results.tick);
    report::fill_ratios(&mut results.peer);
    Ok(results)
}

/// Runs the benchmark: measures, cleans up, prints the tables and writes the JSON report.
pub fn run(args: &BenchIpcArgs) -> Result<()> {
    crate::launch::install_interrupt_handler()?;
    let started = Instant::now();
    let machine = report::describe_machine();
    let mut plan = Plan::new(args, machine.nproc)?;
    let hosts = if plan.no_netns.is_none() {
        hosts::BenchHosts::create()
            .inspect_err(|e| {
                plan.no_netns = Some(format!("skipped: no network namespaces here ({e:#})"))
            })
            .ok()
    } else {
        None
    };
    let run_id = crate::launch::new_run_id();
    crate::launch::claim_run_dir(&run_id)?;
    let measured = measure(&run_id, &plan, hosts);
    let measured = measured.map_err(|e| {
        // Ctrl-C also kills the peers, so the first error seen may be their loss; the
        // handler thread sets the flag a moment later.
        std::thread::sleep(INTERRUPT_SETTLE);
        if crate::launch::interrupted() {
            anyhow::anyhow!("interrupted")
        } else {
            e
        }
    });
    crate::launch::cleanup_run(&run_id);
    let leftovers = crate::launch::leftovers(&run_id);
    let results = match measured {
        Ok(r) => r,
        Err(e) if leftovers.is_empty() => return Err(e),
        Err(e) => return Err(e.context(format!("and /dev/shm objects were left: {leftovers:?}"))),
    };
    let mut skipped = Vec::new();
    if plan.tick {
        skipped.extend(plan.tick_cases().1);
    }
    if plan.peer {
        skipped.extend(plan.peer_cases().1);
    }
    let doc = BenchDoc {
        command: report::shell_join(&std::env::args().collect::<Vec<_>>()),
        machine,
        run_id: run_id.clone(),
        elapsed_s: started.elapsed().as_secs_f64(),
        method: plan.method(),
        skipped,
        leftovers,
        tick: results.tick,
        peer: results.peer,
    };
    print_report(&doc);
    let json = serde_json::to_string_pretty(&doc).context("serialising the report")?;
    super::write_report(&args.out, &json)?;
    if !doc.leftovers.is_empty() {
        bail!(
            "run {run_id} left /dev/shm objects after cleanup: {:?}",
            doc.leftovers
        );
    }
    Ok(())
}

fn print_report(doc: &BenchDoc) {
    println!(
        "dme bench ipc: {} x {}, {}; load average at start: {}",
        doc.machine.nproc, doc.machine.model_name, doc.machine.kernel, doc.machine.load_average
    );
    if !doc.tick.is_empty() {
        println!();
        println!("Tick round trip: server -> N agents -> server, RTT in microseconds");
        print!("{}", report::tick_table(&doc.tick));
    }
    if !doc.peer.is_empty() {
        println!();
        println!(
            "Peer map exchange: message -> ack, RTT in microseconds; \
             MB/s = (56 B header + map bytes) / p50 one-way time"
        );
        print!("{}", report::peer_table(&doc.peer));
    }
    for s in &doc.skipped {
        println!("note: {s}");
    }
    println!();
    println!("Method: {}", doc.method.join(" "));
    println!();
    let leftovers = if doc.leftovers.is_empty() {
        "none".to_string()
    } else {
        format!("{:?}", doc.leftovers)
    };
    println!(
        "run {} took {:.1} s; /dev/shm leftovers after cleanup: {leftovers}",
        doc.run_id, doc.elapsed_s
    );
}

/// Runs one peer process of the benchmark (`dme __bench-peer`).
pub fn peer(args: &BenchPeerArgs) -> Result<()> {
    let result = match (args.transport, args.wake) {
        (Transport::Iceoryx2, Wake::Event | Wake::BusyPoll) => match args.role {
            PeerRole::TickAgent => iox::tick_agent(args),
            PeerRole::MapReceiver => iox::map_receiver(args),
        },
        (Transport::UdsBincode, Wake::Blocking) => match args.role {
            PeerRole::TickAgent => uds::tick_agent(args),
            PeerRole::MapReceiver => uds::map_receiver(args),
        },
        (Transport::Zenoh | Transport::ZenohNetns, Wake::Blocking) => match args.role {
            PeerRole::TickAgent => zlink::tick_agent(args),
            PeerRole::MapReceiver => zlink::map_receiver(args),
        },
        (transport, wake) => bail!(
            "transport {} does not support wake mode {}",
            transport.as_str(),
            wake.as_str()
        ),
    };
    result.with_context(|| {
        format!(
            "bench peer {} {} ({} {})",
            args.role.label(),
            args.index,
            args.transport.as_str(),
            args.wake.as_str()
        )
    })
}
