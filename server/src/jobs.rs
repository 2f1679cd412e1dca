//! The background workers that run batch evaluations. Jobs live in the database, so a
//! restart loses nothing. A claimed job is leased to its worker, which renews the lease
//! while the job runs; a job whose lease ran out (its process crashed or hung) is claimed
//! again by any replica, so several servers (and `krok worker`s) can share one database.
//! A job cancelled while running stops at the next session boundary; one whose claim was
//! lost stops at once.

use crate::compute;
use crate::error::ApiError;
use crate::model::EvaluationRec;
use crate::state::AppState;
use crate::store::ClaimedJob;
use krok_engine::correct::Strategy;
use krok_engine::evaluation::baseline::{self, Baseline, Scored};
use krok_engine::evaluation::{self, Run};
use krok_engine::{System, eval};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// What `POST /v1/evaluations` asked for (stored with the job).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvaluationRequest {
    pub sessions: Vec<String>,
    pub strategies: Vec<String>,
    pub systems: Vec<System>,
    /// An earlier evaluation of the tenant to compare every run with (jobs stored before it
    /// existed have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
}

/// A finished job's tables and plots.
#[derive(Debug, Serialize, Deserialize)]
pub struct EvaluationResult {
    pub groups: serde_json::Value,
    pub runs: serde_json::Value,
    pub markdown: String,
    pub skipped: Vec<Skipped>,
    /// SVG plots by name.
    pub plots: Vec<(String, String)>,
    /// Against the request's baseline evaluation ([`evaluation::baseline::Comparison`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<serde_json::Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Skipped {
    pub session_id: String,
    pub reason: String,
}

/// The running workers of one process.
pub struct Workers {
    stop: tokio::sync::watch::Sender<bool>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Workers {
    /// Stop claiming; a job running now is put back in the queue for the next claimer.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        for t in self.tasks {
            let _ = t.await;
        }
    }
}

/// This process's name in `claimed_by`: host, process id and a random part (a restarted
/// process is another claimer).
fn claimer_name() -> String {
    let host = std::env::var("HOSTNAME").unwrap_or_else(|_| "host".into());
    format!("{host}:{}:{}", std::process::id(), hex::encode(rand::random::<[u8; 4]>()))
}

/// Start the workers: requeue what a crash left behind (only jobs whose lease ran out:
/// other replicas' running jobs stay theirs), then run up to `workers` jobs at once (the
/// store's claim order keeps tenants fair). `workers` 0: none.
pub fn spawn_workers(state: AppState, workers: usize, lease: Duration) -> Workers {
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let mut tasks = Vec::new();
    if workers > 0 {
        let name = claimer_name();
        tracing::info!(claimer = %name, workers, "evaluation workers");
        let st = state.clone();
        tasks.push(tokio::spawn(async move {
            match st.store.requeue_expired_evaluations().await {
                Ok(n) if n > 0 => tracing::info!(n, "evaluations whose worker is gone queued again"),
                Ok(_) => {}
                Err(e) => tracing::warn!("requeueing evaluations: {e}"),
            }
        }));
        for _ in 0..workers {
            tasks.push(tokio::spawn(worker(state.clone(), name.clone(), lease, stopped.clone())));
        }
    }
    Workers { stop, tasks }
}

async fn worker(state: AppState, name: String, lease: Duration, mut stop: tokio::sync::watch::Receiver<bool>) {
    // A dropped sender (the workers' owner gone) stops them too.
    while !*stop.borrow() && stop.has_changed().is_ok() {
        match state.store.claim_evaluation(&name, lease).await {
            Ok(Some(claim)) => {
                // More may be queued: let an idle worker look too (one wake-up per post).
                state.jobs.notify_one();
                run_claimed(&state, &claim, lease, &mut stop).await;
            }
            Ok(None) => {
                // Other replicas queue jobs without waking this one: look again now and then.
                tokio::select! {
                    _ = state.jobs.notified() => {}
                    _ = tokio::time::sleep(Duration::from_secs(2)) => {}
                    _ = stop.changed() => {}
                }
            }
            Err(e) => {
                tracing::warn!("claiming an evaluation: {e}");
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs(2)) => {}
                    _ = stop.changed() => {}
                }
            }
        }
    }
}

