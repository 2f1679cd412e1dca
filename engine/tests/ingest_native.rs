//! The native format (docs/native-format.md) on a tiny hand-written folder.

use krok_engine::ingest::{IngestError, IngestOptions, LogFile, LogInput, ingest};
use krok_engine::session::{CheckpointPos, Format};
use nalgebra::Vector3;

const P: &str = "2017-05-04--10-21-07-";

fn folder(extra: &[(&str, &str)]) -> Vec<(String, String)> {
    let mut files = vec![
        // Columns in another order and case, an unknown column, CRLF, a blank line, a late row.
        (
            "accelerometer",
            "Z,timestamp_ns,x,y,temp\r\n9.8410,1493893267000000000,0.0312,0.1840,31\r\n\r\n9.8533,1493893267010000000,0.0290,0.1902,31\r\n9.80,1493893267005000000,0.03,0.18,31\r\n",
        ),
        (
            "gyroscope",
            "timestamp_ns,x,y,z,bias_x,bias_y,bias_z\n1493893267000000000,0.011,-0.002,0.003,0.001,0.0,-0.001\n1493893267010000000,0.012,-0.001,0.004,,,\n",
        ),
        ("magnetometer", "timestamp_ns,x,y,z\n1493893267000000000,12.5,-30.1,-40.2\n1493893267000000000,12.5,-30.1,-40.2\n"),
        ("pressure", "timestamp_ns,pressure_hpa\n1493893267000000000,1003.25\n"),
        ("orientation", "timestamp_ns,azimuth_deg,pitch_deg,roll_deg\n1493893267000000000,-10,-3.5,\n"),
        ("stepdetector", "timestamp_ns,value\n1493893267500000000,1.0\n1493893268100000000,1.0\n"),
        (
            "wifi",
            "timestamp_ns,bssid,rssi_dbm,ssid,frequency_mhz,age_ms\n1493893268000000000,AA:BB:CC:DD:EE:01,-51,\"Lab, 2nd floor\",2412,1500\n1493893268000000000,aa:bb:cc:dd:ee:02,-70,,5180,\n1493893270000000000,aa:bb:cc:dd:ee:01,-55,Lab,2412,0\n",
        ),
        (
            "ble",
            "timestamp_ns,mac,rssi_dbm,uuid,major,minor,tx_power_dbm\n1493893268000000000,E0:78:A3:3D:B5:D6,-80,9195B3AD-A9D0-4500-85FF-9FB0F65A5201,1,7,-56\n",
        ),
        (
            "gnss",
            "timestamp_ns,latitude,longitude,provider,accuracy_m,fix_time_ns,satellites_used\n1493893268000000000,51.5007,-0.1246,gps,4.5,1493893267900000000,9\n",
        ),
        ("checkpoints", "timestamp_ns,east_m,north_m,floor,label\n1493893267000000000,0,0,0,start\n1493893277000000000,12.5,3.0,,door\n"),
        ("truth", "timestamp_ns,x\n1,2\n"),
    ];
    files.extend_from_slice(extra);
    files.into_iter().map(|(s, body)| (format!("rec/{P}{s}.csv"), body.to_string())).collect()
}

fn input(files: &[(String, String)]) -> LogInput<'static> {
    LogInput { files: files.iter().map(|(n, b)| LogFile { name: n.clone(), data: b.clone().into_bytes().into() }).collect() }
}

#[test]
fn a_hand_written_folder_reads_back_exactly() {
    let r = ingest(input(&folder(&[])), &IngestOptions::default()).unwrap();
    let s = &r.session;
    assert_eq!(r.report.format, Some(Format::Native));
    assert_eq!(r.report.malformed, 0, "{:?}", r.report.issues);
    // Sorted (the 005 row came late), t = ns / 1e9, columns by name.
    let acc: Vec<_> = s.accel.iter().map(|a| (a.t, a.v)).collect();
    assert_eq!(
        acc,
        vec![
            (1493893267.0, Vector3::new(0.0312, 0.1840, 9.8410)),
            (1493893267.005, Vector3::new(0.03, 0.18, 9.80)),
            (1493893267.01, Vector3::new(0.0290, 0.1902, 9.8533)),
        ]
    );
    assert_eq!(r.report.cleanup.out_of_order, 1);
    assert_eq!(r.report.ignored.get("column:accelerometer.temp"), Some(&1));
    // The simulator's per-step truth file is read: its step times are the session's step truth.
    assert_eq!(r.report.ignored.get(&format!("file:rec/{P}truth.csv")), None);
    assert_eq!(s.true_steps, vec![1e-9]);
    // Gyroscope: a row with bias is uncalibrated (calibrated = value − bias); one without is calibrated.
    assert_eq!(s.gyro_uncal.len(), 1);
    assert_eq!(s.gyro_uncal[0].bias, Vector3::new(0.001, 0.0, -0.001));
    assert!((s.gyro[0].v - Vector3::new(0.010, -0.002, 0.004)).norm() < 1e-15);
    assert_eq!(s.gyro[1].v, Vector3::new(0.012, -0.001, 0.004));
    // The exact duplicate magnetometer row is dropped.
    assert_eq!(s.mag.len(), 1);
    assert_eq!(r.report.cleanup.duplicates, 1);
    assert_eq!(s.pressure[0].value, 1003.25);
    assert_eq!((s.orientation[0].azimuth_deg, s.orientation[0].pitch_deg, s.orientation[0].roll_deg), (350.0, Some(-3.5), None));
    assert_eq!(s.step_events, vec![1493893267.5, 1493893268.1]);
    assert_eq!(s.wifi.len(), 2);
    let w = &s.wifi[0].readings;
    assert_eq!((w[0].bssid.as_str(), w[0].ssid.as_str(), w[0].age_s), ("aa:bb:cc:dd:ee:01", "Lab, 2nd floor", Some(1.5)));
    assert_eq!((w[1].ssid.as_str(), w[1].frequency_mhz, w[1].age_s), ("", Some(5180.0), None));
    let b = &s.ble[0];
    assert_eq!((b.major, b.minor, b.tx_power_dbm, b.rssi_dbm), (Some(1), Some(7), Some(-56.0), -80.0));
    let g = &s.gnss[0];
    assert_eq!((g.provider.as_str(), g.fix_time_unix, g.satellites_used, g.alt_m), ("gps", Some(1493893267.9), Some(9), None));
    assert_eq!(s.checkpoints[1].pos, CheckpointPos::Local { east_m: 12.5, north_m: 3.0 });
    assert_eq!((s.checkpoints[0].floor, s.checkpoints[1].floor), (Some(0), None));
    assert_eq!(s.checkpoints[1].label.as_deref(), Some("door"));
}

