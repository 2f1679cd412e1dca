//! Tracks kept in the database (issue 13): what `GET /v1/sessions/{id}/track` and `/report`
//! serve, per session × system × strategy, with what it was made from. A request is served
//! from memory, else from the table while the row is fresh (same session rev, engine
//! version and options, not marked stale), else computed and written back. A background
//! loop keeps every session's default PDR track fresh, so new batches, a new engine version
//! or a changed aid recompute it without a request, and queries across sessions read it.

use crate::compute::{self, MadeWith};
use crate::error::ApiError;
use crate::model::{SessionRec, Source, TrackRow, now_ms};
use crate::routes::tracks::{AidUsed, WallsUsed};
use crate::state::AppState;
use crate::track_cache::{TrackEntry, TrackKey};
use krok_engine::correct::{CorrectionNote, Strategy};
use krok_engine::{System, Track, eval};
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

/// Bumped when what the server stores of a track changes (its layout or how it is made
/// beyond the engine), so rows written before are recomputed. 2: the walls' plan check;
/// 3: the WiFi fixes' verdicts.
const STORED_FORMAT: u32 = 3;

/// What a stored row must have been made by to be served.
pub fn engine_version() -> String {
    format!("{}+s{STORED_FORMAT}", krok_engine::VERSION)
}

/// (session id, rev, system or "" for the session's default, strategy, options hash).
pub type ServedKey = (String, i64, String, String, String);

/// A served track and its report, as stored (gzip JSON in `tracks.output_gz`).
#[derive(Debug, Serialize, Deserialize)]
pub struct Served {
    /// The corrected track (the PDR track for `pdr`), its correction note in `track.correction`.
    pub track: Track,
    /// `Track::correction` is not serialized with the track; kept here.
    correction: Option<CorrectionNote>,
    pub diagnostics: serde_json::Value,
    pub gnss_fixes: serde_json::Value,
    /// Rows of format 2 and before have none (they are recomputed before they are served).
    #[serde(default)]
    pub wifi_fixes: Vec<krok_engine::correct::WifiFix>,
    pub walls: Option<WallsUsed>,
    pub wifi_device_offset_db: Option<f64>,
    pub aids: Vec<AidUsed>,
    #[serde(default)]
    pub drift: Option<krok_engine::correct::DriftFit>,
    /// The track scored against the session's checkpoints, or why it cannot be.
    pub evaluation: Result<serde_json::Value, String>,
}

impl Served {
    fn approx_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + std::mem::size_of_val(&self.track.points[..]) * 2 + std::mem::size_of_val(&self.wifi_fixes[..]) + 4096
    }
}

/// One point as stored for queries across sessions.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct StoredPoint {
    /// Seconds on the log's clock.
    pub t: f64,
    /// Unix seconds, when the log's clock maps to UTC.
    pub unix: Option<f64>,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub east_m: f64,
    pub north_m: f64,
    pub up_m: Option<f64>,
    pub floor: Option<i32>,
    pub heading_deg: f64,
}

/// The session's track of `system` (`None`: its default) corrected by `strategy`, with its
/// report: from memory, the table, or computed (and stored).
pub async fn served(state: &AppState, rec: &SessionRec, system: Option<System>, strategy: Strategy) -> Result<Arc<Served>, ApiError> {
    let with = compute::made_with(state, rec).await?;
    served_from(state, rec, &with, system, strategy, true).await
}

