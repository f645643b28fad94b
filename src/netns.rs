//! Hosts on one machine, for the Zenoh tests and `dme bench ipc`'s rows across hosts: one
//! network namespace per host, each joined by a veth pair to a bridge that lives in a
//! namespace of its own, so no traffic touches the machine's own network (the benchmark
//! also joins its own namespace to the bridge, on an address of its own). Faults are
//! injected on the bridge's ports: packets dropped at random (nftables `numgen`, where
//! `nft` is installed) and a rate limit whose queue drops what overflows (`tc tbf`; this
//! kernel has no `netem`), or a host's port taken down. Needs root and `ip netns`.

use anyhow::{Context, Result, bail};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A set of namespaces `PREFIX-NODE` around the bridge namespace `PREFIX-br`; removed on
/// drop.
pub struct Hosts {
    prefix: String,
    nodes: Vec<String>,
    /// The first three bytes of the hosts' addresses, `A.B.C`.
    subnet: String,
    /// This process's namespace is on the bridge too (its port is `vhere`).
    attached: bool,
}

/// The subnet of [`Hosts::new`].
pub const TEST_SUBNET: &str = "10.77.0";
/// Host byte of the address [`Hosts::attach_here`] gives this process's namespace.
const HERE: u32 = 254;

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .with_context(|| format!("ip {}", args.join(" ")))?;
    if !out.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

impl Hosts {
    /// One namespace per name in `nodes` (host `k` has address `10.77.0.(k+1)`), or the
    /// reason they cannot be made here (not root, no `ip netns`).
    pub fn new(nodes: &[&str]) -> Result<Self> {
        Self::on(TEST_SUBNET, nodes)
    }

    /// [`Hosts::new`] with addresses `subnet.(k+1)`.
    pub fn on(subnet: &str, nodes: &[&str]) -> Result<Self> {
        if nodes.len() >= HERE as usize {
            bail!("at most {} hosts", HERE - 1);
        }
        sweep_stale();
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let hosts = Self {
            prefix: format!("dme{}n{n}", std::process::id()),
            nodes: nodes.iter().map(|s| s.to_string()).collect(),
            subnet: subnet.to_string(),
            attached: false,
        };
        let br = hosts.ns("br");
        ip(&["netns", "add", &br])?;
        ip(&["-n", &br, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &br, "link", "set", "br0", "up"])?;
        for (k, node) in nodes.iter().enumerate() {
            let ns = hosts.ns(node);
            let port = hosts.port(node);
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
                &format!("{}.{}/24", hosts.subnet, k + 1),
                "dev",
                "eth0",
            ])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    /// Joins this process's own namespace to the bridge, at address `subnet.254` (which it
    /// returns), so that it reaches the hosts (a route to the subnet is added; it fails if
    /// a route to it exists already).
    pub fn attach_here(&mut self) -> Result<String> {
        // The kernel would add a second route to a subnet in use without a word, and
        // traffic would go astray: refuse instead.
        let net = format!("{}.0/24", self.subnet);
        let routes = Command::new("ip")
            .args(["-4", "route", "show", "to", "match", &net])
            .output()
            .context("ip route show")?;
        let used = String::from_utf8_lossy(&routes.stdout)
            .lines()
            .any(|l| !l.starts_with("default"));
        if used {
            bail!("subnet {net} is in use on this host (another benchmark, or a real network)");
        }
        let br = self.ns("br");
        let port = self.port("here");
        let local = format!("{}h", self.prefix);
        ip(&[
            "link", "add", &local, "type", "veth", "peer", "name", &port, "netns", &br,
        ])?;
        self.attached = true;
        ip(&["-n", &br, "link", "set", &port, "master", "br0", "up"])?;
        let addr = format!("{}.{HERE}", self.subnet);
        ip(&["addr", "add", &format!("{addr}/24"), "dev", &local])?;
        ip(&["link", "set", &local, "up"])?;
        Ok(addr)
    }

    /// The bridge's port of host `node`.
    fn port(&self, node: &str) -> String {
        format!("v{node}")
    }

