use super::*;
use krok_engine::session::{Checkpoint, GnssFix, OrientationSample, ScalarSample, WifiReading, WifiScan};
use serde_json::json;

const T0: f64 = 1_700_000_000.0;

fn session() -> Session {
    let mut s = Session::default();
    // 50 Hz orientation for 10 s, 25 Hz pressure, a fix a second, a scan every 3 s.
    for i in 0..500 {
        let t = T0 + i as f64 * 0.02;
        s.orientation.push(OrientationSample { t, sensor_t: t, azimuth_deg: (i % 360) as f64, pitch_deg: None, roll_deg: None, quat: None });
    }
    for i in 0..250 {
        let t = T0 + i as f64 * 0.04;
        s.pressure.push(ScalarSample { t, sensor_t: t, value: 985.0 + i as f64 * 1e-3 });
    }
    for i in 0..10 {
        s.gnss.push(GnssFix {
            t: T0 + 0.5 + i as f64,
            fix_time_unix: None,
            provider: "gps".into(),
            lat: 49.2,
            lon: 16.6,
            alt_m: Some(250.0),
            accuracy_m: Some(5.0),
            speed_mps: None,
            bearing_deg: None,
            satellites_in_view: None,
            satellites_used: None,
        });
    }
    for i in 0..4 {
        s.wifi.push(WifiScan {
            t: T0 + 3.0 * i as f64,
            readings: vec![
                WifiReading { bssid: "aa:bb:cc:dd:ee:ff".into(), ssid: "x".into(), rssi_dbm: -60.4, frequency_mhz: Some(2412.0), age_s: None },
                WifiReading { bssid: "aa:bb:cc:dd:ee:00".into(), ssid: String::new(), rssi_dbm: -71.0, frequency_mhz: None, age_s: None },
            ],
        });
    }
    s.checkpoints.push(Checkpoint { t: T0, pos: CheckpointPos::Geodetic { lat: 49.2, lon: 16.6 }, floor: Some(0), label: None, up_m: None, walked_m: None });
    s.checkpoints.push(Checkpoint {
        t: T0 + 9.9,
        pos: CheckpointPos::Local { east_m: 3.0, north_m: 4.0 },
        floor: None,
        label: Some("end".into()),
        up_m: None,
        walked_m: None,
    });
    s
}

fn steps() -> Vec<StepRec> {
    (0..16).map(|i| StepRec { t: T0 + 0.3 + i as f64 * 0.6, length_m: Some(0.7) }).collect()
}

fn concat(plan: &[Planned]) -> Streams {
    let mut s = Streams::default();
    for p in plan {
        s.steps.extend(p.batch.steps.iter().cloned());
        s.azimuth.extend(p.batch.azimuth.iter().cloned());
        s.pressure.extend(p.batch.pressure.iter().cloned());
        s.gnss.extend(p.batch.gnss.iter().cloned());
        s.wifi.extend(p.batch.wifi.iter().cloned());
        s.checkpoints.extend(p.batch.checkpoints.iter().cloned());
    }
    s
}

#[test]
fn batches_cover_every_record_exactly_once_in_order() {
    let streams = Streams::from_session(&session(), steps());
    for w in [0.25, 1.0, 2.5, 100.0] {
        let p = plan(&streams, w).unwrap();
        assert_eq!(concat(&p), streams, "window {w}");
    }
}