/// As [`served`], with the options read once by the caller; the refresh loop skips the
/// memory cache, which may hold what the table does not (a write that failed, a row marked
/// stale under an unchanged key).
async fn served_from(
    state: &AppState,
    rec: &SessionRec,
    with: &MadeWith,
    system: Option<System>,
    strategy: Strategy,
    use_cache: bool,
) -> Result<Arc<Served>, ApiError> {
    let hash = with.hash.clone();
    let (sys, strat) = (system.map(|s| s.to_string()), strategy.to_string());
    let key = TrackKey::Served((rec.id.clone(), rec.rev, sys.clone().unwrap_or_default(), strat.clone(), hash.clone()));
    if let Some(s) = state.tracks.served(&key).filter(|_| use_cache) {
        state.metrics.track_cache_hits.fetch_add(1, Relaxed);
        return Ok(s);
    }
    let version = engine_version();
    let row = state.store.get_track(&rec.id, sys.as_deref(), &strat).await?;
    // The first default track of an uploaded log's rev: its walker learns from it first
    // (once per upload, wherever it is computed: the refresh loop, or a request that came
    // before it). The session's own track does not use its own calibration, so `with` holds.
    let first_of_upload = system.is_none() && strategy == Strategy::Pdr && rec.source == Source::Upload && row.as_ref().is_none_or(|r| r.rev != rec.rev);
    if let Some(row) = row {
        let fresh = row.rev == rec.rev && row.engine_version == version && !row.stale && row.options_hash == hash;
        match row.output_gz {
            Some(gz) if fresh => match compute::blocking(move || decode::<Served>(&gz)).await? {
                Ok(mut s) => {
                    s.track.correction = s.correction.clone();
                    state.metrics.tracks_from_table.fetch_add(1, Relaxed);
                    tracing::debug!(session = %rec.id, system = %row.system, strategy = %strat, rev = rec.rev, "track served from the table");
                    let s = Arc::new(s);
                    let weight = s.approx_bytes();
                    state.tracks.put_weighted(key, TrackEntry::Served(s.clone()), weight);
                    return Ok(s);
                }
                // Recomputed and written over below.
                Err(e) => tracing::warn!(session = %rec.id, "stored track unreadable, recomputing: {e}"),
            },
            _ => {
                let why = if row.error.is_some() && fresh { "no track last time" } else { "stale" };
                tracing::debug!(session = %rec.id, strategy = %strat, row_rev = row.rev, rev = rec.rev, engine = %row.engine_version, why, "stored track not served");
            }
        }
    }
    if first_of_upload && rec.walker_id.is_some() {
        // A calibration that cannot be made is only logged: the track is made either way.
        if let Err(e) = compute::calibrate_walker_from(state, rec, with).await {
            tracing::info!(session = %rec.id, "no step-length calibration from this upload: {e}");
        }
    }
    // A live session's default PDR track: extended from its new batches where it can be.
    let live = if system.is_none() && strategy == Strategy::Pdr { crate::live_tracks::default_track(state, rec, with).await? } else { None };
    let (ses, pdr, c) = match live {
        Some((ses, pdr)) => {
            let c = compute::correct_pdr(ses.clone(), pdr.clone()).await?;
            (ses, pdr, c)
        }
        None => compute::corrected_with(state, rec, system, strategy, with).await?,
    };
    let is_default = c.track.system == compute::default_system(&ses);
    let evaluation = eval::evaluate(&c.track, &ses.checkpoints).map(|e| to_json(&e)).map_err(|e| e.to_string());
    let served = Served {
        correction: c.track.correction.clone(),
        track: c.track,
        diagnostics: to_json(&pdr.diagnostics),
        gnss_fixes: to_json(&c.gnss),
        wifi_fixes: c.wifi.clone(),
        walls: c.walls.map(|w| WallsUsed {
            steps_constrained: w.steps_constrained,
            steps_through_walls: w.steps_through_walls,
            respreads: w.respreads,
            walked_before_m: w.walked_before_m,
            walked_after_m: w.walked_after_m,
            steps_on_plan: w.steps_on_plan,
            steps_contradicted: w.steps_contradicted,
            plan_trust: w.plan_trust,
        }),
        wifi_device_offset_db: c.wifi_device_offset_db,
        aids: c.aids.iter().map(|a| AidUsed { aid: a.aid.to_string(), offered: a.offered, used: a.used, median_sd_m: a.median_sd_m }).collect(),
        drift: c.drift,
        evaluation,
    };
    let served = Arc::new(served);
    let s2 = served.clone();
    let mut row = compute::blocking(move || row_of(&s2)).await??;
    row.session_id = rec.id.clone();
    row.strategy = strat;
    row.is_default = is_default;
    row.options_hash = hash;
    row.rev = rec.rev;
    row.engine_version = version;
    match state.store.put_track(&row).await {
        Ok(true) => {
            state.metrics.tracks_stored.fetch_add(1, Relaxed);
            tracing::debug!(session = %rec.id, system = %row.system, strategy = %row.strategy, rev = rec.rev, "track computed and stored");
        }
        Ok(false) => tracing::debug!(session = %rec.id, rev = rec.rev, "track not stored: the session changed meanwhile"),
        // Served anyway: the next request computes it again.
        Err(e) => tracing::warn!(session = %rec.id, "track not stored: {e}"),
    }
    let weight = served.approx_bytes();
    state.tracks.put_weighted(key, TrackEntry::Served(served.clone()), weight);
    Ok(served)
}

