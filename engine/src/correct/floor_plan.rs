//! Floor plans as walls for map matching: every polygon ring and line of a GeoJSON plan is
//! a wall a walker does not walk through (shop and room outlines, the building's outline).
//!
//! A plan's coordinates are WGS84 longitude/latitude. Plans drawn for a log's own local
//! frame (MSFT: metres from the south-west corner of the plan's bounding box, the size in
//! `floor_info.json`) are placed by that size instead: x = (lon − west) / (east − west) · width.

use super::frame::TrackFrame;
use geojson::{GeoJson, Geometry, GeometryValue};
use std::sync::{Arc, Mutex};

/// Why a plan could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FloorPlanError {
    #[error("floor plan GeoJSON: {0}")]
    Json(String),
    #[error("the floor plan has no polygon or line to use as a wall")]
    NoWalls,
    #[error("floor plan size must be two positive numbers of metres, got {0} × {1}")]
    Size(f64, f64),
    #[error("floor_info.json: {0}")]
    FloorInfo(String),
}

/// The metric size of an MSFT plan, from its `floor_info.json`
/// (`{"map_info": {"width": W, "height": H}}`, metres).
pub fn floor_info_size(text: &str) -> Result<(f64, f64), FloorPlanError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| FloorPlanError::FloorInfo(e.to_string()))?;
    match (v["map_info"]["width"].as_f64(), v["map_info"]["height"].as_f64()) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(FloorPlanError::FloorInfo("no map_info.width and map_info.height".into())),
    }
}

/// West, south, east, north of every coordinate of a GeoJSON text, points too: the frame a
/// local plan is drawn in (the server stores it, the dashboard draws in it). `None`: the
/// GeoJSON has no coordinate.
pub fn extent(text: &str) -> Result<Option<[f64; 4]>, FloorPlanError> {
    Ok(extent_of(&polylines(text)?))
}

/// Every geometry of a GeoJSON text as polylines in its own coordinates (points as
/// one-point lines).
fn polylines(text: &str) -> Result<Vec<Vec<(f64, f64)>>, FloorPlanError> {
    let gj: GeoJson = text.parse().map_err(|e: geojson::Error| FloorPlanError::Json(e.to_string()))?;
    let mut lines = Vec::new();
    match gj {
        GeoJson::FeatureCollection(fc) => fc.features.iter().filter_map(|f| f.geometry.as_ref()).for_each(|g| collect(g, &mut lines)),
        GeoJson::Feature(f) => f.geometry.iter().for_each(|g| collect(g, &mut lines)),
        GeoJson::Geometry(g) => collect(&g, &mut lines),
    }
    Ok(lines)
}

fn extent_of(lines: &[Vec<(f64, f64)>]) -> Option<[f64; 4]> {
    let mut pts = lines.iter().flatten();
    let &(x, y) = pts.next()?;
    Some(pts.fold([x, y, x, y], |b, &(x, y)| [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)]))
}

/// A plan as read: wall polylines in its own coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorPlan {
    /// Polylines (closed rings repeat their first point), (lon, lat).
    lines: Vec<Vec<(f64, f64)>>,
    /// West, south, east, north of every coordinate.
    bbox: [f64; 4],
    /// Width × height in metres when the plan is in a log's local frame (MSFT).
    size_m: Option<(f64, f64)>,
    placed: PlacedWalls,
}

/// The walls last placed in a few frames: a plan kept by its user (the server caches plans)
/// indexes its walls once per frame, not once per correction.
#[derive(Debug, Default)]
struct PlacedWalls(Mutex<Vec<(TrackFrame, Arc<Walls>)>>);

/// Frames remembered per plan (a local plan has one; a geodetic plan one per session anchor).
const PLACED_FRAMES: usize = 8;

impl Clone for PlacedWalls {
    fn clone(&self) -> Self {
        PlacedWalls::default()
    }
}

