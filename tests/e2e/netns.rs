//! Hosts on one machine for the Zenoh tests: one network namespace per host, each joined by
//! a veth pair to a bridge that lives in a namespace of its own, so no traffic touches the
//! machine's own network. Faults are injected on the bridge's ports: packets dropped at
//! random (nftables `numgen`, where `nft` is installed) and a rate limit whose queue drops
//! what overflows (`tc tbf`; this kernel has no `netem`), or a host's port taken down.

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A set of namespaces `PREFIX-NODE` around the bridge namespace `PREFIX-br`; removed on
/// drop.
pub struct Hosts {
    prefix: String,
    nodes: Vec<String>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {args:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Hosts {
    /// One namespace per name in `nodes` (host `k` has address `10.77.0.(k+1)`), or the
    /// reason they cannot be made here (not root, no `ip netns`).
    pub fn new(nodes: &[&str]) -> Result<Self, String> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let hosts = Self {
            prefix: format!("dme{}n{n}", std::process::id()),
            nodes: nodes.iter().map(|s| s.to_string()).collect(),
        };
        let br = hosts.ns("br");
        ip(&["netns", "add", &br])?;
        ip(&["-n", &br, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &br, "link", "set", "br0", "up"])?;
        for (k, node) in nodes.iter().enumerate() {
            let ns = hosts.ns(node);
            let port = format!("v{node}");
            ip(&["netns", "add", &ns])?;
            ip(&[
                "-n", &ns, "link", "add", "eth0", "type", "veth", "peer", "name", &port, "netns",
                &br,
            ])?;
            ip(&["-n", &br, "link", "set", &port, "master", "br0", "up"])?;
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("10.77.0.{}/24", k + 1),
                "dev",
                "eth0",
            ])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    fn ns(&self, node: &str) -> String {
        format!("{}-{node}", self.prefix)
    }

    /// The address of host `node`.
    pub fn addr(&self, node: &str) -> String {
        let k = self.nodes.iter().position(|n| n == node).expect("a host");
        format!("10.77.0.{}", k + 1)
    }

    /// `dme ARGS` run on host `node`.
    pub fn dme(&self, node: &str, args: &[&str]) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.ns(node), env!("CARGO_BIN_EXE_dme")])
            .args(args)
            .env_remove("IOX2_LOG_LEVEL");
        cmd
    }

    /// Drops `percent` % of the packets the bridge forwards, at random; false where `nft`
    /// is not installed.
    pub fn random_loss(&self, percent: u32) -> bool {
        let br = self.ns("br");
        let nft = |rule: &str| {
            Command::new("ip")
                .args(["netns", "exec", &br, "nft", rule])
                .status()
                .is_ok_and(|s| s.success())
        };
        nft("add table bridge dmefault")
            && nft("add chain bridge dmefault lossy { type filter hook forward priority 0; }")
            && nft(&format!(
                "add rule bridge dmefault lossy numgen random mod 100 < {percent} counter drop"
            ))
    }

    /// Limits what the bridge sends to every host to `rate` (a `tc` rate), with a short
    /// queue that drops what overflows.
    pub fn rate_limit(&self, rate: &str) -> Result<(), String> {
        let br = self.ns("br");
        for node in &self.nodes {
            ip(&[
                "netns",
                "exec",
                &br,
                "tc",
                "qdisc",
                "add",
                "dev",
                &format!("v{node}"),
                "root",
                "tbf",
                "rate",
                rate,
                "burst",
                "32kbit",
                "latency",
                "20ms",
            ])?;
        }
        Ok(())
    }

    /// Packets the bridge dropped so far: the random drops and the rate limits' overflows.
    pub fn dropped_packets(&self) -> u64 {
        let br = self.ns("br");
        let mut total = 0;
        for node in &self.nodes {
            let out = Command::new("ip")
                .args(["netns", "exec", &br, "tc", "-s", "qdisc", "show", "dev"])
                .arg(format!("v{node}"))
                .output()
                .expect("tc runs");
            total += number_after(&String::from_utf8_lossy(&out.stdout), "dropped ");
        }
        let out = Command::new("ip")
            .args([
                "netns", "exec", &br, "nft", "list", "table", "bridge", "dmefault",
            ])
            .output();
        if let Ok(out) = out {
            total += number_after(&String::from_utf8_lossy(&out.stdout), "packets ");
        }
        total
    }

    /// Bytes host `node` sent into the bridge so far.
    pub fn sent_bytes(&self, node: &str) -> u64 {
        let path = format!("/sys/class/net/v{node}/statistics/rx_bytes");
        let out = Command::new("ip")
            .args(["netns", "exec", &self.ns("br"), "cat", &path])
            .output()
            .expect("cat runs");
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .expect("a byte count")
    }

    /// Takes host `node`'s port down: the host is gone for everyone else, without a word.
    pub fn cut(&self, node: &str) {
        ip(&[
            "-n",
            &self.ns("br"),
            "link",
            "set",
            &format!("v{node}"),
            "down",
        ])
        .expect("link down");
    }
}

/// The first number after `key` in `text` (0 if there is none).
fn number_after(text: &str, key: &str) -> u64 {
    text.split(key)
        .nth(1)
        .and_then(|rest| rest.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|d| d.parse().ok())
        .unwrap_or(0)
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for node in self.nodes.iter().map(String::as_str).chain(["br"]) {
            let _ = ip(&["netns", "del", &self.ns(node)]);
        }
    }
}
