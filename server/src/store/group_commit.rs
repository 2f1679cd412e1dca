//! Group commit of live batches (SQLite). Every acknowledged batch must be on disk
//! (`synchronous=FULL`: an fsync per commit), so batches posted at the same time share one
//! transaction: `put_batch` queues its batch and waits; one task takes everything queued,
//! writes each batch under its own savepoint (a refused or failed batch leaves the others
//! in), commits once and only then answers each caller.
//!
//! The task borrows the single writer connection from the pool for each group, so other
//! writes still queue behind it (and it behind them) in the pool's order.

use super::{BatchLimits, Result, StoreError};
use crate::model::{BatchOutcome, NewBatch, now_ms};
use sqlx::sqlite::{SqlitePool, SqliteRow};
use sqlx::{Row, SqliteConnection};
use tokio::sync::{mpsc, oneshot};

/// Most batches in one transaction: bounds how long another writer waits behind a group.
const MAX_GROUP: usize = 512;
/// Batches waiting for the committer; past it callers wait to queue.
const QUEUE: usize = 4096;

struct Job {
    tenant_id: String,
    session_id: String,
    seq: i64,
    body: String,
    steps: i64,
    range: Option<(f64, f64)>,
    limits: BatchLimits,
    reply: oneshot::Sender<Result<BatchOutcome>>,
}

pub(super) struct GroupCommit {
    queue: mpsc::Sender<Job>,
}

impl GroupCommit {
    /// Start the committing task (on the current Tokio runtime); it ends when this is dropped.
    pub(super) fn spawn(writer: SqlitePool) -> Self {
        let (queue, rx) = mpsc::channel(QUEUE);
        tokio::spawn(run(writer, rx));
        GroupCommit { queue }
    }

    /// Store one batch; answers once the transaction holding it has committed.
    pub(super) async fn put(&self, tenant_id: &str, session_id: &str, b: NewBatch<'_>, limits: BatchLimits) -> Result<BatchOutcome> {
        let (reply, answer) = oneshot::channel();
        let job = Job {
            tenant_id: tenant_id.to_string(),
            session_id: session_id.to_string(),
            seq: b.seq,
            body: b.body.to_string(),
            steps: b.steps,
            range: b.range,
            limits,
            reply,
        };
        self.queue.send(job).await.map_err(|_| StoreError::Db(sqlx::Error::PoolClosed))?;
        answer.await.map_err(|_| StoreError::Db(sqlx::Error::PoolClosed))?
    }
}

async fn run(writer: SqlitePool, mut rx: mpsc::Receiver<Job>) {
    let mut jobs = Vec::with_capacity(MAX_GROUP);
    while rx.recv_many(&mut jobs, MAX_GROUP).await > 0 {
        match write_group(&writer, &jobs).await {
            Ok(outcomes) => {
                for (job, out) in jobs.drain(..).zip(outcomes) {
                    let _ = job.reply.send(out);
                }
            }
            // Nothing of the group is stored (the transaction was not committed): every
            // batch in it gets the error, none an acknowledgement.
            Err(e) => {
                tracing::error!(error = %e, batches = jobs.len(), "a group of live batches failed to commit");
                let msg = e.to_string();
                for job in jobs.drain(..) {
                    let _ = job.reply.send(Err(StoreError::Db(sqlx::Error::Protocol(msg.clone()))));
                }
            }
        }
    }
}

/// One transaction for the whole group. `Err`: the transaction itself failed (begin,
/// commit, a savepoint that could not be rolled back) and nothing was committed.
async fn write_group(writer: &SqlitePool, jobs: &[Job]) -> std::result::Result<Vec<Result<BatchOutcome>>, sqlx::Error> {
    let mut tx = writer.begin().await?;
    let mut outcomes = Vec::with_capacity(jobs.len());
    for job in jobs {
        outcomes.push(write_one(&mut tx, job).await?);
    }
    tx.commit().await?;
    Ok(outcomes)
}

/// The session's state and whether the seq is stored, in one statement.
const READ_SQL: &str = "SELECT source, steps_total, t_min, t_max, batch_bytes, \
     EXISTS (SELECT 1 FROM batches WHERE session_id = ?2 AND seq = ?3) AS dup \
     FROM sessions WHERE tenant_id = ?1 AND id = ?2";