impl PartialEq for PlacedWalls {
    /// A cache says nothing about the plan it caches for.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl FloorPlan {
    /// Read a GeoJSON plan (FeatureCollection, Feature or bare geometry). Points are ignored;
    /// `size_m` places it in a log's local frame (see the module docs).
    pub fn from_geojson(text: &str, size_m: Option<(f64, f64)>) -> Result<Self, FloorPlanError> {
        if let Some((w, h)) = size_m.filter(|(w, h)| !(w.is_finite() && h.is_finite() && *w > 0.0 && *h > 0.0)) {
            return Err(FloorPlanError::Size(w, h));
        }
        let mut lines = polylines(text)?;
        let bbox = extent_of(&lines).ok_or(FloorPlanError::NoWalls)?;
        lines.retain(|l| l.len() >= 2);
        if lines.is_empty() || !(bbox[2] > bbox[0] && bbox[3] > bbox[1]) {
            return Err(FloorPlanError::NoWalls);
        }
        Ok(FloorPlan { lines, bbox, size_m, placed: PlacedWalls::default() })
    }

    /// West, south, east, north.
    pub fn bbox(&self) -> [f64; 4] {
        self.bbox
    }

    /// Where on Earth the plan is (its bounding box's centre), for the magnetic model. A
    /// local plan's coordinates are WGS84 too (module docs), but one drawn in anything else
    /// shows itself by a box no building has (wider than 0.1°) or off the globe: `None`.
    pub fn site(&self) -> Option<crate::geodesy::Geodetic> {
        let [w, s, e, n] = self.bbox;
        let on_earth = (-180.0..=180.0).contains(&w) && (-180.0..=180.0).contains(&e) && (-90.0..=90.0).contains(&s) && (-90.0..=90.0).contains(&n);
        (on_earth && e - w <= 0.1 && n - s <= 0.1).then_some(crate::geodesy::Geodetic { lat_deg: 0.5 * (s + n), lon_deg: 0.5 * (w + e), height_m: 0.0 })
    }

    /// The walls in a track's frame; `None` when the frames do not meet (a local plan on a
    /// geodetic track or the reverse). Indexed once per frame and shared after.
    pub fn place(&self, frame: &TrackFrame) -> Option<Arc<Walls>> {
        // A local plan's walls do not depend on the track's anchor.
        let key = if self.size_m.is_some() { TrackFrame::around(&crate::session::CheckpointPos::Local { east_m: 0.0, north_m: 0.0 }) } else { frame.clone() };
        if self.size_m.is_some() && !frame.is_local() {
            return None;
        }
        let mut placed = self.placed.0.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, w)) = placed.iter().find(|(f, _)| *f == key) {
            return Some(w.clone());
        }
        let w = Arc::new(self.build_walls(frame)?);
        if placed.len() >= PLACED_FRAMES {
            placed.remove(0);
        }
        placed.push((key, w.clone()));
        Some(w)
    }

    fn build_walls(&self, frame: &TrackFrame) -> Option<Walls> {
        let b = self.bbox;
        let to_frame = |(x, y): (f64, f64)| -> Option<(f64, f64)> {
            match self.size_m {
                Some((w, h)) => frame.is_local().then(|| ((x - b[0]) / (b[2] - b[0]) * w, (y - b[1]) / (b[3] - b[1]) * h)),
                None => frame.from_geodetic(y, x),
            }
        };
        let mut edges = Vec::new();
        for l in &self.lines {
            let pts: Vec<(f64, f64)> = l.iter().map(|&p| to_frame(p)).collect::<Option<_>>()?;
            edges.extend(pts.windows(2).filter(|w| w[0] != w[1]).map(|w| [w[0].0, w[0].1, w[1].0, w[1].1]));
        }
        Some(Walls::new(edges))
    }
}

