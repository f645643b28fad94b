//! A session joined to a run from outside the world server: a robot or the trainer, on
//! this host or another. It connects to the server's endpoint, listens on one of its own
//! (so that teammates, which learn its address by gossip, reach it directly), asks the
//! server for what a process without the run directory needs, and waits until the ports
//! it publishes on are reachable.

use super::{Secret, ZenohError, check_endpoint, key, open};
use crate::config::RunConfig;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Longest wait for the server, and for the processes a publisher must reach.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(60);

/// A session joined to a run: connected to the server's endpoint, listening on its own.
pub struct Joined {
    /// The session.
    pub session: zenoh::Session,
    /// The run it joined.
    pub run_id: String,
    /// Longest wait for the server's answers.
    pub timeout: Duration,
}

impl Joined {
    /// Connects to `connect` (the server's `tcp/HOST:PORT`) and listens on `listen`
    /// (default: an ephemeral port on loopback when the server is on loopback, else on
    /// every interface), with the run's `secret`; waits at most `timeout` for the server's
    /// answers.
    pub fn open(
        run_id: &str,
        connect: &str,
        listen: Option<&str>,
        secret: &Secret,
        timeout: Duration,
    ) -> Result<Self, ZenohError> {
        check_endpoint(connect)?;
        let listen = listen.map_or_else(
            || {
                if connect.starts_with("tcp/127.") || connect.starts_with("tcp/localhost:") {
                    "tcp/127.0.0.1:0".to_string()
                } else {
                    "tcp/0.0.0.0:0".to_string()
                }
            },
            str::to_string,
        );
        let session = open(&[listen], &[connect.to_string()], secret)?;
        Ok(Self {
            session,
            run_id: run_id.to_string(),
            timeout,
        })
    }

    /// A session of a process started by hand on another host (`who`: "a robot", "a
    /// trainer"), with the run's secret from [`super::SECRET_ENV`].
    pub fn by_hand(
        who: &str,
        run_id: &str,
        connect: &str,
        listen: Option<&str>,
        timeout: Duration,
    ) -> Result<Self, ZenohError> {
        let secret = Secret::from_env()?.ok_or_else(|| {
            ZenohError::new(
                format!("{who} that joins run {run_id}"),
                format!(
                    "needs the run's secret in {} (the launcher prints it with the join command)",
                    super::SECRET_ENV
                ),
            )
        })?;
        Self::open(run_id, connect, listen, &secret, timeout)
    }

    /// A session of a process the launcher started on this host, with the secret kept in
    /// the run directory.
    pub fn from_run_dir(run_id: &str, connect: &str) -> Result<Self, ZenohError> {
        Self::open(
            run_id,
            connect,
            None,
            &Secret::of_run(run_id)?,
            JOIN_TIMEOUT,
        )
    }

    /// The bytes the world server's queryable `name` answers with, asked until it answers
    /// (the server may still be starting) or the join's timeout passes.
    pub fn fetch(&self, name: &str) -> Result<Vec<u8>, ZenohError> {
        let t0 = Instant::now();
        let k = key(&self.run_id, name);
        while t0.elapsed() < self.timeout {
            let replies = self
                .session
                .get(&k)
                .timeout(Duration::from_secs(2))
                .wait()
                .map_err(|e| ZenohError::new(format!("asking for the run's {name}"), e))?;
            while let Ok(reply) = replies.recv() {
                if let Ok(sample) = reply.result() {
                    return Ok(sample.payload().to_bytes().into_owned());
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(ZenohError::new(
            format!("asking for the run's {name}"),
            format!(
                "no world server of run {} answered within {:?} (is it running, listening on an address this host reaches, and is {} the run's secret?)",
                self.run_id,
                self.timeout,
                super::SECRET_ENV
            ),
        ))
    }

    /// The run's configuration, asked of the world server (processes on another host have
    /// no run directory).
    pub fn fetch_config(&self) -> Result<RunConfig, ZenohError> {
        let bytes = self.fetch(super::CONFIG)?;
        serde_json::from_slice(&bytes)
            .map_err(|e| ZenohError::new("reading the server's run configuration", e))
    }
}

/// Waits until `publisher` reaches a subscriber (`what`, for the error), since Zenoh keeps
/// nothing for subscribers that come later; `t0` starts the [`JOIN_TIMEOUT`].
pub fn wait_matching(
    publisher: &zenoh::pubsub::Publisher<'_>,
    what: &str,
    t0: Instant,
) -> Result<(), ZenohError> {
    while !publisher
        .matching_status()
        .wait()
        .map_err(|e| ZenohError::new("checking who is reachable", e))?
        .matching()
    {
        if t0.elapsed() > JOIN_TIMEOUT {
            return Err(ZenohError::new(
                format!("reaching {what}"),
                format!("not reachable within {JOIN_TIMEOUT:?}"),
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}
