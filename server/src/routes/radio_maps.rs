//! WiFi radio maps per site: uploaded (survey fingerprints, or `krok radiomap build`'s JSON)
//! or built from the tenant's sessions with checkpoints. The `wifi`, `fused` and
//! `fused+checkpoints` strategies use the map of the session's site.

use crate::auth::Auth;
use crate::compute;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path};
use crate::state::AppState;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use krok_engine::System;
use krok_engine::correct::{BuildOptions, Placement, RadioMap};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Largest map accepted (a fingerprint is ~1–2 kB of JSON).
pub const MAP_LIMIT: usize = 16 << 20;

#[derive(Debug, Serialize, ToSchema)]
pub struct RadioMapInfo {
    pub site: String,
    pub fingerprints: usize,
    pub floors: Vec<i32>,
    /// Per session of a build: fingerprints added, or why none.
    pub sessions: Vec<BuiltFrom>,
    /// Access points retired by a build (no longer heard where they were).
    pub retired_aps: usize,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct BuiltFrom {
    pub session_id: String,
    pub fingerprints: usize,
    /// How its scans were placed: `checkpoints` or `fused`.
    pub placed_by: Option<String>,
    pub skipped: Option<String>,
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BuildRadioMap {
    /// Sessions of this tenant with WiFi scans: with two or more checkpoints, placed on the
    /// checkpoint-corrected track; others need `from_fused`.
    pub sessions: Vec<String>,
    /// Add to the site's stored map instead of replacing it (the map grows).
    #[serde(default)]
    pub extend: bool,
    /// Sessions with fewer than two checkpoints are placed on their fused track (GNSS, the
    /// map so far, the floor's plan) where it is sure (crowdsourcing). Default false.
    #[serde(default)]
    pub from_fused: bool,
    /// With `from_fused`: scans are kept where the fused track's position σ is at most
    /// this, metres. Default 2.
    #[serde(default)]
    pub max_pos_sd_m: Option<f64>,
    /// Retire an access point that places where it was heard strongly no longer hear, in
    /// fingerprints taken this many days after its last sighting; 0: never. Default 30.
    #[serde(default)]
    pub retire_after_days: Option<f64>,
    /// "Where it was heard": within this many metres, same floor. Default 10.
    #[serde(default)]
    pub retire_radius_m: Option<f64>,
}

impl BuildRadioMap {
    /// The engine's options (`krok radiomap build` takes the same), or the field that is off.
    fn options(&self) -> Result<BuildOptions, ApiError> {
        let d = BuildOptions::default();
        let check = |name: &str, v: Option<f64>, default: f64, ok: fn(f64) -> bool, why: &str| match v {
            None => Ok(default),
            Some(x) if x.is_finite() && ok(x) => Ok(x),
            Some(x) => Err(ApiError::invalid_field(name, format!("{name} is {x}: {why}"))),
        };
        let max_pos_sd_m = check("max_pos_sd_m", self.max_pos_sd_m, d.max_pos_sd_m, |x| x > 0.0 && x <= 100.0, "give 0 < metres ≤ 100")?;
        let days = check(
            "retire_after_days",
            self.retire_after_days,
            d.retire_after_days.unwrap_or(0.0),
            |x| (0.0..=36_500.0).contains(&x),
            "give 0 (never) to 36500 days",
        )?;
        let retire_radius_m = check("retire_radius_m", self.retire_radius_m, d.retire_radius_m, |x| x > 0.0 && x <= 1000.0, "give 0 < metres ≤ 1000")?;
        Ok(BuildOptions { from_fused: self.from_fused, max_pos_sd_m, retire_after_days: (days > 0.0).then_some(days), retire_radius_m })
    }
}

fn site_ok(site: &str) -> Result<(), ApiError> {
    if site.is_empty() || site.chars().count() > 200 {
        return Err(ApiError::invalid_field("site", "site must be 1–200 characters"));
    }
    Ok(())
}

async fn store(st: &AppState, tenant: &str, site: &str, mut map: RadioMap, sessions: Vec<BuiltFrom>, retired_aps: usize) -> Result<RadioMapInfo, ApiError> {
    map.site = Some(site.to_string());
    let json = map.to_json().map_err(|e| ApiError::Internal(e.to_string()))?;
    st.store.put_radio_map(tenant, site, &json, map.fingerprints.len() as i64).await?;
    // Tracks corrected with the old map are stale.
    st.tracks.clear();
    crate::stored_tracks::aids_changed(st, tenant, site).await?;
    Ok(RadioMapInfo { site: site.to_string(), fingerprints: map.fingerprints.len(), floors: map.floors(), sessions, retired_aps })
}

#[utoipa::path(put, path = "/v1/sites/{site}/radiomap", tag = "radio maps", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name (a session's `site`)")),
    request_body(content = Object, description = "A radio map as `krok radiomap build` writes it (fingerprints: pos, floor, rssi per BSSID)"),
    responses(
        (status = 200, description = "Stored (replacing the site's earlier map)", body = RadioMapInfo),
        (status = 400, description = "Malformed JSON or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Larger than 16 MiB", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Not a radio map", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn put_map(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(site): Path<String>,
    Json(body): Json<serde_json::Value>,
) -> Result<Json<RadioMapInfo>, ApiError> {
    site_ok(&site)?;
    let map: RadioMap = serde_json::from_value(body).map_err(|e| ApiError::unprocessable(format!("not a radio map: {e}")))?;
    Ok(Json(store(&st, &g.tenant_id, &site, map, Vec::new(), 0).await?))
}

#[utoipa::path(post, path = "/v1/sites/{site}/radiomap/build", tag = "radio maps", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name")),
    request_body = BuildRadioMap,
    responses(
        (status = 200, description = "Built from the sessions' scans (placed by their checkpoint-corrected tracks, or with `from_fused` their fused tracks), added to the stored map with `extend`, and stored", body = RadioMapInfo),
        (status = 400, description = "Malformed JSON or path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "A session is not in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "No sessions, or none gave a fingerprint", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn build_map(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(site): Path<String>,
    Json(req): Json<BuildRadioMap>,
) -> Result<Json<RadioMapInfo>, ApiError> {
    site_ok(&site)?;
    if req.sessions.is_empty() || req.sessions.len() > 500 {
        return Err(ApiError::invalid_field("sessions", "give 1 to 500 session ids"));
    }
    let opts = req.options()?;
    let stored = if req.extend { st.store.get_radio_map(&g.tenant_id, &site).await? } else { None };
    let mut map = match stored {
        Some(json) => RadioMap::from_json(&json).map_err(|e| ApiError::Internal(format!("stored radio map is corrupt: {e}")))?,
        None => RadioMap::new(Some(site.clone())),
    };
    let mut from = Vec::new();
    for sid in &req.sessions {
        let rec = st.store.get_session(&g.tenant_id, sid).await?;
        let inputs = async {
            let with = compute::made_with(&st, &rec).await?;
            let (ses, out) = compute::track_with(&st, &rec, Some(System::B), &with).await?;
            let plan = if opts.from_fused { with.plan() } else { None };
            Ok::<_, ApiError>((ses, out, plan))
        }
        .await;
        let built = match inputs {
            Ok((ses, out, plan)) => {
                // The map goes to the worker and comes back (the map so far places a fused
                // session); a session that fails adds nothing to it. A worker that fails
                // fails the build (nothing stored).
                let mut m = std::mem::take(&mut map);
                let id = rec.id.clone();
                let (added, m) = compute::blocking(move || (m.add_session_with(&ses, &out.track, plan.as_deref(), &opts, Some(id)), m)).await?;
                map = m;
                added.map_err(|e| ApiError::unprocessable(e.to_string()))
            }
            Err(e) => Err(e),
        };
        match built {
            Ok((n, how)) => {
                let placed_by = match how {
                    Placement::Checkpoints => "checkpoints",
                    Placement::Fused => "fused",
                };
                from.push(BuiltFrom { session_id: sid.clone(), fingerprints: n, placed_by: Some(placed_by.into()), skipped: None });
            }
            Err(e) => from.push(BuiltFrom { session_id: sid.clone(), fingerprints: 0, placed_by: None, skipped: Some(e.to_string()) }),
        }
    }
    let retired = map.finish_build(&opts);
    if map.fingerprints.is_empty() {
        let why: Vec<String> = from.iter().filter_map(|b| b.skipped.as_ref().map(|s| format!("{}: {s}", b.session_id))).collect();
        return Err(ApiError::unprocessable(format!(
            "no fingerprints: {}",
            if why.is_empty() { "the sessions have no WiFi scans".into() } else { why.join("; ") }
        )));
    }
    Ok(Json(store(&st, &g.tenant_id, &site, map, from, retired).await?))
}

#[utoipa::path(get, path = "/v1/sites/{site}/radiomap", tag = "radio maps", security(("bearer" = [])),
    params(("site" = String, Path, description = "Site name")),
    responses(
        (status = 200, description = "The site's radio map", content_type = "application/json", body = Object),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No radio map for this site in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_map(State(st): State<AppState>, Auth(g): Auth, Path(site): Path<String>) -> Result<Response, ApiError> {
    site_ok(&site)?;
    let json = st.store.get_radio_map(&g.tenant_id, &site).await?.ok_or_else(|| ApiError::NotFound(format!("no radio map for site `{site}`")))?;
    Ok(([(CONTENT_TYPE, "application/json")], json).into_response())
}