    fn ns(&self, node: &str) -> String {
        format!("{}-{node}", self.prefix)
    }

    /// The address of host `node` (`None` if there is no such host).
    pub fn addr(&self, node: &str) -> Option<String> {
        let k = self.nodes.iter().position(|n| n == node)?;
        Some(format!("{}.{}", self.subnet, k + 1))
    }

    /// `program` run on host `node`.
    pub fn command(&self, node: &str, program: &Path) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.ns(node)]).arg(program);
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
    pub fn rate_limit(&self, rate: &str) -> Result<()> {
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
                &self.port(node),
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
    pub fn dropped_packets(&self) -> Result<u64> {
        let br = self.ns("br");
        let mut total = 0;
        for node in &self.nodes {
            let out = Command::new("ip")
                .args(["netns", "exec", &br, "tc", "-s", "qdisc", "show", "dev"])
                .arg(self.port(node))
                .output()
                .context("tc -s qdisc show")?;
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
        Ok(total)
    }

    /// A counter of the bridge's port of host `node` (`here`: this process's, after
    /// [`Hosts::attach_here`]).
    fn counter(&self, node: &str, name: &str) -> Result<u64> {
        let path = format!("/sys/class/net/{}/statistics/{name}", self.port(node));
        let out = Command::new("ip")
            .args(["netns", "exec", &self.ns("br"), "cat", &path])
            .output()
            .with_context(|| format!("reading {path}"))?;
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .with_context(|| format!("{path} of host {node}: not a byte count"))
    }

    /// Bytes host `node` sent into the bridge so far (Ethernet frames, headers included).
    pub fn sent_bytes(&self, node: &str) -> Result<u64> {
        self.counter(node, "rx_bytes")
    }

    /// Bytes the bridge sent to host `node` so far.
    pub fn received_bytes(&self, node: &str) -> Result<u64> {
        self.counter(node, "tx_bytes")
    }

    /// Takes host `node`'s port down: the host is gone for everyone else, without a word.
    pub fn cut(&self, node: &str) -> Result<()> {
        ip(&[
            "-n",
            &self.ns("br"),
            "link",
            "set",
            &self.port(node),
            "down",
        ])
    }
}

/// The process id in a name `dme<pid>n<k>...` of [`Hosts`], if it is one.
fn owner(name: &str) -> Option<i32> {
    let rest = name.strip_prefix("dme")?;
    let (pid, after) = rest.split_once('n')?;
    after
        .starts_with(|c: char| c.is_ascii_digit())
        .then_some(())?;
    pid.parse().ok()
}

/// Removes the namespaces and this namespace's veths that processes killed before their
/// clean-up left (a SIGKILLed benchmark or test): their routes would block the next run.
fn sweep_stale() {
    let dead = |name: &str| {
        owner(name).is_some_and(|pid| {
            nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), None).is_err()
        })
    };
    if let Ok(out) = Command::new("ip").args(["netns", "list"]).output() {
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            let name = line.split_whitespace().next().unwrap_or_default();
            if dead(name) {
                let _ = ip(&["netns", "del", name]);
            }
        }
    }
    if let Ok(out) = Command::new("ip").args(["-o", "link", "show"]).output() {
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            // "7: dme123n0h@if6: <...>"
            let name = line
                .split(": ")
                .nth(1)
                .and_then(|n| n.split('@').next())
                .unwrap_or_default();
            if dead(name) {
                let _ = ip(&["link", "del", name]);
            }
        }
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
        if self.attached {
            let _ = ip(&["link", "del", &format!("{}h", self.prefix)]);
        }
        for node in self.nodes.iter().map(String::as_str).chain(["br"]) {
            let _ = ip(&["netns", "del", &self.ns(node)]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_names_of_hosts_have_an_owner() {
        assert_eq!(owner("dme123n0-br"), Some(123));
        assert_eq!(owner("dme123n4h"), Some(123));
        assert_eq!(owner("dme-iox2"), None);
        assert_eq!(owner("dmexn1"), None);
        assert_eq!(owner("dme12nx"), None);
        assert_eq!(owner("eth0"), None);
    }
}
