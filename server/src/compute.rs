//! From stored data to the engine: rebuild a session (uploaded log or live batches) and make
//! its track, caching both by the session's revision.

use crate::error::ApiError;
use crate::model::{SessionRec, SessionSummary, Source};
use crate::state::AppState;
use crate::track_cache::{TrackEntry, TrackKey};
use krok_engine::correct::{self, Aids, CorrectOptions, Corrected, FloorPlan, RadioMap, Strategy};
use krok_engine::ingest::{self, IngestOptions, LogInput};
use krok_engine::live::{self, Batch};
use krok_engine::pipeline::{self, Start, TrackOptions, TrackOutput};
use krok_engine::step_length::StepLengthModel;
use krok_engine::{Session, System};
use std::io::Read;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;

/// Run CPU-heavy engine work off the async threads.
pub async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| ApiError::Internal(format!("engine task failed: {e}")))
}

pub async fn session(state: &AppState, rec: &SessionRec) -> Result<Arc<Session>, ApiError> {
    let key = (rec.id.clone(), rec.rev);
    if let Some(s) = state.sessions.get(&key) {
        return Ok(s);
    }
    let s = match rec.source {
        Source::None => return Err(ApiError::Conflict("the session has no data yet: upload a log or post batches".into())),
        Source::Upload => {
            let log = state.store.get_log(&rec.id).await?.ok_or_else(|| ApiError::Internal(format!("session {} lost its log", rec.id)))?;
            // Read back under the same memory budget as an upload: the stored blob and the
            // log's bytes first, then what parsing them takes.
            let raw_held = state.memory.hold(log.gz.len() as u64 + log.size.max(0) as u64, "reading the session").await?;
            let (gz, size, name) = (log.gz, log.size, log.name.clone());
            let raw = blocking(move || -> Result<Vec<u8>, ApiError> {
                let mut raw = Vec::with_capacity(size.max(0) as usize);
                flate2::read::GzDecoder::new(&gz[..]).read_to_end(&mut raw).map_err(|e| ApiError::Internal(format!("stored log is corrupt: {e}")))?;
                Ok(raw)
            })
            .await??;
            let (name, raw, parse_held) = crate::routes::logs::hold_for_parse(state, name, raw, "reading the session").await?;
            let max_span_s = state.max_span_s;
            let max_expanded = state.max_expanded;
            let s = blocking(move || -> Result<Session, ApiError> {
                // The track needs no uncalibrated copies; WiFi is kept for the correction
                // strategies.
                let opts = IngestOptions {
                    format: log.format.parse().ok(),
                    strict: false,
                    skip_uncalibrated: true,
                    skip_radio: false,
                    skip_orientation: false,
                    max_expanded: Some(max_expanded),
                };
                let mut ing =
                    ingest::ingest(LogInput::single(name.clone(), raw), &opts).map_err(|e| ApiError::Internal(format!("stored log no longer parses: {e}")))?;
                // The same records as at upload are skipped (a log stored before this check
                // existed is healed by it).
                crate::times::drop_implausible(&mut ing.session, None, &name, false, crate::times::now_s(), max_span_s)
                    .map_err(|e| ApiError::Internal(format!("stored log: {e}")))?;
                Ok(ing.session)
            })
            .await??;
            drop((raw_held, parse_held));
            s
        }
        Source::Live => {
            let bodies = state.store.batches(&rec.id).await?;
            let bytes: u64 = bodies.iter().map(|b| b.len() as u64).sum();
            let _held = state.memory.hold(crate::budget::live_estimate(bytes), "reading the session").await?;
            blocking(move || -> Result<Session, ApiError> {
                let batches = bodies
                    .iter()
                    .map(|b| serde_json::from_str::<Batch>(b))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| ApiError::Internal(format!("stored batch is corrupt: {e}")))?;
                Ok(live::to_session(&batches))
            })
            .await??
        }
    };
    let s = Arc::new(s);
    state.sessions.put_weighted(key, s.clone(), s.approx_bytes());
    Ok(s)
}

/// The engine's "no track" in the API's words: a missing start is given by the session's
/// fields.
pub fn track_error(e: pipeline::PipelineError) -> ApiError {
    match e {
        pipeline::PipelineError::NoStart => ApiError::invalid_field("start_lat", format!("no track: {e}: create the session with start_lat and start_lon")),
        e => ApiError::unprocessable(format!("no track: {e}")),
    }
}

