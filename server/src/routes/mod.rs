//! The router and its OpenAPI document, built together from the handlers so they agree.

pub mod admin;
pub mod batches;
pub mod evaluations;
pub mod events;
pub mod floor_plans;
pub mod logs;
pub mod radio_maps;
pub mod sessions;
pub mod system;
pub mod track_queries;
pub mod tracks;
pub mod walkers;

use crate::error::{PROBLEM_JSON, problem};
use crate::state::AppState;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{StatusCode, header::CONTENT_TYPE};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Largest total of request header names and values (431 beyond).
pub const MAX_HEADER_BYTES: usize = 64 << 10;

/// JSON bodies are small; log uploads stream and have their own limit.
pub const JSON_LIMIT: usize = 1 << 20;

#[derive(OpenApi)]
#[openapi(
    info(title = "Krok", description = "Pedestrian dead-reckoning fusion server: upload phone logs or stream live batches, get tracks."),
    modifiers(&BearerAuth),
    tags(
        (name = "admin", description = "Tenants and API keys (admin keys; a tenant's key may list and revoke its own tenant's keys)"),
        (name = "walkers"), (name = "sessions"), (name = "live"), (name = "tracks"), (name = "evaluations"), (name = "radio maps"), (name = "sites", description = "Floor plans of sites"), (name = "push"), (name = "system"),
    )
)]
struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, api: &mut utoipa::openapi::OpenApi) {
        let c = api.components.get_or_insert_with(Default::default);
        c.add_security_scheme("bearer", SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()));
    }
}

fn api_router() -> OpenApiRouter<AppState> {
    let upload = OpenApiRouter::new().routes(routes!(logs::upload_log, logs::download_log)).layer(DefaultBodyLimit::disable());
    let plans = OpenApiRouter::new().routes(routes!(floor_plans::put_plan, floor_plans::get_plan)).layer(DefaultBodyLimit::max(floor_plans::PLAN_LIMIT));
    let maps = OpenApiRouter::new().routes(routes!(radio_maps::put_map, radio_maps::get_map)).layer(DefaultBodyLimit::max(radio_maps::MAP_LIMIT));
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(system::healthz))
        .routes(routes!(system::metrics))
        .routes(routes!(admin::create_tenant))
        .routes(routes!(admin::create_key, admin::list_keys))
        .routes(routes!(admin::delete_key))
        .routes(routes!(walkers::create_walker, walkers::list_walkers))
        .routes(routes!(walkers::get_walker, walkers::update_walker, walkers::delete_walker))
        .routes(routes!(walkers::calibrate_walker))
        .routes(routes!(sessions::create_session, sessions::list_sessions))
        .routes(routes!(sessions::get_session, sessions::delete_session))
        .routes(routes!(batches::post_batch))
        .routes(routes!(batches::delete_batch))
        .routes(routes!(tracks::get_track))
        .routes(routes!(tracks::get_report))
        .routes(routes!(track_queries::list_tracks))
        .routes(routes!(track_queries::walker_position))
        .routes(routes!(events::session_events))
        .routes(routes!(floor_plans::list_floors))
        .routes(routes!(evaluations::create_evaluation, evaluations::list_evaluations))
        .routes(routes!(evaluations::get_evaluation, evaluations::cancel_evaluation))
        .routes(routes!(evaluations::get_plot))
        .routes(routes!(radio_maps::build_map))
        .merge(crate::push::router())
        .layer(DefaultBodyLimit::max(JSON_LIMIT))
        .merge(upload)
        .merge(plans)
        .merge(maps)
}

/// Every operation that checks a key or push token may answer 429 (failed authentications
/// of the address are rate-limited): said once here rather than on every handler.
fn with_rate_limit_responses(mut api: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    use utoipa::openapi::header::HeaderBuilder;
    use utoipa::openapi::schema::{ObjectBuilder, Type};
    use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
    let resp = ResponseBuilder::new()
        .description("Too many failed authentications from this address")
        .content(PROBLEM_JSON, ContentBuilder::new().schema(Some(Ref::from_schema_name("Problem"))).build())
        .header("Retry-After", HeaderBuilder::new().schema(Some(ObjectBuilder::new().schema_type(Type::Integer))).description(Some("Seconds to wait")).build())
        .build();
    for (path, item) in api.paths.paths.iter_mut() {
        let push = path.starts_with("/v1/push/");
        let ops = [&mut item.get, &mut item.put, &mut item.post, &mut item.delete, &mut item.patch];
        for op in ops.into_iter().flatten() {
            // An operation with its own 429 (a limit of its own) says both causes itself.
            if push || op.security.is_some() {
                op.responses.responses.entry("429".into()).or_insert_with(|| resp.clone().into());
            }
        }
    }
    api
}

/// The OpenAPI document (3.1) of the API.
pub fn openapi() -> utoipa::openapi::OpenApi {
    with_rate_limit_responses(api_router().split_for_parts().1)
}

