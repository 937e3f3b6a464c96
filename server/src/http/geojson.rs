//! `/api/v1/objects.geojson`: the map as a GeoJSON FeatureCollection (RFC 7946), for GIS and
//! web-map tools: one Point feature per object, with its class, confidence, status and size.

use super::*;

/// Earth's equatorial radius (WGS 84, m): the local tangent plane's scale.
const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// The map's objects as GeoJSON.
#[utoipa::path(
    get,
    path = "/api/v1/objects.geojson",
    tag = "objects",
    params(ObjectsQuery),
    responses(
        (status = 200, description = "A FeatureCollection: a Point per object (WGS 84 longitude, latitude with `[http.geojson]` set, else map metres), properties id, class, confidence, status, size, z, observations, robots; with `limit`, a page and the foreign member `next`", body = serde_json::Value, content_type = "application/geo+json"),
        (status = 304, description = "Unchanged since the `ETag` given in `If-None-Match`"),
        (status = 400, description = "A filter value is invalid", body = ErrorBody),
    )
)]
pub(super) async fn objects_geojson(
    State(shared): State<Arc<Shared>>,
    Extension(geo): Extension<Arc<GeoJsonConfig>>,
    ApiQuery(mut q): ApiQuery<ObjectsQuery>,
) -> Result<Response, ApiError> {
    let page = parse_page(&mut q)?;
    let filter = parse_filter(q, &shared.classes)?;
    off_runtime(move || {
        let all = shared.current_objects();
        let (objects, next) = page.select(&all, &filter);
        let mut doc = feature_collection(&objects, &geo);
        if let Some(next) = next {
            doc["next"] = serde_json::Value::String(next);
        }
        let body = serde_json::to_vec(&doc)
            .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
        Ok((
            [(
                CONTENT_TYPE,
                HeaderValue::from_static("application/geo+json"),
            )],
            body,
        )
            .into_response())
    })
    .await
}

/// The FeatureCollection of `objects`.
pub fn feature_collection(objects: &[FusedObject], geo: &GeoJsonConfig) -> serde_json::Value {
    let features: Vec<serde_json::Value> = objects
        .iter()
        .map(|o| {
            serde_json::json!({
                "type": "Feature",
                "id": o.id,
                "geometry": {
                    "type": "Point",
                    "coordinates": position(o.position[0], o.position[1], geo),
                },
                "properties": {
                    "id": o.id,
                    "class": o.class,
                    "confidence": o.confidence,
                    "status": o.status,
                    "size_m": o.size,
                    "z_m": o.position[2],
                    "observations": o.observations,
                    "robots": o.robots,
                    "last_seen_ns": o.last_seen_ns,
                },
            })
        })
        .collect();
    serde_json::json!({ "type": "FeatureCollection", "features": features })
}

/// Map `(x, y)` as GeoJSON coordinates: `[longitude, latitude]` from the origin when it is
/// configured, else the metres themselves.
pub fn position(x: f64, y: f64, geo: &GeoJsonConfig) -> [f64; 2] {
    let (Some(lat0), Some(lon0)) = (geo.origin_lat_deg, geo.origin_lon_deg) else {
        return [x, y];
    };
    let (s, c) = geo.map_yaw_deg.to_radians().sin_cos();
    let (east, north) = (c * x - s * y, s * x + c * y);
    let lat = lat0 + (north / EARTH_RADIUS_M).to_degrees();
    let lon = lon0 + (east / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
    [lon, lat]
}
