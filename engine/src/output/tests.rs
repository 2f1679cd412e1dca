//! The writers on hand-made tracks, read back by the `gpx` crate and serde_json.

use super::*;
use crate::altitude::{AltitudeSource, StartAltitude};
use crate::clock::{Clock, ClockSource};
use crate::correct::{CorrectionNote, FixNote, FixSource, Strategy};
use crate::geodesy::Geodetic;
use crate::track::{System, Track, TrackPoint};

fn track(t0: f64, clock: Clock) -> Track {
    let points = (0..4)
        .map(|i| TrackPoint {
            t: t0 + 0.5 * i as f64,
            east_m: 0.7 * i as f64,
            north_m: 0.0,
            up_m: Some(0.1 * i as f64 - 0.008),
            floor: Some(0),
            heading_deg: 90.0,
            step_length_m: (i > 0).then_some(0.7),
        })
        .collect();
    Track { anchor: Some(Geodetic { lat_deg: 49.46, lon_deg: 11.11, height_m: 0.0 }), points, clock, ..Track::empty(System::B) }
}

fn gpx_of(t: &Track) -> (String, ::gpx::Gpx) {
    let mut buf = Vec::new();
    write(t, OutputFormat::Gpx, &mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let g = ::gpx::read(text.as_bytes()).unwrap_or_else(|e| panic!("{e}\n{text}"));
    (text, g)
}

fn geojson_of(t: &Track) -> serde_json::Value {
    let mut buf = Vec::new();
    write(t, OutputFormat::Geojson, &mut buf).unwrap();
    serde_json::from_slice(&buf).unwrap()
}

/// The `gpx` crate's time of each point as Unix seconds.
fn unix_times(g: &::gpx::Gpx) -> Vec<Option<f64>> {
    g.tracks[0].segments[0].points.iter().map(|p| p.time.map(|t| time::OffsetDateTime::from(t).unix_timestamp_nanos() as f64 / 1e9)).collect()
}

#[test]
fn an_offset_clock_gives_every_point_its_utc_time() {
    let t = track(12.25, Clock::Offset { offset_s: 1_686_729_677.0, source: ClockSource::GnssUtc });
    let (text, g) = gpx_of(&t);
    let times = unix_times(&g);
    assert_eq!(times.len(), 4);
    for (i, got) in times.iter().enumerate() {
        let want = 1_686_729_677.0 + 12.25 + 0.5 * i as f64;
        assert!((got.unwrap() - want).abs() < 1e-3, "{i}: {got:?} vs {want}");
    }
    assert!(text.contains("<time>2023-06-14T08:01:29.250Z</time>"), "{text}");
    assert!(text.contains("<krok:time_source>gnss_utc</krok:time_source>"));
    // No start altitude: no <ele>, the relative height in the extension.
    assert!(g.tracks[0].segments[0].points.iter().all(|p| p.elevation.is_none()));
    assert!(text.contains("<krok:up_m>-0.008</krok:up_m>") && text.contains("<krok:floor>0</krok:floor>"), "{text}");
    let v = geojson_of(&t);
    let line = &v["features"][0];
    let ct = line["properties"]["coordTimes"].as_array().unwrap();
    assert_eq!(ct.len(), line["geometry"]["coordinates"].as_array().unwrap().len());
    assert_eq!(ct[0], "2023-06-14T08:01:29.250Z");
    assert_eq!(line["properties"]["start_time"], ct[0]);
    assert_eq!(line["properties"]["end_time"], ct[3]);
    assert_eq!(line["properties"]["time_source"], "gnss_utc");
    assert_eq!(v["features"][2]["properties"]["time"], ct[1]);
    assert!(v.get("crs").is_none());
    assert_eq!(line["geometry"]["coordinates"][0].as_array().unwrap().len(), 2, "no altitude without an absolute one");
}

#[test]
fn a_relative_clock_writes_no_time_and_says_so() {
    let t = track(3.0, Clock::Relative);
    let (text, g) = gpx_of(&t);
    assert!(unix_times(&g).iter().all(Option::is_none));
    assert!(g.metadata.as_ref().unwrap().time.is_none());
    assert_eq!(text.matches("<krok:relative_time_s>").count(), 4);
    assert!(text.contains("<krok:relative_time_s>1.5</krok:relative_time_s>"));
    assert!(text.contains("<krok:time_source>none</krok:time_source>") && text.contains("no known UTC"), "{text}");
    let v = geojson_of(&t);
    let p = &v["features"][0]["properties"];
    assert!(p.get("coordTimes").is_none() && p.get("start_time").is_none());
    assert_eq!(p["relative_times_s"], serde_json::json!([0.0, 0.5, 1.0, 1.5]));
    assert!(v["features"][1]["properties"].get("time").is_none());
}

#[test]
fn elevation_is_the_start_altitude_plus_the_barometric_change() {
    let mut t = track(1_700_000_000.0, Clock::Unix);
    t.start_altitude = Some(StartAltitude { m: 310.0, source: AltitudeSource::Given });
    let (text, g) = gpx_of(&t);
    let ele: Vec<f64> = g.tracks[0].segments[0].points.iter().map(|p| p.elevation.unwrap()).collect();
    assert_eq!(ele, [310.0, 310.1, 310.2, 310.3]);
    assert!(text.contains("<krok:ele_source>given</krok:ele_source>"));
    assert_eq!(unix_times(&g)[0], Some(1_700_000_000.0));
    let v = geojson_of(&t);
    assert_eq!(v["features"][0]["geometry"]["coordinates"][1][2], 310.1);
    assert_eq!(v["features"][0]["properties"]["time_source"], "log_clock");
    // Without a barometer the change is unknown: no elevation at all.
    for p in &mut t.points {
        p.up_m = None;
    }
    assert!(gpx_of(&t).1.tracks[0].segments[0].points.iter().all(|p| p.elevation.is_none()));
}

#[test]
fn a_corrected_track_lists_its_strategy_and_fix_verdicts() {
    let mut t = track(1_700_000_000.0, Clock::Unix);
    let fix = |dt: f64, used, reason: Option<&str>| FixNote { t: 1_700_000_000.0 + dt, source: FixSource::Gnss, used, reason: reason.map(str::to_string) };
    t.correction =
        Some(CorrectionNote { strategy: Strategy::Gnss, fixes: vec![fix(0.2, true, None), fix(0.4, false, Some("stale_clock")), fix(9.0, true, None)] });
    let (text, g) = gpx_of(&t);
    assert_eq!(g.tracks[0].segments[0].points.len(), 4);
    assert!(text.contains("<krok:strategy>gnss</krok:strategy>"));
    assert!(text.contains(r#"<krok:fixes gnss_used="2" gnss_rejected="1" wifi_used="0" wifi_rejected="0"/>"#), "{text}");
    // Both early fixes belong to the second point (t0 + 0.5), the late one to the last.
    let second = text.split("<trkpt").nth(2).unwrap();
    assert!(second.contains(r#"used="false" reason="stale_clock""#) && second.matches("<krok:fix ").count() == 2, "{second}");
    assert_eq!(text.split("<trkpt").nth(4).unwrap().matches("<krok:fix ").count(), 1);
    assert_eq!(geojson_of(&t)["features"][0]["properties"]["strategy"], "gnss");
}
