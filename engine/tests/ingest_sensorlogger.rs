//! Sensor Logger exports: the fixtures under tests/fixtures/sensorlogger/ are written by
//! make_fixtures.py from one known motion, once per platform in that platform's documented
//! conventions; expected.json holds the motion in Session conventions (Android axes, m/s²
//! with gravity, azimuth from magnetic north).

use krok_engine::ingest::{IngestOptions, Ingested, LogFile, LogInput, ingest};
use krok_engine::session::Format;
use nalgebra::Vector3;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sensorlogger")
}

fn folder(platform: &str, skip: &[&str]) -> Vec<LogFile<'static>> {
    let mut names: Vec<_> = std::fs::read_dir(dir().join(platform)).unwrap().flatten().map(|e| e.file_name()).collect();
    names.sort();
    names
        .into_iter()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !skip.contains(&n.as_str()))
        .map(|n| LogFile { data: std::fs::read(dir().join(platform).join(&n)).unwrap().into(), name: format!("{platform}/{n}") })
        .collect()
}

fn load(platform: &str, skip: &[&str]) -> Ingested {
    ingest(LogInput { files: folder(platform, skip) }, &IngestOptions::default()).unwrap()
}

fn expected() -> Value {
    serde_json::from_slice(&std::fs::read(dir().join("expected.json")).unwrap()).unwrap()
}

fn vecs(e: &Value, key: &str) -> Vec<Vector3<f64>> {
    e[key].as_array().unwrap().iter().map(|v| Vector3::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap())).collect()
}

fn nums(e: &Value, key: &str) -> Vec<f64> {
    e[key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn assert_vecs(got: &[Vector3<f64>], want: &[Vector3<f64>], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).norm() < tol, "{what}[{i}]: {g:?} vs {w:?}");
    }
}

#[test]
fn android_export_in_session_conventions() {
    let e = expected();
    let r = load("android", &[]);
    let s = &r.session;
    assert_eq!(r.report.format, Some(Format::Sensorlogger));
    assert_eq!(r.report.malformed, 0, "{:?}", r.report.issues);
    assert_eq!(s.meta.device.as_deref(), Some("Pixel 7"));
    assert_eq!(s.accel[0].t, e["t0_s"].as_f64().unwrap());
    assert_vecs(&s.accel.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "accel"), 1e-9, "accel");
    assert_vecs(&s.gyro.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "gyro"), 1e-9, "gyro");
    assert_vecs(&s.mag.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "mag"), 1e-9, "mag");
    let (az, pitch) = (nums(&e, "azimuth_deg"), nums(&e, "pitch_deg"));
    assert_eq!(s.orientation.len(), az.len(), "Orientation.csv wins over Compass.csv");
    for (i, o) in s.orientation.iter().enumerate() {
        assert!(angle_diff(o.azimuth_deg, az[i]) < 1e-6, "{i}: {} vs {}", o.azimuth_deg, az[i]);
        assert!((o.pitch_deg.unwrap() - pitch[i]).abs() < 1e-6);
        // The quaternion is Android's rotation vector: its own azimuth is the same.
        let m = o.quat.unwrap().to_rotation_matrix();
        assert!(angle_diff(m[(0, 1)].atan2(m[(1, 1)]).to_degrees(), az[i]) < 1e-6);
    }
    assert!(r.report.ignored.keys().any(|k| k.contains("Compass.csv")), "{:?}", r.report.ignored);
    assert_eq!(r.report.ignored.get("file:android/Battery.csv"), Some(&1));
    // Barometer: mbar = hPa.
    assert_eq!(s.pressure.len(), 5);
    assert!((s.pressure[0].value - 1009.3).abs() < 1e-9);
    // Location: -1 speed/bearing are "invalid".
    assert_eq!(s.gnss.len(), 2);
    assert_eq!((s.gnss[0].speed_mps, s.gnss[0].bearing_deg, s.gnss[0].accuracy_m), (None, None, Some(4.5)));
    assert_eq!((s.gnss[1].speed_mps, s.gnss[1].bearing_deg), (Some(1.2), Some(60.0)));
    // Pedometer 0 → 2 → 3 steps: three events, inside the counted intervals.
    let t0 = e["t0_s"].as_f64().unwrap();
    let steps: Vec<f64> = s.step_events.iter().map(|t| t - t0).collect();
    assert_eq!(steps.len(), e["steps"].as_u64().unwrap() as usize);
    assert!(steps[0] > 0.1 && steps[1] <= 0.6 + 1e-6 && steps[2] > 0.6 + 1e-6 && steps[2] <= 0.98 + 1e-6, "{steps:?}");
    // WiFi: rows sharing `time` are one scan; quoted SSID with a comma survives.
    assert_eq!(s.wifi.len(), 2);
    assert_eq!(s.wifi[0].readings.len(), 3);
    assert_eq!(s.wifi[0].readings[0].ssid, "Cafe, Free");
    assert_eq!(s.wifi[0].readings[0].bssid, "aa:bb:cc:00:00:01");
    assert_eq!(s.wifi[1].readings[0].rssi_dbm, -65.0);
}

