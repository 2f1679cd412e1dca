//! SQLite storage: WAL, a busy timeout, and one writer connection in a pool so concurrent
//! writes queue there instead of failing with SQLITE_BUSY. Live batches are group-committed
//! on a second writer connection of their own, on a thread of its own
//! ([`super::group_commit`]); the two take SQLite's write lock in turn, so every write
//! transaction here begins IMMEDIATE ([`write_tx`]).

use super::group_commit::GroupCommit;
use super::rows::{EVAL_COLS, SESSION_COLS, WALKER_SELECT, evaluation_row, key_grant, key_info, session_row, tenant_row, walker_row};
use super::{BatchLimits, ClaimedJob, Result, Store, StoreError};
use crate::model::*;
use async_trait::async_trait;
use sqlx::Row;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// How long a write waits for SQLite's write lock (held by the other writer connection).
const BUSY_TIMEOUT: Duration = Duration::from_secs(10);

/// A write transaction on the pool's writer. IMMEDIATE takes the write lock at BEGIN
/// (waiting under the busy timeout): a deferred one that read first would fail with
/// SQLITE_BUSY, unwaited, had the batch writer committed in between.
pub(super) async fn write_tx(writer: &SqlitePool) -> std::result::Result<sqlx::Transaction<'static, sqlx::Sqlite>, sqlx::Error> {
    writer.begin_with("BEGIN IMMEDIATE").await
}

fn ms(d: Duration) -> i64 {
    i64::try_from(d.as_millis()).unwrap_or(i64::MAX)
}

pub struct SqliteStore {
    /// One connection: every write but live batches' goes through it, in order.
    writer: SqlitePool,
    readers: SqlitePool,
    /// Live batches: many per transaction, on the batch writer's own connection.
    batches: GroupCommit,
    /// Session changes, sent after each writer's commit (this process is the only one).
    changes: tokio::sync::broadcast::Sender<super::SessionChange>,
}

pub fn new_id(prefix: &str) -> String {
    format!("{prefix}_{}", hex::encode(rand::random::<[u8; 12]>()))
}

impl SqliteStore {
    fn changed(&self, session_id: &str) {
        // No watcher is fine: the send fails, nothing to do.
        let _ = self.changes.send(super::SessionChange::Session(Arc::from(session_id)));
    }

    /// One walker read on `pool` (the writer right after a write, so it sees it).
    async fn walker_on(&self, pool: &sqlx::SqlitePool, tenant_id: &str, id: &str) -> Result<Walker> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("{WALKER_SELECT} WHERE w.tenant_id = ? AND w.id = ?")))
            .bind(tenant_id)
            .bind(id)
            .fetch_optional(pool)
            .await?
            .ok_or(StoreError::NotFound("walker"))?;
        walker_row(&row)
    }

    /// Open (creating if missing) and migrate the database at `url` (`sqlite://path`).
    pub async fn open(url: &str) -> Result<Self> {
        let opts = SqliteConnectOptions::from_str(url)?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // FULL: a commit is fsynced before it returns, so an acknowledged write survives
            // a power cut too (NORMAL survives only a killed process). Group commit keeps
            // the fsyncs few.
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(BUSY_TIMEOUT)
            .foreign_keys(true);
        // No ping before each acquire: a local SQLite connection cannot have gone away, and
        // the ping is a round trip to the connection's thread on every query.
        let writer = SqlitePoolOptions::new().max_connections(1).test_before_acquire(false).connect_with(opts.clone()).await?;
        sqlx::migrate!("../migrations/sqlite").run(&writer).await?;
        // After the migrations: the batch writer opens the file as it now is.
        let batches = GroupCommit::spawn(opts.get_filename(), BUSY_TIMEOUT)?;
        let readers = SqlitePoolOptions::new().max_connections(4).test_before_acquire(false).connect_with(opts.read_only(true)).await?;
        let (changes, _) = tokio::sync::broadcast::channel(super::SESSION_CHANGES_BUFFER);
        Ok(SqliteStore { writer, readers, batches, changes })
    }

    pub async fn integrity_check(&self) -> Result<String> {
        Ok(sqlx::query("PRAGMA integrity_check").fetch_one(&self.readers).await?.try_get::<String, _>(0)?)
    }

    /// A consistent copy of the database at `url` in a new file (`VACUUM INTO`), taken while a
    /// server runs on it: its readers and writers go on, the copy is one snapshot. Opened
    /// read-only and not migrated: the copy has the schema the server has.
    pub async fn backup(url: &str, to: &std::path::Path) -> Result<()> {
        if to.exists() {
            return Err(StoreError::Conflict(format!("{} exists; a backup does not overwrite", to.display())));
        }
        let p = to.to_str().ok_or_else(|| StoreError::Conflict(format!("{} is not a UTF-8 path", to.display())))?;
        let opts = SqliteConnectOptions::from_str(url)?.read_only(true).busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new().max_connections(1).connect_with(opts).await?;
        let r = sqlx::query("VACUUM INTO ?").bind(p).execute(&pool).await;
        pool.close().await;
        r?;
        Ok(())
    }
}

