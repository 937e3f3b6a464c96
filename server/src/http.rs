//! The HTTP API of `design.md` ("HTTP API", v1): the fused object map, robots, the competition
//! report, health, Prometheus metrics, a server-sent event stream of object changes and the
//! admin corrections of the mapping team.
//!
//! Every route is declared once, with `#[utoipa::path]`, and registered through
//! [`utoipa_axum::router::OpenApiRouter`], so [`router`] and [`openapi`] come from the same
//! definitions and the document cannot drift from the routes.
//!
//! Readers lock the world only to copy what they need ([`cartomatic_fusion::world::World::objects`] and
//! friends) and serialise outside the lock; admin actions go through the core thread's queue
//! ([`Input::Admin`]) so they are applied and logged in order with the observations.

use crate::metrics::HttpLabel;
use crate::service::{Input, ObjectEvent, Shared};
use axum::Router;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{
    ConnectInfo, DefaultBodyLimit, FromRequest, FromRequestParts, MatchedPath, Request, State,
};
use axum::http::header::{AUTHORIZATION, CONTENT_LENGTH, CONTENT_TYPE, WWW_AUTHENTICATE};
use axum::http::request::Parts;
use axum::http::{HeaderValue, Method, StatusCode, Uri};
use axum::middleware::Next;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use cartomatic_fusion::records::AdminAction;
use cartomatic_fusion::validate::class_index;
use cartomatic_fusion::world::{AdminError, ObjectFilter, RobotInfo, WorldCounts};
use cartomatic_proto::{CLASSES, FusedObject, ObjectStatus, Observation};
use futures::{Stream, StreamExt};
use serde::{Deserialize, Serialize};
use std::convert::Infallible;
use std::fmt::Write as _;
use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::{Arc, PoisonError};
use std::time::{Duration, Instant};
use subtle::ConstantTimeEq;
use tokio_stream::wrappers::BroadcastStream;
use tokio_stream::wrappers::errors::BroadcastStreamRecvError;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{IntoParams, OpenApi as _, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Environment variable holding the admin token unless configured otherwise.
pub const DEFAULT_ADMIN_TOKEN_ENV: &str = "CARTOMATIC_ADMIN_TOKEN";

/// Interval of the keep-alive comments on `GET /api/v1/events`.
pub const SSE_KEEP_ALIVE: Duration = Duration::from_secs(15);

/// Content type of `GET /metrics` (Prometheus text exposition format).
pub const METRICS_CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// Content type of the CSV report.
pub const CSV_CONTENT_TYPE: &str = "text/csv; charset=utf-8";

/// Name of the bearer security scheme of the admin routes in the OpenAPI document.
pub const SECURITY_SCHEME: &str = "bearer";

/// The `[http]` table of `server.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpConfig {
    /// Listen address (`host:port`).
    pub bind: String,
    /// Largest request body accepted (bytes); larger ones get 413.
    pub body_limit_bytes: usize,
    /// Time limit of a request (ms); slower ones get 408. Not applied to the event stream.
    pub request_timeout_ms: u64,
    /// File holding the admin bearer token (whitespace trimmed).
    pub admin_token_file: Option<PathBuf>,
    /// Environment variable holding the admin bearer token; it wins over the file.
    pub admin_token_env: String,
    /// `nice` level of the threads that answer HTTP (the tokio runtime of `server serve`; the
    /// ingest runs on Zenoh's threads and the core's own), from -20 to 19; 0 (the default)
    /// leaves them as started. Below 0 the API stays responsive while ingest saturates the
    /// CPUs; it needs root or `CAP_SYS_NICE` (else a warning, and the level stays 0).
    pub thread_nice: i32,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:8080".to_owned(),
            body_limit_bytes: 64 * 1024,
            request_timeout_ms: 10_000,
            admin_token_file: None,
            admin_token_env: DEFAULT_ADMIN_TOKEN_ENV.to_owned(),
            thread_nice: 0,
        }
    }
}

impl HttpConfig {
    /// The admin token: from the environment variable `admin_token_env` if it is set, else from
    /// `admin_token_file` if configured, else none (the admin routes then answer 503).
    /// Surrounding whitespace is trimmed; an empty token, an unreadable file or a non-UTF-8
    /// value is an error.
    pub fn load_token(&self) -> Result<Option<String>, String> {
        self.load_token_with(|name| std::env::var_os(name))
    }

