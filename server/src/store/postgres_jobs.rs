//! PostgreSQL queries for evaluation jobs shared by several replicas: claims are serialized
//! by a transaction-scoped advisory lock, so each claim sees the ones before it and the fair
//! order (fewest running per tenant, then least recently served) holds across replicas as it
//! does with SQLite's one writer; leases are timed by the database's clock, so replicas'
//! clocks need not agree.

use super::postgres::PgStore;
use super::rows::{EVAL_COLS, evaluation_row};
use super::sqlite::new_id;
use super::{ClaimedJob, Result, StoreError};
use crate::model::{EvaluationRec, now_ms};
use sqlx::Row;
use std::time::Duration;

/// The advisory lock claims take ("krok" in ASCII, then 1: one lock of this application).
const CLAIM_LOCK: i64 = 0x6b72_6f6b_0000_0001;

/// Unix milliseconds by the database's clock.
const DB_NOW_MS: &str = "(EXTRACT(EPOCH FROM clock_timestamp()) * 1000)::BIGINT";

fn ms(d: Duration) -> i64 {
    i64::try_from(d.as_millis()).unwrap_or(i64::MAX)
}

/// Running jobs whose lease ran out (or that have none) back to the queue; bind: now (app ms).
fn requeue_expired_sql() -> String {
    format!(
        "UPDATE evaluations SET status = 'queued', done = 0, updated_ms = $1, claimed_by = NULL, lease_until_ms = NULL \
         WHERE status = 'running' AND (lease_until_ms IS NULL OR lease_until_ms < {DB_NOW_MS})"
    )
}

impl PgStore {
    pub(super) async fn create_evaluation_impl(&self, tenant_id: &str, request_json: &str, total: i64) -> Result<EvaluationRec> {
        let id = new_id("evl");
        let now = now_ms();
        sqlx::query(
            "INSERT INTO evaluations (id, tenant_id, status, request_json, done, total, created_ms, updated_ms) VALUES ($1, $2, 'queued', $3, 0, $4, $5, $5)",
        )
        .bind(&id)
        .bind(tenant_id)
        .bind(request_json)
        .bind(total)
        .bind(now)
        .execute(&self.pool)
        .await?;
        self.get_evaluation_impl(tenant_id, &id).await
    }

