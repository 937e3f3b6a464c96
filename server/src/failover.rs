//! A standby server (issue #18, item 4): a second server, the mapping team's laptop say, that
//! follows the same Zenoh stream with its own log and keeps the same map, and takes over the
//! outputs when the active server goes.
//!
//! Every server subscribes to the observations, statuses and presence, fuses them and writes its
//! own log, whatever its role. Only the *active* one holds the outputs: the objects queryable,
//! the updates and admin-action publishers ([`crate::ingest::Outputs`]), the ROS 2 map and the
//! live Foxglove scene, and it declares the liveliness token `cartomatic/v1/server/active/<name>`.
//! So a Zenoh client never gets two answers to a query, nor the same update twice.
//!
//! - **Start.** A `primary` looks for an active server's token for `probe_ms`; finding none, it
//!   becomes active before it reports ready; finding one (a standby took over while it was
//!   away), it starts as a standby. A `standby` starts as a standby.
//! - **Takeover.** When no active token has been seen for `takeover_ms`, a standby declares its
//!   token and its outputs. The token of a server whose process ends goes at once (its Zenoh
//!   session closes); that of a machine lost with its network goes when Zenoh's lease expires
//!   (`transport.link.tx.lease`, 10 s by default). The queryable and HTTP answer from the new
//!   active server after that plus `takeover_ms` plus the declarations (measured by
//!   `server/tests/it/standby.rs`).
//! - **No hand-back.** A primary that comes back finds the standby active and stays a standby
//!   itself: handing back would gain nothing (both keep the same map) and would make the
//!   outputs move twice. To move them back, stop the active one.
//! - **Two actives** (two servers started at the same instant, or a network split healed):
//!   each sees the other's token; the one whose name sorts last steps down.
//!
//! A standby applies the admin actions the active server publishes (`cartomatic/v1/server/admin`)
//! and refuses its own admin routes (409). It remembers the updates the active server published,
//! so that on taking over it publishes exactly the changes its clients missed.
//!
//! Not followed while standby: the ROS 2 occupancy map (`[ros2.wall_map]`), which comes with the
//! ROS 2 outputs; on taking over, the standby fetches the map from its publisher's cache.

use crate::ingest::ZenohIngest;
use crate::service::Shared;
use cartomatic_proto::keys;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;
use zenoh::sample::SampleKind;

/// A server's role at start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Active at start, unless another server already is.
    #[default]
    Primary,
    /// A standby: active only once no other server is.
    Standby,
}

/// `[failover]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FailoverConfig {
    /// `primary` or `standby`.
    pub role: Role,
    /// This server's name in its token (`[a-z0-9_-]{1,32}`); empty: its Zenoh id.
    pub name: String,
    /// How long a standby waits with no active server before it takes over (ms).
    pub takeover_ms: u64,
    /// How long a server looks for an active server's token at start (ms).
    pub probe_ms: u64,
}

impl Default for FailoverConfig {
    fn default() -> Self {
        Self {
            role: Role::Primary,
            name: String::new(),
            takeover_ms: 500,
            probe_ms: 500,
        }
    }
}

/// What the outputs besides Zenoh's are, as configured.
#[derive(Debug, Clone)]
pub struct OutputsConfig {
    /// `[ros2]`.
    pub ros2: crate::ros2::Ros2Config,
    /// `[foxglove]`.
    pub foxglove: crate::foxglove::FoxgloveConfig,
}

/// The outputs besides Zenoh's that only the active server runs.
#[derive(Default)]
#[allow(missing_debug_implementations)]
pub struct Extras {
    /// The ROS 2 map.
    pub ros2: Option<crate::ros2::Ros2Output>,
    /// The live Foxglove scene.
    pub foxglove: Option<crate::foxglove::FoxgloveLive>,
}

impl Extras {
    fn stop(self) {
        if let Some(r) = self.ros2 {
            r.stop();
        }
        if let Some(f) = self.foxglove {
            f.stop();
        }
    }
}