fn collect(g: &Geometry, out: &mut Vec<Vec<(f64, f64)>>) {
    let line = |ps: &[geojson::Position]| -> Vec<(f64, f64)> {
        ps.iter()
            .filter_map(|p| match p.as_slice() {
                [x, y, ..] if x.is_finite() && y.is_finite() => Some((*x, *y)),
                _ => None,
            })
            .collect()
    };
    match &g.value {
        GeometryValue::LineString { coordinates } => out.push(line(coordinates)),
        GeometryValue::MultiLineString { coordinates } => out.extend(coordinates.iter().map(|l| line(l))),
        GeometryValue::Polygon { coordinates } => out.extend(coordinates.iter().map(|r| line(r))),
        GeometryValue::MultiPolygon { coordinates } => out.extend(coordinates.iter().flatten().map(|r| line(r))),
        GeometryValue::GeometryCollection { geometries } => geometries.iter().for_each(|g| collect(g, out)),
        // Points are no walls, but they count in the extent (a one-point "line").
        GeometryValue::Point { coordinates } => out.push(line(std::slice::from_ref(coordinates))),
        GeometryValue::MultiPoint { coordinates } => out.extend(coordinates.iter().map(|p| line(std::slice::from_ref(p)))),
    }
}

/// Wall segments in track metres, indexed by a grid for the crossing test.
#[derive(Debug, Clone)]
pub struct Walls {
    edges: Vec<[f64; 4]>,
    origin: (f64, f64),
    cell_m: f64,
    nx: usize,
    ny: usize,
    /// Per cell, the edges passing through it.
    cells: Vec<Vec<u32>>,
}

/// Grid cell size, metres (a step is under 1 m: it touches at most four cells) …
const CELL_M: f64 = 2.0;
/// … made coarser for a plan so large (or with so much wall) that the grid would pass
/// these: an uploaded plan must not cost more than tens of megabytes to index.
const MAX_CELLS: f64 = 262_144.0;
const MAX_ENTRIES: f64 = 4_000_000.0;

impl Walls {
    pub fn new(edges: Vec<[f64; 4]>) -> Self {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut length = 0.0;
        for e in &edges {
            x0 = x0.min(e[0].min(e[2]));
            y0 = y0.min(e[1].min(e[3]));
            x1 = x1.max(e[0].max(e[2]));
            y1 = y1.max(e[1].max(e[3]));
            length += (e[2] - e[0]).hypot(e[3] - e[1]);
        }
        if edges.is_empty() || !(x1 - x0).is_finite() || !(y1 - y0).is_finite() {
            return Walls { edges: Vec::new(), origin: (0.0, 0.0), cell_m: CELL_M, nx: 0, ny: 0, cells: Vec::new() };
        }
        // Each edge goes in the cells it passes through (≈ length / cell + 1 of them, ×4 at most).
        let cell_m = CELL_M.max(((x1 - x0 + CELL_M) * (y1 - y0 + CELL_M) / MAX_CELLS).sqrt()).max(4.0 * (length + edges.len() as f64 * CELL_M) / MAX_ENTRIES);
        let (nx, ny) = (((x1 - x0) / cell_m) as usize + 1, ((y1 - y0) / cell_m) as usize + 1);
        let mut w = Walls { edges, origin: (x0, y0), cell_m, nx, ny, cells: vec![Vec::new(); nx * ny] };
        for i in 0..w.edges.len() {
            let e = w.edges[i];
            // Pieces no longer than a cell: the cells of their bounding boxes cover the edge.
            let pieces = ((e[2] - e[0]).hypot(e[3] - e[1]) / cell_m).ceil().max(1.0) as usize;
            let at = |t: f64| (e[0] + t * (e[2] - e[0]), e[1] + t * (e[3] - e[1]));
            for j in 0..pieces {
                let (a, b) = (at(j as f64 / pieces as f64), at((j + 1) as f64 / pieces as f64));
                let (cx0, cy0) = w.cell_of(a.0.min(b.0), a.1.min(b.1));
                let (cx1, cy1) = w.cell_of(a.0.max(b.0), a.1.max(b.1));
                for cy in cy0..=cy1 {
                    for cx in cx0..=cx1 {
                        let c = &mut w.cells[cy * nx + cx];
                        if c.last() != Some(&(i as u32)) {
                            c.push(i as u32);
                        }
                    }
                }
            }
        }
        w
    }