fn is_unique_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_unique_violation())
}

#[async_trait]
impl Store for SqliteStore {
    async fn create_tenant(&self, name: &str) -> Result<Tenant> {
        let id = new_id("ten");
        let now = now_ms();
        let res = sqlx::query("INSERT INTO tenants (id, name, created_ms) VALUES (?, ?, ?)").bind(&id).bind(name).bind(now).execute(&self.writer).await;
        match res {
            Err(e) if is_unique_violation(&e) => Err(StoreError::Conflict(format!("a tenant named `{name}` exists"))),
            Err(e) => Err(e.into()),
            Ok(_) => Ok(Tenant { id, name: name.to_string(), created_at: rfc3339(now) }),
        }
    }

    async fn tenant_by_name(&self, name: &str) -> Result<Option<Tenant>> {
        let row = sqlx::query("SELECT id, name, created_ms FROM tenants WHERE name = ?").bind(name).fetch_optional(&self.writer).await?;
        row.as_ref().map(tenant_row).transpose()
    }

    async fn tenant_exists(&self, id: &str) -> Result<bool> {
        Ok(sqlx::query("SELECT 1 FROM tenants WHERE id = ?").bind(id).fetch_optional(&self.readers).await?.is_some())
    }

    async fn create_key(&self, k: NewKeyRec<'_>) -> Result<(String, i64)> {
        let id = new_id("key");
        let now = now_ms();
        let res = sqlx::query("INSERT INTO api_keys (id, tenant_id, hash, admin, label, created_ms, expires_ms, bootstrap) VALUES (?, ?, ?, ?, ?, ?, ?, ?)")
            .bind(&id)
            .bind(k.tenant_id)
            .bind(k.hash)
            .bind(k.admin)
            .bind(k.label)
            .bind(now)
            .bind(k.expires_ms)
            .bind(k.bootstrap)
            .execute(&self.writer)
            .await;
        match res {
            Err(e) if is_unique_violation(&e) => Err(StoreError::Conflict("that key exists".into())),
            Err(e) => Err(e.into()),
            Ok(_) => Ok((id, now)),
        }
    }

    async fn key_by_hash(&self, hash: &[u8]) -> Result<Option<(KeyGrant, Vec<u8>)>> {
        let row = sqlx::query("SELECT id, tenant_id, admin, hash, expires_ms FROM api_keys WHERE hash = ?").bind(hash).fetch_optional(&self.readers).await?;
        row.as_ref().map(key_grant).transpose()
    }

    async fn count_admin_keys(&self) -> Result<i64> {
        Ok(sqlx::query("SELECT COUNT(*) FROM api_keys WHERE admin = 1").fetch_one(&self.writer).await?.try_get(0)?)
    }

    async fn list_keys(&self, tenant_id: Option<&str>) -> Result<Vec<KeyInfo>> {
        let rows = sqlx::query(
            "SELECT id, tenant_id, admin, label, created_ms, expires_ms, bootstrap FROM api_keys \
             WHERE (?1 IS NULL OR tenant_id = ?1) ORDER BY created_ms, id",
        )
        .bind(tenant_id)
        .fetch_all(&self.writer)
        .await?;
        let now = now_ms();
        rows.iter().map(|r| key_info(r, now)).collect()
    }

