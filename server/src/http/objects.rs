//! `/api/v1/objects`: the fused object map, filtered, and one object with its recent observations.

use super::*;

pub(super) fn parse_status(s: &str) -> Option<ObjectStatus> {
    ObjectStatus::ALL.into_iter().find(|x| x.as_str() == s)
}

pub(super) fn parse_filter(q: ObjectsQuery, classes: &ClassList) -> Result<ObjectFilter, ApiError> {
    let class = nonempty(q.class);
    if let Some(c) = &class
        && classes.index(c).is_none()
    {
        return Err(ApiError::bad_request(format!(
            "unknown class {c:?}: expected one of {}",
            classes.names().join(", ")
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
pub(super) async fn list_objects(
    State(shared): State<Arc<Shared>>,
    ApiQuery(q): ApiQuery<ObjectsQuery>,
) -> Result<Response, ApiError> {
    let filter = parse_filter(q, &shared.classes)?;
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
pub(super) async fn get_object(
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
