//! Push endpoints for apps that stream on their own: Sensor Logger's HTTP Push and the
//! OsmAnd/Traccar protocol. The per-device token in the URL is the credential (stored as a
//! hash); it can only push, into sessions of its own device.

use crate::auth::{Auth, ClientIp, generate_key, hash_key};
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path, Query};
use crate::model::{PushGrant, PushToken};
use crate::routes::batches::{BatchAck, store_batch};
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use krok_engine::live::{Batch, LiveAzimuth, LiveGnss, LivePressure};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create_token)).routes(routes!(revoke_token)).routes(routes!(sensorlogger)).routes(routes!(osmand, osmand_get))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreatePushToken {
    #[schema(min_length = 1, max_length = 200)]
    pub device: String,
    #[serde(default)]
    pub walker_id: Option<String>,
}

#[utoipa::path(post, path = "/v1/push-tokens", tag = "push", security(("bearer" = [])),
    request_body = CreatePushToken,
    responses(
        (status = 201, description = "Token created; `token` is shown only now", body = PushToken),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field or unknown walker", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn create_token(State(st): State<AppState>, Auth(g): Auth, Json(req): Json<CreatePushToken>) -> Result<(StatusCode, Json<PushToken>), ApiError> {
    let device = req.device.trim();
    if device.is_empty() || device.chars().count() > 200 {
        return Err(ApiError::invalid_field("device", "device must be 1–200 characters"));
    }
    let token = generate_key("push");
    let mut t = match st.store.create_push_token(&g.tenant_id, device, req.walker_id.as_deref(), &hash_key(&token)).await {
        Err(crate::store::StoreError::NotFound(_)) => return Err(ApiError::invalid_field("walker_id", "no walker with that id")),
        r => r?,
    };
    t.token = Some(token);
    Ok((StatusCode::CREATED, Json(t)))
}

