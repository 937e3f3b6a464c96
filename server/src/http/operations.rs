//! Health, the floor plan, Prometheus metrics and the OpenAPI document.

use super::*;

/// Liveness and readiness.
#[utoipa::path(
    get,
    path = "/api/v1/health",
    tag = "operations",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "Starting (the log is still being replayed), or a standby", body = Health),
    )
)]
pub(super) async fn health(State(shared): State<Arc<Shared>>) -> (StatusCode, Json<Health>) {
    // The core thread's counters of its last tick; the world (and every posterior) only
    // when no core thread runs (issue #16, scenario 8).
    let (objects, counts) = match shared.counts(crate::service::SNAPSHOT_MAX_AGE) {
        Some(c) => c,
        None => {
            let world = shared.world();
            (world.len() as u64, world.counts())
        }
    };
    let log_file = shared
        .log_path
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .as_ref()
        .map(|p| p.display().to_string());
    let ready = shared.is_ready();
    let active = shared.is_active();
    let problems = shared.problems();
    let body = Health {
        status: match (ready, active, problems.is_empty()) {
            (false, _, _) => HealthStatus::Starting,
            (true, false, _) => HealthStatus::Standby,
            (true, true, true) => HealthStatus::Ok,
            (true, true, false) => HealthStatus::Degraded,
        },
        ready,
        role: if active { "active" } else { "standby" }.into(),
        uptime_s: shared.started.elapsed().as_secs_f64(),
        objects,
        counts,
        log_file,
        problems,
    };
    let status = if ready && active {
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
pub(super) async fn floorplan(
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

/// This document.
#[utoipa::path(
    get,
    path = "/api/v1/openapi.json",
    tag = "operations",
    responses((status = 200, description = "The OpenAPI 3.1 document of this API", body = Object))
)]
pub(super) async fn openapi_json(Extension(doc): Extension<OpenApiJson>) -> Response {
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
        content_type = "application/openmetrics-text; version=1.0.0; charset=utf-8"))
)]
pub(super) async fn metrics(State(shared): State<Arc<Shared>>) -> Response {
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