pub fn app(state: AppState) -> Router {
    let (router, api) = api_router().split_for_parts();
    let api = with_rate_limit_responses(api);
    let spec = std::sync::Arc::new(api.clone());
    router
        .route("/openapi.json", axum::routing::get(move || async move { axum::Json((*spec).clone()) }))
        .merge(utoipa_swagger_ui::SwaggerUi::new("/docs").url("/docs/openapi.json", api))
        .merge(crate::dashboard::router(state.tile_url.as_deref()))
        .fallback(|| async { problem(StatusCode::NOT_FOUND, "no such endpoint".into(), None, None, None) })
        .layer(middleware::from_fn_with_state(state.clone(), problems_and_metrics))
        // The request's span names its URI with credentials taken out (push tokens are in
        // the path, some clients put keys in the query), so no log level shows them.
        .layer(
            tower_http::trace::TraceLayer::new_for_http().make_span_with(
                |req: &Request| tracing::debug_span!("request", method = %req.method(), uri = %redacted_uri(req.uri()), version = ?req.version()),
            ),
        )
        .with_state(state)
}

/// Count every response, and make sure every error is problem+json, including the ones
/// axum makes itself (405, bodies it rejects before a handler runs).
async fn problems_and_metrics(State(st): State<AppState>, req: Request, next: Next) -> Response {
    // Hyper allows about 400 kB of headers; no client of this API needs more than this.
    let header_bytes: usize = req.headers().iter().map(|(k, v)| k.as_str().len() + v.len() + 4).sum();
    let resp = if header_bytes > MAX_HEADER_BYTES {
        let detail = format!("the request's headers are {header_bytes} bytes, more than {MAX_HEADER_BYTES}");
        problem(StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE, detail, None, None, None).into_response()
    } else {
        next.run(req).await
    };
    let status = resp.status();
    st.metrics.request(status.as_u16());
    if status.as_u16() < 400 {
        return resp;
    }
    let is_problem = resp.headers().get(CONTENT_TYPE).and_then(|v| v.to_str().ok()) == Some(PROBLEM_JSON);
    if is_problem {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, 64 << 10).await.unwrap_or_default();
    let detail = String::from_utf8_lossy(&text).trim().to_string();
    let detail = if detail.is_empty() { status.canonical_reason().unwrap_or("error").to_string() } else { detail };
    let mut out = problem(status, detail, None, None, None).into_response();
    for (k, v) in parts.headers.iter() {
        if k != CONTENT_TYPE && k != axum::http::header::CONTENT_LENGTH {
            out.headers_mut().insert(k.clone(), v.clone());
        }
    }
    out
}

/// Query parameters whose values are secrets.
fn secret_param(name: &str) -> bool {
    let n = name.to_ascii_lowercase();
    ["token", "key", "secret", "password", "auth", "signature"].iter().any(|w| n.contains(w))
}

/// The URI as logged: the token segment of `/v1/push/{kind}/{token}` and the values of
/// secret-looking query parameters replaced by `[redacted]`.
pub fn redacted_uri(uri: &axum::http::Uri) -> String {
    let path = uri.path();
    let mut out = match path.strip_prefix("/v1/push/").and_then(|rest| rest.split_once('/')) {
        Some((kind, _token)) => format!("/v1/push/{kind}/[redacted]"),
        None => path.to_string(),
    };
    if let Some(q) = uri.query() {
        out.push('?');
        let parts: Vec<String> = q
            .split('&')
            .map(|kv| match kv.split_once('=') {
                Some((k, _)) if secret_param(k) || secret_param(&String::from_utf8_lossy(&percent_decode(k))) => format!("{k}=[redacted]"),
                _ => kv.to_string(),
            })
            .collect();
        out.push_str(&parts.join("&"));
    }
    out
}

/// `%XX` decoded (a parameter name may be percent-encoded to dodge the check).
fn percent_decode(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (b[i], b.get(i + 1).copied().and_then(hex), b.get(i + 2).copied().and_then(hex)) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::redacted_uri;

    #[test]
    fn push_tokens_and_query_secrets_are_redacted() {
        let u = |s: &str| redacted_uri(&s.parse().unwrap());
        assert_eq!(u("/v1/push/osmand/push_abc?id=d&lat=1&lon=2"), "/v1/push/osmand/[redacted]?id=d&lat=1&lon=2");
        assert_eq!(u("/v1/push/sensorlogger/push_abc"), "/v1/push/sensorlogger/[redacted]");
        assert_eq!(u("/v1/sessions?api_key=krok_x&Token=y&%6Bey=z&limit=5"), "/v1/sessions?api_key=[redacted]&Token=[redacted]&%6Bey=[redacted]&limit=5");
        assert_eq!(u("/v1/sessions/ses_1/track?format=csv"), "/v1/sessions/ses_1/track?format=csv");
    }
}
