//! Admin corrections (bearer token): set a class, merge two objects, delete one; applied and logged in order by the core thread.

use super::*;

/// Sends an admin action to the core thread and waits for its answer.
pub(super) async fn apply_admin(
    shared: &Shared,
    admin: Admin,
    action: AdminAction,
) -> Result<Option<FusedObject>, ApiError> {
    let unavailable = || ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "core is not running");
    if !shared.is_active() {
        // Applied here, it would never reach the active server's map.
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "this server is a standby: admin actions go to the active server",
        ));
    }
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

pub(super) fn missing_object() -> ApiError {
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
    params(("id" = String, Path, description = "Object id", example = "obj-r3-5f3a9c01-1042-2")),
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
        (status = 503, description = "Admin disabled (no token configured), core stopped, or the log not durable (the action was not applied, or not made durable: see the message)", body = ErrorBody),
    )
)]
pub(super) async fn set_class(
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
        (status = 503, description = "Admin disabled (no token configured), core stopped, or the log not durable (the action was not applied, or not made durable: see the message)", body = ErrorBody),
    )
)]
pub(super) async fn merge(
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
    params(("id" = String, Path, description = "Object id", example = "obj-r3-5f3a9c01-1042-2")),
    security(("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "No such object", body = ErrorBody),
        (status = 503, description = "Admin disabled (no token configured), core stopped, or the log not durable (the action was not applied, or not made durable: see the message)", body = ErrorBody),
    )
)]
pub(super) async fn delete_object(
    State(shared): State<Arc<Shared>>,
    admin: Admin,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    apply_admin(&shared, admin, AdminAction::Delete { object_id: id }).await?;
    Ok(StatusCode::NO_CONTENT)
}
