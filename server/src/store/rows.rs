//! Row decoders shared by the SQLite and PostgreSQL stores: the same columns come back from
//! both, so each record is decoded once, through [`Cols`] (what differs is only how a flag is
//! stored: an integer 0/1 in SQLite, a `BOOLEAN` in PostgreSQL).

use super::Result;
use crate::model::*;
use sqlx::Row;
use sqlx::postgres::PgRow;
use sqlx::sqlite::SqliteRow;

/// The column types the decoders read, from either backend's row.
pub(super) trait Cols {
    fn text(&self, c: &str) -> Result<String>;
    fn text_opt(&self, c: &str) -> Result<Option<String>>;
    fn int(&self, c: &str) -> Result<i64>;
    fn int_opt(&self, c: &str) -> Result<Option<i64>>;
    fn real(&self, c: &str) -> Result<f64>;
    fn real_opt(&self, c: &str) -> Result<Option<f64>>;
    fn blob(&self, c: &str) -> Result<Vec<u8>>;
    fn blob_opt(&self, c: &str) -> Result<Option<Vec<u8>>>;
    fn flag(&self, c: &str) -> Result<bool>;
}

/// The part of [`Cols`] that is `try_get` on both backends.
macro_rules! plain_cols {
    () => {
        fn text(&self, c: &str) -> Result<String> {
            Ok(self.try_get(c)?)
        }
        fn text_opt(&self, c: &str) -> Result<Option<String>> {
            Ok(self.try_get(c)?)
        }
        fn int(&self, c: &str) -> Result<i64> {
            Ok(self.try_get(c)?)
        }
        fn int_opt(&self, c: &str) -> Result<Option<i64>> {
            Ok(self.try_get(c)?)
        }
        fn real(&self, c: &str) -> Result<f64> {
            Ok(self.try_get(c)?)
        }
        fn real_opt(&self, c: &str) -> Result<Option<f64>> {
            Ok(self.try_get(c)?)
        }
        fn blob(&self, c: &str) -> Result<Vec<u8>> {
            Ok(self.try_get(c)?)
        }
        fn blob_opt(&self, c: &str) -> Result<Option<Vec<u8>>> {
            Ok(self.try_get(c)?)
        }
    };
}

impl Cols for SqliteRow {
    plain_cols!();
    fn flag(&self, c: &str) -> Result<bool> {
        Ok(self.try_get::<i64, _>(c)? != 0)
    }
}

impl Cols for PgRow {
    plain_cols!();
    fn flag(&self, c: &str) -> Result<bool> {
        Ok(self.try_get(c)?)
    }
}

pub(super) fn tenant_row(r: &impl Cols) -> Result<Tenant> {
    Ok(Tenant { id: r.text("id")?, name: r.text("name")?, created_at: rfc3339(r.int("created_ms")?) })
}

/// A key's grant and its stored hash (`id, tenant_id, admin, hash, expires_ms`).
pub(super) fn key_grant(r: &impl Cols) -> Result<(KeyGrant, Vec<u8>)> {
    let grant = KeyGrant { key_id: r.text("id")?, tenant_id: r.text("tenant_id")?, admin: r.flag("admin")?, expires_ms: r.int_opt("expires_ms")? };
    Ok((grant, r.blob("hash")?))
}

/// A key as listed, expired or not at `now_ms`.
pub(super) fn key_info(r: &impl Cols, now_ms: i64) -> Result<KeyInfo> {
    let expires_ms = r.int_opt("expires_ms")?;
    Ok(KeyInfo {
        id: r.text("id")?,
        tenant_id: r.text("tenant_id")?,
        admin: r.flag("admin")?,
        label: r.text_opt("label")?,
        created_at: rfc3339(r.int("created_ms")?),
        expires_at: expires_ms.map(rfc3339),
        expired: expires_ms.is_some_and(|e| now_ms >= e),
        bootstrap: r.flag("bootstrap")?,
    })
}

/// A walker's columns with the sums over its calibrations.
pub(super) const WALKER_SELECT: &str = "SELECT w.id, w.name, w.step_a, w.step_b, w.height_m, w.created_ms, \
     (SELECT COUNT(*) FROM walker_calibrations c WHERE c.walker_id = w.id) AS cal_n, \
     (SELECT COALESCE(SUM(c.true_distance_m), 0.0) FROM walker_calibrations c WHERE c.walker_id = w.id) AS cal_d, \
     (SELECT COALESCE(SUM(c.scale * c.true_distance_m), 0.0) FROM walker_calibrations c WHERE c.walker_id = w.id) AS cal_sd \
     FROM walkers w";