    pub(super) async fn get_evaluation_impl(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        let row = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {EVAL_COLS} FROM evaluations WHERE id = $1 AND tenant_id = $2")))
            .bind(id)
            .bind(tenant_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or(StoreError::NotFound("evaluation"))?;
        evaluation_row(&row)
    }

    pub(super) async fn list_evaluations_impl(&self, tenant_id: &str) -> Result<Vec<EvaluationRec>> {
        let rows =
            sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {EVAL_COLS} FROM evaluations WHERE tenant_id = $1 ORDER BY created_ms DESC, seq DESC LIMIT 100")))
                .bind(tenant_id)
                .fetch_all(&self.pool)
                .await?;
        rows.iter().map(evaluation_row).collect()
    }

    pub(super) async fn claim_evaluation_impl(&self, worker: &str, lease: Duration) -> Result<Option<ClaimedJob>> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SELECT pg_advisory_xact_lock($1)").bind(CLAIM_LOCK).execute(&mut *tx).await?;
        let now = now_ms();
        sqlx::query(sqlx::AssertSqlSafe(requeue_expired_sql())).bind(now).execute(&mut *tx).await?;
        // The oldest job of the tenant with the fewest running jobs, least recently served
        // first (as SQLite's claim); SKIP LOCKED passes over a job a cancel is changing.
        let row = sqlx::query(sqlx::AssertSqlSafe(format!(
            "WITH t AS (SELECT tenant_id AS t_id, COUNT(*) FILTER (WHERE status = 'running') AS running, COALESCE(MAX(claim_seq), 0) AS last \
                        FROM evaluations GROUP BY tenant_id) \
             SELECT {EVAL_COLS} FROM evaluations e JOIN t ON t.t_id = e.tenant_id WHERE e.status = 'queued' \
             ORDER BY t.running, t.last, e.created_ms, e.seq LIMIT 1 FOR UPDATE OF e SKIP LOCKED"
        )))
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            tx.commit().await?;
            return Ok(None);
        };
        let mut rec = evaluation_row(&row)?;
        let claim_seq: i64 = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE evaluations SET status = 'running', updated_ms = $1, claimed_by = $2, lease_until_ms = {DB_NOW_MS} + $3, \
             claim_seq = nextval('evaluation_claims') WHERE id = $4 RETURNING claim_seq"
        )))
        .bind(now)
        .bind(worker)
        .bind(ms(lease))
        .bind(&rec.id)
        .fetch_one(&mut *tx)
        .await?
        .try_get(0)?;
        tx.commit().await?;
        rec.status = "running".into();
        Ok(Some(ClaimedJob { job: rec, claim_seq }))
    }

    pub(super) async fn renew_evaluation_lease_impl(&self, id: &str, claim_seq: i64, lease: Duration) -> Result<bool> {
        let r = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE evaluations SET lease_until_ms = {DB_NOW_MS} + $1 WHERE id = $2 AND claim_seq = $3 AND status = 'running'"
        )))
        .bind(ms(lease))
        .bind(id)
        .bind(claim_seq)
        .execute(&self.pool)
        .await?;
        Ok(r.rows_affected() > 0)
    }

    pub(super) async fn evaluation_progress_impl(&self, id: &str, claim_seq: i64, done: i64) -> Result<bool> {
        let r = sqlx::query("UPDATE evaluations SET done = $1, updated_ms = $2 WHERE id = $3 AND claim_seq = $4 AND status = 'running'")
            .bind(done)
            .bind(now_ms())
            .bind(id)
            .bind(claim_seq)
            .execute(&self.pool)
            .await?;
        Ok(r.rows_affected() > 0)
    }

    pub(super) async fn finish_evaluation_impl(&self, id: &str, claim_seq: i64, outcome: std::result::Result<&str, &str>) -> Result<bool> {
        let q = match outcome {
            Ok(result) => sqlx::query(
                "UPDATE evaluations SET status = 'done', done = total, result_json = $1, updated_ms = $2, lease_until_ms = NULL \
                 WHERE id = $3 AND claim_seq = $4 AND status = 'running'",
            )
            .bind(result),
            Err(reason) => sqlx::query(
                "UPDATE evaluations SET status = 'failed', error = $1, updated_ms = $2, lease_until_ms = NULL \
                 WHERE id = $3 AND claim_seq = $4 AND status = 'running'",
            )
            .bind(reason),
        };
        Ok(q.bind(now_ms()).bind(id).bind(claim_seq).execute(&self.pool).await?.rows_affected() > 0)
    }

    pub(super) async fn cancel_evaluation_impl(&self, tenant_id: &str, id: &str) -> Result<EvaluationRec> {
        let r =
            sqlx::query("UPDATE evaluations SET status = 'cancelled', updated_ms = $1 WHERE id = $2 AND tenant_id = $3 AND status IN ('queued', 'running')")
                .bind(now_ms())
                .bind(id)
                .bind(tenant_id)
                .execute(&self.pool)
                .await?;
        let rec = self.get_evaluation_impl(tenant_id, id).await?;
        if r.rows_affected() == 0 {
            return Err(StoreError::Conflict(format!("the evaluation is {}; only a queued or running one can be cancelled", rec.status)));
        }
        Ok(rec)
    }

    pub(super) async fn queued_runs_impl(&self, tenant_id: &str) -> Result<i64> {
        // SUM of BIGINT is NUMERIC in PostgreSQL.
        let row = sqlx::query("SELECT COALESCE(SUM(total), 0)::BIGINT AS n FROM evaluations WHERE tenant_id = $1 AND status IN ('queued', 'running')")
            .bind(tenant_id)
            .fetch_one(&self.pool)
            .await?;
        Ok(row.try_get("n")?)
    }

    pub(super) async fn requeue_expired_evaluations_impl(&self) -> Result<u64> {
        let r = sqlx::query(sqlx::AssertSqlSafe(requeue_expired_sql())).bind(now_ms()).execute(&self.pool).await?;
        Ok(r.rows_affected())
    }
}
