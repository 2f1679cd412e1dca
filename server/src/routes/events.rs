//! Server-Sent Events of a session: an event whenever its data changes, so a viewer can
//! refetch the track while a phone streams batches.
//!
//! A stream reads the session's `rev` when the store says it changed
//! ([`crate::store::Store::session_changes`]: on PostgreSQL a trigger's NOTIFY, so a change
//! through any replica; on SQLite the writers of this one process), and every
//! [`FALLBACK_POLL`] anyway, in case a notification was lost.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::Path;
use crate::state::AppState;
use crate::store::SessionChange;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use serde::Serialize;
use std::convert::Infallible;
use std::time::{Duration, Instant};
use tokio::sync::broadcast::error::RecvError;
use utoipa::ToSchema;

/// One Server-Sent Event as the stream frames it (`event:` and `data:` lines).
#[derive(Debug, Serialize, ToSchema)]
pub struct SessionEvent {
    /// `rev` (the session's data changed; also sent first) or `deleted`.
    #[schema(example = "rev")]
    pub event: String,
    /// For `rev`: JSON `{"rev": N, "steps_total": N}`; for `deleted`: `{}`.
    #[schema(example = "{\"rev\":1,\"steps_total\":20}")]
    pub data: String,
}

/// Open event streams per tenant and in all: each holds a connection and reads the store,
/// so one tenant's tabs (or a script) cannot take every connection the server has, nor can
/// all tenants together.
pub struct StreamSlots {
    cap: usize,
    total_cap: usize,
    open: std::sync::Mutex<std::collections::HashMap<String, usize>>,
}

/// One open stream; dropping it (the stream ends or the client goes) frees the slot.
pub struct Slot {
    slots: std::sync::Arc<StreamSlots>,
    tenant: String,
}

impl StreamSlots {
    pub fn new(cap: usize, total_cap: usize) -> Self {
        StreamSlots { cap, total_cap, open: Default::default() }
    }

    /// A slot for `tenant`, or why not: the tenant's `cap` or everyone's `total_cap` is
    /// reached.
    pub fn take(self: &std::sync::Arc<Self>, tenant: &str) -> Result<Slot, String> {
        let mut m = self.open.lock().map_err(|_| "event stream slots unavailable".to_string())?;
        let total: usize = m.values().sum();
        if total >= self.total_cap {
            return Err(format!("the server has {total} event streams open, the most it allows; retry later"));
        }
        let n = m.entry(tenant.to_string()).or_default();
        if *n >= self.cap {
            return Err(format!("this tenant has {n} event streams open, the most allowed; close one or retry later"));
        }
        *n += 1;
        Ok(Slot { slots: self.clone(), tenant: tenant.to_string() })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        if let Ok(mut m) = self.slots.open.lock()
            && let Some(n) = m.get_mut(&self.tenant)
        {
            *n = n.saturating_sub(1);
            if *n == 0 {
                m.remove(&self.tenant);
            }
        }
    }
}

/// How often a stream reads the session without being told of a change.
const FALLBACK_POLL: Duration = Duration::from_secs(10);
/// A stream ends after this long (the client reconnects), so a forgotten tab holds nothing forever.
const MAX_AGE: Duration = Duration::from_secs(600);

fn rev_event(rev: i64, steps_total: i64) -> Event {
    Event::default().event("rev").data(format!("{{\"rev\":{rev},\"steps_total\":{steps_total}}}"))
}

#[utoipa::path(get, path = "/v1/sessions/{id}/events", tag = "live", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "`text/event-stream`: a `rev` event now and on every data change (data: `{\"rev\":N,\"steps_total\":N}`), `deleted` when the session goes; ends after 10 minutes", body = SessionEvent, content_type = "text/event-stream"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The tenant (`--max-event-streams-per-tenant`) or the server (`--max-event-streams`) has the most event streams open that it may; retry after `Retry-After` seconds", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn session_events(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    // Subscribed before the first read, so no change after it is missed.
    let changes = st.store.session_changes();
    let first = st.store.get_session(&g.tenant_id, &id).await?;
    let slot = st.event_streams.take(&g.tenant_id).map_err(|detail| ApiError::Unavailable { detail, retry_after_s: 10 })?;
    let started = Instant::now();
    // State: (last rev sent, whether the first event went out, done, the changes).
    let init = (first.rev, false, false, changes);
    let s = stream::unfold(init, move |(last, sent_first, done, mut changes)| {
        let (st, tenant, id) = (st.clone(), g.tenant_id.clone(), id.clone());
        let steps0 = first.steps_total;
        async move {
            if done {
                return None;
            }
            if !sent_first {
                return Some((Ok(rev_event(last, steps0)), (last, true, false, changes)));
            }
            let mut closing = st.closing.clone();
            // The store's sender gone (it is not, while the store is): the poll alone.
            let mut notified = true;
            // Kept across other sessions' changes, which do not count as a look.
            let mut poll_at = tokio::time::Instant::now() + FALLBACK_POLL;
            loop {
                if started.elapsed() > MAX_AGE || *closing.borrow() {
                    return None;
                }
                let look = tokio::select! {
                    c = changes.recv(), if notified => match c {
                        Ok(SessionChange::Session(s)) => *s == *id,
                        Ok(SessionChange::Any) | Err(RecvError::Lagged(_)) => true,
                        Err(RecvError::Closed) => {
                            notified = false;
                            false
                        }
                    },
                    _ = tokio::time::sleep_until(poll_at) => true,
                    _ = closing.changed() => return None,
                };
                if !look {
                    continue;
                }
                poll_at = tokio::time::Instant::now() + FALLBACK_POLL;
                match st.store.get_session(&tenant, &id).await {
                    Ok(s) if s.rev != last => return Some((Ok(rev_event(s.rev, s.steps_total)), (s.rev, true, false, changes))),
                    Ok(_) => {}
                    Err(crate::store::StoreError::NotFound(_)) => {
                        return Some((Ok(Event::default().event("deleted").data("{}")), (last, true, true, changes)));
                    }
                    Err(e) => {
                        tracing::warn!(error = %e, "session events: store read failed");
                        return None;
                    }
                }
            }
        }
    });
    // The slot lives as long as the stream.
    let s = futures_util::StreamExt::map(s, move |e| {
        let _held = &slot;
        e
    });
    Ok(Sse::new(s).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}
