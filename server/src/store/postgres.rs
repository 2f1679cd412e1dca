//! PostgreSQL storage, for several replicas on one database. The same queries as
//! [`super::sqlite`] with what SQLite got from its single writer made explicit: a live
//! session's row is locked (`FOR UPDATE`) while a batch is checked and stored, and claims
//! are serialized (see [`super::postgres_jobs`]).

use super::rows::{SESSION_COLS, WALKER_SELECT, bbox, key_grant, key_info, session_row, tenant_row, walker_row};
use super::sqlite::new_id;
use super::{BatchLimits, ClaimedJob, Result, Store, StoreError};
use crate::model::*;
use async_trait::async_trait;
use sqlx::Row;
use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};
use std::str::FromStr;
use std::time::Duration;

pub struct PgStore {
    pub(super) pool: PgPool,
    /// Every process's session changes, from [`super::postgres_listen`].
    changes: tokio::sync::broadcast::Sender<super::SessionChange>,
}

impl PgStore {
    /// Connect to and migrate the database at `url` (`postgres://user@host/db`), holding at
    /// most `max_connections` connections; the
    /// database must exist. Replicas starting at once migrate one at a time (sqlx holds an
    /// advisory lock while migrating).
    pub async fn open(url: &str, max_connections: u32) -> Result<Self> {
        let opts = PgConnectOptions::from_str(url)?.application_name("krok");
        let pool = PgPoolOptions::new()
            .max_connections(max_connections)
            .acquire_timeout(Duration::from_secs(10))
            // Idle connections go, so a replica at rest holds few of the server's slots.
            .idle_timeout(Duration::from_secs(60))
            .connect_with(opts)
            .await?;
        sqlx::migrate!("../migrations/postgres").run(&pool).await?;
        let (changes, _) = tokio::sync::broadcast::channel(super::SESSION_CHANGES_BUFFER);
        super::postgres_listen::spawn(pool.clone(), changes.clone());
        Ok(PgStore { pool, changes })
    }
}

fn is_unique_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_unique_violation())
}

fn session_select(tail: &str) -> String {
    format!("SELECT {SESSION_COLS} FROM sessions {tail}")
}

impl PgStore {
    async fn walker(&self, tenant_id: &str, id: &str) -> Result<Walker> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("{WALKER_SELECT} WHERE w.tenant_id = $1 AND w.id = $2")))
            .bind(tenant_id)
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(StoreError::NotFound("walker"))?;
        walker_row(&row)
    }
}

#[async_trait]
impl Store for PgStore {
    async fn create_tenant(&self, name: &str) -> Result<Tenant> {
        let id = new_id("ten");
        let now = now_ms();
        let res = sqlx::query("INSERT INTO tenants (id, name, created_ms) VALUES ($1, $2, $3)").bind(&id).bind(name).bind(now).execute(&self.pool).await;
        match res {
            Err(e) if is_unique_violation(&e) => Err(StoreError::Conflict(format!("a tenant named `{name}` exists"))),
            Err(e) => Err(e.into()),
            Ok(_) => Ok(Tenant { id, name: name.to_string(), created_at: rfc3339(now) }),
        }
    }

    async fn tenant_by_name(&self, name: &str) -> Result<Option<Tenant>> {
        let row = sqlx::query("SELECT id, name, created_ms FROM tenants WHERE name = $1").bind(name).fetch_optional(&self.pool).await?;
        row.as_ref().map(tenant_row).transpose()
    }

    async fn tenant_exists(&self, id: &str) -> Result<bool> {
        Ok(sqlx::query("SELECT 1 FROM tenants WHERE id = $1").bind(id).fetch_optional(&self.pool).await?.is_some())
    }

