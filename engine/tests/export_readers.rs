//! The GPX and GeoJSON Krok writes for every log format, read back by independent readers:
//! the `gpx` crate and serde_json with checks from RFC 7946. Each log's first time in UTC is
//! worked out here from the log's own text (its waypoint's Unix ms, its GNSS lines' UTC less
//! their app time, its header's start time), not by the engine. Oxford recordings have no
//! heading sensor, so no track; the Sensor Logger fixture is too short to walk (clock only). Real logs come from the data
//! directory (`KROK_DATA_DIR`); the simulator and the Sensor Logger fixtures need none.
//! `.ci/gpx_readers.sh` runs gpxpy and Python's geojson over the same kinds of files.

use krok_engine::ingest::{IngestOptions, LogFile, LogInput, ingest};
use krok_engine::output::{self, OutputFormat};
use krok_engine::pipeline::{self, Start, TrackOptions};
use krok_engine::simulate::{GnssLoggerLayout, SimOptions, simulate, to_gnsslogger_uncal};
use krok_engine::{Session, Track};
use std::path::Path;

fn session(files: Vec<LogFile<'static>>) -> Session {
    ingest(LogInput { files }, &IngestOptions::default()).unwrap_or_else(|e| panic!("{e}")).session
}

fn file(name: &str, data: Vec<u8>) -> LogFile<'static> {
    LogFile { name: name.into(), data: data.into() }
}

/// Every file of `dir`, named `as_dir/NAME`, in name order.
fn folder(dir: &Path, as_dir: &str) -> Vec<LogFile<'static>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| file(&format!("{as_dir}/{}", e.file_name().to_string_lossy()), std::fs::read(e.path()).unwrap()))
        .collect();
    files.sort_by(|a, b| a.name.cmp(&b.name));
    files
}

fn text(path: &Path) -> String {
    String::from_utf8(krok_testdata::read_plain(path)).unwrap()
}

fn track(s: &Session, opts: &TrackOptions) -> Track {
    pipeline::track(s, opts).unwrap_or_else(|e| panic!("{e}")).track
}

/// Unix seconds of an RFC 3339 time.
fn parse_utc(s: &str) -> f64 {
    let t = time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339).unwrap_or_else(|e| panic!("{s}: {e}"));
    t.unix_timestamp_nanos() as f64 / 1e9
}

/// What the `gpx` crate reads from Krok's GPX of `track`: the number of points, and the first
/// time when the log maps to UTC (`first_utc`), checked on every point.
fn check_gpx(what: &str, track: &Track, first_utc: Option<f64>) {
    let mut buf = Vec::new();
    output::write(track, OutputFormat::Gpx, &mut buf).unwrap();
    let g = gpx::read(&buf[..]).unwrap_or_else(|e| panic!("{what}: the gpx crate cannot read it: {e}"));
    assert_eq!(g.version, gpx::GpxVersion::Gpx11, "{what}");
    let pts = &g.tracks[0].segments[0].points;
    assert_eq!(pts.len(), track.points.len(), "{what}: points");
    assert!(pts.len() > 10, "{what}: a walk, not {} points", pts.len());
    let times: Vec<Option<f64>> = pts.iter().map(|p| p.time.map(|t| time::OffsetDateTime::from(t).unix_timestamp_nanos() as f64 / 1e9)).collect();
    let xml = String::from_utf8(buf).unwrap();
    match first_utc {
        Some(want) => {
            let times: Vec<f64> = times.iter().map(|t| t.unwrap_or_else(|| panic!("{what}: a point without <time>"))).collect();
            assert!(times.windows(2).all(|w| w[1] > w[0]), "{what}: times not strictly increasing");
            assert!((times[0] - want).abs() <= 1.5e-3, "{what}: first time {} vs the log's {want}", times[0]);
        }
        None => {
            assert!(times.iter().all(Option::is_none), "{what}: a relative clock must not get a date");
            assert_eq!(xml.matches("<krok:relative_time_s>").count(), pts.len(), "{what}");
            assert!(xml.contains("<krok:time_source>none</krok:time_source>"), "{what}");
        }
    }
    // Elevation: on every point or none, and never the relative height as if it were one.
    let ele: Vec<Option<f64>> = pts.iter().map(|p| p.elevation).collect();
    assert!(ele.iter().all(Option::is_some) || ele.iter().all(Option::is_none), "{what}: some points without <ele>");
    if ele[0].is_some() {
        assert!(track.start_altitude.is_some(), "{what}");
        assert!(xml.contains("<krok:ele_source>"), "{what}");
    }
}

