//! Cartomatic's Zenoh glue, shared by the agent, the server and the tools: how to reach the
//! Zenoh network ([`ZenohArgs`]: a Zenoh JSON5 configuration file and flags over it), the clock
//! every message is stamped with ([`now_ns`]), the advanced publisher/subscriber settings of the
//! observation stream ([`presets`]), and loopback helpers for tests and local runs
//! ([`loopback`]).
//!
//! The only crate besides the agent's node and the server's runtime that links Zenoh; the pure
//! crates (perception, classify, sim, fusion, proto) never do, and CI checks it
//! (`tests/tests/it/layout.rs`).

use std::path::PathBuf;
use zenoh::Wait;

/// Errors of opening a Zenoh session.
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// The configuration file could not be read or is not a valid Zenoh configuration.
    #[error("zenoh configuration file {path}: {message}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// What Zenoh said.
        message: String,
    },
    /// A flag's value was refused by Zenoh for its configuration key.
    #[error("zenoh configuration {key} = {value}: {message}")]
    ConfigKey {
        /// The configuration key (`connect/endpoints`, `mode`, ...).
        key: String,
        /// The value given.
        value: String,
        /// What Zenoh said.
        message: String,
    },
    /// The session could not be opened (no endpoint to listen on, a bad certificate, ...).
    #[error("zenoh: opening the session: {0}")]
    Open(String),
}

/// How to reach the Zenoh network: a standard Zenoh JSON5 configuration file, and/or flags that
/// override it. Shared by the agent, the server and the load tools.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// A Zenoh configuration file (JSON5, Zenoh's own format); the flags below override it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh mode: peer, client or router.
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// Keep multicast scouting on (off unless a configuration file turns it on: on many
    /// networks, and on this project's machines, it finds nothing and explicit endpoints are
    /// used).
    #[arg(long)]
    pub multicast_scouting: bool,
}

impl ZenohArgs {
    /// Peer mode, multicast scouting off, these endpoints.
    pub fn endpoints(listen: &[String], connect: &[String]) -> Self {
        Self {
            listen: listen.to_vec(),
            connect: connect.to_vec(),
            ..Self::default()
        }
    }

    /// The Zenoh configuration these arguments describe.
    pub fn config(&self) -> Result<zenoh::Config, ZenohError> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| ZenohError::ConfigFile {
                path: path.clone(),
                message: e.to_string(),
            })?,
            None => {
                let mut c = zenoh::Config::default();
                set(
                    &mut c,
                    "scouting/multicast/enabled",
                    serde_json::json!(false),
                )?;
                c
            }
        };
        if let Some(mode) = &self.mode {
            set(&mut config, "mode", serde_json::json!(mode))?;
        }
        if !self.connect.is_empty() {
            set(
                &mut config,
                "connect/endpoints",
                serde_json::json!(self.connect),
            )?;
        }
        if !self.listen.is_empty() {
            set(
                &mut config,
                "listen/endpoints",
                serde_json::json!(self.listen),
            )?;
        }
        if self.multicast_scouting {
            set(
                &mut config,
                "scouting/multicast/enabled",
                serde_json::json!(true),
            )?;
        }
        Ok(config)
    }

    /// Opens a session.
    pub fn open(&self) -> Result<zenoh::Session, ZenohError> {
        zenoh::open(self.config()?)
            .wait()
            .map_err(|e| ZenohError::Open(e.to_string()))
    }
}

/// Sets `key` of `config` to `value` (JSON5), naming the key in the error.
pub fn set(
    config: &mut zenoh::Config,
    key: &str,
    value: serde_json::Value,
) -> Result<(), ZenohError> {
    config
        .insert_json5(key, &value.to_string())
        .map_err(|e| ZenohError::ConfigKey {
            key: key.to_owned(),
            value: value.to_string(),
            message: e.to_string(),
        })
}

/// Nanoseconds since the Unix epoch (0 for a clock before 1970): the stamp of every message
/// and log entry.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The advanced publisher and subscriber settings of the observation stream (zenoh-ext), in one
/// place so that the agent, the server and the load tools cannot drift apart.
pub mod logging;

pub mod presets {
    use std::time::Duration;
    use zenoh_ext::{CacheConfig, HistoryConfig, MissDetectionConfig, RecoveryConfig};

    /// Heartbeat period of the observation publishers: a subscriber learns of a lost last
    /// sample within about this long.
    pub const HEARTBEAT: Duration = Duration::from_millis(500);

    /// The publisher's cache: the last `max_samples` observations (at least one), which a
    /// late or restarted subscriber fetches.
    pub fn cache(max_samples: usize) -> CacheConfig {
        CacheConfig::default().max_samples(max_samples.max(1))
    }

    /// Sample-miss detection with heartbeats of [`HEARTBEAT`].
    pub fn miss_detection() -> MissDetectionConfig {
        MissDetectionConfig::default().heartbeat(HEARTBEAT)
    }

    /// The subscriber's history: every matching publisher's cache, including publishers that
    /// appear after the subscriber.
    pub fn history() -> HistoryConfig {
        HistoryConfig::default().detect_late_publishers()
    }

    /// Recovery of missed samples, driven by the publishers' heartbeats.
    pub fn recovery() -> RecoveryConfig {
        RecoveryConfig::default().heartbeat()
    }
}

/// Loopback helpers for tests, benchmarks and the demo: free ports and sessions that have
/// found each other (messages put before that are lost).
pub mod loopback {
    use super::{ZenohArgs, ZenohError};
    use std::time::{Duration, Instant};
    use zenoh::Wait;

    /// A free TCP port on 127.0.0.1 (bound, then released).
    pub fn free_port() -> std::io::Result<u16> {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
    }

    /// A free TCP endpoint on loopback, as a Zenoh locator.
    pub fn endpoint() -> std::io::Result<String> {
        free_port().map(|p| format!("tcp/127.0.0.1:{p}"))
    }

    /// Waits up to `timeout` until `session` has a peer or a router; true if it has.
    pub fn wait_connected(session: &zenoh::Session, timeout: Duration) -> bool {
        let t = Instant::now();
        loop {
            let info = session.info();
            if info.peers_zid().wait().next().is_some()
                || info.routers_zid().wait().next().is_some()
            {
                return true;
            }
            if t.elapsed() >= timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A listening session and a session connected to it, both on loopback, connected.
    pub fn connected_pair() -> Result<(zenoh::Session, zenoh::Session), ZenohError> {
        let endpoint = endpoint().map_err(|e| ZenohError::Open(format!("no free port: {e}")))?;
        let listener = ZenohArgs::endpoints(std::slice::from_ref(&endpoint), &[]).open()?;
        let connector = ZenohArgs::endpoints(&[], &[endpoint]).open()?;
        if !wait_connected(&connector, Duration::from_secs(15))
            || !wait_connected(&listener, Duration::from_secs(15))
        {
            return Err(ZenohError::Open("loopback sessions did not connect".into()));
        }
        Ok((listener, connector))
    }
}
