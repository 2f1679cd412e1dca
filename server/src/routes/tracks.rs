//! Tracks (CSV, GeoJSON, GPX, JSON) and the evaluation report of a session.

use crate::auth::Auth;
use crate::compute;
use crate::error::{ApiError, Problem};
use crate::extract::{Path, Query};
use crate::state::AppState;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use krok_engine::System;
use krok_engine::correct::Strategy;
use krok_engine::output::{self, OutputFormat};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

#[derive(Debug, Clone, Copy, Deserialize, ToSchema, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum TrackFormat {
    Geojson,
    Gpx,
    Csv,
    Json,
}

#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SystemParam {
    A,
    B,
}

impl From<SystemParam> for System {
    fn from(s: SystemParam) -> Self {
        match s {
            SystemParam::A => System::A,
            SystemParam::B => System::B,
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrackQuery {
    /// geojson (default), gpx, csv (as `krok track`) or json (points and diagnostics).
    #[param(inline)]
    pub format: Option<TrackFormat>,
    /// a (compass + gyro, Android steps) or b (Krok's AHRS and detector). Default: b when the
    /// session has an accelerometer, else a.
    #[param(inline)]
    pub system: Option<SystemParam>,
    /// Correction: pdr (default, none), checkpoints, checkpoints-reset, gnss, wifi, plan,
    /// fused, fused+checkpoints. wifi needs a radio map of the session's site and plan a floor
    /// plan of its floor (else 422); fused uses each when there is one.
    #[param(inline)]
    pub strategy: Option<Strategy>,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ReportQuery {
    #[param(inline)]
    pub system: Option<SystemParam>,
    /// As for the track.
    #[param(inline)]
    pub strategy: Option<Strategy>,
}

#[utoipa::path(get, path = "/v1/sessions/{id}/track", tag = "tracks", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id"), TrackQuery),
    responses(
        (status = 200, description = "The track",
            content(
                (serde_json::Value = "application/geo+json"),
                (String = "application/gpx+xml"),
                (String = "text/csv"),
                (serde_json::Value = "application/json"),
            )),
        (status = 400, description = "Bad query or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has no data yet", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "No track can be made (e.g. no start position for GPX)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_track(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>, Query(q): Query<TrackQuery>) -> Result<Response, ApiError> {
    let rec = st.store.get_session(&g.tenant_id, &id).await?;
    let strategy = q.strategy.unwrap_or_default();
    // Stored: served from the table while fresh, so a restart recomputes nothing.
    let out = crate::stored_tracks::served(&st, &rec, q.system.map(Into::into), strategy).await?;
    let format = q.format.unwrap_or(TrackFormat::Geojson);
    let (ctype, body) = compute::blocking(move || -> Result<(&'static str, Vec<u8>), ApiError> {
        let mut buf = Vec::new();
        let (fmt, ctype) = match format {
            TrackFormat::Json => {
                let v = serde_json::json!({ "track": out.track, "diagnostics": out.diagnostics });
                return Ok(("application/json", serde_json::to_vec(&v).map_err(|e| ApiError::Internal(e.to_string()))?));
            }
            TrackFormat::Csv => (OutputFormat::Csv, "text/csv"),
            TrackFormat::Geojson => (OutputFormat::Geojson, "application/geo+json"),
            TrackFormat::Gpx => (OutputFormat::Gpx, "application/gpx+xml"),
        };
        output::write(&out.track, fmt, &mut buf).map_err(|e| match e {
            output::OutputError::NoAnchor(_) => ApiError::unprocessable(format!("{e}: create the session with start_lat and start_lon")),
            e => ApiError::Internal(e.to_string()),
        })?;
        Ok((ctype, buf))
    })
    .await??;
    Ok(([(CONTENT_TYPE, ctype)], body).into_response())
}

/// What `krok eval --json` prints for one log.
#[derive(Debug, Serialize, ToSchema)]
pub struct Report {
    pub session_id: String,
    pub system: String,
    pub strategy: String,
    /// `krok_engine::eval::Evaluation`: steps, walked_m, errors, checkpoints…
    #[schema(value_type = Object)]
    pub evaluation: serde_json::Value,
    /// How the track was made.
    #[schema(value_type = Object)]
    pub diagnostics: serde_json::Value,
    /// Every raw GNSS fix with its verdict: used, or rejected and why.
    #[schema(value_type = Vec<krok_engine::correct::FixVerdict>)]
    pub gnss_fixes: serde_json::Value,
    /// WiFi strategies: every fix the radio map gave (one per located scan), with whether
    /// the filter used it, why not, and the σ it was given.
    pub wifi_fixes: Vec<krok_engine::correct::WifiFix>,
    /// Map-matched strategies (`plan`, `fused` on a floor with a plan): what the floor
    /// plan's walls did (steps constrained, steps through a wall, re-spreads) and the
    /// distance walked before and after matching. Absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub walls: Option<WallsUsed>,
    /// WiFi strategies: how many dB the session's phone reads above the radio map's
    /// average phone, learned from its scans and removed before matching them. Absent when
    /// not learned (no map, too few scans located).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wifi_device_offset_db: Option<f64>,
    /// Filter strategies (`gnss`, `wifi`, `fused`, `fused+checkpoints`): what each aid gave
    /// the track: fixes offered, used, and the median σ they were given (their claim, or more
    /// where the source's fixes scattered more than they claimed). Each GNSS fix in
    /// `gnss_fixes` carries its own `effective_sd_m`.
    pub aids: Vec<AidUsed>,
    /// Filter strategies on uploaded sessions with both GNSS and WiFi fixes: the heading
    /// drift fitted to the walk (the factor on the default drift under which the fixes are
    /// most likely, and whether it was used). Absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift: Option<krok_engine::correct::DriftFit>,
}

/// What one aid gave a corrected track.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct AidUsed {
    /// `gnss`, `wifi` or `checkpoints`.
    pub aid: String,
    pub offered: usize,
    pub used: usize,
    /// Median standard deviation per axis given to the used fixes, metres.
    pub median_sd_m: Option<f64>,
}

/// What the floor plan's walls did to a map-matched track.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct WallsUsed {
    /// Steps where the walls stopped some of the particles.
    pub steps_constrained: usize,
    /// Steps taken through a wall because every particle would have crossed one, even after
    /// a re-spread (a door the plan lacks, a plan that is off).
    pub steps_through_walls: usize,
    /// Times the particle cloud was lost (no particle could take a step, or a fix no
    /// particle explains) and was spread again around where it was.
    pub respreads: usize,
    /// Distance walked by the dead-reckoned track and by the matched one, metres (the
    /// walker's step scale is shared by the particles, so the walls do not shorten a walk).
    pub walked_before_m: f64,
    pub walked_after_m: f64,
    /// Steps taken on the plan's floor (where its walls held).
    #[serde(default)]
    pub steps_on_plan: usize,
    /// Steps where the walls stopped half the cloud's weight or more: the walk contradicted
    /// the plan there.
    #[serde(default)]
    pub steps_contradicted: usize,
    /// How much of the match the track keeps, 0–1: 1 the matched track, 0 the track without
    /// the plan (a walk that contradicts its plan too often), in between a blend.
    #[serde(default = "full_trust")]
    pub plan_trust: f64,
}

/// Rows stored before the plan check was reported (format 1) are recomputed before they are
/// served; the default only keeps such a row readable.
fn full_trust() -> f64 {
    1.0
}

#[utoipa::path(get, path = "/v1/sessions/{id}/report", tag = "tracks", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id"), ReportQuery),
    responses(
        (status = 200, description = "The track scored against the log's checkpoints", body = Report),
        (status = 400, description = "Bad query or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session has no data yet", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Not scorable (fewer than two checkpoints, no track)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_report(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
    Query(q): Query<ReportQuery>,
) -> Result<crate::extract::Json<Report>, ApiError> {
    let rec = st.store.get_session(&g.tenant_id, &id).await?;
    let strategy = q.strategy.unwrap_or_default();
    let s = crate::stored_tracks::served(&st, &rec, q.system.map(Into::into), strategy).await?;
    let evaluation = s.evaluation.clone().map_err(|e| ApiError::unprocessable(format!("cannot score: {e}")))?;
    Ok(crate::extract::Json(Report {
        session_id: rec.id,
        system: s.track.system.to_string(),
        strategy: strategy.to_string(),
        evaluation,
        diagnostics: s.diagnostics.clone(),
        gnss_fixes: s.gnss_fixes.clone(),
        wifi_fixes: s.wifi_fixes.clone(),
        walls: s.walls.clone(),
        wifi_device_offset_db: s.wifi_device_offset_db,
        aids: s.aids.clone(),
        drift: s.drift,
    }))
}