    fn load_token_with(
        &self,
        env: impl Fn(&str) -> Option<std::ffi::OsString>,
    ) -> Result<Option<String>, String> {
        let check = |token: &str, from: &str| {
            let token = token.trim();
            if token.is_empty() {
                Err(format!("admin token from {from} is empty"))
            } else {
                Ok(Some(token.to_owned()))
            }
        };
        if !self.admin_token_env.is_empty()
            && let Some(value) = env(&self.admin_token_env)
        {
            let from = format!("environment variable {}", self.admin_token_env);
            let value = value
                .into_string()
                .map_err(|_| format!("admin token from {from} is not UTF-8"))?;
            return check(&value, &from);
        }
        match &self.admin_token_file {
            None => Ok(None),
            Some(path) => {
                let from = format!("file {}", path.display());
                let value = std::fs::read_to_string(path)
                    .map_err(|e| format!("cannot read admin token {from}: {e}"))?;
                check(&value, &from)
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Bodies

/// The body of every error answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: String,
}

/// `GET /api/v1/objects`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectList {
    /// The objects passing the filters, by id.
    pub objects: Vec<FusedObject>,
}

/// `GET /api/v1/objects/{id}`: the object and the observations fused into it last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ObjectDetail {
    /// The object (its fields are inlined).
    #[serde(flatten)]
    pub object: FusedObject,
    /// Its most recent observations, oldest first.
    pub recent_observations: Vec<Observation>,
}

/// `GET /api/v1/robots`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct RobotList {
    /// Robots, by id.
    pub robots: Vec<RobotInfo>,
}

/// One row of the competition report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReportRow {
    /// Object id.
    pub id: String,
    /// Resolved class.
    pub class: String,
    /// Position in `map` (m).
    pub x: f64,
    /// Position in `map` (m).
    pub y: f64,
    /// Position in `map` (m).
    pub z: f64,
    /// Probability of the class (1 when set by hand).
    pub confidence: f64,
}

/// `GET /api/v1/report?format=json`: the resolved objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Report {
    /// Resolved objects, by id.
    pub objects: Vec<ReportRow>,
}

/// Readiness of the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HealthStatus {
    /// Ready: the log has been replayed and live ingest runs.
    Ok,
    /// Still replaying the log.
    Starting,
}

/// `GET /api/v1/health`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Health {
    /// `ok` when ready, `starting` while the log is replayed.
    pub status: HealthStatus,
    /// Ready to serve live data.
    pub ready: bool,
    /// Seconds since the server started.
    pub uptime_s: f64,
    /// Objects in the map.
    pub objects: u64,
    /// Counters of the fusion core.
    pub counts: WorldCounts,
    /// The MCAP log being written, if any.
    pub log_file: Option<String>,
}

/// Body of `PUT /api/v1/admin/objects/{id}/class`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SetClassBody {
    /// One of the ten classes.
    #[schema(example = "red_ball")]
    pub class: String,
}

/// Body of `POST /api/v1/admin/merge`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MergeBody {
    /// The object that stays.
    #[schema(example = "obj-000001")]
    pub keep: String,
    /// The object merged into it (it disappears).
    #[schema(example = "obj-000002")]
    pub absorb: String,
}

/// Data of a `removed` event: an object was merged into another or deleted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct RemovedEvent {
    /// Id of the object gone.
    pub id: String,
}

/// Data of a `lagged` event: the client read too slowly and missed events.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct LaggedEvent {
    /// Events skipped.
    pub missed: u64,
}

/// Query of `GET /api/v1/objects`. Empty values are ignored.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ObjectsQuery {
    /// Only objects of this class (resolved or set by hand).
    #[param(value_type = Option<String>, example = "red_ball")]
    pub class: Option<String>,
    /// Only objects with this status.
    #[param(value_type = Option<ObjectStatus>)]
    pub status: Option<String>,
    /// Only objects at least this confident (0 to 1).
    #[param(value_type = Option<f64>, minimum = 0, maximum = 1)]
    pub min_confidence: Option<String>,
}

/// Format of the competition report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReportFormat {
    /// `{"objects": [...]}`.
    #[default]
    Json,
    /// `id,class,x,y,z,confidence` with a header line.
    Csv,
}

/// Query of `GET /api/v1/report`. An empty value means the default.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ReportQuery {
    /// `json` (default) or `csv`.
    #[param(value_type = Option<ReportFormat>)]
    pub format: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// Errors and extractors

