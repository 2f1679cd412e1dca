//! Group commit of live batches (SQLite). Every acknowledged batch must be on disk
//! (`synchronous=FULL`: an fsync per commit), so batches posted at the same time share one
//! transaction: `put_batch` queues its batch and waits; one task takes everything queued,
//! writes it in one transaction, commits once and only then answers each caller.
//!
//! Within the transaction each batch is inserted only if it passes its checks, so a refused
//! batch (session full, span too long, no such session, an upload's session) or a replay
//! writes nothing and leaves the others in; it is then answered with its reason. The
//! batches go to the connection's thread in chunks of up to 32 per statement: under load the
//! hand-offs between threads, not SQLite, were what each POST waited for. A database error
//! (disk full, I/O) fails the whole group, and no batch of it is acknowledged.
//!
//! The task borrows the single writer connection from the pool for each group, so other
//! writes still queue behind it (and it behind them) in the pool's order.

use super::{BatchLimits, Result, StoreError};
use crate::model::{BatchOutcome, NewBatch, now_ms};
use sqlx::sqlite::{SqlitePool, SqliteRow};
use sqlx::{Row, SqliteConnection};
use std::sync::LazyLock;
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

/// One transaction for the whole group. `Err`: the transaction failed (begin, commit, a
/// statement the database refused) and nothing of the group was committed.
async fn write_group(writer: &SqlitePool, jobs: &[Job]) -> std::result::Result<Vec<Result<BatchOutcome>>, sqlx::Error> {
    let mut tx = writer.begin().await?;
    let mut outcomes: Vec<Option<Result<BatchOutcome>>> = (0..jobs.len()).map(|_| None).collect();
    let mut start = 0;
    while start < jobs.len() {
        let left = jobs.len() - start;
        // The largest chunk that fits (CHUNKS ends with 1).
        let k = CHUNKS.iter().position(|&m| m <= left).unwrap_or(CHUNKS.len() - 1);
        let (sql, m) = (CHUNK_SQL[k].as_str(), CHUNKS[k]);
        let chunk = &jobs[start..start + m];
        let now = now_ms();
        let mut q = sqlx::query(sql);
        for (i, j) in chunk.iter().enumerate() {
            for &k in &ONE.1 {
                q = bind_param(q, j, k, now, i as i64);
            }
        }
        for row in q.fetch_all(&mut *tx).await? {
            let (i, steps_total): (i64, i64) = (row.try_get(0)?, row.try_get(1)?);
            if let Some(slot) = usize::try_from(i).ok().filter(|&i| i < m).and_then(|i| outcomes.get_mut(start + i)) {
                *slot = Some(Ok(BatchOutcome { duplicate: false, steps_total }));
            }
        }
        // Not written by the chunk: a replay or a refusal, answered here with its reason
        // (or written here, should the checks in SQL ever be stricter than `admit`'s).
        for (i, j) in chunk.iter().enumerate() {
            if outcomes[start + i].is_none() {
                outcomes[start + i] = Some(write_one(&mut tx, j).await?);
            }
        }
        start += m;
    }
    tx.commit().await?;
    Ok(outcomes.into_iter().map(|o| o.unwrap_or(Err(StoreError::NotFound("batch")))).collect())
}

/// Batches per chunk statement: a group is written in as few chunks as these sizes allow,
/// each one round trip to the connection's thread (a prepared statement cached per size).
const CHUNKS: [usize; 6] = [32, 16, 8, 4, 2, 1];
#[cfg(test)]
const PARAMS: usize = 13;
static CHUNK_SQL: LazyLock<Vec<String>> = LazyLock::new(|| CHUNKS.iter().map(|&m| chunk_sql(m)).collect());

/// One batch of a chunk: inserted only if it passes every check `admit` makes (the session
/// is this tenant's and not an upload, the seq is new, span, bytes and steps within the
/// limits), checked against the session as earlier statements left it; then its session's
/// counters, only if the insert happened (`changes()`: the insert's row count), returning
/// the batch's index in the chunk and the new total. Parameters: {1} session, {2} seq,
/// {3} body, {4} steps, {5} received ms, {6} t lo, {7} t hi, {8} body bytes, {9} tenant,
/// {10} max span s, {11} max bytes, {12} max steps, {13} index.
const ONE_OF_CHUNK: &str = "INSERT INTO batches (session_id, seq, body, steps, received_ms, t_min, t_max) \
     SELECT {1}, {2}, {3}, {4}, {5}, {6}, {7} FROM sessions s \
     WHERE s.id = {1} AND s.tenant_id = {9} AND s.source <> 'upload' \
       AND NOT EXISTS (SELECT 1 FROM batches b WHERE b.session_id = {1} AND b.seq = {2}) \
       AND ({6} IS NULL OR s.t_min IS NULL OR s.t_max IS NULL OR MAX({7}, s.t_max) - MIN({6}, s.t_min) <= {10}) \
       AND s.batch_bytes + {8} <= {11} AND s.steps_total + {4} <= {12}; \
     UPDATE sessions SET source = 'live', rev = rev + 1, steps_total = steps_total + {4}, batch_bytes = batch_bytes + {8}, \
       t_min = CASE WHEN {6} IS NULL THEN t_min ELSE MIN(COALESCE(t_min, {6}), {6}) END, \
       t_max = CASE WHEN {7} IS NULL THEN t_max ELSE MAX(COALESCE(t_max, {7}), {7}) END \
       WHERE id = {1} AND changes() = 1 RETURNING {13}, steps_total";

