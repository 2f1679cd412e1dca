//! Live sessions' default PDR tracks extended from their new batches only (issue 13), with
//! [`krok_engine::live_track::LiveTrack`]: the state is kept in memory by session, with the
//! rev, options hash and engine version it is at. A state is extended only when the batches
//! after its last seq are all that changed since its rev (every stored batch bumps the rev by
//! one, and so does a deleted one, so a deletion or a late batch never goes unseen); else,
//! and when there is no state (a restart, another replica's session), the track is computed
//! whole from all the batches and the state kept. Either way it is the same track bit for bit
//! (`krok_live_tracks_extended_total` / `krok_live_tracks_recomputed_total` say which ran).

use crate::compute::{self, MadeWith};
use crate::error::ApiError;
use crate::model::{SessionRec, Source};
use crate::state::AppState;
use krok_engine::live::Batch;
use krok_engine::live_track::{LiveTrack, Refused};
use krok_engine::pipeline::TrackOutput;
use krok_engine::{Session, System};
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;

/// A state and what it was made at.
pub struct LiveEntry {
    rev: i64,
    hash: String,
    version: String,
    track: LiveTrack,
}

/// The default PDR track of a live session at `rec.rev` and the session it walks (without
/// its compass readings), extended or computed whole. `None` where this path does not apply
/// (not live, a start from GNSS fixes, the session changed meanwhile): the caller makes the
/// track as any other. A session that makes no track is the pipeline's error.
pub async fn default_track(state: &AppState, rec: &SessionRec, with: &MadeWith) -> Result<Option<(Arc<Session>, Arc<TrackOutput>)>, ApiError> {
    if rec.source != Source::Live {
        return Ok(None);
    }
    let version = crate::stored_tracks::engine_version();
    let at_hand = state.live_tracks.get(&rec.id).filter(|e| e.hash == with.hash && e.version == version && e.rev <= rec.rev);
    let made = match at_hand {
        Some(e) => extended(state, rec, &e).await?,
        None => None,
    };
    let (track, out) = match made {
        Some(m) => {
            state.metrics.live_tracks_extended.fetch_add(1, Relaxed);
            m
        }
        None => match whole(state, rec, with).await? {
            Some(m) => {
                state.metrics.live_tracks_recomputed.fetch_add(1, Relaxed);
                m
            }
            None => return Ok(None),
        },
    };
    state.metrics.tracks_computed.fetch_add(1, Relaxed);
    let ses = Arc::new(track.session().clone());
    let out = Arc::new(out);
    let weight = track.approx_bytes();
    state.live_tracks.put_weighted(rec.id.clone(), Arc::new(LiveEntry { rev: rec.rev, hash: with.hash.clone(), version, track }), weight);
    // Not put in the engine-track cache: `system=a` stays computed whole from the batches
    // (what tests and probes compare this against). The listing's summary is of it.
    let summary = compute::summarize(state, rec, &ses, &out.track).await;
    if let Err(e) = state.store.put_session_summary(&rec.id, &summary).await {
        tracing::warn!(session = %rec.id, "session summary not stored: {e}");
    }
    Ok(Some((ses, out)))
}

/// The state extended by the batches after its last seq, if those are all that came since.
async fn extended(state: &AppState, rec: &SessionRec, e: &LiveEntry) -> Result<Option<(LiveTrack, TrackOutput)>, ApiError> {
    let (rev, bodies) = state.store.batches_after(&rec.id, e.track.max_seq() as i64).await?;
    if rev != rec.rev || rev - e.rev != bodies.len() as i64 {
        tracing::debug!(session = %rec.id, state_rev = e.rev, rev, new = bodies.len(), "live track recomputed whole: not only new batches since");
        return Ok(None);
    }
    let mut track = e.track.clone();
    let id = rec.id.clone();
    compute::blocking(move || -> Result<Option<(LiveTrack, TrackOutput)>, ApiError> {
        let batches = parse(&bodies)?;
        match track.extend(&batches) {
            Ok(out) => Ok(Some((track, out))),
            Err(why) => {
                tracing::debug!(session = %id, "live track recomputed whole: {why}");
                Ok(None)
            }
        }
    })
    .await?
}

/// The track computed whole from all the batches, with its state.
async fn whole(state: &AppState, rec: &SessionRec, with: &MadeWith) -> Result<Option<(LiveTrack, TrackOutput)>, ApiError> {
    let (rev, bodies) = state.store.batches_after(&rec.id, i64::MIN).await?;
    if rev != rec.rev {
        return Ok(None);
    }
    let bytes: u64 = bodies.iter().map(|b| b.len() as u64).sum();
    let _held = state.memory.hold(crate::budget::live_estimate(bytes), "reading the session").await?;
    let opts = with.options(System::A);
    let id = rec.id.clone();
    compute::blocking(move || -> Result<Option<(LiveTrack, TrackOutput)>, ApiError> {
        let batches = parse(&bodies)?;
        match LiveTrack::start(&batches, &opts) {
            Ok(m) => Ok(Some(m)),
            // The usual path makes the track this cannot.
            Err(why @ Refused::Unsupported(_)) => {
                tracing::debug!(session = %id, "live track not kept as a state: {why}");
                Ok(None)
            }
            // No track: the pipeline's own error (the same checks in the same order), not
            // a second reading of every batch to find it again.
            Err(Refused::Pipeline(e)) => Err(compute::track_error(e)),
            Err(why) => Err(ApiError::Internal(format!("live track from all batches: {why}"))),
        }
    })
    .await?
}

fn parse(bodies: &[String]) -> Result<Vec<Batch>, ApiError> {
    bodies
        .iter()
        .map(|b| serde_json::from_str::<Batch>(b))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ApiError::Internal(format!("stored batch is corrupt: {e}")))
}