/// The batch and its session's counters, in or out together: one round trip to the
/// connection's thread, under a savepoint so a failure undoes only this batch.
const WRITE_SQL: &str = "SAVEPOINT batch; \
     INSERT INTO batches (session_id, seq, body, steps, received_ms, t_min, t_max) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7); \
     UPDATE sessions SET source = 'live', rev = rev + 1, steps_total = steps_total + ?4, batch_bytes = batch_bytes + ?8, \
       t_min = CASE WHEN ?6 IS NULL THEN t_min ELSE MIN(COALESCE(t_min, ?6), ?6) END, \
       t_max = CASE WHEN ?7 IS NULL THEN t_max ELSE MAX(COALESCE(t_max, ?7), ?7) END \
       WHERE id = ?1 RETURNING steps_total; \
     RELEASE batch";

/// `Ok(answer)` for this batch (stored, a replay, or refused); `Err` breaks the group.
async fn write_one(conn: &mut SqliteConnection, j: &Job) -> std::result::Result<Result<BatchOutcome>, sqlx::Error> {
    let row = match sqlx::query(READ_SQL).bind(&j.tenant_id).bind(&j.session_id).bind(j.seq).fetch_optional(&mut *conn).await {
        Ok(Some(row)) => row,
        Ok(None) => return Ok(Err(StoreError::NotFound("session"))),
        // Nothing written yet: only this batch fails.
        Err(e) => return Ok(Err(e.into())),
    };
    match admit(&row, j) {
        Ok(None) => {}
        Ok(Some(replay)) => return Ok(Ok(replay)),
        Err(refused) => return Ok(Err(refused)),
    }
    let written = sqlx::query(WRITE_SQL)
        .bind(&j.session_id)
        .bind(j.seq)
        .bind(&j.body)
        .bind(j.steps)
        .bind(now_ms())
        .bind(j.range.map(|r| r.0))
        .bind(j.range.map(|r| r.1))
        .bind(j.body.len() as i64)
        // fetch_all, not fetch_one: every statement, the RELEASE too, must run.
        .fetch_all(&mut *conn)
        .await;
    let rows = match written {
        Ok(rows) => rows,
        Err(e) => {
            sqlx::raw_sql("ROLLBACK TO batch; RELEASE batch").execute(&mut *conn).await?;
            return Ok(Err(e.into()));
        }
    };
    let total = match rows.first().map(|r| r.try_get::<i64, _>(0)) {
        Some(Ok(t)) => t,
        // Stored but its total unreadable: the batch is in (it commits with the group); the
        // caller gets an error and, retrying, a duplicate.
        Some(Err(e)) => return Ok(Err(e.into())),
        None => return Ok(Err(StoreError::NotFound("session"))),
    };
    Ok(Ok(BatchOutcome { duplicate: false, steps_total: total }))
}

/// Checks against the session as it is now in this transaction (earlier batches of the group
/// included), so two batches at once cannot both stretch or overfill it. `Ok(Some)`: the
/// seq is stored (a replay changes nothing); `Ok(None)`: write it.
fn admit(row: &SqliteRow, j: &Job) -> Result<Option<BatchOutcome>> {
    if row.try_get::<String, _>("source")? == "upload" {
        return Err(StoreError::Conflict("the session holds an uploaded log; live batches go to a new session".into()));
    }
    let steps_total: i64 = row.try_get("steps_total")?;
    if row.try_get::<bool, _>("dup")? {
        return Ok(Some(BatchOutcome { duplicate: true, steps_total }));
    }
    let max_span_s = j.limits.max_span_s;
    let (cur_lo, cur_hi): (Option<f64>, Option<f64>) = (row.try_get("t_min")?, row.try_get("t_max")?);
    if let (Some((lo, hi)), Some(cl), Some(ch)) = (j.range, cur_lo, cur_hi) {
        if hi.max(ch) - lo.min(cl) > max_span_s {
            return Err(StoreError::SpanTooLong { lo: cl, hi: ch, max_span_s });
        }
    }
    // Memory to rebuild the session grows with these, so they are capped by configuration.
    let bytes = row.try_get::<i64, _>("batch_bytes")? + j.body.len() as i64;
    if bytes > j.limits.max_bytes {
        return Err(StoreError::SessionFull { what: "bytes of batches", have: bytes, max: j.limits.max_bytes });
    }
    let steps = steps_total + j.steps;
    if steps > j.limits.max_steps {
        return Err(StoreError::SessionFull { what: "steps", have: steps, max: j.limits.max_steps });
    }
    Ok(None)
}