#[test]
fn seq_is_dense_from_one_and_windows_hold_their_records() {
    let streams = Streams::from_session(&session(), steps());
    let p = plan(&streams, 1.0).unwrap();
    assert_eq!(p.len(), 10);
    for (i, pb) in p.iter().enumerate() {
        assert_eq!(pb.batch.seq, i as u64 + 1);
        assert!(!pb.batch.is_empty());
        assert!((pb.end - pb.start - 1.0).abs() < 1e-9);
        let b = &pb.batch;
        let ts = b
            .steps
            .iter()
            .map(|x| x.t)
            .chain(b.azimuth.iter().map(|x| x.t))
            .chain(b.pressure.iter().map(|x| x.t))
            .chain(b.gnss.iter().map(|x| x.t))
            .chain(b.wifi.iter().map(|x| x.t))
            .chain(b.checkpoints.iter().map(|x| x.t));
        for t in ts {
            assert!(t >= pb.start - 1e-9 && t < pb.end, "t {t} outside [{}, {})", pb.start, pb.end);
        }
        if i > 0 {
            assert!(pb.start >= p[i - 1].end - 1e-9);
        }
    }
    assert_eq!(p[0].start, T0);
}

#[test]
fn empty_windows_are_skipped_without_gaps_in_seq() {
    let streams = Streams {
        steps: vec![StepRec { t: 10.0, length_m: None }, StepRec { t: 10.5, length_m: None }, StepRec { t: 30.2, length_m: None }],
        ..Streams::default()
    };
    let p = plan(&streams, 1.0).unwrap();
    assert_eq!(p.len(), 2);
    assert_eq!((p[0].batch.seq, p[1].batch.seq), (1, 2));
    assert_eq!(p[0].batch.steps.len(), 2);
    assert!((p[1].start - 30.0).abs() < 1e-9);
}

#[test]
fn decimation_throttles_azimuth_to_10hz_and_pressure_to_1hz() {
    let streams = Streams::from_session(&session(), vec![]);
    // 10 s at 50 Hz → every 5th sample.
    assert_eq!(streams.azimuth.len(), 100);
    assert!(streams.azimuth.windows(2).all(|w| w[1].t - w[0].t >= 0.095));
    // 25 Hz pressure: the slack keeps every 24th sample (0.96 s apart), so 11 in 10 s.
    assert_eq!(streams.pressure.len(), 11);
    assert!(streams.pressure.windows(2).all(|w| w[1].t - w[0].t >= 0.95));
    // Already-slow streams pass unchanged.
    let slow: Vec<f64> = (0..5).map(|i| i as f64 * 0.2).collect();
    assert_eq!(decimate(slow.clone(), AZIMUTH_PERIOD_S, |t| *t), slow);
}

#[test]
fn bad_window_and_empty_streams_are_errors() {
    let s = Streams::from_session(&session(), vec![]);
    assert_eq!(plan(&s, 0.0), Err(PlanError::BadWindow(0.0)));
    assert!(matches!(plan(&s, f64::NAN), Err(PlanError::BadWindow(_))));
    assert_eq!(plan(&Streams::default(), 1.0), Err(PlanError::Empty));
}

#[test]
fn impossible_records_are_dropped_and_counted_and_angles_wrapped() {
    let mut s = session();
    s.pressure[0].value = 0.0;
    s.gnss[1].lat = 91.0;
    s.gnss[2].accuracy_m = Some(-1.0);
    s.gnss[2].bearing_deg = Some(-90.0);
    s.wifi[0].readings[0].bssid = " ".into();
    s.orientation[0].azimuth_deg = -10.0;
    s.checkpoints[1].t = -1.0;
    let steps = vec![StepRec { t: T0, length_m: Some(42.0) }, StepRec { t: -5.0, length_m: None }];
    let (st, dropped) = Streams::from_session_counted(&s, steps);
    // pressure, fix, BSSID, checkpoint, step.
    assert_eq!(dropped, 5);
    assert_eq!(st.steps, vec![StepRec { t: T0, length_m: None }]);
    let g = st.gnss.iter().find(|g| g.t == T0 + 2.5).unwrap();
    assert_eq!((g.accuracy_m, g.bearing_deg), (None, Some(270.0)));
    assert_eq!(st.azimuth[0].azimuth_deg, 350.0);
    assert_eq!(st.checkpoints.len(), 1);
    assert_eq!(st.wifi.len(), 7);
}

