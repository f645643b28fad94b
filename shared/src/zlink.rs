//! What every process of a run over Zenoh agrees on: the key expressions, the session
//! configuration, and the frame of a wake-up (which carries the peer messages the robot must
//! have before it handles the wake-up).
//!
//! Key expressions are `dme/<run-id>/<name>`, the names of [`crate::msg::services`], so two
//! runs on one network never mix. Multicast scouting is off: a process finds the run only
//! through the endpoint it is given (the world server's `--listen`), and teammates find
//! each other through gossip on that link, then talk directly.
//!
//! Why wake-ups carry expectations: on one host a peer message is in the receiver's queue
//! the moment it is published, before the sender's commitment reaches the server, so the
//! server's next wake-up always finds it there. Across hosts the message and the wake-up
//! travel different links and may arrive in either order. The server knows from every
//! commitment's `sent_mask` which messages a robot must consume at its next wake-up (those
//! of earlier phases), and lists them in the frame; the robot waits for them (up to a bound)
//! before it handles the wake-up, so the run stays a function of its seed.

use crate::msg::{RobotId, WakeHeader};
use crate::wire::{self, MAX_FRAME_BYTES, WireError};
use zenoh::Wait;

/// Key expression of service `name` of run `run_id`.
pub fn key(run_id: &str, name: &str) -> String {
    format!("dme/{run_id}/{name}")
}

/// Key of the run's configuration (a queryable of the world server).
pub const CONFIG: &str = "config";
/// Liveliness token of the world server.
pub const ALIVE_SERVER: &str = "alive/server";
/// Liveliness tokens of the robots: `alive/robot/<i>`.
pub const ALIVE_ROBOT: &str = "alive/robot";
/// Liveliness token of the trainer (training runs).
pub const ALIVE_TRAINER: &str = "alive/trainer";
/// Keys of the files of a training run's directory that the world server serves to the
/// processes that join from another host: the actor's network description (robots and the
/// trainer), the trainer's configuration and the run's plan (the trainer).
pub const NET: &str = "net";
/// See [`NET`].
pub const TRAIN_CONFIG: &str = "train-config";
/// See [`NET`].
pub const PLAN: &str = "plan";
/// The run-directory file each key of [`NET`] serves.
pub const SERVED_FILES: [(&str, &str); 3] = [
    (NET, crate::rundir::NET_FILE),
    (TRAIN_CONFIG, crate::rundir::TRAIN_FILE),
    (PLAN, crate::rundir::PLAN_FILE),
];
/// Prefix of what the trainer receives, in one ordered queue: `to-trainer/traj/<i>`
/// (robot `i`'s trajectory segments) and `to-trainer/summary` (the server's episode
/// summaries).
pub const TO_TRAINER: &str = "to-trainer";
/// Parameter of a weights query: the version the asking robot already holds (the trainer
/// answers with an empty payload unless it has a newer one).
pub const HAVE: &str = "have";

mod join;
mod secret;
pub use join::{JOIN_TIMEOUT, Joined, wait_matching};
pub use secret::{MIN_SECRET_LEN, SECRET_ENV, SECRET_FILE, Secret};

/// A Zenoh session could not be configured, opened or used.
#[derive(Debug, thiserror::Error)]
#[error("zenoh: {what}: {reason}")]
pub struct ZenohError {
    /// What was being done.
    pub what: String,
    /// Zenoh's own error, as text.
    pub reason: String,
}

impl ZenohError {
    /// A failure of `what` for the reason `why`.
    pub fn new(what: impl Into<String>, why: impl std::fmt::Display) -> Self {
        Self {
            what: what.into(),
            reason: why.to_string(),
        }
    }

    /// The adapter for `map_err` of a Zenoh call doing `what`.
    pub fn with(what: &str) -> impl FnOnce(zenoh::Error) -> Self + '_ {
        move |e| Self::new(what, e)
    }
}