/// RFC 7946 checks of Krok's GeoJSON, and its times against `first_utc`.
fn check_geojson(what: &str, track: &Track, first_utc: Option<f64>) {
    let mut buf = Vec::new();
    output::write(track, OutputFormat::Geojson, &mut buf).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
    assert_eq!(v["type"], "FeatureCollection", "{what}");
    assert!(v.get("crs").is_none(), "{what}: RFC 7946 has no crs");
    let f = v["features"].as_array().unwrap();
    assert_eq!(f.len(), track.points.len() + 1, "{what}: the line and a Point per track point");
    let line = &f[0];
    assert_eq!(line["type"], "Feature");
    assert_eq!(line["geometry"]["type"], "LineString");
    let coords = line["geometry"]["coordinates"].as_array().unwrap();
    assert_eq!(coords.len(), track.points.len(), "{what}");
    for c in coords {
        let c = c.as_array().unwrap();
        assert!(c.len() == 2 || c.len() == 3, "{what}: {c:?}");
        let (lon, lat) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
        assert!((-180.0..=180.0).contains(&lon) && (-90.0..=90.0).contains(&lat), "{what}: lon/lat order {c:?}");
    }
    let p = &line["properties"];
    for key in ["kind", "system", "steps", "distance_m", "time_source"] {
        assert!(p.get(key).is_some(), "{what}: no {key}");
    }
    match first_utc {
        Some(want) => {
            let ct: Vec<f64> = p["coordTimes"].as_array().unwrap().iter().map(|t| parse_utc(t.as_str().unwrap())).collect();
            assert_eq!(ct.len(), coords.len(), "{what}: coordTimes aligned with the coordinates");
            assert!(ct.windows(2).all(|w| w[1] > w[0]), "{what}");
            assert!((ct[0] - want).abs() <= 1.5e-3, "{what}: {} vs {want}", ct[0]);
            assert_eq!(parse_utc(p["start_time"].as_str().unwrap()), ct[0]);
            assert_eq!(parse_utc(p["end_time"].as_str().unwrap()), *ct.last().unwrap());
            assert_eq!(parse_utc(f[1]["properties"]["time"].as_str().unwrap()), ct[0], "{what}: the start Point's time");
        }
        None => {
            assert!(p.get("coordTimes").is_none() && p.get("start_time").is_none(), "{what}");
            assert_eq!(p["time_source"], "none");
            assert_eq!(p["relative_times_s"].as_array().unwrap().len(), coords.len());
        }
    }
}

fn check(what: &str, track: &Track, first_utc: Option<f64>) {
    check_gpx(what, track, first_utc);
    check_geojson(what, track, first_utc);
    export(what, track, first_utc);
}

