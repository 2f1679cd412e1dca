//! Batch evaluations: sessions × strategies × systems as background jobs, their tables and
//! their SVG plots.

use crate::auth::Auth;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path};
use crate::jobs::{EvaluationRequest, EvaluationResult};
use crate::model::EvaluationRec;
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use krok_engine::System;
use krok_engine::correct::Strategy;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Most sessions one evaluation may cover.
const MAX_SESSIONS: usize = 500;

/// What a tenant at its queued-runs limit is told to wait: long enough for some runs to end.
const QUEUE_RETRY_AFTER_S: u64 = 30;

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewEvaluation {
    /// Session ids of this tenant.
    pub sessions: Vec<String>,
    /// Correction strategies (default `["pdr"]`).
    pub strategies: Option<Vec<String>>,
    /// Systems, `a` and/or `b` (default both).
    #[schema(value_type = Option<Vec<String>>)]
    pub systems: Option<Vec<String>>,
    /// An earlier evaluation of this tenant, done: every run is compared with the same
    /// session × strategy × system there (`baseline` in the result, and a Markdown section).
    pub baseline: Option<String>,
}

/// An evaluation job: its state, progress and, once done, its tables.
#[derive(Debug, Serialize, ToSchema)]
pub struct EvaluationView {
    pub id: String,
    /// queued, running, done, failed or cancelled.
    pub status: String,
    /// Runs finished (session × system × strategy) and their total.
    pub done: i64,
    pub total: i64,
    pub created_at: String,
    pub updated_at: String,
    #[schema(value_type = Object)]
    pub request: serde_json::Value,
    pub error: Option<String>,
    /// Per strategy × system: mean ± std over runs, pooled errors, per-segment means.
    #[schema(value_type = Option<Object>)]
    pub groups: Option<serde_json::Value>,
    /// Every run's evaluation.
    #[schema(value_type = Option<Object>)]
    pub runs: Option<serde_json::Value>,
    /// The tables in the thesis's layout, as Markdown.
    pub markdown: Option<String>,
    pub skipped: Option<Vec<SkippedView>>,
    /// Paths of the SVG plots.
    pub plots: Option<Vec<String>>,
    /// Against the requested baseline: per strategy × system the runs matched, mean and median
    /// before → after, runs better / worse by over 5 % and 0.05; every run's before and after.
    #[schema(value_type = Option<Object>)]
    pub baseline: Option<serde_json::Value>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SkippedView {
    pub session_id: String,
    pub reason: String,
}

fn view(rec: EvaluationRec, full: bool) -> Result<EvaluationView, ApiError> {
    let result: Option<EvaluationResult> = match (&rec.result_json, full) {
        (Some(j), true) => Some(serde_json::from_str(j).map_err(|e| ApiError::Internal(format!("stored result is corrupt: {e}")))?),
        _ => None,
    };
    let plots = result.as_ref().map(|r| r.plots.iter().map(|(n, _)| format!("/v1/evaluations/{}/plots/{n}", rec.id)).collect());
    let (groups, runs, markdown, skipped, baseline) = match result {
        Some(r) => (
            Some(r.groups),
            Some(r.runs),
            Some(r.markdown),
            Some(r.skipped.into_iter().map(|s| SkippedView { session_id: s.session_id, reason: s.reason }).collect()),
            r.baseline,
        ),
        None => (None, None, None, None, None),
    };
    Ok(EvaluationView {
        request: serde_json::from_str(&rec.request_json).unwrap_or(serde_json::Value::Null),
        id: rec.id,
        status: rec.status,
        done: rec.done,
        total: rec.total,
        created_at: rec.created_at,
        updated_at: rec.updated_at,
        error: rec.error,
        groups,
        runs,
        markdown,
        skipped,
        plots,
        baseline,
    })
}

#[utoipa::path(post, path = "/v1/evaluations", tag = "evaluations", security(("bearer" = [])),
    request_body = NewEvaluation,
    responses(
        (status = 202, description = "Queued; poll GET /v1/evaluations/{id}", body = EvaluationView),
        (status = 400, description = "Bad JSON", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "A session or the baseline evaluation is not in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body too large", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Not JSON", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Unknown strategy or system, no sessions, a baseline evaluation not done, or more runs than a tenant may queue (`--max-queued-runs`)", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The tenant's queued and running evaluations plus this one would be more runs than it may queue (`--max-queued-runs`; the detail gives both), or too many failed authentications from this address; retry after `Retry-After` seconds",
            body = Problem, content_type = "application/problem+json", headers(("Retry-After" = u64, description = "Seconds to wait"))),
    ))]
