//! Rows, latency statistics, ratios, tables and the JSON document of `dme bench ipc`.

use super::hosts::LinkBytes;
use super::{Transport, Wake};
use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;

/// Nanoseconds per microsecond.
const NS_PER_US: f64 = 1000.0;

/// Latency percentiles of one row, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest value recorded.
    pub max_us: f64,
    /// Mean.
    pub mean_us: f64,
}

impl Latency {
    /// The percentiles of a histogram of nanoseconds.
    pub fn from_histogram(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / NS_PER_US;
        Self {
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
            mean_us: h.mean() / NS_PER_US,
        }
    }
}

/// One row of the tick round trip.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TickRow {
    /// `iceoryx2` or `uds-bincode`.
    pub transport: Transport,
    /// `event`, `busy-poll` or `blocking`.
    pub wake: Wake,
    /// Number of agent processes N.
    pub robots: usize,
    /// Measured iterations.
    pub iterations: u64,
    /// Warm-up iterations (not recorded).
    pub warmup: u64,
    /// Round-trip time: first publish to last reply.
    #[serde(flatten)]
    pub rtt: Latency,
    /// Bytes of one wake-up on the wire (header + slice, or the whole frame).
    pub wake_bytes: usize,
    /// Bytes of one intent on the wire.
    pub intent_bytes: usize,
    /// Bytes the link carried per round trip (rows across hosts).
    pub link: Option<LinkBytes>,
    /// Baseline p50 / this row's p50 (iceoryx2 rows only).
    pub ratio_vs_baseline: Option<f64>,
}

/// One row of the peer map exchange.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeerRow {
    /// `iceoryx2` or `uds-bincode`.
    pub transport: Transport,
    /// `event`, `busy-poll` or `blocking`.
    pub wake: Wake,
    /// Requested size: map bytes, or a position message (header only) at 56 and below.
    pub bytes: usize,
    /// Bytes of the message's content: the 56-byte `PeerHeader` plus the map slice.
    pub message_bytes: usize,
    /// Bytes of one message on the wire (iceoryx2: header + slice; uds: whole frame).
    pub wire_bytes: usize,
    /// Bytes the link carried per round trip (rows across hosts).
    pub link: Option<LinkBytes>,
    /// Measured iterations.
    pub iterations: u64,
    /// Warm-up iterations (not recorded).
    pub warmup: u64,
    /// Round trip: message out, acknowledgement back.
    #[serde(flatten)]
    pub rtt: Latency,
    /// Median one-way time: sender clock before the write to receiver clock after the copy.
    pub one_way_p50_us: f64,
    /// `message_bytes / one_way_p50_us` (1 MB = 10^6 bytes).
    pub mb_per_s: f64,
    /// Baseline p50 / this row's p50 (iceoryx2 rows only).
    pub ratio_vs_baseline: Option<f64>,
}

/// The machine the benchmark ran on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Machine {
    /// Logical CPUs available to the process.
    pub nproc: usize,
    /// `model name` from /proc/cpuinfo.
    pub model_name: String,
    /// /proc/version.
    pub kernel: String,
    /// /proc/loadavg when the benchmark started (other load changes event wake-up costs).
    pub load_average: String,
}

/// The JSON document written by `dme bench ipc`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchDoc {
    /// Where it ran.
    pub machine: Machine,
    /// The exact command line.
    pub command: String,
    /// The run id (iceoryx2 prefix and run directory).
    pub run_id: String,
    /// Wall-clock duration of the whole benchmark, in seconds.
    pub elapsed_s: f64,
    /// How the numbers were measured.
    pub method: Vec<String>,
    /// Rows that were not measured, and why.
    pub skipped: Vec<String>,
    /// `/dev/shm` objects of the run left after cleanup (must be empty).
    pub leftovers: Vec<String>,
    /// Tick round-trip rows.
    pub tick: Vec<TickRow>,
    /// Peer map exchange rows.
    pub peer: Vec<PeerRow>,
}

/// Describes this machine from /proc.
pub fn describe_machine() -> Machine {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let kernel = std::fs::read_to_string("/proc/version").unwrap_or_default();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    Machine {
        nproc: std::thread::available_parallelism().map_or(1, |n| n.get()),
        model_name: parse_model_name(&cpuinfo).unwrap_or_else(|| "unknown".to_string()),
        kernel: kernel.trim().to_string(),
        load_average: load.trim().to_string(),
    }
}

/// The first `model name` in the text of /proc/cpuinfo.
pub fn parse_model_name(cpuinfo: &str) -> Option<String> {
    cpuinfo.lines().find_map(|line| {
        let (key, value) = line.split_once(':')?;
        (key.trim() == "model name").then(|| value.trim().to_string())
    })
}

