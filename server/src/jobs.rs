//! The background worker that runs batch evaluations. Jobs live in the database, so a
//! restart loses nothing: a job a crash left `running` is queued again and rerun. A job
//! cancelled while running stops at the next session boundary.

use crate::compute;
use crate::error::ApiError;
use crate::model::EvaluationRec;
use crate::state::AppState;
use krok_engine::evaluation::{self, Run};
use krok_engine::correct::Strategy;
use krok_engine::{System, eval};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// What `POST /v1/evaluations` asked for (stored with the job).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvaluationRequest {
    pub sessions: Vec<String>,
    pub strategies: Vec<String>,
    pub systems: Vec<System>,
}

/// Strategies the server can run (`wifi` needs a radio map of the session's site).

/// A finished job's tables and plots.
#[derive(Debug, Serialize, Deserialize)]
pub struct EvaluationResult {
    pub groups: serde_json::Value,
    pub runs: serde_json::Value,
    pub markdown: String,
    pub skipped: Vec<Skipped>,
    /// SVG plots by name.
    pub plots: Vec<(String, String)>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Skipped {
    pub session_id: String,
    pub reason: String,
}

/// Start the workers: requeue what a crash interrupted, then run up to `workers` jobs at once
/// (the store's claim order keeps tenants fair).
pub fn spawn_worker(state: AppState, workers: usize) {
    tokio::spawn(async move {
        match state.store.requeue_running_evaluations().await {
            Ok(n) if n > 0 => tracing::info!(n, "evaluations interrupted by a restart queued again"),
            Ok(_) => {}
            Err(e) => tracing::warn!("requeueing evaluations: {e}"),
        }
        for _ in 0..workers.max(1) {
            tokio::spawn(worker(state.clone()));
        }
    });
}

async fn worker(state: AppState) {
    loop {
        match state.store.claim_evaluation().await {
            Ok(Some(job)) => {
                // More may be queued: let an idle worker look too (one wake-up per post).
                state.jobs.notify_one();
                let id = job.id.clone();
                let stored = match run(&state, &job).await {
                    Ok(Some(json)) => state.store.finish_evaluation(&id, Ok(&json)).await,
                    Ok(None) => {
                        tracing::info!(%id, "evaluation cancelled while running");
                        Ok(())
                    }
                    Err(reason) => state.store.finish_evaluation(&id, Err(&reason)).await,
                };
                if let Err(e) = stored {
                    tracing::warn!(%id, "storing the evaluation's outcome: {e}");
                }
            }
            Ok(None) => {
                tokio::select! {
                    _ = state.jobs.notified() => {}
                    _ = tokio::time::sleep(Duration::from_secs(2)) => {}
                }
            }
            Err(e) => {
                tracing::warn!("claiming an evaluation: {e}");
                tokio::time::sleep(Duration::from_secs(2)).await;
            }
        }
    }
}

/// The job's result JSON, `Ok(None)` when it was cancelled (checked between sessions).
async fn run(state: &AppState, job: &EvaluationRec) -> Result<Option<String>, String> {
    let req: EvaluationRequest = serde_json::from_str(&job.request_json).map_err(|e| format!("stored request is corrupt: {e}"))?;
    let mut runs = Vec::new();
    let mut skipped = Vec::new();
    for (i, sid) in req.sessions.iter().enumerate() {
        match session_runs_when_memory_frees(state, &job.tenant_id, sid, &req).await {
            Ok(r) => runs.extend(r),
            Err(e) => skipped.push(Skipped { session_id: sid.clone(), reason: e.to_string() }),
        }
        let done = ((i + 1) * req.systems.len() * req.strategies.len()) as i64;
        match state.store.evaluation_progress(&job.id, done).await {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => tracing::warn!("evaluation progress: {e}"),
        }
    }
    if runs.is_empty() {
        let why: Vec<String> = skipped.iter().map(|s| format!("{}: {}", s.session_id, s.reason)).collect();
        return Err(format!("no session could be evaluated ({})", why.join("; ")));
    }
    compute::blocking(move || -> Result<String, String> {
        let groups = evaluation::aggregate(&runs);
        let mut plots = vec![
            ("error-vs-distance".to_string(), evaluation::error_vs_distance_svg(&runs)),
            ("error-cdf".to_string(), evaluation::error_cdf_svg(&runs)),
        ];
        let mut logs: Vec<&str> = runs.iter().map(|r| r.log.as_str()).collect();
        logs.dedup();
        for log in logs {
            let of: Vec<&Run> = runs.iter().filter(|r| r.log == log).collect();
            plots.push((format!("track-{log}"), evaluation::tracks_svg(log, &of)));
        }
        let result = EvaluationResult {
            groups: serde_json::to_value(&groups).map_err(|e| e.to_string())?,
            runs: serde_json::to_value(&runs).map_err(|e| e.to_string())?,
            markdown: evaluation::markdown(&groups),
            skipped,
            plots,
        };
        serde_json::to_string(&result).map_err(|e| e.to_string())
    })
    .await
    .map_err(|e| e.to_string())?
    .map(Some)
}

/// A job has no client to send back: when the memory budget is spent it waits and tries
/// again (for up to about ten minutes) instead of skipping the session.
async fn session_runs_when_memory_frees(state: &AppState, tenant: &str, sid: &str, req: &EvaluationRequest) -> Result<Vec<Run>, ApiError> {
    let mut waited = 0;
    loop {
        match session_runs(state, tenant, sid, req).await {
            Err(ApiError::Unavailable { retry_after_s, .. }) if waited < 600 => {
                let pause = retry_after_s.clamp(1, 30);
                waited += pause;
                tokio::time::sleep(Duration::from_secs(pause)).await;
            }
            r => return r,
        }
    }
}

async fn session_runs(state: &AppState, tenant: &str, sid: &str, req: &EvaluationRequest) -> Result<Vec<Run>, ApiError> {
    let rec = state.store.get_session(tenant, sid).await?;
    let mut out = Vec::new();
    for &system in &req.systems {
        for strategy in &req.strategies {
            let s: Strategy = strategy.parse().map_err(|e: String| ApiError::invalid_field("strategies", e))?;
            // The same (cached) track and correction as `GET …/track?strategy=`.
            let (ses, pdr, c) = compute::corrected(state, &rec, Some(system), s).await?;
            let ev = eval::evaluate(&c.track, &ses.checkpoints).map_err(|e| ApiError::unprocessable(format!("cannot score: {e}")))?;
            let step_count = eval::step_count(&pdr.diagnostics.step_times, &ses.true_steps);
            out.push(Run { log: rec.id.clone(), strategy: strategy.clone(), system, track: c.track, checkpoints: ses.checkpoints.clone(), eval: Some(ev), step_count, fold: None });
        }
    }
    Ok(out)
}