/// `ONE_OF_CHUNK` with `?` for its placeholders, and the placeholder of each `?` in order.
/// Plain `?`s, not numbered `?NNN`: sqlx binds a multi-statement query's arguments to each
/// statement's parameters in turn, and a statement that skips numbers (one batch's UPDATE uses
/// five of its thirteen) would have the gaps filled from the arguments, shifting the rest.
static ONE: LazyLock<(String, Vec<usize>)> = LazyLock::new(|| positional(ONE_OF_CHUNK));

fn positional(template: &str) -> (String, Vec<usize>) {
    let (mut sql, mut order, mut rest) = (String::with_capacity(template.len()), Vec::new(), template);
    while let Some((head, tail)) = rest.split_once('{') {
        let (k, tail) = tail.split_once('}').unwrap_or((tail, ""));
        sql.push_str(head);
        sql.push('?');
        // The template is this file's constant; `placeholders_are_bound_in_order` checks it.
        order.push(k.parse().unwrap_or(0));
        rest = tail;
    }
    sql.push_str(rest);
    (sql, order)
}

fn chunk_sql(m: usize) -> String {
    vec![ONE.0.as_str(); m].join("; ")
}

type SqliteQuery<'q> = sqlx::query::Query<'q, sqlx::Sqlite, sqlx::sqlite::SqliteArguments>;

/// Bind placeholder `{k}` of `ONE_OF_CHUNK` for batch `j`, the `idx`th of its chunk.
fn bind_param<'q>(q: SqliteQuery<'q>, j: &'q Job, k: usize, now: i64, idx: i64) -> SqliteQuery<'q> {
    match k {
        1 => q.bind(&j.session_id),
        2 => q.bind(j.seq),
        3 => q.bind(&j.body),
        4 => q.bind(j.steps),
        5 => q.bind(now),
        6 => q.bind(j.range.map(|r| r.0)),
        7 => q.bind(j.range.map(|r| r.1)),
        8 => q.bind(j.body.len() as i64),
        9 => q.bind(&j.tenant_id),
        10 => q.bind(j.limits.max_span_s),
        11 => q.bind(j.limits.max_bytes),
        12 => q.bind(j.limits.max_steps),
        _ => q.bind(idx),
    }
}

/// The session's state and whether the seq is stored, in one statement.
const READ_SQL: &str = "SELECT source, steps_total, t_min, t_max, batch_bytes, \
     EXISTS (SELECT 1 FROM batches WHERE session_id = ?2 AND seq = ?3) AS dup \
     FROM sessions WHERE tenant_id = ?1 AND id = ?2";

/// The batch and its session's counters, in or out together: one round trip to the
/// connection's thread, under a savepoint so a failure undoes only this batch.
const WRITE_SQL: &str = "SAVEPOINT batch; \
     INSERT INTO batches (session_id, seq, body, steps, received_ms, t_min, t_max) VALUES (?, ?, ?, ?, ?, ?, ?); \
     UPDATE sessions SET source = 'live', rev = rev + 1, steps_total = steps_total + ?, batch_bytes = batch_bytes + ?, \
       t_min = CASE WHEN ? IS NULL THEN t_min ELSE MIN(COALESCE(t_min, ?), ?) END, \
       t_max = CASE WHEN ? IS NULL THEN t_max ELSE MAX(COALESCE(t_max, ?), ?) END \
       WHERE id = ? RETURNING steps_total; \
     RELEASE batch";

/// A batch its chunk did not write: `Ok(answer)` (a replay, or refused with the reason, or
/// stored); `Err` breaks the group.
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
    let (lo, hi) = (j.range.map(|r| r.0), j.range.map(|r| r.1));
    // The `?`s in order (see `ONE`).
    let written = sqlx::query(WRITE_SQL)
        .bind(&j.session_id)
        .bind(j.seq)
        .bind(&j.body)
        .bind(j.steps)
        .bind(now_ms())
        .bind(lo)
        .bind(hi)
        .bind(j.steps)
        .bind(j.body.len() as i64)
        .bind(lo)
        .bind(lo)
        .bind(lo)
        .bind(hi)
        .bind(hi)
        .bind(hi)
        .bind(&j.session_id)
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
    if let (Some((lo, hi)), Some(cl), Some(ch)) = (j.range, cur_lo, cur_hi)
        && hi.max(ch) - lo.min(cl) > max_span_s
    {
        return Err(StoreError::SpanTooLong { lo: cl, hi: ch, max_span_s });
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholders_are_bound_in_order() {
        let (sql, order) = positional(ONE_OF_CHUNK);
        assert!(!sql.contains('{') && !sql.contains('}'), "{sql}");
        assert_eq!(sql.matches('?').count(), order.len());
        // Every placeholder is one `bind_param` knows, and each is used.
        assert!(order.iter().all(|k| (1..=PARAMS).contains(k)), "{order:?}");
        assert!((1..=PARAMS).all(|k| order.contains(&k)));
        assert_eq!(chunk_sql(3).matches('?').count(), 3 * order.len());
    }
}