/// Run one claimed job, renewing its lease every third of it; the job stops when the claim
/// is lost (cancelled or taken over) or the worker is told to stop (the job goes back to the
/// queue).
async fn run_claimed(state: &AppState, claim: &ClaimedJob, lease: Duration, stop: &mut tokio::sync::watch::Receiver<bool>) {
    let id = &claim.job.id;
    let renew = async {
        let mut tick = tokio::time::interval(lease / 3);
        tick.tick().await;
        loop {
            tick.tick().await;
            match state.store.renew_evaluation_lease(id, claim.claim_seq, lease).await {
                Ok(true) => {}
                Ok(false) => return,
                // The lease holds a while yet: try again at the next tick.
                Err(e) => tracing::warn!(%id, "renewing the evaluation's lease: {e}"),
            }
        }
    };
    tokio::select! {
        outcome = run(state, claim) => {
            let stored = match outcome {
                Ok(Some(json)) => state.store.finish_evaluation(id, claim.claim_seq, Ok(&json)).await,
                Ok(None) => {
                    tracing::info!(%id, "evaluation cancelled while running");
                    Ok(false)
                }
                Err(reason) => state.store.finish_evaluation(id, claim.claim_seq, Err(&reason)).await,
            };
            match stored {
                Ok(true) => {
                    state.metrics.evaluations_finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                Ok(false) => {}
                Err(e) => tracing::warn!(%id, "storing the evaluation's outcome: {e}"),
            }
        }
        _ = renew => tracing::info!(%id, "evaluation no longer this worker's (cancelled or taken over)"),
        _ = stop.changed() => {
            match state.store.release_evaluation(id, claim.claim_seq).await {
                Ok(_) => tracing::info!(%id, "evaluation put back in the queue at shutdown"),
                Err(e) => tracing::warn!(%id, "releasing the evaluation at shutdown (its lease runs out instead): {e}"),
            }
        }
    }
}

/// The job's result JSON, `Ok(None)` when it was cancelled (checked between sessions).
async fn run(state: &AppState, claim: &ClaimedJob) -> Result<Option<String>, String> {
    let job: &EvaluationRec = &claim.job;
    let req: EvaluationRequest = serde_json::from_str(&job.request_json).map_err(|e| format!("stored request is corrupt: {e}"))?;
    let mut runs = Vec::new();
    let mut skipped = Vec::new();
    for (i, sid) in req.sessions.iter().enumerate() {
        match session_runs_when_memory_frees(state, &job.tenant_id, sid, &req).await {
            Ok(r) => runs.extend(r),
            Err(e) => skipped.push(Skipped { session_id: sid.clone(), reason: e.to_string() }),
        }
        let done = ((i + 1) * req.systems.len() * req.strategies.len()) as i64;
        match state.store.evaluation_progress(&job.id, claim.claim_seq, done).await {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => tracing::warn!("evaluation progress: {e}"),
        }
    }
    if runs.is_empty() {
        let why: Vec<String> = skipped.iter().map(|s| format!("{}: {}", s.session_id, s.reason)).collect();
        return Err(format!("no session could be evaluated ({})", why.join("; ")));
    }
    let before = match &req.baseline {
        Some(b) => Some(baseline_result(state, &job.tenant_id, b).await?),
        None => None,
    };
    compute::blocking(move || -> Result<String, String> {
        let groups = evaluation::aggregate(&runs);
        let against = match before {
            Some((id, json)) => {
                // Parsed here, off the runtime: a stored result holds every run and plot.
                let earlier: EvaluationResult =
                    serde_json::from_str(&json).map_err(|e| format!("the baseline evaluation {id}'s stored result is corrupt: {e}"))?;
                let now: Vec<Scored> = runs.iter().filter_map(Scored::of).collect();
                Some((format!("evaluation {id}"), baseline::compare(&Baseline::from_runs_json(&earlier.runs), &now)))
            }
            None => None,
        };
        let mut plots =
            vec![("error-vs-distance".to_string(), evaluation::error_vs_distance_svg(&runs)), ("error-cdf".to_string(), evaluation::error_cdf_svg(&runs))];
        let mut logs: Vec<&str> = runs.iter().map(|r| r.log.as_str()).collect();
        logs.dedup();
        for log in logs {
            let of: Vec<&Run> = runs.iter().filter(|r| r.log == log).collect();
            plots.push((format!("track-{log}"), evaluation::tracks_svg(log, &of)));
        }
        let result = EvaluationResult {
            groups: serde_json::to_value(&groups).map_err(|e| e.to_string())?,
            runs: serde_json::to_value(&runs).map_err(|e| e.to_string())?,
            markdown: evaluation::report_markdown(&groups, &evaluation::fused_vs_best(&runs), against.as_ref().map(|(label, c)| (label.as_str(), c))),
            skipped,
            plots,
            baseline: against.map(|(_, c)| serde_json::to_value(c)).transpose().map_err(|e| e.to_string())?,
        };
        serde_json::to_string(&result).map_err(|e| e.to_string())
    })
    .await
    .map_err(|e| e.to_string())?
    .map(Some)
}

/// The baseline evaluation's id and stored result JSON (it was done when the job was posted).
async fn baseline_result(state: &AppState, tenant: &str, id: &str) -> Result<(String, String), String> {
    let rec = state.store.get_evaluation(tenant, id).await.map_err(|e| format!("the baseline evaluation {id}: {e}"))?;
    let json = rec.result_json.ok_or_else(|| format!("the baseline evaluation {id} has no result ({})", rec.status))?;
    Ok((id.to_string(), json))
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
    // Read once for all the session's runs.
    let with = compute::made_with(state, &rec).await?;
    let mut out = Vec::new();
    for &system in &req.systems {
        for strategy in &req.strategies {
            let s: Strategy = strategy.parse().map_err(|e: String| ApiError::invalid_field("strategies", e))?;
            // The same (cached) track and correction as `GET …/track?strategy=`.
            let (ses, pdr, c) = compute::corrected_with(state, &rec, Some(system), s, &with).await?;
            let ev = eval::evaluate(&c.track, &ses.checkpoints).map_err(|e| ApiError::unprocessable(format!("cannot score: {e}")))?;
            let step_count = eval::step_count(&pdr.diagnostics.step_times, &ses.true_steps);
            out.push(Run {
                log: rec.id.clone(),
                strategy: strategy.clone(),
                system,
                track: c.track,
                checkpoints: ses.checkpoints.clone(),
                eval: Some(ev),
                step_count,
                fold: None,
            });
        }
    }
    Ok(out)
}
