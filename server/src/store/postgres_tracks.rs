//! PostgreSQL queries for stored tracks: [`super::tracks`] with `$n` parameters, booleans
//! and typed NULLs (PostgreSQL cannot infer the type of `$n IS NULL` alone).

use super::Result;
use super::rows::{TRACK_COLS, track_hit, track_row};
use crate::model::{TrackFilter, TrackHit, TrackRow};
use sqlx::Row;
use sqlx::postgres::PgPool;

/// The row of `system` (`None`: the session's default system) and `strategy`.
pub async fn get(readers: &PgPool, session_id: &str, system: Option<&str>, strategy: &str) -> Result<Option<TrackRow>> {
    let sql = format!(
        "SELECT {TRACK_COLS}, t.output_gz FROM tracks t WHERE t.session_id = $1 AND t.strategy = $2 \
         AND (($3::TEXT IS NULL AND t.is_default) OR t.system = $3) ORDER BY t.is_default DESC LIMIT 1"
    );
    let r = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(session_id).bind(strategy).bind(system).fetch_optional(readers).await?;
    r.map(|r| track_row(&r, true)).transpose()
}

/// Store (or replace) a row, only while the session is still at `t.rev` (a batch that came
/// meanwhile would make it stale at once). A default row replaces any other default row of
/// the strategy (an error row has no system). `Ok(false)`: not stored.
pub async fn put(writer: &PgPool, t: &TrackRow) -> Result<bool> {
    let mut tx = writer.begin().await?;
    let r = sqlx::query(
        "INSERT INTO tracks (session_id, system, strategy, is_default, options_hash, rev, engine_version, stale, computed_ms, error, \
         t_start, t_end, min_lat, min_lon, max_lat, max_lon, n_points, points_gz, output_gz) \
         SELECT $1, $2, $3, $4, $5, $6, $7, FALSE, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18 \
         WHERE EXISTS (SELECT 1 FROM sessions WHERE id = $1 AND rev = $6) \
         ON CONFLICT (session_id, system, strategy) DO UPDATE SET is_default = excluded.is_default, options_hash = excluded.options_hash, \
         rev = excluded.rev, engine_version = excluded.engine_version, stale = FALSE, computed_ms = excluded.computed_ms, error = excluded.error, \
         t_start = excluded.t_start, t_end = excluded.t_end, min_lat = excluded.min_lat, min_lon = excluded.min_lon, \
         max_lat = excluded.max_lat, max_lon = excluded.max_lon, n_points = excluded.n_points, points_gz = excluded.points_gz, \
         output_gz = excluded.output_gz",
    )
    .bind(&t.session_id)
    .bind(&t.system)
    .bind(&t.strategy)
    .bind(t.is_default)
    .bind(&t.options_hash)
    .bind(t.rev)
    .bind(&t.engine_version)
    .bind(t.computed_ms)
    .bind(&t.error)
    .bind(t.t_start)
    .bind(t.t_end)
    .bind(t.bbox.map(|b| b[1]))
    .bind(t.bbox.map(|b| b[0]))
    .bind(t.bbox.map(|b| b[3]))
    .bind(t.bbox.map(|b| b[2]))
    .bind(t.n_points)
    .bind(&t.points_gz)
    .bind(&t.output_gz)
    .execute(&mut *tx)
    .await?;
    let stored = r.rows_affected() == 1;
    if stored && t.is_default {
        sqlx::query("DELETE FROM tracks WHERE session_id = $1 AND strategy = $2 AND is_default AND system != $3")
            .bind(&t.session_id)
            .bind(&t.strategy)
            .bind(&t.system)
            .execute(&mut *tx)
            .await?;
    }
    tx.commit().await?;
    Ok(stored)
}