/// With `KROK_EXPORT_DIR` set (`.ci/gpx_readers.sh`), the files and what they must hold go
/// there for gpxpy and Python's geojson to read: `NAME.gpx`, `NAME.geojson`, a line of
/// `manifest.jsonl`.
fn export(what: &str, track: &Track, first_utc: Option<f64>) {
    let Some(dir) = std::env::var_os("KROK_EXPORT_DIR") else { return };
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir).unwrap();
    let name = what.replace(|c: char| !c.is_ascii_alphanumeric(), "_");
    for (format, ext) in [(OutputFormat::Gpx, "gpx"), (OutputFormat::Geojson, "geojson")] {
        let mut f = std::fs::File::create(dir.join(format!("{name}.{ext}"))).unwrap();
        output::write(track, format, &mut f).unwrap();
    }
    let line = serde_json::json!({ "name": name, "points": track.points.len(), "first_utc": first_utc, "writer": "engine test" });
    use std::io::Write;
    // One write per line: tests run in parallel, appends of one write do not interleave.
    let mut m = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("manifest.jsonl")).unwrap();
    m.write_all(format!("{line}\n").as_bytes()).unwrap();
}

#[test]
fn ipin_tracks_carry_the_utc_of_their_gnss_lines() {
    let data = krok_testdata::data_or_skip!();
    for log in krok_testdata::logs_under(&data, "ipin2023/logs").iter().take(2) {
        let raw = text(log);
        // The track starts at the first POSI line.
        let want = krok_testdata::ipin_first_checkpoint_utc(&raw).expect("IPIN logs have POSI and GNSS lines");
        let s = session(vec![file(&log.display().to_string(), raw.into_bytes())]);
        let t = track(&s, &TrackOptions::default());
        let what = log.file_name().unwrap().to_string_lossy().into_owned();
        check(&what, &t, Some(want));
        // The phone's altitude (GNSS lines' field 6, ~340–370 m here), not height above the start.
        let ele = t.elevation(&t.points[0]).expect("IPIN logs have GNSS altitude and a barometer");
        assert!((300.0..420.0).contains(&ele), "{what}: {ele}");
        // A corrected track is read the same, with its strategy and fix verdicts.
        let c = krok_engine::correct::correct(
            &s,
            &t,
            None,
            &krok_engine::correct::CorrectOptions { strategy: krok_engine::correct::Strategy::Gnss, ..Default::default() },
        )
        .unwrap();
        check(&format!("{what} gnss"), &c.track, Some(want));
        let mut buf = Vec::new();
        output::write(&c.track, OutputFormat::Gpx, &mut buf).unwrap();
        let xml = String::from_utf8(buf).unwrap();
        assert!(xml.contains("<krok:strategy>gnss</krok:strategy>") && xml.contains(r#"<krok:fix source="gnss""#), "{what}");
    }
}

#[test]
fn msft_tracks_are_timed_by_their_unix_ms() {
    let data = krok_testdata::data_or_skip!();
    let log = krok_testdata::find(&data, "msft-indoor/site1/F1/path_data_files/5dda0216c5b77e0006b17408.txt");
    let raw = text(&log);
    // Lines are out of order: the first accelerometer sample is the earliest one.
    let first_ms = raw.lines().filter(|l| l.contains("\tTYPE_ACCELEROMETER\t")).map(|l| l.split('\t').next().unwrap().parse::<i64>().unwrap()).min().unwrap();
    let s = session(vec![file("walk.txt", raw.into_bytes())]);
    // MSFT waypoints are in the floor map's metres: a start position places the track.
    let t = track(&s, &TrackOptions { start: Start::Geodetic { lat: 50.0, lon: 14.0 }, ..Default::default() });
    // A given start is at the IMU grid's first sample: the log's first accelerometer line
    // (within a sample), its Unix ms the UTC time itself.
    let first = t.points[0].t;
    assert!((first - first_ms as f64 / 1000.0).abs() < 0.05, "{first} vs {first_ms} ms");
    check("msft", &t, Some(first));
    assert_eq!(t.clock, krok_engine::clock::Clock::Unix);
    // No barometer: no elevation, even with a start altitude.
    let t = track(&s, &TrackOptions { start: Start::Geodetic { lat: 50.0, lon: 14.0 }, start_alt_m: Some(250.0), ..Default::default() });
    assert!(t.points.iter().all(|p| t.elevation(p).is_none()));
}

#[test]
fn humolire_tracks_map_through_the_start_time_header() {
    let data = krok_testdata::data_or_skip!();
    let dir = data.join("humolire/data/imus/1/forward");
    let files = folder(&dir, "imus/1/forward");
    let props = std::fs::read_to_string(dir.join("record.properties")).unwrap();
    let start: f64 = props.lines().find_map(|l| l.strip_prefix("StartTime=")).unwrap().trim().parse().unwrap();
    let s = session(files);
    let t = track(&s, &TrackOptions { start: Start::Geodetic { lat: 43.6, lon: 1.45 }, ..Default::default() });
    check("humolire", &t, Some(start + t.points[0].t));
}

#[test]
fn oxford_recordings_have_no_track_to_export() {
    let data = krok_testdata::data_or_skip!();
    let dir = data.join("Oxford-step-counter-DataSet/optimisation/data/Pixel_Jamie_Hard_InHand_3");
    let s = session(folder(&dir, "rec"));
    // Accelerometer only: steps but no heading, so no track (and its boot clock has no UTC).
    assert!(matches!(pipeline::track(&s, &TrackOptions::default()), Err(pipeline::PipelineError::NoMotion(_))));
    let t0 = s.accel[0].t;
    assert_eq!(krok_engine::clock::Clock::of_session(&s, t0), krok_engine::clock::Clock::Relative);
}

#[test]
fn simulated_native_and_gnsslogger_logs_are_unix_timed() {
    let sim = simulate("turns", &SimOptions { seed: 3, ..SimOptions::default() }).unwrap();
    // Native: the track starts at the first checkpoint row, `timestamp_ns` its Unix time.
    let (_, cps) = sim.files.iter().find(|(n, _)| n.ends_with("-checkpoints.csv")).unwrap();
    let ns: i64 = cps.lines().nth(1).unwrap().split(',').next().unwrap().parse().unwrap();
    let files = sim.files.iter().map(|(n, b)| file(&format!("walk/{n}"), b.clone().into_bytes())).collect();
    let t = track(&session(files), &TrackOptions::default());
    check("native", &t, Some(ns as f64 / 1e9));

    // GnssLogger: no checkpoints, so the start is the first good Fix (UnixTimeMillis).
    let log = to_gnsslogger_uncal(&sim, GnssLoggerLayout::V3_1).unwrap();
    let fix_ms: i64 = log.lines().find(|l| l.starts_with("Fix,")).unwrap().split(',').nth(8).unwrap().parse().unwrap();
    let t = track(&session(vec![file("gnss_log.txt", log.into_bytes())]), &TrackOptions::default());
    check("gnsslogger", &t, Some(fix_ms as f64 / 1000.0));
}

#[test]
fn sensor_logger_exports_are_unix_timed() {
    // The committed fixture is one second of motion, too short to walk: its clock is checked
    // (Sensor Logger's `time` is Unix ns, so its tracks are timed like MSFT's).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sensorlogger/android");
    let s = session(folder(&dir, "android"));
    let (t0, _) = s.motion_span().unwrap();
    assert_eq!(krok_engine::clock::Clock::of_session(&s, t0), krok_engine::clock::Clock::Unix);
}

#[test]
fn a_log_on_a_boot_clock_exports_relative_times_and_no_date() {
    // The simulator's walk timed from an hour after boot (1970 as Unix time): no UTC anywhere.
    let sim = simulate("turns", &SimOptions { seed: 3, start_unix_ns: Some(3_600_000_000_000), ..SimOptions::default() }).unwrap();
    let files = sim.files.iter().map(|(n, b)| file(&format!("walk/{n}"), b.clone().into_bytes())).collect();
    let t = track(&session(files), &TrackOptions::default());
    assert_eq!(t.clock, krok_engine::clock::Clock::Relative);
    check("native boot clock", &t, None);
}
