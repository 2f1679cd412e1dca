//! SQLite queries for stored tracks (table `tracks`, migrations sqlite 0013 and postgres 0003). Plain SQL: an upsert
//! guarded by the session's rev, and selects joined to `sessions` for tenant and place.

use super::Result;
use super::rows::{TRACK_COLS, track_hit, track_row};
use crate::model::{TrackFilter, TrackHit, TrackRow};
use sqlx::Row;
use sqlx::sqlite::SqlitePool;

/// The row of `system` (`None`: the session's default system) and `strategy`.
pub async fn get(readers: &SqlitePool, session_id: &str, system: Option<&str>, strategy: &str) -> Result<Option<TrackRow>> {
    let sql = format!(
        "SELECT {TRACK_COLS}, t.output_gz FROM tracks t WHERE t.session_id = ? AND t.strategy = ? \
         AND ((? IS NULL AND t.is_default = 1) OR t.system = ?) ORDER BY t.is_default DESC LIMIT 1"
    );
    let r = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(session_id).bind(strategy).bind(system).bind(system).fetch_optional(readers).await?;
    r.map(|r| track_row(&r, true)).transpose()
}

/// Store (or replace) a row, only while the session is still at `t.rev` (a batch that came
/// meanwhile would make it stale at once). A default row replaces any other default row of
/// the strategy (an error row has no system). `Ok(false)`: not stored.
pub async fn put(writer: &SqlitePool, t: &TrackRow) -> Result<bool> {
    let mut tx = super::sqlite::write_tx(writer).await?;
    let r = sqlx::query(
        "INSERT INTO tracks (session_id, system, strategy, is_default, options_hash, rev, engine_version, stale, computed_ms, error, \
         t_start, t_end, min_lat, min_lon, max_lat, max_lon, n_points, points_gz, output_gz) \
         SELECT ?, ?, ?, ?, ?, ?, ?, 0, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ? WHERE EXISTS (SELECT 1 FROM sessions WHERE id = ? AND rev = ?) \
         ON CONFLICT (session_id, system, strategy) DO UPDATE SET is_default = excluded.is_default, options_hash = excluded.options_hash, \
         rev = excluded.rev, engine_version = excluded.engine_version, stale = 0, computed_ms = excluded.computed_ms, error = excluded.error, \
         t_start = excluded.t_start, t_end = excluded.t_end, min_lat = excluded.min_lat, min_lon = excluded.min_lon, \
         max_lat = excluded.max_lat, max_lon = excluded.max_lon, n_points = excluded.n_points, points_gz = excluded.points_gz, \
         output_gz = excluded.output_gz",
    )
    .bind(&t.session_id)
    .bind(&t.system)
    .bind(&t.strategy)
    .bind(t.is_default as i64)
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
    .bind(&t.session_id)
    .bind(t.rev)
    .execute(&mut *tx)
    .await?;
    let stored = r.rows_affected() == 1;
    if stored && t.is_default {
        sqlx::query("DELETE FROM tracks WHERE session_id = ? AND strategy = ? AND is_default = 1 AND system != ?")
            .bind(&t.session_id)
            .bind(&t.strategy)
            .bind(&t.system)
            .execute(&mut *tx)
            .await?;
    }
    tx.commit().await?;
    Ok(stored)
}

/// Sessions with data whose default `pdr` track is missing, made by another engine version,
/// marked stale, or older than the session and computed at or before `grown_before_ms`:
/// (tenant id, session id), oldest session first.
pub async fn to_refresh(readers: &SqlitePool, engine_version: &str, grown_before_ms: i64, limit: i64) -> Result<Vec<(String, String)>> {
    let rows = sqlx::query(
        "SELECT s.tenant_id, s.id FROM sessions s LEFT JOIN tracks t ON t.session_id = s.id AND t.strategy = 'pdr' AND t.is_default = 1 \
         WHERE s.source != 'none' AND (t.session_id IS NULL OR (t.rev < s.rev AND t.computed_ms <= ?) OR t.engine_version != ? OR t.stale = 1) \
         ORDER BY s.seq LIMIT ?",
    )
    .bind(grown_before_ms)
    .bind(engine_version)
    .bind(limit)
    .fetch_all(readers)
    .await?;
    rows.iter().map(|r| Ok((r.try_get("tenant_id")?, r.try_get("id")?))).collect()
}

/// Mark stale the tracks of a tenant's sessions at `site` (its radio map or a floor plan
/// changed: the strategies using them would come out differently) and/or of `walker_id` (its
/// profile or calibration changed the step lengths).
pub async fn mark_stale(writer: &SqlitePool, tenant_id: &str, site: Option<&str>, walker_id: Option<&str>) -> Result<u64> {
    let r = sqlx::query(
        "UPDATE tracks SET stale = 1 WHERE session_id IN (SELECT id FROM sessions WHERE tenant_id = ? \
         AND (? IS NULL OR site = ?) AND (? IS NULL OR walker_id = ?))",
    )
    .bind(tenant_id)
    .bind(site)
    .bind(site)
    .bind(walker_id)
    .bind(walker_id)
    .execute(writer)
    .await?;
    Ok(r.rows_affected())
}

/// A page of the tenant's stored default `pdr` tracks matching `f`, by session order, and
/// the cursor of the next page.
pub async fn find(readers: &SqlitePool, tenant_id: &str, f: &TrackFilter) -> Result<(Vec<TrackHit>, Option<i64>)> {
    let (lon0, lat0, lon1, lat1) = match f.bbox {
        Some(b) => (Some(b[0]), Some(b[1]), Some(b[2]), Some(b[3])),
        None => (None, None, None, None),
    };
    let sql = format!(
        "SELECT s.seq, s.site, s.floor, s.walker_id, s.device, s.rev AS session_rev, {TRACK_COLS} FROM tracks t \
         JOIN sessions s ON s.id = t.session_id \
         WHERE s.tenant_id = ? AND s.seq > ? AND t.strategy = 'pdr' AND t.is_default = 1 AND t.error IS NULL \
         AND (? IS NULL OR s.site = ?) AND (? IS NULL OR s.floor = ?) AND (? IS NULL OR s.walker_id = ?) AND (? IS NULL OR s.device = ?) \
         AND (? IS NULL OR t.t_end >= ?) AND (? IS NULL OR t.t_start <= ?) \
         AND (? IS NULL OR (t.max_lon >= ? AND t.min_lon <= ? AND t.max_lat >= ? AND t.min_lat <= ?)) \
         ORDER BY s.seq LIMIT ?"
    );
    let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
        .bind(tenant_id)
        .bind(f.after_seq)
        .bind(&f.site)
        .bind(&f.site)
        .bind(&f.floor)
        .bind(&f.floor)
        .bind(&f.walker_id)
        .bind(&f.walker_id)
        .bind(&f.device)
        .bind(&f.device)
        .bind(f.from_unix)
        .bind(f.from_unix)
        .bind(f.to_unix)
        .bind(f.to_unix)
        .bind(lon0)
        .bind(lon0)
        .bind(lon1)
        .bind(lat0)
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