/// The system a track uses when the caller does not say: B needs the raw accelerometer,
/// so sessions with only step events (live ones) get A.
pub fn default_system(s: &Session) -> System {
    if s.accel.len() >= 2 || s.accel_uncal.len() >= 2 { System::B } else { System::A }
}

/// What a session's tracks are made with besides its data: the walker's step model and
/// height (its calibration changes them), the start, the place (which aids apply); read once
/// per request and passed down, with its hash.
pub struct MadeWith {
    /// With system B; the system is a key of its own ([`MadeWith::options`]).
    opts: TrackOptions,
    /// FNV-1a of the options' JSON with the site and floor: stable across builds and
    /// processes (unlike `std`'s hasher), so it keys the memory cache and the stored rows alike.
    pub hash: String,
    /// The floor plan of the session's site and floor, if any: it sites the track (the
    /// declination) and is the `plan` strategies' walls, read once for both.
    plan: Option<Arc<FloorPlan>>,
}

impl MadeWith {
    pub fn options(&self, system: System) -> TrackOptions {
        TrackOptions { system, ..self.opts.clone() }
    }

    /// The session's floor plan, as read with the options.
    pub fn plan(&self) -> Option<Arc<FloorPlan>> {
        self.plan.clone()
    }
}

pub async fn made_with(state: &AppState, rec: &SessionRec) -> Result<MadeWith, ApiError> {
    let plan = floor_plan(state, rec).await?;
    let opts = track_options(state, rec, System::B, plan.as_deref()).await?;
    let json = serde_json::to_string(&(&opts, &rec.site, &rec.floor)).map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok(MadeWith { opts, hash: format!("{:016x}", krok_engine::fnv::fnv1a(json.bytes())), plan })
}

async fn track_options(state: &AppState, rec: &SessionRec, system: System, plan: Option<&FloorPlan>) -> Result<TrackOptions, ApiError> {
    let mut opts = TrackOptions { system, ..Default::default() };
    if let (Some(lat), Some(lon)) = (rec.start_lat, rec.start_lon) {
        opts.start = Start::Geodetic { lat, lon };
    }
    opts.start_alt_m = rec.start_alt_m;
    // A session in its plan's local metres heads by the declination at the plan's site.
    opts = opts.sited_by(plan);
    if let Some(w) = &rec.walker_id {
        // A deleted walker leaves the default profile.
        if let Ok(w) = state.store.get_walker(&rec.tenant_id, w).await {
            let k = state.store.walker_calibration_without(&rec.tenant_id, &w.id, &rec.id).await?.scale;
            opts.step_length = StepLengthModel::Linear { a: w.step_a * k, b: w.step_b * k };
            opts.walker_height_m = w.height_m;
        }
    }
    Ok(opts)
}

/// After an upload: what the session's own truth (checkpoints, else good GNSS fixes, else
/// the fused track of the site's radio map and floor plan) says of its walker's step length, recorded with the walker so its sessions use it. `Ok(false)`
/// when the session has no walker or nothing to calibrate from.
pub async fn calibrate_walker_from(state: &AppState, rec: &SessionRec, with: &MadeWith) -> Result<bool, ApiError> {
    let Some(wid) = &rec.walker_id else { return Ok(false) };
    if state.store.get_walker(&rec.tenant_id, wid).await.is_err() {
        return Ok(false);
    }
    let (ses, pdr, gnss) = corrected_with(state, rec, None, Strategy::Gnss, with).await?;
    let mut found = match correct::calibrate_from_checkpoints(&ses, &pdr.track) {
        Some(c) => Some((c, "checkpoints")),
        None => correct::calibrate_from_gnss(&pdr.track, &gnss, 10.0).map(|c| (c, "gnss")),
    };
    // Else what the site's radio map and floor plan made of the walk.
    if found.is_none()
        && (rec.site.is_some() || rec.floor.is_some())
        && let Ok((_, _, fused)) = corrected_with(state, rec, None, Strategy::Fused, with).await
    {
        let moved = !fused.wifi.is_empty() || fused.walls.is_some_and(|w| w.steps_constrained > 0);
        if moved {
            found = correct::calibrate_from_corrected(&pdr.track, &fused.track).map(|c| (c, "fused"));
        }
    }
    let Some((cal, source)) = found else { return Ok(false) };
    // Measured against the walker's profile × the scale the track was made with (the other
    // sessions' evidence): relative to the profile itself it is their product.
    let k = state.store.walker_calibration_without(&rec.tenant_id, wid, &rec.id).await?.scale;
    let scale = cal.scale * k;
    if !(0.5..=2.0).contains(&scale) {
        tracing::warn!(session = %rec.id, scale, "implausible step-length calibration ignored");
        return Ok(false);
    }
    state.store.put_walker_calibration(&rec.tenant_id, wid, &rec.id, source, scale, cal.true_distance_m).await?;
    // The walker's other sessions' stored tracks were made with the old scale (their cached
    // ones are keyed by the options, so they are not served again).
    crate::stored_tracks::walker_changed(state, &rec.tenant_id, wid).await?;
    Ok(true)
}

