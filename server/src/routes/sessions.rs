//! Sessions: one walk of one walker with one device.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path, Query};
use crate::model::{NewSession, SessionFilter, SessionRec};
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    #[serde(default)]
    pub walker_id: Option<String>,
    /// The phone (free text, e.g. model or device id).
    #[serde(default)]
    #[schema(max_length = 200)]
    pub device: Option<String>,
    #[serde(default)]
    #[schema(max_length = 200)]
    pub site: Option<String>,
    /// The floor the walk starts on, as named in the site's floor plans (e.g. `F1`).
    #[serde(default)]
    #[schema(max_length = 200)]
    pub floor: Option<String>,
    /// Known start position; without it the track starts at the log's first checkpoint.
    #[serde(default)]
    pub start_lat: Option<f64>,
    #[serde(default)]
    pub start_lon: Option<f64>,
    /// Altitude of the start, metres (as GPS reports it): GPX `<ele>` and GeoJSON elevations
    /// are it plus the barometer's change. Without it, the first good GNSS fixes' altitude if
    /// any; else the exports carry relative height only.
    #[serde(default)]
    pub start_alt_m: Option<f64>,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Page size, 1–500 (default 50).
    pub limit: Option<i64>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
    /// Only sessions of this device.
    pub device: Option<String>,
    /// Only sessions created at or after this Unix time (seconds).
    pub from: Option<i64>,
    /// Only sessions created before this Unix time (seconds).
    pub to: Option<i64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SessionList {
    pub items: Vec<SessionRec>,
    /// Pass as `cursor` for the next page; absent on the last page.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next_cursor: Option<String>,
}

fn text_field(v: &Option<String>, field: &str) -> Result<(), ApiError> {
    match v {
        Some(s) if s.chars().count() > 200 => Err(ApiError::invalid_field(field, format!("{field} must be at most 200 characters"))),
        _ => Ok(()),
    }
}

#[utoipa::path(post, path = "/v1/sessions", tag = "sessions", security(("bearer" = [])),
    request_body = CreateSession,
    responses(
        (status = 201, description = "Session created", body = SessionRec),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field or unknown walker", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_session(State(st): State<AppState>, Auth(g): Auth, Json(req): Json<CreateSession>) -> Result<(StatusCode, Json<SessionRec>), ApiError> {
    text_field(&req.device, "device")?;
    text_field(&req.site, "site")?;
    text_field(&req.floor, "floor")?;
    let start = match (req.start_lat, req.start_lon) {
        (None, None) => None,
        (Some(lat), Some(lon)) => {
            if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
                return Err(ApiError::invalid_field("start_lat", "start_lat must be within −90..90"));
            }
            if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
                return Err(ApiError::invalid_field("start_lon", "start_lon must be within −180..180"));
            }
            Some((lat, lon))
        }
        _ => return Err(ApiError::invalid_field("start_lat", "give both start_lat and start_lon, or neither")),
    };
    if let Some(a) = req.start_alt_m
        && !(a.is_finite() && (-1000.0..=10000.0).contains(&a))
    {
        return Err(ApiError::invalid_field("start_alt_m", "start_alt_m must be within −1000..10000 metres"));
    }
    let new = NewSession { walker_id: req.walker_id, device: req.device, site: req.site, floor: req.floor, start, start_alt_m: req.start_alt_m };
    match st.store.create_session(&g.tenant_id, &new).await {
        Err(crate::store::StoreError::NotFound(_)) => Err(ApiError::invalid_field("walker_id", "no walker with that id")),
        r => Ok((StatusCode::CREATED, Json(r?))),
    }
}

#[utoipa::path(get, path = "/v1/sessions", tag = "sessions", security(("bearer" = [])),
    params(ListQuery),
    responses(
        (status = 200, description = "A page of sessions, oldest first", body = SessionList),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_sessions(State(st): State<AppState>, Auth(g): Auth, Query(q): Query<ListQuery>) -> Result<Json<SessionList>, ApiError> {
    let limit = q.limit.unwrap_or(50);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::BadRequest { detail: "limit must be 1–500".into(), field: Some("limit".into()) });
    }
    let after_seq = match q.cursor.as_deref() {
        None | Some("") => 0,
        Some(c) => c
            .parse::<i64>()
            .ok()
            .filter(|n| *n >= 0)
            .ok_or_else(|| ApiError::BadRequest { detail: "cursor is not one this server gave".into(), field: Some("cursor".into()) })?,
    };
    let ms = |s: Option<i64>| s.map(|s| s.saturating_mul(1000));
    let f = SessionFilter { device: q.device, from_ms: ms(q.from), to_ms: ms(q.to), after_seq, limit };
    let (items, next) = st.store.list_sessions(&g.tenant_id, &f).await?;
    Ok(Json(SessionList { items, next_cursor: next.map(|n| n.to_string()) }))
}

#[utoipa::path(get, path = "/v1/sessions/{id}", tag = "sessions", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The session", body = SessionRec),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_session(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<Json<SessionRec>, ApiError> {
    Ok(Json(st.store.get_session(&g.tenant_id, &id).await?))
}

#[utoipa::path(delete, path = "/v1/sessions/{id}", tag = "sessions", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 204, description = "Deleted with its log and batches"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_session(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    st.store.delete_session(&g.tenant_id, &id).await?;
    Ok(StatusCode::NO_CONTENT)
}