/// A loopback endpoint on a port free when chosen (another program could take it before it
/// is bound; the run then fails to start, it does not mix with anything).
pub fn free_loopback_endpoint() -> Result<String, ZenohError> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| ZenohError::new("choosing a free port on loopback", e))?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// Checks that `endpoint` is a TCP endpoint `tcp/HOST:PORT`.
pub fn check_endpoint(endpoint: &str) -> Result<(), ZenohError> {
    let bad = |why: &str| ZenohError::new(format!("endpoint {endpoint:?}"), why);
    let Some(addr) = endpoint.strip_prefix("tcp/") else {
        return Err(bad("expected tcp/HOST:PORT (only TCP links are built in)"));
    };
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Err(bad("expected tcp/HOST:PORT"));
    };
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad("expected tcp/HOST:PORT with a port number"));
    }
    Ok(())
}

/// A link silent this long is closed (a host that went away): then its liveliness tokens
/// disappear, and the run names the robot failed.
pub const LEASE_MS: u64 = 4000;
/// A publication blocked this long on a full queue (the receiver's link stalled) closes the
/// link rather than stall the sender.
pub const BLOCK_CLOSE_US: u64 = 2_000_000;

/// Shortest agent timeout of a run over Zenoh, milliseconds: longer than a link takes to
/// give up on a host that went away (a lease, and a blocked publication's wait, plus a
/// second), so that the robots still there are not timed out while their sessions wait on it.
pub const MIN_AGENT_TIMEOUT_MS: u64 = LEASE_MS + BLOCK_CLOSE_US / 1000 + 1000;

/// A peer message (published with drop on congestion, as radio messages may be lost) waits
/// this long for room in a stalled queue before it is dropped; the receiver counts the gap.
pub const DROP_WAIT_US: u64 = 250_000;

/// Opens a peer session that listens on `listen` and connects to `connect` (each a
/// `tcp/HOST:PORT` endpoint): no multicast scouting, gossip to find teammates, frames
/// bounded by [`MAX_FRAME_BYTES`], quick reconnection attempts while the server starts,
/// [`LEASE_MS`] and [`BLOCK_CLOSE_US`] to notice a host that went away, and links only
/// with processes that present the run's `secret`.
pub fn open(
    listen: &[String],
    connect: &[String],
    secret: &Secret,
) -> Result<zenoh::Session, ZenohError> {
    for e in listen.iter().chain(connect) {
        check_endpoint(e)?;
    }
    let list = |v: &[String]| {
        serde_json::to_string(v).map_err(|e| ZenohError::new("writing endpoints", e))
    };
    // Zenoh reads the accepted secret from a file, while the session opens.
    let dictionary = secret::Dictionary::write(secret)?;
    let json = format!(
        r#"{{
            mode: "peer",
            listen: {{ endpoints: {listen} }},
            connect: {{
                endpoints: {connect},
                retry: {{ period_init_ms: 10, period_max_ms: 200, period_increase_factor: 2 }},
            }},
            scouting: {{
                multicast: {{ enabled: false }},
                gossip: {{ enabled: true, multihop: false, autoconnect_strategy: "greater-zid" }},
            }},
            transport: {{
                auth: {auth},
                link: {{
                    tx: {{
                        lease: {LEASE_MS},
                        queue: {{ congestion_control: {{
                            block: {{ wait_before_close: {BLOCK_CLOSE_US} }},
                            drop: {{
                                wait_before_drop: {DROP_WAIT_US},
                                max_wait_before_drop_fragments: {DROP_WAIT_US},
                            }},
                        }} }},
                    }},
                    rx: {{ max_message_size: {MAX_FRAME_BYTES} }},
                }},
            }},
        }}"#,
        listen = list(listen)?,
        connect = list(connect)?,
        auth = secret.auth_json(dictionary.path())?,
    );
    let cfg = zenoh::Config::from_json5(&json)
        .map_err(|e| ZenohError::new("configuring a session", e))?;
    zenoh::open(cfg)
        .wait()
        .map_err(|e| ZenohError::new("opening a session", e))
}

