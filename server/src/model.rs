//! Resources as the API shows them (and the store returns them).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Tenant {
    pub id: String,
    pub name: String,
    pub created_at: String,
}

/// A newly made API key: `key` is shown this once and never again.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NewKey {
    pub id: String,
    pub tenant_id: String,
    pub admin: bool,
    pub key: String,
    pub created_at: String,
    /// When the key stops working (RFC 3339); absent: never.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expires_at: Option<String>,
}

/// An API key as listed (never the key itself: only its hash is stored).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct KeyInfo {
    pub id: String,
    pub tenant_id: String,
    pub admin: bool,
    pub label: Option<String>,
    pub created_at: String,
    /// When the key stops working (RFC 3339); absent: never.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expires_at: Option<String>,
    /// Whether it has expired.
    pub expired: bool,
    /// Made at start (`KROK_ADMIN_KEY`, or generated at first start): a new `KROK_ADMIN_KEY`
    /// retires it.
    pub bootstrap: bool,
}

/// What a presented key grants.
#[derive(Debug, Clone)]
pub struct KeyGrant {
    pub key_id: String,
    pub tenant_id: String,
    pub admin: bool,
    /// Unix ms after which the key is refused; `None`: never.
    pub expires_ms: Option<i64>,
}

impl KeyGrant {
    pub fn expired(&self, now_ms: i64) -> bool {
        self.expires_ms.is_some_and(|e| now_ms >= e)
    }
}

/// A key to store (its hash).
pub struct NewKeyRec<'a> {
    pub tenant_id: &'a str,
    pub admin: bool,
    pub label: Option<&'a str>,
    pub hash: &'a [u8],
    pub expires_ms: Option<i64>,
    pub bootstrap: bool,
}

/// A walker and their step-length profile: `L = (a + b·f) · height_m / 1.75 · calibration.scale`
/// (f = step frequency, Hz; the height factor is 1 when the height is not known).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Walker {
    pub id: String,
    pub name: String,
    pub step_a: f64,
    pub step_b: f64,
    /// Stature, metres (the step-length model is for a 1.75 m walker).
    pub height_m: Option<f64>,
    /// What the walker's own sessions said of their step length.
    pub calibration: WalkerCalibration,
    pub created_at: String,
}

/// The evidence behind a walker's step-length scale: every session of the walker with its own
/// truth (checkpoints, or good GNSS fixes, or else a fused track that the site's radio map or
/// floor plan moved) records true / PDR distance over its stretches of known length when its
/// log is uploaded; the walker's sessions use their distance-weighted
/// mean, shrunk towards 1 by a prior worth [`CALIBRATION_PRIOR_M`] of walking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct WalkerCalibration {
    pub sessions: i64,
    /// True distance of the stretches used, metres.
    pub true_distance_m: f64,
    /// The factor on the profile's step lengths.
    pub scale: f64,
}

/// Metres of walking the profile itself is worth against the sessions' evidence: one
/// calibrated stretch of 15 m moves the scale a quarter of the way.
pub const CALIBRATION_PRIOR_M: f64 = 50.0;

impl WalkerCalibration {
    /// From the sums over a walker's calibrations: n, Σ D, Σ scale·D.
    pub fn from_sums(sessions: i64, distance_m: f64, scaled_m: f64) -> Self {
        WalkerCalibration { sessions, true_distance_m: distance_m, scale: (CALIBRATION_PRIOR_M + scaled_m) / (CALIBRATION_PRIOR_M + distance_m) }
    }
}

/// What a walker's profile is made of (the calibration is derived, not set).
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerProfile {
    pub name: String,
    pub step_a: f64,
    pub step_b: f64,
    pub height_m: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// Nothing yet.
    None,
    /// A log was uploaded.
    Upload,
    /// Fed by live batches.
    Live,
}

impl Source {
    pub fn as_str(self) -> &'static str {
        match self {
            Source::None => "none",
            Source::Upload => "upload",
            Source::Live => "live",
        }
    }
    pub fn parse(s: &str) -> Source {
        match s {
            "upload" => Source::Upload,
            "live" => Source::Live,
            _ => Source::None,
        }
    }
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SessionRec {
    pub id: String,
    pub walker_id: Option<String>,
    pub device: Option<String>,
    pub site: Option<String>,
    /// The floor the walk starts on (its floor plan is `/v1/sites/{site}/floors/{floor}/plan`);
    /// an uploaded log that names its site and floor (MSFT) fills them when unset.
    pub floor: Option<String>,
    pub start_lat: Option<f64>,
    pub start_lon: Option<f64>,
    /// Altitude of the start, metres (see `CreateSession::start_alt_m`).
    pub start_alt_m: Option<f64>,
    pub created_at: String,
    pub source: Source,
    /// Steps received in live batches.
    pub steps_total: i64,
    /// Bumped on every data change.
    pub rev: i64,
    /// The walk at a glance, from its default track (PDR, the default system); absent until
    /// a track of the session was computed (after an upload, a process running jobs computes
    /// it within a moment, or a request for the track does). Its `rev` says which revision it
    /// describes: a live session's may lag behind, and while it differs from the session's
    /// `rev` the track of the new data is still queued.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub summary: Option<SessionSummary>,
    #[serde(skip)]
    pub created_ms: i64,
    #[serde(skip)]
    pub tenant_id: String,
}