/// Joins a command line, quoting arguments a shell would split.
pub fn shell_join(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', r"'\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `message_bytes / one_way_us`, in MB/s (bytes per microsecond); 0 without a time.
pub fn mb_per_s(message_bytes: usize, one_way_us: f64) -> f64 {
    if one_way_us > 0.0 {
        message_bytes as f64 / one_way_us
    } else {
        0.0
    }
}

/// `baseline_p50 / row_p50`, if both are positive.
pub fn ratio(baseline_p50: f64, row_p50: f64) -> Option<f64> {
    (baseline_p50 > 0.0 && row_p50 > 0.0).then(|| baseline_p50 / row_p50)
}

/// A row that belongs to a group (same N or same size) compared against its baseline.
pub trait Grouped {
    /// The group: N or the size.
    fn group(&self) -> usize;
    /// The row's transport.
    fn transport(&self) -> Transport;
    /// The row's median.
    fn p50(&self) -> f64;
    /// Stores the ratio.
    fn set_ratio(&mut self, ratio: Option<f64>);
}

impl Grouped for TickRow {
    fn group(&self) -> usize {
        self.robots
    }
    fn transport(&self) -> Transport {
        self.transport
    }
    fn p50(&self) -> f64 {
        self.rtt.p50_us
    }
    fn set_ratio(&mut self, ratio: Option<f64>) {
        self.ratio_vs_baseline = ratio;
    }
}

impl Grouped for PeerRow {
    fn group(&self) -> usize {
        self.bytes
    }
    fn transport(&self) -> Transport {
        self.transport
    }
    fn p50(&self) -> f64 {
        self.rtt.p50_us
    }
    fn set_ratio(&mut self, ratio: Option<f64>) {
        self.ratio_vs_baseline = ratio;
    }
}

/// Sets `ratio_vs_baseline` of every iceoryx2 and Zenoh row from the baseline row of its group;
/// baseline rows (and groups without a baseline) get none.
pub fn fill_ratios<R: Grouped>(rows: &mut [R]) {
    let baselines: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.transport() == Transport::UdsBincode)
        .map(|r| (r.group(), r.p50()))
        .collect();
    for row in rows.iter_mut() {
        let base = baselines
            .iter()
            .find(|(g, _)| *g == row.group())
            .map(|&(_, p50)| p50);
        let r = match (row.transport(), base) {
            (Transport::Iceoryx2 | Transport::Zenoh | Transport::ZenohNetns, Some(base)) => {
                ratio(base, row.p50())
            }
            _ => None,
        };
        row.set_ratio(r);
    }
}

/// A latency with precision that suits its magnitude.
pub fn fmt_us(v: f64) -> String {
    if v >= 1000.0 {
        format!("{v:.0}")
    } else if v >= 100.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// Bytes the link carried per round trip, out/in (`-` on one host).
fn fmt_link(l: Option<LinkBytes>) -> String {
    l.map_or_else(
        || "-".to_string(),
        |l| format!("{:.0}/{:.0}", l.out_per_round, l.in_per_round),
    )
}

fn fmt_ratio(r: Option<f64>) -> String {
    r.map_or_else(|| "-".to_string(), |r| format!("{r:.2}x"))
}

/// The tick round-trip table.
pub fn tick_table(rows: &[TickRow]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<12} {:<10} {:>3} {:>6} {:>9} {:>9} {:>9} {:>9} {:>8} {:>15}",
        "transport",
        "wake",
        "N",
        "iters",
        "p50 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "ratio",
        "link B out/in"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:<12} {:<10} {:>3} {:>6} {:>9} {:>9} {:>9} {:>9} {:>8} {:>15}",
            r.transport.as_str(),
            r.wake.as_str(),
            r.robots,
            r.iterations,
            fmt_us(r.rtt.p50_us),
            fmt_us(r.rtt.p99_us),
            fmt_us(r.rtt.p999_us),
            fmt_us(r.rtt.max_us),
            fmt_ratio(r.ratio_vs_baseline),
            fmt_link(r.link),
        );
    }
    out
}

/// The peer map exchange table.
pub fn peer_table(rows: &[PeerRow]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<12} {:<10} {:>8} {:>6} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8} {:>8} {:>15}",
        "transport",
        "wake",
        "bytes",
        "iters",
        "p50 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "1-way p50",
        "MB/s",
        "ratio",
        "link B out/in"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:<12} {:<10} {:>8} {:>6} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8.1} {:>8} {:>15}",
            r.transport.as_str(),
            r.wake.as_str(),
            r.bytes,
            r.iterations,
            fmt_us(r.rtt.p50_us),
            fmt_us(r.rtt.p99_us),
            fmt_us(r.rtt.p999_us),
            fmt_us(r.rtt.max_us),
            fmt_us(r.one_way_p50_us),
            r.mb_per_s,
            fmt_ratio(r.ratio_vs_baseline),
            fmt_link(r.link),
        );
    }
    out
}