/// How long a check that a process still answers waits.
pub const PROBE_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(1000);

/// Key of process `role`'s probe (`server`, `robot/<i>`): a queryable that answers while
/// the process lives.
pub fn probe_key(run_id: &str, role: &str) -> String {
    key(run_id, &format!("probe/{role}"))
}

/// Declares the probe of this process at `key` (see [`probe_key`]).
pub fn declare_probe(
    session: &zenoh::Session,
    key: &str,
) -> Result<zenoh::query::Queryable<()>, ZenohError> {
    let reply_key = key.to_string();
    session
        .declare_queryable(key)
        .callback(move |q| {
            let _ = q.reply(&reply_key, Vec::<u8>::new()).wait();
        })
        .wait()
        .map_err(|e| ZenohError::new("declaring a probe", e))
}

/// True if the probe at `key` answers within [`PROBE_TIMEOUT`]. A liveliness token's
/// removal is also announced when only one route to it closed (a teammate's host went
/// away), so a removal is confirmed with this before a process is declared gone.
pub fn answers(session: &zenoh::Session, key: &str) -> bool {
    let Ok(replies) = session.get(key).timeout(PROBE_TIMEOUT).wait() else {
        return false;
    };
    while let Ok(reply) = replies.recv() {
        if reply.result().is_ok() {
            return true;
        }
    }
    false
}

/// Most expectations one wake-up can carry: a message per teammate per phase, over the few
/// phases a robot can sleep through while being sent to (it is woken the phase after).
pub const MAX_EXPECT: usize = 4 * crate::msg::MAX_ROBOTS;

/// Bytes of one expectation: the sender, then the sender's phase `seq`.
const EXPECT_BYTES: usize = 12;

/// The frame of a wake-up over Zenoh: `[n u32][(from u32, seq u64) x n]`, then the
/// [`wire`] frame of the header and its slice.
pub fn encode_wake(
    header: &WakeHeader,
    expect: &[(RobotId, u64)],
    words: &[u32],
    out: &mut Vec<u8>,
) {
    out.clear();
    out.extend_from_slice(&(expect.len() as u32).to_le_bytes());
    for &(from, seq) in expect {
        out.extend_from_slice(&from.get().to_le_bytes());
        out.extend_from_slice(&seq.to_le_bytes());
    }
    wire::append(header, words, out);
}

/// Why a wake-up frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WakeFrameError {
    /// The expectation block is cut short or claims more than [`MAX_EXPECT`] entries.
    #[error("a wake-up frame of {len} bytes claims {claimed} expected messages")]
    Expect {
        /// Frame bytes.
        len: usize,
        /// Entries claimed.
        claimed: u64,
    },
    /// The header frame after it is refused.
    #[error(transparent)]
    Wire(#[from] WireError),
}

