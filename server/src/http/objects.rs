//! `/api/v1/objects`: the fused object map, filtered, and one object with its recent observations.

use super::*;

pub(super) fn parse_status(s: &str) -> Option<ObjectStatus> {
    ObjectStatus::ALL.into_iter().find(|x| x.as_str() == s)
}

/// A page of the object list: `limit` objects after `cursor`.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Page {
    limit: Option<usize>,
    cursor: Option<String>,
}

impl Page {
    fn is_all(&self) -> bool {
        self.limit.is_none() && self.cursor.is_none()
    }

    /// The objects of `all` (sorted by id) passing `filter`, on this page, and the next
    /// page's cursor.
    pub(super) fn select(
        &self,
        all: &[FusedObject],
        filter: &ObjectFilter,
    ) -> (Vec<FusedObject>, Option<String>) {
        let start = self
            .cursor
            .as_ref()
            .map_or(0, |c| all.partition_point(|o| o.id.as_str() <= c.as_str()));
        let limit = self.limit.unwrap_or(usize::MAX);
        let mut matching = all[start..].iter().filter(|o| filter.matches(o));
        let page: Vec<FusedObject> = matching.by_ref().take(limit).cloned().collect();
        let next = match (page.last(), matching.next()) {
            (Some(last), Some(_)) => Some(last.id.clone()),
            _ => None,
        };
        (page, next)
    }
}

pub(super) fn parse_page(q: &mut ObjectsQuery) -> Result<Page, ApiError> {
    let limit = match nonempty(q.limit.take()) {
        None => None,
        Some(s) => match s.parse::<usize>() {
            Ok(v) if (1..=MAX_PAGE).contains(&v) => Some(v),
            _ => {
                return Err(ApiError::bad_request(format!(
                    "limit {s:?}: expected a number from 1 to {MAX_PAGE}"
                )));
            }
        },
    };
    Ok(Page {
        limit,
        cursor: nonempty(q.cursor.take()),
    })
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
        (status = 200, description = "The objects passing the filters, by id (a page of them with `limit`)", body = ObjectList),
        (status = 400, description = "A filter value is invalid", body = ErrorBody),
    )
)]
pub(super) async fn list_objects(
    State(shared): State<Arc<Shared>>,
    ApiQuery(mut q): ApiQuery<ObjectsQuery>,
) -> Result<Response, ApiError> {
    let page = parse_page(&mut q)?;
    let filter = parse_filter(q, &shared.classes)?;
    // The whole list, unfiltered: the core thread's snapshot (at most 3 ticks old) as it is,
    // JSON and entity tag computed once per snapshot.
    if filter == ObjectFilter::default()
        && page.is_all()
        && let Some(snap) = shared.snapshot(crate::service::SNAPSHOT_MAX_AGE)
    {
        let mut res = (
            [(CONTENT_TYPE, HeaderValue::from_static("application/json"))],
            axum::body::Bytes::from_owner(snap.json.clone()),
        )
            .into_response();
        if let Ok(tag) = HeaderValue::from_str(&snap.etag) {
            res.headers_mut().insert(axum::http::header::ETAG, tag);
        }
        return Ok(res);
    }
    off_runtime(move || {
        let all = shared.current_objects();
        let (objects, next) = page.select(&all, &filter);
        json_bytes(&ObjectList { objects, next })
    })
    .await
}

/// One object with its recent observations.
#[utoipa::path(
    get,
    path = "/api/v1/objects/{id}",
    tag = "objects",
    params(("id" = String, Path, description = "Object id", example = "obj-r3-5f3a9c01-1042-2")),
    responses(
        (status = 200, description = "The object", body = ObjectDetail),
        (status = 404, description = "No such object", body = ErrorBody),
    )
)]
pub(super) async fn get_object(
    State(shared): State<Arc<Shared>>,
    ApiPath(id): ApiPath<String>,
) -> Result<Response, ApiError> {
    off_runtime(move || {
        // Under the lock only the object and its payloads' handles: they are decoded after
        // (issue #16, scenario 8).
        let found = shared.world().object_raw(&id);
        match found {
            Some((object, recent)) => json_bytes(&ObjectDetail {
                object,
                recent_observations: recent.iter().filter_map(|r| r.decode()).collect(),
            }),
            None => Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no object {id}"),
            )),
        }
    })
    .await
}
