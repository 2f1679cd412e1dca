//! Replaying a log as a live phone: send the planned batches in order, paced at the log's
//! own time × speed, retrying transient failures, and remembering the last ack so a restart
//! resumes where the previous run stopped.

use crate::api::{ApiError, BatchAck, Client, NewSession};
use crate::batches::{self, PlanError, Planned, Streams};
use crate::logfile::{self, LogError};
use crate::retry::{RetryPolicy, retrying};
use crate::state::{self, ReplayState, StateError};
use crate::steps_source::{self, StepSource};
use indicatif::ProgressBar;
use krok_engine::ingest::{self, IngestError, IngestOptions};
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("parsing the log: {0}")]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    State(#[from] StateError),
    #[error(transparent)]
    Api(#[from] ApiError),
    #[error("state file {path} was written for {what}; use the same settings, pass another --state, or delete it to start over")]
    StateMismatch { path: PathBuf, what: String },
}

/// A log turned into batches.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub plan: Vec<Planned>,
    pub steps: usize,
    pub step_source: StepSource,
}

/// Read and parse a log and plan its batches.
pub fn prepare(path: &Path, opts: &IngestOptions, batch_seconds: f64) -> Result<Prepared, ReplayError> {
    let input = logfile::read_input(path)?;
    let ing = ingest::ingest(input, opts)?;
    if ing.report.malformed > 0 {
        tracing::warn!("{}: skipped {} malformed line(s)", path.display(), ing.report.malformed);
    }
    let (steps, step_source) = steps_source::steps(&ing.session);
    let (streams, dropped) = Streams::from_session_counted(&ing.session, steps);
    if dropped > 0 {
        tracing::warn!("{}: {dropped} record(s) with impossible values are not sent", path.display());
    }
    let mut plan = batches::plan(&streams, batch_seconds)?;
    // A log timed from app start or boot (IPIN) says in every batch how its clock maps to
    // UTC, so the session's exports carry UTC times.
    let offset = batches::clock_offset(&ing.session, &streams);
    for p in &mut plan {
        p.batch.clock_unix_offset_s = offset;
    }
    Ok(Prepared { plan, steps: streams.steps.len(), step_source })
}

/// What one run should do.
#[derive(Debug, Clone)]
pub struct ReplayJob {
    /// The server URL as given (stored in the state to notice a change of server).
    pub server: String,
    /// An existing session to send to; `None` creates one with `new_session` (unless the
    /// state file names one).
    pub session: Option<String>,
    pub new_session: NewSession,
    pub state_path: PathBuf,
    pub batch_seconds: f64,
    /// Multiple of real time; 0 (or infinite) sends as fast as the server answers.
    pub speed: f64,
    pub retry: RetryPolicy,
}

/// What one run did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplaySummary {
    pub session_id: String,
    /// Batches already acked by an earlier run and so skipped.
    pub resumed_after: u64,
    pub sent: u64,
    /// Acks that said the server already had the batch (a retry after a lost response).
    pub duplicates: u64,
    pub retries: u64,
    pub steps_sent: u64,
}

/// Find the session and the first unacknowledged batch, from the state file or from scratch.
async fn resolve(client: &Client, job: &ReplayJob, plan_len: u64, summary: &mut ReplaySummary) -> Result<ReplayState, ReplayError> {
    if let Some(st) = state::load(&job.state_path)? {
        let same_target = st.server == job.server && job.session.as_ref().is_none_or(|s| *s == st.session_id);
        if same_target {
            if st.batch_seconds != job.batch_seconds || st.batches_total != plan_len {
                return Err(ReplayError::StateMismatch {
                    path: job.state_path.clone(),
                    what: format!("--batch-seconds {} and {} batches (now {} and {plan_len})", st.batch_seconds, st.batches_total, job.batch_seconds),
                });
            }
            tracing::info!("resuming session {} after batch {}", st.session_id, st.last_acked_seq);
            return Ok(st);
        }
        return Err(ReplayError::StateMismatch { path: job.state_path.clone(), what: format!("session {} on {}", st.session_id, st.server) });
    }
    let session_id = match &job.session {
        Some(id) => id.clone(),
        None => {
            // Creating is not idempotent: a retry after a lost response can leave an unused
            // session behind on the server, which is harmless, while giving up loses the run.
            let created = retrying(
                &job.retry,
                || client.create_session(&job.new_session),
                |n, e, w| {
                    summary.retries += 1;
                    tracing::warn!("creating the session failed ({e}); retry {n} in {w:.1?}");
                },
            )
            .await?;
            tracing::info!("created session {}", created.id);
            created.id
        }
    };
    let st = ReplayState { server: job.server.clone(), session_id, last_acked_seq: 0, batch_seconds: job.batch_seconds, batches_total: plan_len };
    // Saved before the first batch so a crash right away still resumes into this session.
    state::save(&job.state_path, &st)?;
    Ok(st)
}

