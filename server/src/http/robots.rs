//! `/api/v1/robots`: the robots and their last status; `/api/v1/classes`: the class list.

use super::*;

/// The robots the server has heard of.
#[utoipa::path(
    get,
    path = "/api/v1/robots",
    tag = "robots",
    responses((status = 200, description = "Robots, by id", body = RobotList))
)]
pub(super) async fn list_robots(State(shared): State<Arc<Shared>>) -> Json<RobotList> {
    let robots = shared.world().robots();
    Json(RobotList { robots })
}

/// The classes the server accepts, in order, each with its display colour (the one palette of
/// the map page, the MCAP scene and the reports).
#[utoipa::path(
    get,
    path = "/api/v1/classes",
    tag = "robots",
    responses((status = 200, description = "The class list", body = ClassListBody))
)]
pub(super) async fn list_classes(State(shared): State<Arc<Shared>>) -> Json<ClassListBody> {
    let classes = shared
        .classes
        .names()
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let [r, g, b] = shared.classes.colour(k);
            let byte = |v: f64| (v * 255.0).round().clamp(0.0, 255.0) as u8;
            ClassEntry {
                name: name.clone(),
                colour: format!("#{:02x}{:02x}{:02x}", byte(r), byte(g), byte(b)),
            }
        })
        .collect();
    Json(ClassListBody { classes })
}

/// Where the robots should look next (issue #19, active disambiguation): each object still
/// `tentative` or `ambiguous`, its remaining candidates and the viewpoints that would separate
/// them (the sides not yet seen, at the distance the classifier knows best), the most
/// ambiguous first. The same list is put on `cartomatic/v1/server/look_requests` every second.
#[utoipa::path(
    get,
    path = "/api/v1/look-requests",
    tag = "robots",
    responses((status = 200, description = "The look requests", body = cartomatic_proto::LookRequests))
)]
pub(super) async fn look_requests(
    State(shared): State<Arc<Shared>>,
) -> Json<cartomatic_proto::LookRequests> {
    let cfg = shared.look_config();
    let body = tokio::task::spawn_blocking(move || shared.look_requests(&cfg))
        .await
        .unwrap_or_default();
    Json(body)
}