    async fn delete_key(&self, tenant_id: Option<&str>, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM api_keys WHERE id = ?1 AND (?2 IS NULL OR (tenant_id = ?2 AND admin = 0))")
            .bind(id)
            .bind(tenant_id)
            .execute(&self.writer)
            .await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("key"));
        }
        Ok(())
    }

    async fn retire_bootstrap_keys(&self, keep: &[u8]) -> Result<u64> {
        let r = sqlx::query("DELETE FROM api_keys WHERE bootstrap = 1 AND hash <> ?").bind(keep).execute(&self.writer).await?;
        Ok(r.rows_affected())
    }

    async fn create_walker(&self, tenant_id: &str, p: &WalkerProfile) -> Result<Walker> {
        let id = new_id("wlk");
        sqlx::query("INSERT INTO walkers (id, tenant_id, name, step_a, step_b, height_m, created_ms) VALUES (?, ?, ?, ?, ?, ?, ?)")
            .bind(&id)
            .bind(tenant_id)
            .bind(&p.name)
            .bind(p.step_a)
            .bind(p.step_b)
            .bind(p.height_m)
            .bind(now_ms())
            .execute(&self.writer)
            .await?;
        self.walker_on(&self.writer, tenant_id, &id).await
    }

    async fn get_walker(&self, tenant_id: &str, id: &str) -> Result<Walker> {
        self.walker_on(&self.readers, tenant_id, id).await
    }

    async fn list_walkers(&self, tenant_id: &str) -> Result<Vec<Walker>> {
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!("{WALKER_SELECT} WHERE w.tenant_id = ? ORDER BY w.created_ms, w.id")))
            .bind(tenant_id)
            .fetch_all(&self.readers)
            .await?;
        rows.iter().map(walker_row).collect()
    }

    async fn update_walker(&self, tenant_id: &str, id: &str, p: &WalkerProfile) -> Result<Walker> {
        let mut tx = write_tx(&self.writer).await?;
        let cur = sqlx::query("SELECT step_a, step_b, height_m FROM walkers WHERE tenant_id = ? AND id = ?")
            .bind(tenant_id)
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("walker"))?;
        let old: (f64, f64, Option<f64>) = (cur.try_get("step_a")?, cur.try_get("step_b")?, cur.try_get("height_m")?);
        if old != (p.step_a, p.step_b, p.height_m) {
            sqlx::query("DELETE FROM walker_calibrations WHERE tenant_id = ? AND walker_id = ?").bind(tenant_id).bind(id).execute(&mut *tx).await?;
        }
        sqlx::query("UPDATE walkers SET name = ?, step_a = ?, step_b = ?, height_m = ? WHERE tenant_id = ? AND id = ?")
            .bind(&p.name)
            .bind(p.step_a)
            .bind(p.step_b)
            .bind(p.height_m)
            .bind(tenant_id)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.walker_on(&self.writer, tenant_id, id).await
    }

    async fn walker_calibration_without(&self, tenant_id: &str, walker_id: &str, session_id: &str) -> Result<WalkerCalibration> {
        let r = sqlx::query(
            "SELECT COUNT(*) AS n, COALESCE(SUM(true_distance_m), 0.0) AS d, COALESCE(SUM(scale * true_distance_m), 0.0) AS sd \
             FROM walker_calibrations WHERE tenant_id = ? AND walker_id = ? AND session_id <> ?",
        )
        .bind(tenant_id)
        .bind(walker_id)
        .bind(session_id)
        .fetch_one(&self.readers)
        .await?;
        Ok(WalkerCalibration::from_sums(r.try_get("n")?, r.try_get("d")?, r.try_get("sd")?))
    }

    async fn put_walker_calibration(&self, tenant_id: &str, walker_id: &str, session_id: &str, source: &str, scale: f64, true_distance_m: f64) -> Result<()> {
        sqlx::query(
            "INSERT INTO walker_calibrations (tenant_id, walker_id, session_id, source, scale, true_distance_m, created_ms) VALUES (?, ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (walker_id, session_id) DO UPDATE SET source = excluded.source, scale = excluded.scale, true_distance_m = excluded.true_distance_m, created_ms = excluded.created_ms",
        )
        .bind(tenant_id)
        .bind(walker_id)
        .bind(session_id)
        .bind(source)
        .bind(scale)
        .bind(true_distance_m)
        .bind(now_ms())
        .execute(&self.writer)
        .await?;
        Ok(())
    }

    async fn delete_walker(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM walkers WHERE tenant_id = ? AND id = ?").bind(tenant_id).bind(id).execute(&self.writer).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("walker"));
        }
        Ok(())
    }

    async fn create_session(&self, tenant_id: &str, s: &NewSession) -> Result<SessionRec> {
        if let Some(w) = &s.walker_id {
            self.get_walker(tenant_id, w).await?;
        }
        let id = new_id("ses");
        let now = now_ms();
        sqlx::query(
            "INSERT INTO sessions (id, tenant_id, walker_id, device, site, floor, start_lat, start_lon, start_alt_m, created_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&id)
        .bind(tenant_id)
        .bind(&s.walker_id)
        .bind(&s.device)
        .bind(&s.site)
        .bind(&s.floor)
        .bind(s.start.map(|p| p.0))
        .bind(s.start.map(|p| p.1))
        .bind(s.start_alt_m)
        .bind(now)
        .execute(&self.writer)
        .await?;
        Ok(SessionRec {
            id,
            tenant_id: tenant_id.to_string(),
            walker_id: s.walker_id.clone(),
            device: s.device.clone(),
            site: s.site.clone(),
            floor: s.floor.clone(),
            start_lat: s.start.map(|p| p.0),
            start_lon: s.start.map(|p| p.1),
            start_alt_m: s.start_alt_m,
            created_at: rfc3339(now),
            created_ms: now,
            source: Source::None,
            steps_total: 0,
            rev: 0,
            summary: None,
        })
    }

    async fn get_session(&self, tenant_id: &str, id: &str) -> Result<SessionRec> {
        let sql = const_format_session("WHERE tenant_id = ? AND id = ?");
        let row = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(tenant_id).bind(id).fetch_optional(&self.readers).await?.ok_or(StoreError::NotFound("session"))?;
        session_row(&row)
    }

    async fn list_sessions(&self, tenant_id: &str, f: &SessionFilter) -> Result<(Vec<SessionRec>, Option<i64>)> {
        let sql = const_format_session(
            "WHERE tenant_id = ? AND seq > ? AND (? IS NULL OR device = ?) AND (? IS NULL OR created_ms >= ?) \
             AND (? IS NULL OR created_ms < ?) ORDER BY seq LIMIT ?",
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(tenant_id)
            .bind(f.after_seq)
            .bind(&f.device)
            .bind(&f.device)
            .bind(f.from_ms)
            .bind(f.from_ms)
            .bind(f.to_ms)
            .bind(f.to_ms)
            .bind(f.limit + 1)
            .fetch_all(&self.readers)
            .await?;
        let mut out = Vec::with_capacity(rows.len());
        let mut last_seq = None;
        for r in rows.iter().take(f.limit as usize) {
            last_seq = Some(r.try_get::<i64, _>("seq")?);
            out.push(session_row(r)?);
        }
        let next = if rows.len() as i64 > f.limit { last_seq } else { None };
        Ok((out, next))
    }

    async fn put_session_summary(&self, session_id: &str, summary: &SessionSummary) -> Result<bool> {
        let json = serde_json::to_string(summary).map_err(|e| StoreError::Conflict(format!("summary: {e}")))?;
        // Only for the revision it was computed from: a newer batch makes it stale.
        let r = sqlx::query("UPDATE sessions SET summary_json = ?, summary_rev = ? WHERE id = ? AND rev = ?")
            .bind(json)
            .bind(summary.rev)
            .bind(session_id)
            .bind(summary.rev)
            .execute(&self.writer)
            .await?;
        Ok(r.rows_affected() == 1)
    }

    async fn delete_session(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM sessions WHERE tenant_id = ? AND id = ?").bind(tenant_id).bind(id).execute(&self.writer).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("session"));
        }
        self.changed(id);
        Ok(())
    }

    async fn put_log(&self, tenant_id: &str, session_id: &str, log: StoredLog, report_json: &str) -> Result<()> {
        let mut tx = write_tx(&self.writer).await?;
        // Claim the session for the upload only if nothing else fed it.
        let r = sqlx::query("UPDATE sessions SET source = 'upload', rev = rev + 1, report_json = ? WHERE tenant_id = ? AND id = ? AND source = 'none'")
            .bind(report_json)
            .bind(tenant_id)
            .bind(session_id)
            .execute(&mut *tx)
            .await?;
        if r.rows_affected() == 0 {
            let exists =
                sqlx::query("SELECT source FROM sessions WHERE tenant_id = ? AND id = ?").bind(tenant_id).bind(session_id).fetch_optional(&mut *tx).await?;
            return Err(match exists {
                None => StoreError::NotFound("session"),
                Some(r) => StoreError::Conflict(format!("the session already has data ({}); create a new session for another log", r.try_get::<String, _>(0)?)),
            });
        }
        sqlx::query("INSERT INTO session_logs (session_id, name, content_type, format, size, gz) VALUES (?, ?, ?, ?, ?, ?)")
            .bind(session_id)
            .bind(&log.name)
            .bind(&log.content_type)
            .bind(&log.format)
            .bind(log.size)
            .bind(&log.gz)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.changed(session_id);
        Ok(())
    }

    async fn get_log(&self, session_id: &str) -> Result<Option<StoredLog>> {
        let row = sqlx::query("SELECT name, content_type, format, size, gz FROM session_logs WHERE session_id = ?")
            .bind(session_id)
            .fetch_optional(&self.readers)
            .await?;
        row.map(|r| {
            Ok(StoredLog {
                name: r.try_get("name")?,
                content_type: r.try_get("content_type")?,
                format: r.try_get("format")?,
                size: r.try_get("size")?,
                gz: r.try_get("gz")?,
            })
        })
        .transpose()
    }

    async fn put_batch(&self, tenant_id: &str, session_id: &str, b: NewBatch<'_>, limits: BatchLimits) -> Result<BatchOutcome> {
        let r = self.batches.put(tenant_id, session_id, b, limits).await;
        // A duplicate changes nothing; watchers compare revs, so telling them is harmless.
        if r.is_ok() {
            self.changed(session_id);
        }
        r
    }

    async fn delete_batch(&self, tenant_id: &str, session_id: &str, seq: i64) -> Result<()> {
        let mut tx = write_tx(&self.writer).await?;
        sqlx::query("SELECT 1 FROM sessions WHERE tenant_id = ? AND id = ?")
            .bind(tenant_id)
            .bind(session_id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("session"))?;
        let gone = sqlx::query("DELETE FROM batches WHERE session_id = ? AND seq = ? RETURNING steps, LENGTH(CAST(body AS BLOB))")
            .bind(session_id)
            .bind(seq)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("batch"))?;
        let steps: i64 = gone.try_get(0)?;
        let bytes: i64 = gone.try_get(1)?;
        // The range from the batches left; none left: the session has no data again.
        sqlx::query(
            "UPDATE sessions SET rev = rev + 1, steps_total = MAX(steps_total - ?1, 0), batch_bytes = MAX(batch_bytes - ?3, 0), \
             t_min = (SELECT MIN(t_min) FROM batches WHERE session_id = ?2), \
             t_max = (SELECT MAX(t_max) FROM batches WHERE session_id = ?2), \
             source = CASE WHEN EXISTS (SELECT 1 FROM batches WHERE session_id = ?2) THEN source ELSE 'none' END \
             WHERE id = ?2",
        )
        .bind(steps)
        .bind(session_id)
        .bind(bytes)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.changed(session_id);
        Ok(())
    }

    async fn batches(&self, session_id: &str) -> Result<Vec<String>> {
        let rows = sqlx::query("SELECT body FROM batches WHERE session_id = ? ORDER BY seq").bind(session_id).fetch_all(&self.readers).await?;
        rows.iter().map(|r| Ok(r.try_get::<String, _>(0)?)).collect()
    }

    async fn batches_after(&self, session_id: &str, seq: i64) -> Result<(i64, Vec<String>)> {
        // A session without batches after `seq` is one row with no body.
        let rows = sqlx::query("SELECT s.rev, b.body FROM sessions s LEFT JOIN batches b ON b.session_id = s.id AND b.seq > ?2 WHERE s.id = ?1 ORDER BY b.seq")
            .bind(session_id)
            .bind(seq)
            .fetch_all(&self.readers)
            .await?;
        let rev = match rows.first() {
            Some(r) => r.try_get::<i64, _>(0)?,
            None => return Err(StoreError::NotFound("session")),
        };
        let bodies = rows.iter().map(|r| r.try_get::<Option<String>, _>(1)).collect::<std::result::Result<Vec<_>, _>>()?;
        Ok((rev, bodies.into_iter().flatten().collect()))
    }

    async fn create_push_token(&self, tenant_id: &str, device: &str, walker_id: Option<&str>, hash: &[u8]) -> Result<PushToken> {
        if let Some(w) = walker_id {
            self.get_walker(tenant_id, w).await?;
        }
        let id = new_id("ptk");
        let now = now_ms();
        sqlx::query("INSERT INTO push_tokens (id, tenant_id, hash, device, walker_id, created_ms) VALUES (?, ?, ?, ?, ?, ?)")
            .bind(&id)
            .bind(tenant_id)
            .bind(hash)
            .bind(device)
            .bind(walker_id)
            .bind(now)
            .execute(&self.writer)
            .await?;
        Ok(PushToken { id, device: device.to_string(), walker_id: walker_id.map(str::to_string), token: None, created_at: rfc3339(now) })
    }

    async fn revoke_push_token(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("UPDATE push_tokens SET revoked = 1 WHERE tenant_id = ? AND id = ?").bind(tenant_id).bind(id).execute(&self.writer).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("push token"));
        }
        Ok(())
    }

    async fn push_token_by_hash(&self, hash: &[u8]) -> Result<Option<PushGrant>> {
        let row = sqlx::query("SELECT id, tenant_id, device, walker_id FROM push_tokens WHERE hash = ? AND revoked = 0")
            .bind(hash)
            .fetch_optional(&self.readers)
            .await?;
        row.map(|r| {
            Ok(PushGrant { token_id: r.try_get("id")?, tenant_id: r.try_get("tenant_id")?, device: r.try_get("device")?, walker_id: r.try_get("walker_id")? })
        })
        .transpose()
    }

    async fn push_session(&self, grant: &PushGrant, external_id: &str) -> Result<SessionRec> {
        let found = sqlx::query("SELECT session_id FROM push_sessions WHERE token_id = ? AND external_id = ?")
            .bind(&grant.token_id)
            .bind(external_id)
            .fetch_optional(&self.writer)
            .await?;
        if let Some(r) = found {
            return self.get_session(&grant.tenant_id, &r.try_get::<String, _>(0)?).await;
        }
        let s = self
            .create_session(
                &grant.tenant_id,
                &NewSession { walker_id: grant.walker_id.clone(), device: Some(grant.device.clone()), site: None, floor: None, start: None, start_alt_m: None },
            )
            .await?;
        // Two first pushes at once: the loser's session is dropped and the winner's used.
        let ins = sqlx::query("INSERT INTO push_sessions (token_id, external_id, session_id) VALUES (?, ?, ?) ON CONFLICT DO NOTHING")
            .bind(&grant.token_id)
            .bind(external_id)
            .bind(&s.id)
            .execute(&self.writer)
            .await?;
        if ins.rows_affected() == 0 {
            self.delete_session(&grant.tenant_id, &s.id).await?;
            return Box::pin(self.push_session(grant, external_id)).await;
        }
        Ok(s)
    }

    async fn fill_place(&self, tenant_id: &str, session_id: &str, site: Option<&str>, floor: Option<&str>) -> Result<()> {
        super::floor_plans::fill_place(&self.writer, tenant_id, session_id, site, floor).await
    }

    async fn put_floor_plan(&self, tenant_id: &str, plan: &FloorPlan) -> Result<()> {
        super::floor_plans::put(&self.writer, tenant_id, plan).await
    }

    async fn get_floor_plan(&self, tenant_id: &str, site: &str, floor: &str) -> Result<FloorPlan> {
        super::floor_plans::get(&self.readers, tenant_id, site, floor).await
    }

    async fn list_floors(&self, tenant_id: &str, site: &str) -> Result<Vec<FloorInfo>> {
        super::floor_plans::list(&self.readers, tenant_id, site).await
    }

    async fn create_evaluation(&self, tenant_id: &str, request_json: &str, total: i64) -> Result<EvaluationRec> {
        self.create_evaluation_impl(tenant_id, request_json, total).await
    }
    async fn get_evaluation(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        self.get_evaluation_impl(tenant_id, id).await
    }
    async fn list_evaluations(&self, tenant_id: &str) -> Result<Vec<EvaluationRec>> {
        self.list_evaluations_impl(tenant_id).await
    }
    async fn claim_evaluation(&self, worker: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        self.claim_evaluation_impl(worker, lease).await
    }
    async fn renew_evaluation_lease(&self, id: &str, claim_seq: i64, lease: Duration) -> Result<bool> {
        let r = sqlx::query("UPDATE evaluations SET lease_until_ms = ? WHERE id = ? AND claim_seq = ? AND status = 'running'")
            .bind(now_ms().saturating_add(ms(lease)))
            .bind(id)
            .bind(claim_seq)
            .execute(&self.writer)
            .await?;
        Ok(r.rows_affected() > 0)
    }
    async fn evaluation_progress(&self, id: &str, claim_seq: i64, done: i64) -> Result<bool> {
        self.evaluation_progress_impl(id, claim_seq, done).await
    }
    async fn finish_evaluation(&self, id: &str, claim_seq: i64, outcome: std::result::Result<&str, &str>) -> Result<bool> {
        self.finish_evaluation_impl(id, claim_seq, outcome).await
    }
    async fn cancel_evaluation(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        self.cancel_evaluation_impl(tenant_id, id).await
    }
    async fn queued_runs(&self, tenant_id: &str) -> Result<i64> {
        self.queued_runs_impl(tenant_id).await
    }
    async fn release_evaluation(&self, id: &str, claim_seq: i64) -> Result<bool> {
        let r = sqlx::query(
            "UPDATE evaluations SET status = 'queued', done = 0, updated_ms = ?, claimed_by = NULL, lease_until_ms = NULL \
             WHERE id = ? AND claim_seq = ? AND status = 'running'",
        )
        .bind(now_ms())
        .bind(id)
        .bind(claim_seq)
        .execute(&self.writer)
        .await?;
        Ok(r.rows_affected() > 0)
    }
    async fn requeue_expired_evaluations(&self) -> Result<u64> {
        self.requeue_expired_evaluations_impl().await
    }
    async fn put_radio_map(&self, tenant_id: &str, site: &str, json: &str, fingerprints: i64) -> Result<()> {
        sqlx::query(
            "INSERT INTO radio_maps (tenant_id, site, json, fingerprints, updated_ms) VALUES (?, ?, ?, ?, ?) \
             ON CONFLICT (tenant_id, site) DO UPDATE SET json = excluded.json, fingerprints = excluded.fingerprints, \
             updated_ms = MAX(excluded.updated_ms, radio_maps.updated_ms + 1)",
        )
        .bind(tenant_id)
        .bind(site)
        .bind(json)
        .bind(fingerprints)
        .bind(now_ms())
        .execute(&self.writer)
        .await?;
        Ok(())
    }
    async fn floor_plan_version(&self, tenant_id: &str, site: &str, floor: &str) -> Result<Option<i64>> {
        super::floor_plans::version(&self.readers, tenant_id, site, floor).await
    }
    async fn radio_map_version(&self, tenant_id: &str, site: &str) -> Result<Option<i64>> {
        let row =
            sqlx::query("SELECT updated_ms FROM radio_maps WHERE tenant_id = ? AND site = ?").bind(tenant_id).bind(site).fetch_optional(&self.readers).await?;
        Ok(row.map(|r| r.try_get("updated_ms")).transpose()?)
    }
    async fn get_radio_map(&self, tenant_id: &str, site: &str) -> Result<Option<String>> {
        let row = sqlx::query("SELECT json FROM radio_maps WHERE tenant_id = ? AND site = ?").bind(tenant_id).bind(site).fetch_optional(&self.readers).await?;
        Ok(row.map(|r| r.try_get("json")).transpose()?)
    }

    async fn get_track(&self, session_id: &str, system: Option<&str>, strategy: &str) -> Result<Option<TrackRow>> {
        super::tracks::get(&self.readers, session_id, system, strategy).await
    }

    async fn put_track(&self, t: &TrackRow) -> Result<bool> {
        super::tracks::put(&self.writer, t).await
    }

    async fn tracks_to_refresh(&self, engine_version: &str, grown_before_ms: i64, limit: i64) -> Result<Vec<(String, String)>> {
        super::tracks::to_refresh(&self.readers, engine_version, grown_before_ms, limit).await
    }

    async fn mark_tracks_stale(&self, tenant_id: &str, site: Option<&str>, walker_id: Option<&str>) -> Result<u64> {
        super::tracks::mark_stale(&self.writer, tenant_id, site, walker_id).await
    }

    async fn find_tracks(&self, tenant_id: &str, f: &TrackFilter) -> Result<(Vec<TrackHit>, Option<i64>)> {
        super::tracks::find(&self.readers, tenant_id, f).await
    }

    fn session_changes(&self) -> tokio::sync::broadcast::Receiver<super::SessionChange> {
        self.changes.subscribe()
    }

    async fn close(&self) {
        self.writer.close().await;
        self.readers.close().await;
    }
}