/// Decodes [`encode_wake`]'s frame: the expectations into `expect`, the slice into `words`
/// (both cleared first).
pub fn decode_wake(
    bytes: &[u8],
    expect: &mut Vec<(RobotId, u64)>,
    words: &mut Vec<u32>,
) -> Result<WakeHeader, WakeFrameError> {
    expect.clear();
    words.clear();
    let bad = |claimed| WakeFrameError::Expect {
        len: bytes.len(),
        claimed,
    };
    if bytes.len() > MAX_FRAME_BYTES {
        return Err(WireError::TooLong {
            what: "wake-up",
            len: bytes.len(),
            max: MAX_FRAME_BYTES,
        }
        .into());
    }
    let n = bytes
        .get(..4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .ok_or(bad(0))?;
    let n = n as usize;
    if n > MAX_EXPECT {
        return Err(bad(n as u64));
    }
    let end = 4 + n * EXPECT_BYTES;
    if bytes.len() < end {
        return Err(bad(n as u64));
    }
    for e in bytes[4..end].chunks_exact(EXPECT_BYTES) {
        let from = u32::from_le_bytes([e[0], e[1], e[2], e[3]]);
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&e[4..]);
        expect.push((RobotId::new(from), u64::from_le_bytes(seq)));
    }
    let h = wire::decode_into(&bytes[end..], words).inspect_err(|_| expect.clear())?;
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzz_tests::{apply, edit};
    use crate::msg::WakeFlags;
    use crate::testing::fuzz_cases;
    use proptest::prelude::*;

    /// See: issue 11. Only a process that presents the run's secret gets a link: one with
    /// another secret, or with none at all, reaches nothing of the run.
    #[test]
    fn only_processes_with_the_run_secret_are_linked() {
        let endpoint = free_loopback_endpoint().expect("a free port");
        let secret = Secret::generate().expect("random");
        let server = open(std::slice::from_ref(&endpoint), &[], &secret).expect("server");
        let _probe = declare_probe(&server, "dme/t/probe/server").expect("probe");
        let joiner = |s: &Secret| open(&[], std::slice::from_ref(&endpoint), s).expect("joins");
        let reached = |session: &zenoh::Session| {
            let t0 = std::time::Instant::now();
            while t0.elapsed() < std::time::Duration::from_secs(3) {
                if answers(session, "dme/t/probe/server") {
                    return true;
                }
            }
            false
        };
        let other = joiner(&Secret::generate().expect("random"));
        assert!(
            !reached(&other),
            "a process with another secret reached the run"
        );
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("mode", r#""peer""#).expect("mode");
        cfg.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        cfg.insert_json5(
            "connect/endpoints",
            &serde_json::to_string(&[&endpoint]).expect("json"),
        )
        .expect("endpoints");
        let bare = zenoh::open(cfg).wait().expect("a session without a secret");
        assert!(
            !reached(&bare),
            "a process without a secret reached the run"
        );
        assert!(
            reached(&joiner(&secret)),
            "a process with the secret did not"
        );
    }

    #[test]
    fn endpoints_must_be_tcp_host_port() {
        assert!(check_endpoint("tcp/127.0.0.1:7447").is_ok());
        assert!(check_endpoint("tcp/[::1]:7447").is_ok());
        for bad in [
            "udp/1.2.3.4:5",
            "tcp/1.2.3.4",
            "tcp/:80",
            "tcp/h:99999",
            "127.0.0.1:1",
        ] {
            let e = check_endpoint(bad).expect_err(bad);
            assert!(e.to_string().contains(bad), "{e}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(fuzz_cases(2000)))]

        #[test]
        fn fuzz_wake_frames(
            expect in proptest::collection::vec((0u32..70, any::<u64>()), 0..8),
            words in proptest::collection::vec(any::<u32>(), 0..20),
            seq in any::<u64>(), flags in 0u32..8,
            edits in proptest::collection::vec(edit(), 0..5),
        ) {
            let h = WakeHeader { seq, tick: seq / 2, kind: 2, flags: WakeFlags::from_bits_truncate(flags), n_records: 1, n_links: 0 };
            let ex: Vec<(RobotId, u64)> = expect.iter().map(|&(r, s)| (RobotId::new(r), s)).collect();
            let mut bytes = Vec::new();
            encode_wake(&h, &ex, &words, &mut bytes);
            let (mut e2, mut w2) = (Vec::new(), Vec::new());
            let back = decode_wake(&bytes, &mut e2, &mut w2).expect("a valid frame decodes");
            prop_assert_eq!((back.seq, back.flags), (h.seq, h.flags));
            prop_assert_eq!(&e2, &ex);
            prop_assert_eq!(&w2, &words);
            apply(&mut bytes, &edits);
            match decode_wake(&bytes, &mut e2, &mut w2) {
                Ok(_) => {
                    prop_assert!(e2.len() <= MAX_EXPECT);
                    prop_assert!(e2.len() * EXPECT_BYTES + w2.len() * 4 < bytes.len());
                }
                Err(e) => {
                    prop_assert!(e2.is_empty() && w2.is_empty());
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }
    }
}
