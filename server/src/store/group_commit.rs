//! Group commit of live batches (SQLite). Every acknowledged batch must be on disk
//! (`synchronous=FULL`: an fsync per commit), so batches posted at the same time share one
//! transaction: `put_batch` queues its batch and waits; one OS thread, owning its own
//! connection, takes everything queued, writes it in one transaction with direct calls into
//! SQLite (prepared statements kept across groups), commits once and only then answers each
//! caller. Through sqlx every statement was a hand-off to sqlx's worker thread and back;
//! under load those hand-offs, not SQLite, were much of what each POST cost.
//!
//! Within the transaction each batch is inserted only if it passes its checks, so a refused
//! batch (session full, span too long, no such session, an upload's session) or a replay
//! writes nothing and leaves the others in; it is then answered with its reason. A database
//! error on commit (disk full, I/O) fails the whole group, and no batch of it is acknowledged.
//!
//! The thread's connection is a second writer beside the pool's: SQLite serialises them
//! (`BEGIN IMMEDIATE` here and in the pool's transactions, each waiting out the other under
//! the busy timeout).

use super::{BatchLimits, Result, StoreError};
use crate::model::{BatchOutcome, NewBatch, now_ms};
use rusqlite::{Connection, OpenFlags, OptionalExtension, params};
use std::path::Path;
use std::time::Duration;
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

fn gone() -> StoreError {
    StoreError::Sqlite("the live-batch writer has stopped".into())
}

impl GroupCommit {
    /// Open the database file (already migrated) for the writer thread and start it; the
    /// thread ends when this is dropped.
    pub(super) fn spawn(path: &Path, busy_timeout: Duration) -> Result<Self> {
        let conn = open(path, busy_timeout)?;
        let (queue, rx) = mpsc::channel(QUEUE);
        std::thread::Builder::new()
            .name("krok-batch-writer".into())
            .spawn(move || run(conn, rx))
            .map_err(|e| StoreError::Sqlite(format!("starting the live-batch writer: {e}")))?;
        Ok(GroupCommit { queue })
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
        self.queue.send(job).await.map_err(|_| gone())?;
        answer.await.map_err(|_| gone())?
    }
}

/// The writer's connection: the same durability as the pool's (WAL, fsync on every commit).
fn open(path: &Path, busy_timeout: Duration) -> Result<Connection> {
    let name = path.to_string_lossy();
    // sqlx names an in-memory database this way; another connection cannot share it.
    if name == ":memory:" || name.starts_with("file:sqlx-in-memory") {
        return Err(StoreError::Sqlite("live batches need a database file, not an in-memory database".into()));
    }
    let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
    conn.busy_timeout(busy_timeout)?;
    let mode: String = conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(StoreError::Sqlite(format!("the database would not go into WAL mode (it is in {mode})")));
    }
    conn.execute_batch("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON")?;
    Ok(conn)
}

fn run(conn: Connection, mut rx: mpsc::Receiver<Job>) {
    let mut jobs = Vec::with_capacity(MAX_GROUP);
    while let Some(first) = rx.blocking_recv() {
        jobs.push(first);
        // Everything that queued while the last group committed.
        while jobs.len() < MAX_GROUP {
            match rx.try_recv() {
                Ok(j) => jobs.push(j),
                Err(_) => break,
            }
        }
        match write_group(&conn, &jobs) {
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
                    let _ = job.reply.send(Err(StoreError::Sqlite(msg.clone())));
                }
            }
        }
    }
}

/// One transaction for the whole group. `Err`: the transaction failed (begin, commit, a
/// statement the database refused mid-batch) and nothing of the group was committed.
fn write_group(conn: &Connection, jobs: &[Job]) -> rusqlite::Result<Vec<Result<BatchOutcome>>> {
    // IMMEDIATE: take the write lock now (waiting out the pool's writer), so no statement
    // of the group can meet a busy database halfway.
    conn.prepare_cached("BEGIN IMMEDIATE")?.execute([])?;
    let now = now_ms();
    let written: rusqlite::Result<Vec<_>> = jobs.iter().map(|j| write_one(conn, j, now)).collect();
    let committed = written.and_then(|out| conn.prepare_cached("COMMIT")?.execute([]).map(|_| out));
    if committed.is_err() && !conn.is_autocommit() {
        // The error is what the callers get; a failed rollback leaves nothing more to tell.
        let _ = conn.execute_batch("ROLLBACK");
    }
    committed
}

/// The session's state and whether the seq is stored, in one statement.
const READ_SQL: &str = "SELECT source = 'upload', steps_total, t_min, t_max, batch_bytes, \
     EXISTS (SELECT 1 FROM batches WHERE session_id = ?2 AND seq = ?3) \
     FROM sessions WHERE tenant_id = ?1 AND id = ?2";

