//! Walkers and their step-length profiles.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path};
use crate::model::{Walker, WalkerProfile};
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use krok_engine::step_length::StepLengthModel;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateWalker {
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    /// Step length `a + b·f` constants (metres, metre-seconds); Krok's defaults if omitted.
    #[serde(default)]
    pub step_a: Option<f64>,
    #[serde(default)]
    pub step_b: Option<f64>,
    /// Stature, metres (1.0–2.3): scales the step lengths (the model is for 1.75 m).
    #[serde(default)]
    pub height_m: Option<f64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct WalkerList {
    pub items: Vec<Walker>,
}

#[utoipa::path(post, path = "/v1/walkers", tag = "walkers", security(("bearer" = [])),
    request_body = CreateWalker,
    responses(
        (status = 201, description = "Walker created", body = Walker),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_walker(State(st): State<AppState>, Auth(g): Auth, Json(req): Json<CreateWalker>) -> Result<(StatusCode, Json<Walker>), ApiError> {
    let name = req.name.trim();
    if name.is_empty() || name.chars().count() > 100 {
        return Err(ApiError::invalid_field("name", "name must be 1–100 characters"));
    }
    use krok_engine::step_length::{DEFAULT_A, DEFAULT_B};
    let (a, b) = check_profile(req.step_a.unwrap_or(DEFAULT_A), req.step_b.unwrap_or(DEFAULT_B))?;
    let height_m = check_height(req.height_m)?;
    let p = WalkerProfile { name: name.to_string(), step_a: a, step_b: b, height_m };
    Ok((StatusCode::CREATED, Json(st.store.create_walker(&g.tenant_id, &p).await?)))
}

fn check_height(h: Option<f64>) -> Result<Option<f64>, ApiError> {
    let (lo, hi) = krok_engine::step_length::PLAUSIBLE_HEIGHT_M;
    match h {
        Some(h) if !(h.is_finite() && (lo..=hi).contains(&h)) => Err(ApiError::invalid_field("height_m", format!("height_m must be within {lo}–{hi} m"))),
        h => Ok(h),
    }
}

/// `null` and absent differ in a PATCH: absent keeps the value, `null` clears it.
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Option<f64>>, D::Error> {
    Option::<f64>::deserialize(d).map(Some)
}

/// Plausible human profiles only.
fn check_profile(a: f64, b: f64) -> Result<(f64, f64), ApiError> {
    if !(a.is_finite() && (-2.0..=2.0).contains(&a)) {
        return Err(ApiError::invalid_field("step_a", "step_a must be within −2..2 m"));
    }
    if !(b.is_finite() && (-1.0..=1.0).contains(&b)) {
        return Err(ApiError::invalid_field("step_b", "step_b must be within −1..1 m·s"));
    }
    Ok((a, b))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UpdateWalker {
    #[schema(min_length = 1, max_length = 100)]
    pub name: Option<String>,
    pub step_a: Option<f64>,
    pub step_b: Option<f64>,
    /// Stature, metres; `null` clears it.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<f64>)]
    pub height_m: Option<Option<f64>>,
}

#[utoipa::path(patch, path = "/v1/walkers/{id}", tag = "walkers", security(("bearer" = [])),
    params(("id" = String, Path, description = "Walker id")),
    request_body = UpdateWalker,
    responses(
        (status = 200, description = "The walker, updated; its sessions' tracks use the new profile", body = Walker),
        (status = 400, description = "Malformed JSON or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such walker in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn update_walker(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>, Json(req): Json<UpdateWalker>) -> Result<Json<Walker>, ApiError> {
    let cur = st.store.get_walker(&g.tenant_id, &id).await?;
    let name = req.name.as_deref().map(str::trim).unwrap_or(&cur.name).to_string();
    if name.is_empty() || name.chars().count() > 100 {
        return Err(ApiError::invalid_field("name", "name must be 1–100 characters"));
    }
    let (a, b) = check_profile(req.step_a.unwrap_or(cur.step_a), req.step_b.unwrap_or(cur.step_b))?;
    let height_m = check_height(req.height_m.unwrap_or(cur.height_m))?;
    let w = st.store.update_walker(&g.tenant_id, &id, &WalkerProfile { name, step_a: a, step_b: b, height_m }).await?;
    // Cached and stored tracks were made with the old profile.
    st.tracks.clear();
    crate::stored_tracks::walker_changed(&st, &g.tenant_id, &id).await?;
    Ok(Json(w))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Calibrate {
    /// A session of this tenant with checkpoints (or good GNSS fixes) along a walk.
    pub session_id: String,
}

/// The walker's new profile and what it was fitted from.
#[derive(Debug, Serialize, ToSchema)]
pub struct Calibrated {
    pub walker: Walker,
    /// Checkpoints or GNSS.
    pub source: String,
    /// True / PDR distance over the stretches used.
    pub scale: f64,
    pub segments: usize,
    pub true_distance_m: f64,
}

#[utoipa::path(post, path = "/v1/walkers/{id}/calibrate", tag = "walkers", security(("bearer" = [])),
    params(("id" = String, Path, description = "Walker id")),
    request_body = Calibrate,
    responses(
        (status = 200, description = "Step length fitted from the session and saved to the walker's profile", body = Calibrated),
        (status = 400, description = "Malformed JSON or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such walker or session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has no data yet", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Nothing to calibrate from (no checkpoint or good GNSS stretch), or an implausible fit", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn calibrate_walker(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
    Json(req): Json<Calibrate>,
) -> Result<Json<Calibrated>, ApiError> {
    use krok_engine::correct::{self, Strategy};
    let w = st.store.get_walker(&g.tenant_id, &id).await?;
    let rec = st.store.get_session(&g.tenant_id, &req.session_id).await?;
    // The session's PDR track as it stands (with this walker's profile if it is its walker).
    let with = crate::compute::made_with(&st, &rec).await?;
    let (ses, pdr, gnss) = crate::compute::corrected_with(&st, &rec, None, Strategy::Gnss, &with).await?;
    let (cal, source) = match correct::calibrate_from_checkpoints(&ses, &pdr.track) {
        Some(c) => (c, "checkpoints"),
        None => (
            correct::calibrate_from_gnss(&pdr.track, &gnss, 10.0)
                .ok_or_else(|| ApiError::unprocessable("the session has no stretch between checkpoints or good (≤ 10 m) GNSS fixes to calibrate from"))?,
            "gnss",
        ),
    };
    // The track was made with the session's profile (its walker's, or the default), whose
    // lengths carry the walker's height factor; the profile's a and b are for 1.75 m.
    let opts = with.options(pdr.track.system);
    let stature = krok_engine::step_length::height_scale(w.height_m);
    let (a0, b0) = match opts.step_length {
        StepLengthModel::Linear { a, b } => (a, b),
        StepLengthModel::Weinberg { .. } => (w.step_a, w.step_b),
    };
    let (a, b) = match (cal.a, cal.b) {
        (Some(a), Some(b)) => (a / stature, b / stature),
        _ => (a0 * cal.scale, b0 * cal.scale),
    };
    let (a, b) = check_profile(a, b).map_err(|_| ApiError::unprocessable(format!("the fit (a = {a:.3}, b = {b:.3}) is not a plausible walker profile")))?;
    // The new profile holds the sessions' evidence so far; their calibrations are dropped.
    let walker = st.store.update_walker(&g.tenant_id, &id, &WalkerProfile { name: w.name.clone(), step_a: a, step_b: b, height_m: w.height_m }).await?;
    st.tracks.clear();
    crate::stored_tracks::walker_changed(&st, &g.tenant_id, &id).await?;
    Ok(Json(Calibrated { walker, source: source.into(), scale: cal.scale, segments: cal.segments, true_distance_m: cal.true_distance_m }))
}

#[utoipa::path(delete, path = "/v1/walkers/{id}", tag = "walkers", security(("bearer" = [])),
    params(("id" = String, Path, description = "Walker id")),
    responses(
        (status = 204, description = "Deleted; its sessions keep their data and use the default profile"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such walker in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_walker(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    // Marked while the sessions still name the walker (deleting unsets it).
    crate::stored_tracks::walker_changed(&st, &g.tenant_id, &id).await?;
    st.store.delete_walker(&g.tenant_id, &id).await?;
    st.tracks.clear();
    Ok(StatusCode::NO_CONTENT)
}

#[utoipa::path(get, path = "/v1/walkers", tag = "walkers", security(("bearer" = [])),
    responses(
        (status = 200, description = "The tenant's walkers", body = WalkerList),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_walkers(State(st): State<AppState>, Auth(g): Auth) -> Result<Json<WalkerList>, ApiError> {
    Ok(Json(WalkerList { items: st.store.list_walkers(&g.tenant_id).await? }))
}

#[utoipa::path(get, path = "/v1/walkers/{id}", tag = "walkers", security(("bearer" = [])),
    params(("id" = String, Path, description = "Walker id")),
    responses(
        (status = 200, description = "The walker", body = Walker),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such walker in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_walker(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<Json<Walker>, ApiError> {
    Ok(Json(st.store.get_walker(&g.tenant_id, &id).await?))
}
