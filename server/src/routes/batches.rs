//! Live batches from a phone: idempotent by `seq`, any order.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, JsonBody, Path};
use crate::model::NewBatch;
use crate::state::AppState;
use crate::store::StoreError;
use crate::times;
use axum::extract::State;
use axum::http::StatusCode;
use krok_engine::live::Batch;
use serde::Serialize;
use std::borrow::Cow;
use std::sync::atomic::Ordering::Relaxed;
use utoipa::ToSchema;

#[derive(Debug, Serialize, ToSchema)]
pub struct BatchAck {
    pub seq: u64,
    /// True when this seq was already stored (the batch was not applied again).
    pub duplicate: bool,
    /// Steps in all the session's batches.
    pub steps_total: i64,
}

#[utoipa::path(post, path = "/v1/sessions/{id}/batches", tag = "live", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id")),
    request_body = Batch,
    responses(
        (status = 200, description = "Stored (or a replay of a stored seq)", body = BatchAck),
        (status = 400, description = "Malformed JSON or bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The session holds an uploaded log", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid field (named)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn post_batch(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
    JsonBody(b, raw): JsonBody<Batch>,
) -> Result<Json<BatchAck>, ApiError> {
    let ack = store_batch(&st, &g.tenant_id, &id, &b, Some(&raw)).await?;
    Ok(Json(ack))
}

/// Validate and store one batch (shared with the push endpoints). `raw`: the JSON `b` was
/// parsed from, stored as it is when it is UTF-8 text (readers parse a stored batch with the
/// same types, so it reads back as `b`); otherwise `b` is serialised.
pub async fn store_batch(st: &AppState, tenant_id: &str, session_id: &str, b: &Batch, raw: Option<&[u8]>) -> Result<BatchAck, ApiError> {
    let seq = i64::try_from(b.seq).map_err(|_| ApiError::invalid_field("seq", "seq must be below 2^63"))?;
    b.validate().map_err(|e| ApiError::invalid_field(e.field.clone(), e.to_string()))?;
    let range = times::check_batch(b, times::now_s(), st.max_span_s)?;
    let body = match raw.and_then(|r| std::str::from_utf8(r).ok()) {
        Some(text) => Cow::Borrowed(text),
        None => Cow::Owned(serde_json::to_string(b).map_err(|e| ApiError::Internal(e.to_string()))?),
    };
    let nb = NewBatch { seq, body: &body, steps: b.steps.len() as i64, range: range.map(|(lo, hi)| (lo.t, hi.t)) };
    let out = match st.store.put_batch(tenant_id, session_id, nb, st.batch_limits).await {
        // Name the record that stretches the session: the batch's latest if it is past the
        // session's range, else its earliest.
        Err(StoreError::SpanTooLong { lo, hi, max_span_s }) => {
            let Some((blo, bhi)) = range else { return Err(ApiError::unprocessable("the batch would stretch the session")) };
            let (a, b) = (blo.t.min(lo), bhi.t.max(hi));
            let at = if bhi.t - a > max_span_s { bhi } else { blo };
            return Err(times::span_error(&at, a, b, max_span_s));
        }
        r => r?,
    };
    if out.duplicate {
        st.metrics.batches_duplicate.fetch_add(1, Relaxed);
    } else {
        st.metrics.batches.fetch_add(1, Relaxed);
        crate::stored_tracks::data_changed(st);
    }
    Ok(BatchAck { seq: b.seq, duplicate: out.duplicate, steps_total: out.steps_total })
}

#[utoipa::path(delete, path = "/v1/sessions/{id}/batches/{seq}", tag = "live", security(("bearer" = [])),
    params(("id" = String, Path, description = "Session id"), ("seq" = u64, Path, description = "The batch's `seq`")),
    responses(
        (status = 204, description = "Removed: the session's track is made from the other batches (a session left with none has no data again)"),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such session in this tenant, or no batch with that seq", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn delete_batch(State(st): State<AppState>, Auth(g): Auth, Path((id, seq)): Path<(String, u64)>) -> Result<StatusCode, ApiError> {
    let seq = i64::try_from(seq).map_err(|_| ApiError::not_found("batch"))?;
    st.store.delete_batch(&g.tenant_id, &id, seq).await?;
    crate::stored_tracks::data_changed(&st);
    Ok(StatusCode::NO_CONTENT)
}