/// An error answer: a status and `{"error": ...}`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ApiError {
    status: StatusCode,
    message: String,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }

    fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut response = (
            self.status,
            Json(ErrorBody {
                error: self.message,
            }),
        )
            .into_response();
        if self.status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"cartomatic\""),
            );
        }
        response
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        Self::new(r.status(), r.body_text())
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        Self::bad_request(r.body_text())
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        Self::new(r.status(), r.body_text())
    }
}

impl From<AdminError> for ApiError {
    fn from(e: AdminError) -> Self {
        let status = match e {
            AdminError::NotFound(_) => StatusCode::NOT_FOUND,
            AdminError::UnknownClass(_) | AdminError::SameObject(_) => StatusCode::BAD_REQUEST,
        };
        Self::new(status, e.to_string())
    }
}

/// `axum::Json` with JSON error answers.
#[derive(FromRequest)]
#[from_request(via(axum::Json), rejection(ApiError))]
struct ApiJson<T>(T);

/// `axum::extract::Query` with JSON error answers (400).
#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
struct ApiQuery<T>(T);

/// `axum::extract::Path` with JSON error answers.
#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
struct ApiPath<T>(T);

/// An authenticated admin request: the bearer token matched.
#[derive(Debug)]
struct Admin {
    /// `token@<peer address>`.
    actor: String,
}

impl FromRequestParts<Arc<Shared>> for Admin {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        shared: &Arc<Shared>,
    ) -> Result<Self, Self::Rejection> {
        let Some(expected) = shared.admin_token.as_deref() else {
            return Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "admin disabled: no token configured",
            ));
        };
        let given = parts
            .headers
            .get(AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, token)| token.trim());
        // Constant time in the token's content (its length is not secret).
        let ok = given.is_some_and(|t| bool::from(t.as_bytes().ct_eq(expected.as_bytes())));
        let peer = parts
            .extensions
            .get::<ConnectInfo<SocketAddr>>()
            .map_or_else(|| "unknown".to_owned(), |c| c.0.to_string());
        if !ok {
            let message = if given.is_some() {
                "invalid bearer token"
            } else {
                "missing bearer token"
            };
            tracing::warn!(%peer, uri = %parts.uri, "admin request refused: {message}");
            return Err(ApiError::new(StatusCode::UNAUTHORIZED, message));
        }
        Ok(Self {
            actor: format!("token@{peer}"),
        })
    }
}

/// The OpenAPI document, serialised once, served by `GET /api/v1/openapi.json`.
#[derive(Debug, Clone)]
struct OpenApiJson(Arc<String>);

/// Ends the event streams when [`serve`] shuts down (else graceful shutdown would wait for
/// them forever).
#[derive(Debug, Clone)]
struct ShutdownSignal(tokio::sync::watch::Receiver<bool>);

// ---------------------------------------------------------------------------------------------
// Handlers

fn nonempty(s: Option<String>) -> Option<String> {
    s.map(|s| s.trim().to_owned()).filter(|s| !s.is_empty())
}

/// Runs `f` on the blocking pool: waiting for the world's lock and serialising a large list
/// must not stall an async worker (other requests, event streams).
async fn off_runtime(
    f: impl FnOnce() -> Result<Response, ApiError> + Send + 'static,
) -> Result<Response, ApiError> {
    tokio::task::spawn_blocking(f).await.unwrap_or_else(|err| {
        tracing::error!(%err, "HTTP worker task failed");
        Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error",
        ))
    })
}

/// `value` as an `application/json` answer.
fn json_bytes(value: &impl Serialize) -> Result<Response, ApiError> {
    let body = serde_json::to_vec(value).map_err(|err| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("cannot encode the answer: {err}"),
        )
    })?;
    Ok((
        [(CONTENT_TYPE, HeaderValue::from_static("application/json"))],
        body,
    )
        .into_response())
}

fn parse_status(s: &str) -> Option<ObjectStatus> {
    ObjectStatus::ALL.into_iter().find(|x| x.as_str() == s)
}

