//! The map page (`/`): static files embedded in the binary.

use super::*;

/// The live map page and its assets, embedded in the binary (no build step).
pub(super) const PAGE_HTML: &str = include_str!("web/index.html");
pub(super) const PAGE_JS: &str = include_str!("web/app.js");
pub(super) const PAGE_CSS: &str = include_str!("web/style.css");

pub(super) fn page_asset(content_type: &'static str, body: &'static str) -> Response {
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
pub(super) fn page_routes() -> Router<Arc<Shared>> {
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