#[utoipa::path(delete, path = "/v1/push-tokens/{id}", tag = "push", security(("bearer" = [])),
    params(("id" = String, Path, description = "Push token id")),
    responses(
        (status = 204, description = "Revoked"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such token in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn revoke_token(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    st.store.revoke_push_token(&g.tenant_id, &id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The push token's grant; unknown tokens count as failed authentications of `ip`.
async fn grant(st: &AppState, ip: ClientIp, token: &str) -> Result<PushGrant, ApiError> {
    st.auth_limiter.check(ip.0).map_err(ApiError::too_many_failures)?;
    match st.store.push_token_by_hash(&hash_key(token)).await? {
        Some(g) => Ok(g),
        None => {
            st.auth_limiter.failed(ip.0);
            Err(ApiError::NotFound("unknown or revoked push token".into()))
        }
    }
}

/// Sensor Logger's HTTP Push message.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(rename_all = "camelCase")]
pub struct SensorLoggerMessage {
    pub message_id: u64,
    pub session_id: String,
    #[serde(default)]
    pub device_id: Option<String>,
    #[serde(default)]
    pub payload: Vec<SensorLoggerRecord>,
}

#[derive(Debug, Deserialize, ToSchema)]
pub struct SensorLoggerRecord {
    pub name: String,
    /// UTC epoch nanoseconds.
    pub time: i64,
    #[serde(default)]
    #[schema(value_type = Object)]
    pub values: serde_json::Map<String, serde_json::Value>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct PushAck {
    pub session_id: String,
    #[serde(flatten)]
    pub batch: BatchAck,
    /// Records of sensors the live path does not use, by name.
    pub ignored: BTreeMap<String, u64>,
}

fn num(v: &serde_json::Map<String, serde_json::Value>, k: &str) -> Option<f64> {
    v.get(k).and_then(|x| x.as_f64().or_else(|| x.as_str().and_then(|s| s.parse().ok())))
}

/// Sensor Logger records → a live batch: compass → azimuth, barometer → pressure,
/// location → GNSS. Raw IMU is not part of the live path and is counted as ignored.
/// Records at implausible times (Sensor Logger's are UTC) are refused, naming the record.
/// Pure (public for the fuzz harness); the batch still goes through `store_batch`'s checks.
pub fn sensorlogger_batch(m: &SensorLoggerMessage, now: f64) -> Result<(Batch, BTreeMap<String, u64>), ApiError> {
    if m.session_id.is_empty() || m.session_id.len() > 200 {
        return Err(ApiError::invalid_field("sessionId", "sessionId must be 1–200 characters"));
    }
    let mut b = Batch { seq: m.message_id, ..Default::default() };
    let mut ignored = BTreeMap::new();
    for (i, r) in m.payload.iter().enumerate() {
        let t = r.time as f64 / 1e9;
        let used = matches!(r.name.to_ascii_lowercase().as_str(), "compass" | "barometer" | "location");
        if let Some(why) = used.then(|| crate::times::unix_problem(t, now)).flatten() {
            let field = format!("payload[{i}].time");
            return Err(ApiError::invalid_field(field.clone(), format!("{field}: time {why} (UTC epoch nanoseconds expected)")));
        }
        let v = &r.values;
        let used = match r.name.to_ascii_lowercase().as_str() {
            "compass" => num(v, "magneticBearing").map(|az| b.azimuth.push(LiveAzimuth { t, azimuth_deg: az, pitch_deg: None, roll_deg: None })),
            "barometer" => num(v, "pressure").map(|hpa| b.pressure.push(LivePressure { t, hpa })),
            "location" => num(v, "latitude").zip(num(v, "longitude")).map(|(lat, lon)| {
                b.gnss.push(LiveGnss {
                    t,
                    lat,
                    lon,
                    accuracy_m: num(v, "horizontalAccuracy"),
                    altitude_m: num(v, "altitude"),
                    speed_mps: num(v, "speed").filter(|s| *s >= 0.0),
                    bearing_deg: num(v, "bearing").filter(|s| *s >= 0.0),
                    provider: Some("sensorlogger".into()),
                })
            }),
            _ => None,
        };
        if used.is_none() {
            *ignored.entry(r.name.clone()).or_default() += 1;
        }
    }
    Ok((b, ignored))
}

#[utoipa::path(post, path = "/v1/push/sensorlogger/{token}", tag = "push",
    params(("token" = String, Path, description = "Push token")),
    request_body = SensorLoggerMessage,
    responses(
        (status = 200, description = "Stored as batch `messageId` of the app session's Krok session", body = PushAck),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown or revoked token", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session holds an uploaded log", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn sensorlogger(
    State(st): State<AppState>,
    ip: ClientIp,
    Path(token): Path<String>,
    Json(m): Json<SensorLoggerMessage>,
) -> Result<Json<PushAck>, ApiError> {
    let g = grant(&st, ip, &token).await?;
    let (batch, ignored) = sensorlogger_batch(&m, crate::times::now_s())?;
    let ses = st.store.push_session(&g, &format!("sensorlogger:{}", m.session_id)).await?;
    let ack = store_batch(&st, &g.tenant_id, &ses.id, &batch, None).await?;
    Ok(Json(PushAck { session_id: ses.id, batch: ack, ignored }))
}

/// OsmAnd / Traccar client parameters (query string).
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct OsmandQuery {
    /// The app's device id.
    pub id: String,
    pub lat: f64,
    pub lon: f64,
    /// Unix seconds (or milliseconds, if above 1e11).
    pub timestamp: Option<f64>,
    pub accuracy: Option<f64>,
    pub altitude: Option<f64>,
    /// Knots in the Traccar protocol.
    pub speed: Option<f64>,
    pub bearing: Option<f64>,
}

/// OsmAnd / Traccar client fields as a POST sends them: in the query or as a form body
/// (a body field wins).
#[derive(Debug, Default, Deserialize, IntoParams, ToSchema)]
#[into_params(parameter_in = Query)]
pub struct OsmandFields {
    pub id: Option<String>,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub timestamp: Option<f64>,
    pub accuracy: Option<f64>,
    pub altitude: Option<f64>,
    pub speed: Option<f64>,
    pub bearing: Option<f64>,
}

impl OsmandFields {
    fn or(self, q: OsmandFields) -> OsmandFields {
        OsmandFields {
            id: self.id.or(q.id),
            lat: self.lat.or(q.lat),
            lon: self.lon.or(q.lon),
            timestamp: self.timestamp.or(q.timestamp),
            accuracy: self.accuracy.or(q.accuracy),
            altitude: self.altitude.or(q.altitude),
            speed: self.speed.or(q.speed),
            bearing: self.bearing.or(q.bearing),
        }
    }

    fn required(self) -> Result<OsmandQuery, ApiError> {
        let missing = |f: &str| ApiError::invalid_field(f, format!("`{f}` is required (query or form field)"));
        Ok(OsmandQuery {
            id: self.id.ok_or_else(|| missing("id"))?,
            lat: self.lat.ok_or_else(|| missing("lat"))?,
            lon: self.lon.ok_or_else(|| missing("lon"))?,
            timestamp: self.timestamp,
            accuracy: self.accuracy,
            altitude: self.altitude,
            speed: self.speed,
            bearing: self.bearing,
        })
    }
}

#[utoipa::path(post, path = "/v1/push/osmand/{token}", tag = "push",
    params(("token" = String, Path, description = "Push token"), OsmandFields),
    request_body(content = Option<OsmandFields>, content_type = "application/x-www-form-urlencoded", description = "The fields as a form (optional: they may be in the query)"),
    responses(
        (status = 200, description = "Stored as one GNSS fix; seq is the fix time in ms", body = PushAck),
        (status = 400, description = "Bad query or form", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown or revoked token", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session holds an uploaded log", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid or missing field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn osmand(
    State(st): State<AppState>,
    ip: ClientIp,
    Path(token): Path<String>,
    Query(q): Query<OsmandFields>,
    body: axum::body::Bytes,
) -> Result<Json<PushAck>, ApiError> {
    osmand_fix(&st, ip, &token, osmand_fields(q, &body)?).await
}

/// The OsmAnd POST's fields: the form body's over the query's, the required ones present.
/// Pure (public for the fuzz harness).
pub fn osmand_fields(query: OsmandFields, body: &[u8]) -> Result<OsmandQuery, ApiError> {
    let form: OsmandFields = if body.is_empty() {
        OsmandFields::default()
    } else {
        serde_urlencoded::from_bytes(body).map_err(|e| ApiError::bad_request(crate::error::clip_detail(format!("form body: {e}"))))?
    };
    form.or(query).required()
}

/// The same as the POST: OsmAnd's and Traccar's clients may send either.
#[utoipa::path(get, path = "/v1/push/osmand/{token}", tag = "push",
    params(("token" = String, Path, description = "Push token"), OsmandQuery),
    responses(
        (status = 200, description = "Stored as one GNSS fix; seq is the fix time in ms", body = PushAck),
        (status = 400, description = "Bad query", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "Unknown or revoked token", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session holds an uploaded log", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn osmand_get(State(st): State<AppState>, ip: ClientIp, Path(token): Path<String>, Query(q): Query<OsmandQuery>) -> Result<Json<PushAck>, ApiError> {
    osmand_fix(&st, ip, &token, q).await
}

async fn osmand_fix(st: &AppState, ip: ClientIp, token: &str, q: OsmandQuery) -> Result<Json<PushAck>, ApiError> {
    let st = st.clone();
    let g = grant(&st, ip, token).await?;
    let batch = osmand_batch(&q, crate::times::now_s())?;
    let ses = st.store.push_session(&g, &format!("osmand:{}", q.id)).await?;
    let ack = store_batch(&st, &g.tenant_id, &ses.id, &batch, None).await?;
    Ok(Json(PushAck { session_id: ses.id, batch: ack, ignored: BTreeMap::new() }))
}

/// One OsmAnd / Traccar fix as a live batch (`seq`: the fix time in ms); `now`, Unix
/// seconds, is the time of a fix without one. Pure (public for the fuzz harness); the batch
/// still goes through `store_batch`'s checks.
pub fn osmand_batch(q: &OsmandQuery, now: f64) -> Result<Batch, ApiError> {
    if q.id.is_empty() || q.id.len() > 200 {
        return Err(ApiError::invalid_field("id", "id must be 1–200 characters"));
    }
    let t = match q.timestamp {
        Some(ts) if ts > 1e11 => ts / 1000.0,
        Some(ts) => ts,
        None => now,
    };
    // OsmAnd and Traccar always send Unix time.
    if let Some(why) = crate::times::unix_problem(t, now) {
        return Err(ApiError::invalid_field("timestamp", format!("timestamp: {why}")));
    }
    let fix = LiveGnss {
        t,
        lat: q.lat,
        lon: q.lon,
        accuracy_m: q.accuracy,
        altitude_m: q.altitude,
        speed_mps: q.speed.map(|k| k * 0.514_444).filter(|s| *s >= 0.0),
        bearing_deg: q.bearing,
        provider: Some("osmand".into()),
    };
    Ok(Batch { seq: (t * 1000.0).round() as u64, gnss: vec![fix], ..Default::default() })
}