fn parse_filter(q: ObjectsQuery) -> Result<ObjectFilter, ApiError> {
    let class = nonempty(q.class);
    if let Some(c) = &class
        && class_index(c).is_none()
    {
        return Err(ApiError::bad_request(format!(
            "unknown class {c:?}: expected one of {}",
            CLASSES.join(", ")
        )));
    }
    let status = match nonempty(q.status) {
        None => None,
        Some(s) => Some(parse_status(&s).ok_or_else(|| {
            ApiError::bad_request(format!(
                "unknown status {s:?}: expected tentative, ambiguous or resolved"
            ))
        })?),
    };
    let min_confidence = match nonempty(q.min_confidence) {
        None => None,
        Some(s) => match s.parse::<f64>() {
            Ok(v) if (0.0..=1.0).contains(&v) => Some(v),
            _ => {
                return Err(ApiError::bad_request(format!(
                    "min_confidence {s:?}: expected a number from 0 to 1"
                )));
            }
        },
    };
    Ok(ObjectFilter {
        class,
        status,
        min_confidence,
    })
}

/// List the fused objects, optionally filtered.
#[utoipa::path(
    get,
    path = "/api/v1/objects",
    tag = "objects",
    params(ObjectsQuery),
    responses(
        (status = 200, description = "The objects passing the filters, by id", body = ObjectList),
        (status = 400, description = "A filter value is invalid", body = ErrorBody),
    )
)]
async fn list_objects(
    State(shared): State<Arc<Shared>>,
    ApiQuery(q): ApiQuery<ObjectsQuery>,
) -> Result<Response, ApiError> {
    let filter = parse_filter(q)?;
    // The core thread's snapshot (at most 3 ticks old) when it runs: no world lock at all.
    if let Some(snap) = shared.snapshot(crate::service::SNAPSHOT_MAX_AGE) {
        if filter == cartomatic_fusion::world::ObjectFilter::default() {
            return Ok((
                [(CONTENT_TYPE, HeaderValue::from_static("application/json"))],
                axum::body::Bytes::from_owner(snap.json.clone()),
            )
                .into_response());
        }
        return off_runtime(move || {
            let objects: Vec<_> = snap
                .objects
                .iter()
                .filter(|o| filter.matches(o))
                .cloned()
                .collect();
            json_bytes(&ObjectList { objects })
        })
        .await;
    }
    off_runtime(move || {
        // The lock is held only while the list is built; serialisation happens outside it.
        let objects = shared.world().objects(&filter);
        json_bytes(&ObjectList { objects })
    })
    .await
}

/// One object with its recent observations.
#[utoipa::path(
    get,
    path = "/api/v1/objects/{id}",
    tag = "objects",
    params(("id" = String, Path, description = "Object id", example = "obj-000001")),
    responses(
        (status = 200, description = "The object", body = ObjectDetail),
        (status = 404, description = "No such object", body = ErrorBody),
    )
)]
async fn get_object(
    State(shared): State<Arc<Shared>>,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<ObjectDetail>, ApiError> {
    let found = shared.world().object(&id);
    match found {
        Some((object, recent_observations)) => Ok(Json(ObjectDetail {
            object,
            recent_observations,
        })),
        None => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no object {id}"),
        )),
    }
}

/// The robots the server has heard of.
#[utoipa::path(
    get,
    path = "/api/v1/robots",
    tag = "robots",
    responses((status = 200, description = "Robots, by id", body = RobotList))
)]
async fn list_robots(State(shared): State<Arc<Shared>>) -> Json<RobotList> {
    let robots = shared.world().robots();
    Json(RobotList { robots })
}

fn csv_field(out: &mut String, s: &str) {
    if s.contains([',', '"', '\n', '\r']) {
        out.push('"');
        out.push_str(&s.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(s);
    }
}

fn report_csv(rows: &[ReportRow]) -> String {
    let mut out = String::from("id,class,x,y,z,confidence\n");
    for r in rows {
        csv_field(&mut out, &r.id);
        out.push(',');
        csv_field(&mut out, &r.class);
        // Writing to a String cannot fail.
        let _ = writeln!(out, ",{},{},{},{}", r.x, r.y, r.z, r.confidence);
    }
    out
}

/// The competition export: every resolved object with its class and position.
#[utoipa::path(
    get,
    path = "/api/v1/report",
    tag = "objects",
    params(ReportQuery),
    responses(
        (status = 200, description = "Resolved objects, by id", content(
            (Report = "application/json"),
            (String = "text/csv", example = "id,class,x,y,z,confidence\nobj-000001,red_ball,2.31,4.02,0.21,0.98\n"),
        )),
        (status = 400, description = "Unknown format", body = ErrorBody),
    )
)]
async fn report(
    State(shared): State<Arc<Shared>>,
    ApiQuery(q): ApiQuery<ReportQuery>,
) -> Result<Response, ApiError> {
    let format = match nonempty(q.format).as_deref() {
        None | Some("json") => ReportFormat::Json,
        Some("csv") => ReportFormat::Csv,
        Some(other) => {
            return Err(ApiError::bad_request(format!(
                "unknown format {other:?}: expected json or csv"
            )));
        }
    };
    off_runtime(move || {
        let filter = ObjectFilter {
            status: Some(ObjectStatus::Resolved),
            ..ObjectFilter::default()
        };
        let objects = shared.world().objects(&filter);
        let rows: Vec<ReportRow> = objects
            .into_iter()
            .filter_map(|o| {
                Some(ReportRow {
                    class: o.class?,
                    id: o.id,
                    x: o.position[0],
                    y: o.position[1],
                    z: o.position[2],
                    confidence: o.confidence,
                })
            })
            .collect();
        match format {
            ReportFormat::Json => json_bytes(&Report { objects: rows }),
            ReportFormat::Csv => Ok((
                [(CONTENT_TYPE, HeaderValue::from_static(CSV_CONTENT_TYPE))],
                report_csv(&rows),
            )
                .into_response()),
        }
    })
    .await
}

