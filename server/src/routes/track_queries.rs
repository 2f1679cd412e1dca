//! Queries across sessions on the stored tracks: every walk in a place and time window, and
//! where a walker was at a time. Read from the `tracks` table only; nothing is computed.

use crate::auth::Auth;
use crate::compute;
use crate::error::{ApiError, Problem};
use crate::extract::{Json, Path, Query};
use crate::model::{TrackFilter, TrackHit};
use crate::state::AppState;
use crate::stored_tracks::{StoredPoint, engine_version, points_of};
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Parameters are taken as text and parsed here, so a bad one is named in the problem.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TracksQuery {
    /// Only sessions at this site.
    pub site: Option<String>,
    /// Only sessions on this floor (the session's `floor`, the name its plan is under).
    pub floor: Option<String>,
    /// Only sessions of this walker id.
    pub walker: Option<String>,
    /// Only sessions of this device.
    pub device: Option<String>,
    /// Window start: RFC 3339 or Unix seconds. Tracks overlapping the window, their points
    /// clipped to it (a track whose clock has no UTC has no times and matches no window).
    pub from: Option<String>,
    /// Window end: RFC 3339 or Unix seconds.
    pub to: Option<String>,
    /// `minlon,minlat,maxlon,maxlat` (degrees): tracks crossing it, their points clipped to it
    /// (a track with no geodetic anchor matches no bbox).
    pub bbox: Option<String>,
    /// Douglas–Peucker tolerance, metres (east/north): a simplified line instead of every
    /// step. 0 (default): every point.
    pub simplify: Option<String>,
    /// Tracks per page, 1–100 (default 20).
    pub limit: Option<String>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct StoredTrackItem {
    pub session_id: String,
    pub site: Option<String>,
    pub floor: Option<String>,
    pub walker_id: Option<String>,
    pub device: Option<String>,
    /// The system of the session's default PDR track.
    pub system: String,
    /// The session rev the track was made from, and the session's rev now: they differ while
    /// new data is being taken in (the track is refreshed in the background).
    pub rev: i64,
    pub session_rev: i64,
    /// True when the row is being recomputed (new data, a new engine version, a changed aid).
    pub stale: bool,
    /// Unix seconds of the whole track's first and last point.
    pub t_start: Option<f64>,
    pub t_end: Option<f64>,
    /// `[minlon, minlat, maxlon, maxlat]` of the whole track.
    pub bbox: Option<[f64; 4]>,
    /// Points of the whole track; `points` holds those in the window (simplified if asked).
    pub points_total: i64,
    pub points: Vec<StoredPoint>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct StoredTrackList {
    pub items: Vec<StoredTrackItem>,
    /// Pass as `cursor` for the next page; absent on the last page.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next_cursor: Option<String>,
}

fn bad(field: &str, detail: impl Into<String>) -> ApiError {
    ApiError::BadRequest { detail: detail.into(), field: Some(field.into()) }
}

/// RFC 3339 or Unix seconds.
pub fn parse_time(field: &str, s: &str) -> Result<f64, ApiError> {
    if let Ok(v) = s.trim().parse::<f64>() {
        if v.is_finite() && v.abs() < 1e11 {
            return Ok(v);
        }
        return Err(bad(field, format!("{field} must be a Unix time in seconds or RFC 3339")));
    }
    let t = time::OffsetDateTime::parse(s.trim(), &time::format_description::well_known::Rfc3339)
        .map_err(|e| bad(field, format!("{field} is neither Unix seconds nor RFC 3339: {e}")))?;
    Ok(t.unix_timestamp_nanos() as f64 / 1e9)
}

fn parse_bbox(s: &str) -> Result<[f64; 4], ApiError> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("bbox", "bbox must be minlon,minlat,maxlon,maxlat (numbers)"))?;
    let [a, b, c, d] = v[..] else { return Err(bad("bbox", "bbox must be four numbers: minlon,minlat,maxlon,maxlat")) };
    let lon_ok = |x: f64| x.is_finite() && (-180.0..=180.0).contains(&x);
    let lat_ok = |x: f64| x.is_finite() && (-90.0..=90.0).contains(&x);
    if !(lon_ok(a) && lon_ok(c) && lat_ok(b) && lat_ok(d)) || a > c || b > d {
        return Err(bad("bbox", "bbox must be minlon,minlat,maxlon,maxlat with min ≤ max, longitudes within ±180 and latitudes within ±90"));
    }
    Ok([a, b, c, d])
}