#[test]
fn non_finite_records_are_dropped() {
    let mut s = session();
    s.pressure[0].value = f64::NAN;
    s.gnss[0].lat = f64::INFINITY;
    let streams = Streams::from_session(&s, vec![StepRec { t: f64::NAN, length_m: None }]);
    assert!(streams.steps.is_empty());
    assert_eq!(streams.gnss.len(), 9);
    assert!(streams.pressure.iter().all(|p| p.hpa.is_finite()));
}

#[test]
fn json_matches_the_contract() {
    let b = Batch {
        seq: 17,
        clock_unix_offset_s: None,
        steps: vec![StepRec { t: 1700000000.12, length_m: Some(0.71) }],
        azimuth: vec![AzimuthRec { t: 1700000000.10, azimuth_deg: 41.5 }],
        pressure: vec![PressureRec { t: 1700000000.00, hpa: 985.12 }],
        gnss: vec![GnssRec {
            t: 1700000000.00,
            lat: 49.2,
            lon: 16.6,
            accuracy_m: Some(5.0),
            altitude_m: Some(250.0),
            speed_mps: Some(1.3),
            bearing_deg: Some(40.0),
            provider: Some("gps".into()),
        }],
        wifi: vec![WifiRec { t: 1700000000.00, bssid: "aa:bb:cc:dd:ee:ff".into(), rssi_dbm: -60, frequency_mhz: Some(2412), ssid: Some("x".into()) }],
        checkpoints: vec![CheckpointRec { t: 1700000000.00, lat: Some(49.2), lon: Some(16.6), east_m: None, north_m: None, floor: Some(0) }],
    };
    let contract = json!({"seq": 17,
       "steps":      [{"t": 1700000000.12, "length_m": 0.71}],
       "azimuth":    [{"t": 1700000000.10, "azimuth_deg": 41.5}],
       "pressure":   [{"t": 1700000000.00, "hpa": 985.12}],
       "gnss":       [{"t": 1700000000.00, "lat": 49.2, "lon": 16.6, "accuracy_m": 5.0, "altitude_m": 250.0, "speed_mps": 1.3, "bearing_deg": 40.0, "provider": "gps"}],
       "wifi":       [{"t": 1700000000.00, "bssid": "aa:bb:cc:dd:ee:ff", "rssi_dbm": -60, "frequency_mhz": 2412, "ssid": "x"}],
       "checkpoints":[{"t": 1700000000.00, "lat": 49.2, "lon": 16.6, "floor": 0}]});
    assert_eq!(serde_json::to_value(&b).unwrap(), contract);
    // And the contract's own example parses back to the same batch.
    let back: Batch = serde_json::from_value(contract).unwrap();
    assert_eq!(back, b);
}

#[test]
fn json_leaves_out_empty_arrays_and_unknown_fields_and_uses_local_checkpoints() {
    let b = Batch {
        seq: 1,
        checkpoints: vec![CheckpointRec { t: 5.0, lat: None, lon: None, east_m: Some(3.0), north_m: Some(4.0), floor: None }],
        steps: vec![StepRec { t: 4.0, length_m: None }],
        ..Batch::default()
    };
    assert_eq!(serde_json::to_value(&b).unwrap(), json!({"seq": 1, "steps": [{"t": 4.0}], "checkpoints": [{"t": 5.0, "east_m": 3.0, "north_m": 4.0}]}));
}

#[test]
fn wifi_rssi_and_frequency_go_out_as_integers() {
    let streams = Streams::from_session(&session(), vec![]);
    let w = &streams.wifi[0];
    assert_eq!(w.rssi_dbm, -60);
    let v = serde_json::to_string(w).unwrap();
    assert!(v.contains("\"rssi_dbm\":-60,") && v.contains("\"frequency_mhz\":2412"), "{v}");
    // An empty SSID is left out rather than sent as "".
    assert_eq!(streams.wifi[1].ssid, None);
    assert_eq!(streams.wifi.len(), 8);
}
