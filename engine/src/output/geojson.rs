//! GeoJSON (RFC 7946: WGS84 lon/lat, no `crs`): a LineString of the whole track, then one
//! Point per step with its time, heading, floor and height. Times are UTC where the log's
//! clock maps to it: `coordTimes` aligned with the LineString's coordinates (as togeojson and
//! Mapbox tools write them), `start_time`/`end_time`, and each Point's `time`. Positions carry
//! a third value, the elevation, only when the absolute altitude is known for every point.

use super::OutputError;
use crate::clock::iso_utc;
use crate::track::Track;
use geojson::{Feature, FeatureCollection, Geometry, JsonObject, JsonValue};

pub fn to_geojson(track: &Track) -> Result<FeatureCollection, OutputError> {
    let mut coords: Vec<Vec<f64>> = track
        .points
        .iter()
        .map(|p| track.lat_lon(p).map(|(lat, lon)| vec![round(lon, 8), round(lat, 8)]))
        .collect::<Option<_>>()
        .ok_or(OutputError::NoAnchor("GeoJSON"))?;
    let ele: Option<Vec<f64>> = track.points.iter().map(|p| track.elevation(p)).collect();
    if let Some(ele) = ele.as_ref().filter(|e| !e.is_empty()) {
        for (c, e) in coords.iter_mut().zip(ele) {
            c.push(round(*e, 2));
        }
    }
    let times: Option<Vec<String>> = track.points.iter().map(|p| track.unix_time(p).and_then(iso_utc)).collect();
    let times = times.filter(|t| !t.is_empty());
    let mut line_props = JsonObject::new();
    line_props.insert("kind".into(), "track".into());
    line_props.insert("system".into(), track.system.to_string().into());
    line_props.insert("steps".into(), track.steps().into());
    line_props.insert("distance_m".into(), round(track.distance_m(), 3).into());
    if let Some(d) = track.declination_deg {
        line_props.insert("declination_deg".into(), round(d, 3).into());
    }
    line_props.insert("time_source".into(), track.clock.source_name().into());
    match &times {
        Some(t) => {
            line_props.insert("start_time".into(), t.first().cloned().into());
            line_props.insert("end_time".into(), t.last().cloned().into());
            line_props.insert("coordTimes".into(), t.clone().into());
        }
        None => {
            // Times on the log's own clock only, aligned with the coordinates like coordTimes.
            let t0 = track.points.first().map_or(0.0, |p| p.t);
            line_props.insert("relative_times_s".into(), track.points.iter().map(|p| round(p.t - t0, 3)).collect::<Vec<_>>().into());
        }
    }
    if let (Some(a), true) = (track.start_altitude, ele.is_some()) {
        line_props.insert("ele_source".into(), a.source.name().into());
        line_props.insert("start_alt_m".into(), round(a.m, 2).into());
    }
    if let Some(c) = &track.correction {
        use crate::correct::FixSource::{Gnss, Wifi};
        line_props.insert("strategy".into(), c.strategy.name().into());
        let (gu, gr) = c.counts(Gnss);
        let (wu, wr) = c.counts(Wifi);
        line_props.insert("fixes".into(), serde_json::json!({ "gnss_used": gu, "gnss_rejected": gr, "wifi_used": wu, "wifi_rejected": wr }));
    }
    let mut features = vec![feature(Geometry::new_line_string(coords.iter().cloned()), line_props)];
    for (i, (p, c)) in track.points.iter().zip(coords).enumerate() {
        let mut props = JsonObject::new();
        props.insert("kind".into(), if i == 0 { "start" } else { "step" }.into());
        props.insert("index".into(), i.into());
        props.insert("t".into(), round(p.t, 3).into());
        if let Some(t) = times.as_ref().and_then(|t| t.get(i)) {
            props.insert("time".into(), t.clone().into());
        }
        if let Some(e) = track.elevation(p) {
            props.insert("ele_m".into(), round(e, 2).into());
        }
        props.insert("heading_deg".into(), round(p.heading_deg, 2).into());
        props.insert("east_m".into(), round(p.east_m, 3).into());
        props.insert("north_m".into(), round(p.north_m, 3).into());
        props.insert("up_m".into(), p.up_m.map_or(JsonValue::Null, |u| round(u, 2).into()));
        props.insert("floor".into(), p.floor.map_or(JsonValue::Null, Into::into));
        props.insert("step_length_m".into(), p.step_length_m.map_or(JsonValue::Null, |l| round(l, 3).into()));
        features.push(feature(Geometry::new_point(c), props));
    }
    Ok(FeatureCollection { bbox: None, features, foreign_members: None })
}

fn feature(geometry: Geometry, properties: JsonObject) -> Feature {
    Feature { bbox: None, geometry: Some(geometry), id: None, properties: Some(properties), foreign_members: None }
}

fn round(x: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (x * s).round() / s
}