/// Sessions with data whose default `pdr` track is missing, older than the session, made by
/// another engine version or marked stale: (tenant id, session id), oldest change first.
pub async fn to_refresh(readers: &PgPool, engine_version: &str, grown_before_ms: i64, limit: i64) -> Result<Vec<(String, String)>> {
    let rows = sqlx::query(
        "SELECT s.tenant_id, s.id FROM sessions s LEFT JOIN tracks t ON t.session_id = s.id AND t.strategy = 'pdr' AND t.is_default \
         WHERE s.source != 'none' AND (t.session_id IS NULL OR (t.rev < s.rev AND t.computed_ms <= $3) OR t.engine_version != $1 OR t.stale) \
         ORDER BY s.seq LIMIT $2",
    )
    .bind(engine_version)
    .bind(limit)
    .bind(grown_before_ms)
    .fetch_all(readers)
    .await?;
    rows.iter().map(|r| Ok((r.try_get("tenant_id")?, r.try_get("id")?))).collect()
}

/// Mark stale the tracks of a tenant's sessions at `site` (its radio map or a floor plan
/// changed: the strategies using them would come out differently) and/or of `walker_id` (its
/// profile or calibration changed the step lengths).
pub async fn mark_stale(writer: &PgPool, tenant_id: &str, site: Option<&str>, walker_id: Option<&str>) -> Result<u64> {
    let r = sqlx::query(
        "UPDATE tracks SET stale = TRUE WHERE session_id IN (SELECT id FROM sessions WHERE tenant_id = $1 \
         AND ($2::TEXT IS NULL OR site = $2) AND ($3::TEXT IS NULL OR walker_id = $3))",
    )
    .bind(tenant_id)
    .bind(site)
    .bind(walker_id)
    .execute(writer)
    .await?;
    Ok(r.rows_affected())
}

/// A page of the tenant's stored default `pdr` tracks matching `f`, by session order, and
/// the cursor of the next page.
pub async fn find(readers: &PgPool, tenant_id: &str, f: &TrackFilter) -> Result<(Vec<TrackHit>, Option<i64>)> {
    let (lon0, lat0, lon1, lat1) = match f.bbox {
        Some(b) => (Some(b[0]), Some(b[1]), Some(b[2]), Some(b[3])),
        None => (None, None, None, None),
    };
    let sql = format!(
        "SELECT s.seq, s.site, s.floor, s.walker_id, s.device, s.rev AS session_rev, {TRACK_COLS} FROM tracks t \
         JOIN sessions s ON s.id = t.session_id \
         WHERE s.tenant_id = $1 AND s.seq > $2 AND t.strategy = 'pdr' AND t.is_default AND t.error IS NULL \
         AND ($3::TEXT IS NULL OR s.site = $3) AND ($4::TEXT IS NULL OR s.floor = $4) AND ($5::TEXT IS NULL OR s.walker_id = $5) \
         AND ($6::TEXT IS NULL OR s.device = $6) \
         AND ($7::DOUBLE PRECISION IS NULL OR t.t_end >= $7) AND ($8::DOUBLE PRECISION IS NULL OR t.t_start <= $8) \
         AND ($9::DOUBLE PRECISION IS NULL OR (t.max_lon >= $9 AND t.min_lon <= $11 AND t.max_lat >= $10 AND t.min_lat <= $12)) \
         ORDER BY s.seq LIMIT $13"
    );
    let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
        .bind(tenant_id)
        .bind(f.after_seq)
        .bind(&f.site)
        .bind(&f.floor)
        .bind(&f.walker_id)
        .bind(&f.device)
        .bind(f.from_unix)
        .bind(f.to_unix)
        .bind(lon0)
        .bind(lat0)
        .bind(lon1)
        .bind(lat1)
        .bind(f.limit + 1)
        .fetch_all(readers)
        .await?;
    let mut out = Vec::with_capacity(rows.len());
    for r in rows.iter().take(f.limit as usize) {
        out.push(track_hit(r)?);
    }
    let next = if rows.len() as i64 > f.limit { out.last().map(|h| h.seq) } else { None };
    Ok((out, next))
}