fn text(field: &str, v: Option<String>) -> Result<Option<String>, ApiError> {
    match v {
        Some(s) if s.chars().count() > 200 => Err(bad(field, format!("{field} must be at most 200 characters"))),
        v => Ok(v),
    }
}

#[utoipa::path(get, path = "/v1/tracks", tag = "tracks", security(("bearer" = [])),
    params(TracksQuery),
    responses(
        (status = 200, description = "A page of stored default PDR tracks (sessions oldest first), each clipped to the window", body = StoredTrackList),
        (status = 400, description = "Bad parameter (named)", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn list_tracks(State(st): State<AppState>, Auth(g): Auth, Query(q): Query<TracksQuery>) -> Result<Json<StoredTrackList>, ApiError> {
    let limit = match q.limit.as_deref() {
        None | Some("") => 20,
        Some(s) => s.parse::<i64>().ok().filter(|n| (1..=100).contains(n)).ok_or_else(|| bad("limit", "limit must be 1–100"))?,
    };
    let after_seq = match q.cursor.as_deref() {
        None | Some("") => 0,
        Some(c) => c.parse::<i64>().ok().filter(|n| *n >= 0).ok_or_else(|| bad("cursor", "cursor is not one this server gave"))?,
    };
    let from = q.from.as_deref().map(|s| parse_time("from", s)).transpose()?;
    let to = q.to.as_deref().map(|s| parse_time("to", s)).transpose()?;
    if let (Some(a), Some(b)) = (from, to)
        && a > b
    {
        return Err(bad("to", "to must not be before from"));
    }
    let bbox = q.bbox.as_deref().map(parse_bbox).transpose()?;
    let tolerance = match q.simplify.as_deref() {
        None | Some("") => 0.0,
        Some(s) => {
            s.parse::<f64>().ok().filter(|v| v.is_finite() && (0.0..=1000.0).contains(v)).ok_or_else(|| bad("simplify", "simplify must be 0–1000 metres"))?
        }
    };
    let f = TrackFilter {
        site: text("site", q.site)?,
        floor: text("floor", q.floor)?,
        walker_id: text("walker", q.walker)?,
        device: text("device", q.device)?,
        from_unix: from,
        to_unix: to,
        bbox,
        after_seq,
        limit,
    };
    let (hits, next) = st.store.find_tracks(&g.tenant_id, &f).await?;
    let version = engine_version();
    let items = compute::blocking(move || -> Result<Vec<StoredTrackItem>, ApiError> {
        hits.into_iter()
            .map(|h| {
                let pts: Vec<StoredPoint> = points_of(&h.track)?.into_iter().filter(|p| in_window(p, from, to, bbox)).collect();
                let pts = if tolerance > 0.0 { simplify(&pts, tolerance) } else { pts };
                Ok(item(h, &version, pts))
            })
            .collect()
    })
    .await??;
    Ok(Json(StoredTrackList { items, next_cursor: next.map(|n| n.to_string()) }))
}

fn item(h: TrackHit, version: &str, points: Vec<StoredPoint>) -> StoredTrackItem {
    let t = h.track;
    StoredTrackItem {
        stale: t.stale || t.rev < h.session_rev || t.engine_version != version,
        session_id: t.session_id,
        site: h.site,
        floor: h.floor,
        walker_id: h.walker_id,
        device: h.device,
        system: t.system,
        rev: t.rev,
        session_rev: h.session_rev,
        t_start: t.t_start,
        t_end: t.t_end,
        bbox: t.bbox,
        points_total: t.n_points,
        points,
    }
}

fn in_window(p: &StoredPoint, from: Option<f64>, to: Option<f64>, bbox: Option<[f64; 4]>) -> bool {
    let time_ok = match (from, to) {
        (None, None) => true,
        _ => p.unix.is_some_and(|u| from.is_none_or(|a| u >= a) && to.is_none_or(|b| u <= b)),
    };
    let place_ok = match bbox {
        None => true,
        Some([a, b, c, d]) => p.lat.zip(p.lon).is_some_and(|(lat, lon)| (a..=c).contains(&lon) && (b..=d).contains(&lat)),
    };
    time_ok && place_ok
}

/// Douglas–Peucker on east/north: the points a line within `tol` metres of every step needs.
pub fn simplify(pts: &[StoredPoint], tol: f64) -> Vec<StoredPoint> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    // An explicit stack: a long walk would recurse deeply.
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((i, j)) = stack.pop() {
        let (a, b) = (pts[i], pts[j]);
        let (dx, dy) = (b.east_m - a.east_m, b.north_m - a.north_m);
        let len = dx.hypot(dy);
        let dist = |p: &StoredPoint| {
            if len == 0.0 {
                (p.east_m - a.east_m).hypot(p.north_m - a.north_m)
            } else {
                ((p.east_m - a.east_m) * dy - (p.north_m - a.north_m) * dx).abs() / len
            }
        };
        let far = (i + 1..j).map(|k| (k, dist(&pts[k]))).max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((k, d)) = far
            && d > tol
        {
            keep[k] = true;
            stack.push((i, k));
            stack.push((k, j));
        }
    }
    pts.iter().zip(keep).filter(|(_, k)| *k).map(|(p, _)| *p).collect()
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PositionQuery {
    /// The time: RFC 3339 or Unix seconds.
    pub t: Option<String>,
}

/// Where a walker was at a time, interpolated on the stored track that covers it.
#[derive(Debug, Serialize, ToSchema)]
pub struct WalkerPosition {
    pub walker_id: String,
    pub session_id: String,
    pub site: Option<String>,
    /// The session's floor (name).
    pub floor: Option<String>,
    /// Unix seconds asked for.
    pub t: f64,
    /// Linear between the two steps around `t` (heading and floor of the nearer one).
    pub position: StoredPoint,
    /// True when the track is being recomputed (the position may move a little).
    pub stale: bool,
}

#[utoipa::path(get, path = "/v1/walkers/{id}/position", tag = "walkers", security(("bearer" = [])),
    params(("id" = String, Path, description = "Walker id"), PositionQuery),
    responses(
        (status = 200, description = "The walker's position at `t`", body = WalkerPosition),
        (status = 400, description = "Missing or bad `t`", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "No or unknown key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such walker in this tenant, or no stored track of it covers `t`", body = Problem, content_type = "application/problem+json"),
    ))]