/// The row of a served track (session, rev, options filled in by the caller).
fn row_of(s: &Served) -> Result<TrackRow, ApiError> {
    let t = &s.track;
    let points: Vec<StoredPoint> = t
        .points
        .iter()
        .map(|p| {
            let ll = t.lat_lon(p);
            StoredPoint {
                t: p.t,
                unix: t.unix_time(p),
                lat: ll.map(|l| l.0),
                lon: ll.map(|l| l.1),
                east_m: p.east_m,
                north_m: p.north_m,
                up_m: p.up_m,
                floor: p.floor,
                heading_deg: p.heading_deg,
            }
        })
        .collect();
    let times: Vec<f64> = points.iter().filter_map(|p| p.unix).collect();
    let lls: Vec<(f64, f64)> = points.iter().filter_map(|p| p.lat.zip(p.lon)).collect();
    let fold = |f: fn(f64, f64) -> f64, v: &mut dyn Iterator<Item = f64>| v.reduce(f);
    let bbox = match (
        fold(f64::min, &mut lls.iter().map(|l| l.1)),
        fold(f64::min, &mut lls.iter().map(|l| l.0)),
        fold(f64::max, &mut lls.iter().map(|l| l.1)),
        fold(f64::max, &mut lls.iter().map(|l| l.0)),
    ) {
        (Some(a), Some(b), Some(c), Some(d)) => Some([a, b, c, d]),
        _ => None,
    };
    Ok(TrackRow {
        system: t.system.to_string(),
        computed_ms: now_ms(),
        t_start: times.iter().copied().reduce(f64::min),
        t_end: times.iter().copied().reduce(f64::max),
        bbox,
        n_points: points.len() as i64,
        points_gz: Some(encode(&points)?),
        output_gz: Some(encode(s)?),
        ..TrackRow::default()
    })
}

/// The stored points of a query hit.
pub fn points_of(row: &TrackRow) -> Result<Vec<StoredPoint>, ApiError> {
    match &row.points_gz {
        Some(gz) => decode(gz),
        None => Ok(Vec::new()),
    }
}

fn encode<T: Serialize + ?Sized>(v: &T) -> Result<Vec<u8>, ApiError> {
    let json = serde_json::to_vec(v).map_err(|e| ApiError::Internal(format!("track not serializable: {e}")))?;
    let mut gz = flate2::write::GzEncoder::new(Vec::with_capacity(json.len() / 4), flate2::Compression::fast());
    gz.write_all(&json).and_then(|_| gz.finish()).map_err(|e| ApiError::Internal(format!("gzip: {e}")))
}

fn decode<T: serde::de::DeserializeOwned>(gz: &[u8]) -> Result<T, ApiError> {
    let mut json = Vec::new();
    flate2::read::GzDecoder::new(gz).read_to_end(&mut json).map_err(|e| ApiError::Internal(format!("stored track is corrupt: {e}")))?;
    serde_json::from_slice(&json).map_err(|e| ApiError::Internal(format!("stored track is corrupt: {e}")))
}

/// Serialize to a JSON value; NaN (no data) becomes null.
fn to_json<T: Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// After a session's data changed: wake the refresh loop (it waits a moment, so a burst of
/// batches is one recomputation).
pub fn data_changed(state: &AppState) {
    state.track_jobs.notify_one();
}

/// A site's radio map or floor plan changed: the tracks of its sessions are stale (the
/// strategies using them come out differently; marking all is simpler than knowing which).
pub async fn aids_changed(state: &AppState, tenant_id: &str, site: &str) -> Result<(), ApiError> {
    let n = state.store.mark_tracks_stale(tenant_id, Some(site), None).await?;
    state.tracks.clear();
    tracing::debug!(site, n, "stored tracks marked stale");
    data_changed(state);
    Ok(())
}

/// A walker's profile or calibration changed: its sessions' stored tracks are stale (served
/// tracks check the options hash anyway; this is for the refresh loop and the queries).
pub async fn walker_changed(state: &AppState, tenant_id: &str, walker_id: &str) -> Result<(), ApiError> {
    let n = state.store.mark_tracks_stale(tenant_id, None, Some(walker_id)).await?;
    tracing::debug!(walker = walker_id, n, "stored tracks marked stale");
    data_changed(state);
    Ok(())
}