pub async fn create_evaluation(State(st): State<AppState>, Auth(g): Auth, Json(body): Json<NewEvaluation>) -> Result<Response, ApiError> {
    if body.sessions.is_empty() || body.sessions.len() > MAX_SESSIONS {
        return Err(ApiError::invalid_field("sessions", format!("give 1 to {MAX_SESSIONS} session ids")));
    }
    let strategies = body.strategies.unwrap_or_else(|| vec!["pdr".into()]);
    if strategies.is_empty() {
        return Err(ApiError::invalid_field("strategies", "give at least one strategy"));
    }
    for (i, s) in strategies.iter().enumerate() {
        if !Strategy::ALL.iter().any(|x| x.name() == s) {
            let known: Vec<&str> = Strategy::ALL.iter().map(|x| x.name()).collect();
            return Err(ApiError::invalid_field(format!("strategies[{i}]"), format!("unknown strategy `{s}` (known: {})", known.join(", "))));
        }
    }
    let systems: Vec<System> = match body.systems {
        None => vec![System::A, System::B],
        Some(v) if v.is_empty() => return Err(ApiError::invalid_field("systems", "give a and/or b")),
        Some(v) => {
            v.iter().enumerate().map(|(i, s)| s.parse::<System>().map_err(|e| ApiError::invalid_field(format!("systems[{i}]"), e))).collect::<Result<_, _>>()?
        }
    };
    for sid in &body.sessions {
        // Another tenant's session is as absent as a missing one.
        st.store.get_session(&g.tenant_id, sid).await?;
    }
    if let Some(b) = &body.baseline {
        // Another tenant's evaluation is a 404 too; one still running has nothing to compare.
        let rec = st.store.get_evaluation(&g.tenant_id, b).await?;
        if rec.status != "done" {
            return Err(ApiError::invalid_field("baseline", format!("evaluation {b} is {}, not done", rec.status)));
        }
    }
    let total = (body.sessions.len() * strategies.len() * systems.len()) as i64;
    let cap = st.max_queued_runs;
    if total > cap {
        return Err(ApiError::invalid_field("sessions", format!("{total} runs (sessions × systems × strategies) is more than the {cap} a tenant may queue")));
    }
    // Checked before the insert: two posts at once may pass it together, by one job at most each.
    let queued = st.store.queued_runs(&g.tenant_id).await?;
    if queued + total > cap {
        return Err(ApiError::TooManyRequests {
            detail: format!("this tenant has {queued} evaluation runs queued or running; {total} more would pass its limit of {cap} runs"),
            retry_after_s: QUEUE_RETRY_AFTER_S,
        });
    }
    let req = EvaluationRequest { sessions: body.sessions, strategies, systems, baseline: body.baseline };
    let json = serde_json::to_string(&req).map_err(|e| ApiError::Internal(e.to_string()))?;
    let rec = st.store.create_evaluation(&g.tenant_id, &json, total).await?;
    st.jobs.notify_one();
    Ok((StatusCode::ACCEPTED, Json(view(rec, false)?)).into_response())
}

#[utoipa::path(get, path = "/v1/evaluations", tag = "evaluations", security(("bearer" = [])),
    responses(
        (status = 200, description = "This tenant's evaluations, newest first (at most 100; no tables)", body = Vec<EvaluationView>),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_evaluations(State(st): State<AppState>, Auth(g): Auth) -> Result<Json<Vec<EvaluationView>>, ApiError> {
    let recs = st.store.list_evaluations(&g.tenant_id).await?;
    Ok(Json(recs.into_iter().map(|r| view(r, false)).collect::<Result<_, _>>()?))
}

#[utoipa::path(get, path = "/v1/evaluations/{id}", tag = "evaluations", security(("bearer" = [])),
    params(("id" = String, Path, description = "Evaluation id")),
    responses(
        (status = 200, description = "State, progress and (when done) the tables", body = EvaluationView),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such evaluation in this tenant", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_evaluation(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<Json<EvaluationView>, ApiError> {
    Ok(Json(view(st.store.get_evaluation(&g.tenant_id, &id).await?, true)?))
}

#[utoipa::path(delete, path = "/v1/evaluations/{id}", tag = "evaluations", security(("bearer" = [])),
    description = "Cancel a queued or running evaluation. A queued one never runs; a running one stops at its next session boundary and keeps its progress.",
    params(("id" = String, Path, description = "Evaluation id")),
    responses(
        (status = 200, description = "Cancelled: the evaluation, with status `cancelled`", body = EvaluationView),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such evaluation in this tenant", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The evaluation already ended (done, failed or cancelled)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn cancel_evaluation(State(st): State<AppState>, Auth(g): Auth, Path(id): Path<String>) -> Result<Json<EvaluationView>, ApiError> {
    Ok(Json(view(st.store.cancel_evaluation(&g.tenant_id, &id).await?, false)?))
}

#[utoipa::path(get, path = "/v1/evaluations/{id}/plots/{name}", tag = "evaluations", security(("bearer" = [])),
    params(("id" = String, Path, description = "Evaluation id"), ("name" = String, Path, description = "Plot name, from the evaluation's `plots`")),
    responses(
        (status = 200, description = "The plot", content_type = "image/svg+xml", body = String),
        (status = 400, description = "Bad path", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such evaluation or plot (or not done yet)", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn get_plot(State(st): State<AppState>, Auth(g): Auth, Path((id, name)): Path<(String, String)>) -> Result<Response, ApiError> {
    let rec = st.store.get_evaluation(&g.tenant_id, &id).await?;
    let result: EvaluationResult = match &rec.result_json {
        Some(j) => serde_json::from_str(j).map_err(|e| ApiError::Internal(format!("stored result is corrupt: {e}")))?,
        None => return Err(ApiError::NotFound(format!("the evaluation is {}; plots appear when it is done", rec.status))),
    };
    let svg = result.plots.into_iter().find(|(n, _)| *n == name).map(|(_, s)| s).ok_or_else(|| ApiError::NotFound(format!("no plot `{name}`")))?;
    Ok(([(CONTENT_TYPE, "image/svg+xml")], svg).into_response())
}