/// Starts the outputs besides Zenoh's that only the active server runs: the ROS 2 map and the
/// live Foxglove scene, as configured.
async fn start_extras(
    shared: Arc<Shared>,
    session: &zenoh::Session,
    cfg: &OutputsConfig,
) -> Result<Extras, String> {
    let mut extras = Extras::default();
    if cfg.ros2.enabled {
        let out = crate::ros2::start(Arc::clone(&shared), session, &cfg.ros2)
            .await
            .map_err(|e| e.to_string())?;
        tracing::info!(
            namespace = %cfg.ros2.namespace,
            domain = cfg.ros2.domain,
            "publishing the map to ROS 2 (markers, objects)"
        );
        extras.ros2 = Some(out);
    }
    if cfg.foxglove.enabled {
        let started = crate::foxglove::start(shared, &cfg.foxglove).await;
        let live = match started {
            Ok(l) => l,
            Err(e) => {
                // What started already stops: a standby again, with nothing left running.
                extras.stop();
                return Err(e.to_string());
            }
        };
        tracing::info!(
            port = live.port,
            "live scene for Foxglove on ws://{}",
            cfg.foxglove.bind
        );
        extras.foxglove = Some(live);
    }
    Ok(extras)
}

/// What an active server holds.
struct Active {
    _token: zenoh::liveliness::LivelinessToken,
    _outputs: crate::ingest::Outputs,
    extras: Extras,
}

/// The role keeper: holds the outputs while active.
#[allow(missing_debug_implementations)]
pub struct Failover {
    task: tokio::task::JoinHandle<()>,
    state: Arc<tokio::sync::Mutex<Option<Active>>>,
    foxglove_port: Arc<std::sync::Mutex<Option<u16>>>,
}

impl Failover {
    /// The live Foxglove scene's port, while active with `[foxglove]` on.
    pub fn foxglove_port(&self) -> Option<u16> {
        *self
            .foxglove_port
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Gives up the outputs and stops watching.
    pub async fn stop(self) {
        self.task.abort();
        if let Some(a) = self.state.lock().await.take() {
            a.extras.stop();
        }
    }
}

struct Ctx {
    shared: Arc<Shared>,
    ingest: Arc<ZenohIngest>,
    key: String,
    outputs: OutputsConfig,
    state: Arc<tokio::sync::Mutex<Option<Active>>>,
    foxglove_port: Arc<std::sync::Mutex<Option<u16>>>,
}

impl Ctx {
    async fn activate(&self) -> Result<(), String> {
        let mut state = self.state.lock().await;
        if state.is_some() {
            return Ok(());
        }
        let session = &self.ingest.session;
        let token = session
            .liveliness()
            .declare_token(self.key.clone())
            .await
            .map_err(|e| e.to_string())?;
        // Active before the outputs go up: the standby's own subscribers stop mirroring.
        self.shared.set_active(true);
        let outputs = match self.ingest.declare_outputs(&self.shared).await {
            Ok(o) => o,
            Err(e) => {
                self.shared.set_active(false);
                return Err(e.to_string());
            }
        };
        let extras = match start_extras(Arc::clone(&self.shared), session, &self.outputs).await {
            Ok(e) => e,
            Err(e) => {
                // The token and the outputs go with this frame: a standby again.
                self.shared.set_active(false);
                return Err(e);
            }
        };
        *self
            .foxglove_port
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) =
            extras.foxglove.as_ref().map(|f| f.port);
        *state = Some(Active {
            _token: token,
            _outputs: outputs,
            extras,
        });
        Ok(())
    }

    async fn deactivate(&self) {
        if let Some(a) = self.state.lock().await.take() {
            a.extras.stop();
        }
        *self
            .foxglove_port
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = None;
        self.shared.set_active(false);
    }
}