/// When batch `p` is due, relative to the first batch this run sends.
fn due(first_end: f64, p: &Planned, speed: f64) -> Option<Duration> {
    if !(speed.is_finite() && speed > 0.0) {
        return None;
    }
    Some(Duration::from_secs_f64(((p.end - first_end) / speed).max(0.0)))
}

/// Send the plan (or what of it the state says is still unacknowledged).
pub async fn run(client: &Client, plan: &[Planned], job: &ReplayJob, pb: &ProgressBar) -> Result<ReplaySummary, ReplayError> {
    let mut summary = ReplaySummary::default();
    let mut st = resolve(client, job, plan.len() as u64, &mut summary).await?;
    summary.session_id = st.session_id.clone();
    summary.resumed_after = st.last_acked_seq;
    let todo: Vec<&Planned> = plan.iter().filter(|p| p.batch.seq > st.last_acked_seq).collect();
    pb.set_length(plan.len() as u64);
    pb.set_position(st.last_acked_seq.min(plan.len() as u64));
    let Some(first) = todo.first() else {
        pb.finish_with_message("nothing left to send");
        return Ok(summary);
    };
    let (first_end, t0) = (first.end, Instant::now());
    for p in todo {
        if let Some(d) = due(first_end, p, job.speed) {
            tokio::time::sleep_until(t0 + d).await;
        }
        let ack: BatchAck = retrying(
            &job.retry,
            || client.post_batch(&st.session_id, &p.batch),
            |n, e, w| {
                summary.retries += 1;
                pb.set_message(format!("retry {n} of batch {} in {w:.1?}", p.batch.seq));
                // Suspended so the warning does not tear through the bar on a terminal.
                pb.suspend(|| tracing::warn!("batch {} failed ({e}); retry {n} in {w:.1?}", p.batch.seq));
            },
        )
        .await?;
        if ack.seq != p.batch.seq {
            tracing::warn!("server acked seq {} for batch {}", ack.seq, p.batch.seq);
        }
        summary.sent += 1;
        summary.duplicates += u64::from(ack.duplicate);
        summary.steps_sent += p.batch.steps.len() as u64;
        st.last_acked_seq = p.batch.seq;
        state::save(&job.state_path, &st)?;
        pb.set_position(p.batch.seq);
        pb.set_message(format!("{} steps sent", summary.steps_sent));
    }
    pb.finish_with_message(format!("{} batches, {} steps sent", summary.sent, summary.steps_sent));
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batches::Batch;

    fn p(end: f64) -> Planned {
        Planned { batch: Batch::default(), start: end - 1.0, end }
    }

    #[test]
    fn pacing_scales_session_time_by_speed() {
        assert_eq!(due(10.0, &p(12.0), 1.0), Some(Duration::from_secs(2)));
        assert_eq!(due(10.0, &p(12.0), 4.0), Some(Duration::from_millis(500)));
        assert_eq!(due(10.0, &p(12.0), 0.0), None);
        assert_eq!(due(10.0, &p(12.0), f64::INFINITY), None);
        assert_eq!(due(10.0, &p(9.0), 1.0), Some(Duration::ZERO));
    }
}