/// The track corrected by `strategy` (`pdr`: the PDR track itself), with every GNSS fix's
/// verdict. Live sessions get the forward filter only: they are smoothed once they stop
/// changing, i.e. on the next request after the last batch.
pub async fn corrected(
    state: &AppState,
    rec: &SessionRec,
    system: Option<System>,
    strategy: Strategy,
) -> Result<(Arc<Session>, Arc<TrackOutput>, Corrected), ApiError> {
    corrected_with(state, rec, system, strategy, &made_with(state, rec).await?).await
}

/// As [`corrected`], with the options already read.
pub async fn corrected_with(
    state: &AppState,
    rec: &SessionRec,
    system: Option<System>,
    strategy: Strategy,
    with: &MadeWith,
) -> Result<(Arc<Session>, Arc<TrackOutput>, Corrected), ApiError> {
    let (ses, out) = track_with(state, rec, system, with).await?;
    let map = if strategy.uses_wifi() { radio_map(state, rec).await? } else { None };
    let plan = if strategy.uses_plan() { with.plan() } else { None };
    let c = correct_track(ses.clone(), out.clone(), strategy, map, plan).await?;
    Ok((ses, out, c))
}

/// The PDR "correction" of a track (its GNSS fixes' verdicts, none used), as
/// [`corrected_with`] makes it for `pdr`, which needs no aid.
pub async fn correct_pdr(ses: Arc<Session>, out: Arc<TrackOutput>) -> Result<Corrected, ApiError> {
    correct_track(ses, out, Strategy::Pdr, None, None).await
}

/// `strategy` applied to a track with the aids at hand, off the async threads.
async fn correct_track(
    ses: Arc<Session>,
    out: Arc<TrackOutput>,
    strategy: Strategy,
    map: Option<Arc<RadioMap>>,
    plan: Option<Arc<FloorPlan>>,
) -> Result<Corrected, ApiError> {
    let opts = CorrectOptions { strategy, ..CorrectOptions::default() };
    blocking(move || correct::correct_with(&ses, &out.track, Aids { radio_map: map.as_deref(), floor_plan: plan.as_deref() }, &opts))
        .await?
        .map_err(|e| ApiError::invalid_field("strategy", format!("{strategy}: {e}")))
}

