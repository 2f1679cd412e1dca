//! Kaggle's variant of the MSFT path files ("Indoor Location & Navigation": identifiers
//! hashed into hex, test traces on a clock from 0), made at test time from a real MSFT path
//! (`krok_testdata::msft_as_kaggle`). Counts with shell tools on the source file:
//!   f=msft-indoor/site1/F1/path_data_files/5dd9e7b7c5b77e0006b1732f.txt
//!   grep -c $'\tTYPE_BEACON\t' $f → 410, grep -c $'\tTYPE_WIFI\t' $f → 4204,
//!   grep -c $'\tTYPE_WAYPOINT\t' $f → 5, first record time 1574559781442.

use krok_engine::eval::evaluate;
use krok_engine::ingest::{IngestOptions, Ingested, LogInput, ingest};
use krok_engine::output::{OutputFormat, write};
use krok_engine::pipeline::{Start, TrackOptions, track};
use krok_engine::session::Format;

const PATH: &str = "5dd9e7b7c5b77e0006b1732f";

fn read(name: &str, text: &str) -> Ingested {
    ingest(LogInput::single(name, text.as_bytes()), &IngestOptions::default()).unwrap()
}

#[test]
fn hashed_beacons_and_wifi_read_as_ids_on_a_clock_from_zero() {
    let data = krok_testdata::data_or_skip!();
    let path = krok_testdata::logs_under(&data, "msft-indoor").into_iter().find(|p| krok_testdata::stem(p) == PATH).expect("the MSFT path");
    let msft = String::from_utf8(krok_testdata::read_plain(&path)).unwrap();
    let orig = read("msft.txt", &msft);
    let k = read("kaggle.txt", &krok_testdata::msft_as_kaggle(&msft));
    assert_eq!(k.report.format, Some(Format::Msft));
    // Nothing merely hashed is malformed.
    assert_eq!((orig.report.malformed, k.report.malformed), (0, 0), "{:?}", k.report.issues);
    assert_eq!(k.session.ble.len(), 410);
    assert!(k.session.ble.iter().all(|b| b.major.is_none() && b.beacon_id.as_ref().is_some_and(|id| id.len() == 17)));
    let readings = |i: &Ingested| i.session.wifi.iter().map(|w| w.readings.len()).sum::<usize>();
    assert_eq!((readings(&orig), readings(&k)), (4204, 4204));
    assert!(k.session.wifi[0].readings.iter().all(|r| r.bssid.len() == 40));
    // The same beacons are told apart as before: one id per distinct (uuid, major, minor, mac).
    let distinct =
        |i: &Ingested, f: &dyn Fn(&krok_engine::session::BleReading) -> String| i.session.ble.iter().map(f).collect::<std::collections::BTreeSet<_>>().len();
    assert_eq!(
        distinct(&orig, &|b| format!("{:?}{:?}{:?}{}", b.uuid, b.major, b.minor, b.mac)),
        distinct(&k, &|b| format!("{:?}{:?}{}", b.uuid, b.beacon_id, b.mac))
    );
    // The clock: from 0, and said to be no Unix time.
    let t0 = 1574559781.442;
    assert!((k.session.accel[0].t - (orig.session.accel[0].t - t0)).abs() < 1e-6 && k.session.accel[0].t < 1.0);
    assert!(k.report.notes.iter().any(|n| n.contains("not Unix time")), "{:?}", k.report.notes);
    assert!(orig.report.notes.is_empty(), "{:?}", orig.report.notes);
    assert_eq!(k.session.checkpoints.len(), 5);
    assert!((k.session.checkpoints[0].t - (orig.session.checkpoints[0].t - t0)).abs() < 1e-6);
}

#[test]
fn a_shifted_clock_tracks_alike_and_gpx_carries_no_made_up_date() {
    let data = krok_testdata::data_or_skip!();
    let path = krok_testdata::logs_under(&data, "msft-indoor").into_iter().find(|p| krok_testdata::stem(p) == PATH).unwrap();
    let msft = String::from_utf8(krok_testdata::read_plain(&path)).unwrap();
    let (orig, k) = (read("msft.txt", &msft).session, read("kaggle.txt", &krok_testdata::msft_as_kaggle(&msft)).session);
    let (a, b) = (track(&orig, &TrackOptions::default()).unwrap().track, track(&k, &TrackOptions::default()).unwrap().track);
    assert_eq!(a.steps(), b.steps());
    let (ea, eb) = (evaluate(&a, &orig.checkpoints).unwrap(), evaluate(&b, &k.checkpoints).unwrap());
    for (x, y) in ea.checkpoints.iter().zip(&eb.checkpoints) {
        assert!((x.error_m - y.error_m).abs() < 0.05, "{} vs {}", x.error_m, y.error_m);
    }
    assert!(b.points[0].t < 10.0, "t stays on the log's own clock: {}", b.points[0].t);
    // With a start position GPX can be written, but a clock from 0 gives its points no time.
    let opts = TrackOptions { start: Start::Geodetic { lat: 30.25, lon: 120.1 }, ..TrackOptions::default() };
    let mut gpx = Vec::new();
    write(&track(&k, &opts).unwrap().track, OutputFormat::Gpx, &mut gpx).unwrap();
    let gpx = String::from_utf8(gpx).unwrap();
    assert!(gpx.contains("<trkpt") && !gpx.contains("<time>"), "{}", &gpx[..gpx.len().min(400)]);
}
