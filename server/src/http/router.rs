//! The router (every route registered once, with its OpenAPI path) and the server loop.

use super::*;

/// Every route, with its OpenAPI operation. The timeout applies to all but the event stream.
pub(super) fn routes(request_timeout: Duration) -> OpenApiRouter<Arc<Shared>> {
    // The map's readings carry entity tags (304 on a matching If-None-Match).
    let tagged = OpenApiRouter::new()
        .routes(routes!(list_objects))
        .routes(routes!(report))
        .routes(routes!(objects_geojson))
        .layer(axum::middleware::from_fn(etag));
    let timed = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(tagged)
        .routes(routes!(get_object))
        .routes(routes!(list_robots))
        .routes(routes!(list_classes))
        .routes(routes!(look_requests))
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
/// timeout except on the event stream, latency metric, tracing, JSON 404/405 answers,
/// compression where the client asks, CORS when configured).
pub fn router(shared: Arc<Shared>, cfg: &HttpConfig) -> Router {
    let (api, doc) = routes(Duration::from_millis(cfg.request_timeout_ms)).split_for_parts();
    let doc = match doc.to_json() {
        Ok(json) => json,
        Err(err) => {
            tracing::error!(%err, "cannot serialise the OpenAPI document");
            "{}".to_owned()
        }
    };
    let app = api
        .merge(page_routes())
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(no_route)
        .layer(DefaultBodyLimit::max(cfg.body_limit_bytes))
        .layer(axum::middleware::from_fn_with_state(
            shared.clone(),
            limit_concurrency,
        ))
        .layer(axum::middleware::from_fn_with_state(
            cfg.body_limit_bytes,
            limit_body,
        ))
        .layer(axum::middleware::from_fn_with_state(
            shared.clone(),
            record_latency,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        // gzip or zstd as `Accept-Encoding` asks, for bodies over 32 bytes; never the event
        // stream (`text/event-stream`: a compressor holds events back until its buffer fills,
        // tower-http #420), nor images.
        .layer(tower_http::compression::CompressionLayer::new())
        .layer(Extension(OpenApiJson(Arc::new(doc))))
        .layer(Extension(Caps::new(cfg)))
        .layer(Extension(Arc::new(cfg.geojson.clone())));
    match cors(&cfg.cors_origins) {
        Some(layer) => app.layer(layer).with_state(shared),
        None => app.with_state(shared),
    }
}

/// The CORS layer for `origins` (`"*"`: any), none when empty: reads (GET, HEAD) and the
/// admin routes (POST, PUT, DELETE with `Authorization`), preflight answers cached for 10 minutes.
fn cors(origins: &[String]) -> Option<tower_http::cors::CorsLayer> {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    if origins.is_empty() {
        return None;
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
    };
    Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([
                Method::GET,
                Method::HEAD,
                Method::POST,
                Method::PUT,
                Method::DELETE,
            ])
            .allow_headers([
                AUTHORIZATION,
                CONTENT_TYPE,
                axum::http::header::IF_NONE_MATCH,
            ])
            .expose_headers([axum::http::header::ETAG])
            .max_age(Duration::from_secs(600)),
    )
}

/// Serves `app` on `listener` until `shutdown` completes, then finishes the requests in
/// flight (event streams end at once). Handlers see the peer address
/// ([`ConnectInfo<PeerAddr>`]).
pub async fn serve(
    listener: CappedListener,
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
        app.into_make_service_with_connect_info::<PeerAddr>(),
    )
    .with_graceful_shutdown(signal)
    .await
}
