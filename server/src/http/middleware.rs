//! Middleware: JSON answers for unknown routes and methods, request latency metrics, body and time limits.

use super::*;

pub(super) async fn no_route(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no route {method} {}", uri.path()),
    )
}

pub(super) async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("method {method} not allowed on {}", uri.path()),
    )
}

// ---------------------------------------------------------------------------------------------
// Middleware

/// Records `cartomatic_http_request_duration_seconds` by route template, method and status.
pub(super) async fn record_latency(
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
pub(super) async fn limit_body(State(limit): State<usize>, req: Request, next: Next) -> Response {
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
pub(super) async fn time_limit(
    State(limit): State<Duration>,
    req: Request,
    next: Next,
) -> Response {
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

/// Entity tags on the map's readings (the list, the report, GeoJSON): every 200 carries
/// `ETag` (the snapshot's, computed once per tick, for the whole list; else the body's hash),
/// and a request whose `If-None-Match` matches gets `304 Not Modified` with no body, so a
/// client polling an unchanged map downloads nothing.
pub(super) async fn etag(req: Request, next: Next) -> Response {
    let asked = req
        .headers()
        .get(axum::http::header::IF_NONE_MATCH)
        .cloned();
    let res = next.run(req).await;
    if res.status() != StatusCode::OK {
        return res;
    }
    let (mut parts, body) = res.into_parts();
    let (tag, body) = match parts.headers.get(axum::http::header::ETAG) {
        Some(t) => (t.clone(), body),
        None => {
            // Bodies here are built whole in memory: collecting them again costs a copy.
            let bytes = match axum::body::to_bytes(body, usize::MAX).await {
                Ok(b) => b,
                Err(e) => {
                    return ApiError::new(
                        StatusCode::INTERNAL_SERVER_ERROR,
                        format!("reading the response: {e}"),
                    )
                    .into_response();
                }
            };
            let Ok(tag) = HeaderValue::from_str(&crate::service::etag_of(&bytes)) else {
                return Response::from_parts(parts, axum::body::Body::from(bytes));
            };
            parts.headers.insert(axum::http::header::ETAG, tag.clone());
            (tag, axum::body::Body::from(bytes))
        }
    };
    if asked.is_some_and(|a| if_none_match(&a, &tag)) {
        let mut not_modified = StatusCode::NOT_MODIFIED.into_response();
        not_modified
            .headers_mut()
            .insert(axum::http::header::ETAG, tag);
        return not_modified;
    }
    Response::from_parts(parts, body)
}

/// RFC 9110 §13.1.2: `*`, or any listed tag equal to `tag` by weak comparison.
fn if_none_match(header: &HeaderValue, tag: &HeaderValue) -> bool {
    let weak = |t: &str| t.trim().trim_start_matches("W/").to_owned();
    let (Ok(list), Ok(tag)) = (header.to_str(), tag.to_str()) else {
        return false;
    };
    let tag = weak(tag);
    list.split(',').any(|t| t.trim() == "*" || weak(t) == tag)
}