fn const_format_session(tail: &str) -> String {
    format!("SELECT {SESSION_COLS} FROM sessions {tail}")
}

impl SqliteStore {
    pub(super) async fn create_evaluation_impl(&self, tenant_id: &str, request_json: &str, total: i64) -> Result<EvaluationRec> {
        let id = new_id("evl");
        let now = now_ms();
        sqlx::query(
            "INSERT INTO evaluations (id, tenant_id, status, request_json, done, total, created_ms, updated_ms) VALUES (?, ?, 'queued', ?, 0, ?, ?, ?)",
        )
        .bind(&id)
        .bind(tenant_id)
        .bind(request_json)
        .bind(total)
        .bind(now)
        .bind(now)
        .execute(&self.writer)
        .await?;
        self.get_evaluation_impl(tenant_id, &id).await
    }

    pub(super) async fn get_evaluation_impl(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {EVAL_COLS} FROM evaluations WHERE id = ? AND tenant_id = ?")))
            .bind(id)
            .bind(tenant_id)
            .fetch_optional(&self.writer)
            .await?
            .ok_or(StoreError::NotFound("evaluation"))?;
        evaluation_row(&row)
    }

    pub(super) async fn list_evaluations_impl(&self, tenant_id: &str) -> Result<Vec<EvaluationRec>> {
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {EVAL_COLS} FROM evaluations WHERE tenant_id = ? ORDER BY created_ms DESC LIMIT 100")))
            .bind(tenant_id)
            .fetch_all(&self.readers)
            .await?;
        rows.iter().map(evaluation_row).collect()
    }