    /// Number of wall segments.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = ((x - self.origin.0) / self.cell_m).floor().clamp(0.0, (self.nx - 1) as f64) as usize;
        let cy = ((y - self.origin.1) / self.cell_m).floor().clamp(0.0, (self.ny - 1) as f64) as usize;
        (cx, cy)
    }

    /// Whether walking straight from `a` to `b` crosses a wall (touching one end-on does not).
    pub fn crosses(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        if self.edges.is_empty() {
            return false;
        }
        let (cx0, cy0) = self.cell_of(a.0.min(b.0), a.1.min(b.1));
        let (cx1, cy1) = self.cell_of(a.0.max(b.0), a.1.max(b.1));
        for cy in cy0..=cy1 {
            for cx in cx0..=cx1 {
                if self.cells[cy * self.nx + cx].iter().any(|&i| segments_cross(a, b, &self.edges[i as usize])) {
                    return true;
                }
            }
        }
        false
    }
}

/// Proper intersection of segment a–b with edge e (strict orientation tests).
fn segments_cross(a: (f64, f64), b: (f64, f64), e: &[f64; 4]) -> bool {
    let orient = |p: (f64, f64), q: (f64, f64), r: (f64, f64)| (q.0 - p.0) * (r.1 - p.1) - (q.1 - p.1) * (r.0 - p.0);
    let (c, d) = ((e[0], e[1]), (e[2], e[3]));
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0) && d1 != 0.0 && d2 != 0.0 && d3 != 0.0 && d4 != 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{Frame, System, Track};

    fn local_frame() -> TrackFrame {
        TrackFrame::of(&Track { frame: Frame::LogLocal, ..Track::empty(System::B) })
    }

    #[test]
    fn a_plan_in_degrees_says_where_its_site_is() {
        // MSFT's site2 outline: its box's centre, as latitude/longitude.
        let gj = r#"{"type":"LineString","coordinates":[[120.1301,30.3011],[120.1326,30.3011],[120.1326,30.3031]]}"#;
        let site = FloorPlan::from_geojson(gj, Some((236.7, 219.7))).unwrap().site().expect("a building-sized box");
        assert!((site.lat_deg - 30.3021).abs() < 1e-9 && (site.lon_deg - 120.13135).abs() < 1e-9, "{site:?}");
    }

    #[test]
    fn walls_from_a_local_plan_block_crossings_only() {
        // A 100 × 50 "degree" box placed as 200 × 100 m; a shop from (20,10) to (40,30) degrees.
        let gj = r#"{"type":"FeatureCollection","features":[
          {"type":"Feature","properties":{},"geometry":{"type":"Polygon","coordinates":[[[0,0],[100,0],[100,50],[0,50],[0,0]]]}},
          {"type":"Feature","properties":{},"geometry":{"type":"Polygon","coordinates":[[[20,10],[40,10],[40,30],[20,30],[20,10]]]}},
          {"type":"Feature","properties":{},"geometry":{"type":"Point","coordinates":[5,5]}}]}"#;
        let plan = FloorPlan::from_geojson(gj, Some((200.0, 100.0))).unwrap();
        assert_eq!(plan.bbox(), [0.0, 0.0, 100.0, 50.0]);
        assert_eq!(plan.site(), None, "a 100° box is no building: no place for the magnetic model");
        // A point outside the walls widens the extent (the frame), not the walls.
        let wider = gj.replace("[5,5]", "[-100,5]");
        assert_eq!(FloorPlan::from_geojson(&wider, Some((200.0, 100.0))).unwrap().bbox(), [-100.0, 0.0, 100.0, 50.0]);
        let w = plan.place(&local_frame()).unwrap();
        assert_eq!(w.len(), 8);
        // The shop spans x 40–80 m, y 20–60 m.
        assert!(w.crosses((30.0, 40.0), (50.0, 40.0)), "into the shop");
        assert!(!w.crosses((30.0, 40.0), (30.0, 70.0)), "along the corridor west of it");
        assert!(!w.crosses((50.0, 30.0), (70.0, 50.0)), "inside the shop");
        assert!(w.crosses((10.0, 10.0), (-5.0, 10.0)), "out through the outline");
        // Indexed once: placing again (in any local frame) shares the same walls.
        let shifted = TrackFrame::of(&Track { frame: Frame::LogLocal, anchor_offset: (3.0, 4.0), ..Track::empty(System::B) });
        assert!(Arc::ptr_eq(&w, &plan.place(&shifted).unwrap()));
        // A local plan does not place on a geodetic track, nor a geodetic one on a local.
        let geo = Track { anchor: Some(crate::geodesy::Geodetic { lat_deg: 50.0, lon_deg: 14.0, height_m: 0.0 }), ..Track::empty(System::B) };
        assert!(plan.place(&TrackFrame::of(&geo)).is_none());
        assert!(FloorPlan::from_geojson(gj, None).unwrap().place(&local_frame()).is_none());
    }

    #[test]
    fn geodetic_walls_are_indexed_per_anchor() {
        let gj = r#"{"type":"LineString","coordinates":[[14.0,50.0],[14.001,50.0],[14.001,50.001]]}"#;
        let plan = FloorPlan::from_geojson(gj, None).unwrap();
        let at = |lat: f64| {
            let t = Track { anchor: Some(crate::geodesy::Geodetic { lat_deg: lat, lon_deg: 14.0, height_m: 0.0 }), ..Track::empty(System::B) };
            TrackFrame::of(&t)
        };
        let a = plan.place(&at(50.0)).unwrap();
        assert!(Arc::ptr_eq(&a, &plan.place(&at(50.0)).unwrap()), "same anchor: same walls");
        let b = plan.place(&at(49.9999)).unwrap();
        assert!(!Arc::ptr_eq(&a, &b), "another anchor: walls of its own");
        // The wall runs along y = 0 from the first anchor, ≈ 11 m north of the second.
        assert!(a.crosses((30.0, -1.0), (30.0, 1.0)));
        assert!(!b.crosses((30.0, -1.0), (30.0, 1.0)));
        assert!(b.crosses((30.0, 10.0), (30.0, 12.0)));
    }

    #[test]
    fn floor_info_gives_the_size() {
        assert_eq!(floor_info_size(r#"{"map_info": {"height": 176.5, "width": 239.8}}"#), Ok((239.8, 176.5)));
        assert!(matches!(floor_info_size(r#"{"map_info": {"width": 3}}"#), Err(FloorPlanError::FloorInfo(_))));
        assert!(matches!(floor_info_size("["), Err(FloorPlanError::FloorInfo(_))));
        // The extent of points alone (a plan to draw, not to match against).
        assert_eq!(extent(r#"{"type":"MultiPoint","coordinates":[[1,2],[3,-4]]}"#), Ok(Some([1.0, -4.0, 3.0, 2.0])));
        assert_eq!(extent(r#"{"type":"FeatureCollection","features":[]}"#), Ok(None));
    }

    #[test]
    fn bad_plans_say_why() {
        assert!(matches!(FloorPlan::from_geojson("{", None), Err(FloorPlanError::Json(_))));
        let pt = r#"{"type":"Point","coordinates":[1,2]}"#;
        assert_eq!(FloorPlan::from_geojson(pt, None), Err(FloorPlanError::NoWalls));
        let line = r#"{"type":"LineString","coordinates":[[0,0],[1,1]]}"#;
        assert_eq!(FloorPlan::from_geojson(line, Some((0.0, 5.0))), Err(FloorPlanError::Size(0.0, 5.0)));
    }

    #[test]
    fn a_huge_plan_is_indexed_coarsely_not_expensively() {
        // 20 000 long diagonal walls over a 50 km square: the grid coarsens instead.
        let edges: Vec<[f64; 4]> = (0..20_000).map(|i| [i as f64, 0.0, 50_000.0, 50_000.0 - i as f64]).collect();
        let w = Walls::new(edges);
        let entries: usize = w.cells.iter().map(Vec::len).sum();
        assert!(w.cells.len() as f64 <= MAX_CELLS * 1.01 && entries as f64 <= MAX_ENTRIES * 1.5, "{} cells, {entries} entries", w.cells.len());
        // Still exact: the walls are found where they are, and only there.
        assert!(w.crosses((25_000.0, 24_999.0), (25_000.0, 25_001.0)));
        assert!(!w.crosses((100.0, 40_000.0), (101.0, 40_000.0)));
    }
}