/// Liveness and readiness.
#[utoipa::path(
    get,
    path = "/api/v1/health",
    tag = "operations",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "Starting: the log is still being replayed", body = Health),
    )
)]
async fn health(State(shared): State<Arc<Shared>>) -> (StatusCode, Json<Health>) {
    let (objects, counts) = {
        let world = shared.world();
        (world.len() as u64, world.counts())
    };
    let log_file = shared
        .log_path
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .as_ref()
        .map(|p| p.display().to_string());
    let ready = shared.is_ready();
    let body = Health {
        status: if ready {
            HealthStatus::Ok
        } else {
            HealthStatus::Starting
        },
        ready,
        uptime_s: shared.started.elapsed().as_secs_f64(),
        objects,
        counts,
        log_file,
    };
    let status = if ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, Json(body))
}

/// The floor plan the map page draws: the arena bounds and the walls, if known.
#[utoipa::path(
    get,
    path = "/api/v1/floorplan",
    tag = "objects",
    responses((status = 200, description = "Arena bounds and walls (m, `map`)", body = cartomatic_fusion::floorplan::FloorPlan))
)]
async fn floorplan(
    State(shared): State<Arc<Shared>>,
) -> Json<cartomatic_fusion::floorplan::FloorPlan> {
    Json(
        shared
            .floorplan
            .read()
            .unwrap_or_else(PoisonError::into_inner)
            .clone(),
    )
}

/// The live map page and its assets, embedded in the binary (no build step).
const PAGE_HTML: &str = include_str!("web/index.html");
const PAGE_JS: &str = include_str!("web/app.js");
const PAGE_CSS: &str = include_str!("web/style.css");

fn page_asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (
                axum::http::header::CACHE_CONTROL,
                HeaderValue::from_static("no-cache"),
            ),
        ],
        body,
    )
        .into_response()
}

/// The map page's routes (`/`, `/app.js`, `/style.css`): not part of the API document.
fn page_routes() -> Router<Arc<Shared>> {
    Router::new()
        .route(
            "/",
            axum::routing::get(|| async { page_asset("text/html; charset=utf-8", PAGE_HTML) }),
        )
        .route(
            "/app.js",
            axum::routing::get(|| async { page_asset("text/javascript; charset=utf-8", PAGE_JS) }),
        )
        .route(
            "/style.css",
            axum::routing::get(|| async { page_asset("text/css; charset=utf-8", PAGE_CSS) }),
        )
}

/// This document.
#[utoipa::path(
    get,
    path = "/api/v1/openapi.json",
    tag = "operations",
    responses((status = 200, description = "The OpenAPI 3.1 document of this API", body = Object))
)]
async fn openapi_json(Extension(doc): Extension<OpenApiJson>) -> Response {
    (
        [(CONTENT_TYPE, HeaderValue::from_static("application/json"))],
        doc.0.as_str().to_owned(),
    )
        .into_response()
}