pub async fn walker_position(
    State(st): State<AppState>,
    Auth(g): Auth,
    Path(id): Path<String>,
    Query(q): Query<PositionQuery>,
) -> Result<Json<WalkerPosition>, ApiError> {
    let t = match q.t.as_deref() {
        None | Some("") => return Err(bad("t", "t is required: RFC 3339 or Unix seconds")),
        Some(s) => parse_time("t", s)?,
    };
    st.store.get_walker(&g.tenant_id, &id).await?;
    let f = TrackFilter { walker_id: Some(id.clone()), from_unix: Some(t), to_unix: Some(t), limit: 100, ..TrackFilter::default() };
    let (hits, _) = st.store.find_tracks(&g.tenant_id, &f).await?;
    // Two sessions covering `t` (a phone left recording): the later-started one.
    let Some(h) = hits.into_iter().max_by(|a, b| a.track.t_start.unwrap_or(f64::MIN).total_cmp(&b.track.t_start.unwrap_or(f64::MIN))) else {
        return Err(ApiError::NotFound(format!("no stored track of walker {id} covers {t}")));
    };
    let pts = points_of(&h.track)?;
    let position = interpolate(&pts, t).ok_or_else(|| ApiError::NotFound(format!("no stored track of walker {id} covers {t}")))?;
    let version = engine_version();
    Ok(Json(WalkerPosition {
        walker_id: id,
        stale: h.track.stale || h.track.rev < h.session_rev || h.track.engine_version != version,
        session_id: h.track.session_id,
        site: h.site,
        floor: h.floor,
        t,
        position,
    }))
}