    pub(super) async fn claim_evaluation_impl(&self, worker: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        // IMMEDIATE, the write lock held from BEGIN: select-then-update cannot race another
        // claimer.
        let mut tx = write_tx(&self.writer).await?;
        let now = now_ms();
        sqlx::query(REQUEUE_EXPIRED).bind(now).bind(now).execute(&mut *tx).await?;
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {EVAL_COLS} FROM evaluations e WHERE e.status = 'queued' \
               AND e.rowid = (SELECT q.rowid FROM evaluations q WHERE q.tenant_id = e.tenant_id AND q.status = 'queued' \
                              ORDER BY q.created_ms, q.rowid LIMIT 1) \
             ORDER BY (SELECT COUNT(*) FROM evaluations r WHERE r.tenant_id = e.tenant_id AND r.status = 'running'), \
                      COALESCE((SELECT MAX(c.claim_seq) FROM evaluations c WHERE c.tenant_id = e.tenant_id), 0), \
                      e.created_ms, e.rowid \
             LIMIT 1"
        )))
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            tx.commit().await?;
            return Ok(None);
        };
        let mut rec = evaluation_row(&row)?;
        let claim_seq: i64 = sqlx::query(
            "UPDATE evaluations SET status = 'running', updated_ms = ?, claimed_by = ?, lease_until_ms = ?, \
             claim_seq = (SELECT COALESCE(MAX(claim_seq), 0) + 1 FROM evaluations) WHERE id = ? RETURNING claim_seq",
        )
        .bind(now)
        .bind(worker)
        .bind(now.saturating_add(ms(lease)))
        .bind(&rec.id)
        .fetch_one(&mut *tx)
        .await?
        .try_get(0)?;
        tx.commit().await?;
        rec.status = "running".into();
        Ok(Some(ClaimedJob { job: rec, claim_seq }))
    }

    pub(super) async fn evaluation_progress_impl(&self, id: &str, claim_seq: i64, done: i64) -> Result<bool> {
        let r = sqlx::query("UPDATE evaluations SET done = ?, updated_ms = ? WHERE id = ? AND claim_seq = ? AND status = 'running'")
            .bind(done)
            .bind(now_ms())
            .bind(id)
            .bind(claim_seq)
            .execute(&self.writer)
            .await?;
        Ok(r.rows_affected() > 0)
    }

    pub(super) async fn finish_evaluation_impl(&self, id: &str, claim_seq: i64, outcome: std::result::Result<&str, &str>) -> Result<bool> {
        let q = match outcome {
            Ok(result) => sqlx::query(
                "UPDATE evaluations SET status = 'done', done = total, result_json = ?, updated_ms = ?, lease_until_ms = NULL \
                 WHERE id = ? AND claim_seq = ? AND status = 'running'",
            )
            .bind(result),
            Err(reason) => sqlx::query(
                "UPDATE evaluations SET status = 'failed', error = ?, updated_ms = ?, lease_until_ms = NULL \
                 WHERE id = ? AND claim_seq = ? AND status = 'running'",
            )
            .bind(reason),
        };
        Ok(q.bind(now_ms()).bind(id).bind(claim_seq).execute(&self.writer).await?.rows_affected() > 0)
    }

    pub(super) async fn cancel_evaluation_impl(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        let r = sqlx::query("UPDATE evaluations SET status = 'cancelled', updated_ms = ? WHERE id = ? AND tenant_id = ? AND status IN ('queued', 'running')")
            .bind(now_ms())
            .bind(id)
            .bind(tenant_id)
            .execute(&self.writer)
            .await?;
        let rec = self.get_evaluation_impl(tenant_id, id).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::Conflict(format!("the evaluation is {}; only a queued or running one can be cancelled", rec.status)));
        }
        Ok(rec)
    }

    pub(super) async fn queued_runs_impl(&self, tenant_id: &str) -> Result<i64> {
        // A running job holds its whole size until it ends, so the count does not move
        // under a client deciding what to post.
        let row = sqlx::query("SELECT COALESCE(SUM(total), 0) AS n FROM evaluations WHERE tenant_id = ? AND status IN ('queued', 'running')")
            .bind(tenant_id)
            .fetch_one(&self.writer)
            .await?;
        Ok(row.try_get("n")?)
    }

    pub(super) async fn requeue_expired_evaluations_impl(&self) -> Result<u64> {
        let now = now_ms();
        let r = sqlx::query(REQUEUE_EXPIRED).bind(now).bind(now).execute(&self.writer).await?;
        Ok(r.rows_affected())
    }
}

/// Running jobs whose lease ran out (or that have none: claimed before leases) back to the
/// queue; binds: now, now.
const REQUEUE_EXPIRED: &str = "UPDATE evaluations SET status = 'queued', done = 0, updated_ms = ?, claimed_by = NULL, lease_until_ms = NULL \
     WHERE status = 'running' AND (lease_until_ms IS NULL OR lease_until_ms < ?)";