/// Prometheus metrics.
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses((status = 200, description = "Prometheus text exposition format", body = String,
        content_type = "text/plain; version=0.0.4; charset=utf-8"))
)]
async fn metrics(State(shared): State<Arc<Shared>>) -> Response {
    // The core's tick sets the track gauges from the list it builds; only without a current
    // snapshot are they counted here (`World::counts` builds every object under the world
    // lock, which a scrape every 50 ms made 1.5 % of the load benchmark and a wait for the
    // core thread).
    if shared.snapshot(crate::service::SNAPSHOT_MAX_AGE).is_none() {
        let counts = shared.world().counts();
        shared
            .metrics
            .set_tracks(counts.tentative, counts.ambiguous, counts.resolved);
    }
    (
        [(CONTENT_TYPE, HeaderValue::from_static(METRICS_CONTENT_TYPE))],
        shared.metrics.encode(),
    )
        .into_response()
}

fn sse_event(item: Result<Arc<ObjectEvent>, BroadcastStreamRecvError>) -> Option<Event> {
    let event = match item {
        Ok(e) => match e.as_ref() {
            ObjectEvent::Updated(json) => Ok(Event::default()
                .event("object")
                .data(String::from_utf8_lossy(json))),
            ObjectEvent::Removed(id) => Event::default()
                .event("removed")
                .json_data(RemovedEvent { id: id.clone() }),
        },
        Err(BroadcastStreamRecvError::Lagged(missed)) => Event::default()
            .event("lagged")
            .json_data(LaggedEvent { missed }),
    };
    match event {
        Ok(e) => Some(e),
        Err(err) => {
            tracing::warn!(%err, "cannot encode an object event");
            None
        }
    }
}

/// Object changes as server-sent events.
///
/// Event `object`: a created or updated object (`FusedObject` JSON). Event `removed`: an object
/// merged into another or deleted (`RemovedEvent`). Event `lagged`: the client read too slowly
/// and missed events (`LaggedEvent`); the stream continues. A comment is sent every 15 s to keep
/// the connection alive.
#[utoipa::path(
    get,
    path = "/api/v1/events",
    tag = "objects",
    responses((status = 200, description = "An endless `text/event-stream`", body = String,
        content_type = "text/event-stream"))
)]
async fn events(
    State(shared): State<Arc<Shared>>,
    stop: Option<Extension<ShutdownSignal>>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = shared.events.subscribe();
    let stop: Pin<Box<dyn Future<Output = ()> + Send>> = match stop {
        Some(Extension(ShutdownSignal(mut rx))) => Box::pin(async move {
            // An error means the server is gone: stop too.
            let _ = rx.wait_for(|stopping| *stopping).await;
        }),
        None => Box::pin(futures::future::pending()),
    };
    let stream = BroadcastStream::new(rx)
        .filter_map(|item| std::future::ready(sse_event(item).map(Ok)))
        .take_until(stop);
    Sse::new(stream).keep_alive(KeepAlive::new().interval(SSE_KEEP_ALIVE))
}

/// Sends an admin action to the core thread and waits for its answer.
async fn apply_admin(
    shared: &Shared,
    admin: Admin,
    action: AdminAction,
) -> Result<Option<FusedObject>, ApiError> {
    let unavailable = || ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "core is not running");
    let (reply, answer) = tokio::sync::oneshot::channel();
    let input = Input::Admin {
        action: action.clone(),
        actor: admin.actor.clone(),
        reply,
    };
    if shared.input.send_async(input).await.is_err() {
        tracing::warn!(actor = %admin.actor, ?action, "admin action refused: core stopped");
        return Err(unavailable());
    }
    match answer.await {
        Err(_) => {
            tracing::warn!(actor = %admin.actor, ?action, "admin action lost: core stopped");
            Err(unavailable())
        }
        Ok(Err(e)) => {
            tracing::info!(actor = %admin.actor, ?action, error = %e, "admin action refused");
            Err(e.into())
        }
        Ok(Ok(object)) => {
            tracing::info!(actor = %admin.actor, ?action, "admin action applied");
            Ok(object)
        }
    }
}

fn missing_object() -> ApiError {
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "the core applied the action but returned no object",
    )
}

/// Set an object's class by hand: it becomes `resolved` with confidence 1.
#[utoipa::path(
    put,
    path = "/api/v1/admin/objects/{id}/class",
    tag = "admin",
    params(("id" = String, Path, description = "Object id", example = "obj-000001")),
    request_body = SetClassBody,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "The updated object", body = FusedObject),
        (status = 400, description = "Unknown class or malformed body", body = ErrorBody),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "No such object", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Body is not `application/json`", body = ErrorBody),
        (status = 422, description = "Body does not match the schema", body = ErrorBody),
        (status = 503, description = "Admin disabled (no token configured) or core stopped", body = ErrorBody),
    )
)]
async fn set_class(
    State(shared): State<Arc<Shared>>,
    admin: Admin,
    ApiPath(id): ApiPath<String>,
    ApiJson(body): ApiJson<SetClassBody>,
) -> Result<Json<FusedObject>, ApiError> {
    let action = AdminAction::SetClass {
        object_id: id,
        class: body.class,
    };
    apply_admin(&shared, admin, action)
        .await?
        .map(Json)
        .ok_or_else(missing_object)
}