pub(super) fn walker_row(r: &impl Cols) -> Result<Walker> {
    Ok(Walker {
        id: r.text("id")?,
        name: r.text("name")?,
        step_a: r.real("step_a")?,
        step_b: r.real("step_b")?,
        height_m: r.real_opt("height_m")?,
        calibration: WalkerCalibration::from_sums(r.int("cal_n")?, r.real("cal_d")?, r.real("cal_sd")?),
        created_at: rfc3339(r.int("created_ms")?),
    })
}

pub(super) const SESSION_COLS: &str =
    "seq, id, tenant_id, walker_id, device, site, floor, start_lat, start_lon, start_alt_m, created_ms, source, rev, steps_total, summary_json";

pub(super) fn session_row(r: &impl Cols) -> Result<SessionRec> {
    let created_ms = r.int("created_ms")?;
    Ok(SessionRec {
        id: r.text("id")?,
        tenant_id: r.text("tenant_id")?,
        walker_id: r.text_opt("walker_id")?,
        device: r.text_opt("device")?,
        site: r.text_opt("site")?,
        floor: r.text_opt("floor")?,
        start_lat: r.real_opt("start_lat")?,
        start_lon: r.real_opt("start_lon")?,
        start_alt_m: r.real_opt("start_alt_m")?,
        created_at: rfc3339(created_ms),
        created_ms,
        source: Source::parse(&r.text("source")?),
        rev: r.int("rev")?,
        steps_total: r.int("steps_total")?,
        // A summary this server version cannot read is as good as none: the next track
        // computed replaces it.
        summary: r.text_opt("summary_json")?.and_then(|j| serde_json::from_str(&j).ok()),
    })
}

pub(super) const EVAL_COLS: &str = "id, tenant_id, status, request_json, done, total, result_json, error, created_ms, updated_ms";

pub(super) fn evaluation_row(r: &impl Cols) -> Result<EvaluationRec> {
    Ok(EvaluationRec {
        id: r.text("id")?,
        tenant_id: r.text("tenant_id")?,
        status: r.text("status")?,
        request_json: r.text("request_json")?,
        done: r.int("done")?,
        total: r.int("total")?,
        result_json: r.text_opt("result_json")?,
        error: r.text_opt("error")?,
        created_at: rfc3339(r.int("created_ms")?),
        updated_at: rfc3339(r.int("updated_ms")?),
    })
}

/// A floor plan's bounding box columns.
pub(super) fn bbox(r: &impl Cols) -> Result<[f64; 4]> {
    Ok([r.real("bbox_min_x")?, r.real("bbox_min_y")?, r.real("bbox_max_x")?, r.real("bbox_max_y")?])
}

/// The columns of a stored track (`t.`), without its served output.
pub(super) const TRACK_COLS: &str = "t.session_id, t.system, t.strategy, t.is_default, t.options_hash, t.rev, t.engine_version, t.stale, \
     t.computed_ms, t.error, t.t_start, t.t_end, t.min_lat, t.min_lon, t.max_lat, t.max_lon, t.n_points, t.points_gz";

/// A stored track; `with_output`: the query selected `t.output_gz` too.
pub(super) fn track_row(r: &impl Cols, with_output: bool) -> Result<TrackRow> {
    let bbox = match (r.real_opt("min_lon")?, r.real_opt("min_lat")?, r.real_opt("max_lon")?, r.real_opt("max_lat")?) {
        (Some(a), Some(b), Some(c), Some(d)) => Some([a, b, c, d]),
        _ => None,
    };
    Ok(TrackRow {
        session_id: r.text("session_id")?,
        system: r.text("system")?,
        strategy: r.text("strategy")?,
        is_default: r.flag("is_default")?,
        options_hash: r.text("options_hash")?,
        rev: r.int("rev")?,
        engine_version: r.text("engine_version")?,
        stale: r.flag("stale")?,
        computed_ms: r.int("computed_ms")?,
        error: r.text_opt("error")?,
        t_start: r.real_opt("t_start")?,
        t_end: r.real_opt("t_end")?,
        bbox,
        n_points: r.int("n_points")?,
        points_gz: r.blob_opt("points_gz")?,
        output_gz: if with_output { r.blob_opt("output_gz")? } else { None },
    })
}

/// A query hit: the track (without output) and its session's place.
pub(super) fn track_hit(r: &impl Cols) -> Result<TrackHit> {
    Ok(TrackHit {
        seq: r.int("seq")?,
        site: r.text_opt("site")?,
        floor: r.text_opt("floor")?,
        walker_id: r.text_opt("walker_id")?,
        device: r.text_opt("device")?,
        session_rev: r.int("session_rev")?,
        track: track_row(r, false)?,
    })
}