#[test]
fn android_without_total_acceleration_adds_gravity() {
    // Gravity.csv ticks 4 ms after Accelerometer.csv: interpolated, it must rebuild the total.
    let e = expected();
    let r = load("android", &["TotalAcceleration.csv"]);
    let got: Vec<_> = r.session.accel.iter().map(|a| a.v).collect();
    // The last accelerometer sample is 4 ms before the last gravity sample: still in reach.
    assert_vecs(&got, &vecs(&e, "accel"), 0.01, "accel");
    assert!(r.report.notes.iter().any(|n| n.contains("Gravity.csv")));
}

#[test]
fn ios_export_converted_to_android_conventions() {
    let e = expected();
    let r = load("ios", &[]);
    let s = &r.session;
    assert_eq!(r.report.malformed, 0, "{:?}", r.report.issues);
    assert_eq!(s.meta.device.as_deref(), Some("iPhone 13"));
    // TotalAcceleration.csv, in g with the iOS sign: Android's total acceleration in m/s².
    assert_vecs(&s.accel.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "accel"), 1e-9, "accel");
    assert!(r.report.notes.iter().any(|n| n.contains("TotalAcceleration.csv") && n.contains("in g")), "{:?}", r.report.notes);
    // Uncalibrated acceleration in g, iOS sign → m/s², Android sign.
    assert_vecs(&s.accel_uncal.iter().map(|a| a.raw).collect::<Vec<_>>(), &vecs(&e, "accel"), 1e-9, "accel_uncal");
    assert_vecs(&s.gyro.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "gyro"), 1e-9, "gyro");
    assert_vecs(&s.mag.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "mag"), 1e-9, "mag");
    // Yaw from true north, counter-clockwise, x-north: back to magnetic azimuth of +Y. The
    // WMM here and pygeomag (the generator) agree on the declination to well under 0.05°.
    let (az, pitch) = (nums(&e, "azimuth_deg"), nums(&e, "pitch_deg"));
    assert_eq!(s.orientation.len(), az.len());
    for (i, o) in s.orientation.iter().enumerate() {
        assert!(angle_diff(o.azimuth_deg, az[i]) < 0.05, "{i}: {} vs {}", o.azimuth_deg, az[i]);
        assert!((o.pitch_deg.unwrap() - pitch[i]).abs() < 1e-6);
        assert!(o.quat.is_none());
    }
    assert!(r.report.notes.iter().any(|n| n.contains("declination")), "{:?}", r.report.notes);
}

#[test]
fn ios_without_total_acceleration_adds_gravity_to_user_acceleration_in_g() {
    // Accelerometer.csv in g, Gravity.csv in m/s², both with the iOS sign, same timestamps.
    let e = expected();
    let r = load("ios", &["TotalAcceleration.csv"]);
    assert_vecs(&r.session.accel.iter().map(|a| a.v).collect::<Vec<_>>(), &vecs(&e, "accel"), 1e-9, "accel");
    assert!(r.report.notes.iter().any(|n| n.contains("taken as g")), "{:?}", r.report.notes);
}

/// The simulator's walk as an iPhone's Sensor Logger export in the real layout:
/// TotalAcceleration.csv in g with the iOS sign, gyroscope, magnetometer, Metadata.csv.
fn simulated_iphone_export(sim: &krok_engine::simulate::Simulation) -> Vec<LogFile<'static>> {
    let g = 9.80665;
    let conv = |sensor: &str, k: f64| -> String {
        let mut out = String::from("time,seconds_elapsed,z,y,x\n");
        let text = sim.file(sensor).unwrap();
        let t0: i64 = text.lines().nth(1).unwrap().split(',').next().unwrap().parse().unwrap();
        for l in text.lines().skip(1) {
            let f: Vec<&str> = l.split(',').collect();
            let v = |i: usize| f[i].parse::<f64>().unwrap() * k;
            let t: i64 = f[0].parse().unwrap();
            out.push_str(&format!("{t},{},{},{},{}\n", (t - t0) as f64 / 1e9, v(3), v(2), v(1)));
        }
        out
    };
    let files = [
        ("Metadata.csv", "version,device name,recording epoch time,recording time,recording timezone,platform,appVersion,device id,sensors,sampleRateMs,standardisation,platform version\n3,iPhone 12,1493893267000,2017-05-04_10-21-07,UTC,ios,1.40.1,x,TotalAcceleration|Gyroscope|Magnetometer,10|10|10,false,17.5\n".to_string()),
        ("TotalAcceleration.csv", conv("accelerometer", -1.0 / g)),
        ("Gyroscope.csv", conv("gyroscope", 1.0)),
        ("Magnetometer.csv", conv("magnetometer", 1.0)),
    ];
    files.into_iter().map(|(n, t)| LogFile { name: n.into(), data: t.into_bytes().into() }).collect()
}