/// The point at Unix time `t`, linear between the timed points around it.
pub fn interpolate(pts: &[StoredPoint], t: f64) -> Option<StoredPoint> {
    let timed: Vec<(f64, &StoredPoint)> = pts.iter().filter_map(|p| p.unix.map(|u| (u, p))).collect();
    let k = timed.iter().position(|(u, _)| *u >= t)?;
    let (u1, b) = timed[k];
    if k == 0 {
        return (u1 == t).then_some(*b);
    }
    let (u0, a) = timed[k - 1];
    let w = if u1 > u0 { (t - u0) / (u1 - u0) } else { 1.0 };
    let lerp = |x: f64, y: f64| x + (y - x) * w;
    let lerp_opt = |x: Option<f64>, y: Option<f64>| x.zip(y).map(|(x, y)| lerp(x, y));
    let near = if w < 0.5 { a } else { b };
    Some(StoredPoint {
        t: lerp(a.t, b.t),
        unix: Some(t),
        lat: lerp_opt(a.lat, b.lat),
        lon: lerp_opt(a.lon, b.lon),
        east_m: lerp(a.east_m, b.east_m),
        north_m: lerp(a.north_m, b.north_m),
        up_m: lerp_opt(a.up_m, b.up_m),
        floor: near.floor,
        heading_deg: near.heading_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(u: f64, e: f64, n: f64) -> StoredPoint {
        StoredPoint { t: u - 100.0, unix: Some(u), lat: None, lon: None, east_m: e, north_m: n, up_m: None, floor: None, heading_deg: 0.0 }
    }

    #[test]
    fn simplify_keeps_the_corner_and_drops_the_straight() {
        let pts = [p(0.0, 0.0, 0.0), p(1.0, 1.0, 0.01), p(2.0, 2.0, 0.0), p(3.0, 2.0, 1.0), p(4.0, 2.0, 2.0)];
        let s = simplify(&pts, 0.1);
        assert_eq!(s.iter().map(|p| p.unix.unwrap_or(-1.0)).collect::<Vec<_>>(), vec![0.0, 2.0, 4.0]);
        // Tolerance 0 drops only points exactly on the line (2,0)–(2,2).
        assert_eq!(simplify(&pts, 0.0).len(), 4);
    }

    #[test]
    fn interpolate_is_linear_and_none_outside() {
        let pts = [p(10.0, 0.0, 0.0), p(12.0, 2.0, 4.0)];
        let q = interpolate(&pts, 11.0).expect("inside");
        assert_eq!((q.east_m, q.north_m, q.t), (1.0, 2.0, -89.0));
        assert!(interpolate(&pts, 9.0).is_none() && interpolate(&pts, 12.5).is_none());
        assert_eq!(interpolate(&pts, 10.0).map(|q| q.east_m), Some(0.0));
    }

    #[test]
    fn bad_bbox_and_times_are_refused() {
        assert!(parse_bbox("1,2,3").is_err() && parse_bbox("3,0,1,1").is_err() && parse_bbox("a,b,c,d").is_err());
        assert_eq!(parse_bbox("1,2,3,4").ok(), Some([1.0, 2.0, 3.0, 4.0]));
        assert_eq!(parse_time("t", "2023-11-14T22:13:20Z").ok(), Some(1_700_000_000.0));
        assert!(parse_time("t", "yesterday").is_err() && parse_time("t", "NaN").is_err());
    }
}