/// How long the refresh loop waits after a wake-up before it looks (batches coalesce).
const DEBOUNCE: Duration = Duration::from_millis(500);
/// How often it looks without being woken (an engine version change at start, rows a
/// crash left stale, aids that changed).
const IDLE: Duration = Duration::from_secs(5);

/// Start the loop that keeps every session's default PDR track fresh in the table.
pub fn spawn_refresh(state: AppState) {
    // Woken by every session change the store tells of too: on PostgreSQL those of other
    // processes, so a `krok worker` takes an upload to a replica at once, not on its next pass.
    let mut changes = state.store.session_changes();
    let (wake, mut closing) = (state.track_jobs.clone(), state.closing.clone());
    tokio::spawn(async move {
        loop {
            tokio::select! {
                c = changes.recv() => match c {
                    Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => wake.notify_one(),
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
                },
                _ = closing.changed() => return,
            }
        }
    });
    tokio::spawn(async move {
        let mut closing = state.closing.clone();
        // Once a round has started, its later passes do not wait again: under steady load
        // every session due still gets its refresh once per wait, however many there are.
        let mut more = false;
        loop {
            // Live batches first (see `ingest_pressure`).
            if !more {
                crate::ingest_pressure::defer_while_busy(&state).await;
                if *state.closing.borrow() {
                    return;
                }
            }
            // A full pass that got through: more may wait (a new engine version marks every
            // row), so go on at once.
            more = refresh_some(&state).await == PASS;
            if more {
                tokio::task::yield_now().await;
                continue;
            }
            tokio::select! {
                _ = state.track_jobs.notified() => tokio::time::sleep(DEBOUNCE).await,
                _ = tokio::time::sleep(IDLE) => {}
                _ = closing.changed() => return,
            }
            if *closing.borrow() {
                return;
            }
        }
    });
}

/// Sessions one pass of the refresh loop looks at.
const PASS: usize = 32;

/// One pass over the sessions whose default track is missing or stale; how many it settled
/// (refreshed, or recorded as making no track).
async fn refresh_some(state: &AppState) -> usize {
    let version = engine_version();
    let grown_before = now_ms() - state.live_track_refresh.as_millis() as i64;
    let todo = match state.store.tracks_to_refresh(&version, grown_before, PASS as i64).await {
        Ok(t) => t,
        Err(e) => {
            tracing::warn!("finding stale tracks: {e}");
            return 0;
        }
    };
    let mut settled = 0;
    for (tenant, sid) in todo {
        let rec = match state.store.get_session(&tenant, &sid).await {
            Ok(r) => r,
            // Deleted meanwhile.
            Err(crate::store::StoreError::NotFound(_)) => continue,
            Err(e) => {
                tracing::warn!(session = %sid, "refreshing its track: {e}");
                return settled;
            }
        };
        let with = match compute::made_with(state, &rec).await {
            Ok(w) => w,
            Err(e) => {
                tracing::warn!(session = %sid, "refreshing its track: {e}");
                return settled;
            }
        };
        settled += 1;
        match served_from(state, &rec, &with, None, Strategy::Pdr, false).await {
            Ok(_) => tracing::info!(session = %sid, rev = rec.rev, "stored track refreshed"),
            // A limit reached for now: retried on the next pass.
            Err(e @ (ApiError::Unavailable { .. } | ApiError::TooManyRequests { .. })) => {
                settled -= 1;
                tracing::info!(session = %sid, "track refresh deferred: {e}")
            }
            // The session makes no track at this rev: say so in the table, so it is not
            // tried again until its data changes.
            Err(e) => {
                tracing::info!(session = %sid, rev = rec.rev, "session makes no track: {e}");
                let row = TrackRow {
                    session_id: sid.clone(),
                    strategy: Strategy::Pdr.to_string(),
                    is_default: true,
                    options_hash: with.hash.clone(),
                    rev: rec.rev,
                    engine_version: version.clone(),
                    computed_ms: now_ms(),
                    error: Some(e.to_string()),
                    ..TrackRow::default()
                };
                if let Err(e) = state.store.put_track(&row).await {
                    tracing::warn!(session = %sid, "storing that it makes no track: {e}");
                }
            }
        }
    }
    settled
}