/// The plan of the session's floor (`site` and `floor`), if the tenant has one with walls.
/// Parsed plans are cached by their version, so a plan is read and its walls indexed once
/// per change, not once per request.
async fn floor_plan(state: &AppState, rec: &SessionRec) -> Result<Option<Arc<FloorPlan>>, ApiError> {
    let (Some(site), Some(floor)) = (rec.site.as_deref(), rec.floor.as_deref()) else { return Ok(None) };
    let Some(version) = state.store.floor_plan_version(&rec.tenant_id, site, floor).await? else { return Ok(None) };
    let key = (rec.tenant_id.clone(), site.to_string(), floor.to_string(), version);
    if let Some(p) = state.aids.plans.get(&key) {
        return Ok(p);
    }
    let stored = match state.store.get_floor_plan(&rec.tenant_id, site, floor).await {
        Ok(p) => p,
        Err(crate::store::StoreError::NotFound(_)) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let size = stored.width_m.zip(stored.height_m);
    let weight = stored.geojson.len() * 3;
    let plan = match blocking(move || FloorPlan::from_geojson(&stored.geojson, size)).await? {
        Ok(p) => Some(Arc::new(p)),
        // A plan can be fine to draw (points, labels) and have no wall to match against.
        Err(e) => {
            tracing::warn!(site, floor, error = %e, "floor plan not usable for map matching");
            None
        }
    };
    state.aids.plans.put_weighted(key, plan.clone(), weight);
    Ok(plan)
}

/// The radio map of the session's site, if the tenant has one (parsed once per version; its
/// error model, fitted on first use, stays with it).
pub async fn radio_map(state: &AppState, rec: &SessionRec) -> Result<Option<Arc<RadioMap>>, ApiError> {
    let Some(site) = rec.site.as_deref() else { return Ok(None) };
    let Some(version) = state.store.radio_map_version(&rec.tenant_id, site).await? else { return Ok(None) };
    let key = (rec.tenant_id.clone(), site.to_string(), version);
    if let Some(m) = state.aids.radio_maps.get(&key) {
        return Ok(Some(m));
    }
    let Some(json) = state.store.get_radio_map(&rec.tenant_id, site).await? else { return Ok(None) };
    let weight = json.len() * 2;
    let map = blocking(move || RadioMap::from_json(&json)).await?.map_err(|e| ApiError::Internal(format!("stored radio map is corrupt: {e}")))?;
    let map = Arc::new(map);
    state.aids.radio_maps.put_weighted(key, map.clone(), weight);
    Ok(Some(map))
}

/// The session and its track (cached per revision and system).
pub async fn track(state: &AppState, rec: &SessionRec, system: Option<System>) -> Result<(Arc<Session>, Arc<TrackOutput>), ApiError> {
    track_with(state, rec, system, &made_with(state, rec).await?).await
}

/// As [`track`], with the options already read.
pub async fn track_with(state: &AppState, rec: &SessionRec, system: Option<System>, with: &MadeWith) -> Result<(Arc<Session>, Arc<TrackOutput>), ApiError> {
    let ses = session(state, rec).await?;
    let system = system.unwrap_or_else(|| default_system(&ses));
    // The options (walker profile and calibration) are part of the key: another replica may
    // have changed them, and its cache clearing does not reach this one.
    let key = TrackKey::Pdr(rec.id.clone(), rec.rev, system.to_string(), with.hash.clone());
    if let Some(t) = state.tracks.pdr(&key) {
        state.metrics.track_cache_hits.fetch_add(1, Relaxed);
        return Ok((ses, t));
    }
    let s2 = ses.clone();
    let opts = with.options(system);
    let out = blocking(move || pipeline::track(&s2, &opts)).await?.map_err(track_error)?;
    state.metrics.tracks_computed.fetch_add(1, Relaxed);
    let out = Arc::new(out);
    let weight = out.approx_bytes();
    state.tracks.put_weighted(key, TrackEntry::Pdr(out.clone()), weight);
    // The default track is what the listing summarises; stored now, so listing stays cheap.
    if system == default_system(&ses) {
        let summary = summarize(state, rec, &ses, &out.track).await;
        if let Err(e) = state.store.put_session_summary(&rec.id, &summary).await {
            tracing::warn!(session = %rec.id, "session summary not stored: {e}");
        }
    }
    Ok((ses, out))
}

/// The listing's summary of a session's track (and, where it has checkpoints, its errors).
pub async fn summarize(state: &AppState, rec: &SessionRec, ses: &Session, track: &krok_engine::Track) -> SessionSummary {
    let walker = match &rec.walker_id {
        Some(w) => state.store.get_walker(&rec.tenant_id, w).await.ok().map(|w| w.name),
        None => None,
    }
    .or_else(|| ses.meta.walker.clone());
    let (first, last) = (track.points.first(), track.points.last());
    let ev = krok_engine::eval::evaluate(track, &ses.checkpoints).ok();
    let finite = |v: f64| v.is_finite().then_some(v);
    SessionSummary {
        rev: rec.rev,
        system: track.system.to_string(),
        duration_s: first.zip(last).map_or(0.0, |(a, b)| b.t - a.t),
        steps: track.steps(),
        distance_m: track.distance_m(),
        walker,
        start_t: first.map(|p| p.t),
        start_utc: first.and_then(|p| track.unix_time(p)).and_then(utc),
        checkpoints: ev.as_ref().map_or(0, |e| e.checkpoints.len()),
        error_median_m: ev.as_ref().and_then(|e| finite(e.errors.median)),
        error_end_m: ev.as_ref().and_then(|e| finite(e.end_error_m)),
    }
}

/// Unix seconds as RFC 3339 UTC (to the millisecond).
fn utc(unix_s: f64) -> Option<String> {
    let ns = (unix_s * 1e3).round() as i128 * 1_000_000;
    time::OffsetDateTime::from_unix_timestamp_nanos(ns).ok()?.format(&time::format_description::well_known::Rfc3339).ok()
}
