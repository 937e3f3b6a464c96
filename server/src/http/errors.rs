//! Error answers (`{"error": ...}` with a status) and the extractors that give them.

use super::*;

/// An error answer: a status and `{"error": ...}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct ApiError {
    pub(super) status: StatusCode,
    pub(super) message: String,
}

impl ApiError {
    pub(super) fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }

    pub(super) fn bad_request(message: impl Into<String>) -> Self {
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
            AdminError::NotDurable(_) => StatusCode::SERVICE_UNAVAILABLE,
        };
        Self::new(status, e.to_string())
    }
}

/// `axum::Json` with JSON error answers.
#[derive(FromRequest)]
#[from_request(via(axum::Json), rejection(ApiError))]
pub(super) struct ApiJson<T>(pub(super) T);

/// `axum::extract::Query` with JSON error answers (400).
#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
pub(super) struct ApiQuery<T>(pub(super) T);

/// `axum::extract::Path` with JSON error answers.
#[derive(FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
pub(super) struct ApiPath<T>(pub(super) T);

/// An authenticated admin request: the bearer token matched.
#[derive(Debug)]
pub(super) struct Admin {
    /// `token@<peer address>`.
    pub(super) actor: String,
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
            .get::<ConnectInfo<PeerAddr>>()
            .map_or_else(|| "unknown".to_owned(), |c| c.0.0.to_string());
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
pub(super) struct OpenApiJson(pub(super) Arc<String>);

/// Ends the event streams when [`serve`] shuts down (else graceful shutdown would wait for
/// them forever).
#[derive(Debug, Clone)]
pub(super) struct ShutdownSignal(pub(super) tokio::sync::watch::Receiver<bool>);

// ---------------------------------------------------------------------------------------------
// Handlers
