//! `/api/v1/report`: the competition report (JSON or CSV).

use super::*;

pub(super) fn report_csv(rows: &[ReportRow]) -> String {
    let mut out = String::from("id,class,x,y,z,confidence\n");
    for r in rows {
        let numbers = [r.x, r.y, r.z, r.confidence].map(|v| v.to_string());
        let [x, y, z, confidence] = numbers;
        cartomatic_proto::csv::line(&mut out, &[&r.id, &r.class, &x, &y, &z, &confidence]);
    }
    out
}

/// The competition export: every resolved object with its class and position.
#[utoipa::path(
    get,
    path = "/api/v1/report",
    tag = "objects",
    params(ReportQuery),
    responses(
        (status = 200, description = "Resolved objects, in creation order", content(
            (Report = "application/json"),
            (String = "text/csv", example = "id,class,x,y,z,confidence\nobj-r3-5f3a9c01-1042-2,red_ball,2.31,4.02,0.21,0.98\n"),
        )),
        (status = 400, description = "Unknown format", body = ErrorBody),
    )
)]
pub(super) async fn report(
    State(shared): State<Arc<Shared>>,
    ApiQuery(q): ApiQuery<ReportQuery>,
) -> Result<Response, ApiError> {
    let format = match nonempty(q.format).as_deref() {
        None | Some("json") => ReportFormat::Json,
        Some("csv") => ReportFormat::Csv,
        Some(other) => {
            return Err(ApiError::bad_request(format!(
                "unknown format {other:?}: expected json or csv"
            )));
        }
    };
    off_runtime(move || {
        let filter = ObjectFilter {
            status: Some(ObjectStatus::Resolved),
            ..ObjectFilter::default()
        };
        let objects = shared.world().objects(&filter);
        let rows: Vec<ReportRow> = objects
            .into_iter()
            .filter_map(|o| {
                Some(ReportRow {
                    class: o.class?,
                    id: o.id,
                    x: o.position[0],
                    y: o.position[1],
                    z: o.position[2],
                    confidence: o.confidence,
                })
            })
            .collect();
        match format {
            ReportFormat::Json => json_bytes(&Report { objects: rows }),
            ReportFormat::Csv => Ok((
                [(CONTENT_TYPE, HeaderValue::from_static(CSV_CONTENT_TYPE))],
                report_csv(&rows),
            )
                .into_response()),
        }
    })
    .await
}
