//! Ingest on the real logs in the data directory (`KROK_DATA_DIR`, see `krok-testdata`).
//! The expected counts were computed once with shell tools on the source files (commands in
//! the comments), not by this code.

use krok_engine::ingest::{IngestError, IngestOptions, Ingested, LogInput, ingest};
use krok_engine::session::{CheckpointPos, Format, Session};
use krok_testdata::data_or_skip;
use nalgebra::Vector3;
use std::path::Path;

use krok_testdata::find as path;

/// The file's bytes as stored.
fn read(d: &Path, rel: &str) -> Vec<u8> {
    let p = path(d, rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The file's text, decompressed.
fn text(d: &Path, rel: &str) -> String {
    String::from_utf8(krok_testdata::read_plain(&path(d, rel))).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Ingest one real file as stored (`.gz` expanded by ingest itself), format detected.
fn load(d: &Path, rel: &str) -> Ingested {
    ingest(LogInput::single(rel, read(d, rel)), &IngestOptions::default()).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn msft_files(d: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for floor in ["site1/F1", "site2/F4", "site2/F8"] {
        let dir = d.join("msft-indoor").join(floor).join("path_data_files");
        let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name()).collect();
        names.sort();
        for n in names {
            out.push(format!("msft-indoor/{floor}/path_data_files/{}", n.to_string_lossy()));
        }
    }
    out
}

fn sorted<T>(v: &[T], t: impl Fn(&T) -> f64) -> bool {
    v.windows(2).all(|w| t(&w[0]) <= t(&w[1]))
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

// ---------------------------------------------------------------------------- MSFT

#[test]
fn msft_all_27_files_counts_match_grep() {
    let d = data_or_skip!();
    // zcat -f $KROK_DATA_DIR/msft-indoor/*/*/path_data_files/*.gz | cut -f2 | grep TYPE | sort | uniq -c
    //   46097 of each IMU type and TYPE_ROTATION_VECTOR, 1634 TYPE_BEACON, 96090 TYPE_WIFI,
    //   187 TYPE_WAYPOINT, 14002 TYPE_BLUE, 14002 TYPE_BLU4, 27 each TYPE_DIST1/2 and
    //   TYPE_SENSOR_MAGNETIC_FIELD_ACCURACY_CHANGED.
    // Scans: for f in …; do zcat -f $f | grep -P '\tTYPE_WIFI\t' | cut -f1 | sort -u | wc -l; done | paste -sd+ | bc → 426
    // Exact duplicate lines: zcat -f … | grep -v '^#' | sort | uniq -d → none.
    let files = msft_files(&d);
    assert_eq!(files.len(), 27);
    let mut tot = Session::default();
    let mut unknown = std::collections::BTreeMap::<String, u64>::new();
    let mut readings = 0;
    for f in &files {
        let r = load(&d, f);
        assert_eq!(r.report.format, Some(Format::Msft), "{f}");
        assert_eq!(r.report.malformed, 0, "{f}: {:?}", r.report.issues);
        assert_eq!(r.report.cleanup.duplicates, 0, "{f}");
        let s = r.session;
        assert!(sorted(&s.accel, |x| x.t) && sorted(&s.checkpoints, |x| x.t) && sorted(&s.wifi, |x| x.t), "{f}");
        readings += s.wifi.iter().map(|w| w.readings.len()).sum::<usize>();
        for (k, v) in r.report.unknown_types {
            *unknown.entry(k).or_default() += v;
        }
        tot.accel.extend(s.accel);
        tot.gyro.extend(s.gyro);
        tot.mag.extend(s.mag);
        tot.accel_uncal.extend(s.accel_uncal);
        tot.gyro_uncal.extend(s.gyro_uncal);
        tot.mag_uncal.extend(s.mag_uncal);
        tot.orientation.extend(s.orientation);
        tot.ble.extend(s.ble);
        tot.wifi.extend(s.wifi);
        tot.checkpoints.extend(s.checkpoints);
    }
    for n in [tot.accel.len(), tot.gyro.len(), tot.mag.len(), tot.accel_uncal.len(), tot.gyro_uncal.len(), tot.mag_uncal.len(), tot.orientation.len()] {
        assert_eq!(n, 46097);
    }
    assert_eq!(tot.ble.len(), 1634);
    assert_eq!(tot.checkpoints.len(), 187);
    assert_eq!(tot.wifi.len(), 426);
    assert_eq!(readings, 96090);
    assert_eq!(unknown.get("TYPE_BLUE"), Some(&14002));
    assert_eq!(unknown.get("TYPE_BLU4"), Some(&14002));
    assert_eq!(unknown.get("TYPE_DIST1"), Some(&27));
    assert_eq!(unknown.get("TYPE_DIST2"), Some(&27));
    assert_eq!(unknown.get("TYPE_SENSOR_MAGNETIC_FIELD_ACCURACY_CHANGED"), Some(&27));
    assert_eq!(unknown.len(), 5);
}

#[test]
fn msft_first_file_values_meta_and_late_waypoint() {
    let d = data_or_skip!();
    // 5dd9e7aac5b77e0006b1732b: the last waypoint line (1574559525978, 75.371765 94.800575)
    // is written after IMU lines of 1574559526735 — 0.76 s late in file order.
    let r = load(&d, "msft-indoor/site1/F1/path_data_files/5dd9e7aac5b77e0006b1732b.txt.gz");
    let s = &r.session;
    assert_eq!(s.meta.site.as_deref(), Some("5dd3d7732a57a34356595932"));
    assert_eq!(s.meta.floor_name.as_deref(), Some("F1"));
    assert_eq!(s.meta.device.as_deref(), Some("OPPO PBCM10"));
    // First IMU line: 1574559495401 TYPE_ACCELEROMETER -0.85562134 1.8243561 9.826508 2
    assert_eq!(s.accel[0].t, 1574559495.401);
    assert_eq!(s.accel[0].v, Vector3::new(-0.85562134, 1.8243561, 9.826508));
    // 1574559495401 TYPE_GYROSCOPE_UNCALIBRATED -0.3508911 0.001739502 0.057357788 -0.0015563965 -6.2561035E-4 -1.373291E-4 3
    assert_eq!(s.gyro_uncal[0].bias, Vector3::new(-0.0015563965, -6.2561035e-4, -1.373291e-4));
    assert_eq!(s.checkpoints.len(), 7);
    let last = s.checkpoints.last().unwrap();
    assert_eq!(last.t, 1574559525.978);
    assert_eq!(last.pos, CheckpointPos::Local { east_m: 75.371765, north_m: 94.800575 });
    // The first scan: 1574559497191 … FMI a8:0c:ca:03:9d:d7 -49 2422 1574559495450
    let scan = &s.wifi[0];
    assert_eq!(scan.t, 1574559497.191);
    let fmi = scan.readings.iter().find(|r| r.bssid == "a8:0c:ca:03:9d:d7").unwrap();
    assert_eq!((fmi.rssi_dbm, fmi.frequency_mhz), (-49.0, Some(2422.0)));
    assert!((fmi.age_s.unwrap() - 1.741).abs() < 1e-9);
    assert!(r.report.streams.get("accel") == Some(&1579));
}

#[test]
fn msft_out_of_order_waypoints_end_up_sorted() {
    let d = data_or_skip!();
    // Waypoint lines written after a line with a later time, over all 27 files:
    // for f in …; do zcat -f $f | grep -v '^#' | awk -F'\t' '$2=="TYPE_WAYPOINT" && $1<p {c++} {p=$1} END{print c+0}'; done
    // gives a positive count in most files (see the first-file test for one).
    let mut late_files = 0;
    for f in msft_files(&d) {
        let text = text(&d, &f);
        let mut prev = 0i64;
        let mut late = false;
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let mut it = line.split('\t');
            let t: i64 = it.next().unwrap().parse().unwrap();
            if it.next() == Some("TYPE_WAYPOINT") && t < prev {
                late = true;
            }
            prev = prev.max(t);
        }
        let s = load(&d, &f).session;
        assert!(sorted(&s.checkpoints, |c| c.t), "{f}");
        late_files += usize::from(late);
    }
    assert!(late_files >= 10, "only {late_files} files had a late waypoint");
}

#[test]
fn msft_rotation_vector_azimuth_agrees_with_accel_mag_compass() {
    let d = data_or_skip!();
    // Independent check of the azimuth convention: a tilt-compensated compass from the same
    // line's accelerometer and magnetometer (E = m × a, N = a × E; azimuth of device +Y =
    // atan2(E_y, N_y)). With NumPy on these files the median difference is 1.6–9.0° per file.
    for f in msft_files(&d) {
        let s = load(&d, &f).session;
        let mut diffs = Vec::new();
        let (mut i, mut j) = (0, 0);
        for o in &s.orientation {
            while i < s.accel.len() && s.accel[i].t < o.t {
                i += 1;
            }
            while j < s.mag.len() && s.mag[j].t < o.t {
                j += 1;
            }
            let (Some(a), Some(m)) = (s.accel.get(i), s.mag.get(j)) else { break };
            if a.t != o.t || m.t != o.t {
                continue;
            }
            let e = m.v.cross(&a.v).normalize();
            let n = a.v.normalize().cross(&e);
            let az = e.y.atan2(n.y).to_degrees();
            diffs.push(angle_diff(az, o.azimuth_deg));
        }
        assert!(diffs.len() > 300, "{f}");
        let med = median(diffs);
        assert!(med < 12.0, "{f}: median {med}°");
    }
}

// ---------------------------------------------------------------------------- IPIN

struct IpinCounts {
    file: &'static str,
    model: &'static str,
    acce: usize,
    gyro: usize,
    magn: usize,
    ahrs: usize,
    pres: usize,
    gnss_lines: u64,
    gnss_unique: usize,
    wifi_lines: usize,
    wifi_scans: usize,
    ble: usize,
    posi: usize,
    ligh: u64,
    soun: u64,
    prox: u64,
}

// zcat -f $f | grep -v '^%' | cut -d';' -f1 | sort | uniq -c        (lines per tag)
// zcat -f $f | grep '^GNSS' | cut -d';' -f3,4,5 | sort -u | wc -l     (fixes by UTC,lat,lon)
// zcat -f $f | grep '^WIFI' | cut -d';' -f2 | sort -u | wc -l         (scans)
// zcat -f $f | grep -v '^%' | sort | uniq -d                          (no exact duplicates)
const IPIN: [IpinCounts; 5] = [
    IpinCounts {
        file: "IPIN2023_T3_TrainingTrial01_repetition01",
        model: "samsung SM-A520F",
        acce: 11521,
        gyro: 23048,
        magn: 11522,
        ahrs: 11521,
        pres: 1440,
        gnss_lines: 475,
        gnss_unique: 243,
        wifi_lines: 982,
        wifi_scans: 58,
        ble: 649,
        posi: 14,
        ligh: 1440,
        soun: 464,
        prox: 0,
    },
    IpinCounts {
        file: "IPIN2023_T3_TrainingTrial04_repetition03",
        model: "samsung SM-G930F",
        acce: 8410,
        gyro: 8410,
        magn: 8410,
        ahrs: 8410,
        pres: 1682,
        gnss_lines: 338,
        gnss_unique: 169,
        wifi_lines: 1157,
        wifi_scans: 82,
        ble: 404,
        posi: 14,
        ligh: 935,
        soun: 336,
        prox: 2,
    },
    IpinCounts {
        file: "IPIN2023_T3_TrainingTrial22_repetition02",
        model: "samsung SM-A520F",
        acce: 8061,
        gyro: 16127,
        magn: 8061,
        ahrs: 8061,
        pres: 1008,
        gnss_lines: 324,
        gnss_unique: 162,
        wifi_lines: 609,
        wifi_scans: 40,
        ble: 1007,
        posi: 12,
        ligh: 1008,
        soun: 326,
        prox: 0,
    },
    IpinCounts {
        file: "IPIN2023_T3_TrainingTrial25_repetition03",
        model: "samsung SM-G930F",
        acce: 12668,
        gyro: 12668,
        magn: 12668,
        ahrs: 12668,
        pres: 2533,
        gnss_lines: 228,
        gnss_unique: 114,
        wifi_lines: 1963,
        wifi_scans: 124,
        ble: 606,
        posi: 26,
        ligh: 1407,
        soun: 507,
        prox: 2,
    },
    IpinCounts {
        file: "IPIN2023_T3_TrainingTrial52_repetition01",
        model: "samsung SM-G930F",
        acce: 12352,
        gyro: 12352,
        magn: 12352,
        ahrs: 12352,
        pres: 2471,
        gnss_lines: 519,
        gnss_unique: 260,
        wifi_lines: 1207,
        wifi_scans: 123,
        ble: 12,
        posi: 12,
        ligh: 1373,
        soun: 494,
        prox: 16,
    },
];

#[test]
fn ipin_counts_match_grep_and_gnss_copies_are_merged() {
    let d = data_or_skip!();
    for c in &IPIN {
        let r = load(&d, &format!("ipin2023/logs/{}.txt.gz", c.file));
        let s = &r.session;
        assert_eq!(r.report.format, Some(Format::Ipin));
        assert_eq!(r.report.malformed, 0, "{}: {:?}", c.file, r.report.issues);
        assert_eq!(s.meta.device.as_deref(), Some(c.model));
        assert_eq!((s.accel.len(), s.gyro.len(), s.mag.len(), s.orientation.len(), s.pressure.len()), (c.acce, c.gyro, c.magn, c.ahrs, c.pres), "{}", c.file);
        assert_eq!(s.gnss.len(), c.gnss_unique, "{}", c.file);
        // Every dropped fix is a same-(UTC, lat, lon) copy; nothing else was a duplicate.
        assert_eq!(r.report.cleanup.duplicates, c.gnss_lines - c.gnss_unique as u64, "{}", c.file);
        let mut keys: Vec<_> = s.gnss.iter().map(|f| (f.fix_time_unix.unwrap().to_bits(), f.lat.to_bits(), f.lon.to_bits())).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), s.gnss.len());
        assert_eq!(s.wifi.len(), c.wifi_scans, "{}", c.file);
        assert_eq!(s.wifi.iter().map(|w| w.readings.len()).sum::<usize>(), c.wifi_lines);
        assert_eq!(s.ble.len(), c.ble, "{}", c.file);
        assert_eq!(s.checkpoints.len(), c.posi, "{}", c.file);
        let u = &r.report.unknown_types;
        assert_eq!(u.get("LIGH").copied().unwrap_or(0), c.ligh);
        assert_eq!(u.get("SOUN").copied().unwrap_or(0), c.soun);
        assert_eq!(u.get("PROX").copied().unwrap_or(0), c.prox);
        // SensorTimestamp counts from boot, before the app started.
        assert!(s.gyro.iter().all(|g| g.sensor_t > g.t), "{}", c.file);
    }
}

#[test]
fn ipin_first_lines_and_posi_floors() {
    let d = data_or_skip!();
    let r = load(&d, "ipin2023/logs/IPIN2023_T3_TrainingTrial52_repetition01.txt.gz");
    let s = &r.session;
    // zcat -f … | grep '^POSI' | cut -d';' -f3,6 → floors 0,-2,-2,-2,-2,0,0,-2,-2,-2,-2,0
    let floors: Vec<i32> = s.checkpoints.iter().map(|c| c.floor.unwrap()).collect();
    assert_eq!(floors, vec![0, -2, -2, -2, -2, 0, 0, -2, -2, -2, -2, 0]);
    let labels: Vec<&str> = s.checkpoints.iter().map(|c| c.label.as_deref().unwrap()).collect();
    assert_eq!(labels.first(), Some(&"1"));
    assert_eq!(labels.last(), Some(&"12"));
    assert!(s.checkpoints.iter().all(|c| matches!(c.pos, CheckpointPos::Geodetic { lat, lon } if (49.4..49.5).contains(&lat) && (11.1..11.2).contains(&lon))));

    let r = load(&d, "ipin2023/logs/IPIN2023_T3_TrainingTrial01_repetition01.txt.gz");
    let s = &r.session;
    // ACCE;0.0542;65093.5471;-1.01514;8.26000;6.21535;3
    assert_eq!((s.accel[0].t, s.accel[0].sensor_t), (0.0542, 65093.5471));
    assert_eq!(s.accel[0].v, Vector3::new(-1.01514, 8.26, 6.21535));
    // AHRS;0.0547;65093.5471;49.975651;11.576796;-16.530445;… → azimuth 16.530445
    assert!((s.orientation[0].azimuth_deg - 16.530445).abs() < 1e-9);
    // GNSS;0.9633;1686729678.0000;49.461269;11.111049;346.000;79.500;9.0;0.1;22;19 (twice)
    let g = &s.gnss[0];
    assert_eq!((g.t, g.fix_time_unix, g.lat, g.lon), (0.9633, Some(1686729678.0), 49.461269, 11.111049));
    assert_eq!((g.alt_m, g.bearing_deg, g.accuracy_m, g.speed_mps), (Some(346.0), Some(79.5), Some(9.0), Some(0.1)));
    assert_eq!((g.satellites_in_view, g.satellites_used), (Some(22), Some(19)));
    // AppTs 0 in Unix time: UTC − AppTs of the GNSS lines has median 1686729677.058 (awk).
    assert!((s.meta.clock_unix_offset_s.unwrap() - 1686729677.058).abs() < 0.01);
    // BLE4;2.8313;iBeacon;BE:AC:20:23:00:01;-90;0;1;1;11111111-1111-BEAC-2023-111111111111
    let b = &s.ble[0];
    assert_eq!((b.t, b.mac.as_str(), b.rssi_dbm, b.tx_power_dbm, b.major, b.minor), (2.8313, "BE:AC:20:23:00:01", -90.0, Some(0.0), Some(1), Some(1)));
    assert_eq!(b.uuid.as_deref(), Some("11111111-1111-BEAC-2023-111111111111"));
}

#[test]
fn ipin_ahrs_yaw_agrees_with_its_rotation_vector() {
    let d = data_or_skip!();
    // The log's azimuth (−YawZ) and the attitude from its rotation vector are two readings
    // of one estimate: with NumPy they agree to < 0.011° (p99) on all five trials.
    for c in &IPIN {
        let s = load(&d, &format!("ipin2023/logs/{}.txt.gz", c.file)).session;
        let mut bad = 0;
        for o in &s.orientation {
            let q = o.quat.unwrap();
            let m = q.to_rotation_matrix();
            let az = m[(0, 1)].atan2(m[(1, 1)]).to_degrees();
            if angle_diff(az, o.azimuth_deg) > 0.05 {
                bad += 1;
            }
        }
        assert!(bad * 100 < s.orientation.len(), "{}: {bad} of {}", c.file, s.orientation.len());
    }
}

// ---------------------------------------------------------------------------- GnssLogger

#[test]
fn gnsslogger_pixel4_quirks() {
    let d = data_or_skip!();
    // grep -v '^#' Pixel4_GnssLog.txt | cut -d, -f1 | sort | uniq -c → 22 Accel, 22 Gyro,
    // 7 Mag, 5 Fix, 29 Raw, 14 Status, and 2 empty (line 31 empty, line 32 a lone `,`).
    let r = load(&d, "gnsslogger/Pixel4_GnssLog.txt");
    let s = &r.session;
    assert_eq!(r.report.format, Some(Format::Gnsslogger));
    assert_eq!((s.accel.len(), s.gyro.len(), s.mag.len()), (22, 22, 7));
    assert_eq!(s.gnss.len(), 4, "the corrupt NLP fix is dropped");
    assert_eq!(r.report.malformed, 1);
    let issue = &r.report.issues[0];
    assert_eq!(issue.line, 88);
    assert_eq!(issue.file, "gnsslogger/Pixel4_GnssLog.txt");
    assert_eq!(issue.reason, "field 5 (AltitudeMeters) \"-29co.199999\" is not a number");
    assert_eq!(r.report.unknown_types.get("Raw"), Some(&29));
    assert_eq!(r.report.unknown_types.get("Status"), Some(&14));
    assert_eq!(s.meta.device.as_deref(), Some("Google Pixel 4"));
    // Accel,1589494244845,19637940404074,0.17786033,10.1592455,1.0529282 (first Accel)
    assert_eq!((s.accel[0].t, s.accel[0].sensor_t), (1589494244.845, 19637.940404074));
    assert!(sorted(&s.accel, |a| a.t) && sorted(&s.gyro, |a| a.t) && sorted(&s.mag, |a| a.t));
    // Fix,FLP,37.4235845,-122.0941221,-29.199999,0.001390,3.900000,181.537094,1589494246000,…
    let f = &s.gnss[0];
    assert_eq!((f.provider.as_str(), f.t, f.alt_m, f.bearing_deg), ("FLP", 1589494246.0, Some(-29.199999), Some(181.537094)));
}

#[test]
fn gnsslogger_strict_mode_fails_on_the_corrupt_line() {
    let d = data_or_skip!();
    let rel = "gnsslogger/Pixel4_GnssLog.txt";
    let e = ingest(LogInput::single(rel, read(&d, rel)), &IngestOptions { format: None, strict: true, ..IngestOptions::default() }).unwrap_err();
    match e {
        IngestError::Malformed(i) => {
            assert_eq!(i.line, 88);
            assert!(i.reason.contains("-29co.199999"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn gnsslogger_pixel6_and_all_sensors() {
    let d = data_or_skip!();
    // grep '^Fix' pixel6.txt | cut -d, -f2 | sort | uniq -c → 95 FLP, 94 GPS, 54 NLP;
    // 10 each of UncalAccel/UncalGyro/UncalMag/OrientationDeg; 930 Raw, 80 Agc.
    let r = load(&d, "gnsslogger/pixel6.txt");
    let s = &r.session;
    assert_eq!(r.report.malformed, 0, "{:?}", r.report.issues);
    assert_eq!(s.gnss.len(), 243);
    let n = |p: &str| s.gnss.iter().filter(|f| f.provider == p).count();
    assert_eq!((n("GPS"), n("FLP"), n("NLP")), (94, 95, 54));
    assert_eq!((s.accel_uncal.len(), s.gyro_uncal.len(), s.mag_uncal.len(), s.orientation.len()), (10, 10, 10, 10));
    assert_eq!(r.report.unknown_types.get("Raw"), Some(&930));
    assert_eq!(r.report.unknown_types.get("Agc"), Some(&80));
    // Fix,NLP,37.4266961000,-122.1735829000,8.300000190734863,,15.136,,1699400585063,… — empty cells are None.
    let nlp = s.gnss.iter().find(|f| f.provider == "NLP").unwrap();
    assert_eq!((nlp.speed_mps, nlp.bearing_deg, nlp.accuracy_m), (None, None, Some(15.136)));
    // OrientationDeg,1699400633245,16175331060713,229.0,1.0,0.0
    assert_eq!((s.orientation[0].azimuth_deg, s.orientation[0].roll_deg, s.orientation[0].pitch_deg), (229.0, Some(1.0), Some(0.0)));

    let r = load(&d, "gnsslogger/all_sensors.txt");
    let s = &r.session;
    assert_eq!(s.meta.device.as_deref(), Some("Google Pixel 7"));
    assert_eq!(r.report.streams.values().sum::<u64>(), 7);
    // UncalMag,1699400576748,16118834125931,-54.1436,-88.937996,-147.3638,-79.950134,-76.57953,-113.967804
    assert_eq!(s.mag_uncal[0].raw, Vector3::new(-54.1436, -88.937996, -147.3638));
    assert_eq!(s.mag_uncal[0].bias, Vector3::new(-79.950134, -76.57953, -113.967804));
    assert_eq!(s.orientation[0].azimuth_deg, 245.0);
}

// ---------------------------------------------------------------------------- detection

#[test]
fn detection_picks_the_right_format_for_every_real_log() {
    let d = data_or_skip!();
    let mut cases: Vec<(String, Format)> = msft_files(&d).into_iter().map(|f| (f, Format::Msft)).collect();
    cases.extend(IPIN.iter().map(|c| (format!("ipin2023/logs/{}.txt.gz", c.file), Format::Ipin)));
    for g in ["Pixel4_GnssLog.txt", "pixel6.txt", "all_sensors.txt"] {
        cases.push((format!("gnsslogger/{g}"), Format::Gnsslogger));
    }
    for (rel, want) in cases {
        // A neutral name: detection must come from content.
        let got = ingest(LogInput::single("upload.bin", read(&d, &rel)), &IngestOptions::default()).map(|r| r.report.format);
        assert_eq!(got, Ok(Some(want)), "{rel}");
    }
}

#[test]
fn a_zip_holding_one_msft_file_in_a_subfolder() {
    let d = data_or_skip!();
    use std::io::Write;
    let rel = "msft-indoor/site2/F8/path_data_files/5dd4da9cd48f840006f144e0.txt.gz";
    let txt = text(&d, rel).into_bytes();
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        z.start_file("paths/README.md", zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(b"# notes\n").unwrap();
        z.start_file("paths/5dd4da9c.txt", zip::write::SimpleFileOptions::default()).unwrap();
        z.write_all(&txt).unwrap();
        z.finish().unwrap();
    }
    let zipped = ingest(LogInput::single("p.zip", buf.into_inner()), &IngestOptions::default()).unwrap();
    let plain = load(&d, rel);
    assert_eq!(zipped.report.format, Some(Format::Msft));
    assert_eq!(zipped.report.streams, plain.report.streams);
    assert_eq!(zipped.report.ignored.get("file:paths/README.md"), Some(&1));
}

#[test]
fn a_log_with_only_wifi_is_no_motion() {
    let d = data_or_skip!();
    // The WiFi lines of a real MSFT file, nothing else.
    let txt = text(&d, "msft-indoor/site1/F1/path_data_files/5dd9e7aac5b77e0006b1732b.txt.gz");
    let only: String = txt.lines().filter(|l| l.contains("\tTYPE_WIFI\t")).map(|l| format!("{l}\n")).collect();
    let e = ingest(LogInput::single("wifi.txt", only.into_bytes()), &IngestOptions::default()).unwrap_err();
    match e {
        IngestError::NoMotion(m) => assert!(m.contains("16 wifi"), "{m}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn empty_and_garbage_inputs_are_clear_errors() {
    let opts = IngestOptions::default();
    let e = ingest(LogInput::single("empty.txt", Vec::new()), &opts).unwrap_err();
    assert!(matches!(&e, IngestError::UnknownFormat(m) if m.contains("empty")), "{e}");
    let e = ingest(LogInput::default(), &opts).unwrap_err();
    assert!(matches!(&e, IngestError::UnknownFormat(m) if m.contains("no files")), "{e}");
    let garbage: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    let e = ingest(LogInput::single("x.bin", garbage), &opts).unwrap_err();
    assert!(matches!(&e, IngestError::UnknownFormat(m) if m.contains("MSFT") && m.contains("x.bin")), "{e}");
    let e = ingest(LogInput::single("bad.zip", b"PK\x03\x04 not really a zip".to_vec()), &opts).unwrap_err();
    assert!(matches!(e, IngestError::Archive { .. }), "{e}");
}

#[test]
fn a_forced_format_is_used_as_given() {
    let d = data_or_skip!();
    let rel = "msft-indoor/site2/F4/path_data_files/5dd3a33227889b0006b76d2d.txt.gz";
    let forced = ingest(LogInput::single(rel, read(&d, rel)), &IngestOptions { format: Some(Format::Msft), ..IngestOptions::default() }).unwrap();
    assert_eq!(forced.report.streams, load(&d, rel).report.streams);
    // Read as IPIN, no line is usable (no `TAG;` record), so there is no motion.
    let e = ingest(LogInput::single(rel, read(&d, rel)), &IngestOptions { format: Some(Format::Ipin), ..IngestOptions::default() }).unwrap_err();
    assert!(matches!(&e, IngestError::NoMotion(m) if m.contains("ipin") && m.contains("malformed lines")), "{e}");
}