#[test]
fn a_zip_of_the_folder_reads_the_same() {
    use std::io::Write;
    let files = folder(&[]);
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut z = zip::ZipWriter::new(&mut buf);
        for (n, b) in &files {
            z.start_file(n.as_str(), zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(b.as_bytes()).unwrap();
        }
        z.finish().unwrap();
    }
    let zipped = ingest(LogInput::single("rec.zip", buf.into_inner()), &IngestOptions::default()).unwrap();
    let plain = ingest(input(&files), &IngestOptions::default()).unwrap();
    assert_eq!(zipped.report.streams, plain.report.streams);
    assert_eq!(zipped.session.accel, plain.session.accel);
    assert_eq!(zipped.session.checkpoints, plain.session.checkpoints);
}

#[test]
fn missing_required_column_names_file_and_column() {
    let mut files = folder(&[]);
    files[3].1 = "timestamp_ns,hpa\n1,1003\n".into();
    let e = ingest(input(&files), &IngestOptions::default()).unwrap_err();
    match e {
        IngestError::Malformed(i) => {
            assert_eq!(i.file, format!("rec/{P}pressure.csv"));
            assert_eq!(i.line, 1);
            assert!(i.reason.contains("missing required column `pressure_hpa`"), "{}", i.reason);
        }
        other => panic!("{other:?}"),
    }
    let mut files = folder(&[]);
    files[9].1 = "timestamp_ns,east_m,floor\n1,2,0\n".into();
    let e = ingest(input(&files), &IngestOptions::default()).unwrap_err();
    assert!(e.to_string().contains("latitude,longitude") && e.to_string().contains("checkpoints.csv"), "{e}");
}

#[test]
fn malformed_rows_are_counted_with_reasons_or_fatal_when_strict() {
    let mut files = folder(&[]);
    files[0].1 = "timestamp_ns,x,y,z\n1,0,0,9.8\n2,0,NaN,9.8\n3,0,0\nabc,0,0,9.8\n4,0,0,9.8\n".into();
    let r = ingest(input(&files), &IngestOptions::default()).unwrap();
    assert_eq!(r.session.accel.len(), 2);
    assert_eq!(r.report.malformed, 3);
    let reasons: Vec<(u64, &str)> = r.report.issues.iter().map(|i| (i.line, i.reason.as_str())).collect();
    assert_eq!(
        reasons,
        vec![(3, "field 3 (y) \"NaN\" is not a finite number"), (4, "missing field 4 (z)"), (5, "field 1 (timestamp_ns) \"abc\" is not a timestamp"),]
    );
    let e = ingest(input(&files), &IngestOptions { format: None, strict: true, ..IngestOptions::default() }).unwrap_err();
    assert!(matches!(e, IngestError::Malformed(ref i) if i.line == 3), "{e:?}");
}

#[test]
fn two_sessions_in_one_folder_are_refused() {
    let mut files = folder(&[]);
    files.push(("rec/2017-05-05--09-00-00-pressure.csv".into(), "timestamp_ns,pressure_hpa\n1,1000\n".into()));
    let e = ingest(input(&files), &IngestOptions::default()).unwrap_err();
    assert!(matches!(&e, IngestError::Invalid { reason, .. } if reason.contains("2017-05-05--09-00-00")), "{e}");
}

#[test]
fn unknown_and_unnamed_files_are_counted_not_fatal() {
    let files = folder(&[("barometer2", "timestamp_ns,v\n1,2\n")]);
    let mut files = files;
    files.push(("rec/notes.txt".into(), "walked to the lab".into()));
    let r = ingest(input(&files), &IngestOptions::default()).unwrap();
    assert_eq!(r.report.ignored.get(&format!("file:rec/{P}barometer2.csv")), Some(&1));
    assert_eq!(r.report.ignored.get("file:rec/notes.txt"), Some(&1));
}

#[test]
fn a_folder_without_motion_files_is_no_motion() {
    let files: Vec<_> = folder(&[]).into_iter().filter(|(n, _)| n.ends_with("wifi.csv") || n.ends_with("gnss.csv")).collect();
    let e = ingest(input(&files), &IngestOptions::default()).unwrap_err();
    assert!(matches!(&e, IngestError::NoMotion(m) if m.contains("2 wifi") && m.contains("1 gnss")), "{e}");
}