/// A session's walk at a glance, for the listing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SessionSummary {
    /// The session revision it was computed from.
    pub rev: i64,
    /// The system of the track (`a` or `b`).
    pub system: String,
    /// First to last point of the track, seconds.
    pub duration_s: f64,
    pub steps: usize,
    /// Sum of the step lengths, metres.
    pub distance_m: f64,
    /// The session's walker by name, else who the log says walked.
    pub walker: Option<String>,
    /// The track's start on the log's own clock, seconds.
    pub start_t: Option<f64>,
    /// The same instant in UTC (RFC 3339), where the log's clock maps to UTC.
    pub start_utc: Option<String>,
    /// Scored checkpoints (all but the first); 0 when the log has none.
    pub checkpoints: usize,
    /// Median error at the scored checkpoints, metres.
    pub error_median_m: Option<f64>,
    /// Error at the last checkpoint, metres.
    pub error_end_m: Option<f64>,
}

pub struct NewSession {
    pub walker_id: Option<String>,
    pub device: Option<String>,
    pub site: Option<String>,
    pub floor: Option<String>,
    pub start: Option<(f64, f64)>,
    pub start_alt_m: Option<f64>,
}

/// Filters and page of a session listing.
pub struct SessionFilter {
    pub device: Option<String>,
    pub from_ms: Option<i64>,
    pub to_ms: Option<i64>,
    pub after_seq: i64,
    pub limit: i64,
}

/// A stored log, compressed.
pub struct StoredLog {
    pub name: String,
    pub content_type: String,
    pub format: String,
    pub size: i64,
    pub gz: Vec<u8>,
}

/// A live batch to store.
pub struct NewBatch<'a> {
    pub seq: i64,
    pub body: &'a str,
    pub steps: i64,
    /// Earliest and latest record time, session clock; `None` without timed records.
    pub range: Option<(f64, f64)>,
}

/// What storing a batch did.
#[derive(Debug, Clone, Copy)]
pub struct BatchOutcome {
    pub duplicate: bool,
    pub steps_total: i64,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PushToken {
    pub id: String,
    pub device: String,
    pub walker_id: Option<String>,
    /// The token, shown this once; it goes in the push URL.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    pub created_at: String,
}

#[derive(Debug, Clone)]
pub struct PushGrant {
    pub token_id: String,
    pub tenant_id: String,
    pub device: String,
    pub walker_id: Option<String>,
}

/// A stored evaluation job.
#[derive(Debug, Clone)]
pub struct EvaluationRec {
    pub id: String,
    pub tenant_id: String,
    pub status: String,
    pub request_json: String,
    pub done: i64,
    pub total: i64,
    pub result_json: Option<String>,
    pub error: Option<String>,
    pub created_at: String,
    pub updated_at: String,
}

pub fn rfc3339(ms: i64) -> String {
    time::OffsetDateTime::from_unix_timestamp_nanos(ms as i128 * 1_000_000)
        .ok()
        .and_then(|t| t.format(&time::format_description::well_known::Rfc3339).ok())
        .unwrap_or_default()
}

pub fn now_ms() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as i64)
}

/// A stored floor plan: the GeoJSON as uploaded and the extent of its coordinates.
#[derive(Debug, Clone)]
pub struct FloorPlan {
    pub site: String,
    pub floor: String,
    pub geojson: String,
    pub bbox: [f64; 4],
    pub width_m: Option<f64>,
    pub height_m: Option<f64>,
    pub updated_ms: i64,
}

/// One floor of a site, as listed (without the plan itself).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FloorInfo {
    pub floor: String,
    /// Extent of the plan's coordinates: [min_x, min_y, max_x, max_y] (lon/lat or metres).
    pub bbox: [f64; 4],
    /// Metric size of the bbox (east–west), when the plan is in lon/lat and it was given.
    pub width_m: Option<f64>,
    /// Metric size of the bbox (south–north).
    pub height_m: Option<f64>,
    /// Bytes of GeoJSON.
    pub size: i64,
    pub updated_at: String,
}

/// One stored track (table `tracks`): what it was made from, where and when it is, and the
/// served output. `output_gz`/`points_gz` are `None` on an error row (and in query hits,
/// which carry only the points).
#[derive(Debug, Clone, Default)]
pub struct TrackRow {
    pub session_id: String,
    pub system: String,
    pub strategy: String,
    pub is_default: bool,
    pub options_hash: String,
    pub rev: i64,
    pub engine_version: String,
    pub stale: bool,
    pub computed_ms: i64,
    pub error: Option<String>,
    /// Unix seconds of the first and last point.
    pub t_start: Option<f64>,
    pub t_end: Option<f64>,
    /// min_lon, min_lat, max_lon, max_lat.
    pub bbox: Option<[f64; 4]>,
    pub n_points: i64,
    pub points_gz: Option<Vec<u8>>,
    pub output_gz: Option<Vec<u8>>,
}

/// Which stored default PDR tracks a query across sessions wants (all `None`: any).
#[derive(Debug, Clone, Default)]
pub struct TrackFilter {
    pub site: Option<String>,
    pub floor: Option<String>,
    pub walker_id: Option<String>,
    pub device: Option<String>,
    /// Tracks overlapping [from, to] (Unix seconds).
    pub from_unix: Option<f64>,
    pub to_unix: Option<f64>,
    /// min_lon, min_lat, max_lon, max_lat: tracks whose bbox overlaps it.
    pub bbox: Option<[f64; 4]>,
    pub after_seq: i64,
    pub limit: i64,
}

/// A stored track found by [`TrackFilter`], with its session's place and people.
#[derive(Debug, Clone)]
pub struct TrackHit {
    pub seq: i64,
    pub site: Option<String>,
    pub floor: Option<String>,
    pub walker_id: Option<String>,
    pub device: Option<String>,
    /// The session's rev now (the track's `rev` may lag behind while it is refreshed).
    pub session_rev: i64,
    pub track: TrackRow,
}
