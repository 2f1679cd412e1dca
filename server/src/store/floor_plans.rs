//! SQLite queries for floor plans (one row per tenant, site and floor) and the place
//! (site, floor) of a session they are found by.

use super::rows::bbox;
use super::{Result, StoreError};
use crate::model::{FloorInfo, FloorPlan, rfc3339};
use sqlx::Row;
use sqlx::sqlite::SqlitePool;

pub async fn put(writer: &SqlitePool, tenant_id: &str, p: &FloorPlan) -> Result<()> {
    sqlx::query(
        "INSERT INTO floor_plans (tenant_id, site, floor, geojson, bbox_min_x, bbox_min_y, bbox_max_x, bbox_max_y, width_m, height_m, updated_ms) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) \
         ON CONFLICT (tenant_id, site, floor) DO UPDATE SET geojson = excluded.geojson, bbox_min_x = excluded.bbox_min_x, \
         bbox_min_y = excluded.bbox_min_y, bbox_max_x = excluded.bbox_max_x, bbox_max_y = excluded.bbox_max_y, \
         width_m = excluded.width_m, height_m = excluded.height_m, \
         updated_ms = MAX(excluded.updated_ms, floor_plans.updated_ms + 1)",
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
    .execute(writer)
    .await?;
    Ok(())
}

/// The plan's version: `updated_ms` grows on every put (by at least 1 ms), so it names one
/// content and parsed plans can be cached by it.
pub async fn version(readers: &SqlitePool, tenant_id: &str, site: &str, floor: &str) -> Result<Option<i64>> {
    let r = sqlx::query("SELECT updated_ms FROM floor_plans WHERE tenant_id = ? AND site = ? AND floor = ?")
        .bind(tenant_id)
        .bind(site)
        .bind(floor)
        .fetch_optional(readers)
        .await?;
    Ok(r.map(|r| r.try_get("updated_ms")).transpose()?)
}

pub async fn get(readers: &SqlitePool, tenant_id: &str, site: &str, floor: &str) -> Result<FloorPlan> {
    let r = sqlx::query("SELECT * FROM floor_plans WHERE tenant_id = ? AND site = ? AND floor = ?")
        .bind(tenant_id)
        .bind(site)
        .bind(floor)
        .fetch_optional(readers)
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

pub async fn list(readers: &SqlitePool, tenant_id: &str, site: &str) -> Result<Vec<FloorInfo>> {
    let rows = sqlx::query(
        "SELECT floor, bbox_min_x, bbox_min_y, bbox_max_x, bbox_max_y, width_m, height_m, length(geojson) AS size, updated_ms \
         FROM floor_plans WHERE tenant_id = ? AND site = ? ORDER BY floor",
    )
    .bind(tenant_id)
    .bind(site)
    .fetch_all(readers)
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

/// Fill a session's unset site and floor (rev unchanged: the track does not depend on them).
pub async fn fill_place(writer: &SqlitePool, tenant_id: &str, session_id: &str, site: Option<&str>, floor: Option<&str>) -> Result<()> {
    sqlx::query("UPDATE sessions SET site = COALESCE(site, ?), floor = COALESCE(floor, ?) WHERE tenant_id = ? AND id = ?")
        .bind(site)
        .bind(floor)
        .bind(tenant_id)
        .bind(session_id)
        .execute(writer)
        .await?;
    Ok(())
}