/// Starts the role keeper on `ingest`'s session and returns once the start-up decision is made
/// (a primary that finds no active server is active by then).
pub async fn start(
    shared: Arc<Shared>,
    ingest: Arc<ZenohIngest>,
    cfg: &FailoverConfig,
    outputs: OutputsConfig,
) -> Result<Failover, String> {
    let name = if cfg.name.is_empty() {
        ingest.session.zid().to_string()
    } else {
        cfg.name.clone()
    };
    let key = keys::server_active(&name).map_err(|e| e.to_string())?;
    let (tx, rx) = flume::unbounded::<(String, bool)>();
    let subscriber = ingest
        .session
        .liveliness()
        .declare_subscriber(keys::ALL_SERVER_ACTIVE)
        .history(true)
        .callback(move |sample| {
            if let Some(n) = keys::server_of(sample.key_expr().as_str()) {
                let _ = tx.send((n.to_owned(), sample.kind() == SampleKind::Put));
            }
        })
        .await
        .map_err(|e| e.to_string())?;
    let ctx = Arc::new(Ctx {
        shared: Arc::clone(&shared),
        ingest,
        key,
        outputs,
        state: Arc::new(tokio::sync::Mutex::new(None)),
        foxglove_port: Arc::new(std::sync::Mutex::new(None)),
    });
    shared.set_active(false);
    // The active servers already there: a liveliness query, and whatever the subscriber's
    // history brings, for the whole of `probe_ms`. The query alone is not enough: on a
    // session that has only just opened, its routes to the other servers may not be up yet,
    // and a query with no route ends at once with no answer (a restarted primary then took
    // itself for the only server and briefly answered beside the standby that had taken
    // over, `server/tests/it/standby.rs`).
    let probe_until = tokio::time::Instant::now() + Duration::from_millis(cfg.probe_ms);
    let mut others = BTreeSet::new();
    let replies = ctx
        .ingest
        .session
        .liveliness()
        .get(keys::ALL_SERVER_ACTIVE)
        .timeout(Duration::from_millis(cfg.probe_ms))
        .await
        .map_err(|e| e.to_string())?;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result()
            && let Some(n) = keys::server_of(sample.key_expr().as_str())
        {
            note(&mut others, &name, n.to_owned(), true);
        }
    }
    while others.is_empty()
        && let Ok(Ok((n, present))) = tokio::time::timeout_at(probe_until, rx.recv_async()).await
    {
        note(&mut others, &name, n, present);
    }
    match (cfg.role, others.is_empty()) {
        (Role::Primary, true) => {
            ctx.activate().await?;
            tracing::info!(name = %name, "active server");
        }
        (Role::Primary, false) => tracing::warn!(
            name = %name,
            active = ?others,
            "another server is active: starting as a standby (no hand-back)"
        ),
        (Role::Standby, _) => tracing::info!(name = %name, active = ?others, "standby server"),
    }
    let takeover = Duration::from_millis(cfg.takeover_ms);
    let task = {
        let (ctx, name) = (Arc::clone(&ctx), name.clone());
        tokio::spawn(async move {
            let _subscriber = subscriber;
            let mut others = others;
            loop {
                let active = ctx.state.lock().await.is_some();
                if !active && others.is_empty() {
                    // Nobody active: wait out `takeover`, unless someone shows up.
                    match tokio::time::timeout(takeover, rx.recv_async()).await {
                        Ok(Ok((n, present))) => {
                            note(&mut others, &name, n, present);
                            continue;
                        }
                        Ok(Err(_)) => break,
                        Err(_) => {}
                    }
                    match ctx.activate().await {
                        Ok(()) => {
                            ctx.shared.metrics.takeovers.inc();
                            tracing::warn!(name = %name, "no active server: took over");
                        }
                        Err(e) => {
                            tracing::error!("taking over failed: {e}");
                            tokio::time::sleep(takeover).await;
                        }
                    }
                    continue;
                }
                if active && others.iter().any(|o| o.as_str() < name.as_str()) {
                    tracing::warn!(name = %name, active = ?others, "two active servers: stepping down");
                    ctx.deactivate().await;
                    continue;
                }
                match rx.recv_async().await {
                    Ok((n, present)) => note(&mut others, &name, n, present),
                    Err(_) => break,
                }
            }
        })
    };
    Ok(Failover {
        task,
        state: Arc::clone(&ctx.state),
        foxglove_port: Arc::clone(&ctx.foxglove_port),
    })
}

fn note(others: &mut BTreeSet<String>, me: &str, name: String, present: bool) {
    if name == me {
        return;
    }
    if present {
        others.insert(name);
    } else {
        others.remove(&name);
    }
}
