//! Floor plans of a tenant's sites: GeoJSON, one per floor, drawn under tracks by the dashboard.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path, Query};
use crate::model::{FloorInfo, FloorPlan, now_ms};
use crate::state::AppState;
use axum::body::Body;
use axum::extract::State;
use axum::http::header::{CONTENT_LENGTH, CONTENT_TYPE};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use krok_engine::correct::FloorPlanError;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Largest plan accepted: MSFT's floor maps are 0.1–1 MiB.
pub const PLAN_LIMIT: usize = 4 << 20;
const PLAN_TYPES: &[&str] = &["application/geo+json", "application/json"];

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PlanQuery {
    /// Metric east–west size of the plan's extent, for a plan in lon/lat (MSFT
    /// `floor_info.json` `map_info.width`): the plan is then drawn in the frame whose origin is
    /// its south-west corner, as MSFT waypoints are.
    pub width_m: Option<f64>,
    /// Metric south–north size of the plan's extent (`map_info.height`).
    pub height_m: Option<f64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct FloorList {
    pub site: String,
    pub items: Vec<FloorInfo>,
}

fn name_ok(v: &str, field: &str) -> Result<(), ApiError> {
    if v.is_empty() || v.chars().count() > 200 {
        return Err(ApiError::BadRequest { detail: format!("{field} must be 1–200 characters"), field: Some(field.into()) });
    }
    Ok(())
}

fn positive(v: Option<f64>, field: &str) -> Result<Option<f64>, ApiError> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0 && x < 1e7) => {
            Err(ApiError::BadRequest { detail: format!("{field} must be a positive number of metres"), field: Some(field.into()) })
        }
        v => Ok(v),
    }
}

/// Check that `text` is GeoJSON (RFC 7946 structure) with at least one position, and return
/// the extent of its coordinates.
pub fn validate(text: &str) -> Result<[f64; 4], ApiError> {
    match krok_engine::correct::floor_plan::extent(text) {
        Ok(Some(b)) => Ok(b),
        Ok(None) => Err(ApiError::unprocessable("the GeoJSON has no coordinates to draw")),
        Err(FloorPlanError::Json(e)) => Err(ApiError::unprocessable(format!("not GeoJSON: {e}"))),
        Err(e) => Err(ApiError::unprocessable(e.to_string())),
    }
}

#[utoipa::path(put, path = "/v1/sites/{site}/floors/{floor}/plan", tag = "sites", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name (as in sessions' `site`)"),
           ("floor" = String, Path, description = "Floor name (as in sessions' `floor`)"), PlanQuery),
    request_body(content = serde_json::Value, content_type = "application/geo+json", description = "A GeoJSON FeatureCollection, Feature or Geometry, at most 4 MiB"),
    responses(
        (status = 204, description = "Stored (replacing any earlier plan of that floor)"),
        (status = 400, description = "Bad path or query", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Larger than 4 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not GeoJSON/JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Not valid GeoJSON, or no coordinates", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_plan(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path((site, floor)): Path<(String, String)>,
    Query(q): Query<PlanQuery>,
    headers: HeaderMap,
    body: Body,
) -> Result<StatusCode, ApiError> {
    name_ok(&site, "site")?;
    name_ok(&floor, "floor")?;
    let (width_m, height_m) = (positive(q.width_m, "width_m")?, positive(q.height_m, "height_m")?);
    let ctype = headers.get(CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let ctype = ctype.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
    if !PLAN_TYPES.contains(&ctype.as_str()) {
        return Err(ApiError::UnsupportedMediaType(format!("a floor plan is sent as {}", PLAN_TYPES.join(" or "))));
    }
    let too_large = || ApiError::PayloadTooLarge(format!("a floor plan may be at most {} MiB", PLAN_LIMIT >> 20));
    let declared = headers.get(CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > PLAN_LIMIT as u64) {
        return Err(too_large());
    }
    let bytes = axum::body::to_bytes(body, PLAN_LIMIT).await.map_err(|_| too_large())?;
    let text = String::from_utf8(bytes.to_vec()).map_err(|_| ApiError::unprocessable("not GeoJSON: the body is not UTF-8"))?;
    let bbox = validate(&text)?;
    let plan = FloorPlan { site, floor, geojson: text, bbox, width_m, height_m, updated_ms: now_ms() };
    st.store.put_floor_plan(&g.tenant_id, &plan).await?;
    // Tracks matched against the old plan are stale.
    crate::stored_tracks::aids_changed(&st, &g.tenant_id, &plan.site).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[utoipa::path(get, path = "/v1/sites/{site}/floors/{floor}/plan", tag = "sites", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name"), ("floor" = String, Path, description = "Floor name")),
    responses(
        (status = 200, description = "The plan as uploaded", body = serde_json::Value, content_type = "application/geo+json"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No plan of that floor in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_plan(State(st): State<AppState>, Auth(g): Auth, Path((site, floor)): Path<(String, String)>) -> Result<Response, ApiError> {
    let p = st.store.get_floor_plan(&g.tenant_id, &site, &floor).await?;
    Ok(([(CONTENT_TYPE, "application/geo+json")], p.geojson).into_response())
}

#[utoipa::path(get, path = "/v1/sites/{site}/floors", tag = "sites", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name")),
    responses(
        (status = 200, description = "The site's floors that have a plan (empty for an unknown site)", body = FloorList),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_floors(State(st): State<AppState>, Auth(g): Auth, Path(site): Path<String>) -> Result<Json<FloorList>, ApiError> {
    let items = st.store.list_floors(&g.tenant_id, &site).await?;
    Ok(Json(FloorList { site, items }))
}
