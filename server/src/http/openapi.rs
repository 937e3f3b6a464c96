//! The OpenAPI document: every route's `#[utoipa::path]`, the bearer scheme of the admin routes.

use super::*;

#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "Cartomatic fusion server",
        description = "The fused object map of the Cartomatic robots (design.md, \"HTTP API\", v1)."
    ),
    modifiers(&BearerScheme),
    components(schemas(AdminAction, ReportFormat, RemovedEvent, LaggedEvent)),
    tags(
        (name = "objects", description = "The fused object map"),
        (name = "robots", description = "Robots and their status"),
        (name = "admin", description = "Hand corrections (bearer token)"),
        (name = "operations", description = "Health, metrics and this document"),
    )
)]
pub(super) struct ApiDoc;

pub(super) struct BearerScheme;

impl utoipa::Modify for BearerScheme {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            SECURITY_SCHEME,
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some(
                        "The admin token (`[http] admin_token_file` or `CARTOMATIC_ADMIN_TOKEN`)",
                    ))
                    .build(),
            ),
        );
    }
}