    async fn create_key(&self, k: NewKeyRec<'_>) -> Result<(String, i64)> {
        let id = new_id("key");
        let now = now_ms();
        let res =
            sqlx::query("INSERT INTO api_keys (id, tenant_id, hash, admin, label, created_ms, expires_ms, bootstrap) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)")
                .bind(&id)
                .bind(k.tenant_id)
                .bind(k.hash)
                .bind(k.admin)
                .bind(k.label)
                .bind(now)
                .bind(k.expires_ms)
                .bind(k.bootstrap)
                .execute(&self.pool)
                .await;
        match res {
            Err(e) if is_unique_violation(&e) => Err(StoreError::Conflict("that key exists".into())),
            Err(e) => Err(e.into()),
            Ok(_) => Ok((id, now)),
        }
    }

    async fn key_by_hash(&self, hash: &[u8]) -> Result<Option<(KeyGrant, Vec<u8>)>> {
        let row = sqlx::query("SELECT id, tenant_id, admin, hash, expires_ms FROM api_keys WHERE hash = $1").bind(hash).fetch_optional(&self.pool).await?;
        row.as_ref().map(key_grant).transpose()
    }

    async fn count_admin_keys(&self) -> Result<i64> {
        Ok(sqlx::query("SELECT COUNT(*) FROM api_keys WHERE admin").fetch_one(&self.pool).await?.try_get(0)?)
    }

    async fn list_keys(&self, tenant_id: Option<&str>) -> Result<Vec<KeyInfo>> {
        // COLLATE "C": ids in byte order, as SQLite sorts them.
        let rows = sqlx::query(
            "SELECT id, tenant_id, admin, label, created_ms, expires_ms, bootstrap FROM api_keys \
             WHERE ($1::TEXT IS NULL OR tenant_id = $1) ORDER BY created_ms, id COLLATE \"C\"",
        )
        .bind(tenant_id)
        .fetch_all(&self.pool)
        .await?;
        let now = now_ms();
        rows.iter().map(|r| key_info(r, now)).collect()
    }