#[test]
fn an_iphone_walk_in_the_real_layout_finds_its_steps() {
    // The reported failure: an iPhone 12 export, read as documented (TotalAcceleration.csv
    // taken as Android's m/s²), gave a 1 g signal and 0 of 20 steps. Read from its median
    // magnitude (g) and with iOS's sign, the simulator's walk gives its steps back.
    use krok_engine::pipeline::{Start, TrackOptions, track};
    let sim = krok_engine::simulate::simulate("straight", &krok_engine::simulate::SimOptions::default()).unwrap();
    let r = ingest(LogInput { files: simulated_iphone_export(&sim) }, &IngestOptions::default()).unwrap();
    let s = &r.session;
    let mut m: Vec<f64> = s.accel.iter().map(|a| a.v.norm()).collect();
    m.sort_by(f64::total_cmp);
    assert!((m[m.len() / 2] - 9.81).abs() < 0.3, "median |a| {}", m[m.len() / 2]);
    // Gravity points up in Android's sign: the phone is held face up, so +z.
    assert!(s.accel.iter().map(|a| a.v.z).sum::<f64>() > 0.0);
    let c = &sim.truth.checkpoints[0];
    let out = track(s, &TrackOptions { start: Start::Geodetic { lat: c.lat_deg, lon: c.lon_deg }, ..TrackOptions::default() }).unwrap();
    let (got, want) = (out.track.steps() as f64, sim.truth.steps.len() as f64);
    // Measured: 73 of 74 steps.
    assert!((got - want).abs() <= 0.03 * want, "{got} steps of {want}");
    assert!(out.diagnostics.warnings.is_empty(), "{:?}", out.diagnostics.warnings);
    // The failure as reported, for contrast: the file's values taken as m/s² with no sign
    // change. The thesis's fixed 1.8 m/s² threshold then finds no steps (measured 0, median
    // |a| 1.01), and the track says so; the adaptive detector has no amplitude threshold and
    // still counts the walk.
    let mut as_documented = s.clone();
    for a in &mut as_documented.accel {
        a.v /= -9.80665;
    }
    let start = Start::Geodetic { lat: c.lat_deg, lon: c.lon_deg };
    let thesis = TrackOptions { start, step_detector: krok_engine::steps::StepDetector::Thesis, ..TrackOptions::default() };
    let bad = track(&as_documented, &thesis).unwrap();
    assert!(bad.track.steps() < 5);
    assert!(bad.diagnostics.warnings.iter().any(|w| w.contains("no steps")), "{:?}", bad.diagnostics.warnings);
    let adaptive = TrackOptions { start, step_detector: krok_engine::steps::StepDetector::Adaptive, ..TrackOptions::default() };
    let adaptive = track(&as_documented, &adaptive).unwrap();
    let got = adaptive.track.steps() as f64;
    assert!((got - want).abs() <= 0.03 * want, "adaptive on the mis-scaled log: {got} steps of {want}");
}

#[test]
fn ios_zip_with_a_subfolder_reads_the_same() {
    use std::io::Write;
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        for f in folder("ios", &[]) {
            let name = f.name.replace("ios/", "2025-06-15_08-06-40/");
            z.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(&f.data).unwrap();
        }
        z.finish().unwrap();
    }
    let zipped = ingest(LogInput::single("rec.zip", buf.into_inner()), &IngestOptions::default()).unwrap();
    let plain = load("ios", &[]);
    assert_eq!(zipped.report.streams, plain.report.streams);
    assert_eq!(zipped.session.accel, plain.session.accel);
}

#[test]
fn without_metadata_the_platform_is_inferred_or_assumed() {
    let r = load("android", &["Metadata.csv"]);
    assert!(r.report.notes.iter().any(|n| n.contains("inferred")), "{:?}", r.report.notes);
    let r = load("ios", &["Metadata.csv"]);
    assert!(r.report.notes.iter().any(|n| n.contains("assumed")), "{:?}", r.report.notes);
}

#[test]
fn compass_is_the_orientation_when_there_is_no_orientation_file() {
    let e = expected();
    let r = load("android", &["Orientation.csv"]);
    let az = nums(&e, "azimuth_deg");
    let o = &r.session.orientation;
    assert_eq!(o.len(), 10, "every 5th row");
    for (k, s) in o.iter().enumerate() {
        assert!(angle_diff(s.azimuth_deg, az[k * 5]) < 1e-3);
        assert!(s.quat.is_none() && s.pitch_deg.is_none());
    }
}
