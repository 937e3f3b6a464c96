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
use cartomatic_fusion::classes::ClassList;
use cartomatic_fusion::records::AdminAction;
use cartomatic_fusion::world::{AdminError, ObjectFilter, RobotInfo, WorldCounts};
use cartomatic_proto::{FusedObject, ObjectStatus, Observation};
use futures::{Stream, StreamExt};
use serde::{Deserialize, Serialize};
use std::convert::Infallible;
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

mod admin;
mod bodies;
mod config;
mod errors;
mod events;
mod geojson;
mod limits;
mod middleware;
mod objects;
mod openapi;
mod operations;
mod page;
mod report;
mod robots;
mod router;

pub use admin::*;
pub use bodies::*;
pub use config::*;
use errors::*;
pub use events::*;
pub use geojson::*;
use limits::*;
pub use limits::{CappedListener, CappedStream, PeerAddr};
use middleware::*;
pub use objects::*;
use openapi::*;
pub use operations::*;
use page::*;
pub use report::*;
pub use robots::*;
pub use router::*;

/// Environment variable holding the admin token unless configured otherwise.
pub const DEFAULT_ADMIN_TOKEN_ENV: &str = "CARTOMATIC_ADMIN_TOKEN";

/// Interval of the keep-alive comments on `GET /api/v1/events`.
pub const SSE_KEEP_ALIVE: Duration = Duration::from_secs(15);

/// Content type of `GET /metrics`: what prometheus-client writes is the OpenMetrics text
/// format (`# EOF`, `_total` counters, `# UNIT`), which Prometheus reads when it is labelled so.
pub const METRICS_CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// Content type of the CSV report.
pub const CSV_CONTENT_TYPE: &str = "text/csv; charset=utf-8";

/// Name of the bearer security scheme of the admin routes in the OpenAPI document.
pub const SECURITY_SCHEME: &str = "bearer";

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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use std::ffi::OsString;

    #[test]
    fn token_from_env_wins_and_is_trimmed() {
        let dir =
            std::env::temp_dir().join(format!("cartomatic-http-token-{}", std::process::id()));
        std::fs::write(&dir, "from-file-0123456789\n").unwrap();
        let cfg = HttpConfig {
            admin_token_file: Some(dir.clone()),
            admin_token_env: "X".into(),
            ..HttpConfig::default()
        };
        fn env(v: Option<&'static str>) -> impl Fn(&str) -> Option<OsString> {
            move |_| v.map(OsString::from)
        }
        assert_eq!(
            cfg.load_token_with(env(Some("  env-token-0123456789 \n"))),
            Ok(Some("env-token-0123456789".into()))
        );
        assert_eq!(
            cfg.load_token_with(env(None)),
            Ok(Some("from-file-0123456789".into()))
        );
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
