//! `/api/v1/robots`: the robots and their last status.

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