/// Merge one object into another.
#[utoipa::path(
    post,
    path = "/api/v1/admin/merge",
    tag = "admin",
    request_body = MergeBody,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "The merged object", body = FusedObject),
        (status = 400, description = "Same object twice or malformed body", body = ErrorBody),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "No such object", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Body is not `application/json`", body = ErrorBody),
        (status = 422, description = "Body does not match the schema", body = ErrorBody),
        (status = 503, description = "Admin disabled (no token configured) or core stopped", body = ErrorBody),
    )
)]
async fn merge(
    State(shared): State<Arc<Shared>>,
    admin: Admin,
    ApiJson(body): ApiJson<MergeBody>,
) -> Result<Json<FusedObject>, ApiError> {
    let action = AdminAction::Merge {
        keep: body.keep,
        absorb: body.absorb,
    };
    apply_admin(&shared, admin, action)
        .await?
        .map(Json)
        .ok_or_else(missing_object)
}

/// Remove an object from the map.
#[utoipa::path(
    delete,
    path = "/api/v1/admin/objects/{id}",
    tag = "admin",
    params(("id" = String, Path, description = "Object id", example = "obj-000001")),
    security(("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "No such object", body = ErrorBody),
        (status = 503, description = "Admin disabled (no token configured) or core stopped", body = ErrorBody),
    )
)]
async fn delete_object(
    State(shared): State<Arc<Shared>>,
    admin: Admin,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    apply_admin(&shared, admin, AdminAction::Delete { object_id: id }).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn no_route(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route {method} {}", uri.path()),
    )
}

async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("method {method} not allowed on {}", uri.path()),
    )
}

// ---------------------------------------------------------------------------------------------
// Middleware

/// Records `cartomatic_http_request_duration_seconds` by route template, method and status.
async fn record_latency(
    State(shared): State<Arc<Shared>>,
    matched: Option<MatchedPath>,
    req: Request,
    next: Next,
) -> Response {
    let route = matched.map_or_else(|| "unmatched".to_owned(), |m| m.as_str().to_owned());
    // Bounded label values: an unusual method is `other`.
    let method = match *req.method() {
        Method::GET => "GET",
        Method::HEAD => "HEAD",
        Method::POST => "POST",
        Method::PUT => "PUT",
        Method::DELETE => "DELETE",
        Method::PATCH => "PATCH",
        Method::OPTIONS => "OPTIONS",
        _ => "other",
    };
    let start = Instant::now();
    let response = next.run(req).await;
    shared
        .metrics
        .http_latency
        .get_or_create(&HttpLabel {
            route,
            method: method.to_owned(),
            code: response.status().as_u16().to_string(),
        })
        .observe(start.elapsed().as_secs_f64());
    response
}

/// Answers 413 to a request whose declared length exceeds the limit (chunked bodies are cut
/// by [`DefaultBodyLimit`] in the JSON extractor, which then answers 413 too).
async fn limit_body(State(limit): State<usize>, req: Request, next: Next) -> Response {
    let declared = req
        .headers()
        .get(CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("request body larger than {limit} bytes"),
        )
        .into_response();
    }
    next.run(req).await
}

/// Answers 408 when the handler takes longer than the limit.
async fn time_limit(State(limit): State<Duration>, req: Request, next: Next) -> Response {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(response) => response,
        Err(_) => ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            format!("request took longer than {} ms", limit.as_millis()),
        )
        .into_response(),
    }
}

// ---------------------------------------------------------------------------------------------
// Assembly

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "Cartomatic fusion server",
        description = "The fused object map of the Cartomatic robots (design.md, \"HTTP API\", v1)."
    ),
    modifiers(&BearerScheme),
    components(schemas(AdminAction, ReportFormat, RemovedEvent, LaggedEvent)),
    tags(
        (name = "objects", description = "The fused object map"),
        (name = "robots", description = "Robots and their status"),
        (name = "admin", description = "Hand corrections (bearer token)"),
        (name = "operations", description = "Health, metrics and this document"),
    )
)]
struct ApiDoc;