const INSERT_SQL: &str = "INSERT INTO batches (session_id, seq, body, steps, received_ms, t_min, t_max) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)";

const COUNT_SQL: &str = "UPDATE sessions SET source = 'live', rev = rev + 1, steps_total = steps_total + ?2, batch_bytes = batch_bytes + ?3, \
     t_min = CASE WHEN ?4 IS NULL THEN t_min ELSE MIN(COALESCE(t_min, ?4), ?4) END, \
     t_max = CASE WHEN ?5 IS NULL THEN t_max ELSE MAX(COALESCE(t_max, ?5), ?5) END \
     WHERE id = ?1 RETURNING steps_total";

/// A session as the batch's checks need it.
struct SessionState {
    upload: bool,
    steps_total: i64,
    range: (Option<f64>, Option<f64>),
    batch_bytes: i64,
    dup: bool,
}

/// One batch: `Ok(answer)` (stored, a replay, or refused with the reason); `Err` breaks the
/// group.
fn write_one(conn: &Connection, j: &Job, now: i64) -> rusqlite::Result<Result<BatchOutcome>> {
    let state = conn
        .prepare_cached(READ_SQL)?
        .query_row(params![j.tenant_id, j.session_id, j.seq], |r| {
            Ok(SessionState { upload: r.get(0)?, steps_total: r.get(1)?, range: (r.get(2)?, r.get(3)?), batch_bytes: r.get(4)?, dup: r.get(5)? })
        })
        .optional();
    let state = match state {
        Ok(Some(s)) => s,
        Ok(None) => return Ok(Err(StoreError::NotFound("session"))),
        // SQLite rolled the transaction back (I/O error, out of memory): the group fails,
        // or the next statements would run outside it.
        Err(e) if conn.is_autocommit() => return Err(e),
        // Nothing written yet: only this batch fails.
        Err(e) => return Ok(Err(e.into())),
    };
    match admit(&state, j) {
        Ok(None) => {}
        Ok(Some(replay)) => return Ok(Ok(replay)),
        Err(refused) => return Ok(Err(refused)),
    }
    // The batch and its session's counters, in or out together: a failure undoes only
    // this batch.
    conn.prepare_cached("SAVEPOINT batch")?.execute([])?;
    match insert(conn, j, now) {
        Ok(steps_total) => {
            conn.prepare_cached("RELEASE batch")?.execute([])?;
            Ok(Ok(BatchOutcome { duplicate: false, steps_total }))
        }
        Err(e) => {
            conn.execute_batch("ROLLBACK TO batch; RELEASE batch")?;
            Ok(Err(e.into()))
        }
    }
}

fn insert(conn: &Connection, j: &Job, now: i64) -> rusqlite::Result<i64> {
    let (lo, hi) = (j.range.map(|r| r.0), j.range.map(|r| r.1));
    let bytes = j.body.len() as i64;
    conn.prepare_cached(INSERT_SQL)?.execute(params![j.session_id, j.seq, j.body, j.steps, now, lo, hi])?;
    conn.prepare_cached(COUNT_SQL)?.query_row(params![j.session_id, j.steps, bytes, lo, hi], |r| r.get(0))
}

/// Checks against the session as it is now in this transaction (earlier batches of the group
/// included), so two batches at once cannot both stretch or overfill it. `Ok(Some)`: the
/// seq is stored (a replay changes nothing); `Ok(None)`: write it.
fn admit(s: &SessionState, j: &Job) -> Result<Option<BatchOutcome>> {
    if s.upload {
        return Err(StoreError::Conflict("the session holds an uploaded log; live batches go to a new session".into()));
    }
    if s.dup {
        return Ok(Some(BatchOutcome { duplicate: true, steps_total: s.steps_total }));
    }
    let max_span_s = j.limits.max_span_s;
    if let (Some((lo, hi)), (Some(cl), Some(ch))) = (j.range, s.range)
        && hi.max(ch) - lo.min(cl) > max_span_s
    {
        return Err(StoreError::SpanTooLong { lo: cl, hi: ch, max_span_s });
    }
    // Memory to rebuild the session grows with these, so they are capped by configuration.
    let bytes = s.batch_bytes + j.body.len() as i64;
    if bytes > j.limits.max_bytes {
        return Err(StoreError::SessionFull { what: "bytes of batches", have: bytes, max: j.limits.max_bytes });
    }
    let steps = s.steps_total + j.steps;
    if steps > j.limits.max_steps {
        return Err(StoreError::SessionFull { what: "steps", have: steps, max: j.limits.max_steps });
    }
    Ok(None)
}