    async fn delete_key(&self, tenant_id: Option<&str>, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM api_keys WHERE id = $1 AND ($2::TEXT IS NULL OR (tenant_id = $2 AND NOT admin))")
            .bind(id)
            .bind(tenant_id)
            .execute(&self.pool)
            .await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("key"));
        }
        Ok(())
    }

    async fn retire_bootstrap_keys(&self, keep: &[u8]) -> Result<u64> {
        let r = sqlx::query("DELETE FROM api_keys WHERE bootstrap AND hash <> $1").bind(keep).execute(&self.pool).await?;
        Ok(r.rows_affected())
    }

    async fn create_walker(&self, tenant_id: &str, p: &WalkerProfile) -> Result<Walker> {
        let id = new_id("wlk");
        sqlx::query("INSERT INTO walkers (id, tenant_id, name, step_a, step_b, height_m, created_ms) VALUES ($1, $2, $3, $4, $5, $6, $7)")
            .bind(&id)
            .bind(tenant_id)
            .bind(&p.name)
            .bind(p.step_a)
            .bind(p.step_b)
            .bind(p.height_m)
            .bind(now_ms())
            .execute(&self.pool)
            .await?;
        self.walker(tenant_id, &id).await
    }

    async fn get_walker(&self, tenant_id: &str, id: &str) -> Result<Walker> {
        self.walker(tenant_id, id).await
    }

    async fn list_walkers(&self, tenant_id: &str) -> Result<Vec<Walker>> {
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!("{WALKER_SELECT} WHERE w.tenant_id = $1 ORDER BY w.created_ms, w.id COLLATE \"C\"")))
            .bind(tenant_id)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(walker_row).collect()
    }

    async fn update_walker(&self, tenant_id: &str, id: &str, p: &WalkerProfile) -> Result<Walker> {
        let mut tx = self.pool.begin().await?;
        // Locked: a calibration stored meanwhile must not survive a profile change.
        let cur = sqlx::query("SELECT step_a, step_b, height_m FROM walkers WHERE tenant_id = $1 AND id = $2 FOR UPDATE")
            .bind(tenant_id)
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("walker"))?;
        let old: (f64, f64, Option<f64>) = (cur.try_get("step_a")?, cur.try_get("step_b")?, cur.try_get("height_m")?);
        if old != (p.step_a, p.step_b, p.height_m) {
            sqlx::query("DELETE FROM walker_calibrations WHERE tenant_id = $1 AND walker_id = $2").bind(tenant_id).bind(id).execute(&mut *tx).await?;
        }
        sqlx::query("UPDATE walkers SET name = $1, step_a = $2, step_b = $3, height_m = $4 WHERE tenant_id = $5 AND id = $6")
            .bind(&p.name)
            .bind(p.step_a)
            .bind(p.step_b)
            .bind(p.height_m)
            .bind(tenant_id)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.walker(tenant_id, id).await
    }

    async fn walker_calibration_without(&self, tenant_id: &str, walker_id: &str, session_id: &str) -> Result<WalkerCalibration> {
        let r = sqlx::query(
            "SELECT COUNT(*) AS n, COALESCE(SUM(true_distance_m), 0.0) AS d, COALESCE(SUM(scale * true_distance_m), 0.0) AS sd \
             FROM walker_calibrations WHERE tenant_id = $1 AND walker_id = $2 AND session_id <> $3",
        )
        .bind(tenant_id)
        .bind(walker_id)
        .bind(session_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(WalkerCalibration::from_sums(r.try_get("n")?, r.try_get("d")?, r.try_get("sd")?))
    }

    async fn put_walker_calibration(&self, tenant_id: &str, walker_id: &str, session_id: &str, source: &str, scale: f64, true_distance_m: f64) -> Result<()> {
        sqlx::query(
            "INSERT INTO walker_calibrations (tenant_id, walker_id, session_id, source, scale, true_distance_m, created_ms) VALUES ($1, $2, $3, $4, $5, $6, $7) \
             ON CONFLICT (walker_id, session_id) DO UPDATE SET source = excluded.source, scale = excluded.scale, true_distance_m = excluded.true_distance_m, created_ms = excluded.created_ms",
        )
        .bind(tenant_id)
        .bind(walker_id)
        .bind(session_id)
        .bind(source)
        .bind(scale)
        .bind(true_distance_m)
        .bind(now_ms())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn delete_walker(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM walkers WHERE tenant_id = $1 AND id = $2").bind(tenant_id).bind(id).execute(&self.pool).await?;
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
            "INSERT INTO sessions (id, tenant_id, walker_id, device, site, floor, start_lat, start_lon, start_alt_m, created_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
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
        .execute(&self.pool)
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
        let row = sqlx::query(sqlx::AssertSqlSafe(session_select("WHERE tenant_id = $1 AND id = $2")))
            .bind(tenant_id)
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(StoreError::NotFound("session"))?;
        session_row(&row)
    }

    async fn list_sessions(&self, tenant_id: &str, f: &SessionFilter) -> Result<(Vec<SessionRec>, Option<i64>)> {
        let sql = session_select(
            "WHERE tenant_id = $1 AND seq > $2 AND ($3::TEXT IS NULL OR device = $3) AND ($4::BIGINT IS NULL OR created_ms >= $4) \
             AND ($5::BIGINT IS NULL OR created_ms < $5) ORDER BY seq LIMIT $6",
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(tenant_id)
            .bind(f.after_seq)
            .bind(&f.device)
            .bind(f.from_ms)
            .bind(f.to_ms)
            .bind(f.limit + 1)
            .fetch_all(&self.pool)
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
        let r = sqlx::query("UPDATE sessions SET summary_json = $1, summary_rev = $2 WHERE id = $3 AND rev = $2")
            .bind(json)
            .bind(summary.rev)
            .bind(session_id)
            .execute(&self.pool)
            .await?;
        Ok(r.rows_affected() == 1)
    }

    async fn delete_session(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("DELETE FROM sessions WHERE tenant_id = $1 AND id = $2").bind(tenant_id).bind(id).execute(&self.pool).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("session"));
        }
        Ok(())
    }

    async fn put_log(&self, tenant_id: &str, session_id: &str, log: StoredLog, report_json: &str) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        // The row lock this takes makes a concurrent upload or batch wait, then see `upload`.
        let r = sqlx::query("UPDATE sessions SET source = 'upload', rev = rev + 1, report_json = $1 WHERE tenant_id = $2 AND id = $3 AND source = 'none'")
            .bind(report_json)
            .bind(tenant_id)
            .bind(session_id)
            .execute(&mut *tx)
            .await?;
        if r.rows_affected() == 0 {
            let exists =
                sqlx::query("SELECT source FROM sessions WHERE tenant_id = $1 AND id = $2").bind(tenant_id).bind(session_id).fetch_optional(&mut *tx).await?;
            return Err(match exists {
                None => StoreError::NotFound("session"),
                Some(r) => StoreError::Conflict(format!("the session already has data ({}); create a new session for another log", r.try_get::<String, _>(0)?)),
            });
        }
        sqlx::query("INSERT INTO session_logs (session_id, name, content_type, format, size, gz) VALUES ($1, $2, $3, $4, $5, $6)")
            .bind(session_id)
            .bind(&log.name)
            .bind(&log.content_type)
            .bind(&log.format)
            .bind(log.size)
            .bind(&log.gz)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    async fn get_log(&self, session_id: &str) -> Result<Option<StoredLog>> {
        let row = sqlx::query("SELECT name, content_type, format, size, gz FROM session_logs WHERE session_id = $1")
            .bind(session_id)
            .fetch_optional(&self.pool)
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
        let max_span_s = limits.max_span_s;
        let mut tx = self.pool.begin().await?;
        // The session's row stays locked to the commit: two batches at once (on one replica or
        // two) are checked against the span and caps one after the other, as SQLite's one
        // writer does.
        let src = sqlx::query("SELECT source, steps_total, t_min, t_max, batch_bytes FROM sessions WHERE tenant_id = $1 AND id = $2 FOR UPDATE")
            .bind(tenant_id)
            .bind(session_id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("session"))?;
        if src.try_get::<String, _>("source")? == "upload" {
            return Err(StoreError::Conflict("the session holds an uploaded log; live batches go to a new session".into()));
        }
        let dup = sqlx::query("SELECT 1 FROM batches WHERE session_id = $1 AND seq = $2").bind(session_id).bind(b.seq).fetch_optional(&mut *tx).await?;
        if dup.is_some() {
            return Ok(BatchOutcome { duplicate: true, steps_total: src.try_get("steps_total")? });
        }
        let (cur_lo, cur_hi): (Option<f64>, Option<f64>) = (src.try_get("t_min")?, src.try_get("t_max")?);
        if let (Some((lo, hi)), Some(cl), Some(ch)) = (b.range, cur_lo, cur_hi)
            && hi.max(ch) - lo.min(cl) > max_span_s
        {
            return Err(StoreError::SpanTooLong { lo: cl, hi: ch, max_span_s });
        }
        let bytes = src.try_get::<i64, _>("batch_bytes")? + b.body.len() as i64;
        if bytes > limits.max_bytes {
            return Err(StoreError::SessionFull { what: "bytes of batches", have: bytes, max: limits.max_bytes });
        }
        let steps = src.try_get::<i64, _>("steps_total")? + b.steps;
        if steps > limits.max_steps {
            return Err(StoreError::SessionFull { what: "steps", have: steps, max: limits.max_steps });
        }
        sqlx::query("INSERT INTO batches (session_id, seq, body, steps, received_ms, t_min, t_max) VALUES ($1, $2, $3, $4, $5, $6, $7)")
            .bind(session_id)
            .bind(b.seq)
            .bind(b.body)
            .bind(b.steps)
            .bind(now_ms())
            .bind(b.range.map(|r| r.0))
            .bind(b.range.map(|r| r.1))
            .execute(&mut *tx)
            .await?;
        let total: i64 = sqlx::query(
            "UPDATE sessions SET source = 'live', rev = rev + 1, steps_total = steps_total + $1, batch_bytes = batch_bytes + $2, \
             t_min = CASE WHEN $3::DOUBLE PRECISION IS NULL THEN t_min ELSE LEAST(COALESCE(t_min, $3), $3) END, \
             t_max = CASE WHEN $4::DOUBLE PRECISION IS NULL THEN t_max ELSE GREATEST(COALESCE(t_max, $4), $4) END \
             WHERE id = $5 RETURNING steps_total",
        )
        .bind(b.steps)
        .bind(b.body.len() as i64)
        .bind(b.range.map(|r| r.0))
        .bind(b.range.map(|r| r.1))
        .bind(session_id)
        .fetch_one(&mut *tx)
        .await?
        .try_get(0)?;
        tx.commit().await?;
        Ok(BatchOutcome { duplicate: false, steps_total: total })
    }

    async fn delete_batch(&self, tenant_id: &str, session_id: &str, seq: i64) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT 1 FROM sessions WHERE tenant_id = $1 AND id = $2 FOR UPDATE")
            .bind(tenant_id)
            .bind(session_id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("session"))?;
        let gone = sqlx::query("DELETE FROM batches WHERE session_id = $1 AND seq = $2 RETURNING steps, octet_length(body)::BIGINT")
            .bind(session_id)
            .bind(seq)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or(StoreError::NotFound("batch"))?;
        let steps: i64 = gone.try_get(0)?;
        let bytes: i64 = gone.try_get(1)?;
        sqlx::query(
            "UPDATE sessions SET rev = rev + 1, steps_total = GREATEST(steps_total - $1, 0), batch_bytes = GREATEST(batch_bytes - $3, 0), \
             t_min = (SELECT MIN(t_min) FROM batches WHERE session_id = $2), \
             t_max = (SELECT MAX(t_max) FROM batches WHERE session_id = $2), \
             source = CASE WHEN EXISTS (SELECT 1 FROM batches WHERE session_id = $2) THEN source ELSE 'none' END \
             WHERE id = $2",
        )
        .bind(steps)
        .bind(session_id)
        .bind(bytes)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    async fn batches(&self, session_id: &str) -> Result<Vec<String>> {
        let rows = sqlx::query("SELECT body FROM batches WHERE session_id = $1 ORDER BY seq").bind(session_id).fetch_all(&self.pool).await?;
        rows.iter().map(|r| Ok(r.try_get::<String, _>(0)?)).collect()
    }

    async fn batches_after(&self, session_id: &str, seq: i64) -> Result<(i64, Vec<String>)> {
        // A session without batches after `seq` is one row with no body.
        let rows = sqlx::query("SELECT s.rev, b.body FROM sessions s LEFT JOIN batches b ON b.session_id = s.id AND b.seq > $2 WHERE s.id = $1 ORDER BY b.seq")
            .bind(session_id)
            .bind(seq)
            .fetch_all(&self.pool)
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
        sqlx::query("INSERT INTO push_tokens (id, tenant_id, hash, device, walker_id, created_ms) VALUES ($1, $2, $3, $4, $5, $6)")
            .bind(&id)
            .bind(tenant_id)
            .bind(hash)
            .bind(device)
            .bind(walker_id)
            .bind(now)
            .execute(&self.pool)
            .await?;
        Ok(PushToken { id, device: device.to_string(), walker_id: walker_id.map(str::to_string), token: None, created_at: rfc3339(now) })
    }

    async fn revoke_push_token(&self, tenant_id: &str, id: &str) -> Result<()> {
        let r = sqlx::query("UPDATE push_tokens SET revoked = TRUE WHERE tenant_id = $1 AND id = $2").bind(tenant_id).bind(id).execute(&self.pool).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::NotFound("push token"));
        }
        Ok(())
    }

    async fn push_token_by_hash(&self, hash: &[u8]) -> Result<Option<PushGrant>> {
        let row = sqlx::query("SELECT id, tenant_id, device, walker_id FROM push_tokens WHERE hash = $1 AND NOT revoked")
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| {
            Ok(PushGrant { token_id: r.try_get("id")?, tenant_id: r.try_get("tenant_id")?, device: r.try_get("device")?, walker_id: r.try_get("walker_id")? })
        })
        .transpose()
    }

    async fn push_session(&self, grant: &PushGrant, external_id: &str) -> Result<SessionRec> {
        let found = sqlx::query("SELECT session_id FROM push_sessions WHERE token_id = $1 AND external_id = $2")
            .bind(&grant.token_id)
            .bind(external_id)
            .fetch_optional(&self.pool)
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
        // Two first pushes at once (on any replicas): the loser's session is dropped and the
        // winner's used.
        let ins = sqlx::query("INSERT INTO push_sessions (token_id, external_id, session_id) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING")
            .bind(&grant.token_id)
            .bind(external_id)
            .bind(&s.id)
            .execute(&self.pool)
            .await?;
        if ins.rows_affected() == 0 {
            self.delete_session(&grant.tenant_id, &s.id).await?;
            return Box::pin(self.push_session(grant, external_id)).await;
        }
        Ok(s)
    }

    async fn fill_place(&self, tenant_id: &str, session_id: &str, site: Option<&str>, floor: Option<&str>) -> Result<()> {
        sqlx::query("UPDATE sessions SET site = COALESCE(site, $1), floor = COALESCE(floor, $2) WHERE tenant_id = $3 AND id = $4")
            .bind(site)
            .bind(floor)
            .bind(tenant_id)
            .bind(session_id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    async fn put_floor_plan(&self, tenant_id: &str, p: &FloorPlan) -> Result<()> {
        sqlx::query(
            "INSERT INTO floor_plans (tenant_id, site, floor, geojson, bbox_min_x, bbox_min_y, bbox_max_x, bbox_max_y, width_m, height_m, updated_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) \
             ON CONFLICT (tenant_id, site, floor) DO UPDATE SET geojson = excluded.geojson, bbox_min_x = excluded.bbox_min_x, \
             bbox_min_y = excluded.bbox_min_y, bbox_max_x = excluded.bbox_max_x, bbox_max_y = excluded.bbox_max_y, \
             width_m = excluded.width_m, height_m = excluded.height_m, \
             updated_ms = GREATEST(excluded.updated_ms, floor_plans.updated_ms + 1)",
        )
        .bind(tenant_id)
        .bind(&p.site)
        .bind(&p.floor)
        .bind(&p.geojson)
        .bind(p.bbox[0])
        .bind(p.bbox[1])
        .bind(p.bbox[2])
        .bind(p.bbox[3])
        .bind(p.width_m)
        .bind(p.height_m)
        .bind(p.updated_ms)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn get_floor_plan(&self, tenant_id: &str, site: &str, floor: &str) -> Result<FloorPlan> {
        let r = sqlx::query("SELECT * FROM floor_plans WHERE tenant_id = $1 AND site = $2 AND floor = $3")
            .bind(tenant_id)
            .bind(site)
            .bind(floor)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(StoreError::NotFound("floor plan"))?;
        Ok(FloorPlan {
            site: r.try_get("site")?,
            floor: r.try_get("floor")?,
            geojson: r.try_get("geojson")?,
            bbox: bbox(&r)?,
            width_m: r.try_get("width_m")?,
            height_m: r.try_get("height_m")?,
            updated_ms: r.try_get("updated_ms")?,
        })
    }

    async fn list_floors(&self, tenant_id: &str, site: &str) -> Result<Vec<FloorInfo>> {
        // length(): characters, as SQLite's length() of text; floors in byte order as there.
        let rows = sqlx::query(
            "SELECT floor, bbox_min_x, bbox_min_y, bbox_max_x, bbox_max_y, width_m, height_m, length(geojson)::BIGINT AS size, updated_ms \
             FROM floor_plans WHERE tenant_id = $1 AND site = $2 ORDER BY floor COLLATE \"C\"",
        )
        .bind(tenant_id)
        .bind(site)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(FloorInfo {
                    floor: r.try_get("floor")?,
                    bbox: bbox(r)?,
                    width_m: r.try_get("width_m")?,
                    height_m: r.try_get("height_m")?,
                    size: r.try_get("size")?,
                    updated_at: rfc3339(r.try_get("updated_ms")?),
                })
            })
            .collect()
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
        self.renew_evaluation_lease_impl(id, claim_seq, lease).await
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
            "UPDATE evaluations SET status = 'queued', done = 0, updated_ms = $1, claimed_by = NULL, lease_until_ms = NULL \
             WHERE id = $2 AND claim_seq = $3 AND status = 'running'",
        )
        .bind(now_ms())
        .bind(id)
        .bind(claim_seq)
        .execute(&self.pool)
        .await?;
        Ok(r.rows_affected() > 0)
    }
    async fn requeue_expired_evaluations(&self) -> Result<u64> {
        self.requeue_expired_evaluations_impl().await
    }

    async fn put_radio_map(&self, tenant_id: &str, site: &str, json: &str, fingerprints: i64) -> Result<()> {
        sqlx::query(
            "INSERT INTO radio_maps (tenant_id, site, json, fingerprints, updated_ms) VALUES ($1, $2, $3, $4, $5) \
             ON CONFLICT (tenant_id, site) DO UPDATE SET json = excluded.json, fingerprints = excluded.fingerprints, \
             updated_ms = GREATEST(excluded.updated_ms, radio_maps.updated_ms + 1)",
        )
        .bind(tenant_id)
        .bind(site)
        .bind(json)
        .bind(fingerprints)
        .bind(now_ms())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn get_radio_map(&self, tenant_id: &str, site: &str) -> Result<Option<String>> {
        let row = sqlx::query("SELECT json FROM radio_maps WHERE tenant_id = $1 AND site = $2").bind(tenant_id).bind(site).fetch_optional(&self.pool).await?;
        Ok(row.map(|r| r.try_get("json")).transpose()?)
    }

    async fn floor_plan_version(&self, tenant_id: &str, site: &str, floor: &str) -> Result<Option<i64>> {
        let row = sqlx::query("SELECT updated_ms FROM floor_plans WHERE tenant_id = $1 AND site = $2 AND floor = $3")
            .bind(tenant_id)
            .bind(site)
            .bind(floor)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.map(|r| r.try_get("updated_ms")).transpose()?)
    }

    async fn radio_map_version(&self, tenant_id: &str, site: &str) -> Result<Option<i64>> {
        let row =
            sqlx::query("SELECT updated_ms FROM radio_maps WHERE tenant_id = $1 AND site = $2").bind(tenant_id).bind(site).fetch_optional(&self.pool).await?;
        Ok(row.map(|r| r.try_get("updated_ms")).transpose()?)
    }

    async fn get_track(&self, session_id: &str, system: Option<&str>, strategy: &str) -> Result<Option<TrackRow>> {
        super::postgres_tracks::get(&self.pool, session_id, system, strategy).await
    }

    async fn put_track(&self, t: &TrackRow) -> Result<bool> {
        super::postgres_tracks::put(&self.pool, t).await
    }

    async fn tracks_to_refresh(&self, engine_version: &str, grown_before_ms: i64, limit: i64) -> Result<Vec<(String, String)>> {
        super::postgres_tracks::to_refresh(&self.pool, engine_version, grown_before_ms, limit).await
    }

    async fn mark_tracks_stale(&self, tenant_id: &str, site: Option<&str>, walker_id: Option<&str>) -> Result<u64> {
        super::postgres_tracks::mark_stale(&self.pool, tenant_id, site, walker_id).await
    }

    async fn find_tracks(&self, tenant_id: &str, f: &TrackFilter) -> Result<(Vec<TrackHit>, Option<i64>)> {
        super::postgres_tracks::find(&self.pool, tenant_id, f).await
    }

    fn session_changes(&self) -> tokio::sync::broadcast::Receiver<super::SessionChange> {
        self.changes.subscribe()
    }

    async fn close(&self) {
        // Also ends the listener (its wait is cancelled).
        self.pool.close().await;
    }
}
