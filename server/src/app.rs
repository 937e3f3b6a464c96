//! The whole server, started in-process: replay, core thread, HTTP and Zenoh. Used by the
//! `server serve` command, the tests and the demo, so they all run the same code.

use crate::config::ServerConfig;
use crate::core::{self, CoreReport};
use crate::ingest::{self, ZenohIngest};
use crate::log::LogWriter;
use crate::replay::{ReplayReport, replay_dir};
use crate::service::{Input, Shared};
use cartomatic_fusion::world::World;
use std::net::SocketAddr;

use std::sync::Arc;

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// Configuration or model problem.
    #[error("configuration: {0}")]
    Config(String),
    /// The log folder could not be replayed or written.
    #[error("log: {0}")]
    Log(#[from] crate::log::LogError),
    /// The HTTP address could not be bound.
    #[error("HTTP bind {addr}: {source}")]
    Bind {
        /// Address.
        addr: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Zenoh could not start.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A thread could not start.
    #[error("thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// What to start.
#[derive(Debug)]
pub struct ServeOptions {
    /// `server.toml`.
    pub config: ServerConfig,
    /// Zenoh configuration (listen/connect endpoints).
    pub zenoh: zenoh::Config,
    /// Rebuild the state from the log folder first.
    pub replay: bool,
    /// Write a log (off only for tests and benchmarks that want to measure without it).
    pub log: bool,
    /// Walls for the map page, overriding `[arena].floorplan_file` (the demo's arena).
    pub walls: Option<Vec<cartomatic_fusion::floorplan::Wall>>,
}

/// A running server.
#[allow(missing_debug_implementations)]
pub struct Running {
    /// Shared state (world, metrics, events).
    pub shared: Arc<Shared>,
    /// The HTTP address actually bound.
    pub http_addr: SocketAddr,
    /// What the start-up replay found.
    pub replayed: ReplayReport,
    zenoh: Arc<ZenohIngest>,
    failover: crate::failover::Failover,
    core: std::thread::JoinHandle<CoreReport>,
    http: tokio::task::JoinHandle<std::io::Result<()>>,
    stop_http: tokio::sync::oneshot::Sender<()>,
}

impl Running {
    /// The port of the live Foxglove scene, when `[foxglove]` is on and this server active.
    pub fn foxglove_port(&self) -> Option<u16> {
        self.failover.foxglove_port()
    }

    /// The Zenoh session (for its id and peers).
    pub fn session(&self) -> &zenoh::Session {
        &self.zenoh.session
    }

    /// Puts the look requests of the world as it is now (not of its latest snapshot) on
    /// `cartomatic/v1/server/look_requests`, as the periodic output does (`[look] period_s`),
    /// if this server is the active one; what it put. For a caller that drives time itself:
    /// the demo's lockstep runs.
    pub async fn publish_look_requests(
        &self,
    ) -> Result<Option<cartomatic_proto::LookRequests>, crate::ingest::IngestError> {
        if !self.shared.is_active() {
            return Ok(None);
        }
        let s = Arc::clone(&self.shared);
        let body = tokio::task::spawn_blocking(move || s.look_requests_now(&s.look_config()))
            .await
            .map_err(|e| crate::ingest::IngestError::Zenoh(format!("look requests: {e}")))?;
        let json = serde_json::to_vec(&body)
            .map_err(|e| crate::ingest::IngestError::Zenoh(e.to_string()))?;
        self.session()
            .put(cartomatic_proto::keys::SERVER_LOOK_REQUESTS, json)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .await
            .map_err(|e| crate::ingest::IngestError::Zenoh(format!("look requests: {e}")))?;
        Ok(Some(body))
    }

    /// Fetches a publication cache again (what the server does by itself when Zenoh reports
    /// a miss or the loss audit finds a shortfall); returns how many observations it fed.
    pub async fn refetch_cache(
        &self,
        what: &crate::service::Refetch,
    ) -> Result<u64, crate::ingest::IngestError> {
        self.zenoh.refetch_cache(&self.shared, what).await
    }

    /// Stops Zenoh, drains the queue into the log, finishes it and stops HTTP.
    pub async fn shutdown(self) -> CoreReport {
        self.failover.stop().await;
        self.zenoh.close().await;
        let _ = self.shared.input.send_async(Input::Shutdown).await;
        let core = self.core;
        let report = tokio::task::spawn_blocking(move || core.join())
            .await
            .ok()
            .and_then(Result::ok)
            .unwrap_or_default();
        let _ = self.stop_http.send(());
        let _ = self.http.await;
        report
    }
}

/// The world of a server with this configuration: its model files read, its class list
/// resolved from them ([`ServerConfig::class_list`]), their calibration tables loaded. The same
/// for the live server and `server replay`, so that a replay builds the same objects.
pub fn world_of(cfg: &ServerConfig) -> Result<World, StartError> {
    let models = cfg.load_models().map_err(StartError::Config)?;
    let classes = cfg.class_list(&models).map_err(StartError::Config)?;
    let mut world = World::new(cfg.core(&classes));
    world.set_grid_params(cfg.ros2.wall_map.params());
    for (model, path) in models.iter().zip(&cfg.fusion.models) {
        world
            .add_model(model)
            .map_err(|e| StartError::Config(format!("{}: {e}", path.display())))?;
        tracing::info!(
            "calibration of {} loaded from {}",
            model.model_id,
            path.display()
        );
    }
    tracing::info!("classes: {}", classes.names().join(", "));
    Ok(world)
}

/// Starts the server: binds HTTP (answering `starting` at once), replays the log folder,
/// opens a new log file, starts the core thread, then Zenoh, then reports ready.
pub async fn start(opts: ServeOptions) -> Result<Running, StartError> {
    let cfg = opts.config;
    cfg.validate()
        .map_err(|e| StartError::Config(e.to_string()))?;
    let token = cfg.http.load_token().map_err(StartError::Config)?;
    if token.is_none() {
        tracing::warn!(
            "no admin token ({} unset, no [http].admin_token_file): admin routes disabled",
            cfg.http.admin_token_env
        );
    }
    let mut world = world_of(&cfg)?;
    let classes = std::sync::Arc::clone(world.classes());
    let mut plan = cartomatic_fusion::floorplan::FloorPlan::bounds(&cfg.arena);
    plan.walls = match (opts.walls, &cfg.arena.floorplan_file) {
        (Some(walls), _) => walls,
        (None, Some(path)) => {
            cartomatic_fusion::floorplan::FloorPlan::load_walls(path).map_err(StartError::Config)?
        }
        (None, None) => Vec::new(),
    };
    // Before the replay, so that it refuses the same wall pieces as the live ingest.
    world.set_walls(plan.walls.clone());
    world.set_coverage(plan.arena, cfg.look.explore.clone());
    let (shared, rx) = Shared::new(world, token);
    shared.admission.configure(cfg.admission());
    shared.set_look_config(cfg.look.clone());
    *shared
        .floorplan
        .write()
        .unwrap_or_else(std::sync::PoisonError::into_inner) = plan;

    let listener = tokio::net::TcpListener::bind(&cfg.http.bind)
        .await
        .map_err(|source| StartError::Bind {
            addr: cfg.http.bind.clone(),
            source,
        })?;
    let http_addr = listener.local_addr()?;
    let app = crate::http::router(Arc::clone(&shared), &cfg.http);
    let (stop_http, stopped) = tokio::sync::oneshot::channel::<()>();
    let listener = crate::http::CappedListener::new(listener, cfg.http.max_connections);
    let http = tokio::spawn(crate::http::serve(listener, app, async move {
        let _ = stopped.await;
    }));
    tracing::info!("HTTP on http://{http_addr}");

    let replayed = if opts.replay {
        // Replayed away from the lock, so that `/health` and the other routes answer (not
        // ready) during a long replay (issue #16, scenario 8); the world goes back once built.
        let placeholder = World::new(shared.world().config().clone());
        let mut world = std::mem::replace(&mut *shared.world(), placeholder);
        let dir = cfg.log.dir.clone();
        let (world, replayed) = tokio::task::spawn_blocking(move || {
            let r = replay_dir(&mut world, &dir);
            (world, r)
        })
        .await
        .map_err(|e| StartError::Config(format!("replay task: {e}")))?;
        *shared.world() = world;
        replayed?
    } else {
        ReplayReport::default()
    };
    for u in &replayed.unreadable {
        shared.metrics.log_files_unreadable.inc();
        let what = match &u.moved_to {
            Some(to) => format!("{}; moved to {}", u.error, to.display()),
            None => u.error.clone(),
        };
        shared.set_problem(
            &format!("unreadable_log_file {}", u.path.display()),
            Some(what),
        );
    }
    if !replayed.files.is_empty() {
        tracing::info!(
            "replayed {} files: {} observations, {} admin actions, {} objects ({} truncated files)",
            replayed.files.len(),
            replayed.observations,
            replayed.admin_actions,
            shared.world().len(),
            replayed.truncated.len()
        );
    }
    let log = if opts.log {
        Some(LogWriter::create(&cfg.log)?)
    } else {
        None
    };
    if let Some(l) = &log {
        tracing::info!("logging to {}", l.path().display());
    }
    let core = core::spawn(Arc::clone(&shared), rx, log, cfg.core_options(&classes))?;
    let session = zenoh::open(opts.zenoh)
        .await
        .map_err(|e| StartError::Zenoh(e.to_string()))?;
    let resync = std::time::Duration::from_secs(cfg.ingest.resync_window_s);
    let zenoh = ingest::start(Arc::clone(&shared), session, cfg.limits(&classes), resync)
        .await
        .map_err(|e| StartError::Zenoh(e.to_string()))?;
    let zenoh = Arc::new(zenoh);
    let outputs = crate::failover::OutputsConfig {
        ros2: cfg.ros2.clone(),
        foxglove: cfg.foxglove.clone(),
    };
    let failover = crate::failover::start(
        Arc::clone(&shared),
        Arc::clone(&zenoh),
        &cfg.failover,
        outputs,
    )
    .await
    .map_err(StartError::Zenoh)?;
    shared.set_ready(true);
    tracing::info!("ready: zenoh session {}", zenoh.session.zid());
    Ok(Running {
        shared,
        http_addr,
        replayed,
        zenoh,
        failover,
        core,
        http,
        stop_http,
    })
}

/// Resolves at Ctrl-C or, on Unix, SIGTERM (systemd's stop).
pub async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(t) => t,
                Err(_) => {
                    let _ = ctrl_c.await;
                    return;
                }
            };
        tokio::select! {
            _ = ctrl_c => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
}