struct BearerScheme;

impl utoipa::Modify for BearerScheme {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            SECURITY_SCHEME,
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "The admin token (`[http] admin_token_file` or `CARTOMATIC_ADMIN_TOKEN`)",
                    ))
                    .build(),
            ),
        );
    }
}

/// Every route, with its OpenAPI operation. The timeout applies to all but the event stream.
fn routes(request_timeout: Duration) -> OpenApiRouter<Arc<Shared>> {
    let timed = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(list_objects))
        .routes(routes!(get_object))
        .routes(routes!(list_robots))
        .routes(routes!(report))
        .routes(routes!(health))
        .routes(routes!(floorplan))
        .routes(routes!(openapi_json))
        .routes(routes!(metrics))
        .routes(routes!(set_class))
        .routes(routes!(merge))
        .routes(routes!(delete_object))
        .layer(axum::middleware::from_fn_with_state(
            request_timeout,
            time_limit,
        ));
    let streaming = OpenApiRouter::new().routes(routes!(events));
    timed.merge(streaming)
}

/// The OpenAPI 3.1 document of the API, generated from the route definitions of [`router`].
pub fn openapi() -> utoipa::openapi::OpenApi {
    routes(Duration::ZERO).split_for_parts().1
}

/// The whole HTTP application: every route and the middleware (request body limit, request
/// timeout except on the event stream, latency metric, tracing, JSON 404/405 answers).
pub fn router(shared: Arc<Shared>, cfg: &HttpConfig) -> Router {
    let (api, doc) = routes(Duration::from_millis(cfg.request_timeout_ms)).split_for_parts();
    let doc = match doc.to_json() {
        Ok(json) => json,
        Err(err) => {
            tracing::error!(%err, "cannot serialise the OpenAPI document");
            "{}".to_owned()
        }
    };
    api.merge(page_routes())
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(no_route)
        .layer(DefaultBodyLimit::max(cfg.body_limit_bytes))
        .layer(axum::middleware::from_fn_with_state(
            cfg.body_limit_bytes,
            limit_body,
        ))
        .layer(axum::middleware::from_fn_with_state(
            shared.clone(),
            record_latency,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .layer(Extension(OpenApiJson(Arc::new(doc))))
        .with_state(shared)
}

/// Serves `app` on `listener` until `shutdown` completes, then finishes the requests in
/// flight (event streams end at once). Handlers see the peer address
/// ([`ConnectInfo<SocketAddr>`]).
pub async fn serve(
    listener: tokio::net::TcpListener,
    app: Router,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let app = app.layer(Extension(ShutdownSignal(stop_rx)));
    let signal = async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    };
    axum::serve(
        listener,
        app.into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(signal)
    .await
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use std::ffi::OsString;

    #[test]
    fn token_from_env_wins_and_is_trimmed() {
        let dir =
            std::env::temp_dir().join(format!("cartomatic-http-token-{}", std::process::id()));
        std::fs::write(&dir, "from-file\n").unwrap();
        let cfg = HttpConfig {
            admin_token_file: Some(dir.clone()),
            admin_token_env: "X".into(),
            ..HttpConfig::default()
        };
        fn env(v: Option<&'static str>) -> impl Fn(&str) -> Option<OsString> {
            move |_| v.map(OsString::from)
        }
        assert_eq!(
            cfg.load_token_with(env(Some("  env-token \n"))),
            Ok(Some("env-token".into()))
        );
        assert_eq!(cfg.load_token_with(env(None)), Ok(Some("from-file".into())));
        assert!(cfg.load_token_with(env(Some("  "))).is_err());
        std::fs::remove_file(&dir).unwrap();
        assert!(cfg.load_token_with(env(None)).is_err());
        let none = HttpConfig::default();
        assert_eq!(none.load_token_with(env(None)), Ok(None));
    }

    #[test]
    fn csv_quotes_when_needed() {
        let rows = vec![ReportRow {
            id: "a,\"b".into(),
            class: "fan".into(),
            x: 1.0,
            y: -2.5,
            z: 0.0,
            confidence: 0.5,
        }];
        assert_eq!(
            report_csv(&rows),
            "id,class,x,y,z,confidence\n\"a,\"\"b\",fan,1,-2.5,0,0.5\n"
        );
    }
}
